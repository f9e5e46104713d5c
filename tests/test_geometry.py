"""Sensors and collisions checked against pymunk's independent ray and shape queries.

The kernels find walls with their own culling grid and axis-aligned ray arithmetic; pymunk
(Chipmunk2D) holds the same wall segments in its own spatial index and answers segment and
point queries with its own code. Readings must agree within 1e-6 on random poses, collision
flags exactly (away from a 0.01 mm band around the body radius, where 1-ulp differences may
decide). Last, whole trials of ``app.bench.reference`` (pymunk + numpy) against the engine.
"""

import math

import numpy as np
import pytest

from app.bench.reference import ReferenceWorld, reference_trial
from engine import kernels as K
from engine.conditions import Conditions
from engine.constants import BODY_RADIUS_MM
from engine.genome import decode, random_population
from engine.maze import build_maze
from engine.trial import SENSORS, kernel_maze, run_trial

BAND_MM = 0.01


def free_poses(cond, n, rng):
    """N random poses with the centre uniform over the free space (corridors overlap at
    junctions, so a corridor is picked by area and the overlap is slightly over-sampled)."""
    rects = np.array(build_maze(cond).corridors)
    area = (rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])
    r = rects[rng.choice(len(rects), size=n, p=area / area.sum())]
    return (rng.uniform(r[:, 0], r[:, 1]), rng.uniform(r[:, 2], r[:, 3]),
            rng.uniform(-math.pi, math.pi, n))


def kernel_readings(cond, x, y, h):
    walls, grid, cs, cw = kernel_maze(cond)[:4]
    out = np.empty((x.size, 8))
    for i in range(x.size):
        K.sense(x[i], y[i], math.cos(h[i]), math.sin(h[i]), SENSORS, cond.sensor_range_mm,
                walls, grid, cs, cw, out[i])
    return out


def test_readings_by_hand():
    world = ReferenceWorld()
    walls, grid, cs, cw = kernel_maze(Conditions())[:4]
    out = np.empty(8)
    # home stem, 10 mm below home, heading +y: the rear sensors sit 29 mm behind the centre,
    # 41 mm above the bottom wall (y = -80): 1 - 41/50 = 0.18; nothing in front within 50 mm
    K.sense(0.0, -10.0, 0.0, 1.0, SENSORS, 50.0, walls, grid, cs, cw, out)
    assert out[6] == pytest.approx(0.18, abs=1e-12) and out[7] == pytest.approx(0.18, abs=1e-12)
    assert np.all(out[:6] == 0.0)
    assert np.allclose(world.sense(0.0, -10.0, 0.0, 1.0), out, atol=1e-12)
    # at J1, 20 mm short of the centre line + 40: front sensors 29 mm ahead at y = 499,
    # 31 mm from the facing wall at y = 530: 1 - 31/50 = 0.38
    K.sense(0.0, 470.0, 0.0, 1.0, SENSORS, 50.0, walls, grid, cs, cw, out)
    assert out[2] == pytest.approx(0.38, abs=1e-12) and out[3] == pytest.approx(0.38, abs=1e-12)
    assert np.allclose(world.sense(0.0, 470.0, 0.0, 1.0), out, atol=1e-12)
    # body: 35 mm from the bottom wall does not touch it, 34.99 does
    assert not K.collides(0.0, -45.0, 35.0, walls, grid, cs, cw)
    assert K.collides(0.0, -45.01, 35.0, walls, grid, cs, cw)
    assert world.collides(0.0, -45.01) and not world.collides(0.0, -45.0)


@pytest.mark.parametrize("depth,n", [(3, 10_000), (4, 3_000)])
def test_readings_match_pymunk_segment_queries(depth, n):
    cond = Conditions(depth=depth)
    world = ReferenceWorld(cond)
    rng = np.random.default_rng(100 + depth)
    x, y, h = free_poses(cond, n, rng)
    ours = kernel_readings(cond, x, y, h)
    theirs = np.array([world.sense(x[i], y[i], math.cos(h[i]), math.sin(h[i]))
                       for i in range(n)])
    diff = np.abs(ours - theirs)
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff.max() < 1e-6, (f"pose {x[worst[0]]}, {y[worst[0]]}, {h[worst[0]]} sensor "
                               f"{worst[1]}: {ours[worst]} vs pymunk {theirs[worst]}")
    seen = ours > 0
    assert seen.mean() > 0.1  # a good share of the rays do hit a wall
    assert np.all(seen.any(axis=0))  # every sensor sees walls somewhere


@pytest.mark.parametrize("depth,n", [(3, 10_000), (4, 3_000)])
def test_collision_flags_match_pymunk_queries(depth, n):
    cond = Conditions(depth=depth)
    world = ReferenceWorld(cond)
    walls, grid, cs, cw = kernel_maze(cond)[:4]
    rng = np.random.default_rng(200 + depth)
    x, y, _ = free_poses(cond, n, rng)
    # half the poses right around the body radius from a random wall point, so that the
    # decision is exercised where it matters
    m = n // 2
    wi = rng.integers(0, len(walls), m)
    t = rng.uniform(0, 1, m)
    wx = walls[wi, 0] + t * (walls[wi, 2] - walls[wi, 0])
    wy = walls[wi, 1] + t * (walls[wi, 3] - walls[wi, 1])
    ang = rng.uniform(-math.pi, math.pi, m)
    dist = BODY_RADIUS_MM + rng.uniform(-1.0, 1.0, m)
    x[:m] = wx + dist * np.cos(ang)
    y[:m] = wy + dist * np.sin(ang)
    checked = flagged = 0
    for i in range(n):
        d = world.wall_distance(x[i], y[i])
        if abs(d - BODY_RADIUS_MM) < BAND_MM:
            continue
        ours = K.collides(x[i], y[i], BODY_RADIUS_MM, walls, grid, cs, cw)
        assert ours == (d < BODY_RADIUS_MM), (x[i], y[i], d)
        assert ours == world.disc_overlaps(x[i], y[i]), (x[i], y[i], d)
        checked += 1
        flagged += ours
    assert checked > 0.95 * n
    assert 0.2 * checked < flagged < 0.8 * checked  # both answers well represented


# --- whole trials against the reference implementation ----------------------------------------

def _trials(n_genomes, seed):
    bits = random_population("bottleneck", n_genomes // 2, np.random.default_rng(seed))
    bits_full = random_population("full", n_genomes - n_genomes // 2,
                                  np.random.default_rng(seed + 1))
    out = []
    for i, b in enumerate(bits):
        out.append((decode("bottleneck", b), 1 + i % 12, 1000 + i))
    for i, b in enumerate(bits_full):
        out.append((decode("full", b), 1 + (i * 5) % 12, 2000 + i))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("noise", [False, True])
def test_reference_trials_match_the_engine(noise):
    world = ReferenceWorld()
    n_same = 0
    compared = possible = 0
    trials = _trials(40, seed=7 if noise else 8)
    for params, session, seed in trials:
        a = run_trial(params, session=session, sensor_noise=noise, motor_noise=noise, seed=seed,
                      trace=True)
        r = reference_trial(params, session=session, sensor_noise=noise, motor_noise=noise,
                            seed=seed, trace=True, world=world)
        n_same += (a.outcome, a.steps, a.exits, a.p_first) == (r.outcome, r.steps, r.exits,
                                                                r.p_first)
        # per-step readings over the first 300 steps, up to the first step (if any) where a
        # rounding edge gave the two implementations different wheel commands
        n = min(300, a.steps, r.steps)
        differ = np.nonzero(np.any(a.trace.commands[:n] != r.trace.commands[:n], axis=1))[0]
        upto = int(differ[0]) + 1 if differ.size else n
        assert np.abs(a.trace.inputs[:upto] - r.trace.inputs[:upto]).max(initial=0) < 1e-6
        assert np.abs(a.trace.gamma[:upto] - r.trace.gamma[:upto]).max(initial=0) < 1e-6
        assert np.abs(a.trace.pose[:upto] - r.trace.pose[:upto]).max(initial=0) < 1e-6
        compared += upto
        possible += min(300, a.steps)
    assert n_same >= 0.9 * len(trials)
    assert compared >= 0.9 * possible
    assert possible > 2000


@pytest.mark.slow
def test_reference_trials_with_clamps_lesions_slip_and_depth_4():
    from engine.trial import Lesion

    rng = np.random.default_rng(12)
    cases = []
    for i, (params, session, seed) in enumerate(_trials(12, seed=9)):
        if params.kind == "bottleneck":
            cases.append((params, Conditions(), dict(bn_clamp=tuple(rng.uniform(-10, 10, 2)),
                                                     stop_at_checkpoint=True)))
            cases.append((params, Conditions(), dict(lesion=Lesion(cut_upper=True))))
        cases.append((params, Conditions(slip=0.1), dict(lesion=Lesion(connections=((0, 1),)))))
        cases.append((params, Conditions(depth=4), {}))
    same = 0
    worlds = {}
    outcomes = []
    for i, (params, cond, options) in enumerate(cases):
        world = worlds.setdefault(cond, ReferenceWorld(cond))
        kw = dict(session=1 + i % 12, sensor_noise=True, motor_noise=True, seed=50 + i,
                  **options)
        a = run_trial(params, cond, **kw)
        outcomes.append(a.outcome)
        r = reference_trial(params, cond, world=world, **kw)
        same += (a.outcome, a.steps, a.exits, a.p_first) == (r.outcome, r.steps, r.exits,
                                                              r.p_first)
        assert r.f_oa_sum == pytest.approx(a.f_oa_sum, abs=1e-6) or r.steps != a.steps
    assert same >= 0.9 * len(cases)
    assert outcomes.count(-1) > 5 and outcomes.count(0) > 5  # crashes and timeouts both


@pytest.mark.slow
def test_reference_follows_a_goal_reaching_champion(root):
    """Long wall-following trials of the shipped champion (if any): same goals and steps;
    and trials stopped at P1 / P2, free or with clamped BNs."""
    from engine.genome_file import load_genome

    path = root / "genomes" / "bottleneck-best.json"
    if not path.exists():
        pytest.skip("no shipped bottleneck champion")
    g = load_genome(path)
    world = ReferenceWorld(g.conditions)
    runs = [dict(session=s) for s in range(1, 13, 2)]
    # stopped at P1 / P2 (the BN clamp map's trials), free and with the BNs clamped
    runs += [dict(session=s, stop_at_checkpoint=True) for s in range(2, 13, 3)]
    runs += [dict(session=1, stop_at_checkpoint=True, bn_clamp=c)
             for c in ((-10.0, -10.0), (10.0, 10.0), (-10.0, 10.0), (10.0, -10.0))]
    same = 0
    outcomes = []
    for kw in runs:
        a = run_trial(g.params, g.conditions, **kw)
        r = reference_trial(g.params, g.conditions, world=world, **kw)
        same += (a.outcome, a.steps, a.exits, a.p_first) == (r.outcome, r.steps, r.exits,
                                                              r.p_first)
        outcomes.append(a.outcome)
    assert same >= len(runs) - 1
    assert -2 in outcomes  # the checkpoint stop is exercised
