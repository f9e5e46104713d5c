"""The lab's limits, in one place: what the request schemas enforce and the page's fields use.

The engine's own ranges come from the engine's tables (the genome table's ``tn0`` field,
``BN_CLAMP_RANGE``, ``MAX_STEPS``, ``engine.analysis.MAX_GRID``, ``CONDITION_TABLE``); the few
that only the lab has (speeds, how many steps one request may ask for, the page's largest grid,
generations of one run, repeats of one batch) are defined here. ``page_limits()`` is
``/api/state``'s ``limits``: the page builds its sliders, menus and number fields from it and
hard-codes no range of its own.
"""

from __future__ import annotations

from engine.analysis import MAX_GRID
from engine.conditions import api_limits
from engine.constants import BN_CLAMP_RANGE, MAX_STEPS
from engine.live import SEED_RANGE, n_sessions, tn0_range
from engine.network import NETWORK_KINDS, NETWORK_LABELS

SPEED_RANGE = (0.25, 32.0)  # times real time; "max" is as fast as possible
SPEED_CHOICES = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # the page's speed menu
MAX_STEP_REQUEST = 2000  # steps one "step" request may ask for
GRID_RANGE = (1, MAX_GRID)  # cells per side of a map through the API
PAGE_GRID_RANGE = (2, 201)  # ... and from the page's grid fields (a 201 x 201 map: seconds)
MAX_GENERATIONS = 10_000  # generations of one evolution started from the lab
MAX_REPEATS = 100  # evaluations of one batch job
MAX_NAME = 100  # characters of a library genome's name (its pattern) and of a run's name
MAX_GENOME_REF = len("run:") + MAX_NAME + len(":champion")  # ... and of run:RUN:GEN
MAX_SCHEDULE_EVENTS = 1000  # cuts and clamps of one trial's schedule
MAX_SETTINGS = 64  # NAME=VALUE conditions of one evolution start
MAX_CONDITION_TEXT = 200  # characters of one NAME=VALUE
MAX_QUEUED_JOBS = 16  # jobs waiting in the worker's queue (then 429)
# the TN map's boundary dimension in the lab (engine.tn_dimension, MODEL.md section 11): points
# per level far below the CLI's 200,000, so that an estimate takes tens of seconds on one core
# (about 20,000 trials), not many minutes; levels as the CLI takes them (at least 6)
DIMENSION_POINTS = 2_000  # the lab's default cap on points per level
DIMENSION_POINTS_RANGE = (100, 20_000)  # ... and what a request may ask for
DIMENSION_LEVELS_RANGE = (6, 12)  # values of eps, from 1e-1 to 1e-6 of the window's width
MIN_DIMENSION_WIDTH = 1e-4  # a window side at least this wide: eps down to 1e-10, far above
#                             the float resolution of a TN value (2e-15 at 10)


def page_limits() -> dict:
    """Every range the page needs, as JSON (``/api/state``'s ``limits``)."""
    return {"tn0": list(tn0_range()), "bn_clamp": list(BN_CLAMP_RANGE),
            "speed": list(SPEED_RANGE), "speeds": list(SPEED_CHOICES),
            "sessions": n_sessions(), "max_steps": MAX_STEPS,
            "max_step_request": MAX_STEP_REQUEST, "grid": list(GRID_RANGE),
            "page_grid": list(PAGE_GRID_RANGE), "seed": [SEED_RANGE[0], SEED_RANGE[1] - 1],
            "generations": [1, MAX_GENERATIONS], "repeats": [1, MAX_REPEATS],
            "dimension_points": list(DIMENSION_POINTS_RANGE),
            "dimension_points_default": DIMENSION_POINTS,
            "dimension_levels": list(DIMENSION_LEVELS_RANGE),
            "conditions": api_limits(),
            "networks": [[kind, NETWORK_LABELS[kind]] for kind in NETWORK_KINDS]}
