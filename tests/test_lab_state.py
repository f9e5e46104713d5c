"""The lab state object on its own clock: a frame between two replay ticks is always valid."""

import numpy as np

from app.lab import Lab
from engine.genome import random_population
from engine.genome_file import Genome, save_genome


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
