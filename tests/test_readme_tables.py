"""The README's study tables are the shipped studies' own output, not copies that can drift."""

import re
from pathlib import Path

from engine.experiment import comparison_markdown, with_pairs
from engine.study_claims import fractions_markdown, study_claims

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ["default", "dt_ms=64", "slip=0.1", "sensor_noise=0.1"]


def _block(name: str) -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(rf"<!-- {name} -->\n(.*?)<!-- /{name} -->", text, flags=re.S)
    assert m, f"README has no {name} block"
    return m.group(1)


def test_studies_table_is_the_studies_output():
    import json

    summaries = []
    for s in STUDIES:
        folder = ROOT / "genomes" / "replication" / s
        summary = json.loads((folder / "summary.json").read_text())
        summaries.append(with_pairs(summary, json.loads((folder / "runs.json").read_text())))
    assert _block("studies-table") == comparison_markdown(summaries)


def test_claims_table_is_the_cached_study_claims():
    claims = {}
    for s in STUDIES:
        folder = ROOT / "genomes" / "replication" / s
        before = (folder / "claims.json").stat().st_mtime_ns
        claims[s] = study_claims(folder)
        # the cache is valid for the shipped champions: nothing was recomputed
        assert (folder / "claims.json").stat().st_mtime_ns == before
    assert _block("claims-table") == fractions_markdown(claims)
