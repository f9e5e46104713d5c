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

from app.commands import CommandError, UsageError


def register(sub) -> None:
    """Add ``studies`` and its options to the sub-command parsers ``sub``."""
    p = sub.add_parser("studies", help="compare finished studies (summary.json files or "
                                       "their folders) with the paper's figures")
    p.add_argument("paths", nargs="+", metavar="SUMMARY")
    p.add_argument("--figures", action="store_true",
                   help="also write each study's figures (goals per run, fitness curves, time "
                        "constants per neuron, and the champions' TN-map dimensions where "
                        "they are estimated) to figures.html beside its summary.json")
    p.add_argument("--claims", action="store_true",
                   help="also judge every claim on every champion (noise off; cached in each "
                        "study's claims.json) and print, per study and network, how many "
                        "champions each claim holds for")
    p.add_argument("--per-champion", action="store_true",
                   help="with --claims: also list, per claim, the champions it holds for, by "
                        "run name (open them in the lab: ctrnn-lab serve --genome-dir STUDY)")
    p.add_argument("--tn-dimension", action="store_true",
                   help="also estimate every champion's TN-map boundary dimension (the "
                        "settings of ctrnn-lab tn-dimension; minutes per champion, cached "
                        "after each in the study's tn_dimension.json, so it resumes) and print "
                        "its distribution per study and network, with paired differences")
    p.add_argument("--kinds", default=None, metavar="KIND,KIND",
                   help="with --tn-dimension: only these network kinds (default: every kind "
                        "the folders hold)")
    p.add_argument("--cached", action="store_true",
                   help="with --tn-dimension: report the champions estimated so far and "
                        "estimate none (no trial runs)")
    p.add_argument("--threads", type=int, default=None,
                   help="numba threads for --claims and --tn-dimension (default: all)")
    p.set_defaults(func=run)


def _read_json(f: Path):
    try:
        return json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CommandError(f"cannot read {f}: {e}") from None


def _read_summary(f: Path) -> dict:
    """A study's summary.json, or a CommandError saying it is not one (rather than a
    traceback from deep inside the table it feeds)."""
    from engine.study_stats import comparison_markdown

    summary = _read_json(f)
    try:
        comparison_markdown([summary])  # every field the table reads, of the types it needs
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise CommandError(f"{f} is not a study summary as ctrnn-lab experiment writes it "
                           f"({type(e).__name__}: {e})") from None
    return summary


def _kinds(text: str | None) -> list[str] | None:
    from engine.network import NETWORK_KINDS

    if not text:
        return None
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in NETWORK_KINDS]
    if bad or not kinds:
        raise UsageError(f"unknown network kind {bad[0] if bad else text!r} (known: "
                         f"{', '.join(NETWORK_KINDS)})")
    return kinds


def _names(studies: list[tuple[Path, dict]]) -> list[str]:
    """A column name per study: its condition label, or where two studies share one (the
    default study and the screen's default reading), its folder, so that neither hides the
    other."""
    labels = [str(summary.get("condition_label", folder.name)) for folder, summary in studies]
    return [label if labels.count(label) == 1 else f"{label} ({folder})"
            for label, (folder, _) in zip(labels, studies)]


def run(args) -> int:
    """Print the comparison table (and write the figures); the exit status."""
    from engine.study_measures import beyond_markdown
    from engine.study_stats import comparison_markdown

    kinds = _kinds(args.kinds)
    if args.cached and not args.tn_dimension:
        raise UsageError("--cached goes with --tn-dimension")
    if args.kinds is not None and not args.tn_dimension:
        raise UsageError("--kinds goes with --tn-dimension (the networks whose champions' "
                         "TN-map dimensions are estimated); the studies table shows every "
                         "network")
    if args.per_champion and not args.claims:
        raise UsageError("--per-champion goes with --claims")
    if args.threads is not None:
        if not (args.claims or args.tn_dimension):
            raise UsageError("--threads goes with --claims or --tn-dimension (the studies "
                             "table is read from the studies' files; nothing runs)")
        from engine.trial import resolve_threads

        try:  # checked before anything is read or run, even where the results are cached
            resolve_threads(args.threads)
        except ValueError as e:
            raise CommandError(str(e)) from None
    studies = []
    for path in map(Path, args.paths):
        f = path / "summary.json" if path.is_dir() else path
        studies.append((f.parent, _read_summary(f)))
    names = _names(studies)
    if args.figures:  # every study's runs are read before anything is run or written
        for folder, _ in studies:
            _read_json(folder / "runs.json")
    from engine.study_stats import with_pairs

    complete = []
    for folder, summary in studies:
        runs = folder / "runs.json"
        complete.append(with_pairs(summary, _read_json(runs)) if runs.exists() else summary)
    print(comparison_markdown(complete), end="")
    beyond = beyond_markdown(complete)
    if beyond:  # the graph and adaptation measures (MODEL.md section 10)
        print()
        print(beyond, end="")
    if args.claims:
        from engine.study_claims import fractions_markdown, study_claims

        claims = {}
        for (folder, _), name in zip(studies, names):
            claims[name] = study_claims(
                folder, threads=args.threads,
                progress=lambda name: print(f"claims: {name}", file=sys.stderr, flush=True))
        print()
        print(fractions_markdown(claims), end="")
        if args.per_champion:
            from engine.study_claims import holders_markdown

            print()
            print(holders_markdown(claims), end="")
    if args.tn_dimension:
        from engine.study_dimension import (
            DimensionBusyError,
            dimension_markdown,
            study_tn_dimension,
        )

        dims = {}
        for (folder, _), name in zip(studies, names):
            try:
                dims[name] = study_tn_dimension(
                    folder, kinds=kinds, threads=args.threads, estimate=not args.cached,
                    progress=lambda name: print(f"tn-dimension: {name}", file=sys.stderr,
                                                flush=True))
            except DimensionBusyError as e:
                raise CommandError(str(e)) from None
        print()
        print(dimension_markdown(dims), end="")
    if args.figures:  # last: the figures draw the TN dimensions just estimated
        from app.commands.experiment import write_outputs

        for folder, summary in studies:
            write_outputs(folder, summary)
            print(f"wrote {folder / 'figures.html'}", file=sys.stderr)
    return 0
