"""Trials: the checked Python layer around the kernels.

``run_trial`` runs one trial (optionally recording a full trace); ``run_trials`` runs many
independent trials in parallel over numba threads; ``LiveTrial`` advances one trial a few steps
at a time so that clamps and lesions can change between steps (the lab's live cuts).

Options that every entry point shares: sensor and motor noise on/off, a seed, the TN initial
states (a session 1-12 of the genome, or any pair), BN clamp values, lesions (cut upper level,
cut lower level, or any weight mask) and the maze/robot ``Conditions``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np

from . import kernels as K
from .conditions import Conditions
from .constants import AXLE_MM, BODY_RADIUS_MM, MAX_STEPS, sensor_table
from .maze import build_maze, maze_arrays
from .network import BOTTLENECK_SIDES, NetworkParams, Topology


class LesionError(ValueError):
    """A clamp or lesion that the network's topology does not define."""


OUTCOME_NAMES = {K.OUT_TIMEOUT: "timeout", K.OUT_COLLISION: "collision",
                 K.OUT_CHECKPOINT: "checkpoint"}


def outcome_name(outcome: int) -> str:
    """"goal g", "timeout", "collision" or "checkpoint" (stopped at P1 / P2)."""
    return f"goal {outcome}" if outcome > 0 else OUTCOME_NAMES[outcome]


def condition_vector(cond: Conditions) -> np.ndarray:
    """The kernels' float64 conditions vector (``C_*`` indices), axle and body radius included."""
    v = np.empty(K.N_COND)
    v[K.C_DT_S] = cond.dt_s
    v[K.C_CMD_MAX] = cond.cmd_max
    v[K.C_MM_S_PER_UNIT] = cond.mm_s_per_unit
    v[K.C_SLIP] = cond.slip
    v[K.C_SENSOR_NOISE] = cond.sensor_noise
    v[K.C_MOTOR_NOISE_P] = cond.motor_noise_p
    v[K.C_RANGE_MM] = cond.sensor_range_mm
    v[K.C_HALF_WIDTH_MM] = cond.corridor_width_mm / 2.0
    v[K.C_AXLE_MM] = AXLE_MM
    v[K.C_RADIUS_MM] = BODY_RADIUS_MM
    v[K.C_NET_SUBSTEPS] = cond.net_substeps
    return v


def flag_vector(sensor_noise: bool, motor_noise: bool, stop_at_checkpoint: bool = False):
    """The kernels' int64 flags: sensor noise, motor noise, stop at P1 / P2."""
    f = np.zeros(K.N_FLAGS, dtype=np.int64)
    f[K.F_SENSOR_NOISE] = bool(sensor_noise)
    f[K.F_MOTOR_NOISE] = bool(motor_noise)
    f[K.F_STOP_AT_CHECKPOINT] = bool(stop_at_checkpoint)
    return f


SENSORS = sensor_table()
SENSORS.setflags(write=False)


@lru_cache(maxsize=32)
def kernel_maze(cond: Conditions) -> tuple:
    """The maze arrays in the order the kernels take them (walls ... checkpoints)."""
    m = maze_arrays(cond)
    return (m.walls, m.grid, m.cell_start, m.cell_walls, m.junctions, m.goals, m.checkpoints)


# --- lesions and clamps ------------------------------------------------------------------------

@dataclass(frozen=True)
class Lesion:
    """Which weights are cut. ``cut_upper`` / ``cut_lower`` need a network with levels.

    ``cut_lower`` cuts the lowest bottleneck from the level below it (the motors' level),
    ``cut_upper`` the highest bottleneck from the level above it (the TNs' level): in a
    two-level network the BNs from the lower and the upper level (MODEL.md section 7).
    ``cut_bottlenecks`` names any cut of a network with several bottlenecks (three-level,
    MODEL.md section 10): (bottleneck index, lowest first, and ``"below"`` or ``"above"``).
    """

    cut_upper: bool = False
    cut_lower: bool = False
    neurons: tuple[int, ...] = ()  # every weight into and out of these neurons is zeroed
    connections: tuple[tuple[int, int], ...] = ()  # (i, j): w_ij zeroed
    cut_bottlenecks: tuple[tuple[int, str], ...] = ()  # (bottleneck, "below" | "above")

    @property
    def any(self) -> bool:
        """True when the lesion cuts something."""
        return (self.cut_upper or self.cut_lower or bool(self.neurons)
                or bool(self.connections) or bool(self.cut_bottlenecks))

    def level_cuts(self, n_bottlenecks: int) -> list[tuple[int, str]]:
        """The level cuts as (bottleneck, side) for a network with ``n_bottlenecks``."""
        cuts = [(0, "below")] if self.cut_lower else []
        if self.cut_upper:
            cuts.append((n_bottlenecks - 1, "above"))
        return cuts + [(int(b), side) for b, side in self.cut_bottlenecks]

    def canonical(self, n_bottlenecks: int) -> "Lesion":
        """The same cuts in one form for a network with ``n_bottlenecks``: a cut of the
        lowest bottleneck from below is ``cut_lower``, of the highest from above
        ``cut_upper``, and ``cut_bottlenecks`` holds the others once each, sorted (bottleneck,
        then ``below`` before ``above``). Two lesions that cut the same weights of such a
        network are then equal. Cuts are not checked here (``lesion_masks`` does); without
        bottlenecks the lesion is returned as it is."""
        if n_bottlenecks < 1:
            return self
        cuts = set(self.level_cuts(n_bottlenecks))
        lower, upper = (0, "below"), (n_bottlenecks - 1, "above")
        rest = sorted((c for c in cuts if c not in (lower, upper)),
                      key=lambda c: (c[0], BOTTLENECK_SIDES.index(c[1])
                                     if c[1] in BOTTLENECK_SIDES else len(BOTTLENECK_SIDES)))
        return Lesion(cut_upper=upper in cuts, cut_lower=lower in cuts, neurons=self.neurons,
                      connections=self.connections, cut_bottlenecks=tuple(rest))


def lesion_masks(top: Topology, lesion: Lesion) -> tuple[np.ndarray, np.ndarray]:
    """(N, N) weight and (5, 8) sensor-weight multipliers (1 kept, 0 cut) for ``lesion``."""
    n = top.n_neurons
    wm = np.ones((n, n))
    sm = np.ones((5, 8))
    if (lesion.cut_upper or lesion.cut_lower or lesion.cut_bottlenecks) and not top.has_levels:
        raise LesionError(no_levels_reason(top))
    for b, side in lesion.level_cuts(len(top.bottlenecks)):
        if not 0 <= b < len(top.bottlenecks) or side not in BOTTLENECK_SIDES:
            raise LesionError(f"{_bottleneck_range(top)}, each cut 'below' or 'above'; "
                              f"got ({b}, {side!r})")
        level = top.bottlenecks[b]
        bn = list(level.neurons)
        other = list(getattr(level, side))
        wm[np.ix_(bn, other)] = 0.0
        wm[np.ix_(other, bn)] = 0.0
    for i in lesion.neurons:
        if not 0 <= i < n:
            raise LesionError(f"neuron {i} does not exist (the {top.kind} network has {n})")
        wm[i, :] = 0.0
        wm[:, i] = 0.0
        if i < 5:
            sm[i, :] = 0.0
    for i, j in lesion.connections:
        if not (0 <= i < n and 0 <= j < n):
            raise LesionError(f"connection ({i}, {j}) does not exist in the {top.kind} network")
        wm[i, j] = 0.0
    return wm, sm


def _bottleneck_range(top: Topology) -> str:
    n = len(top.bottlenecks)
    if n == 1:
        return (f"the {top.kind} network has one bottleneck, 0 "
                f"({top.bottleneck_label(0)})")
    names = ", ".join(f"{b} ({top.bottleneck_label(b)})" for b in range(n))
    return f"the {top.kind} network has bottlenecks 0-{n - 1}: {names}"


def no_levels_reason(top: Topology) -> str:
    """Why ``top`` has no levels to cut (a masked genome: no two-neuron separator)."""
    if top.masked:
        return (f"this {top.kind} genome has no levels: no two-neuron separator between its "
                "TNs and motors emerged in its connections, so 'cut upper' and 'cut lower' "
                "are not defined for it (MODEL.md section 10)")
    return (f"the {top.kind} network has no levels: 'cut upper' and 'cut lower' are defined "
            "only for a network with bottleneck neurons")


def clamp_arrays(top: Topology, bn_clamp,
                 bottleneck: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(N,) clamp mask and values that hold two BNs at ``bn_clamp`` (None: none held): the
    pair of bottleneck ``bottleneck`` (default 0, the lowest: BN1, BN2; 1 is a three-level
    network's BN3, BN4)."""
    n = top.n_neurons
    mask = np.zeros(n, dtype=np.bool_)
    val = np.zeros(n)
    if bn_clamp is not None:
        if not top.has_levels:
            raise LesionError(f"the {top.kind} network has no bottleneck neurons to clamp")
        if (isinstance(bottleneck, bool) or not isinstance(bottleneck, (int, np.integer))
                or not 0 <= bottleneck < len(top.bottlenecks)):
            raise LesionError(f"{_bottleneck_range(top)} to clamp; got {bottleneck!r}")
        b = np.asarray(bn_clamp, dtype=np.float64)
        if b.shape != (2,) or not np.all(np.isfinite(b)):
            raise LesionError("a BN clamp is two finite numbers (gamma of BN1, BN2)")
        for i, v in zip(top.bottlenecks[int(bottleneck)].neurons, b):
            mask[i] = True
            val[i] = v
    return mask, val


def initial_gamma(params: NetworkParams, session: int | None = None, tn0=None) -> np.ndarray:
    """gamma(0): zero except the two TNs (a session's evolved pair, or ``tn0``)."""
    top = params.topology
    g = np.zeros(top.n_neurons)
    if tn0 is not None:
        pair = np.asarray(tn0, dtype=np.float64)
        if pair.shape != (2,) or not np.all(np.isfinite(pair)):
            raise ValueError("TN initial states are two finite numbers")
    else:
        s = 1 if session is None else int(session)
        if not 1 <= s <= params.tn0.shape[0]:
            raise ValueError(f"session must be 1-{params.tn0.shape[0]}, got {session}")
        pair = params.tn0[s - 1]
    g[list(top.task)] = pair
    return g


# --- results ---------------------------------------------------------------------------------

@dataclass
class Trace:
    """Per-step record of one trial (MODEL.md section 7, paper Fig. 3)."""

    gamma: np.ndarray  # (T, N)
    act: np.ndarray  # (T, N)
    inputs: np.ndarray  # (T, 8)
    commands: np.ndarray  # (T, 2) noisy integer wheel commands
    pose: np.ndarray  # (T, 3) x, y, heading after each step
    events: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """The trace as JSON-ready lists."""
        return {"gamma": self.gamma.tolist(), "act": self.act.tolist(),
                "inputs": self.inputs.tolist(), "commands": self.commands.tolist(),
                "pose": self.pose.tolist(), "events": self.events}


@dataclass
class TrialResult:
    """One trial's end: outcome, steps, first checkpoint, exits, F_OA sum, sequence, trace."""
    outcome: int  # goal number 1.., 0 timeout, -1 collision, -2 stopped at P1/P2
    steps: int
    p_first: str  # "L" (P1), "R" (P2) or "" (neither reached)
    exits: list[tuple[int, str, int]]  # (junction index, "L"/"R", step)
    f_oa_sum: float  # sum of f_t over the trial's steps
    sequence: str  # a goal's canonical turns; otherwise the raw exits ("LRL..")
    trace: Trace | None = None

    @property
    def goal(self) -> int:
        """The goal reached, 0 if none."""
        return self.outcome if self.outcome > 0 else 0

    @property
    def outcome_name(self) -> str:
        """``goal g``, ``timeout``, ``collision`` or ``checkpoint``."""
        return outcome_name(self.outcome)

    def to_dict(self, with_trace: bool = True) -> dict:
        """The result as a JSON-ready dict (with the trace unless ``with_trace`` is false)."""
        d = {"outcome": self.outcome, "outcome_name": self.outcome_name, "goal": self.goal,
             "steps": self.steps, "p_first": self.p_first, "sequence": self.sequence,
             "exits": [list(e) for e in self.exits], "f_oa_sum": self.f_oa_sum}
        if with_trace and self.trace is not None:
            d["trace"] = self.trace.to_dict()
        return d


def sequence_of(cond: Conditions, outcome: int, exits) -> str:
    """A goal's canonical turn sequence; otherwise the sides of the raw exits, in order."""
    maze = build_maze(cond)
    if outcome > 0:
        return maze.goals[outcome - 1].sequence
    return "".join(side for _, side, _ in exits)


def _events(cond: Conditions, outcome: int, steps: int, p_first: str, exits, p_step) -> list:
    ev = [{"step": s, "kind": "turn", "junction": j, "side": side} for j, side, s in exits]
    if p_first:
        ev.append({"step": p_step, "kind": "P1" if p_first == "L" else "P2"})
    if outcome > 0:
        ev.append({"step": steps - 1, "kind": "goal", "goal": outcome})
    elif outcome == K.OUT_COLLISION:
        ev.append({"step": steps - 1, "kind": "collision"})
    elif outcome == K.OUT_TIMEOUT:
        ev.append({"step": steps - 1, "kind": "timeout"})
    return sorted(ev, key=lambda e: e["step"])


def _check_max_steps(max_steps: int) -> int:
    max_steps = int(max_steps)
    if not 1 <= max_steps <= 1_000_000:
        raise ValueError(f"max_steps must be 1-1000000, got {max_steps}")
    return max_steps


# --- one trial ---------------------------------------------------------------------------------

class LiveTrial:
    """One trial advanced a few steps at a time; clamps and lesions may change between calls.

    The lab uses this to cut a level mid-corridor: a change takes effect at the next step.
    """

    def __init__(self, params: NetworkParams, conditions: Conditions | None = None, *,
                 session: int | None = None, tn0=None, sensor_noise: bool = False,
                 motor_noise: bool = False, seed: int = 0, bn_clamp=None,
                 lesion: Lesion = Lesion(), stop_at_checkpoint: bool = False,
                 max_steps: int = MAX_STEPS, record: bool = True, clamp_bottleneck: int = 0):
        self.params = params
        self.cond = conditions or Conditions()
        self.top = params.topology
        self.max_steps = _check_max_steps(max_steps)
        self.flags = flag_vector(sensor_noise, motor_noise, stop_at_checkpoint)
        self._condv = condition_vector(self.cond)
        self._maze = kernel_maze(self.cond)
        self._tau_inv = 1.0 / params.tau
        self.set_lesion(lesion)
        self.set_clamp(bn_clamp, clamp_bottleneck)
        n = self.top.n_neurons
        self.gamma0 = initial_gamma(params, session, tn0)
        self.gamma = np.empty(n)
        self.act = np.empty(n)
        self.inputs = np.zeros(8)
        self.fs = np.empty(K.N_FSTATE)
        self.ist = np.empty(K.N_ISTATE, dtype=np.int64)
        self.rng = np.empty(1, dtype=np.uint64)
        self.exits = np.zeros((K.MAX_EXITS, 3), dtype=np.int64)
        t = self.max_steps if record else 0
        self.tr_gamma = np.zeros((t, n))
        self.tr_act = np.zeros((t, n))
        self.tr_inputs = np.zeros((t, 8))
        self.tr_cmd = np.zeros((t, 2))
        self.tr_pose = np.zeros((t, 3))
        self._p_step = -1
        K.trial_init(self.gamma0, params.theta, self.clamp_mask, self.clamp_val,
                     maze_arrays(self.cond).home, np.uint64(seed), self.gamma, self.act, self.fs,
                     self.ist, self.rng)

    def set_lesion(self, lesion: Lesion) -> None:
        """Cut the lesion's weights from the next step on (it replaces the previous one)."""
        wm, sm = lesion_masks(self.top, lesion)
        self.lesion = lesion
        self._w = np.ascontiguousarray(self.params.w * wm)
        self._ws = np.ascontiguousarray(self.params.ws * sm)

    def set_noise(self, sensor_noise: bool, motor_noise: bool) -> None:
        """Switch sensor / motor noise from the next step on (the random stream continues)."""
        self.flags[K.F_SENSOR_NOISE] = bool(sensor_noise)
        self.flags[K.F_MOTOR_NOISE] = bool(motor_noise)

    def set_clamp(self, bn_clamp, bottleneck: int = 0) -> None:
        """Hold the BNs of bottleneck ``bottleneck`` (default 0: BN1, BN2) at ``bn_clamp``
        from the next step on (None frees them); it replaces the previous clamp."""
        self.clamp_mask, self.clamp_val = clamp_arrays(self.top, bn_clamp, bottleneck)
        self.bn_clamp = None if bn_clamp is None else tuple(float(v) for v in bn_clamp)
        self.clamp_bottleneck = 0 if bn_clamp is None else int(bottleneck)

    @property
    def done(self) -> bool:
        """True once the trial has ended."""
        return int(self.ist[K.I_OUTCOME]) != K.OUT_RUNNING

    @property
    def steps(self) -> int:
        """Steps run so far."""
        return int(self.ist[K.I_STEP])

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x mm, y mm, heading rad) after the last step."""
        return float(self.fs[K.S_X]), float(self.fs[K.S_Y]), float(self.fs[K.S_H])

    @property
    def outcome(self) -> int:
        """As ``TrialResult.outcome``; ``kernels.OUT_RUNNING`` while the trial runs."""
        return int(self.ist[K.I_OUTCOME])

    @property
    def p_first(self) -> str:
        """"L" (P1), "R" (P2) or "" (neither reached yet)."""
        return {0: "", 1: "L", 2: "R"}[int(self.ist[K.I_PFIRST])]

    def record(self, lo: int = 0, hi: int | None = None) -> Trace:
        """Steps ``lo``..``hi`` (default: up to the last step computed) of the per-step record,
        copied, with the events of the whole trial so far."""
        hi = self.steps if hi is None else min(hi, self.steps)
        lo = min(max(lo, 0), hi)
        return Trace(self.tr_gamma[lo:hi].copy(), self.tr_act[lo:hi].copy(),
                     self.tr_inputs[lo:hi].copy(), self.tr_cmd[lo:hi].copy(),
                     self.tr_pose[lo:hi].copy(), self.events())

    def poses(self, upto: int | None = None) -> np.ndarray:
        """(k, 3) x, y, heading after each of the first ``upto`` steps (a read-only view)."""
        upto = self.steps if upto is None else min(upto, self.steps)
        v = self.tr_pose[:upto]
        v.flags.writeable = False
        return v

    def events(self) -> list[dict]:
        """The trial's events so far: turns, P1 / P2 and its end (goal, collision, timeout)."""
        return _events(self.cond, self.outcome, self.steps, self.p_first, self.exit_list(),
                       self._p_step)

    def advance(self, n_steps: int = 1) -> int:
        """Run up to ``n_steps`` more steps (fewer if the trial ends); returns the outcome code."""
        had_p = int(self.ist[K.I_PFIRST])
        K.trial_advance(self._tau_inv, self.params.theta, self._w, self._ws, self.clamp_mask,
                        self.clamp_val, SENSORS, *self._maze, self._condv, self.flags,
                        self.max_steps, int(n_steps), self.gamma, self.act, self.inputs, self.fs,
                        self.ist, self.rng, self.exits, self.tr_gamma, self.tr_act,
                        self.tr_inputs, self.tr_cmd, self.tr_pose)
        if not had_p and self.ist[K.I_PFIRST]:
            self._p_step = self.steps - 1  # exact when advancing one step at a time
        return int(self.ist[K.I_OUTCOME])

    def run(self) -> "TrialResult":
        """Run the trial to its end and return its result."""
        had_p = int(self.ist[K.I_PFIRST])
        while not self.done:
            if had_p:
                self.advance(self.max_steps + 1)
            else:
                self.advance(1 if self.tr_gamma.shape[0] else self.max_steps + 1)
                had_p = int(self.ist[K.I_PFIRST])
        return self.result()

    def exit_list(self) -> list[tuple[int, str, int]]:
        """The junction exits so far: (junction index, "L" or "R", step)."""
        n = int(self.ist[K.I_NEXITS])
        return [(int(j), "LR"[int(s)], int(t)) for j, s, t in self.exits[:n]]

    def result(self) -> TrialResult:
        """The trial's result so far, with its trace when recording."""
        outcome = self.outcome
        exits = self.exit_list()
        trace = self.record() if self.tr_gamma.shape[0] else None
        return TrialResult(outcome, self.steps, self.p_first, exits, float(self.fs[K.S_FSUM]),
                           sequence_of(self.cond, outcome, exits), trace)


def run_trial(params: NetworkParams, conditions: Conditions | None = None, *,
              trace: bool = False, **options) -> TrialResult:
    """Run one trial from home. ``options`` as for ``LiveTrial``."""
    return LiveTrial(params, conditions, record=trace, **options).run()


# --- many trials in parallel ----------------------------------------------------------------

@dataclass
class BatchResult:
    """Per-trial results of ``run_trials``: outcome, steps, first checkpoint, F_OA sum, exits."""
    outcome: np.ndarray  # (K,) int64
    steps: np.ndarray
    p_first: np.ndarray  # 0 none, 1 P1 (L), 2 P2 (R)
    f_oa_sum: np.ndarray  # (K,)
    n_exits: np.ndarray
    exits: np.ndarray  # (K, MAX_EXITS, 3)

    def sequence(self, k: int, cond: Conditions) -> str:
        """Trial ``k``'s turn sequence: a goal's canonical one, else its raw exits."""
        exits = [(int(j), "LR"[int(s)], int(t)) for j, s, t in self.exits[k, :self.n_exits[k]]]
        return sequence_of(cond, int(self.outcome[k]), exits)


def resolve_threads(threads: int | None) -> int:
    """``threads``, else $CTRNN_LAB_THREADS, else numba's count; ValueError outside 1..max."""
    if threads is None:
        env = os.environ.get("CTRNN_LAB_THREADS")
        threads = int(env) if env else numba.config.NUMBA_NUM_THREADS
    threads = int(threads)
    if not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
        raise ValueError(f"threads must be 1-{numba.config.NUMBA_NUM_THREADS}, got {threads}")
    return threads


def run_trials(tau, theta, w, ws, genome_of, gamma0, seeds, conditions: Conditions, *,
               sensor_noise: bool, motor_noise: bool, clamp_mask=None, clamp_val=None,
               stop_at_checkpoint: bool = False, max_steps: int = MAX_STEPS,
               threads: int | None = None, lanes: bool | None = None) -> BatchResult:
    """K independent trials in parallel. tau, theta (G, N); w (G, N, N); ws (G, 5, 8);
    genome_of (K,); gamma0 (K, N); seeds (K,) uint64.

    ``lanes``: run the trials of a single genome LANES at a time per thread
    (``kernels.run_batch_lanes``, the same results bit for bit, faster for a map's many
    trials); None, as it is by default, uses it wherever there is one genome and at least
    LANES trials."""
    tau = np.ascontiguousarray(np.atleast_2d(tau), dtype=np.float64)
    g, n = tau.shape
    theta = np.ascontiguousarray(theta, dtype=np.float64).reshape(g, n)
    w = np.ascontiguousarray(w, dtype=np.float64).reshape(g, n, n)
    ws = np.ascontiguousarray(ws, dtype=np.float64).reshape(g, 5, 8)
    genome_of = np.ascontiguousarray(genome_of, dtype=np.int64)
    k = genome_of.shape[0]
    if k and (genome_of.min() < 0 or genome_of.max() >= g):
        raise ValueError("genome_of indexes outside the genomes given")
    gamma0 = np.ascontiguousarray(gamma0, dtype=np.float64).reshape(k, n)
    seeds = np.ascontiguousarray(seeds, dtype=np.uint64).reshape(k)
    if clamp_mask is None:
        clamp_mask = np.zeros(n, dtype=np.bool_)
    clamp_mask = np.ascontiguousarray(clamp_mask, dtype=np.bool_)
    clamp_val = np.zeros((k, n)) if clamp_val is None else np.ascontiguousarray(
        np.broadcast_to(clamp_val, (k, n)), dtype=np.float64)
    out = BatchResult(np.empty(k, np.int64), np.empty(k, np.int64), np.empty(k, np.int64),
                      np.empty(k), np.empty(k, np.int64), np.zeros((k, K.MAX_EXITS, 3), np.int64))
    maze = kernel_maze(conditions)
    home = maze_arrays(conditions).home
    if lanes is None:
        lanes = g == 1 and k >= K.LANES
    if lanes and g != 1:
        raise ValueError("lanes run the trials of one genome: give one")
    threads = resolve_threads(threads)
    # the kernels' arguments after the genome's and the trials' own
    rest = (SENSORS, *maze, home, condition_vector(conditions),
            flag_vector(sensor_noise, motor_noise, stop_at_checkpoint),
            _check_max_steps(max_steps), out.outcome, out.steps, out.p_first, out.f_oa_sum,
            out.n_exits, out.exits, threads)
    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    # Trials differ in length by 100x (an early crash vs a timeout): both kernels stride them
    # over the threads so that the threads finish together.
    try:
        if lanes:
            K.run_batch_lanes(1.0 / tau[0], theta[0], w[0], ws[0], gamma0, clamp_mask,
                              clamp_val, seeds, *rest, not numba.config.DISABLE_JIT,
                              K.exp_glibc_matches_libm())
        else:
            K.run_batch(1.0 / tau, theta, w, ws, genome_of, gamma0, clamp_mask, clamp_val,
                        seeds, *rest)
    finally:
        numba.set_num_threads(prev)
    return out


#: The kernels a live trial needs first (what a lab warms up on start).
WARM_KERNELS = ("trial_init", "trial_advance", "sense")


def kernels_cached() -> bool:
    """Whether numba's cache holds the live trial's kernels (False: the first start compiles
    them)."""
    from pathlib import Path

    try:
        return all(Path(getattr(K, k)._cache._cache_file._index_path).exists()
                   for k in WARM_KERNELS)
    except AttributeError:  # another numba: assume compiled (the start says how long it took)
        return True
