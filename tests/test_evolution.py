"""Evolution runs: motor-noise schedule, kill -9 and resume, conditions, bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from engine.conditions import Conditions
from engine.evaluate import session_outcomes
from engine.evolution import EvolutionRun, RunConfig, RunError
from engine.genome_file import load_genome
from engine.trial import run_trial


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def _strip(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


@pytest.mark.slow
def test_motor_noise_switches_off_after_first_goal_generation_and_stays_off(tmp_path):
    cfg = RunConfig("bottleneck", 12, 2)
    run = EvolutionRun(cfg, tmp_path / "r", threads=2)
    switch = None
    while not run.finished and switch is None:
        rep = run.step()
        if rep.best_f_goal >= 20:
            switch = rep.generation
    assert switch is not None, "no goal within 12 generations"
    assert all(h["motor_noise"] for h in run.history[:switch + 1])
    assert run.motor_noise is False
    # across a resume the state stays off
    resumed = EvolutionRun(cfg, tmp_path / "r", resume=True, threads=1)
    assert resumed.motor_noise is False and resumed.generation == switch + 1
    rep = resumed.step()
    assert rep.motor_noise is False
    # a later generation with F_goal < 20 does not switch noise back on
    while not resumed.finished:
        assert resumed.step().motor_noise is False


@pytest.mark.slow
def test_kill_and_resume_is_bit_identical(tmp_path):
    ref = tmp_path / "ref"
    r = cli("evolve", "--net", "bottleneck", "--generations", "6", "--seed", "4", "--out",
            str(ref), "--quiet")
    assert r.returncode == 0, r.stderr
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "evolve", "--net", "bottleneck",
                             "--generations", "6", "--seed", "4", "--out", str(killed),
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = killed / "checkpoint.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if ck.exists():
            try:
                if json.loads(ck.read_text())["body"]["next_generation"] >= 3:
                    break
            except (json.JSONDecodeError, KeyError):
                pass
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "champion.json").exists()
    r = cli("evolve", "--net", "bottleneck", "--generations", "6", "--seed", "4", "--out",
            str(killed), "--resume", "--quiet")
    assert r.returncode == 0, r.stderr
    h_ref = [json.loads(x) for x in (ref / "history.jsonl").read_text().splitlines()]
    h_kill = [json.loads(x) for x in (killed / "history.jsonl").read_text().splitlines()]
    assert _strip(h_ref) == _strip(h_kill)
    a, b = load_genome(ref / "champion.json"), load_genome(killed / "champion.json")
    assert np.array_equal(a.bits, b.bits)
    ra = {k: v for k, v in a.result.items() if k != "seconds"}
    rb = {k: v for k, v in b.result.items() if k != "seconds"}
    assert ra == rb


@pytest.mark.slow
def test_genome_evolved_under_a_condition_replays_under_it(tmp_path):
    out = tmp_path / "slip"
    r = cli("evolve", "--net", "full", "--generations", "2", "--seed", "3", "--out", str(out),
            "--set", "slip=0.1", "--set", "dt_ms=64", "--quiet")
    assert r.returncode == 0, r.stderr
    cond = Conditions(slip=0.1, dt_ms=64)
    config = json.loads((out / "config.json").read_text())
    assert Conditions.from_dict(config["conditions"]) == cond
    g = load_genome(out / "champion.json")
    assert g.conditions == cond
    assert load_genome(out / "best" / "gen-0001.json").conditions == cond
    show = cli("genome", "show", str(out / "champion.json"), "--json")
    assert show.returncode == 0, show.stderr
    shown = json.loads(show.stdout)
    assert Conditions.from_dict(shown["conditions"]) == cond
    assert shown["sessions"] == session_outcomes(g.params, cond)
    # replayed under its own conditions the robot moves differently than under the defaults
    # (64 ms steps: twice the distance per step)
    own = run_trial(g.params, g.conditions, trace=True, session=1)
    default = run_trial(g.params, Conditions(), trace=True, session=1)
    n = min(own.steps, default.steps, 50)
    assert not np.allclose(own.trace.pose[:n], default.trace.pose[:n])


def _one_line_error(r):
    assert r.returncode != 0
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert len(lines) == 1, r.stderr
    assert "error" in lines[0]
    return lines[0]


@pytest.mark.slow
def test_bad_input_gives_one_line_errors(tmp_path):
    assert "invalid choice" in _one_line_error(
        cli("evolve", "--net", "nope", "--generations", "2", "--out", str(tmp_path / "a")))
    assert "unknown condition 'slipp'" in _one_line_error(
        cli("evolve", "--net", "full", "--generations", "2", "--out", str(tmp_path / "a"),
            "--set", "slipp=0.1"))
    assert "out of range" in _one_line_error(
        cli("evolve", "--net", "full", "--generations", "2", "--out", str(tmp_path / "a"),
            "--set", "sensor_noise=7"))
    assert "at least 1" in _one_line_error(
        cli("evolve", "--net", "full", "--generations", "0", "--out", str(tmp_path / "a")))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert "cannot write" in _one_line_error(
        cli("evolve", "--net", "full", "--generations", "1", "--out", str(blocker / "run")))
    assert not (tmp_path / "a").exists()


@pytest.mark.slow
def test_existing_run_and_corrupt_checkpoint_are_errors_nothing_overwritten(tmp_path):
    out = tmp_path / "run"
    assert cli("evolve", "--net", "full", "--generations", "1", "--seed", "1", "--out", str(out),
               "--quiet").returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    msg = _one_line_error(cli("evolve", "--net", "full", "--generations", "1", "--seed", "1",
                              "--out", str(out)))
    assert "already holds a run" in msg
    msg = _one_line_error(cli("evolve", "--net", "full", "--generations", "1", "--seed", "2",
                              "--out", str(out), "--resume"))
    assert "another config" in msg and "seed" in msg
    ck = out / "checkpoint.json"
    data = json.loads(ck.read_text())
    data["body"]["population"][0] = data["body"]["population"][0][::-1]
    ck.write_text(json.dumps(data))
    corrupt = ck.read_bytes()
    (out / "champion.json").unlink()
    msg = _one_line_error(cli("evolve", "--net", "full", "--generations", "1", "--seed", "1",
                              "--out", str(out), "--resume"))
    assert "corrupt" in msg
    assert ck.read_bytes() == corrupt
    ck.write_text('{"format": "ctrnn-lab-checkpoint", "vers')
    msg = _one_line_error(cli("evolve", "--net", "full", "--generations", "1", "--seed", "1",
                              "--out", str(out), "--resume"))
    assert "corrupt" in msg
    for name, data in before.items():
        if name not in ("checkpoint.json", "champion.json"):
            assert (out / name).read_bytes() == data


def test_an_evolve_that_cannot_run_says_so_and_writes_nothing(tmp_path):
    """Too many threads, or --resume where there is no run: one line, and no run folder left
    behind (one would make the same command, corrected, refuse as 'already holds a run')."""
    import numba

    many = numba.config.NUMBA_NUM_THREADS + 1
    for extra, words in ((["--threads", str(many)], "threads must be 1-"),
                         (["--resume"], "holds no run to resume")):
        out = tmp_path / "run"
        msg = _one_line_error(cli("evolve", "--net", "full", "--generations", "1", "--out",
                                  str(out), "--quiet", *extra))
        assert words in msg, msg
        assert not out.exists()


def test_a_checkpoint_whose_history_is_no_generation_reports_is_refused(tmp_path):
    """The checksum guards against a cut or flipped file; a checkpoint written whole with a
    history that is not the run's generation reports (0, 1, ... in order) is refused too, by
    the run and by the lenient reader the lab lists runs with, and left as it was."""
    from engine.evolution import _body_hash, read_history, read_run

    out = tmp_path / "run"
    EvolutionRun(RunConfig("full", 3, 1, population=8), out, threads=1).step()
    ck = out / "checkpoint.json"
    good = json.loads(ck.read_text())
    assert [h["generation"] for h in read_history(out)] == [0] and read_run(out).error is None
    for history in ([{}], [1], [{"generation": 1}], [{"generation": True}], {"0": {}}):
        d = json.loads(json.dumps(good))
        d["body"]["history"] = history
        d["sha256"] = _body_hash(d["body"])
        ck.write_text(json.dumps(d))
        written = ck.read_bytes()
        with pytest.raises(RunError, match="corrupt"):
            EvolutionRun(RunConfig("full", 3, 1, population=8), out, resume=True, threads=1)
        with pytest.raises(RunError, match="corrupt"):
            read_history(out)
        info = read_run(out)
        assert info.history == [] and "corrupt" in info.error, history
        assert ck.read_bytes() == written


def test_run_config_validation(tmp_path):
    with pytest.raises(RunError, match="unknown network kind"):
        RunConfig("tree", 10, 1)
    with pytest.raises(RunError, match="at least 1"):
        RunConfig("full", 0, 1)
