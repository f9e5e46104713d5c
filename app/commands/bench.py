"""``ctrnn-lab bench``: how fast the engine runs trials, against its two references, and
(``--lab``) how fast the lab answers a user.

The measuring lives in ``app.bench.bench`` (and ``app.bench.bench_lab``); this command picks
the workloads, prints the table and writes the JSON report. The pymunk reference needs pymunk,
the ``bench`` extra; the lab's browser figures need Playwright and Debian's chromium.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from app.commands import CommandError, UsageError

PYMUNK_MISSING = ("the pymunk reference needs pymunk, which is not installed: "
                  "pip install 'ctrnn-lab[bench]' (in a checkout: pip install -e '.[bench]')")

DEFAULT_CHAMPION = "bottleneck-best.json"  # one of the shipped genomes


def register(sub) -> None:
    """Add ``bench`` and its options to the sub-command parsers ``sub``."""
    p = sub.add_parser(
        "bench", help="steps/s on 1 and all threads, vs the python and pymunk references",
        description="Evaluate a fixed-seed random population (and the shipped champion's, if "
                    "there is one) as in evolution, time it on 1 and all threads, run the same "
                    "trials through the interpreted engine and the pymunk reference, and time "
                    "compiling and loading the kernels in fresh processes.")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: 8 genomes, one repeat, ~1 s per reference")
    p.add_argument("--json", dest="json_file", metavar="FILE",
                   help="also write the report as one JSON object")
    p.add_argument("--genomes", type=int, default=None,
                   help="population size (default 80; --quick 8)")
    p.add_argument("--repeats", type=int, default=None,
                   help="timed evaluations per thread count, the best counts (default 7)")
    p.add_argument("--threads", type=int, default=None,
                   help="the 'all threads' figure uses this many (default: every numba thread)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random population (default 0)")
    p.add_argument("--champion", default=None, metavar="GENOME.json",
                   help=f"champion genome for the second workload (default: the shipped "
                        f"{DEFAULT_CHAMPION})")
    p.add_argument("--python-seconds", type=float, default=None,
                   help="time budget of the NUMBA_DISABLE_JIT reference (default 10 s)")
    p.add_argument("--pymunk-seconds", type=float, default=None,
                   help="time budget of the pymunk reference (default 8 s)")
    p.add_argument("--no-startup", action="store_true",
                   help="skip the compile / cache-load measurement in fresh processes")
    p.add_argument("--tn", action="store_true",
                   help="also time the TN-map questions on the champion: the 6-level "
                        "uncertainty exponent (target <= 5 min on 2 cores) and a 1001 x 1001 "
                        "TN map (target <= 60 s); several minutes (--quick: a 201 x 201 map "
                        "and 20 000 points a level)")
    p.add_argument("--lab", action="store_true",
                   help="also time the lab as a user meets it: ctrnn-lab serve on the shipped "
                        "genomes, API latency while a 101 x 101 map computes (target <= 20 ms) "
                        "and, in Debian's Chromium, a TN-map click to the first scene frame "
                        "(<= 300 ms) and the scene's frames/s at 1x (>= 30)")
    p.add_argument("--lab-only", action="store_true",
                   help="only the --lab figures (no engine benchmark; pymunk not needed)")
    p.set_defaults(func=run)


def _champion_path(arg: str | None) -> str | None:
    if arg is not None:
        if not Path(arg).exists():
            raise CommandError(f"{arg} does not exist")
        return arg
    from app.resources import shipped_genomes_dir

    cand = shipped_genomes_dir() / DEFAULT_CHAMPION
    return str(cand) if cand.exists() else None


def run(args) -> int:
    """Measure, print the table and write the JSON report; the exit status."""
    import numba

    from app.bench.bench import format_table, run_benchmark
    from app.bench.bench_lab import format_lab
    from engine.genome_file import GenomeFileError

    out = Path(args.json_file) if args.json_file else None
    if out is not None and not out.parent.exists():
        raise CommandError(f"folder {out.parent} does not exist")
    if args.lab_only:
        report = {"lab": _lab(args)}
        print("\n".join(format_lab(report["lab"])).lstrip("\n"))
        _write(out, report)
        return 0
    if importlib.util.find_spec("pymunk") is None:
        raise CommandError(PYMUNK_MISSING)
    for name in ("genomes", "repeats"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name} must be at least 1")
    if args.threads is not None and not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
        raise UsageError(f"--threads must be 1-{numba.config.NUMBA_NUM_THREADS}")
    champion = _champion_path(args.champion)
    if args.tn and champion is None:
        raise UsageError("--tn times the champion's TN map: give --champion GENOME.json")
    try:
        report = run_benchmark(
            quick=args.quick, size=args.genomes, repeats=args.repeats, seed=args.seed,
            threads=args.threads, champion=champion,
            python_budget_s=args.python_seconds, pymunk_budget_s=args.pymunk_seconds,
            startup=not args.no_startup, tn=args.tn, progress=lambda m: print(m, file=sys.stderr))
    except GenomeFileError as e:
        raise CommandError(str(e)) from None
    if args.lab:
        report["lab"] = _lab(args)
    print(format_table(report))
    if "lab" in report:
        print("\n".join(format_lab(report["lab"])))
    _write(out, report)
    return 0


def _lab(args) -> dict:
    """The --lab figures, on the shipped genomes (a lab that cannot start: a one-line error)."""
    from app.bench.bench_lab import LabBenchError, run_lab_bench
    from app.resources import shipped_genomes_dir

    try:
        return run_lab_bench(shipped_genomes_dir(), say=lambda m: print(m, file=sys.stderr))
    except LabBenchError as e:
        raise CommandError(f"the lab benchmark failed: {e}") from None


def _write(out: Path | None, report: dict) -> None:
    if out is not None:
        out.write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {out}", file=sys.stderr)
