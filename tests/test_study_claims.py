"""Claim fractions over a study's champions, cached per champion set."""

import json

import pytest

from engine.experiment import run_experiment


@pytest.mark.slow
def test_study_claims_count_champions_and_cache(tmp_path, monkeypatch):
    from engine.study_claims import CLAIMS_FILE, fractions_markdown, study_claims

    out = tmp_path / "s"
    run_experiment(out, runs=3, generations=1)
    run_experiment(out, runs=3, generations=1, kinds=["full11"])
    c = study_claims(out, threads=1)
    for kind in ("bottleneck", "full"):
        f = c["fractions"][kind]
        assert f["motor_fast"]["genomes"] == 3
        assert 0 <= f["motor_fast"]["held"] <= f["motor_fast"]["testable"] <= 3
        held = sum(bool(c["per_genome"][kind][f"{kind}-{s:02d}"]["motor_fast"]["holds"])
                   for s in (1, 2, 3))
        assert f["motor_fast"]["held"] == held
    assert c["fractions"]["full"]["bn_regions"]["testable"] == 0  # no levels: not testable
    keys = {x["key"] for x in c["study_claims"]}
    assert {"bottleneck_beats_full", "learning_faster", "tau_motor_selected_fast",
            "motor_memoryless", "interference", "interference_full11"} <= keys
    same = next(x for x in c["study_claims"] if x["key"] == "interference_full11")
    assert same["values"]["n"] == 3
    stamp = (out / CLAIMS_FILE).stat().st_mtime_ns
    assert study_claims(out) == json.loads((out / CLAIMS_FILE).read_text())
    assert (out / CLAIMS_FILE).stat().st_mtime_ns == stamp  # served from the cache
    # a cache made before a study-level claim existed gains it without analysing a champion
    import engine.study_claims as sc

    old = dict(c, study_claims_version=1,
               study_claims=[x for x in c["study_claims"] if x["key"] != "interference_full11"])
    (out / CLAIMS_FILE).write_text(json.dumps(old))
    monkeypatch.setattr(sc, "analyse_genome", lambda *a, **k: pytest.fail("analysed again"))
    again = sc.study_claims(out)
    assert again["study_claims"] == c["study_claims"]
    assert again["per_genome"] == c["per_genome"]
    table = fractions_markdown({"default": c})
    assert "| motor_fast |" in table and "| bottleneck_beats_full |" in table
    # the paper's figure stands beside the study claims too
    assert "| bottleneck_beats_full | 5.1 vs 2.3, p = 0.015 |" in table
    assert "| tn_largest_full | stated (20 runs) |" in table

    # the study's summary carries the fractions once they are judged, and keeps them when
    # the study is summarised again; a new champion makes them stale, and they go
    summary = json.loads((out / "summary.json").read_text())
    assert summary["claims"]["fractions"] == c["fractions"]
    md = (out / "summary.md").read_text()
    assert "How common is each finding" in md and "| motor_fast |" in md
    from engine.experiment import summarise_finished

    assert summarise_finished(out)["claims"]["fractions"] == c["fractions"]
    assert "| motor_fast |" in (out / "summary.md").read_text()
    monkeypatch.undo()
    run_experiment(out, runs=4, generations=1)
    assert "claims" not in json.loads((out / "summary.json").read_text())
    assert "How common is each finding" not in (out / "summary.md").read_text()


def test_holders_list_the_champions_each_claim_holds_for_by_run_name():
    from engine.study_claims import holders_markdown

    claims = {"default": {"per_genome": {
        "bottleneck": {
            "bottleneck-02": {"bn_regions": {"holds": True}, "motor_fast": {"holds": False}},
            "bottleneck-01": {"bn_regions": {"holds": True}, "motor_fast": {"holds": None}},
            "bottleneck-03": {"bn_regions": {"holds": False}, "motor_fast": {"holds": False}}},
        "full": {"full-01": {"bn_regions": {"holds": None}, "motor_fast": {"holds": True}}}}}}
    table = holders_markdown(claims)
    assert "| default | bottleneck | bn_regions | bottleneck-01, bottleneck-02 | 2/3 |" in table
    assert "| default | bottleneck | motor_fast | none | 0/2 |" in table  # one not testable
    assert "| default | full | motor_fast | full-01 | 1/1 |" in table
    assert "| full | bn_regions |" not in table  # testable for no champion: no row


def test_per_champion_goes_with_claims(capsys):
    from app.cli import main

    assert main(["studies", "genomes/replication/default", "--per-champion"]) == 2
    assert "--per-champion goes with --claims" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--threads", "1"], "--threads goes with --claims or --tn-dimension"),
    (["--claims", "--threads", "0"], "threads must be 1-"),
    (["--claims", "--threads", "999"], "threads must be 1-"),  # refused though all is cached
])
def test_threads_are_checked_before_anything_runs(argv, message, capsys):
    from app.cli import main

    assert main(["studies", "genomes/replication/default", *argv]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.out == ""


def test_claims_judge_only_the_runs_the_last_summary_covers(tmp_path):
    """A kind being added to a study run by run (masked on the default study) is not judged
    until the study is summarised again: its claims never appear apart from its goals."""
    import shutil
    from pathlib import Path

    from engine.study_claims import _champions

    root = Path(__file__).resolve().parents[1] / "genomes"
    for name, src in (("bottleneck-01", "bottleneck-best.json"),
                      ("bottleneck-02", "bottleneck-best.json"),
                      ("full-01", "full-best.json")):
        (tmp_path / name).mkdir()
        shutil.copy(root / src, tmp_path / name / "champion.json")
    # no summary yet: every champion counts (a folder of champions, or a study cut short)
    assert {k: [n for n, _ in v] for k, v in _champions(tmp_path).items()} == {
        "bottleneck": ["bottleneck-01", "bottleneck-02"], "full": ["full-01"]}
    (tmp_path / "runs.json").write_text(json.dumps(
        [{"kind": "bottleneck", "seed": 1}, {"kind": "full", "seed": 1}]))
    assert {k: [n for n, _ in v] for k, v in _champions(tmp_path).items()} == {
        "bottleneck": ["bottleneck-01"], "full": ["full-01"]}
