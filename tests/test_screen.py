"""The pre-registered screen: its list, Holm's correction and the rule that picks full studies."""

import pytest

from engine.screen import (
    ALWAYS_CONFIRMED,
    READINGS,
    holm,
    reading_label,
    screen_findings,
    screen_markdown,
    screen_table,
)


def test_the_list_is_the_pre_registered_one():
    labels = [reading_label(r) for r in READINGS]
    assert labels == ["default", "f_oa_norm=steps_run", "motor_noise_schedule=always",
                      "weight_grid=zero", "sensor_noise=0.2", "sensor_noise=0.3",
                      "dt_ms=64,slip=0.1", "corridor_width_mm=120", "net_substeps=3",
                      "segment_lengths_mm=675:900:600:375", "depth=4", "net_substeps=10"]


def test_holm():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, None, 0.01]) == [pytest.approx(0.5), None, pytest.approx(0.02)]
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # monotone, capped at 1
    assert holm([0.2, 0.01, 0.04]) == pytest.approx([0.2, 0.03, 0.08])


def _summary(diff, p):
    return {"runs": 8, "generations": 100, "pairs_finished": 8, "pairs_planned": 8,
            "kinds": {"bottleneck": {"goals_reevaluated": {"mean": 4.0 + diff}},
                      "full": {"goals_reevaluated": {"mean": 4.0}}},
            "pairs": {"bottleneck-full": {"goals_reevaluated": {
                "mean": diff, "ci95": [diff - 1, diff + 1], "p": p}}}}


def test_the_two_largest_differences_and_depth4_go_to_full_studies():
    labels = [reading_label(r) for r in READINGS]
    diffs = dict(zip(labels, [0.0, 0.1, -0.5, 0.3, 0.9, 0.2, -0.1, 0.0, 0.4, 0.05, 2.0, 0.6]))
    table = screen_table({k: _summary(d, 0.2) for k, d in diffs.items()})
    # depth=4 has the largest difference but is studied anyway: the next two are chosen
    assert table["complete"]
    assert table["confirm"] == ["sensor_noise=0.2", "net_substeps=10"] + list(ALWAYS_CONFIRMED)
    assert all(r["p_holm"] == pytest.approx(1.0) for r in table["rows"])
    assert "Full 20 x 200 studies" in screen_markdown(table)


def test_an_incomplete_screen_chooses_nothing_but_depth4():
    labels = [reading_label(r) for r in READINGS]
    table = screen_table({labels[0]: _summary(0.0, 0.5)})
    assert not table["complete"] and table["confirm"] == list(ALWAYS_CONFIRMED)
    assert "not run yet" in screen_markdown(table)
    # the interim Holm p says over how many readings it is
    assert table["holm_over"] == 1
    assert (f"the Holm p is over the 1 readings finished so far, not yet over all "
            f"{len(READINGS)}") in screen_markdown(table)


@pytest.mark.slow
def test_screen_command_runs_each_reading_and_writes_its_table(tmp_path, monkeypatch, capsys):
    import json

    import engine.screen as screen
    from app.cli import main

    monkeypatch.setattr(screen, "READINGS", ((), ("slip=0.1",)))
    args = ["screen", "--out", str(tmp_path), "--runs", "1", "--generations", "1",
            "--workers", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "| default | 1 x 1 |" in out and "| slip=0.1 | 1 x 1 |" in out
    table = json.loads((tmp_path / "screen.json").read_text())
    assert table["complete"] and [r["label"] for r in table["rows"]] == ["default", "slip=0.1"]
    assert (tmp_path / "slip=0.1" / "bottleneck-01" / "champion.json").exists()
    assert (tmp_path / "screen.md").read_text() == out


def test_summarise_only_on_no_screen_says_so_and_writes_nothing(tmp_path, capsys):
    from app.cli import main

    missing = tmp_path / "genomes" / "screen"
    assert main(["screen", "--out", str(missing), "--summarise-only"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ctrnn-lab screen: error: ") and "holds no screen" in err
    assert not (tmp_path / "genomes").exists()


def test_a_screen_stopped_part_way_keeps_the_rows_it_had(tmp_path, monkeypatch):
    """A resumed screen writes its table before it reaches each reading: a reading it has not
    reached yet (or the one it stopped in) keeps the pairs that have finished on disk, rather
    than showing "not run yet" until this invocation gets there."""
    import json

    import engine.experiment as experiment
    import engine.screen as screen
    from app.cli import main

    monkeypatch.setattr(screen, "READINGS", ((), ("slip=0.1",)))
    args = ["screen", "--out", str(tmp_path), "--runs", "1", "--generations", "1",
            "--workers", "1"]
    assert main(args) == 0
    before = json.loads((tmp_path / "screen.json").read_text())["rows"]
    assert [r["finished"] for r in before] == [True, True]

    # the same screen resumed, stopped in its second reading: the table written after the
    # first must still show the second reading's finished pair
    real = experiment.run_experiment

    def stops_in_slip(folder, *a, **k):
        if folder.name == "slip=0.1":
            raise experiment.RunError("stopped")
        return real(folder, *a, **k)

    monkeypatch.setattr(experiment, "run_experiment", stops_in_slip)
    assert main(args) != 0
    rows = json.loads((tmp_path / "screen.json").read_text())["rows"]
    assert [r["label"] for r in rows] == ["default", "slip=0.1"]
    assert [r.get("pairs") for r in rows] == [1, 1]
    assert rows[1]["difference"] == before[1]["difference"]


def test_the_screen_says_what_its_finished_readings_show():
    def row(label, d, lo, hi, p, q):
        return {"label": label, "finished": True, "pairs": 8, "generations": 100,
                "bottleneck": 3.0 + d, "full": 3.0, "difference": d, "ci95": [lo, hi],
                "p": p, "p_holm": q}

    table = {"rows": [row("default", 0.3, -1.0, 1.6, 0.57, 1.0),
                      row("slip=0.1", -0.8, -2.4, 0.8, 0.28, 1.0),
                      {"label": "depth=4", "finished": False}], "complete": False,
             "holm_over": 2}
    text = screen_findings(table)
    assert text.startswith("2 of 3 readings finished.")
    assert "ahead in 1 (default +0.30, p 0.57) and behind in 1 (-0.80 to -0.80)" in text
    assert "No 95 % interval excludes 0; every Holm p is 1." in text
    assert text in screen_markdown(table)
    table["rows"][1] = row("slip=0.1", -1.5, -2.4, -0.6, 0.004, 0.008)
    text = screen_findings(table)
    assert "intervals that exclude 0: slip=0.1 -1.50, p 0.004" in text
    assert "the smallest Holm p is 0.008 (slip=0.1)" in text
    assert screen_findings({"rows": [{"label": "default", "finished": False}]}) == ""
