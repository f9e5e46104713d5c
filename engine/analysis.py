"""The analyses of paper section 3.2 (MODEL.md section 7): numbers only, no figures.

- ``trace_trial``: one trial with every neuron's gamma and A, the inputs, the wheel commands,
  the pose and the events (Fig. 3).
- ``bn_clamp_map``: upper level cut, both BN gammas held at a grid cell's values the whole trial,
  the trial ends at P1 / P2: L, R, collision or none per cell (Fig. 4).
- ``cut_lower_comparison``: the TN and BN traces with and without the BN-lower weights, and how
  similar they are (Fig. 5).
- ``tn_map`` / ``tn_points``: the goal and turn sequence reached from TN initial states
  (Fig. 6); ``map_clusters`` measures how the sequences cluster in that plane.
- ``time_constants``: tau per neuron role across many genomes (Fig. 7).
- ``lesion_outcomes`` / ``lesioned``: the 12 sessions (or any TN pairs) with any level cut,
  neuron or connection zeroed.

Grid convention of both maps: ``x`` (TN1 or BN1 values) runs along the columns and ``y`` (TN2
or BN2) along the rows, rows ordered by y ascending, so ``outcome[r][c]`` is the cell at
``(x[c], y[r])``. A grid of N >= 2 spans the window with both ends included
(``x = linspace(x0, x1, N)``; 21 over [-10, 10] is the paper's 1-unit lattice); N = 1 is the
window's centre. At most ``MAX_GRID`` per side.

Maps run in parallel over numba threads (``engine.trial.run_trials``), in chunks of
``CHUNK_TRIALS`` cells, calling ``progress(done, total)`` after each chunk: a plain callback is
the engine's only way of reporting back (the layering rule, tests/test_layering.py). Noise is
off unless asked for; with noise, cell k's trial is seeded with
``derive_seeds(TAG_MAP, seed, k)`` (k = r * N + c for a map, the point's index for
``tn_points``), so a map does not depend on the thread count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .conditions import Conditions
from .constants import BN_CLAMP_RANGE, MAX_STEPS, TN0_RANGE
from .maze import build_maze
from .network import NetworkParams, topology
from .seeds import TAG_MAP, derive_seeds
from .trial import (
    Lesion,
    LesionError,
    TrialResult,
    clamp_arrays,
    initial_gamma,
    lesion_masks,
    run_trial,
    run_trials,
)

__all__ = [
    "AnalysisError", "GridError", "WindowError", "LesionError", "MAX_GRID", "DEFAULT_WINDOW",
    "BN_DEFAULT_WINDOW",
    "grid_axes", "trace_trial", "BnMap", "bn_clamp_map", "CutLowerComparison",
    "cut_lower_comparison", "TnMap", "PointOutcomes", "tn_points", "tn_map", "map_clusters",
    "time_constants", "lesioned", "lesion_outcomes", "pick_session",
]

MAX_GRID = 1001  # cells per side: 1001 x 1001 is about a million trials (minutes, not hours)
DEFAULT_WINDOW = (*TN0_RANGE, *TN0_RANGE)  # TN map: the genome's TN range, [-10, 10]^2
BN_DEFAULT_WINDOW = (*BN_CLAMP_RANGE, *BN_CLAMP_RANGE)  # the paper's Fig. 4: [-10, 10]^2
CHUNK_TRIALS = 2048  # cells per parallel batch between two progress reports

Progress = Callable[[int, int], None]

# BN clamp map cell codes (BnMap.outcome) and their one-letter labels
BN_NONE, BN_LEFT, BN_RIGHT, BN_COLLISION = 0, 1, 2, -1
BN_LABELS = {BN_LEFT: "L", BN_RIGHT: "R", BN_COLLISION: "C", BN_NONE: "-"}


class AnalysisError(ValueError):
    """An analysis asked for with arguments it cannot use; the message says which."""


class GridError(AnalysisError):
    """A grid size that is not a whole number of cells per side in 1..MAX_GRID."""
    pass


class WindowError(AnalysisError):
    """A map window that is not four finite numbers with X0 < X1, Y0 < Y1."""
    pass


# --- grids -------------------------------------------------------------------------------------

def check_grid(grid) -> int:
    """The grid size as an int: a whole number in 1..MAX_GRID, else GridError."""
    try:
        n = int(grid)
    except (TypeError, ValueError):
        raise GridError(f"grid must be a whole number of cells per side, got {grid!r}") from None
    if n != grid or not 1 <= n <= MAX_GRID:
        raise GridError(f"grid must be 1-{MAX_GRID} cells per side, got {grid!r}")
    return n


def check_window(window) -> tuple[float, float, float, float]:
    """The window as (x0, x1, y0, y1) floats, finite, non-empty and of a finite width and
    height, else WindowError."""
    try:
        x0, x1, y0, y1 = (float(v) for v in window)
    except (TypeError, ValueError):
        raise WindowError("a window is four numbers: X0 X1 Y0 Y1") from None
    if not all(math.isfinite(v) for v in (x0, x1, y0, y1)):
        raise WindowError(f"window bounds must be finite, got {x0} {x1} {y0} {y1}")
    if not (x0 < x1 and y0 < y1):
        raise WindowError(f"empty window: need X0 < X1 and Y0 < Y1, got X {x0}..{x1}, "
                          f"Y {y0}..{y1}")
    if not (math.isfinite(x1 - x0) and math.isfinite(y1 - y0)):  # a grid's step would be inf
        raise WindowError(f"window too wide: its width and height must be finite numbers, got "
                          f"X {x0}..{x1}, Y {y0}..{y1}")
    return x0, x1, y0, y1


def grid_axes(grid, window=DEFAULT_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """The x (column) and y (row) values of an N x N grid over ``window``, ends included."""
    n = check_grid(grid)
    x0, x1, y0, y1 = check_window(window)
    if n == 1:
        return np.array([(x0 + x1) / 2.0]), np.array([(y0 + y1) / 2.0])
    k = np.arange(n) / (n - 1)
    # x0 + (x1 - x0) * k hits both ends exactly and gives the paper's integers on [-10, 10]
    return x0 + (x1 - x0) * k, y0 + (y1 - y0) * k


def _noise_seeds(n: int, seed: int, noisy: bool) -> np.ndarray:
    if not noisy:
        return np.zeros(n, dtype=np.uint64)
    return derive_seeds(TAG_MAP, int(seed), np.arange(n))


def _chunked(params: NetworkParams, w, ws, gamma0, seeds, cond, *, sensor_noise, motor_noise,
             clamp_mask=None, clamp_val=None, stop_at_checkpoint=False, max_steps=MAX_STEPS,
             threads=None, progress: Progress | None = None, sequences: bool = False) -> dict:
    """run_trials over all rows of gamma0, CHUNK_TRIALS at a time: outcome, steps, p_first
    (and the turn sequences) concatenated. The raw exit lists are dropped chunk by chunk: at
    64 exits x 3 int64 per trial they would take 1.5 GB for a 1001 x 1001 map."""
    k = gamma0.shape[0]
    if k == 0:
        raise AnalysisError("no trials to run")
    out = {"outcome": [], "steps": [], "p_first": [], "sequence": []}
    if progress:
        progress(0, k)
    for lo in range(0, k, CHUNK_TRIALS):
        hi = min(lo + CHUNK_TRIALS, k)
        cv = None if clamp_val is None else clamp_val[lo:hi]
        res = run_trials(params.tau, params.theta, w, ws, np.zeros(hi - lo, np.int64),
                         gamma0[lo:hi], seeds[lo:hi], cond, sensor_noise=sensor_noise,
                         motor_noise=motor_noise, clamp_mask=clamp_mask, clamp_val=cv,
                         stop_at_checkpoint=stop_at_checkpoint, max_steps=max_steps,
                         threads=threads)
        out["outcome"].append(res.outcome)
        out["steps"].append(res.steps)
        out["p_first"].append(res.p_first)
        if sequences:
            out["sequence"] += _sequences(cond, res.outcome, res.n_exits, res.exits)
        if progress:
            progress(hi, k)
    for key in ("outcome", "steps", "p_first"):
        out[key] = np.concatenate(out[key])
    return out


def _sequences(cond: Conditions, outcome, n_exits, exits) -> list[str]:
    """A goal's canonical turns; otherwise the raw junction exits in order ("" for none)."""
    canonical = {g.number: g.sequence for g in build_maze(cond).goals}
    out = []
    for o, n, ex in zip(outcome.tolist(), n_exits.tolist(), exits):
        out.append(canonical[o] if o > 0 else "".join("LR"[s] for s in ex[:n, 1].tolist()))
    return out


# --- lesions -----------------------------------------------------------------------------------

def lesioned(params: NetworkParams, lesion: Lesion) -> NetworkParams:
    """``params`` with the lesion's weights zeroed (LesionError where it is not defined)."""
    wm, sm = lesion_masks(params.topology, lesion)
    return NetworkParams(params.kind, params.tau, params.theta, params.w * wm, params.ws * sm,
                         params.tn0)


def lesion_outcomes(params: NetworkParams, lesion: Lesion = Lesion(),
                    conditions: Conditions | None = None, *, points=None,
                    sensor_noise: bool = False, motor_noise: bool = False, seed: int = 0,
                    max_steps: int = MAX_STEPS, threads: int | None = None) -> "PointOutcomes":
    """One trial from each of the genome's 12 evolved TN pairs (or ``points``), lesioned."""
    p = lesioned(params, lesion)
    pts = params.tn0 if points is None else points
    return tn_points(p, pts, conditions, sensor_noise=sensor_noise, motor_noise=motor_noise,
                     seed=seed, max_steps=max_steps, threads=threads)


# --- Fig. 3: a trace -------------------------------------------------------------------------

def trace_trial(params: NetworkParams, conditions: Conditions | None = None, *,
                session: int | None = None, tn0=None, lesion: Lesion = Lesion(), bn_clamp=None,
                sensor_noise: bool = False, motor_noise: bool = False, seed: int = 0,
                stop_at_checkpoint: bool = False, max_steps: int = MAX_STEPS) -> TrialResult:
    """One trial from home with its full trace (``TrialResult.trace``); noise off by default.

    The TN initial states are a session's evolved pair (1-12; session 1 when neither is given)
    or ``tn0``; ``lesion`` cuts a level or zeroes neurons / connections; ``bn_clamp`` holds the
    two BN gammas.
    """
    if session is not None and tn0 is not None:
        raise AnalysisError("give a session or a TN pair, not both")
    return run_trial(params, conditions, trace=True, session=session, tn0=tn0, lesion=lesion,
                     bn_clamp=bn_clamp, sensor_noise=sensor_noise, motor_noise=motor_noise,
                     seed=seed, stop_at_checkpoint=stop_at_checkpoint, max_steps=max_steps)


def pick_session(params: NetworkParams, conditions: Conditions | None = None) -> int:
    """The session to show as Fig. 3 / Fig. 5: one reaching goal 6 (RLR, the paper's example),
    else the first that reaches a goal, else session 1. Noise off."""
    res = tn_points(params, params.tn0, conditions)
    goals = res.outcome.tolist()
    for want in (lambda o: o == 6, lambda o: o > 0):
        for k, o in enumerate(goals):
            if want(o):
                return k + 1
    return 1


# --- Fig. 4: BN clamp map --------------------------------------------------------------------

@dataclass
class BnMap:
    """A BN clamp map (paper Fig. 4): one outcome code per (BN1, BN2) cell."""
    x: np.ndarray  # (N,) BN1 gamma per column
    y: np.ndarray  # (N,) BN2 gamma per row (ascending)
    window: tuple[float, float, float, float]
    outcome: np.ndarray  # (N, N) BN_LEFT (P1), BN_RIGHT (P2), BN_COLLISION, BN_NONE
    steps: np.ndarray  # (N, N) steps each trial ran
    session: int
    seconds: float = 0.0

    @property
    def grid(self) -> int:
        """Cells per side."""
        return int(self.x.size)

    def labels(self) -> list[list[str]]:
        """Rows of "L", "R", "C" (collision) and "-" (neither checkpoint, no collision)."""
        return [[BN_LABELS[int(v)] for v in row] for row in self.outcome]

    def counts(self) -> dict[str, int]:
        """Number of cells per label: L, R, C (collision) and - (neither)."""
        return {BN_LABELS[c]: int(np.sum(self.outcome == c)) for c in BN_LABELS}

    def to_dict(self) -> dict:
        """The map as JSON-ready values: axes, window, labels, steps, counts."""
        return {"grid": self.grid, "window": list(self.window), "x": self.x.tolist(),
                "y": self.y.tolist(), "outcome": self.labels(), "steps": self.steps.tolist(),
                "counts": self.counts(), "session": self.session, "seconds": self.seconds}


def bn_clamp_map(params: NetworkParams, grid: int = 21, window=BN_DEFAULT_WINDOW,
                 conditions: Conditions | None = None, *, session: int = 1,
                 sensor_noise: bool = False, motor_noise: bool = False, seed: int = 0,
                 max_steps: int = MAX_STEPS, threads: int | None = None,
                 progress: Progress | None = None, stop_at_checkpoint: bool = True) -> BnMap:
    """Paper Fig. 4: the upper level cut, both BN gammas held at each cell's (BN1, BN2) for the
    whole trial, which ends at P1 (L) or P2 (R), a collision, or the step limit (none).

    With ``stop_at_checkpoint=False`` each trial runs on past P1 / P2 to a goal, a collision
    or the step limit: a cell is then a collision if the robot touched a wall anywhere on its
    way, else L / R by the first turn (the set of clamps over which MODEL.md section 9 judges
    whether the lower level alone avoids walls).

    With the upper level cut the TNs cannot reach the lower level, so ``session`` (whose TN
    pair starts the upper level) does not change the map; it is recorded for completeness.
    """
    t0 = time.perf_counter()
    cond = conditions or Conditions()
    top = params.topology
    wm, sm = lesion_masks(top, Lesion(cut_upper=True))  # LesionError on a full network
    x, y = grid_axes(grid, window)
    n = x.size
    mask, _ = clamp_arrays(top, (0.0, 0.0))
    xx, yy = np.meshgrid(x, y)  # rows: y, columns: x
    clamp_val = np.zeros((n * n, top.n_neurons))
    b1, b2 = top.bottleneck
    clamp_val[:, b1] = xx.ravel()
    clamp_val[:, b2] = yy.ravel()
    g0 = np.broadcast_to(initial_gamma(params, session), (n * n, top.n_neurons)).copy()
    res = _chunked(params, params.w * wm, params.ws * sm, g0,
                   _noise_seeds(n * n, seed, sensor_noise or motor_noise), cond,
                   sensor_noise=sensor_noise, motor_noise=motor_noise, clamp_mask=mask,
                   clamp_val=clamp_val, stop_at_checkpoint=stop_at_checkpoint,
                   max_steps=max_steps,
                   threads=threads, progress=progress)
    out = np.full(n * n, BN_NONE, dtype=np.int64)
    out[res["p_first"] == 1] = BN_LEFT
    out[res["p_first"] == 2] = BN_RIGHT
    out[res["outcome"] == -1] = BN_COLLISION
    return BnMap(x, y, check_window(window), out.reshape(n, n), res["steps"].reshape(n, n),
                 int(session), time.perf_counter() - t0)


# --- Fig. 6: TN initial-state map -----------------------------------------------------------

@dataclass
class PointOutcomes:
    """Outcome, steps and turn sequence of one trial per TN initial pair."""
    points: np.ndarray  # (K, 2) TN1, TN2 initial gamma
    outcome: np.ndarray  # (K,) goal 1.., 0 timeout, -1 collision
    steps: np.ndarray  # (K,)
    sequence: list[str]  # a goal's canonical turns, else the raw exits

    @property
    def goals_found(self) -> list[int]:
        """The distinct goal numbers reached, ascending."""
        return sorted({int(o) for o in self.outcome if o > 0})


def tn_points(params: NetworkParams, points, conditions: Conditions | None = None, *,
              sensor_noise: bool = False, motor_noise: bool = False, seed: int = 0,
              max_steps: int = MAX_STEPS, threads: int | None = None,
              progress: Progress | None = None) -> PointOutcomes:
    """One trial from home for each (TN1, TN2) initial pair in ``points`` (noise off unless
    asked for; point k then gets seed ``derive_seeds(TAG_MAP, seed, k)``)."""
    cond = conditions or Conditions()
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
        raise AnalysisError(f"TN points are a (K, 2) array with K >= 1, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise AnalysisError("TN initial states must be finite")
    top = params.topology
    k = pts.shape[0]
    g0 = np.zeros((k, top.n_neurons))
    g0[:, list(top.task)] = pts
    res = _chunked(params, params.w, params.ws, g0,
                   _noise_seeds(k, seed, sensor_noise or motor_noise), cond,
                   sensor_noise=sensor_noise, motor_noise=motor_noise, max_steps=max_steps,
                   threads=threads, progress=progress, sequences=True)
    return PointOutcomes(pts, res["outcome"], res["steps"], res["sequence"])


@dataclass
class TnMap:
    """A TN initial-state map (paper Fig. 6): goal, steps and turn sequence per cell."""
    x: np.ndarray  # (N,) TN1 gamma(0) per column
    y: np.ndarray  # (N,) TN2 gamma(0) per row (ascending)
    window: tuple[float, float, float, float]
    outcome: np.ndarray  # (N, N) goal 1-8, 0 timeout, -1 collision
    steps: np.ndarray  # (N, N)
    sequence: list[list[str]]  # (N, N) turn strings
    noise: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def grid(self) -> int:
        """Cells per side."""
        return int(self.x.size)

    @property
    def goals_found(self) -> list[int]:
        """The distinct goal numbers reached from some cell, ascending."""
        return sorted({int(o) for o in self.outcome.ravel() if o > 0})

    def goal_sequences(self) -> dict[int, str]:
        """Goal number -> its canonical turn sequence, for the goals the map reaches."""
        return {int(o): s for row_o, row_s in zip(self.outcome, self.sequence)
                for o, s in zip(row_o, row_s) if o > 0}

    def to_dict(self) -> dict:
        """The map as JSON-ready values: axes, window, outcomes, sequences, steps, noise."""
        return {"grid": self.grid, "window": list(self.window), "x": self.x.tolist(),
                "y": self.y.tolist(), "outcome": self.outcome.tolist(),
                "sequence": self.sequence, "steps": self.steps.tolist(),
                "goals_found": self.goals_found,
                "goal_sequences": {str(k): v for k, v in sorted(self.goal_sequences().items())},
                "noise": self.noise, "seconds": self.seconds}


def tn_map(params: NetworkParams, grid: int = 21, window=DEFAULT_WINDOW,
           conditions: Conditions | None = None, *, sensor_noise: bool = False,
           motor_noise: bool = False, seed: int = 0, max_steps: int = MAX_STEPS,
           threads: int | None = None, progress: Progress | None = None) -> TnMap:
    """Paper Fig. 6: goal and turn sequence from each (TN1, TN2) initial state of an N x N grid
    over ``window`` (x = TN1 along columns, y = TN2 along rows, ascending). Noise off unless
    asked for."""
    t0 = time.perf_counter()
    x, y = grid_axes(grid, window)
    n = x.size
    xx, yy = np.meshgrid(x, y)
    res = tn_points(params, np.column_stack([xx.ravel(), yy.ravel()]), conditions,
                    sensor_noise=sensor_noise, motor_noise=motor_noise, seed=seed,
                    max_steps=max_steps, threads=threads, progress=progress)
    seq = [res.sequence[r * n:(r + 1) * n] for r in range(n)]
    noise = {"sensor": bool(sensor_noise), "motor": bool(motor_noise),
             "seed": int(seed) if (sensor_noise or motor_noise) else None}
    return TnMap(x, y, check_window(window), res.outcome.reshape(n, n), res.steps.reshape(n, n),
                 seq, noise, time.perf_counter() - t0)


def map_clusters(outcome: np.ndarray, goal_sequences: dict[int, str]) -> list[dict]:
    """How the turn sequences of a TN map cluster, per depth k = 1..len(sequence): cells that
    reached a goal are grouped by the first k turns of their goal's sequence.

    For each depth: ``classes`` (distinct prefixes), ``regions`` (4-connected regions of equal
    prefix), ``mean_region_cells``, ``in_largest_region`` (fraction of goal cells that lie in
    the largest region of their own prefix: 1 when every prefix is one blob),
    ``neighbour_agreement`` (fraction of 4-neighbour pairs of goal cells with the same prefix)
    and ``chance_agreement`` (the same fraction expected if the map's labels were shuffled over
    its goal cells: sum n_c (n_c - 1) / (n (n - 1))).
    """
    from scipy import ndimage

    outcome = np.asarray(outcome)
    goal = outcome > 0
    n_goal = int(goal.sum())
    depth = max((len(s) for s in goal_sequences.values()), default=0)
    rows = []
    for k in range(1, depth + 1):
        prefix = np.full(outcome.shape, "", dtype=object)
        for g, s in goal_sequences.items():
            prefix[outcome == g] = s[:k]
        classes = sorted({p for p in prefix[goal]})
        regions, largest, sizes = 0, 0, []
        for c in classes:
            lab, nreg = ndimage.label(goal & (prefix == c))
            regions += nreg
            sz = np.bincount(lab.ravel())[1:]
            sizes.extend(sz.tolist())
            largest += int(sz.max())
        same = pairs = 0
        for a, b in ((prefix[:, 1:], prefix[:, :-1]), (prefix[1:, :], prefix[:-1, :])):
            both = (a != "") & (b != "")
            pairs += int(both.sum())
            same += int((both & (a == b)).sum())
        counts = np.array([np.sum(prefix[goal] == c) for c in classes], dtype=np.float64)
        chance = (float(np.sum(counts * (counts - 1)) / (n_goal * (n_goal - 1)))
                  if n_goal > 1 else float("nan"))
        rows.append({"depth": k, "goal_cells": n_goal, "classes": len(classes),
                     "regions": regions,
                     "mean_region_cells": float(np.mean(sizes)) if sizes else float("nan"),
                     "in_largest_region": largest / n_goal if n_goal else float("nan"),
                     "neighbour_pairs": pairs,
                     "neighbour_agreement": same / pairs if pairs else float("nan"),
                     "chance_agreement": chance})
    return rows


# --- Fig. 5: cut lower level -------------------------------------------------------------------

@dataclass
class CutLowerComparison:
    """BN and TN traces intact and with the lower level cut (Fig. 5), and their similarity."""
    neurons: tuple[int, ...]  # BN1, BN2, TN1, TN2
    labels: tuple[str, ...]
    session: int | None
    intact: TrialResult  # with trace
    cut: TrialResult  # the cut robot's own trial (may end earlier), with trace
    steps: int  # T: steps the intact trial ran, the length of all four arrays below
    intact_gamma: np.ndarray  # (T, 4)
    intact_act: np.ndarray
    cut_gamma: np.ndarray  # (T, 4): the cut upper level run on for T steps
    cut_act: np.ndarray
    corr_gamma: np.ndarray  # (4,) correlation of gamma per neuron
    rms_act: np.ndarray  # (4,) RMS difference of A per neuron

    @property
    def mean_corr_gamma(self) -> float:
        """Mean over the 4 neurons of the correlation of gamma, intact vs cut."""
        return float(np.mean(self.corr_gamma))

    @property
    def rms_act_all(self) -> float:
        """RMS difference of A over the 4 neurons and all T steps."""
        return float(np.sqrt(np.mean((self.intact_act - self.cut_act) ** 2)))

    def to_dict(self, with_traces: bool = True) -> dict:
        """The comparison as JSON-ready values; the four traces unless ``with_traces`` is false."""
        d = {"neurons": list(self.neurons), "labels": list(self.labels), "session": self.session,
             "steps": self.steps, "intact": self.intact.to_dict(with_trace=False),
             "cut": self.cut.to_dict(with_trace=False),
             "corr_gamma": self.corr_gamma.tolist(), "rms_act": self.rms_act.tolist(),
             "mean_corr_gamma": self.mean_corr_gamma, "rms_act_all": self.rms_act_all}
        if with_traces:
            d.update(intact_gamma=self.intact_gamma.tolist(), intact_act=self.intact_act.tolist(),
                     cut_gamma=self.cut_gamma.tolist(), cut_act=self.cut_act.tolist())
        return d


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation; where a series is constant: 1 if both are the same constant, else 0
    (a flat line is not 'the same profile' as a moving one)."""
    sa, sb = float(np.std(a)), float(np.std(b))
    if sa < 1e-12 or sb < 1e-12:
        return 1.0 if (sa < 1e-12 and sb < 1e-12 and np.allclose(a, b, atol=1e-9)) else 0.0
    return float(np.corrcoef(a, b)[0, 1])


def run_upper_level(params: NetworkParams, w: np.ndarray, gamma0: np.ndarray,
                    n_steps: int, substeps: int = 1
                    ) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Run the BNs and the upper level on their own for ``n_steps`` steps.

    Valid only where they get no input from the robot: no sensor weights and every weight from
    a lower-level neuron into them zero (the cut lower level). Then they are an autonomous
    system and the same forward-Euler step as ``kernels.network_step`` (same order of the sums,
    same libm exp) gives their trace however long the cut robot itself survives. Returns
    gamma (T, n), A (T, n) after each step, and the neuron indices (BNs then upper level).
    """
    top = params.topology
    # every neuron above the lowest bottleneck's lower side: BNs and upper level (three-level:
    # BN1-BN4 and the middle and top levels)
    below = top.bottlenecks[0].below if top.has_levels else ()
    idx = tuple(i for i in range(top.n_neurons) if i not in below)
    rest = [j for j in range(top.n_neurons) if j not in idx]
    if not top.has_levels or np.any(w[np.ix_(idx, rest)] != 0) or min(idx) < params.ws.shape[0]:
        raise LesionError("the upper level gets input from the robot: cut the lower level first")
    wb = w[np.ix_(idx, idx)]
    tau_inv = 1.0 / params.tau[list(idx)]
    theta = params.theta[list(idx)]
    g = np.array(gamma0, dtype=np.float64)[list(idx)]
    a = np.array([1.0 / (1.0 + math.exp(-(gi - ti))) for gi, ti in zip(g, theta)])
    out_g = np.empty((n_steps, len(idx)))
    out_a = np.empty((n_steps, len(idx)))
    m = len(idx)
    for t in range(n_steps):
        for _sub in range(substeps):  # net_substeps Euler steps per control step
            acc = -g
            for jj in range(m):  # summed in the kernel's order: j ascending
                acc = acc + wb[:, jj] * a[jj]
            g = g + acc * tau_inv
            a = np.array([1.0 / (1.0 + math.exp(-(g[i] - theta[i]))) for i in range(m)])
        out_g[t] = g
        out_a[t] = a
    return out_g, out_a, idx


def cut_lower_comparison(params: NetworkParams, conditions: Conditions | None = None, *,
                         session: int | None = None, tn0=None, cut_upper: bool = False,
                         sensor_noise: bool = False, motor_noise: bool = False, seed: int = 0,
                         max_steps: int = MAX_STEPS) -> CutLowerComparison:
    """Paper Fig. 5: the BN and TN traces of the intact trial against those with every weight
    between the BNs and the lower level zeroed (``cut_upper`` cuts the upper level too).

    Once cut, the BNs and the upper level get no input from the robot, so their traces are run
    on for as many steps as the intact trial ran, even where the cut robot collides earlier
    (MODEL.md section 7). Similarity: per neuron the correlation of gamma and the RMS difference
    of A over those steps; ``mean_corr_gamma`` is the mean over the 4 neurons.
    """
    top = params.topology
    lesion = Lesion(cut_lower=True, cut_upper=cut_upper)
    wm, _ = lesion_masks(top, lesion)  # LesionError on a full network
    if session is None and tn0 is None:
        session = 1
    opts = dict(session=session, tn0=tn0, sensor_noise=sensor_noise, motor_noise=motor_noise,
                seed=seed, max_steps=max_steps)
    intact = trace_trial(params, conditions, **opts)
    cut = trace_trial(params, conditions, lesion=lesion, **opts)
    t = intact.steps
    substeps = (conditions or Conditions()).net_substeps
    cg, ca, idx = run_upper_level(params, params.w * wm, initial_gamma(params, session, tn0), t,
                                  substeps)
    neurons = tuple(top.bottleneck) + tuple(top.task)
    cols = [idx.index(i) for i in neurons]
    ig, ia = intact.trace.gamma[:, neurons], intact.trace.act[:, neurons]
    cg, ca = cg[:, cols], ca[:, cols]
    corr = np.array([_correlation(ig[:, q], cg[:, q]) for q in range(len(neurons))])
    rms = np.sqrt(np.mean((ia - ca) ** 2, axis=0))
    return CutLowerComparison(neurons, tuple(top.neuron_label(i) for i in neurons),
                              session if tn0 is None else None, intact, cut, t, ig, ia, cg, ca,
                              corr, rms)


# --- Fig. 7: time constants ------------------------------------------------------------------

ROLE_NAMES = {"motor": "motor", "lower": "other lower", "hidden": "hidden",
              "bottleneck": "BN", "upper": "upper", "task": "TN"}


def time_constants(genomes: Sequence[NetworkParams]) -> dict:
    """Tau per neuron role across genomes (paper Fig. 7).

    Returns, per network kind: ``tau`` (G, N) per genome and neuron, ``mean`` and ``std`` per
    neuron (over genomes), ``roles``/``labels`` per neuron; and per kind and role the pooled
    values with median, mean and std. ``tn_vs_motor``: per kind, the paired two-tailed t-test
    of each genome's mean TN tau against its mean motor tau (needs at least 2 genomes), and
    ``tn_largest``, the fraction of genomes whose largest tau belongs to a TN.
    """
    from scipy import stats

    if not genomes:
        raise AnalysisError("time constants need at least one genome")
    out = {}
    for kind in sorted({p.kind for p in genomes}):
        top = topology(kind)
        tau = np.array([p.tau for p in genomes if p.kind == kind])
        roles = {}
        for role in dict.fromkeys(top.roles):
            v = tau[:, list(top.neurons(role))].ravel()
            roles[ROLE_NAMES.get(role, role)] = {
                "values": v.tolist(), "n": int(v.size), "median": float(np.median(v)),
                "mean": float(np.mean(v)), "std": float(np.std(v))}
        tn = tau[:, list(top.task)].mean(axis=1)
        motor = tau[:, list(top.motor)].mean(axis=1)
        test = {"n": int(tau.shape[0]), "mean_difference": float(np.mean(tn - motor)),
                "t": None, "p": None}
        if tau.shape[0] >= 2 and np.std(tn - motor) > 0:
            r = stats.ttest_rel(tn, motor)
            test.update(t=float(r.statistic), p=float(r.pvalue))
        largest = np.isin(np.argmax(tau, axis=1), list(top.task))
        out[kind] = {"tau": tau.tolist(), "mean": tau.mean(axis=0).tolist(),
                     "std": tau.std(axis=0).tolist(), "roles": list(top.roles),
                     "labels": [top.neuron_label(i) for i in range(top.n_neurons)],
                     "by_role": roles, "tn_vs_motor": test,
                     "tn_largest": float(np.mean(largest))}
    return out
