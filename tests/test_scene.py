"""The 3-D scene's geometry (walls, rays, heading), its handles (robot, trail) and its
framing of the maze in each connected client."""

import math
import threading

import numpy as np
import pytest

from app.lab import Frame
from app.scene import (
    RAY_HOT,
    RAY_IDLE,
    TRAIL_CHUNK,
    LabScene,
    heading_wxyz,
    maze_view,
    ray_segments,
    wall_blocks,
)
from engine.conditions import Conditions
from engine.constants import SENSOR_POSES
from engine.maze import build_maze
from lab_wait import wait_until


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
        scene.build(build_maze(Conditions(depth=4)))  # 16 goals: more corridors, more labels
        assert len(scene._maze_nodes) > n_nodes
        scene.build(build_maze())
        assert len(scene._maze_nodes) == n_nodes  # the depth-4 nodes were removed
    finally:
        server.stop()


def test_the_framing_holds_the_whole_maze_of_either_size():
    # viser's default vertical field of view (75 degrees), in a 4:3 window
    tan_v = math.tan(math.radians(75.0) / 2)
    tan_h = tan_v * 4 / 3
    spans = []
    for depth in (3, 4):
        maze = build_maze(Conditions(depth=depth))
        look_at, position, up = (np.array(v) for v in maze_view(maze))
        forward = (look_at - position) / np.linalg.norm(look_at - position)
        right = np.cross(forward, up) / np.linalg.norm(np.cross(forward, up))
        upward = np.cross(right, forward)
        x0, x1, y0, y1 = maze.bounds()
        corners = [(x, y) for x in (x0, x1) for y in (y0, y1)]
        goals = [g.centre[:2] for g in maze.goals]
        assert len(goals) == 2 ** depth
        for x, y in corners + goals:
            v = np.array([x / 1000, y / 1000, 0.0]) - position
            ahead = v @ forward
            assert ahead > 0
            assert abs(v @ right) / ahead < tan_h and abs(v @ upward) / ahead < tan_v, (depth, x, y)
        spans.append(np.linalg.norm(look_at - position))
    assert spans[1] > 1.5 * spans[0]  # the 16-goal maze is seen from farther away


class _Viewer:
    """A tab showing the scene, as viser's server sees one: a websocket client that reports
    its camera (as viser's browser client does on connecting and after each orbit or zoom)
    and keeps the camera messages the server sends it."""

    def __init__(self, port: int):
        import viser
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", max_size=None, max_queue=None,
                          subprotocols=[f"viser-v{viser.__version__}"])
        self.camera_messages: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        import msgspec
        import websockets
        import zstandard

        unzstd = zstandard.ZstdDecompressor()
        try:
            for raw in self.ws:
                # viser's wire format: sizes, zstd-compressed msgpack, then binary buffers
                size = int.from_bytes(raw[:8], "little")
                packed = int.from_bytes(raw[8:16], "little")
                batch = msgspec.msgpack.decode(
                    unzstd.decompress(raw[16:16 + packed], max_output_size=size))
                self.camera_messages += [m for m in batch["messages"]
                                         if m["type"].startswith("SetCamera")]
        except websockets.ConnectionClosed:
            pass

    def report(self, position, look_at):
        """The camera pose the user left the view at (what the browser sends the server)."""
        import msgspec
        from viser._messages import ViewerCameraMessage

        message = ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(position), fov=math.radians(75.0),
            near=0.01, far=1000.0, image_height=600, image_width=800,
            look_at=tuple(look_at), up_direction=(0.0, 0.0, 1.0))
        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def told(self, kind: str):
        """The last value of a ``SetCamera<kind>Message`` for this client's own camera (not
        the initial camera of new tabs), or None."""
        said = [m for m in self.camera_messages
                if m["type"] == f"SetCamera{kind}Message" and not m.get("initial")]
        return None if not said else said[-1]

    def close(self):
        self.ws.close()
        self._reader.join(10)


def test_a_maze_of_another_size_reframes_every_client_and_the_same_maze_leaves_each_be():
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    viewers = []
    try:
        scene = LabScene(server)
        small, big = build_maze(), build_maze(Conditions(depth=4))
        scene.build(small)
        assert np.allclose(server.initial_camera.look_at, maze_view(small)[0])
        # two tabs, each orbited and zoomed by its user to a view of its own
        orbits = [((0.3, -0.5, 0.9), (0.1, 0.4, 0.0)), ((-0.6, 0.2, 0.5), (-0.2, 0.5, 0.0))]
        for position, look_at in orbits:
            viewers.append(_Viewer(server.get_port()))
            viewers[-1].report(position, look_at)
        cameras = wait_until(
            lambda: len(c := server.get_clients()) == 2
            and all(any(np.allclose(k.camera.position, p) for p, _ in orbits)
                    for k in c.values()) and [k.camera for k in c.values()],
            what="both tabs' cameras")
        left = [(tuple(c.position), tuple(c.look_at)) for c in cameras]
        # the same maze again (the replay loop builds it every frame): each view as its user
        # left it, nothing sent
        scene.build(build_maze())
        assert [(tuple(c.position), tuple(c.look_at)) for c in cameras] == left
        assert all(v.told("Position") is None and v.told("LookAt") is None for v in viewers)
        # the 16-goal maze: every tab framed for it, as a fresh page load frames it
        scene.build(big)
        look_at, position, up = maze_view(big)
        assert np.allclose(server.initial_camera.look_at, look_at)
        assert np.allclose(server.initial_camera.position, position)
        for c in cameras:
            assert np.allclose(c.position, position) and np.allclose(c.look_at, look_at)
            assert np.allclose(c.up_direction, up)
        for v in viewers:  # and each browser is told so
            said = wait_until(lambda v=v: v.told("LookAt") is not None
                              and np.allclose(v.told("LookAt")["look_at"], look_at)
                              and v.told("Position"), what="the new framing sent")
            assert np.allclose(said["position"], position)
        # back to the 8-goal maze: framed for it again, not seen small from far away
        scene.build(small)
        for c in cameras:
            assert np.allclose(c.position, maze_view(small)[1])
            assert np.allclose(c.look_at, maze_view(small)[0])
    finally:
        for v in viewers:
            v.close()
        server.stop()
