"""``ctrnn-lab bench`` and its helpers in ``app.bench``: engine speed beside its references."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest


@pytest.mark.slow
def test_bench_quick_writes_every_figure(root, tmp_path):
    out = tmp_path / "bench.json"
    res = subprocess.run([sys.executable, "-m", "app.cli", "bench", "--quick", "--json",
                          str(out)], cwd=root, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "steps/s, 1 thread" in res.stdout
    report = json.loads(out.read_text())
    keys = ("steps_per_s_1_thread", "steps_per_s_all_threads", "thread_speedup",
            "generation_s", "python_reference_steps_per_s", "pymunk_reference_steps_per_s",
            "speedup_vs_python", "speedup_vs_pymunk", "compile_s", "cache_load_s")
    for key in keys + ("threads",):
        assert key in report, key
    for key in keys:
        assert isinstance(report[key], float) and report[key] > 0, key
    random = report["workloads"]["random"]
    for key in keys[:-2]:
        assert random[key] == report[key]
    # the interpreted engine ran the very same trials to the very same results
    assert random["python_reference_jit_disabled"] is True
    assert random["python_reference_identical"] == 1.0
    assert random["trials"] == 8 * 24
    if (root / "genomes" / "bottleneck-best.json").exists():
        assert report["workloads"]["champion"]["steps_per_s_1_thread"] > 0
        assert report["tn_map"]["tn_map_21_s"] > 0 and report["tn_map"]["tn_map_51_s"] > 0
        sc = report["step_components"]
        assert sc["replay_identical"] is True and sc["trials"] == 50
        assert set(sc["ns"]) == {"sense", "network", "motion", "commands", "rest"}
        assert "network step" in res.stdout and "of which 11 sigmoids" in res.stdout


def test_step_components_time_the_recorded_states_of_real_trials(root):
    """The drivers run the states the trials passed through: each network step from its
    recorded start gives the next recorded state, the motion replay ends every trial as it
    ended, and the parts are measured over as many steps as the trials ran."""
    from engine.analysis import tn_points
    from engine.genome_file import load_genome
    from engine.step_costs import _record, step_components

    g = load_genome(root / "genomes" / "bottleneck-best.json")
    rec, g0s, _ = _record(g, 9, 2000)
    ref = tn_points(g.params, g0s[:, list(g.params.topology.task)], g.conditions, threads=1)
    assert np.array_equal(rec["len"], ref.steps)  # the recorded trials are the map's own
    assert rec["gamma"].shape == (int(ref.steps.sum()), 11)
    sc = step_components(g, cells=9, rounds=1)
    assert sc["replay_identical"] is True and sc["steps"] == int(ref.steps.sum())


def test_reference_timing_is_best_of_rounds_over_the_same_trials():
    from app.bench.bench import best_of_rounds

    calls = []

    def run(k):
        calls.append(int(k))
        time.sleep(0.002)
        return (int(k) % 3, int(k))

    order = np.array([5, 1, 4, 2, 8, 7, 3, 6] * 50)
    out = best_of_rounds(order, 0.04, 4, run)
    n = len(out["trials"])
    assert 1 <= n < len(order) and out["trials"] == [int(k) for k in order[:n]]
    assert calls == out["trials"] * 4  # rounds 2-4 repeat round 1's trials exactly
    assert out["results"] == [(k % 3, k) for k in out["trials"]]
    # the first round picks the trials (and warms caches); the best of the others counts
    assert len(out["rounds_s"]) == 4 and out["seconds"] == min(out["rounds_s"][1:])
    assert best_of_rounds(order, 0.01, 1, run)["seconds"] > 0
    flaky = iter(range(10**6))
    with pytest.raises(RuntimeError, match="another result"):
        best_of_rounds(order, 0.01, 2, lambda k: next(flaky))


def test_bench_without_pymunk_says_how_to_install_it(monkeypatch, capsys):
    from app.cli import main

    monkeypatch.setitem(sys.modules, "pymunk", None)  # as if it were not installed
    assert main(["bench", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "pymunk" in err and "pip install 'ctrnn-lab[bench]'" in err


def test_tn_questions_are_timed_and_printed_beside_their_targets(root):
    from app.bench.bench import format_tn_questions
    from app.bench.bench_tn import bench_tn_dimension

    shipped = root / "genomes" / "bottleneck-best.json"
    report = bench_tn_dimension(shipped, max_points=1500, map_grid=21, threads=1)
    d, m = report["tn_dimension"], report["tn_map"]
    assert d["trials"] > 0 and d["steps"] >= d["trials"] and d["levels"] == 6
    assert d["met"] is None  # the 5-minute target is for the default cap only
    assert m["trials"] == 21 * 21 and m["met"] is None and m["steps_per_s_needed"] is None
    lines = format_tn_questions(report)
    assert lines[0].startswith("uncertainty exponent of bottleneck-best (s)")
    assert "no target at this cap" in lines[0] and "1,500 points a level" in lines[0]
    assert lines[1].startswith("TN map 21 x 21 (s)") and "no target at this grid" in lines[1]
    # the 1001 x 1001 map is judged against its 60 s target and says the rate it needs
    big = dict(m, grid=1001, target_s=60.0, steps_per_s_needed=m["steps"] / 60.0,
               met=False)
    line = format_tn_questions(dict(report, tn_map=big))[1]
    assert "target <= 60: NOT met" in line and "M needed" in line


def test_bench_tn_needs_a_champion(monkeypatch, capsys, tmp_path):
    from app.cli import main

    monkeypatch.setattr("app.commands.bench._champion_path", lambda arg: None)
    assert main(["bench", "--quick", "--tn"]) == 2
    assert "--tn times the champion's TN map" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.browser
def test_bench_lab_measures_the_real_server_and_browser(root, tmp_path):
    """``ctrnn-lab bench --lab-only``: the shipped genomes served, 60 API answers while a map
    computes, three TN-map clicks in Chromium each followed by scene frames, the replay still
    playing while frames are counted, and the server stopped cleanly. Figures, not bounds:
    nothing here asserts how long anything took."""
    out = tmp_path / "lab.json"
    res = subprocess.run([sys.executable, "-m", "app.cli", "bench", "--lab-only", "--json",
                          str(out)], cwd=root, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    lab = json.loads(out.read_text())["lab"]
    assert "browser_skipped" not in lab, lab  # CI installs Playwright and Debian's chromium
    assert lab["api_samples"] == 60 and lab["map_running_throughout"], lab
    assert len(lab["click_to_frame_ms"]) == 3 and min(lab["click_to_frame_ms"]) > 0
    assert lab["frames_counted"] > 0 and lab["replay_status_after"] == "playing", lab
    assert lab["serve_exit_status"] == 0
    assert "click on a TN cell -> first scene frame" in res.stdout
    assert "target <= 300 ms" in res.stdout and "target <= 20 ms" in res.stdout


def test_bench_lab_without_a_browser_says_why(monkeypatch):
    from app.bench import bench_lab

    assert "is missing" in bench_lab.browser_missing("/nowhere/chromium")
    monkeypatch.setattr("importlib.util.find_spec", lambda name: None)
    assert "Playwright is not installed" in bench_lab.browser_missing()


def test_startup_figure_includes_the_maps_lanes_kernel(monkeypatch):
    """The compile figure's first map has at least LANES trials of one genome, so that it
    compiles (and times) the lanes kernel that every map runs, not only the one-trial one."""
    import engine.kernels as K
    from app.bench import bench
    from engine.genome import decode, random_population

    calls = []
    real = K.run_batch_lanes
    monkeypatch.setattr(K, "run_batch_lanes", lambda *a: (calls.append(a[4].shape[0]), real(*a)))
    map_part = bench._STARTUP.split("t3 = time.perf_counter()", 1)[1].split("t4 =", 1)[0]
    bits = random_population("bottleneck", 2, np.random.default_rng(0))
    exec(map_part, {"decode": decode, "bits": bits})
    assert calls and calls[0] >= K.LANES
