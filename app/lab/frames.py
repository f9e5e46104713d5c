"""What the 3-D scene shows of a trial at a (fractional) position: pose, rays and path.

``Sensing`` gives the noise-free IR readings at any pose (``engine.live.sense_at``: the rays
drawn between two steps touch what a robot there would see). ``FrameBuilder`` interpolates the
pose between the two steps around the position (heading the short way round) and builds the
path from home to it; a ``Frame`` is the one value the replay loop hands to the scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engine.conditions import Conditions
from engine.live import ScheduledTrial, sense_at
from engine.maze import maze_arrays


@dataclass(frozen=True)
class Frame:
    """What the 3-D scene shows at one moment of a trial (units: mm, rad)."""

    trial_id: int
    step: float  # displayed position in control steps (fractional between steps)
    pose: tuple[float, float, float]  # x_mm, y_mm, heading_rad
    readings: np.ndarray  # (8,) noise-free IR readings at ``pose``, in [0, 1]
    path: np.ndarray  # (k, 2) robot centre from home to ``pose``, mm
    done: bool
    outcome: str
    version: int = 0  # the lab's version this frame shows
    playing: bool = False


class Sensing:
    """Noise-free IR readings at any pose in the maze of one set of conditions."""

    def __init__(self, conditions: Conditions):
        self.conditions = conditions

    def readings(self, pose) -> np.ndarray:
        """(8,) readings of a robot at ``pose`` (x_mm, y_mm, heading_rad)."""
        return sense_at(self.conditions, pose)


class FrameBuilder:
    """Frames of the trials of one maze: interpolated pose, path from home, readings."""

    def __init__(self, conditions: Conditions):
        self.home = maze_arrays(conditions).home
        self.sensing = Sensing(conditions)

    def pose_at(self, trial: ScheduledTrial, position: float) -> tuple[float, float, float]:
        """The pose at a fractional ``position`` (0: home; k: after step k)."""
        poses, steps = trial.poses(), trial.steps
        lo = int(math.floor(position + 1e-9))
        frac = position - lo
        a = self._after(poses, steps, lo)
        if frac > 1e-9 and lo + 1 <= steps:
            b = self._after(poses, steps, lo + 1)
            dh = (b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi
            return (float(a[0] + (b[0] - a[0]) * frac), float(a[1] + (b[1] - a[1]) * frac),
                    float(a[2] + dh * frac))
        return float(a[0]), float(a[1]), float(a[2])

    def _after(self, poses: np.ndarray, steps: int, k: int) -> np.ndarray:
        return self.home if k <= 0 or steps == 0 else poses[min(k, steps) - 1]

    def path_to(self, trial: ScheduledTrial, position: float, pose) -> np.ndarray:
        """(k, 2) the robot centre from home through every step shown to ``pose``."""
        poses = trial.poses()
        n = min(int(math.floor(position + 1e-9)), trial.steps)
        path = np.empty((n + 2, 2))
        path[0] = self.home[:2]
        path[1:n + 1] = poses[:n, :2]
        path[n + 1] = pose[:2]
        return path

    def build(self, trial_id: int, trial: ScheduledTrial, position: float, *, done: bool,
              outcome: str, version: int, playing: bool) -> Frame:
        """The frame of ``trial`` at ``position``."""
        pose = self.pose_at(trial, position)
        return Frame(trial_id, position, pose, self.sensing.readings(pose),
                     self.path_to(trial, position, pose), done, outcome, version, playing)
