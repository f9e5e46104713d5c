"""The numba kernels: sensing, the network step, motion, collision, whole trials and batches.

All kernels live in this one module because numba's cache is keyed on the caller's file: a
helper edited in another file could leave a stale compiled caller behind. They are free
functions over flat float64 / int64 arrays; the caller allocates every output. The thin,
checked layer around them is ``engine.trial``.

One control step (MODEL.md section 2), in this order:

1. read the 8 IR sensors: one ray each from its pose; d = distance to the first wall along the
   ray (only the walls the culling grid lists for the robot's cell are tested);
   value = max(0, 1 - d / range); with sensor noise value * (1 + u), u ~ U[-n, n], clipped to
   [0, 1];
2. one forward-Euler network step with those inputs (``network_step``), or ``net_substeps``
   of them with the inputs held (a reading of MODEL.md section 9; default 1);
3. wheel commands from the updated motor activities, cmd = rint((2A - 1) * cmd_max) rounding
   half to even; with motor noise each wheel's command moves by +-1 with probability p;
   clipped to [-cmd_max, cmd_max];
4. move: differential drive integrated as an exact arc over dt (a line when the wheels are
   equal), wheel speed = cmd * mm_s_per_unit * (1 + u), u ~ U[-slip, slip] when slip > 0;
5. collision (body disc closer than its radius to a wall) ends the trial; so does a goal;
6. junction exits (turns) and the first-turn checkpoints P1 / P2 are recorded.

Random numbers come from splitmix64 on a one-element uint64 state (``rng``), seeded per trial
by the caller; draws happen in the order above (8 sensor draws; per wheel one draw, and a
second for the sign when the command changes; 2 slip draws), so a trial depends on its seed
only, never on the thread that runs it.
"""

from __future__ import annotations

import functools
import math
import struct
from decimal import Decimal, localcontext
from fractions import Fraction

import llvmlite.binding as llvm
import numba
import numpy as np
from llvmlite import ir
from numba import prange, types
from numba.core import cgutils
from numba.core.extending import intrinsic

from ._jit import njit, njit_leaf, njit_parallel

# conditions vector (engine.trial.condition_vector)
C_DT_S, C_CMD_MAX, C_MM_S_PER_UNIT, C_SLIP, C_SENSOR_NOISE, C_MOTOR_NOISE_P, C_RANGE_MM, \
    C_HALF_WIDTH_MM, C_AXLE_MM, C_RADIUS_MM, C_NET_SUBSTEPS = range(11)
N_COND = 11
# flags vector
F_SENSOR_NOISE, F_MOTOR_NOISE, F_STOP_AT_CHECKPOINT = range(3)
N_FLAGS = 3
# float state of a trial
S_X, S_Y, S_H, S_COS, S_SIN, S_FSUM = range(6)
N_FSTATE = 6
# int state of a trial
I_STEP, I_OUTCOME, I_PFIRST, I_JUNCTION, I_NEXITS, I_LAST_CMD_L, I_LAST_CMD_R = range(7)
N_ISTATE = 7
# outcomes (I_OUTCOME): a goal number 1.., or one of these
OUT_RUNNING = -9
OUT_TIMEOUT = 0
OUT_COLLISION = -1
OUT_CHECKPOINT = -2  # stopped at P1 / P2 (BN clamp map trials)
MAX_EXITS = 64  # junction exits kept per trial (junction, side 0 = L / 1 = R, step)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@njit
def splitmix64(z):
    """The splitmix64 finaliser of a uint64."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit_leaf
def rng_uniform(rng):
    """Next uniform double in [0, 1) from the splitmix64 stream in ``rng[0]``."""
    s = rng[0] + _GOLDEN
    rng[0] = s
    return uniform_of(s)


@njit
def uniform_of(s):
    """The uniform double in [0, 1) of splitmix64 state ``s`` (the state after the step).

    For loops that keep the state in a local and store it back once: ``rng_uniform`` reads
    and writes ``rng[0]`` on every draw, a chain through memory."""
    return float(splitmix64(s) >> _S11) * _INV53


@njit
def round_half_even(v):
    """``v`` rounded to the nearest integer, halves to even (as numpy's rint)."""
    r = math.floor(v)
    d = v - r
    if d > 0.5 or (d == 0.5 and (r - 2.0 * math.floor(0.5 * r)) != 0.0):
        r += 1.0
    return r


@njit
def sigmoid(x):
    """The logistic function 1 / (1 + exp(-x))."""
    return 1.0 / (1.0 + math.exp(-x))


# --- libm's exp, in a form the compiler vectorises -------------------------------------------
#
# A sigmoid is one libm ``exp``: a call the compiler cannot vectorise, so each of the lanes
# kernel's lanes makes its own call per neuron and step. ``exp_glibc`` is the algorithm of
# glibc's exp (glibc 2.28 and later; the build x86-64 glibc selects on a CPU with FMA and AVX2),
# written out operation by operation: x = k ln2/128 + r, exp(x) = 2^(k/128) (1 + tail_k +
# p(r)), with the same table, constants and fused multiply-adds, so that it gives libm's
# result bit for bit wherever libm takes that path (2^-54 <= |x| < 512;
# ``exp_glibc_in_range``). Outside it, and on any machine where ``exp_glibc_matches_libm``
# finds a different libm, the kernels call libm itself: results never depend on which path
# ran. Only the lanes kernel uses it; the one-trial kernels call libm.

@intrinsic
def _fma(typingctx, a, b, c):
    """Return a * b + c, rounded once (LLVM's fma; one instruction on a CPU with FMA)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return sig, codegen


@intrinsic
def _f64_bits(typingctx, a):
    """The IEEE bits of a float64, as an int64."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return sig, codegen


@intrinsic
def _bits_f64(typingctx, a):
    """The float64 with these IEEE bits."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return sig, codegen


def _exp_table():
    """The table of 2^(k/128), k = 0..127, of glibc's exp, from first principles.

    H_k, the double nearest 2^(k/128), is kept as its bits less k << 45 (the exponent that k
    adds back); tail_k is the double nearest 2^(k/128) / H_k - 1."""
    tail = np.empty(128)
    scale_bits = np.empty(128, np.int64)
    with localcontext() as ctx:
        ctx.prec = 60
        for k in range(128):
            exact = Fraction(Decimal(2) ** (Decimal(k) / Decimal(128)))
            h = float(exact)  # rounds to nearest
            tail[k] = float(exact / Fraction(h) - 1)
            scale_bits[k] = struct.unpack("<q", struct.pack("<d", h))[0] - (k << 45)
    return tail, scale_bits


_EXP_TAIL, _EXP_SCALE_BITS = _exp_table()
_EXP_INV_LN2_N = float.fromhex("0x1.71547652b82fep0") * 128
_EXP_SHIFT = float.fromhex("0x1.8p52")
_EXP_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")
_EXP_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")
_EXP_C2 = float.fromhex("0x1.ffffffffffdbdp-2")
_EXP_C3 = float.fromhex("0x1.555555555543cp-3")
_EXP_C4 = float.fromhex("0x1.55555cf172b91p-5")
_EXP_C5 = float.fromhex("0x1.1111167a4d017p-7")


@njit_leaf
def exp_glibc(x):
    """exp(x) by glibc's algorithm, branch-free; libm's result for 2^-54 <= |x| < 512."""
    kd = _fma(_EXP_INV_LN2_N, x, _EXP_SHIFT)  # k = round(x 128 / ln 2), in the low bits
    ki = _f64_bits(kd)
    kd -= _EXP_SHIFT
    r = _fma(kd, _EXP_NEG_LN2_LO_N, _fma(kd, _EXP_NEG_LN2_HI_N, x))
    idx = ki & 127
    tail = _EXP_TAIL[idx]
    scale = _bits_f64(_EXP_SCALE_BITS[idx] + (ki << 45))
    r2 = r * r
    tmp = _fma(r2 * r2, _fma(r, _EXP_C5, _EXP_C4), _fma(r2, _fma(r, _EXP_C3, _EXP_C2), tail + r))
    return _fma(scale, tmp, scale)


@njit_leaf
def exp_glibc_in_range(x):
    """1 where glibc's exp takes the path exp_glibc follows (2^-54 <= |x| < 512), else 0."""
    top = (_f64_bits(x) >> 52) & 0x7FF
    return 1 if (top >= 0x3C9) & (top < 0x408) else 0


@njit_leaf
def _exp_glibc_many(xs, out):
    for i in range(xs.shape[0]):
        out[i] = exp_glibc(xs[i]) if exp_glibc_in_range(xs[i]) else math.exp(xs[i])


def _compiles_with_fma() -> bool:
    """Whether numba compiles for a CPU with FMA (without it, each of exp_glibc's fused
    multiply-adds is a software call, slower than libm's exp)."""
    if numba.config.CPU_FEATURES is not None:
        return "+fma" in numba.config.CPU_FEATURES.split(",")
    if numba.config.CPU_NAME not in (None, "host"):
        return False  # a named target (a portable cache): do not assume FMA
    return bool(llvm.get_host_cpu_features().get("fma", False))


@functools.cache
def exp_glibc_matches_libm() -> bool:
    """Whether the lanes kernel may use exp_glibc: numba's JIT is on (NUMBA_DISABLE_JIT: the
    kernels call libm), compiles for a CPU with FMA, and exp_glibc gives libm's exp here, bit
    for bit, on a fixed set of 300 001 arguments over (-512, 512) (every table entry many
    times over). Checked once per process."""
    if numba.config.DISABLE_JIT or not _compiles_with_fma():
        return False
    xs = np.concatenate([np.linspace(-511.9, 511.9, 200_001),
                         np.random.default_rng(0).normal(0.0, 8.0, 100_000)])
    out = np.empty_like(xs)
    _exp_glibc_many(xs, out)
    ref = np.array([math.exp(v) for v in xs.tolist()])
    return bool(np.array_equal(out.view(np.int64), ref.view(np.int64)))


# --- geometry --------------------------------------------------------------------------------

@njit_leaf
def cell_range(x, y, grid, cell_start):
    """(lo, hi, use_list): the culling-grid entries for position (x, y), or all walls."""
    # times the reciprocal, not divided by the cell size: off the critical path of a step. A
    # point within rounding of a cell edge may land in the neighbouring cell; each cell lists
    # every wall within reach + 1 mm of any point of it, so that cell sees the same walls.
    inv = 1.0 / grid[2]
    ci = int(math.floor((x - grid[0]) * inv))
    cj = int(math.floor((y - grid[1]) * inv))
    nx = int(grid[3])
    ny = int(grid[4])
    if ci < 0 or cj < 0 or ci >= nx or cj >= ny:
        return 0, 0, False
    c = ci * ny + cj
    return cell_start[c], cell_start[c + 1], True


@njit_leaf
def ray_distance(ox, oy, dx, dy, max_d, walls, cell_walls, lo, hi, use_list):
    """Distance along the unit ray (dx, dy) from (ox, oy) to the first wall, at most max_d.

    One ray at a time: the definition that ``sense`` computes eight of at once (the tests
    hold the two equal, bit for bit).
    """
    best = max_d
    n = hi - lo if use_list else walls.shape[0]
    for q in range(n):
        w = cell_walls[lo + q] if use_list else q
        x0 = walls[w, 0]
        y0 = walls[w, 1]
        x1 = walls[w, 2]
        y1 = walls[w, 3]
        if x0 == x1:  # vertical wall
            if dx != 0.0:
                t = (x0 - ox) / dx
                if t >= 0.0 and t < best:
                    yy = oy + t * dy
                    if yy >= y0 and yy <= y1:
                        best = t
        else:  # horizontal wall
            if dy != 0.0:
                t = (y0 - oy) / dy
                if t >= 0.0 and t < best:
                    xx = ox + t * dx
                    if xx >= x0 and xx <= x1:
                        best = t
    return best


@njit_leaf
def sense(x, y, c, s, sensors, range_mm, walls, grid, cell_start, cell_walls, out):
    """Noise-free IR readings of a robot at (x, y) with heading cos c, sin s into ``out``.

    ``sensors`` is the (4, 8) table of ``constants.sensor_table``. Each reading is the one of
    ``ray_distance`` along the sensor's ray, computed walls-outer: per wall of the robot's cell,
    all 8 rays at once, with selects instead of branches, which LLVM vectorises (2.2x faster
    than one ray at a time). The first hit is the smallest t, and ties are equal values, so
    the order walls are met in does not matter: the result is bit-identical to ray_distance.
    """
    lo, hi, use_list = cell_range(x, y, grid, cell_start)
    n_rays = sensors.shape[1]
    for k in range(n_rays):
        out[k] = range_mm  # the nearest hit so far, along ray k
    n = hi - lo if use_list else walls.shape[0]
    for q in range(n):
        w = cell_walls[lo + q] if use_list else q
        x0 = walls[w, 0]
        y0 = walls[w, 1]
        x1 = walls[w, 2]
        y1 = walls[w, 3]
        vertical = x0 == x1
        for k in range(n_rays):
            fwd = sensors[0, k]
            left = sensors[1, k]
            ca = sensors[2, k]
            sa = sensors[3, k]
            ox = x + c * fwd - s * left
            oy = y + s * fwd + c * left
            dx = c * ca - s * sa
            dy = s * ca + c * sa
            best = out[k]
            if vertical:
                t = (x0 - ox) / dx if dx != 0.0 else -1.0
                u = oy + t * dy
                hit = (t >= 0.0) & (t < best) & (u >= y0) & (u <= y1)
            else:
                t = (y0 - oy) / dy if dy != 0.0 else -1.0
                u = ox + t * dx
                hit = (t >= 0.0) & (t < best) & (u >= x0) & (u <= x1)
            out[k] = t if hit else best
    for k in range(n_rays):
        d = out[k]
        # nothing in range reads 0 (1 - range / range, exactly), without the division
        out[k] = 0.0 if d == range_mm else 1.0 - d / range_mm


@njit_leaf
def collides(x, y, radius, walls, grid, cell_start, cell_walls):
    """True when the body disc at (x, y) is closer than ``radius`` to a wall."""
    lo, hi, use_list = cell_range(x, y, grid, cell_start)
    r2 = radius * radius
    n = hi - lo if use_list else walls.shape[0]
    for q in range(n):
        w = cell_walls[lo + q] if use_list else q
        px = min(max(x, walls[w, 0]), walls[w, 2])
        py = min(max(y, walls[w, 1]), walls[w, 3])
        if (x - px) * (x - px) + (y - py) * (y - py) < r2:
            return True
    return False


@njit_leaf
def in_rect(x, y, r):
    """True when (x, y) lies in r = (x0, x1, y0, y1), edges included."""
    return x >= r[0] and x <= r[1] and y >= r[2] and y <= r[3]


# --- network ---------------------------------------------------------------------------------

@njit_leaf
def network_step(gamma, act, tau_inv, theta, w, ws, inputs, clamp_mask, clamp_val):
    """One forward-Euler step of Eq. 1, in place.

    On entry ``act`` holds A = sigma(gamma - theta) of the current state; on exit ``gamma`` is
    the next state and ``act`` its activities. Neurons with ``clamp_mask`` set are held at
    ``clamp_val``. Sensor weights ``ws`` feed the first ``ws.shape[0]`` neurons.
    """
    n = gamma.shape[0]
    n_in = ws.shape[0]
    n_sens = ws.shape[1]
    # Rows are summed four at a time: four independent chains of additions keep the FPU busy
    # where one chain waits on each add's latency. Each row still adds its terms in the same
    # order (-gamma_i, then j = 0..n-1, then the sensors k = 0..7), so the result is
    # bit-identical to summing one row at a time. A last block of fewer than four rows repeats
    # its last row (r1..r3 clip at n - 1): the repeat computes the same value from the same
    # old state, so storing it twice changes nothing.
    last = n - 1
    for i in range(0, n, 4):
        r1 = min(i + 1, last)
        r2 = min(i + 2, last)
        r3 = min(i + 3, last)
        a0 = -gamma[i]
        a1 = -gamma[r1]
        a2 = -gamma[r2]
        a3 = -gamma[r3]
        for j in range(n):
            aj = act[j]
            a0 += w[i, j] * aj
            a1 += w[r1, j] * aj
            a2 += w[r2, j] * aj
            a3 += w[r3, j] * aj
        if i < n_in:
            for k in range(n_sens):
                ik = inputs[k]
                a0 += ws[i, k] * ik
                if r1 < n_in:
                    a1 += ws[r1, k] * ik
                if r2 < n_in:
                    a2 += ws[r2, k] * ik
                if r3 < n_in:
                    a3 += ws[r3, k] * ik
        g0 = gamma[i] + a0 * tau_inv[i]
        g1 = gamma[r1] + a1 * tau_inv[r1]
        g2 = gamma[r2] + a2 * tau_inv[r2]
        g3 = gamma[r3] + a3 * tau_inv[r3]
        gamma[i] = g0
        gamma[r1] = g1
        gamma[r2] = g2
        gamma[r3] = g3
    for i in range(n):
        if clamp_mask[i]:
            gamma[i] = clamp_val[i]
        act[i] = sigmoid(gamma[i] - theta[i])


@njit
def wheel_command(a, cmd_max):
    """Integer wheel command from a motor activity in (0, 1)."""
    return round_half_even((2.0 * a - 1.0) * cmd_max)


@njit_leaf
def motor_noise(cmd, p, cmd_max, rng):
    """``cmd`` moved by +-1 with probability ``p``, then clipped to [-cmd_max, cmd_max]."""
    if rng_uniform(rng) < p:
        cmd += 1.0 if rng_uniform(rng) < 0.5 else -1.0
    return min(max(cmd, -cmd_max), cmd_max)


# --- one step of the robot -------------------------------------------------------------------

@njit_leaf
def robot_step(cmd_l, cmd_r, fs, ist, rng, walls, grid, cell_start, cell_walls, junctions,
               goals, checkpoints, cond, flags, exits):
    """Move by one control step with integer commands; then collision, goal, turns, P1 / P2.

    Updates the trial state ``fs`` / ``ist`` and returns the outcome (OUT_RUNNING if the
    trial goes on). Does not count the step: the caller does.
    """
    vl = cmd_l * cond[C_MM_S_PER_UNIT]
    vr = cmd_r * cond[C_MM_S_PER_UNIT]
    slip = cond[C_SLIP]
    if slip > 0.0:
        vl *= 1.0 + slip * (2.0 * rng_uniform(rng) - 1.0)
        vr *= 1.0 + slip * (2.0 * rng_uniform(rng) - 1.0)
    dt = cond[C_DT_S]
    v = 0.5 * (vl + vr)
    om = (vr - vl) / cond[C_AXLE_MM]
    x = fs[S_X]
    y = fs[S_Y]
    if om == 0.0:
        x += v * dt * fs[S_COS]
        y += v * dt * fs[S_SIN]
    else:
        h1 = fs[S_H] + om * dt
        c1 = math.cos(h1)
        s1 = math.sin(h1)
        rad = v / om
        x += rad * (s1 - fs[S_SIN])
        y -= rad * (c1 - fs[S_COS])
        fs[S_H] = h1
        fs[S_COS] = c1
        fs[S_SIN] = s1
    fs[S_X] = x
    fs[S_Y] = y
    ist[I_LAST_CMD_L] = int(cmd_l)
    ist[I_LAST_CMD_R] = int(cmd_r)
    step = ist[I_STEP]

    if collides(x, y, cond[C_RADIUS_MM], walls, grid, cell_start, cell_walls):
        ist[I_OUTCOME] = OUT_COLLISION
        return OUT_COLLISION
    for g in range(goals.shape[0]):
        if in_rect(x, y, goals[g]):
            ist[I_OUTCOME] = g + 1
            return g + 1

    half = cond[C_HALF_WIDTH_MM]
    cur = ist[I_JUNCTION]
    if cur >= 0:
        dx = x - junctions[cur, 0]
        dy = y - junctions[cur, 1]
        along = dx * junctions[cur, 2] + dy * junctions[cur, 3]
        lat = dx * junctions[cur, 4] + dy * junctions[cur, 5]
        if abs(along) > half or abs(lat) > half:
            if abs(lat) > half and abs(lat) >= abs(along):
                n = ist[I_NEXITS]
                if n < exits.shape[0]:
                    exits[n, 0] = cur
                    exits[n, 1] = 0 if lat > 0.0 else 1
                    exits[n, 2] = step
                    ist[I_NEXITS] = n + 1
            ist[I_JUNCTION] = -1
            cur = -1
    if cur < 0:
        for j in range(junctions.shape[0]):
            if abs(x - junctions[j, 0]) <= half and abs(y - junctions[j, 1]) <= half:
                ist[I_JUNCTION] = j
                break
    if ist[I_PFIRST] == 0:
        if in_rect(x, y, checkpoints[0]):
            ist[I_PFIRST] = 1
        elif in_rect(x, y, checkpoints[1]):
            ist[I_PFIRST] = 2
        if ist[I_PFIRST] != 0 and flags[F_STOP_AT_CHECKPOINT]:
            ist[I_OUTCOME] = OUT_CHECKPOINT
            return OUT_CHECKPOINT
    return OUT_RUNNING


@njit_leaf
def sensor_noise(inputs, amp, rng):
    """Multiplicative sensor noise on the 8 readings, in place: value * (1 + u), u ~ U[-amp,
    amp], clipped to [0, 1]; one draw per sensor, in order (the state kept in a local)."""
    z = rng[0]
    for k in range(inputs.shape[0]):
        z += _GOLDEN
        v = inputs[k] * (1.0 + amp * (2.0 * uniform_of(z) - 1.0))
        inputs[k] = min(max(v, 0.0), 1.0)
    rng[0] = z


@njit
def f_oa_term(cl, cr, cmd_max, smax):
    """This step's Floreano-Mondada obstacle-avoidance term (Eq. 5, MODEL.md section 5)."""
    vbar = (abs(cl) + abs(cr)) / (2.0 * cmd_max)
    dv = abs(cl - cr) / (2.0 * cmd_max)
    return vbar * (1.0 - math.sqrt(dv)) * (1.0 - smax)


@njit
def trial_init(gamma0, theta, clamp_mask, clamp_val, home, seed, gamma, act, fs, ist, rng):
    """Start a trial at the home pose with initial network state ``gamma0``."""
    for i in range(gamma.shape[0]):
        gamma[i] = clamp_val[i] if clamp_mask[i] else gamma0[i]
        act[i] = sigmoid(gamma[i] - theta[i])
    fs[S_X] = home[0]
    fs[S_Y] = home[1]
    fs[S_H] = home[2]
    fs[S_COS] = math.cos(home[2])
    fs[S_SIN] = math.sin(home[2])
    fs[S_FSUM] = 0.0
    ist[I_STEP] = 0
    ist[I_OUTCOME] = OUT_RUNNING
    ist[I_PFIRST] = 0
    ist[I_JUNCTION] = -1
    ist[I_NEXITS] = 0
    ist[I_LAST_CMD_L] = 0
    ist[I_LAST_CMD_R] = 0
    rng[0] = seed


@njit
def trial_advance(tau_inv, theta, w, ws, clamp_mask, clamp_val, sensors, walls, grid,
                  cell_start, cell_walls, junctions, goals, checkpoints, cond, flags,
                  max_steps, n_steps, gamma, act, inputs, fs, ist, rng, exits,
                  tr_gamma, tr_act, tr_inputs, tr_cmd, tr_pose):
    """Run up to ``n_steps`` network-driven steps of a trial (fewer if it ends).

    ``tr_*`` arrays of length 0 record nothing; of length >= max_steps they record, at index
    ``step``, the state after that step: gamma and A of every neuron, the inputs, the
    (noisy) wheel commands and the pose (x, y, heading). Returns the outcome.
    """
    record = tr_gamma.shape[0] > 0
    cmd_max = cond[C_CMD_MAX]
    n_sub = max(1, int(cond[C_NET_SUBSTEPS]))
    n_sens = inputs.shape[0]
    for _ in range(n_steps):
        if ist[I_OUTCOME] != OUT_RUNNING:
            break
        if ist[I_STEP] >= max_steps:
            ist[I_OUTCOME] = OUT_TIMEOUT
            break
        sense(fs[S_X], fs[S_Y], fs[S_COS], fs[S_SIN], sensors, cond[C_RANGE_MM], walls, grid,
              cell_start, cell_walls, inputs)
        smax = 0.0
        if flags[F_SENSOR_NOISE]:
            sensor_noise(inputs, cond[C_SENSOR_NOISE], rng)
        for k in range(n_sens):
            if inputs[k] > smax:
                smax = inputs[k]
        for _sub in range(n_sub):  # the inputs held over the sub-steps (net_substeps)
            network_step(gamma, act, tau_inv, theta, w, ws, inputs, clamp_mask, clamp_val)
        cl = wheel_command(act[0], cmd_max)
        cr = wheel_command(act[1], cmd_max)
        if flags[F_MOTOR_NOISE]:
            p = cond[C_MOTOR_NOISE_P]
            cl = motor_noise(cl, p, cmd_max, rng)
            cr = motor_noise(cr, p, cmd_max, rng)
        fs[S_FSUM] += f_oa_term(cl, cr, cmd_max, smax)
        step = ist[I_STEP]
        robot_step(cl, cr, fs, ist, rng, walls, grid, cell_start, cell_walls, junctions, goals,
                   checkpoints, cond, flags, exits)
        ist[I_STEP] = step + 1
        if record:
            for i in range(gamma.shape[0]):
                tr_gamma[step, i] = gamma[i]
                tr_act[step, i] = act[i]
            for k in range(n_sens):
                tr_inputs[step, k] = inputs[k]
            tr_cmd[step, 0] = cl
            tr_cmd[step, 1] = cr
            tr_pose[step, 0] = fs[S_X]
            tr_pose[step, 1] = fs[S_Y]
            tr_pose[step, 2] = fs[S_H]
        if ist[I_OUTCOME] == OUT_RUNNING and ist[I_STEP] >= max_steps:
            ist[I_OUTCOME] = OUT_TIMEOUT
    return ist[I_OUTCOME]


@njit_parallel
def run_batch(tau_inv, theta, w, ws, genome_of, gamma0, clamp_mask, clamp_val, seeds, sensors,
              walls, grid, cell_start, cell_walls, junctions, goals, checkpoints, home, cond,
              flags, max_steps, out_outcome, out_steps, out_pfirst, out_fsum, out_nexits, out_exits,
              n_workers):
    """Run K independent trials in parallel, trial k with genome ``genome_of[k]``.

    tau_inv, theta: (G, N); w: (G, N, N); ws: (G, 5, 8); gamma0, clamp_val: (K, N);
    clamp_mask: (N,); seeds: (K,) uint64. Outputs are per trial; out_exits is (K, E, 3).
    ``n_workers``: the number of threads the caller set (numba.set_num_threads).
    """
    n_trials = genome_of.shape[0]
    n = gamma0.shape[1]
    n_sens = sensors.shape[1]
    # Worker q runs trials q, q + n_workers, q + 2 n_workers, ...: numba hands each thread one
    # contiguous block of a prange (set_parallel_chunksize changes nothing with the omp and
    # workqueue layers), and a population's trials come ordered by individual, whose trials
    # are alike in length (an early crash vs a 2000-step timeout). Striding spreads every
    # individual's trials over all threads. Each trial still depends on its seed only.
    n_workers = max(1, min(n_workers, n_trials))
    for q in prange(n_workers):
        for k in range(q, n_trials, n_workers):
            g = genome_of[k]
            gamma = np.empty(n)
            act = np.empty(n)
            inputs = np.empty(n_sens)
            fs = np.empty(N_FSTATE)
            ist = np.empty(N_ISTATE, dtype=np.int64)
            rng = np.empty(1, dtype=np.uint64)
            exits = np.zeros((out_exits.shape[1], 3), dtype=np.int64)
            no_trace = np.empty((0, n))
            no_trace_in = np.empty((0, n_sens))
            no_trace_2 = np.empty((0, 2))
            no_trace_3 = np.empty((0, 3))
            trial_init(gamma0[k], theta[g], clamp_mask, clamp_val[k], home, seeds[k], gamma,
                       act, fs, ist, rng)
            trial_advance(tau_inv[g], theta[g], w[g], ws[g], clamp_mask, clamp_val[k], sensors,
                          walls, grid, cell_start, cell_walls, junctions, goals, checkpoints,
                          cond, flags, max_steps, max_steps + 1, gamma, act, inputs, fs, ist, rng,
                          exits, no_trace, no_trace, no_trace_in, no_trace_2, no_trace_3)
            out_outcome[k] = ist[I_OUTCOME]
            out_steps[k] = ist[I_STEP]
            out_pfirst[k] = ist[I_PFIRST]
            out_fsum[k] = fs[S_FSUM]
            out_nexits[k] = ist[I_NEXITS]
            for e in range(out_exits.shape[1]):
                for r in range(3):
                    out_exits[k, e, r] = exits[e, r]


# --- many trials of one genome: lanes in lockstep ---------------------------------------------

LANES = 32  # trials a thread runs side by side in run_batch_lanes

# The network step of LANES trials as whole rows of LANES values. Written as loops over the
# lanes, the compiler unrolls them (their trip count is a constant) and then keeps every lane
# a scalar of its own: it cannot tell that the accumulator does not overlap the arrays it
# reads, so it does not vectorise them. These intrinsics say it in the compiled code itself:
# one row of LANES float64 is one <LANES x double> load, multiply, add or store, and the
# accumulator is a vector on the stack that the compiler keeps in registers. Every lane still
# takes one product and one sum per term, each rounded, in the loops' order (no fused
# multiply-add), so each lane's result is what network_step gives.

_ROW = ir.VectorType(ir.DoubleType(), LANES)


def _row_ptr(context, builder, aryty, ary, row):
    """Pointer to row ``row`` of a C-contiguous (n, LANES) float64 array, as one vector."""
    arr = context.make_array(aryty)(context, builder, ary)
    zero = context.get_constant(types.intp, 0)
    ptr = cgutils.get_item_pointer(context, builder, aryty, arr, [row, zero])
    return builder.bitcast(ptr, _ROW.as_pointer())


def _splat(builder, x):
    """A vector with ``x`` in every lane."""
    v = builder.insert_element(ir.Constant(_ROW, ir.Undefined), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, ir.Constant(_ROW, ir.Undefined),
                                  ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES))


def _check_rows(*arrays):
    for a in arrays:
        if not (isinstance(a, types.Array) and a.ndim == 2 and a.layout == "C"
                and a.dtype == types.float64):
            raise TypeError(f"a row intrinsic needs a C-contiguous 2-D float64 array, not {a}")


@intrinsic
def _row_acc(typingctx):
    """A LANES-wide float64 accumulator on the caller's stack."""
    sig = types.CPointer(types.float64)()

    def codegen(context, builder, signature, args):
        return builder.bitcast(cgutils.alloca_once(builder, _ROW), ir.DoubleType().as_pointer())
    return sig, codegen


@intrinsic
def _row_neg(typingctx, acc, M, i):
    """Set acc = -M[i, :]."""
    _check_rows(M)
    sig = types.void(acc, M, i)

    def codegen(context, builder, signature, args):
        row = builder.load(_row_ptr(context, builder, signature.args[1], args[1], args[2]),
                           align=8)
        builder.store(builder.fneg(row), builder.bitcast(args[0], _ROW.as_pointer()), align=8)
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def _row_axpy(typingctx, acc, a, M, j):
    """Add a * M[j, :] to acc: per lane the product, rounded, then the sum, rounded."""
    _check_rows(M)
    sig = types.void(acc, a, M, j)

    def codegen(context, builder, signature, args):
        accp = builder.bitcast(args[0], _ROW.as_pointer())
        row = builder.load(_row_ptr(context, builder, signature.args[2], args[2], args[3]),
                           align=8)
        prod = builder.fmul(_splat(builder, args[1]), row)
        builder.store(builder.fadd(builder.load(accp, align=8), prod), accp, align=8)
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def _row_euler(typingctx, NG, G, i, acc, t):
    """Set NG[i, :] = G[i, :] + acc * t."""
    _check_rows(NG, G)
    sig = types.void(NG, G, i, acc, t)

    def codegen(context, builder, signature, args):
        g = builder.load(_row_ptr(context, builder, signature.args[1], args[1], args[2]),
                         align=8)
        a = builder.load(builder.bitcast(args[3], _ROW.as_pointer()), align=8)
        out = builder.fadd(g, builder.fmul(a, _splat(builder, args[4])))
        builder.store(out, _row_ptr(context, builder, signature.args[0], args[0], args[2]),
                      align=8)
        return context.get_dummy_value()
    return sig, codegen


@njit_leaf
def network_step_lanes(G, A, NG, acc, tau_inv, theta, w, ws, IN, clamp_mask, CV, rows,
                       glibc_exp):
    """``network_step`` for LANES trials of one genome at once: G, A, NG (N, LANES), IN
    (8, LANES), CV (N, LANES) hold lane l's gamma, activities, next gamma, inputs and clamp
    values in column l; ``acc`` (LANES,) is scratch. Each lane adds its terms in
    network_step's order (-gamma_i, then j = 0..n-1, then the sensors), so every lane is
    bit-identical to network_step on its own.

    ``rows``: the sums as whole rows of vectors (the row intrinsics; compiled code only),
    else as loops over the lanes. ``glibc_exp``: the sigmoids through ``exp_glibc``,
    vectorised, where ``exp_glibc_matches_libm``, else through libm. Either way the same
    numbers."""
    n = G.shape[0]
    n_in = ws.shape[0]
    n_sens = ws.shape[1]
    # the whole-row loads and stores read and write LANES values per row: check the shapes
    # (a few compares a step) rather than read or write past an array
    if (G.shape[1] != LANES or A.shape[0] != n or A.shape[1] != LANES or NG.shape[0] != n
            or NG.shape[1] != LANES or CV.shape[0] != n or CV.shape[1] != LANES
            or IN.shape[0] != n_sens or IN.shape[1] != LANES or acc.shape[0] < LANES
            or w.shape[0] != n or w.shape[1] != n or n_in > n or tau_inv.shape[0] != n
            or theta.shape[0] != n or clamp_mask.shape[0] != n):
        raise ValueError("network_step_lanes: arrays of LANES columns and matching rows")
    if rows:
        va = _row_acc()
        for i in range(n):
            _row_neg(va, G, i)
            for j in range(n):
                _row_axpy(va, w[i, j], A, j)
            if i < n_in:
                for k in range(n_sens):
                    _row_axpy(va, ws[i, k], IN, k)
            _row_euler(NG, G, i, va, tau_inv[i])
    else:
        for i in range(n):
            for ln in range(LANES):
                acc[ln] = -G[i, ln]
            for j in range(n):
                wij = w[i, j]
                for ln in range(LANES):
                    acc[ln] += wij * A[j, ln]
            if i < n_in:
                for k in range(n_sens):
                    wk = ws[i, k]
                    for ln in range(LANES):
                        acc[ln] += wk * IN[k, ln]
            t = tau_inv[i]
            for ln in range(LANES):
                NG[i, ln] = G[i, ln] + acc[ln] * t
    for i in range(n):
        th = theta[i]
        if clamp_mask[i]:
            for ln in range(LANES):
                G[i, ln] = CV[i, ln]
        else:
            for ln in range(LANES):
                G[i, ln] = NG[i, ln]
        if glibc_exp:
            # sigmoid(x) = 1 / (1 + exp(-x)) with exp_glibc, vectorised over the lanes; if
            # any lane's argument is outside exp_glibc's range, libm redoes the neuron
            n_out = 0
            for ln in range(LANES):
                m = -(G[i, ln] - th)
                n_out += 1 - exp_glibc_in_range(m)
                A[i, ln] = 1.0 / (1.0 + exp_glibc(m))
            if n_out == 0:
                continue
        for ln in range(LANES):
            A[i, ln] = sigmoid(G[i, ln] - th)


@njit_parallel
def run_batch_lanes(tau_inv, theta, w, ws, gamma0, clamp_mask, clamp_val, seeds, sensors,
                    walls, grid, cell_start, cell_walls, junctions, goals, checkpoints, home,
                    cond, flags, max_steps, out_outcome, out_steps, out_pfirst, out_fsum,
                    out_nexits, out_exits, n_workers, rows, glibc_exp):
    """``run_batch`` for K trials of one genome (tau_inv, theta (N,); w (N, N); ws (5, 8)),
    every trial bit-identical to run_batch's: each thread keeps LANES trials going side by
    side and steps their networks together (``network_step_lanes``); sensing, noise, motion
    and the ends of trials stay per lane, in trial_advance's order. A lane whose trial ends
    takes the thread's next trial (worker q runs trials q, q + n_workers, ..., as run_batch).
    ``rows`` and ``glibc_exp``: how ``network_step_lanes`` computes (the same numbers either
    way; ``engine.trial.run_trials`` sets both where they apply).
    """
    n_workers = max(1, min(n_workers, gamma0.shape[0]))
    n = gamma0.shape[1]
    n_sens = sensors.shape[1]
    for q in prange(n_workers):
        # a worker's lanes, allocated by its own thread (buffers of two workers side by side
        # in one array would share cache lines, written at every step by both threads);
        # the worker itself is a leaf: no reference counts, whose atomic updates at every
        # view of a lane's state would cost more than the lanes save
        _lanes_worker(q, n_workers, tau_inv, theta, w, ws, gamma0, clamp_mask, clamp_val,
                      seeds, sensors, walls, grid, cell_start, cell_walls, junctions, goals,
                      checkpoints, home, cond, flags, max_steps, out_outcome, out_steps,
                      out_pfirst, out_fsum, out_nexits, out_exits, rows, glibc_exp,
                      np.zeros((4, n, LANES)), np.zeros((n_sens, LANES)), np.zeros((5, LANES)),
                      np.zeros((LANES, N_FSTATE)), np.zeros((LANES, N_ISTATE), dtype=np.int64),
                      np.zeros((LANES, 1), dtype=np.uint64),
                      np.zeros((LANES, out_exits.shape[1], 3), dtype=np.int64),
                      np.full(LANES, -1, dtype=np.int64), np.zeros((2, n)), np.zeros(n_sens))


@njit_leaf
def _lanes_worker(q, n_workers, tau_inv, theta, w, ws, gamma0, clamp_mask, clamp_val, seeds,
                  sensors, walls, grid, cell_start, cell_walls, junctions, goals, checkpoints,
                  home, cond, flags, max_steps, out_outcome, out_steps, out_pfirst, out_fsum,
                  out_nexits, out_exits, rows, glibc_exp, net, IN, vec, fs, ist, rng, exits,
                  trial_of, one, in1):
    """Worker q of run_batch_lanes: trials q, q + n_workers, ..., LANES at a time, in the
    buffers run_batch_lanes gave it."""
    n_trials = gamma0.shape[0]
    n_sens = sensors.shape[1]
    cmd_max = cond[C_CMD_MAX]
    n_sub = max(1, int(cond[C_NET_SUBSTEPS]))
    G = net[0]
    A = net[1]
    NG = net[2]
    CV = net[3]
    acc = vec[0]
    smax = vec[1]
    FOA = vec[2]
    CMD = vec[3:5]
    g1 = one[0]
    a1 = one[1]
    nxt = q
    active = 0
    for ln in range(LANES):  # each lane its first trial
        if nxt < n_trials:
            trial_of[ln] = nxt
            nxt += n_workers
            active += 1
            _lane_start(trial_of[ln], ln, gamma0, theta, clamp_mask, clamp_val, home,
                        seeds, g1, a1, G, A, CV, fs, ist, rng, exits)
    while active > 0:
        # 1. per lane: sense, noise. (trial_advance's checks at the top of its loop never
        # fire here: max_steps >= 1, run_trials checks it, and a lane whose trial ends at
        # the end of a step takes its next trial there)
        for ln in range(LANES):
            if trial_of[ln] < 0:
                continue
            sense(fs[ln, S_X], fs[ln, S_Y], fs[ln, S_COS], fs[ln, S_SIN], sensors,
                  cond[C_RANGE_MM], walls, grid, cell_start, cell_walls, in1)
            if flags[F_SENSOR_NOISE]:
                sensor_noise(in1, cond[C_SENSOR_NOISE], rng[ln])
            s = 0.0
            for k in range(n_sens):
                IN[k, ln] = in1[k]
                if in1[k] > s:
                    s = in1[k]
            smax[ln] = s
        if active == 0:
            break
        # 2. the networks of all lanes together (an idle lane's columns are left over
        # from its last trial: stepped, never read)
        for _sub in range(n_sub):
            network_step_lanes(G, A, NG, acc, tau_inv, theta, w, ws, IN, clamp_mask, CV,
                               rows, glibc_exp)
        # 3. the wheel commands and the obstacle-avoidance term: loops over every lane
        # (idle ones too, never read), which the compiler vectorises; motor noise per lane
        for ln in range(LANES):
            CMD[0, ln] = wheel_command(A[0, ln], cmd_max)
            CMD[1, ln] = wheel_command(A[1, ln], cmd_max)
        if flags[F_MOTOR_NOISE]:
            p = cond[C_MOTOR_NOISE_P]
            for ln in range(LANES):
                if trial_of[ln] >= 0:
                    CMD[0, ln] = motor_noise(CMD[0, ln], p, cmd_max, rng[ln])
                    CMD[1, ln] = motor_noise(CMD[1, ln], p, cmd_max, rng[ln])
        for ln in range(LANES):
            FOA[ln] = f_oa_term(CMD[0, ln], CMD[1, ln], cmd_max, smax[ln])
        # 4. per lane: motion, the end of a trial
        for ln in range(LANES):
            kt = trial_of[ln]
            if kt < 0:
                continue
            cl = CMD[0, ln]
            cr = CMD[1, ln]
            fs[ln, S_FSUM] += FOA[ln]
            step = ist[ln, I_STEP]
            robot_step(cl, cr, fs[ln], ist[ln], rng[ln], walls, grid, cell_start,
                       cell_walls, junctions, goals, checkpoints, cond, flags, exits[ln])
            ist[ln, I_STEP] = step + 1
            if ist[ln, I_OUTCOME] == OUT_RUNNING and ist[ln, I_STEP] >= max_steps:
                ist[ln, I_OUTCOME] = OUT_TIMEOUT
            if ist[ln, I_OUTCOME] != OUT_RUNNING:
                _lane_end(kt, ln, fs, ist, exits, out_outcome, out_steps, out_pfirst,
                          out_fsum, out_nexits, out_exits)
                trial_of[ln] = -1
                active -= 1
                if nxt < n_trials:
                    trial_of[ln] = nxt
                    nxt += n_workers
                    active += 1
                    _lane_start(trial_of[ln], ln, gamma0, theta, clamp_mask, clamp_val,
                                home, seeds, g1, a1, G, A, CV, fs, ist, rng, exits)


@njit_leaf
def _lane_start(k, ln, gamma0, theta, clamp_mask, clamp_val, home, seeds, g1, a1, G, A, CV,
                fs, ist, rng, exits):
    """Lane ``ln`` starts trial ``k`` (trial_init, into the lane's column and rows)."""
    trial_init(gamma0[k], theta, clamp_mask, clamp_val[k], home, seeds[k], g1, a1, fs[ln],
               ist[ln], rng[ln])
    for i in range(g1.shape[0]):
        G[i, ln] = g1[i]
        A[i, ln] = a1[i]
        CV[i, ln] = clamp_val[k, i]
    for e in range(exits.shape[1]):
        for r in range(3):
            exits[ln, e, r] = 0


@njit_leaf
def _lane_end(k, ln, fs, ist, exits, out_outcome, out_steps, out_pfirst, out_fsum, out_nexits,
              out_exits):
    """Trial ``k``, ended in lane ``ln``: its results, as run_batch writes them."""
    out_outcome[k] = ist[ln, I_OUTCOME]
    out_steps[k] = ist[ln, I_STEP]
    out_pfirst[k] = ist[ln, I_PFIRST]
    out_fsum[k] = fs[ln, S_FSUM]
    out_nexits[k] = ist[ln, I_NEXITS]
    for e in range(exits.shape[1]):
        for r in range(3):
            out_exits[k, e, r] = exits[ln, e, r]
