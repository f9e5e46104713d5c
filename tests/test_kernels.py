"""Every numba kernel equals its plain-Python version (``kernel.py_func``) on random inputs.

Kernels run without fastmath (engine/_jit.py), so the compiled and the interpreted code do the
same floating-point operations in the same order: results are compared for exact equality.
A last test runs whole trials in a subprocess with NUMBA_DISABLE_JIT=1 (every kernel, callees
included, interpreted) and expects the identical TrialResult.
"""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from app.bench.reference import SplitMix64
from engine import kernels as K
from engine.conditions import Conditions
from engine.genome import decode, random_population
from engine.maze import build_maze, maze_arrays
from engine.trial import SENSORS, condition_vector, flag_vector, initial_gamma, kernel_maze

COND = Conditions()
MAZE = kernel_maze(COND)  # walls, grid, cell_start, cell_walls, junctions, goals, checkpoints
WALLS, GRID, CELL_START, CELL_WALLS, JUNCTIONS, GOALS, CHECKPOINTS = MAZE


@pytest.fixture(autouse=True)
def _quiet_uint64_overflow():
    # splitmix64 relies on uint64 wrap-around; interpreted numpy scalars warn about it
    with np.errstate(over="ignore"):
        yield


def free_poses(cond, n, rng, margin=0.0):
    """N random (x, y, heading) with the centre in a corridor (``margin`` mm inside it)."""
    maze = build_maze(cond)
    rects = np.array(maze.corridors)
    area = (rects[:, 1] - rects[:, 0] - 2 * margin) * (rects[:, 3] - rects[:, 2] - 2 * margin)
    pick = rng.choice(len(rects), size=n, p=area / area.sum())
    r = rects[pick]
    x = rng.uniform(r[:, 0] + margin, r[:, 1] - margin)
    y = rng.uniform(r[:, 2] + margin, r[:, 3] - margin)
    h = rng.uniform(-math.pi, math.pi, n)
    return x, y, h


# --- random numbers and rounding ---------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 12345, 2**63 + 17, 2**64 - 1])
def test_rng_uniform_matches_py_func_and_an_independent_splitmix64(seed):
    jit_state = np.array([seed], dtype=np.uint64)
    py_state = np.array([seed], dtype=np.uint64)
    ref = SplitMix64(seed)
    draws = []
    for _ in range(500):
        a = K.rng_uniform(jit_state)
        b = K.rng_uniform.py_func(py_state)
        c = ref.uniform()
        assert a == b == c
        assert jit_state[0] == py_state[0] == np.uint64(ref.state)
        draws.append(a)
    draws = np.array(draws)
    assert draws.min() >= 0.0 and draws.max() < 1.0
    assert 0.4 < draws.mean() < 0.6  # a stream, not a constant


def test_splitmix64_matches_py_func():
    rng = np.random.default_rng(1)
    for z in rng.integers(0, 2**63, size=200, dtype=np.uint64):
        assert K.splitmix64(np.uint64(z)) == K.splitmix64.py_func(np.uint64(z))


def test_round_half_even_matches_numpy_rint():
    rng = np.random.default_rng(2)
    values = np.concatenate([
        rng.uniform(-12.0, 12.0, 5000),
        np.arange(-20, 21) + 0.5,  # exact halves go to the even neighbour
        np.arange(-20, 21).astype(float),
        np.nextafter(np.arange(-20, 21) + 0.5, np.inf),
        np.nextafter(np.arange(-20, 21) + 0.5, -np.inf),
        # large whole numbers (numba's math.floor returns int64, so the kernel's domain is
        # |v| < 2**63; wheel commands are at most 1000)
        [2.0**52 + 1, -(2.0**52) - 1, 1e15 + 0.5, -1e15 - 0.5, 0.0],
    ])
    expected = np.rint(values)
    jit = np.array([K.round_half_even(v) for v in values])
    py = np.array([K.round_half_even.py_func(v) for v in values])
    # == also equates -0.0 and 0.0: rint(-0.4) is -0.0, the kernel gives 0.0 (same command)
    assert np.array_equal(jit, expected)
    assert np.array_equal(py, expected)
    assert K.round_half_even(2.5) == 2.0 and K.round_half_even(3.5) == 4.0
    assert K.round_half_even(-2.5) == -2.0 and K.round_half_even(-3.5) == -4.0


def _libm_is_glibc_fma_exp() -> bool:
    """Whether this machine's libm exp should be the one exp_glibc writes out: glibc 2.28 or
    later on x86-64, whose libm picks its FMA build on a CPU with FMA and AVX2."""
    import platform

    import llvmlite.binding as llvm

    lib, ver = platform.libc_ver()
    if platform.machine() != "x86_64" or lib != "glibc":
        return False
    if tuple(int(v) for v in ver.split(".")[:2]) < (2, 28):
        return False
    host = llvm.get_host_cpu_features()
    return bool(host.get("fma", False) and host.get("avx2", False))


def test_exp_glibc_is_libms_exp_bit_for_bit():
    """exp_glibc (the vectorisable exp of the lanes kernel) against math.exp (libm) on 2.1
    million arguments over its whole range, and its range test at the edges."""
    if numba.config.DISABLE_JIT:
        pytest.skip("exp_glibc's intrinsics run compiled only (the kernels call libm then)")
    if not _libm_is_glibc_fma_exp():
        pytest.skip("libm here is not glibc's FMA exp: the lanes kernel calls libm instead")
    assert K.exp_glibc_matches_libm()
    rng = np.random.default_rng(11)
    xs = np.concatenate([rng.uniform(-511.99, 511.99, 1_000_000),
                         rng.normal(0.0, 4.0, 1_000_000),
                         # every table entry at both ends of its interval
                         (np.arange(-65536, 65536) + rng.uniform(-0.5, 0.5, 131072))
                         * math.log(2) / 128,
                         np.array([1e-16, -1e-16, 2.0 ** -54, -(2.0 ** -54), 511.999, -511.999,
                                   math.log(2), 0.5, -0.5, 30.0, -30.0])])
    out = np.empty_like(xs)
    K._exp_glibc_many(xs, out)
    assert all(K.exp_glibc_in_range(x) for x in xs[:2_000_000])
    ref = np.array([math.exp(x) for x in xs.tolist()])
    bad = np.flatnonzero(out.view(np.int64) != ref.view(np.int64))
    assert bad.size == 0, xs[bad[:5]]
    # the edges of the range: libm's other paths (tiny, large, inf, nan) are not written out
    for x, inside in [(2.0 ** -54, 1), (np.nextafter(2.0 ** -54, 0.0), 0), (0.0, 0), (-0.0, 0),
                      (np.nextafter(512.0, 0.0), 1), (512.0, 0), (-512.0, 0), (1e300, 0),
                      (math.inf, 0), (-math.inf, 0), (math.nan, 0)]:
        assert K.exp_glibc_in_range(x) == inside, x


def test_exp_glibc_needs_a_target_with_fma(monkeypatch):
    """exp_glibc is used only where numba compiles for FMA: with a named, portable target
    (NUMBA_CPU_NAME) its fused multiply-adds would be software calls."""
    import llvmlite.binding as llvm

    monkeypatch.setattr(numba.config, "CPU_NAME", "generic")
    monkeypatch.setattr(numba.config, "CPU_FEATURES", None)
    assert K._compiles_with_fma() is False
    monkeypatch.setattr(numba.config, "CPU_FEATURES", "+sse4.2,+avx2")
    assert K._compiles_with_fma() is False
    monkeypatch.setattr(numba.config, "CPU_FEATURES", "+avx2,+fma")
    assert K._compiles_with_fma() is True
    monkeypatch.setattr(numba.config, "CPU_NAME", None)
    monkeypatch.setattr(numba.config, "CPU_FEATURES", None)
    assert K._compiles_with_fma() is bool(llvm.get_host_cpu_features().get("fma", False))


def test_sigmoid_and_wheel_command_match_py_func():
    rng = np.random.default_rng(3)
    for x in rng.uniform(-30, 30, 2000):
        assert K.sigmoid(x) == K.sigmoid.py_func(x) == 1.0 / (1.0 + math.exp(-x))
    for a in rng.uniform(0.0, 1.0, 2000):
        for cmd_max in (10.0, 7.0):
            jit = K.wheel_command(a, cmd_max)
            assert jit == K.wheel_command.py_func(a, cmd_max) == np.rint((2 * a - 1) * cmd_max)
            assert -cmd_max <= jit <= cmd_max


def test_motor_noise_matches_py_func():
    rng = np.random.default_rng(4)
    changed = 0
    for i in range(3000):
        cmd = float(rng.integers(-10, 11))
        p = float(rng.choice([0.0, 0.2, 0.5, 1.0]))
        s1 = np.array([rng.integers(0, 2**63)], dtype=np.uint64)
        s2 = s1.copy()
        a = K.motor_noise(cmd, p, 10.0, s1)
        b = K.motor_noise.py_func(cmd, p, 10.0, s2)
        assert a == b and s1[0] == s2[0]
        assert -10.0 <= a <= 10.0 and abs(a - cmd) <= 1.0
        if p == 0.0:
            assert a == cmd
        changed += a != cmd
    assert changed > 300  # the noise does act


# --- geometry ------------------------------------------------------------------------------

@pytest.mark.parametrize("depth", [3, 4])
def test_sense_ray_distance_and_collides_match_py_func(depth):
    cond = Conditions(depth=depth)
    walls, grid, cs, cw = kernel_maze(cond)[:4]
    rng = np.random.default_rng(5 + depth)
    x, y, h = free_poses(cond, 1500, rng)
    jit_out = np.empty(8)
    py_out = np.empty(8)
    hits = 0
    for xi, yi, hi in zip(x, y, h):
        c, s = math.cos(hi), math.sin(hi)
        K.sense(xi, yi, c, s, SENSORS, 50.0, walls, grid, cs, cw, jit_out)
        K.sense.py_func(xi, yi, c, s, SENSORS, 50.0, walls, grid, cs, cw, py_out)
        assert np.array_equal(jit_out, py_out)
        hits += np.count_nonzero(jit_out)
        assert K.collides(xi, yi, 35.0, walls, grid, cs, cw) == \
            K.collides.py_func(xi, yi, 35.0, walls, grid, cs, cw)
        assert K.cell_range(xi, yi, grid, cs) == K.cell_range.py_func(xi, yi, grid, cs)
        # a ray tested against every wall (no culling list) and through the cell's list
        lo, hi_, _ = K.cell_range(xi, yi, grid, cs)
        dx, dy = math.cos(hi + 1.0), math.sin(hi + 1.0)
        for use_list in (False, True):
            a = K.ray_distance(xi, yi, dx, dy, 200.0, walls, cw, lo, hi_, use_list)
            b = K.ray_distance.py_func(xi, yi, dx, dy, 200.0, walls, cw, lo, hi_, use_list)
            assert a == b
        # sense computes its 8 rays walls-outer; each reading is still the one ray_distance
        # gives for that sensor's ray, bit for bit
        for k in range(SENSORS.shape[1]):
            fwd, left, ca, sa = SENSORS[:, k]
            d = K.ray_distance(xi + c * fwd - s * left, yi + s * fwd + c * left,
                               c * ca - s * sa, s * ca + c * sa, 50.0, walls, cw, lo, hi_, True)
            assert jit_out[k] == max(0.0, 1.0 - d / 50.0)
    assert hits > 1000  # many rays do see a wall


# --- network -------------------------------------------------------------------------------

def _one_row_at_a_time(gamma, act, tau_inv, theta, w, ws, inputs, mask, val):
    """Eq. 1, one forward-Euler step, summed in the order of its terms."""
    new = gamma.copy()
    for i in range(len(gamma)):
        acc = -gamma[i]
        for j in range(len(gamma)):
            acc += w[i, j] * act[j]
        if i < ws.shape[0]:
            for k in range(ws.shape[1]):
                acc += ws[i, k] * inputs[k]
        new[i] = gamma[i] + acc * tau_inv[i]
    new[mask] = val[mask]
    gamma[:] = new
    act[:] = [1.0 / (1.0 + math.exp(-(g - t))) for g, t in zip(new, theta)]


@pytest.mark.parametrize("n", [1, 2, 4, 9, 11])
def test_network_step_matches_py_func(n):
    rng = np.random.default_rng(10 + n)
    for _ in range(200):
        n_in = min(n, 5)
        gamma = rng.uniform(-10, 10, n)
        theta = rng.uniform(-1, 1, n)
        act = 1.0 / (1.0 + np.exp(-(gamma - theta)))
        tau_inv = 1.0 / rng.uniform(1, 70, n)
        w = rng.uniform(-5, 5, (n, n))
        ws = rng.uniform(-5, 5, (n_in, 8))
        inputs = rng.uniform(0, 1, 8)
        mask = rng.random(n) < 0.2
        val = rng.uniform(-10, 10, n)
        g1, a1, g2, a2 = gamma.copy(), act.copy(), gamma.copy(), act.copy()
        g3, a3 = gamma.copy(), act.copy()
        for _ in range(5):
            K.network_step(g1, a1, tau_inv, theta, w, ws, inputs, mask, val)
            K.network_step.py_func(g2, a2, tau_inv, theta, w, ws, inputs, mask, val)
            _one_row_at_a_time(g3, a3, tau_inv, theta, w, ws, inputs, mask, val)
        assert np.array_equal(g1, g2) and np.array_equal(a1, a2)
        # the kernel's four-row blocks add each row's terms in the definition's order
        assert np.array_equal(g1, g3) and np.array_equal(a1, a3)
        assert np.all(g1[mask] == val[mask])


# --- robot motion and events -----------------------------------------------------------------

def _fresh_state(x, y, h):
    fs = np.zeros(K.N_FSTATE)
    fs[K.S_X], fs[K.S_Y], fs[K.S_H] = x, y, h
    fs[K.S_COS], fs[K.S_SIN] = math.cos(h), math.sin(h)
    ist = np.zeros(K.N_ISTATE, dtype=np.int64)
    ist[K.I_OUTCOME] = K.OUT_RUNNING
    ist[K.I_JUNCTION] = -1
    return fs, ist


@pytest.mark.parametrize("slip", [0.0, 0.1])
def test_robot_step_matches_py_func(slip):
    cond = COND.with_overrides({"slip": slip})
    cv = condition_vector(cond)
    flags = flag_vector(False, False, False)
    rng = np.random.default_rng(20)
    x, y, h = free_poses(cond, 150, rng, margin=36.0)
    outcomes = set()
    for xi, yi, hi in zip(x, y, h):
        fs1, ist1 = _fresh_state(xi, yi, hi)
        fs2, ist2 = fs1.copy(), ist1.copy()
        r1 = np.array([rng.integers(0, 2**63)], dtype=np.uint64)
        r2 = r1.copy()
        e1 = np.zeros((K.MAX_EXITS, 3), np.int64)
        e2 = e1.copy()
        cl, cr = float(rng.integers(-10, 11)), float(rng.integers(-10, 11))
        for step in range(120):
            if rng.random() < 0.1:
                cl, cr = float(rng.integers(-10, 11)), float(rng.integers(-10, 11))
            a = K.robot_step(cl, cr, fs1, ist1, r1, *MAZE, cv, flags, e1)
            b = K.robot_step.py_func(cl, cr, fs2, ist2, r2, *MAZE, cv, flags, e2)
            assert a == b
            assert np.array_equal(fs1, fs2) and np.array_equal(ist1, ist2)
            assert r1[0] == r2[0] and np.array_equal(e1, e2)
            ist1[K.I_STEP] += 1
            ist2[K.I_STEP] += 1
            if a != K.OUT_RUNNING:
                outcomes.add(a)
                break
    assert K.OUT_COLLISION in outcomes  # random driving does hit walls


def _trial_args(params, cond, sensor_noise, motor_noise, max_steps, seed, session=3):
    top = params.topology
    n = top.n_neurons
    gamma0 = initial_gamma(params, session)
    arrays = dict(
        gamma=np.empty(n), act=np.empty(n), inputs=np.zeros(8), fs=np.empty(K.N_FSTATE),
        ist=np.empty(K.N_ISTATE, np.int64), rng=np.empty(1, np.uint64),
        exits=np.zeros((K.MAX_EXITS, 3), np.int64), tr_gamma=np.zeros((max_steps, n)),
        tr_act=np.zeros((max_steps, n)), tr_inputs=np.zeros((max_steps, 8)),
        tr_cmd=np.zeros((max_steps, 2)), tr_pose=np.zeros((max_steps, 3)))
    mask, val = np.zeros(n, np.bool_), np.zeros(n)
    init = (gamma0, params.theta, mask, val, maze_arrays(cond).home, np.uint64(seed))
    static = (1.0 / params.tau, params.theta, params.w, params.ws, mask, val, SENSORS,
              *kernel_maze(cond), condition_vector(cond),
              flag_vector(sensor_noise, motor_noise), max_steps)
    return init, static, arrays


@pytest.mark.parametrize("kind,noise,slip", [("bottleneck", True, 0.0), ("full", True, 0.1),
                                             ("bottleneck", False, 0.0)])
def test_trial_init_and_advance_match_py_func(kind, noise, slip):
    cond = COND.with_overrides({"slip": slip})
    bits = random_population(kind, 6, np.random.default_rng(30))
    total_steps = 0
    for i, b in enumerate(bits):
        params = decode(kind, b)
        init, static, a1 = _trial_args(params, cond, noise, noise, 250, seed=100 + i)
        a2 = {k: v.copy() for k, v in a1.items()}
        order = ("gamma", "act", "fs", "ist", "rng")
        K.trial_init(*init, *(a1[k] for k in order))
        K.trial_init.py_func(*init, *(a2[k] for k in order))
        for k in order:
            assert np.array_equal(a1[k], a2[k]), k
        rest = ("gamma", "act", "inputs", "fs", "ist", "rng", "exits", "tr_gamma", "tr_act",
                "tr_inputs", "tr_cmd", "tr_pose")
        # in two pieces, as LiveTrial advances
        for n_steps in (37, 300):
            o1 = K.trial_advance(*static, n_steps, *(a1[k] for k in rest))
            o2 = K.trial_advance.py_func(*static, n_steps, *(a2[k] for k in rest))
            assert o1 == o2
            for k in rest:
                assert np.array_equal(a1[k], a2[k]), k
        total_steps += int(a1["ist"][K.I_STEP])
    assert total_steps > 300


@pytest.mark.parametrize("n_workers", [1, 2, 3])
def test_run_batch_matches_py_func(n_workers):
    kind = "bottleneck"
    bits = random_population(kind, 3, np.random.default_rng(40))
    from engine.genome import decode_population
    d = decode_population(kind, bits)
    n = 11
    k_trials = 7
    genome_of = np.array([0, 1, 2, 0, 1, 2, 1], np.int64)
    gamma0 = np.zeros((k_trials, n))
    gamma0[:, 9:] = d["tn0"][genome_of, np.arange(k_trials) % 12]
    seeds = np.arange(k_trials, dtype=np.uint64) * np.uint64(7919)
    mask, val = np.zeros(n, np.bool_), np.zeros((k_trials, n))
    args = (1.0 / d["tau"], d["theta"], d["w"], d["ws"], genome_of, gamma0, mask, val, seeds,
            SENSORS, *MAZE, maze_arrays(COND).home, condition_vector(COND),
            flag_vector(True, True), 150)

    def outputs():
        return (np.empty(k_trials, np.int64), np.empty(k_trials, np.int64),
                np.empty(k_trials, np.int64), np.empty(k_trials),
                np.empty(k_trials, np.int64), np.zeros((k_trials, K.MAX_EXITS, 3), np.int64))

    jit, py = outputs(), outputs()
    K.run_batch(*args, *jit, n_workers)
    K.run_batch.py_func(*args, *py, n_workers)
    for a, b in zip(jit, py):
        assert np.array_equal(a, b)
    assert np.all(jit[1] >= 1) and np.all(jit[1] <= 150)


@pytest.mark.parametrize("kind, noise, clamp, n_workers, substeps", [
    ("bottleneck", False, False, 2, 1),
    ("bottleneck", True, False, 1, 1),
    ("bottleneck", True, True, 3, 1),
    ("full", True, False, 2, 2),
    ("three-level", False, True, 2, 1),
    ("masked", True, False, 2, 1),
])
def test_lanes_give_every_trial_bit_for_bit_as_run_batch(kind, noise, clamp, n_workers,
                                                          substeps):
    """run_batch_lanes (one genome's trials, LANES side by side per thread, their networks
    stepped together) against run_batch, trial by trial: outcome, steps, first checkpoint,
    F_OA sum and every junction exit. 150 trials over 1-3 workers (more than LANES per
    worker): lanes refill as trials end, and some stay idle at the end."""
    from engine.genome_file import load_genome
    from engine.trial import run_trials

    # a shipped champion of the kind: trials of many lengths (random genomes mostly stand
    # still until the time runs out)
    g = load_genome(Path(__file__).resolve().parent.parent / "genomes" / f"{kind}-best.json")
    p = g.params
    cond = dataclasses.replace(g.conditions, net_substeps=substeps)
    top = p.topology
    rng = np.random.default_rng(7)
    k = 150
    assert k > 3 * K.LANES
    gamma0 = np.zeros((k, top.n_neurons))
    gamma0[:, list(top.task)] = rng.uniform(-10, 10, (k, len(top.task)))
    seeds = rng.integers(0, 2 ** 63, k).astype(np.uint64)
    kw = dict(sensor_noise=noise, motor_noise=noise, max_steps=1500, threads=min(n_workers, 2))
    if clamp:
        mask = np.zeros(top.n_neurons, np.bool_)
        mask[list(top.bottleneck)[:2] or [5, 6]] = True
        val = np.zeros((k, top.n_neurons))
        val[:, mask] = rng.uniform(-10, 10, (k, 2))
        kw.update(clamp_mask=mask, clamp_val=val, stop_at_checkpoint=True)
    args = (p.tau, p.theta, p.w, p.ws, np.zeros(k, np.int64), gamma0, seeds, cond)
    one = run_trials(*args, lanes=False, **kw)
    lanes = run_trials(*args, lanes=True, **kw)
    auto = run_trials(*args, **kw)  # one genome, at least LANES trials: lanes
    for field in ("outcome", "steps", "p_first", "f_oa_sum", "n_exits", "exits"):
        assert np.array_equal(getattr(one, field), getattr(lanes, field)), field
        assert np.array_equal(getattr(one, field), getattr(auto, field)), field
    assert len(set(one.steps.tolist())) > 5  # trials of many lengths: lanes ended apart
    if n_workers == 3:  # three workers on numba's threads: the kernel's own count
        out = [np.empty(k, np.int64), np.empty(k, np.int64), np.empty(k, np.int64),
               np.empty(k), np.empty(k, np.int64), np.zeros((k, K.MAX_EXITS, 3), np.int64)]
        mazes = kernel_maze(cond)
        K.run_batch_lanes(1.0 / p.tau, p.theta, p.w, p.ws, gamma0, kw["clamp_mask"],
                          kw["clamp_val"], seeds, SENSORS, *mazes, maze_arrays(cond).home,
                          condition_vector(cond), flag_vector(noise, noise, True), 1500, *out, 3,
                          True, K.exp_glibc_matches_libm())
        assert np.array_equal(out[1], one.steps) and np.array_equal(out[0], one.outcome)


@pytest.mark.parametrize("rows", [False, True])
def test_lanes_network_step_refuses_arrays_of_other_shapes(rows):
    """The lanes step reads and writes whole rows of LANES values: an array of another width
    or length is refused, not read or written past its end."""
    if rows and numba.config.DISABLE_JIT:
        pytest.skip("the row intrinsics run compiled only")
    n, L = 11, K.LANES

    def args(cols=L, rows_in=8, n_a=n):
        return (np.zeros((n, cols)), np.zeros((n_a, cols)), np.zeros((n, cols)), np.zeros(cols),
                np.ones(n), np.zeros(n), np.zeros((n, n)), np.zeros((5, 8)),
                np.zeros((rows_in, cols)), np.zeros(n, np.bool_), np.zeros((n, cols)), rows, False)

    K.network_step_lanes(*args())
    for bad in (args(cols=L // 2), args(cols=L + 1), args(rows_in=7), args(n_a=n - 1)):
        with pytest.raises(ValueError, match="LANES columns"):
            K.network_step_lanes(*bad)


@pytest.mark.parametrize("rows, glibc_exp", [(False, False), (True, False), (False, True),
                                             (True, True)])
def test_lanes_network_step_is_the_same_by_rows_or_loops_and_either_exp(rows, glibc_exp):
    """network_step_lanes's two ways of summing (vector rows, loops over lanes) and two ways
    to the sigmoids (exp_glibc vectorised, libm), each against network_step lane by lane, on
    states that take the sigmoid outside exp_glibc's range too: a neuron held at its own bias
    (exp of -0), one at 600 past it (exp of -600) and one that runs away (weights of 1e3)."""
    if (rows or glibc_exp) and numba.config.DISABLE_JIT:
        pytest.skip("the row intrinsics and exp_glibc run compiled only")
    if glibc_exp and not K.exp_glibc_matches_libm():
        pytest.skip("exp_glibc is not this machine's libm exp (the kernels do not use it)")
    rng = np.random.default_rng(12)
    n, lanes = 11, K.LANES
    for trial in range(20):
        tau_inv = 1.0 / rng.uniform(1.0, 70.0, n)
        theta = rng.uniform(-1, 1, n)
        w = rng.uniform(-5, 5, (n, n)) * (rng.random((n, n)) < 0.7)
        ws = rng.uniform(-5, 5, (5, 8))
        if trial % 4 == 3:
            w[4, :] = 1e3
        clamp_mask = np.zeros(n, np.bool_)
        CV = np.zeros((n, lanes))
        if trial % 2:
            clamp_mask[[5, 6]] = True
            CV[5] = theta[5]  # sigmoid(0): exp(-0), below exp_glibc's range
            # exp of -600 and of +600, past exp_glibc's range both, and ordinary values
            CV[6] = rng.choice([theta[6] + 600.0, theta[6] - 600.0, rng.uniform(-10, 10)], lanes)
        G = rng.uniform(-15, 15, (n, lanes))
        A = 1.0 / (1.0 + np.exp(-(G - theta[:, None])))
        IN = rng.uniform(0, 1, (8, lanes))
        ref_g, ref_a = G.copy(), A.copy()
        for ln in range(lanes):
            g, a = ref_g[:, ln].copy(), ref_a[:, ln].copy()
            K.network_step(g, a, tau_inv, theta, w, ws, IN[:, ln].copy(), clamp_mask, CV[:, ln])
            ref_g[:, ln], ref_a[:, ln] = g, a
        for _ in range(3):  # later steps from the kernel's own state
            NG, acc = np.zeros((n, lanes)), np.zeros(lanes)
            K.network_step_lanes(G, A, NG, acc, tau_inv, theta, w, ws, IN, clamp_mask, CV, rows,
                                 glibc_exp)
            assert np.array_equal(G.view(np.int64), ref_g.view(np.int64))
            assert np.array_equal(A.view(np.int64), ref_a.view(np.int64))
            for ln in range(lanes):
                g, a = ref_g[:, ln].copy(), ref_a[:, ln].copy()
                K.network_step(g, a, tau_inv, theta, w, ws, IN[:, ln].copy(), clamp_mask,
                               CV[:, ln])
                ref_g[:, ln], ref_a[:, ln] = g, a
        if trial % 2:
            assert A[5, 0] == 0.5


def test_lanes_are_refused_for_several_genomes():
    from engine.trial import run_trials

    bits = random_population("bottleneck", 2, np.random.default_rng(3))
    from engine.genome import decode_population
    d = decode_population("bottleneck", bits)
    import numba

    before = numba.get_num_threads()
    with pytest.raises(ValueError, match="one genome"):
        run_trials(d["tau"], d["theta"], d["w"], d["ws"], np.zeros(20, np.int64),
                   np.zeros((20, 11)), np.zeros(20, np.uint64), COND, sensor_noise=False,
                   motor_noise=False, lanes=True, threads=1)
    assert numba.get_num_threads() == before  # refused before the thread count was set


# --- a whole trial with the JIT switched off ----------------------------------------------------

_NO_JIT_SCRIPT = r"""
import json, sys
import numpy as np
np.seterr(over="ignore")
from engine.genome import decode, random_population
from engine.trial import run_trial, run_trials
from engine.conditions import Conditions
bits = random_population("bottleneck", 2, np.random.default_rng(50))
p = decode("bottleneck", bits[0])
out = {}
out["trial"] = run_trial(p, session=2, sensor_noise=True, motor_noise=True, seed=9,
                         max_steps=160, trace=True).to_dict()
cond = Conditions().with_overrides({"slip": 0.1})
out["slip"] = run_trial(p, cond, session=5, sensor_noise=True, motor_noise=True, seed=10,
                        max_steps=120).to_dict()
q = decode("bottleneck", bits[1])
g0 = np.zeros((3, 11)); g0[:, 9:] = q.tn0[:3]
b = run_trials(q.tau, q.theta, q.w, q.ws, np.zeros(3, np.int64), g0,
               np.array([1, 2, 3], np.uint64), Conditions(), sensor_noise=True,
               motor_noise=True, max_steps=100, threads=1)
out["batch"] = {"outcome": b.outcome.tolist(), "steps": b.steps.tolist(),
                "f_oa_sum": b.f_oa_sum.tolist(), "exits": b.exits.tolist(),
                "p_first": b.p_first.tolist()}
# one genome's 70 trials on 2 workers (more than LANES each: lanes refill): the lanes
# kernel, interpreted (its loops, libm's exp) and compiled (vector rows, exp_glibc)
from engine.kernels import LANES
assert 70 > 2 * LANES
g0 = np.zeros((70, 11)); g0[:, 9:] = np.linspace(-10, 10, 140).reshape(70, 2)
b = run_trials(q.tau, q.theta, q.w, q.ws, np.zeros(70, np.int64), g0,
               np.arange(70, dtype=np.uint64), Conditions(), sensor_noise=True,
               motor_noise=True, max_steps=40, threads=2, lanes=True)
out["lanes"] = {"outcome": b.outcome.tolist(), "steps": b.steps.tolist(),
                "f_oa_sum": b.f_oa_sum.tolist(), "exits": b.exits.tolist(),
                "p_first": b.p_first.tolist()}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_trial_without_jit_gives_the_identical_result(root):
    def run(disable):
        env = dict(os.environ)
        env["NUMBA_DISABLE_JIT"] = "1" if disable else "0"
        res = subprocess.run([sys.executable, "-c", _NO_JIT_SCRIPT], cwd=root, env=env,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        return json.loads(res.stdout.strip().splitlines()[-1])

    interpreted = run(True)
    compiled = run(False)
    assert interpreted == compiled
    assert len(compiled["trial"]["trace"]["pose"]) == compiled["trial"]["steps"] > 0


_REFCOUNT_SCRIPT = r"""
import json, re
import numpy as np
from engine import kernels as K
from engine.trial import SENSORS, condition_vector, flag_vector, kernel_maze
from engine.conditions import Conditions
m = kernel_maze(Conditions())
fs = np.zeros(K.N_FSTATE); fs[K.S_Y] = 100.0; fs[K.S_SIN] = 1.0
ist = np.zeros(K.N_ISTATE, np.int64); ist[K.I_JUNCTION] = -1
rng = np.zeros(1, np.uint64)
K.robot_step(5.0, 6.0, fs, ist, rng, *m, condition_vector(Conditions()), flag_vector(1, 1),
             np.zeros((K.MAX_EXITS, 3), np.int64))
K.sense(0.0, 100.0, 0.0, 1.0, SENSORS, 50.0, *m[:4], np.zeros(8))
K.motor_noise(3.0, 0.2, 10.0, rng)
from engine.genome import decode, random_population
from engine.trial import run_trials
p = decode("bottleneck", random_population("bottleneck", 1, np.random.default_rng(1))[0])
g0 = np.zeros((20, 11))
run_trials(p.tau, p.theta, p.w, p.ws, np.zeros(20, np.int64), g0, np.zeros(20, np.uint64),
           Conditions(), sensor_noise=True, motor_noise=True, max_steps=50, lanes=True)
out = {}
for f in (K.robot_step, K.sense, K.motor_noise, K._lanes_worker, K.network_step_lanes):
    ir = "".join(f.inspect_llvm().values())
    # (no code at all would count no reference either: a kernel not compiled says so)
    out[f.__name__] = len(re.findall(r"call void @NRT_(incref|decref)", ir)) if ir else "none"
print(json.dumps(out))
"""


@pytest.mark.slow
def test_per_step_kernels_do_no_reference_counting(root, tmp_path):
    # a fresh cache: numba does not show the code of functions it loaded from its cache
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env.pop("NUMBA_DISABLE_JIT", None)
    res = subprocess.run([sys.executable, "-c", _REFCOUNT_SCRIPT], cwd=root, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    counts = json.loads(res.stdout.strip().splitlines()[-1])
    assert counts == {"robot_step": 0, "sense": 0, "motor_noise": 0, "_lanes_worker": 0,
                      "network_step_lanes": 0}
