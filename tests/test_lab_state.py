"""The lab state object on its own clock (a fake one here, moved by hand): pacing, a frame
between two replay ticks, pause and speed changes; no test waits for real time."""

import numpy as np
import pytest

from app.lab import Lab
from engine.genome import random_population
from engine.genome_file import Genome, save_genome
from engine.trial import LiveTrial
from lab_server import make_genomes


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_pause_or_speed_change_before_the_first_tick_never_runs_ahead_of_the_trial(tmp_path):
    bits = random_population("bottleneck", 1, np.random.default_rng(5))[0]
    save_genome(Genome("bottleneck", bits), tmp_path / "g.json")
    clock = FakeClock()
    lab = Lab(tmp_path, "g", clock=clock)
    lab.start_trial(session=1, play=True)
    clock.t += 1.0  # one second of 1x: ~31 control steps, and no replay tick has run
    lab.update_controls(speed=8.0)
    frame = lab.frame()  # used to index the empty pose record
    status = lab.trial_status()
    assert 0 < status["step"] <= 2000
    assert np.isfinite(np.asarray(frame.pose, dtype=float)).all()
    clock.t += 1.0
    lab.pause()
    assert lab.trial_status()["step"] > status["step"]
    lab.frame()


def test_play_follows_the_clock_and_pause_stops(tmp_path):
    """On the lab's own clock (it was 0.64 s of sleep and a step count once)."""
    genome_dir = make_genomes(tmp_path)
    clock = FakeClock()
    lab = Lab(genome_dir, "rand-b", clock=clock)
    g = lab.genome
    end = LiveTrial(g.params, g.conditions, session=1).run().steps  # where the trial ends
    dt = g.conditions.dt_s
    lab.start_trial(session=1, play=True)
    clock.t += 20 * dt  # 20 control steps at 1x
    lab.pause()
    t = lab.trial_status()
    assert t["status"] == "paused"
    assert 8 <= t["step"] <= 40, t["step"]
    assert t["position"] == pytest.approx(min(20, end)) and t["step"] in (min(20, end),
                                                                          min(21, end))
    clock.t += 10.0  # paused: the clock moves, the trial does not
    lab.tick()
    assert lab.trial_status()["step"] == t["step"]
    lab.update_controls(speed=32)
    lab.play()
    clock.t += 10 * dt  # 10 steps at 1x, 320 at 32x
    lab.pause()
    t2 = lab.trial_status()
    assert t2["step"] - t["step"] >= 100 or t2["status"] == "done", (t["step"], t2)
    assert t2["position"] == pytest.approx(min(t["position"] + 320, end))


def test_the_replay_tick_shows_the_pose_between_two_steps(tmp_path):
    genome_dir = make_genomes(tmp_path)
    clock = FakeClock()
    lab = Lab(genome_dir, "rand-b", clock=clock)
    dt = lab.genome.conditions.dt_s
    lab.start_trial(session=1, play=True)
    clock.t += 10.5 * dt
    frame = lab.tick()
    assert frame.step == pytest.approx(10.5) and lab.trial_status()["step"] == 11
    poses = lab.trace()["pose"]  # up to the shown step (10)
    ref = LiveTrial(lab.genome.params, lab.genome.conditions, session=1)
    ref.advance(11)
    a, b = ref.record().pose[9], ref.record().pose[10]
    assert poses == ref.record().pose[:10].tolist()
    np.testing.assert_allclose(frame.pose[:2], (a[:2] + b[:2]) / 2)
    assert frame.path.shape == (12, 2)


def test_a_genome_load_refused_midway_changes_nothing(tmp_path, monkeypatch):
    """A load that fails after its first assignments (here the scene's frame builder
    refusing the genome's conditions) leaves the lab exactly as it was: the genome, its name,
    the load count and the trial (it was left half-switched: the new name over the old
    trial, which play and step then drove)."""
    import app.lab.lab as lab_module

    make_genomes(tmp_path)
    lab = Lab(tmp_path, "rand-b", clock=FakeClock())
    lab.start_trial(session=2, play=False)
    before = (lab.genome, lab.genome_name, lab.genome_load, lab.run, lab.controls.session,
              lab.standing, lab.maps.copy()._prints)

    def refuse(conditions):
        raise lab_module.LabError("these conditions cannot be drawn")

    monkeypatch.setattr(lab_module, "FrameBuilder", refuse)
    with pytest.raises(lab_module.LabError, match="cannot be drawn"):
        lab.select_genome("rand-f")
    after = (lab.genome, lab.genome_name, lab.genome_load, lab.run, lab.controls.session,
             lab.standing, lab.maps.copy()._prints)
    assert after == before
    assert lab.run.setup.session == 2
