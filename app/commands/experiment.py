"""``ctrnn-lab experiment``: the paired replication study, locally or on a Dask cluster."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from app.commands import CommandError
from app.commands.evolve import add_condition_args, parse_conditions, positive_int


def register(sub) -> None:
    """Add the ``experiment`` sub-command."""
    p = sub.add_parser("experiment",
                       help="N paired runs per network kind and their statistics (resumable)")
    p.add_argument("--runs", type=positive_int, default=20,
                   help="paired runs per network kind (default %(default)s)")
    p.add_argument("--generations", type=positive_int, default=200,
                   help="generations per run (default %(default)s)")
    p.add_argument("--out", required=True, help="study folder (one sub-folder per run)")
    p.add_argument("--kinds", default=None, metavar="KIND,KIND",
                   help="network kinds to evolve (default bottleneck,full; a study can gain a "
                        "kind later, e.g. --kinds full11 on a finished study)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786. A Dask "
                        "scheduler runs pickled code: use only one you trust")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local processes (default: one per core; each run is single-threaded)")
    p.add_argument("--summarise-only", action="store_true",
                   help="run nothing: summarise the seeds whose runs of both kinds are finished")
    p.add_argument("--ship", default=None, metavar="DIR",
                   help="when done, copy every champion and the summary into DIR, a study "
                        "folder under GENOMES/replication/ (e.g. genomes/replication/default), "
                        "and refresh GENOMES/*-best.json from the studies there")
    add_condition_args(p)
    p.set_defaults(func=run)


def write_outputs(out: Path, summary: dict) -> None:
    """Write the study's figures.html from its summary and runs.json (and the champions'
    TN-map dimensions, where the study's tn_dimension.json holds any)."""
    from app.experiment_figures import study_html
    from engine.genome_file import atomic_write_text
    from engine.study_dimension import DIMENSION_FILE, estimated_champions

    runs = json.loads((out / "runs.json").read_text())
    dims = estimated_champions(out) if (out / DIMENSION_FILE).exists() else None
    atomic_write_text(out / "figures.html", study_html(summary, runs, dims))


def check_ship_folder(dest: Path) -> None:
    """A ``--ship`` folder is a study's under a genomes folder's ``replication`` (e.g.
    ``genomes/replication/default``): the shipped champions are picked over the studies beside
    it and written two levels up, so anywhere else is refused (CommandError) before anything
    runs or is written."""
    if dest.resolve().parent.name != "replication":
        raise CommandError(f"--ship {dest}: ship into a study folder under a genomes folder's "
                           "replication/ (e.g. genomes/replication/default): the best of each "
                           "network over the studies there is written to that genomes folder's "
                           "<kind>-best.json")


def ship(out: Path, dest: Path, genomes_dir: Path | None = None) -> list[Path]:
    """Copy a finished study into ``dest`` in the study layout (per run: config, history,
    champion; plus the experiment config, runs, summary and figures), so that
    ``ctrnn-lab experiment --out DEST`` with the same settings finds every run finished.
    Then pick, over every study shipped beside ``dest``, each kind's champion by the rule of
    ``refresh_best`` into ``genomes_dir/<kind>-best.json``."""
    import shutil

    written = []
    if out.resolve() != dest.resolve():
        dest.mkdir(parents=True, exist_ok=True)
        for champion in sorted(out.glob("*-*/champion.json")):
            run_dir = dest / champion.parent.name
            run_dir.mkdir(exist_ok=True)
            for name in ("config.json", "history.jsonl", "champion.json"):
                shutil.copyfile(champion.parent / name, run_dir / name)
                written.append(run_dir / name)
        for name in ("experiment.json", "runs.json", "summary.json", "summary.md",
                     "figures.html"):
            if (out / name).exists():
                shutil.copyfile(out / name, dest / name)
                written.append(dest / name)
    return written + refresh_best(dest.parent, genomes_dir or dest.parent.parent)


def _finished_studies(studies: Path, kind: str) -> list[Path]:
    """The study folders in ``studies`` that have every planned run of ``kind`` finished."""
    from engine.plan import runs_finished

    done = []
    for exp in sorted(studies.glob("*/experiment.json")):
        try:
            runs = int(json.loads(exp.read_text()).get("runs", 0))
        except (OSError, ValueError, AttributeError):
            continue
        if runs and runs_finished(exp.parent, [kind], runs):
            done.append(exp.parent)
    return done


def refresh_best(studies: Path, genomes_dir: Path) -> list[Path]:
    """Ship, per kind with a finished study, the champion with the most goals on
    re-evaluation over every finished study of it in ``studies`` on the paper's maze (ties: the
    study whose conditions differ least from the defaults); a kind studied only on other mazes
    (the three-level networks on the 16-goal one) ships its best there. Goals on another maze
    do not compete: 9 of 16 goals is not more than 7 of 8. Only studies with all their planned
    runs of the kind take part: a champion of a study half done is not yet the best that
    study will give, and does not ship before it is."""
    from engine.genome_file import load_genome, save_genome
    from engine.maze import on_paper_maze
    from engine.network import NETWORK_KINDS

    written = []
    for kind in NETWORK_KINDS:
        best = None
        for f in [f for d in _finished_studies(studies, kind)
                  for f in sorted(d.glob(f"{kind}-*/champion.json"))]:
            g = load_genome(f, kind)
            # the paper's maze first; then most goals on re-evaluation; ties to the study
            # closest to the defaults
            key = (on_paper_maze(g.conditions), g.result.get("goals_reevaluated_mean", -1),
                   -len(g.conditions.differences()))
            if best is None or key > best[0]:
                best = (key, f, g)
        if best is not None:
            g = best[2]
            g.origin = dict(g.origin, shipped_from=str(best[1].parent.relative_to(genomes_dir)))
            dest = genomes_dir / f"{kind}-best.json"
            if not _same_genome(dest, g):
                save_genome(g, dest)
                written.append(dest)
    return written


def _same_genome(path: Path, g) -> bool:
    """Whether ``path`` already holds ``g`` (kind, bits, conditions, origin and result), so
    that shipping it again would only re-spell the file (a newer release's default conditions,
    say) and is left undone."""
    import numpy as np

    from engine.genome_file import GenomeFileError, load_genome

    if not path.exists():
        return False
    try:
        old = load_genome(path, g.network)
    except (GenomeFileError, OSError):
        return False
    return (old.conditions == g.conditions and old.origin == g.origin
            and old.result == g.result and np.array_equal(old.bits, g.bits))


def run(args) -> int:
    """Run (or resume) the study, print its summary, write its outputs; the exit status."""
    from tqdm import tqdm

    from engine.evolution import RunError
    from engine.experiment import run_experiment

    cond = parse_conditions(args.assignments)
    out = Path(args.out)
    if args.ship:
        check_ship_folder(Path(args.ship))  # before hours of runs, not after
    bar = tqdm(total=2 * args.runs, desc=f"study {cond.label()}", unit="run", file=sys.stderr,
               dynamic_ncols=True)

    def progress(r):
        bar.set_postfix_str(f"{r['kind']} seed {r['seed']}: "
                            f"{r['result']['goals_reevaluated_mean']:.1f} goals")
        bar.update(1)

    from app.executors import DaskRunExecutor, ExecutorError, ProcessPoolRunExecutor
    from engine.study_stats import KINDS

    kinds = KINDS if args.kinds is None else [k.strip() for k in args.kinds.split(",")
                                              if k.strip()]
    try:
        if args.summarise_only:
            from engine.experiment import summarise_finished
            bar.disable = True
            summary = summarise_finished(out)
        else:
            if args.scheduler:
                executor = DaskRunExecutor(args.scheduler)
            else:
                executor = ProcessPoolRunExecutor(args.workers or os.cpu_count() or 1)
            bar.total = 2 * args.runs if args.kinds is None else len(kinds) * args.runs
            summary = run_experiment(out, args.runs, args.generations, cond, kinds=kinds,
                                     executor=executor, progress=progress)
    except (RunError, ExecutorError) as e:
        raise CommandError(str(e)) from None
    finally:
        bar.close()
    write_outputs(out, summary)
    print((out / "summary.md").read_text())
    print(f"wrote {out / 'summary.json'}, {out / 'summary.md'}, {out / 'figures.html'}")
    if args.ship:
        for path in ship(out, Path(args.ship)):
            print(f"shipped {path}")
    return 0
