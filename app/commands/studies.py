"""``ctrnn-lab studies SUMMARY...``: every study's result side by side with the paper's."""

from __future__ import annotations

import json
from pathlib import Path

from app.commands import CommandError


def register(sub) -> None:
    p = sub.add_parser("studies", help="compare finished studies (summary.json files or "
                                       "their folders) with the paper's figures")
    p.add_argument("paths", nargs="+", metavar="SUMMARY")
    p.set_defaults(func=run)


def run(args) -> int:
    from engine.experiment import comparison_markdown

    summaries = []
    for path in map(Path, args.paths):
        f = path / "summary.json" if path.is_dir() else path
        try:
            summaries.append(json.loads(f.read_text()))
        except (OSError, json.JSONDecodeError) as e:
            raise CommandError(f"cannot read {f}: {e}") from None
    print(comparison_markdown(summaries), end="")
    return 0
