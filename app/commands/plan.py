"""``ctrnn-lab plan``: the pre-registered studies, how far each is, and running them in order.

The list is ``engine.plan.PLAN``. Without ``--run`` the command only reads the study folders
and prints the table; with ``--run`` it resumes every unfinished study in the plan's order
(or only ``--study KEY``), each exactly as ``ctrnn-lab experiment`` / ``ctrnn-lab screen``
would, so a run stopped anywhere resumes bit-identically.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from app.commands import CommandError, UsageError
from app.commands.evolve import positive_int


def register(sub) -> None:
    """Add the ``plan`` sub-command."""
    from engine.plan import PLAN

    p = sub.add_parser("plan", help="the pre-registered studies: how far each is, and "
                                    "--run to resume them in order")
    p.add_argument("--studies", default="genomes/replication",
                   help="folder of the full studies (default genomes/replication)")
    p.add_argument("--screen", default="genomes/screen",
                   help="folder of the screen (default genomes/screen)")
    p.add_argument("--run", action="store_true",
                   help="resume every unfinished study in the plan's order")
    p.add_argument("--study", default=None, choices=[s.key for s in PLAN], metavar="KEY",
                   help="with --run: only this study (" + "; ".join(s.key for s in PLAN) + ")")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local processes (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the status as JSON")
    p.set_defaults(func=run)


def _run_study(study, studies_root: Path, screen_root: Path, workers: int | None) -> None:
    from app.commands.screen import run_screen
    from app.executors import ProcessPoolRunExecutor
    from engine.evolution import RunError
    from engine.experiment import run_experiment
    from engine.plan import resolve

    if study.is_screen:
        run_screen(screen_root, study.runs, study.generations, workers)
        return
    if study.analysis:  # the TN-map boundary dimension of a finished study's champions
        from engine.plan import runs_finished
        from engine.study_dimension import DimensionBusyError, study_tn_dimension

        folder = studies_root / study.conditions().label()
        if not runs_finished(folder, study.kinds, study.runs):
            print(f"plan: {study.key} waits for the runs of {', '.join(study.kinds)} in "
                  f"{folder}", file=sys.stderr)
            return
        print(f"plan: {study.key} -> {folder} ({', '.join(study.kinds)})", file=sys.stderr,
              flush=True)
        try:
            study_tn_dimension(folder, kinds=list(study.kinds), threads=workers,
                               progress=lambda name: print(f"  tn-dimension: {name}",
                                                           file=sys.stderr, flush=True))
        except DimensionBusyError as e:
            raise CommandError(f"{study.key}: {e}") from None
        return
    label, overrides = resolve(study, screen_root)
    if label is None:
        print(f"plan: {study.key} waits for the screen to finish", file=sys.stderr)
        return
    print(f"plan: {study.key} -> {studies_root / label} ({', '.join(study.kinds)}; "
          f"{study.runs} runs x {study.generations} generations)", file=sys.stderr, flush=True)
    try:
        run_experiment(studies_root / label, study.runs, study.generations,
                       study.conditions(overrides), kinds=study.kinds,
                       executor=ProcessPoolRunExecutor(workers or os.cpu_count() or 1),
                       progress=lambda r: print(f"  {r['kind']} seed {r['seed']}: "
                                                f"{r['result']['goals_reevaluated_mean']:.1f} "
                                                "goals", file=sys.stderr, flush=True))
    except RunError as e:
        raise CommandError(f"{study.key}: {e}") from None


def run(args) -> int:
    """Print the plan's status (after running it, with --run); the exit status."""
    from engine.plan import PLAN, plan_markdown, plan_status

    studies_root, screen_root = Path(args.studies), Path(args.screen)
    if args.study and not args.run:
        raise UsageError("--study names the study that --run runs")
    if args.run:
        for study in PLAN:
            if args.study and study.key != args.study:
                continue
            row = next(r for r in plan_status(studies_root, screen_root)
                       if r["key"] == study.key)
            if row["state"] != "done":
                _run_study(study, studies_root, screen_root, args.workers)
    if not args.run and not studies_root.is_dir() and not screen_root.is_dir():
        # (relative defaults read from the working folder: elsewhere every study reads as
        # not started, which is true of that folder only)
        print(f"plan: no {studies_root} and no {screen_root} in {Path.cwd()}: every study "
              f"reads as not started here; run it from the project's folder or name the "
              f"folders with --studies and --screen", file=sys.stderr)
    rows = plan_status(studies_root, screen_root)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(plan_markdown(rows), end="")
    return 0
