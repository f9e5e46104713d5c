"""``ctrnn-lab experiment``: the paired replication study, locally or on a Dask cluster."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from app.commands import CommandError
from app.commands.evolve import add_condition_args, parse_conditions, positive_int


def register(sub) -> None:
    p = sub.add_parser("experiment",
                       help="N paired runs per network kind and their statistics (resumable)")
    p.add_argument("--runs", type=positive_int, default=20)
    p.add_argument("--generations", type=positive_int, default=200)
    p.add_argument("--out", required=True, help="study folder (one sub-folder per run)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local processes (default: one per core; each run is single-threaded)")
    add_condition_args(p)
    p.set_defaults(func=run)


def write_outputs(out: Path, summary: dict) -> None:
    from app.experiment_figures import study_html
    from engine.genome_file import atomic_write_text

    runs = json.loads((out / "runs.json").read_text())
    atomic_write_text(out / "figures.html", study_html(summary, runs))


def run(args) -> int:
    from tqdm import tqdm

    from engine.evolution import RunError
    from engine.experiment import run_experiment

    cond = parse_conditions(args.assignments)
    out = Path(args.out)
    bar = tqdm(total=2 * args.runs, desc=f"study {cond.label()}", unit="run", file=sys.stderr,
               dynamic_ncols=True)

    def progress(r):
        bar.set_postfix_str(f"{r['kind']} seed {r['seed']}: "
                            f"{r['result']['goals_reevaluated_mean']:.1f} goals")
        bar.update(1)

    try:
        summary = run_experiment(out, args.runs, args.generations, cond,
                                 scheduler=args.scheduler, workers=args.workers,
                                 progress=progress)
    except RunError as e:
        raise CommandError(str(e)) from None
    finally:
        bar.close()
    write_outputs(out, summary)
    print((out / "summary.md").read_text())
    print(f"wrote {out / 'summary.json'}, {out / 'summary.md'}, {out / 'figures.html'}")
    return 0
