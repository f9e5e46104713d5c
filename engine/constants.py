"""Fixed constants of the model, each with where it comes from.

Everything here is fixed by the paper or by docs/MODEL.md and is *not* a condition:
changing one changes what a shipped genome means, so it goes with a bump of
``MODEL_VERSION``. Numbers the paper leaves open and that a user may vary per run live in
``engine.conditions`` instead.
"""

from __future__ import annotations

import math

import numpy as np

#: Version of the model (docs/MODEL.md). Genome files record it; loading a file of another
#: model version is refused so a genome is never replayed under other physics.
MODEL_VERSION = "paine-tani-2005/spec-1"

# --- robot (MODEL.md section 2: Khepera II as in Webots 4) -------------------------------
BODY_RADIUS_MM = 35.0  # body disc; collision when a wall is closer than this
AXLE_MM = 53.0  # distance between the wheels

#: IR sensor poses (forward mm, left mm, pointing angle deg), Webots Khepera II.
SENSOR_POSES = (
    (15.0, 27.0, 63.2),
    (22.0, 21.0, 34.1),
    (29.0, 7.0, 0.0),
    (29.0, -7.0, 0.0),
    (22.0, -21.0, -35.8),
    (15.0, -27.0, -68.5),
    (-29.0, -7.0, 180.0),
    (-29.0, 7.0, 180.0),
)
N_SENSORS = len(SENSOR_POSES)


def sensor_table() -> np.ndarray:
    """(4, 8) float64, one column per sensor: forward mm, left mm, cos(angle), sin(angle).

    Sensor-minor, so that ``kernels.sense`` reads all 8 sensors of a row as one vector."""
    t = np.empty((4, N_SENSORS))
    for k, (fwd, left, deg) in enumerate(SENSOR_POSES):
        a = math.radians(deg)
        t[:, k] = (fwd, left, math.cos(a), math.sin(a))
    return t


#: Farthest a sensor origin sits from the robot centre (for wall culling).
SENSOR_ORIGIN_MAX_MM = max(math.hypot(fwd, left) for fwd, left, _ in SENSOR_POSES)

# --- evaluation (paper section 2.1, MODEL.md section 5) --------------------------------------
N_SESSIONS = 12  # M: sessions per evaluation, one evolved TN pair each
N_TRIALS = 2  # trials per session
MAX_STEPS = 2000  # steps per trial
GOAL_REWARD = 10.0  # R: reward per trial reaching a goal (same goal twice: 20)
N_MOTOR_INPUT_NEURONS = 5  # sensors feed neurons 0-4 in both networks (MODEL.md section 3)

# --- maze checkpoints (MODEL.md section 1) -----------------------------------------------------
GOAL_DEPTH_MM = 200.0  # a goal counts this far along its arm from the last junction
CHECKPOINT_MM = 200.0  # P1 / P2: this far from J1 along the level-1 cross

# --- genome (paper section 2.1, MODEL.md section 4) -------------------------------------------
BITS_PER_PARAM = 5
TAU_RANGE = (1.0, 70.0)
THETA_RANGE = (-1.0, 1.0)
WEIGHT_RANGE = (-5.0, 5.0)
TN0_RANGE = (-10.0, 10.0)
#: BN clamp values (gamma of BN1, BN2): the window of the paper's Fig. 4 (MODEL.md section 7).
BN_CLAMP_RANGE = (-10.0, 10.0)
