"""The pre-registered plan of studies: fixed, resolved by the screen's rule, resumable."""

import json

import pytest

import engine.plan as plan
from engine.conditions import Conditions
from engine.screen import READINGS, reading_label


def test_the_plan_is_one_fixed_list_of_valid_studies():
    keys = [s.key for s in plan.PLAN]
    assert len(keys) == len(set(keys))
    for s in plan.PLAN:
        assert isinstance(s.conditions(), Conditions)  # every override is a real condition
        assert s.kinds and s.runs >= 1 and s.generations >= 1
    assert [s.screen_pick for s in plan.PLAN if s.screen_pick] == [1, 2]
    assert sum(s.is_screen for s in plan.PLAN) == 1
    # the 16-goal maze is confirmed whatever the screen shows, as the screen's rule says
    assert any(s.overrides == ("depth=4",) and s.kinds == ("bottleneck", "full")
               for s in plan.PLAN)


def test_screen_picks_wait_for_a_complete_screen_then_follow_its_rule(tmp_path):
    pick = next(s for s in plan.PLAN if s.screen_pick == 1)
    assert plan.resolve(pick, tmp_path) == (None, None)  # no screen table yet
    a, b = reading_label(READINGS[5]), reading_label(READINGS[2])
    table = {"complete": False, "confirm": ["depth=4"]}
    (tmp_path / "screen.json").write_text(json.dumps(table))
    assert plan.resolve(pick, tmp_path) == (None, None)  # incomplete: still waits
    table = {"complete": True, "confirm": [a, b, "depth=4"]}
    (tmp_path / "screen.json").write_text(json.dumps(table))
    assert plan.resolve(pick, tmp_path) == (a, tuple(READINGS[5]))
    second = next(s for s in plan.PLAN if s.screen_pick == 2)
    assert plan.resolve(second, tmp_path) == (b, tuple(READINGS[2]))
    (tmp_path / "screen.json").write_text("{torn")
    assert plan.resolve(pick, tmp_path) == (None, None)
    with pytest.raises(ValueError, match="not a reading"):
        plan.pick_overrides("gravity=2")


def test_status_counts_finished_and_checkpointed_runs(tmp_path):
    studies, screen = tmp_path / "studies", tmp_path / "screen"
    for name, files in (("bottleneck-01", ("champion.json",)), ("bottleneck-02",
                                                                 ("checkpoint.json",)),
                        ("full-01", ("checkpoint.json", "champion.json"))):
        d = studies / "depth=4" / name
        d.mkdir(parents=True)
        for f in files:
            (d / f).write_text("{}")
    rows = {r["key"]: r for r in plan.plan_status(studies, screen)}
    k = rows["depth=4"]["kinds_state"]
    assert k["bottleneck"] == {"finished": 1, "in_progress": 1, "planned": 20}
    assert k["full"] == {"finished": 1, "in_progress": 0, "planned": 20}
    assert rows["depth=4"]["state"] == "in progress" and rows["depth=4"]["finished"] == 2
    assert rows["screen pick 1"]["state"] == "waits for the screen"
    assert rows["screen"]["planned"] == len(READINGS) * 2 * 8
    assert rows["three levels"]["folder"] == str(studies / "depth=4")  # paired by seed
    table = plan.plan_markdown(list(rows.values()))
    assert ("| depth=4 | 9.5 | bottleneck, full | 20 x 200 | 2/40 (1 under way) | in progress |"
            in table)
    assert rows["depth=4"]["left"]["cpu_seconds_left"] is None  # no rate measured anywhere
    assert "| in progress | ? |" in table
    # checkpoints and no champion yet: under way, not "not started"
    (studies / "depth=4" / "full-01" / "champion.json").unlink()
    (studies / "depth=4" / "bottleneck-01" / "champion.json").unlink()
    (studies / "depth=4" / "bottleneck-01" / "checkpoint.json").write_text("{}")
    row = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]
    assert row["finished"] == 0 and row["under_way"] == 3 and row["state"] == "in progress"
    assert "| 0/40 (3 under way) | in progress |" in plan.plan_markdown([row])
    (studies / "depth=4").rename(studies / "gone")
    row = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]
    assert row["under_way"] == 0 and row["state"] == "not started"


def _history(run_dir, seconds):
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "history.jsonl").write_text(
        "".join(json.dumps({"generation": g, "seconds": s}) + "\n"
                for g, s in enumerate(seconds)))


def test_cpu_hours_left_come_from_the_rates_measured(tmp_path):
    studies, screen = tmp_path / "studies", tmp_path / "screen"
    # the default study: bottleneck at 2 s per generation (the median of three runs' means),
    # full at 3 s
    for seed, rate in ((1, 1.0), (2, 2.0), (3, 50.0)):
        _history(studies / "default" / f"bottleneck-{seed:02d}", [rate] * 200)
        (studies / "default" / f"bottleneck-{seed:02d}" / "champion.json").write_text("{}")
    _history(studies / "default" / "full-01", [3.0] * 200)
    # depth=4: one full run 50 generations in at 4 s per generation, measured there
    _history(studies / "depth=4" / "full-01", [4.0] * 50)
    rows = {r["key"]: r for r in plan.plan_status(studies, screen)}
    left = rows["depth=4"]["left"]
    # bottleneck: 20 runs x 200 generations at the default study's 2 s; full: 150 + 19 x 200
    # generations at the 4 s measured here
    assert left["generations_left"] == 4000 + 150 + 19 * 200
    assert left["cpu_seconds_left"] == pytest.approx(4000 * 2.0 + (150 + 3800) * 4.0)
    assert left["estimated_from"] == "default"
    # a kind no study has measured goes at the default study's bottleneck rate
    masked = rows["masked"]["left"]
    assert masked["cpu_seconds_left"] == pytest.approx(20 * 200 * 2.0)
    table = plan.plan_markdown(list(rows.values()))
    assert f"| {left['cpu_seconds_left'] / 3600:.1f}* |" in table
    assert "CPU-hours left: about" in table
    hours = sum(r["left"]["cpu_seconds_left"] for r in rows.values()
                if r.get("left", {}).get("cpu_seconds_left") is not None) / 3600
    assert f"or about {hours / 4:.1f} hours on this machine's 4 cores" in plan.plan_markdown(
        list(rows.values()), cores=4)
    # a generation during which the process was stopped (a paused study) is not work: its
    # wall time does not count, the rest of that run does
    _history(studies / "depth=4" / "full-01", [4.0] * 49 + [1641.0])
    paused = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]["left"]
    assert paused["cpu_seconds_left"] == pytest.approx(4000 * 2.0 + (150 + 3800) * 4.0)
    _history(studies / "depth=4" / "full-01", [4.0] * 40 + [8.0] * 10)  # slower, still work
    slower = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]["left"]
    assert slower["cpu_seconds_left"] == pytest.approx(4000 * 2.0 + (150 + 3800) * 4.8)
    # a torn history is no measurement
    (studies / "depth=4" / "full-01" / "history.jsonl").write_text("{torn")
    again = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]["left"]
    assert again["generations_left"] == 40 * 200


def test_a_study_the_screen_has_run_is_estimated_at_the_screens_rate(tmp_path):
    studies, screen = tmp_path / "studies", tmp_path / "screen"
    for kind, rate in (("bottleneck", 2.0), ("full", 3.0)):
        _history(studies / "default" / f"{kind}-01", [rate] * 200)
    # the screen's depth=4 reading: bottleneck measured at 7 s per generation, full not yet
    _history(screen / "depth=4" / "bottleneck-01", [7.0] * 100)
    _history(screen / "depth=4" / "full-01", [9.0] * 5)  # too few generations to count
    rows = {r["key"]: r for r in plan.plan_status(studies, screen)}
    left = rows["depth=4"]["left"]
    assert left["cpu_seconds_left"] == pytest.approx(4000 * 7.0 + 4000 * 3.0)
    assert left["estimated_from"] == "default"  # the least direct source used
    _history(screen / "depth=4" / "full-01", [9.0] * 100)
    rows = {r["key"]: r for r in plan.plan_status(studies, screen)}
    left = rows["depth=4"]["left"]
    assert left["cpu_seconds_left"] == pytest.approx(4000 * 7.0 + 4000 * 9.0)
    assert left["estimated_from"] == "screen"
    assert f"| {left['cpu_seconds_left'] / 3600:.1f}+ |" in plan.plan_markdown(list(rows.values()))
    # a rate measured in the study's own folder comes first
    _history(studies / "depth=4" / "full-01", [1.0] * 50)
    left = {r["key"]: r for r in plan.plan_status(studies, screen)}["depth=4"]["left"]
    assert left["cpu_seconds_left"] == pytest.approx(4000 * 7.0 + (150 + 3800) * 1.0)


@pytest.mark.slow
def test_plan_run_runs_a_study_as_experiment_would_and_then_reports_it(tmp_path, monkeypatch,
                                                                       capsys):
    from app.cli import main

    tiny = plan.PlannedStudy("tiny", "test", "one run of one generation", kinds=("full",),
                             overrides=("slip=0.1",), runs=1, generations=1)
    monkeypatch.setattr(plan, "PLAN", (tiny,))
    studies, screen = tmp_path / "studies", tmp_path / "screen"
    assert main(["plan", "--run", "--studies", str(studies), "--screen", str(screen),
                 "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "| tiny | test | full | 1 x 1 | 1/1 | done |" in out
    run = studies / "slip=0.1" / "full-01"
    assert (run / "champion.json").exists()
    config = json.loads((studies / "slip=0.1" / "experiment.json").read_text())
    assert config["generations"] == 1 and config["conditions"]["slip"] == 0.1
    stamp = (run / "champion.json").stat().st_mtime_ns
    assert main(["plan", "--run", "--studies", str(studies), "--screen", str(screen)]) == 0
    assert (run / "champion.json").stat().st_mtime_ns == stamp  # done: nothing runs again


def test_a_plan_read_where_there_are_no_studies_says_so(tmp_path, monkeypatch, capsys):
    """Run from another folder, the default folders are not there: the table is of nothing
    started, and the command says where it looked; no hours are made up."""
    from app.cli import main
    from engine.plan import PLAN

    monkeypatch.chdir(tmp_path)
    assert main(["plan"]) == 0
    out, err = capsys.readouterr()
    assert f"no genomes/replication and no genomes/screen in {tmp_path}" in err
    assert (f"CPU-hours left: unknown: none of the {len(PLAN)} studies has a rate to go by "
            "yet") in out
    assert "about 0.0" not in out
    assert list(tmp_path.iterdir()) == []  # and nothing written


def test_study_without_run_is_refused(capsys):
    from app.cli import main

    assert main(["plan", "--study", "depth=4"]) == 2
    assert "--study names the study that --run runs" in capsys.readouterr().err


def test_an_analysis_waits_for_its_study_then_runs_and_reports(tmp_path, monkeypatch, capsys):
    """The plan's TN-dimension entries: waiting while the study's champions are unfinished,
    then run by ``plan --run`` through engine.study_dimension (its estimate faked here by one
    made on an analytic map: the plan's part is the bookkeeping)."""
    from types import SimpleNamespace

    import numpy as np

    import engine.study_dimension as sd
    from app.cli import main
    from engine.genome import random_population
    from engine.genome_file import Genome, save_genome
    from engine.tn_dimension import uncertainty_exponent

    tiny = plan.PlannedStudy("dim", "test", "the dimension of two champions",
                             kinds=("bottleneck",), runs=2, analysis="tn-dimension")
    monkeypatch.setattr(plan, "PLAN", (tiny,))
    studies, screen = tmp_path / "studies", tmp_path / "screen"
    folder = studies / "default"
    bits = random_population("bottleneck", 2, np.random.default_rng(1))
    (folder / "bottleneck-01").mkdir(parents=True)
    save_genome(Genome("bottleneck", bits[0], Conditions()),
                folder / "bottleneck-01" / "champion.json")
    row = plan.plan_status(studies, screen)[0]
    assert row["state"] == "waits for its study" and row["planned"] == 2
    assert "| 2 champions per kind | 0/2 | waits for its study | ? |" in plan.plan_markdown([row])
    assert main(["plan", "--run", "--studies", str(studies), "--screen", str(screen)]) == 0
    assert "dim waits for the runs of bottleneck" in capsys.readouterr().err
    assert not (folder / "tn_dimension.json").exists()  # nothing estimated while it waits
    (folder / "bottleneck-02").mkdir()
    save_genome(Genome("bottleneck", bits[1], Conditions()),
                folder / "bottleneck-02" / "champion.json")
    assert plan.plan_status(studies, screen)[0]["state"] == "not started"

    line = uncertainty_exponent(lambda p: (p[:, 1] > 0.2).astype(np.int64), (0, 1, 0, 1),
                                max_points=2000).to_dict()
    calls = []

    def fake(params, conditions, **kw):
        calls.append(kw)
        return SimpleNamespace(to_dict=lambda: {**line, "trials": 1, "steps": 1,
                                                "seconds": 30.0, "cpu_seconds": 25.0})

    monkeypatch.setattr(sd, "tn_dimension", fake)
    assert main(["plan", "--run", "--studies", str(studies), "--screen", str(screen),
                 "--workers", "1"]) == 0
    assert len(calls) == 2 and calls[0]["max_points"] == sd.DEFAULT_MAX_POINTS
    assert "| dim | test | bottleneck | 2 champions per kind | 2/2 | done | 0 |" in \
        capsys.readouterr().out
    assert (folder / sd.DIMENSION_FILE).exists()
    # a broken champion file is reported by the status, which goes on
    (folder / "bottleneck-02" / "champion.json").write_text("{}")
    row = plan.plan_status(studies, screen)[0]
    assert row["state"].startswith("a champion is unreadable") and "bottleneck-02" in row["state"]


def test_an_analysis_is_estimated_at_the_cpu_time_its_estimates_kept():
    """Wall time x threads is only an upper bound (a low-priority estimate beside two studies
    took several times its CPU time): where any estimate kept its CPU seconds, those set the
    rate; only where none did, the wall time stands in."""
    old = {"seconds": 3000.0, "threads": 1}
    new = {"seconds": 900.0, "threads": 2, "cpu_seconds": 400.0}
    assert plan._estimate_cpu_seconds({"bottleneck": {"b1": old, "b2": dict(old)}}) == \
        [3000.0, 3000.0]
    assert plan._estimate_cpu_seconds({"bottleneck": {"b1": old, "b2": new},
                                       "full": {"f1": {**new, "cpu_seconds": 500.0}}}) == \
        [400.0, 500.0]
    assert plan._estimate_cpu_seconds({"bottleneck": {"b1": {**old, "cpu_seconds": None}}}) \
        == [3000.0]


def test_an_analysis_left_goes_at_each_networks_own_rate():
    """A network's champions left go at its own estimates' median CPU seconds (a three-level
    champion's trials are longer and more), a network not yet begun at the whole study's."""
    study = plan.PlannedStudy("T", "10.4", "t", kinds=("bottleneck", "full", "three-level"),
                              runs=4, analysis="tn-dimension")

    def est(cpu):
        return {"seconds": cpu, "threads": 2, "cpu_seconds": cpu}

    r = {"per_genome": {"bottleneck": {f"b{i}": est(100.0) for i in range(4)},
                        "full": {"f1": est(200.0), "f2": est(300.0), "f3": est(400.0)}},
         "kinds": {"bottleneck": {"estimated": 4}, "full": {"estimated": 3},
                   "three-level": {"estimated": 0}}}
    # full: 1 left at its median 300; three-level: 4 at the study's (upper) median, 100 of
    # [100 x 4, 200, 300, 400]
    assert plan._analysis_seconds_left(study, r) == 1 * 300.0 + 4 * 100.0
    r["per_genome"]["three-level"] = {"t1": est(1000.0)}
    r["kinds"]["three-level"]["estimated"] = 1
    assert plan._analysis_seconds_left(study, r) == 300.0 + 3 * 1000.0
    assert plan._analysis_seconds_left(study, {"per_genome": {}, "kinds": {}}) is None
