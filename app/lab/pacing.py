"""Pacing: where a playing trial stands in time, on an injectable clock.

At speed s the trial stands at ``position = anchor_position + (now - anchor_time) * s / dt``
control steps (1x is real time at the genome's control step ``dt``). The lab computes the trial
up to ``ceil(position)`` and the scene shows the pose interpolated between the two steps around
``position``, so the robot glides at any speed. "As fast as possible" (speed None) has no
position of its own: the trial shows its newest step.

The clock is any function of no arguments that returns seconds (``time.monotonic`` by
default); tests pass a fake one and move it by hand, so pacing is tested without waiting.
"""

from __future__ import annotations

import math
import time
from typing import Callable

from app.errors import LabError
from app.limits import SPEED_RANGE

Clock = Callable[[], float]


def speed_shape_message(value) -> str:
    """The refusal of a speed that is neither a number nor "max"."""
    return f"speed must be a number or 'max' (as fast as possible), got {value!r}"


def check_speed(value) -> float | None:
    """A speed in times real time; "max" (or None) is as fast as possible (None)."""
    if value is None or value == "max":
        return None
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise LabError(speed_shape_message(value)) from None
    if not math.isfinite(s) or not SPEED_RANGE[0] <= s <= SPEED_RANGE[1]:
        raise LabError(f"speed {value!r} is outside [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}] "
                       "times real time ('max': as fast as possible)")
    return s


def steps_to_show(position: float) -> int:
    """The steps that must be computed to show ``position`` (its ceiling, rounding noise
    aside)."""
    return math.ceil(position - 1e-9)


class Pacer:
    """One trial's clock: playing or paused, the position shown, and the anchor it counts from.

    ``position`` never runs ahead of the steps computed: the lab computes up to
    ``steps_to_show(target())`` and then calls ``settle`` with what it could reach.
    """

    def __init__(self, clock: Clock = time.monotonic, playing: bool = False):
        self.clock = clock
        self.playing = playing
        self.position = 0.0  # displayed position, control steps
        self.anchor_time = clock()
        self.anchor_position = 0.0

    def target(self, speed: float | None, dt_s: float, steps_done: int) -> float:
        """Where the trial should stand now (as fast as possible: at its newest step)."""
        if speed is None:
            return float(steps_done)
        return self.anchor_position + max(0.0, self.clock() - self.anchor_time) * speed / dt_s

    def settle(self, position: float, steps_done: int) -> None:
        """Show ``position``, or the newest step if the trial ended before it."""
        self.position = min(position, float(steps_done))

    def anchor(self) -> None:
        """Count from here: the position shown now, at the clock's now."""
        self.anchor_time, self.anchor_position = self.clock(), self.position

    def play(self) -> None:
        """Start (or go on) from the position shown."""
        self.playing = True
        self.anchor()

    def pause(self) -> None:
        """Stop where it stands (call after catching up with the clock)."""
        self.playing = False
