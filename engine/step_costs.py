"""Where a control step's time goes: each part of ``engine.kernels.trial_advance`` timed alone.

The TN-map targets of issue 10 are bounded by the trial kernel (``app.bench.bench_tn``), so
the question a missed target leaves is which part of a step costs what. This module records
the noise-free trials of a genome's TN map (cells of a coarse grid over [-10, 10]^2, each
run to its end with the kernel's own trace) and then runs each part of a step over the
recorded states, one thread, best of several rounds, in ns per step:

- ``step``: whole trials through ``trial_advance`` (no trace), the reference;
- ``sense``: the 8 IR rays (``sense``) from every recorded pose;
- ``network``: one ``network_step`` from every recorded state and its inputs; of which
  ``sigmoids``: the 11 (N) activities A = sigma(gamma - theta) alone, each one libm ``exp``;
- ``motion``: ``robot_step`` (arc, collision, goals, junction exits, checkpoints) replaying
  the recorded wheel commands from home;
- ``commands``: the two wheel commands and the step's obstacle-avoidance term;
- ``rest``: what the parts leave of the whole (the loop, the state bookkeeping, the calls).

The drivers are compiled here without numba's cache (they call ``engine.kernels``, and a
cached caller in another file could outlive an edit of the kernels' file, see
``engine.kernels``); compiling them takes a few seconds, outside the timings. ``ctrnn-lab
bench`` reports the result (``app.bench.bench``). Each figure is a time per step of the same
recorded states, so the parts compare within one run; across machines and days only their
shares do.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from . import kernels as K
from .analysis import DEFAULT_WINDOW, grid_axes
from .genome_file import Genome
from .maze import maze_arrays
from .trial import MAX_STEPS, SENSORS, condition_vector, flag_vector, kernel_maze

_jit = numba.njit(cache=False, nogil=True, error_model="numpy")


@_jit
def _whole(g0s, tau_inv, theta, w, ws, cm, cval, sensors, walls, grid, cell_start, cell_walls,
           junctions, goals, checkpoints, home, cv, fl, max_steps):
    n = g0s.shape[1]
    gamma = np.empty(n)
    act = np.empty(n)
    inp = np.empty(sensors.shape[1])
    fs = np.empty(K.N_FSTATE)
    ist = np.empty(K.N_ISTATE, np.int64)
    rng = np.empty(1, np.uint64)
    ex = np.zeros((K.MAX_EXITS, 3), np.int64)
    nt = np.empty((0, n))
    ni = np.empty((0, sensors.shape[1]))
    n2 = np.empty((0, 2))
    n3 = np.empty((0, 3))
    steps = 0
    for k in range(g0s.shape[0]):
        K.trial_init(g0s[k], theta, cm, cval, home, np.uint64(0), gamma, act, fs, ist, rng)
        K.trial_advance(tau_inv, theta, w, ws, cm, cval, sensors, walls, grid, cell_start,
                        cell_walls, junctions, goals, checkpoints, cv, fl, max_steps,
                        max_steps + 1, gamma, act, inp, fs, ist, rng, ex, nt, nt, ni, n2, n3)
        steps += ist[K.I_STEP]
    return steps


@_jit
def _sense(poses, sensors, range_mm, walls, grid, cell_start, cell_walls, out):
    acc = 0.0
    for i in range(poses.shape[0]):
        h = poses[i, 2]
        K.sense(poses[i, 0], poses[i, 1], math.cos(h), math.sin(h), sensors, range_mm, walls,
                grid, cell_start, cell_walls, out)
        acc += out[0]
    return acc


@_jit
def _cos_sin(poses):
    acc = 0.0
    for i in range(poses.shape[0]):
        acc += math.cos(poses[i, 2]) + math.sin(poses[i, 2])
    return acc


@_jit
def _network(gams, acts, inputs, tau_inv, theta, w, ws, cm, cval, out):
    """One network step from every recorded state; with ``out`` of one row per state, each
    step's new state is kept there: the check that the recorded states line up (each step
    from its recorded start gives the next recorded state, bit for bit)."""
    n = gams.shape[1]
    gamma = np.empty(n)
    act = np.empty(n)
    keep = out.shape[0] > 0
    acc = 0.0
    for i in range(gams.shape[0]):
        for j in range(n):
            gamma[j] = gams[i, j]
            act[j] = acts[i, j]
        K.network_step(gamma, act, tau_inv, theta, w, ws, inputs[i], cm, cval)
        acc += act[0]
        if keep:
            for j in range(n):
                out[i, j] = gamma[j]
    return acc


@_jit
def _copies(gams, acts):
    """The network driver's own copying of the state, to subtract from it."""
    n = gams.shape[1]
    gamma = np.empty(n)
    act = np.empty(n)
    acc = 0.0
    for i in range(gams.shape[0]):
        for j in range(n):
            gamma[j] = gams[i, j]
            act[j] = acts[i, j]
        acc += gamma[0] + act[n - 1]
    return acc


@_jit
def _sigmoids(gams, theta):
    acc = 0.0
    for i in range(gams.shape[0]):
        for j in range(gams.shape[1]):
            acc += K.sigmoid(gams[i, j] - theta[j])
    return acc


@_jit
def _motion(cmds, lens, walls, grid, cell_start, cell_walls, junctions, goals, checkpoints,
            cv, fl, home):
    fs = np.empty(K.N_FSTATE)
    ist = np.empty(K.N_ISTATE, np.int64)
    rng = np.zeros(1, np.uint64)
    ex = np.zeros((K.MAX_EXITS, 3), np.int64)
    pos = 0
    total = 0  # the sum of the trials' outcomes: the replay's check
    for t in range(lens.shape[0]):
        fs[K.S_X] = home[0]
        fs[K.S_Y] = home[1]
        fs[K.S_H] = home[2]
        fs[K.S_COS] = math.cos(home[2])
        fs[K.S_SIN] = math.sin(home[2])
        for q in range(K.N_ISTATE):
            ist[q] = 0
        ist[K.I_JUNCTION] = -1
        o = K.OUT_RUNNING
        for s in range(lens[t]):
            ist[K.I_STEP] = s
            o = K.robot_step(cmds[pos, 0], cmds[pos, 1], fs, ist, rng, walls, grid, cell_start,
                             cell_walls, junctions, goals, checkpoints, cv, fl, ex)
            pos += 1
        total += o
    return total


@_jit
def _commands(acts, inputs, cmd_max):
    acc = 0.0
    for i in range(acts.shape[0]):
        cl = K.wheel_command(acts[i, 0], cmd_max)
        cr = K.wheel_command(acts[i, 1], cmd_max)
        smax = 0.0
        for k in range(inputs.shape[1]):
            if inputs[i, k] > smax:
                smax = inputs[i, k]
        vbar = (abs(cl) + abs(cr)) / (2.0 * cmd_max)
        dv = abs(cl - cr) / (2.0 * cmd_max)
        acc += vbar * (1.0 - math.sqrt(dv)) * (1.0 - smax)
    return acc


def _record(g: Genome, cells: int, max_steps: int):
    """The traces of ``cells`` noise-free map trials spread over the default window."""
    p, cond = g.params, g.conditions
    n = p.topology.n_neurons
    maze = kernel_maze(cond)
    home = maze_arrays(cond).home
    cv, fl = condition_vector(cond), flag_vector(False, False, False)
    side = max(2, int(math.ceil(math.sqrt(cells))))
    x, y = grid_axes(side, DEFAULT_WINDOW)
    pts = np.array([(a, b) for b in y for a in x])[:cells]
    tau_inv, cm, cval = 1.0 / p.tau, np.zeros(n, np.bool_), np.zeros(n)
    g0s = np.zeros((pts.shape[0], n))
    g0s[:, list(p.topology.task)] = pts
    parts = {"gamma": [], "act": [], "inputs": [], "cmd": [], "pose": [], "next": [], "len": [],
             "outcome": []}
    for g0 in g0s:
        gamma, act, inp = np.empty(n), np.empty(n), np.empty(SENSORS.shape[1])
        fs, ist = np.empty(K.N_FSTATE), np.empty(K.N_ISTATE, np.int64)
        rng, ex = np.empty(1, np.uint64), np.zeros((K.MAX_EXITS, 3), np.int64)
        tr = [np.zeros((max_steps, n)), np.zeros((max_steps, n)),
              np.zeros((max_steps, SENSORS.shape[1])), np.zeros((max_steps, 2)),
              np.zeros((max_steps, 3))]
        K.trial_init(g0, p.theta, cm, cval, home, np.uint64(0), gamma, act, fs, ist, rng)
        K.trial_advance(tau_inv, p.theta, p.w, p.ws, cm, cval, SENSORS, *maze, cv, fl,
                        max_steps, max_steps + 1, gamma, act, inp, fs, ist, rng, ex, *tr)
        s = int(ist[K.I_STEP])
        # the state each step starts from: the initial one, then the recorded ones
        g_in = np.vstack([g0[None, :], tr[0][:s - 1]])
        # the initial activities as trial_init computes them (libm's exp, not numpy's, whose
        # vector code on some CPUs differs in the last bit: the replay check would then fail)
        a0 = np.array([1.0 / (1.0 + math.exp(-(float(g) - float(t))))
                       for g, t in zip(g0, p.theta)])
        a_in = np.vstack([a0[None, :], tr[1][:s - 1]])
        pose_in = np.vstack([home[None, :], tr[4][:s - 1]])
        for key, arr in zip(("gamma", "act", "inputs", "cmd", "pose", "next"),
                            (g_in, a_in, tr[2][:s], tr[3][:s], pose_in, tr[0][:s])):
            parts[key].append(arr)
        parts["len"].append(s)
        # a trial that ran out of steps has no final outcome from robot_step: its last step
        # returned OUT_RUNNING, as the replay's will
        out_k = int(ist[K.I_OUTCOME])
        parts["outcome"].append(K.OUT_RUNNING if out_k == K.OUT_TIMEOUT else out_k)
    out = {k: np.ascontiguousarray(np.concatenate(v)) for k, v in parts.items()
           if k not in ("len", "outcome")}
    out["len"] = np.array(parts["len"], np.int64)
    out["outcome"] = np.array(parts["outcome"], np.int64)
    return out, g0s, (tau_inv, cm, cval, maze, home, cv, fl)


def step_components(g: Genome, *, cells: int = 200, rounds: int = 5,
                    max_steps: int = MAX_STEPS) -> dict:
    """Ns per step of each part of a step (module docstring) over ``cells`` recorded map
    trials of genome ``g``, one thread, the best of ``rounds``; JSON-ready."""
    p, cond = g.params, g.conditions
    rec, g0s, (tau_inv, cm, cval, maze, home, cv, fl) = _record(g, cells, max_steps)
    steps = int(rec["len"].sum())
    walls, grid, cell_start, cell_walls, junctions, goals, checkpoints = maze
    out_buf = np.empty(SENSORS.shape[1])
    jobs = {
        "step": lambda: _whole(g0s, tau_inv, p.theta, p.w, p.ws, cm, cval, SENSORS, *maze, home,
                               cv, fl, max_steps),
        "sense": lambda: _sense(rec["pose"], SENSORS, cv[K.C_RANGE_MM], walls, grid, cell_start,
                                cell_walls, out_buf),
        "cos_sin": lambda: _cos_sin(rec["pose"]),
        "network": lambda: _network(rec["gamma"], rec["act"], rec["inputs"], tau_inv, p.theta,
                                    p.w, p.ws, cm, cval, np.empty((0, p.w.shape[0]))),
        "copies": lambda: _copies(rec["gamma"], rec["act"]),
        "sigmoids": lambda: _sigmoids(rec["gamma"], p.theta),
        "motion": lambda: _motion(rec["cmd"], rec["len"], walls, grid, cell_start, cell_walls,
                                  junctions, goals, checkpoints, cv, fl, home),
        "commands": lambda: _commands(rec["act"], rec["inputs"], float(cond.cmd_max)),
    }
    # the drivers run the recorded states: each network step from its recorded start gives
    # the next recorded state, and the motion replay ends every trial as it ended
    nxt = np.empty_like(rec["next"])
    _network(rec["gamma"], rec["act"], rec["inputs"], tau_inv, p.theta, p.w, p.ws, cm, cval, nxt)
    replay_identical = bool(np.array_equal(nxt, rec["next"])) and int(
        jobs["motion"]()) == int(rec["outcome"].sum())
    ns = {}  # the drivers are serial kernels: each runs on the calling thread alone
    for name, job in jobs.items():
        job()  # compile, and warm the caches
        best = math.inf
        for _ in range(max(1, rounds)):
            t0 = time.perf_counter()
            job()
            best = min(best, time.perf_counter() - t0)
        ns[name] = best / steps * 1e9
    # the sense driver computes cos and sin of the heading, which the kernel's sense gets
    # from the state; the network driver copies the state in, which the kernel does not
    parts = {"sense": ns["sense"] - ns["cos_sin"], "network": ns["network"] - ns["copies"],
             "motion": ns["motion"], "commands": ns["commands"]}
    parts["rest"] = ns["step"] - sum(parts.values())
    return {"genome": g.name, "network": g.network, "trials": int(g0s.shape[0]),
            "steps": steps, "rounds": rounds, "replay_identical": replay_identical,
            "ns_per_step": ns["step"],
            "ns": {k: round(v, 1) for k, v in parts.items()},
            "sigmoids_ns": round(ns["sigmoids"], 1),
            "neurons": int(p.topology.n_neurons),
            "share": {k: round(v / ns["step"], 3) for k, v in parts.items()}}
