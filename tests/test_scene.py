"""The 3-D scene's geometry (walls, rays, heading) and its handles (robot, trail)."""

import math

import numpy as np
import pytest

from app.lab import Frame
from app.scene import (
    RAY_HOT,
    RAY_IDLE,
    TRAIL_CHUNK,
    LabScene,
    heading_wxyz,
    ray_segments,
    wall_blocks,
)
from engine.constants import SENSOR_POSES
from engine.maze import build_maze


def test_wall_blocks_sit_behind_the_walls_never_in_a_corridor():
    maze = build_maze()
    blocks = wall_blocks(maze)
    assert len(blocks) == len(maze.walls) == 32
    rng = np.random.default_rng(0)
    for (x0, x1, y0, y1), (wx0, wy0, wx1, wy1) in zip(blocks, maze.walls):
        # strictly inside the block is never free space
        for u, v in rng.uniform(0.02, 0.98, size=(50, 2)):
            assert not maze.is_free(x0 + u * (x1 - x0), y0 + v * (y1 - y0))
        # and the block lies along its wall segment
        assert x0 <= wx0 <= wx1 <= x1 and y0 <= wy0 <= wy1 <= y1


def test_rays_reach_where_the_sensor_sees_and_redden_with_the_reading():
    readings = np.zeros(8)
    readings[2] = 0.5
    readings[5] = 1.0
    pts, cols = ray_segments(readings, 50.0)
    length_mm = np.linalg.norm(pts[:, 1, :2] - pts[:, 0, :2], axis=1) * 1000
    np.testing.assert_allclose(length_mm[[0, 1, 3, 4, 6, 7]], 50.0, rtol=1e-5)
    assert length_mm[2] == pytest.approx(25.0, rel=1e-5)
    assert length_mm[5] == pytest.approx(0.0, abs=1e-3)
    fwd, left, _ = SENSOR_POSES[2]
    assert pts[2, 0, 0] == pytest.approx(fwd / 1000) and pts[2, 0, 1] == pytest.approx(left / 1000)
    # green with nothing in range, red touching, and plainly reddened already at half range
    assert cols[0, 0].tolist() == RAY_IDLE.tolist() and cols[5, 0].tolist() == RAY_HOT.tolist()
    assert RAY_IDLE[1] > RAY_IDLE[0] and RAY_HOT[0] > RAY_HOT[1]
    half = (cols[2, 0].astype(float) - RAY_IDLE) / (RAY_HOT - RAY_IDLE)
    assert np.all(half > 0.6) and np.all(half < 0.8)  # sqrt(0.5) of the way to red


def test_heading_quaternion_turns_x_onto_the_heading():
    for h in (0.0, math.pi / 2, 2.0, -3.0):
        w, x, y, z = heading_wxyz(h)
        # rotate (1, 0, 0) by the unit quaternion about z
        rx = 1 - 2 * (y * y + z * z)
        ry = 2 * (x * y + w * z)
        assert (rx, ry) == pytest.approx((math.cos(h), math.sin(h)))


def _frame(trial_id, n_points):
    path = np.column_stack([np.zeros(n_points), np.linspace(0, 100, n_points)])
    return Frame(trial_id, float(n_points), (0.0, 100.0, math.pi / 2), np.zeros(8), path,
                 False, "running")


def test_scene_updates_robot_and_grows_the_trail_in_chunks():
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = LabScene(server)
        scene.build(build_maze())
        scene.update(_frame(1, 10))
        assert scene.frames == 1 and len(scene._trail) == 1
        scene.update(_frame(1, 3 * TRAIL_CHUNK + 5))
        assert len(scene._trail) == 4
        assert np.allclose(scene._robot.position, (0.0, 0.1, 0.0))
        scene.update(_frame(2, 4))  # a new trial starts a new trail
        assert len(scene._trail) == 1 and scene._trail[0].points.shape == (3, 2, 3)
        s = scene.stats()
        assert s["frames"] == 3 and s["last_frame"]["trial_id"] == 2 and s["port"] > 0
        n_nodes = len(scene._maze_nodes)
        scene.build(build_maze())  # the same maze: nothing redrawn
        assert len(scene._maze_nodes) == n_nodes
        from engine.conditions import Conditions
        scene.build(build_maze(Conditions(depth=4)))  # 16 goals: more corridors, more labels
        assert len(scene._maze_nodes) > n_nodes
        scene.build(build_maze())
        assert len(scene._maze_nodes) == n_nodes  # the depth-4 nodes were removed
    finally:
        server.stop()
