"""``ctrnn-lab screen``: the pre-registered screen of readings, one small paired study each."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from app.commands import CommandError
from app.commands.evolve import positive_int


def register(sub) -> None:
    """Add the ``screen`` sub-command."""
    from engine.screen import SCREEN_GENERATIONS, SCREEN_RUNS

    p = sub.add_parser("screen", help="every pre-registered reading as a small paired study, "
                                      "in one Holm-corrected table (resumable)")
    p.add_argument("--out", default="genomes/screen",
                   help="screen folder, one study each (default %(default)s)")
    p.add_argument("--runs", type=positive_int, default=SCREEN_RUNS,
                   help="paired runs per network kind and reading (default %(default)s)")
    p.add_argument("--generations", type=positive_int, default=SCREEN_GENERATIONS,
                   help="generations per run (default %(default)s)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local processes (default: one per core)")
    p.add_argument("--summarise-only", action="store_true",
                   help="run nothing: tabulate the readings finished so far")
    p.set_defaults(func=run)


def _summary(folder: Path) -> dict | None:
    from engine.evolution import RunError
    from engine.experiment import summarise_finished

    if not (folder / "experiment.json").exists():
        return None
    try:
        return summarise_finished(folder)
    except RunError:
        return None


def run_screen(out: Path, runs: int, generations: int, workers: int | None,
               summarise_only: bool = False) -> dict:
    """Run (or resume) each reading's study in turn, then write screen.json / screen.md;
    the screen's table (``engine.screen.screen_table``)."""
    from app.executors import ProcessPoolRunExecutor
    from engine.evolution import RunError
    from engine.experiment import run_experiment
    from engine.genome_file import atomic_write_text
    from engine.screen import (
        READINGS,
        reading_conditions,
        reading_label,
        screen_markdown,
        screen_table,
    )

    def write(summaries: dict) -> dict:
        table = screen_table(summaries)
        try:
            out.mkdir(parents=True, exist_ok=True)
            atomic_write_text(out / "screen.json", json.dumps(table, indent=1) + "\n")
            atomic_write_text(out / "screen.md", screen_markdown(table))
        except OSError as e:
            raise CommandError(f"cannot write the screen table into {out}: {e}") from None
        return table

    # every reading as it stands on disk, so that a table written before a reading is resumed
    # (or by a screen stopped part-way) keeps the rows it had: a reading not reached yet in
    # this invocation still shows its finished pairs
    if summarise_only and not out.is_dir():
        # (a screen begun elsewhere, or a typo: a table of nothing would say the screen is
        # not started, and leave an empty folder behind)
        raise CommandError(f"{out} holds no screen to tabulate: ctrnn-lab screen without "
                           f"--summarise-only starts one there")
    summaries = {reading_label(r): _summary(out / reading_label(r)) for r in READINGS}
    if summarise_only:
        return write(summaries)
    for reading in READINGS:
        label = reading_label(reading)
        folder = out / label
        print(f"screen: {label} ({runs} pairs x {generations} generations)",
              file=sys.stderr, flush=True)
        try:
            summaries[label] = run_experiment(
                folder, runs, generations, reading_conditions(reading),
                executor=ProcessPoolRunExecutor(workers or os.cpu_count() or 1),
                progress=lambda r: print(f"  {r['kind']} seed {r['seed']}: "
                                         f"{r['result']['goals_reevaluated_mean']:.1f} goals",
                                         file=sys.stderr, flush=True))
        except RunError as e:
            raise CommandError(f"{label}: {e}") from None
        write(summaries)  # after every reading: the table shows each one as it finishes
    return write(summaries)


def run(args) -> int:
    """Run (or resume) the screen and print its table; the exit status."""
    from engine.screen import screen_markdown

    table = run_screen(Path(args.out), args.runs, args.generations, args.workers,
                       args.summarise_only)
    print(screen_markdown(table), end="")
    return 0
