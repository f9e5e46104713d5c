"""``ctrnn-lab studies SUMMARY...``: every study's result side by side with the paper's.

With ``--figures`` it also writes each study's ``figures.html`` beside its ``summary.json``
(goals per run, every run's fitness curve, the time constants per neuron): the page is generated
from the study's ``summary.json`` and ``runs.json`` whenever it is asked for, so the shipped
studies in ``genomes/replication/`` do not track it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from app.commands import CommandError


def register(sub) -> None:
    """Add ``studies`` and its options to the sub-command parsers ``sub``."""
    p = sub.add_parser("studies", help="compare finished studies (summary.json files or "
                                       "their folders) with the paper's figures")
    p.add_argument("paths", nargs="+", metavar="SUMMARY")
    p.add_argument("--figures", action="store_true",
                   help="also write each study's figures (goals per run, fitness curves, time "
                        "constants per neuron) to figures.html beside its summary.json")
    p.add_argument("--claims", action="store_true",
                   help="also judge every claim on every champion (noise off; cached in each "
                        "study's claims.json) and print, per study and network, how many "
                        "champions each claim holds for")
    p.add_argument("--threads", type=int, default=None, help="numba threads for --claims")
    p.set_defaults(func=run)


def _read_json(f: Path):
    try:
        return json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CommandError(f"cannot read {f}: {e}") from None


def run(args) -> int:
    """Print the comparison table (and write the figures); the exit status."""
    from engine.experiment import comparison_markdown

    studies = []
    for path in map(Path, args.paths):
        f = path / "summary.json" if path.is_dir() else path
        studies.append((f.parent, _read_json(f)))
    if args.figures:  # every study's runs are read before anything is written
        from app.commands.experiment import write_outputs

        for folder, _ in studies:
            _read_json(folder / "runs.json")
        for folder, summary in studies:
            write_outputs(folder, summary)
            print(f"wrote {folder / 'figures.html'}", file=sys.stderr)
    from engine.experiment import with_pairs

    complete = []
    for folder, summary in studies:
        runs = folder / "runs.json"
        complete.append(with_pairs(summary, _read_json(runs)) if runs.exists() else summary)
    print(comparison_markdown(complete), end="")
    if args.claims:
        from engine.study_claims import fractions_markdown, study_claims

        claims = {}
        for folder, summary in studies:
            claims[summary["condition_label"]] = study_claims(
                folder, threads=args.threads,
                progress=lambda name: print(f"claims: {name}", file=sys.stderr, flush=True))
        print()
        print(fractions_markdown(claims), end="")
    return 0
