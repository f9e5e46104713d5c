"""An independent reference implementation of one trial: pymunk geometry, numpy network.

It runs the same trial as ``engine.trial.run_trial`` (MODEL.md sections 1-3) without any of the
numba kernels, so that the kernels can be checked against code that shares none of their
geometry or arithmetic:

- walls: a ``pymunk.Space`` holding one static ``pymunk.Segment`` of radius 0 per wall segment
  of ``engine.maze.build_maze(cond).walls``;
- IR sensors: ``Space.segment_query_first`` from each sensor's pose to ``range`` mm along its
  direction; d = alpha * range, value = max(0, 1 - d / range);
- collision: ``Space.point_query_nearest``: the body disc touches a wall when the nearest wall
  is closer than the body radius;
- network: vectorised numpy, gamma <- gamma + (-gamma + W A + Ws I) * (1 / tau), with A the
  activities of the current state, then A = sigma(gamma - theta) recomputed;
- random numbers: splitmix64 in Python integers, drawn in the kernels' order (8 sensor draws
  when sensor noise is on; per wheel one draw, and one more for the sign when the command
  changes; 2 slip draws when slip > 0), so a seed gives the same noise as in the engine;
- motion, goals, junction exits and P1 / P2: plain Python over the ``MazeSpec``.

Geometry agrees with the kernels to ~1e-12 mm, not bit for bit; a wheel command that sits on a
rounding edge can therefore flip and a trial can diverge (the dynamics are chaotic). The tests
compare per-step readings over the first few hundred steps and outcomes over many trials.

pymunk is a test / benchmark dependency (the ``bench`` extra, which ``test`` includes): it lives
in ``app.bench`` so that the model, ``engine``, never imports it.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from engine.conditions import Conditions
from engine.constants import AXLE_MM, BODY_RADIUS_MM, MAX_STEPS, N_MOTOR_INPUT_NEURONS, SENSOR_POSES
from engine.maze import MazeSpec, build_maze
from engine.network import NetworkParams
from engine.trial import Lesion, Trace, TrialResult, clamp_arrays, initial_gamma, lesion_masks

_MASK64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


class SplitMix64:
    """The splitmix64 stream of ``engine.kernels.rng_uniform``, in Python integers."""

    def __init__(self, seed: int):
        self.state = int(seed) & _MASK64

    def next_u64(self) -> int:
        """The next 64-bit output (the state advances by the golden-ratio increment)."""
        self.state = (self.state + _GOLDEN) & _MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
        return z ^ (z >> 31)

    def uniform(self) -> float:
        """Uniform double in [0, 1): the top 53 bits over 2**53."""
        return (self.next_u64() >> 11) / 9007199254740992.0


def _sensor_rays() -> list[tuple[float, float, float, float]]:
    out = []
    for fwd, left, deg in SENSOR_POSES:
        a = math.radians(deg)
        out.append((fwd, left, math.cos(a), math.sin(a)))
    return out


class ReferenceWorld:
    """The maze walls as pymunk static segments, with the sensor and collision queries."""

    def __init__(self, conditions: Conditions | None = None):
        self.cond = conditions or Conditions()
        self.maze: MazeSpec = build_maze(self.cond)
        self.space = pymunk.Space()
        self.walls = []
        for x0, y0, x1, y1 in self.maze.walls:
            seg = pymunk.Segment(self.space.static_body, (float(x0), float(y0)),
                                 (float(x1), float(y1)), 0.0)
            self.walls.append(seg)
        self.space.add(*self.walls)
        self.filter = pymunk.ShapeFilter()
        self.rays = _sensor_rays()
        self.range_mm = float(self.cond.sensor_range_mm)
        self.radius_mm = BODY_RADIUS_MM
        # a probe disc of the body's size for shape queries (not part of the space)
        self._probe_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._probe = pymunk.Circle(self._probe_body, BODY_RADIUS_MM)

    def ray_distance(self, ox: float, oy: float, dx: float, dy: float) -> float:
        """Distance from (ox, oy) along the unit direction (dx, dy) to a wall, at most range."""
        r = self.range_mm
        hit = self.space.segment_query_first((ox, oy), (ox + dx * r, oy + dy * r), 0.0,
                                             self.filter)
        return r if hit is None else hit.alpha * r

    def sense(self, x: float, y: float, c: float, s: float) -> np.ndarray:
        """Noise-free IR readings at (x, y), heading cos c / sin s."""
        out = np.empty(len(self.rays))
        for k, (fwd, left, ca, sa) in enumerate(self.rays):
            ox = x + c * fwd - s * left
            oy = y + s * fwd + c * left
            d = self.ray_distance(ox, oy, c * ca - s * sa, s * ca + c * sa)
            out[k] = max(0.0, 1.0 - d / self.range_mm)
        return out

    def wall_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest wall (inf when none within 10 m)."""
        info = self.space.point_query_nearest((x, y), 10_000.0, self.filter)
        return math.inf if info is None else info.distance

    def collides(self, x: float, y: float) -> bool:
        """Whether the body disc at (x, y) touches a wall (nearest wall within the radius)."""
        return self.wall_distance(x, y) < self.radius_mm

    def disc_overlaps(self, x: float, y: float) -> bool:
        """The same question through pymunk's shape query with a body-sized disc."""
        self._probe_body.position = (x, y)
        self._probe.cache_bb()
        hits = self.space.shape_query(self._probe)
        return any(p.distance < 0.0 for h in hits for p in h.contact_point_set.points)


def reference_trial(params: NetworkParams, conditions: Conditions | None = None, *,
                    session: int | None = None, tn0=None, sensor_noise: bool = False,
                    motor_noise: bool = False, seed: int = 0, bn_clamp=None,
                    lesion: Lesion = Lesion(), stop_at_checkpoint: bool = False,
                    max_steps: int = MAX_STEPS, trace: bool = False,
                    world: ReferenceWorld | None = None) -> TrialResult:
    """One trial from home, as ``engine.trial.run_trial`` with the same options."""
    cond = conditions or Conditions()
    if world is None or world.cond != cond:
        world = ReferenceWorld(cond)
    maze = world.maze
    top = params.topology
    n = top.n_neurons
    wm, sm = lesion_masks(top, lesion)
    w = params.w * wm
    ws = np.zeros((n, len(world.rays)))
    ws[:N_MOTOR_INPUT_NEURONS] = params.ws * sm
    tau_inv = 1.0 / params.tau
    theta = params.theta
    clamp_mask, clamp_val = clamp_arrays(top, bn_clamp)
    rng = SplitMix64(seed)

    gamma = initial_gamma(params, session, tn0)
    gamma[clamp_mask] = clamp_val[clamp_mask]
    act = 1.0 / (1.0 + np.exp(-(gamma - theta)))

    x, y, h = maze.home
    c, s = math.cos(h), math.sin(h)
    dt = cond.dt_s
    cmd_max = float(cond.cmd_max)
    half = cond.corridor_width_mm / 2.0
    junctions = maze.junctions
    goals = [g.region for g in maze.goals]
    p1, p2 = maze.checkpoints
    cur_junction = -1
    exits: list[tuple[int, str, int]] = []
    p_first = ""
    p_step = -1
    f_sum = 0.0
    outcome = None
    rec = {"gamma": [], "act": [], "inputs": [], "commands": [], "pose": []}

    def inside(r, px, py):
        return r[0] <= px <= r[1] and r[2] <= py <= r[3]

    step = 0
    while step < max_steps:
        # 1. sensors
        inputs = world.sense(x, y, c, s)
        if sensor_noise:
            amp = cond.sensor_noise
            for k in range(inputs.size):
                v = inputs[k] * (1.0 + amp * (2.0 * rng.uniform() - 1.0))
                inputs[k] = min(max(v, 0.0), 1.0)
        smax = float(inputs.max())
        # 2. network
        gamma = gamma + (-gamma + w @ act + ws @ inputs) * tau_inv
        gamma[clamp_mask] = clamp_val[clamp_mask]
        act = 1.0 / (1.0 + np.exp(-(gamma - theta)))
        # 3. wheels
        cmds = np.rint((2.0 * act[list(top.motor)] - 1.0) * cmd_max)
        cl, cr = float(cmds[0]), float(cmds[1])
        if motor_noise:
            p = cond.motor_noise_p
            noisy = []
            for cmd in (cl, cr):
                if rng.uniform() < p:
                    cmd += 1.0 if rng.uniform() < 0.5 else -1.0
                noisy.append(min(max(cmd, -cmd_max), cmd_max))
            cl, cr = noisy
        vbar = (abs(cl) + abs(cr)) / (2.0 * cmd_max)
        dv = abs(cl - cr) / (2.0 * cmd_max)
        f_sum += vbar * (1.0 - math.sqrt(dv)) * (1.0 - smax)
        # 4. move: an exact arc over dt
        vl = cl * cond.mm_s_per_unit
        vr = cr * cond.mm_s_per_unit
        if cond.slip > 0.0:
            vl *= 1.0 + cond.slip * (2.0 * rng.uniform() - 1.0)
            vr *= 1.0 + cond.slip * (2.0 * rng.uniform() - 1.0)
        v = 0.5 * (vl + vr)
        om = (vr - vl) / AXLE_MM
        if om == 0.0:
            x += v * dt * c
            y += v * dt * s
        else:
            h1 = h + om * dt
            c1, s1 = math.cos(h1), math.sin(h1)
            rad = v / om
            x += rad * (s1 - s)
            y -= rad * (c1 - c)
            h, c, s = h1, c1, s1
        if trace:
            rec["gamma"].append(gamma.copy())
            rec["act"].append(act.copy())
            rec["inputs"].append(inputs.copy())
            rec["commands"].append((cl, cr))
            rec["pose"].append((x, y, h))
        # 5. collision, goal
        if world.collides(x, y):
            outcome = -1
        else:
            for g, r in enumerate(goals):
                if inside(r, x, y):
                    outcome = g + 1
                    break
        if outcome is not None:
            step += 1
            break
        # 6. junction exits, P1 / P2
        if cur_junction >= 0:
            j = junctions[cur_junction]
            ddx, ddy = x - j.centre[0], y - j.centre[1]
            along = ddx * j.arrival[0] + ddy * j.arrival[1]
            lat = ddx * j.left[0] + ddy * j.left[1]
            if abs(along) > half or abs(lat) > half:
                if abs(lat) > half and abs(lat) >= abs(along):
                    exits.append((cur_junction, "L" if lat > 0.0 else "R", step))
                cur_junction = -1
        if cur_junction < 0:
            for j in junctions:
                if abs(x - j.centre[0]) <= half and abs(y - j.centre[1]) <= half:
                    cur_junction = j.index
                    break
        step += 1
        if not p_first:
            if inside(p1, x, y):
                p_first = "L"
            elif inside(p2, x, y):
                p_first = "R"
            if p_first:
                p_step = step - 1
                if stop_at_checkpoint:
                    outcome = -2
                    break
    if outcome is None:
        outcome = 0
    sequence = maze.goals[outcome - 1].sequence if outcome > 0 else "".join(
        side for _, side, _ in exits)
    tr = None
    if trace:
        events = [] if p_step < 0 else [{"step": p_step, "kind": "P1" if p_first == "L" else "P2"}]
        tr = Trace(np.array(rec["gamma"]).reshape(-1, n), np.array(rec["act"]).reshape(-1, n),
                   np.array(rec["inputs"]).reshape(-1, len(world.rays)),
                   np.array(rec["commands"]).reshape(-1, 2), np.array(rec["pose"]).reshape(-1, 3),
                   events)
    return TrialResult(outcome, step, p_first, exits, f_sum, sequence, tr)
