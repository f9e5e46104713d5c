"""The 3-D scene of the lab: the maze and the robot in a viser server.

``LabScene`` owns every viser handle. ``build(maze)`` draws the maze (walls as blocks on the
wall side of each boundary segment, corridors, goals 1-8 with their regions, the first-turn
checkpoints P1 / P2, home) and frames it, in every connected client too when the maze is
another size (``maze_view``); ``update(frame)`` moves the robot (body, heading, the 8 IR rays
from green to red as a wall comes near) and extends its trail, all inside one
``server.atomic()`` block so the browser applies a frame at once; ``mark(pose)`` puts a ghost
of the robot where it was at a step of the trace the user points at. Scene node names are
paths (``/maze/walls``, ``/robot/body``, ``/marker``).

viser's own control panel is docked to the right edge and collapsed to a rail, so it never
lies over the maze (the lab has no viser controls; the page is its control panel).

Units: the engine works in mm; the scene in metres (viser's camera defaults suit a 2 m maze).
"""

from __future__ import annotations

import collections
import math
import threading
import time

import numpy as np
from plotly.colors import convert_colors_to_same_type

from app.figures import GOAL_COLOURS
from engine.conditions import Conditions
from engine.constants import BODY_RADIUS_MM, SENSOR_POSES
from engine.maze import MazeSpec

MM = 1e-3
WALL_HEIGHT_MM = 60.0
WALL_THICKNESS_MM = 24.0
BODY_HEIGHT_MM = 30.0
RAY_Z_MM = 22.0
TRAIL_CHUNK = 64  # trail points per scene node; only the newest node changes per frame


def _rgb255(colour: str) -> tuple[int, int, int]:
    (rgb,), _ = convert_colors_to_same_type(colour, colortype="tuple")
    return tuple(int(round(255 * v)) for v in rgb)


def goal_colour(number: int) -> tuple[int, int, int]:
    """Goal g's colour: the TN map's (app.figures), so a region in the maze and its cells in
    the map look alike."""
    return _rgb255(GOAL_COLOURS[(number - 1) % len(GOAL_COLOURS)])

RAY_IDLE = np.array([30, 170, 90], dtype=np.float64)  # green: nothing within range
RAY_HOT = np.array([235, 20, 0], dtype=np.float64)  # red: touching a wall
RAY_THICKNESS = 4.5  # screen pixels
MARKER_COLOUR = (250, 200, 40)


def _box_mesh(boxes: list[tuple[float, float, float, float, float, float]]):
    """One triangle mesh of axis-aligned boxes (x0, x1, y0, y1, z0, z1)."""
    corner = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (0, 4, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    verts, faces = [], []
    for k, (x0, x1, y0, y1, z0, z1) in enumerate(boxes):
        lo = np.array([x0, y0, z0])
        hi = np.array([x1, y1, z1])
        verts.append(lo + corner * (hi - lo))
        faces.append(tris + 8 * k)
    return np.concatenate(verts), np.concatenate(faces)


def wall_blocks(maze: MazeSpec, thickness_mm: float = WALL_THICKNESS_MM):
    """(x0, x1, y0, y1) of a block behind each wall segment, on the side that is not free.

    A block is stretched past a segment's end only where that corner is wall too, so the
    blocks close the maze's outer corners without reaching into a corridor.
    """
    eps = 1.0
    out = []
    for x0, y0, x1, y1 in maze.walls:
        horizontal = y0 == y1
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        if horizontal:
            side = -1.0 if maze.is_free(mx, my + eps) else 1.0
            lo, hi = x0, x1
            if not maze.is_free(x0 - eps, y0 + side * eps):
                lo -= thickness_mm
            if not maze.is_free(x1 + eps, y0 + side * eps):
                hi += thickness_mm
            ys = sorted((y0, y0 + side * thickness_mm))
            out.append((lo, hi, ys[0], ys[1]))
        else:
            side = -1.0 if maze.is_free(mx + eps, my) else 1.0
            lo, hi = y0, y1
            if not maze.is_free(x0 + side * eps, y0 - eps):
                lo -= thickness_mm
            if not maze.is_free(x0 + side * eps, y1 + eps):
                hi += thickness_mm
            xs = sorted((x0, x0 + side * thickness_mm))
            out.append((xs[0], xs[1], lo, hi))
    return out


def heading_wxyz(heading_rad: float) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) of a turn by ``heading_rad`` about +z."""
    return (math.cos(heading_rad / 2), 0.0, 0.0, math.sin(heading_rad / 2))


def ray_segments(readings: np.ndarray, range_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame line segments (8, 2, 3) in metres from each sensor to where it sees, and
    their colours (8, 2, 3) uint8 from grey (nothing within range) to red (touching)."""
    pts = np.zeros((len(SENSOR_POSES), 2, 3))
    for k, (fwd, left, deg) in enumerate(SENSOR_POSES):
        a = math.radians(deg)
        r = float(readings[k])
        length = range_mm * (1.0 - r) if r > 0 else range_mm
        pts[k, 0] = (fwd * MM, left * MM, RAY_Z_MM * MM)
        pts[k, 1] = ((fwd + length * math.cos(a)) * MM, (left + length * math.sin(a)) * MM,
                     RAY_Z_MM * MM)
    # the square root reddens a ray plainly as soon as a wall is in range (a reading of 0.1
    # is a third of the way to red)
    w = np.sqrt(np.clip(readings, 0.0, 1.0))[:, None]
    col = RAY_IDLE[None, :] * (1 - w) + RAY_HOT[None, :] * w
    colors = np.repeat(col[:, None, :], 2, axis=1).astype(np.uint8)
    return pts.astype(np.float32), colors


class _Recording:
    """The scene API, keeping every handle it adds (so a maze can be removed whole)."""

    def __init__(self, scene, handles: list):
        self._scene, self._handles = scene, handles

    def __getattr__(self, name):
        add = getattr(self._scene, name)

        def recorded(*args, **kwargs):
            handle = add(*args, **kwargs)
            self._handles.append(handle)
            return handle
        return recorded


def maze_view(maze: MazeSpec) -> tuple[tuple[float, float, float], ...]:
    """The camera that frames all of ``maze`` (metres): (look_at, position, up). Seen from
    the front (-y) and above, the whole maze fits the view, also in a 4:3 window."""
    x0, x1, y0, y1 = maze.bounds()
    cx, cy = (x0 + x1) / 2 * MM, (y0 + y1) / 2 * MM
    span = max(x1 - x0, y1 - y0) * MM
    return (cx, cy, 0.0), (cx, cy - 0.34 * span, 0.64 * span), (0.0, 0.0, 1.0)


class LabScene:
    """Owns the viser server's scene handles; ``update(frame)`` draws one frame."""

    def __init__(self, server):
        self.server = server
        self.sensor_range_mm = Conditions().sensor_range_mm  # build() reads the maze's own
        self._lock = threading.Lock()  # update() may be called from the replay loop and HTTP
        self._maze_key = None
        self._view = None  # the framing (``maze_view``) the camera was last aimed with
        self._maze_nodes: list = []
        self._trail: list = []
        self._trail_trial = None
        self._trail_points = 0
        self._times: collections.deque = collections.deque(maxlen=600)
        self.frames = 0
        self.last_frame = None
        server.scene.set_up_direction("+z")
        # No shadows and no environment map: a browser without a GPU renders in software,
        # where they cost seconds at start-up (the page freezes) and every frame after.
        server.scene.configure_default_lights(cast_shadow=False)
        server.scene.configure_environment_map(hdri=None)
        server.gui.configure_theme(show_logo=False, show_share_button=False)
        # off the maze: docked to the right edge and collapsed to its rail (a floating panel,
        # even minimised, lies over the scene)
        server.gui.main_panel.dock_right()
        server.gui.main_panel.minimize()
        self._robot = server.scene.add_frame("/robot", show_axes=False)
        self._body = server.scene.add_cylinder(
            "/robot/body", radius=BODY_RADIUS_MM * MM, height=BODY_HEIGHT_MM * MM,
            color=(60, 60, 70), position=(0.0, 0.0, BODY_HEIGHT_MM / 2 * MM))
        # the heading: a bright block at the front of the body
        self._nose = server.scene.add_box(
            "/robot/heading", color=(250, 200, 40),
            dimensions=(14 * MM, 22 * MM, 6 * MM),
            position=((BODY_RADIUS_MM - 10) * MM, 0.0, (BODY_HEIGHT_MM + 3) * MM))
        pts, cols = ray_segments(np.zeros(len(SENSOR_POSES)), self.sensor_range_mm)
        self._rays = server.scene.add_line_segments("/robot/rays", pts, cols,
                                                    thickness=RAY_THICKNESS,
                                                    thickness_units="screen")
        self._marker = None  # the ghost at a step of the trace (``mark``)
        self._marker_label = None
        self.marked = None  # what the ghost shows: {"label", "pose"} or None
        self._marked_trial = None  # the trial whose step it marks

    # --- the maze ----------------------------------------------------------------------------
    def build(self, maze: MazeSpec) -> None:
        """Draw ``maze`` (again only if it changed) and aim the camera at all of it (every
        client's, if it is framed otherwise: ``_frame_view``)."""
        self.sensor_range_mm = maze.conditions.sensor_range_mm  # the rays' reach
        key = (maze.conditions.corridor_width_mm, maze.conditions.segment_lengths_mm,
               maze.conditions.depth)
        if key == self._maze_key:
            return
        self._maze_key = key
        for handle in self._maze_nodes:  # another maze (other conditions): start afresh
            handle.remove()
        self._maze_nodes = []
        s = _Recording(self.server.scene, self._maze_nodes)
        x0, x1, y0, y1 = maze.bounds()
        pad = 80.0
        with self.server.atomic():
            s.add_box("/maze/floor", color=(46, 52, 64),
                      dimensions=((x1 - x0 + 2 * pad) * MM, (y1 - y0 + 2 * pad) * MM, 4 * MM),
                      position=((x0 + x1) / 2 * MM, (y0 + y1) / 2 * MM, -4 * MM))
            for i, (cx0, cx1, cy0, cy1) in enumerate(maze.corridors):
                s.add_box(f"/maze/corridors/c{i:02d}", color=(236, 239, 244),
                          dimensions=((cx1 - cx0) * MM, (cy1 - cy0) * MM, 1 * MM),
                          position=((cx0 + cx1) / 2 * MM, (cy0 + cy1) / 2 * MM, -1 * MM),
                          cast_shadow=False)
            boxes = [(bx0 * MM, bx1 * MM, by0 * MM, by1 * MM, 0.0, WALL_HEIGHT_MM * MM)
                     for bx0, bx1, by0, by1 in wall_blocks(maze)]
            verts, faces = _box_mesh(boxes)
            s.add_mesh_simple("/maze/walls", verts, faces, color=(94, 129, 172),
                              flat_shading=True)
            for g in maze.goals:
                gx0, gx1, gy0, gy1 = g.region
                s.add_box(f"/maze/goals/g{g.number}/region", color=goal_colour(g.number),
                          opacity=0.8,
                          dimensions=((gx1 - gx0) * MM, (gy1 - gy0) * MM, 2 * MM),
                          position=((gx0 + gx1) / 2 * MM, (gy0 + gy1) / 2 * MM, 0.5 * MM),
                          cast_shadow=False)
                s.add_label(f"/maze/goals/g{g.number}/label", f"{g.number} {g.sequence}",
                            position=(g.centre[0] * MM, g.centre[1] * MM, 0.09),
                            anchor="center-center", font_screen_scale=1.3)
            for name, side, (px0, px1, py0, py1) in zip(("P1", "P2"), "LR", maze.checkpoints):
                s.add_box(f"/maze/checkpoints/{name}/region", color=(235, 203, 139), opacity=0.4,
                          dimensions=((px1 - px0) * MM, (py1 - py0) * MM, 2 * MM),
                          position=((px0 + px1) / 2 * MM, (py0 + py1) / 2 * MM, 0.5 * MM),
                          cast_shadow=False)
                s.add_label(f"/maze/checkpoints/{name}/label", f"{name} ({side})",
                            position=((px0 + px1) / 2 * MM, (py0 + py1) / 2 * MM, 0.09),
                            anchor="center-center")
            hx, hy, _ = maze.home
            s.add_label("/maze/home", "home", position=(hx * MM, (hy - 60) * MM, 0.05),
                        anchor="center-center")
        self._frame_view(maze)

    def _frame_view(self, maze: MazeSpec) -> None:
        """Aim the camera at all of ``maze``: new clients' (and *reset view*'s) through
        ``initial_camera``, and, where the framing differs from the one shown (a maze of
        another size), every connected client's, as a fresh page load frames it. The same
        framing again leaves each client's orbit and zoom as its user left them."""
        view = maze_view(maze)
        if view == self._view:
            return
        self._view = view
        look_at, position, up = view
        cam = self.server.initial_camera
        cam.look_at = look_at
        cam.position = position
        cam.up = up
        # initial_camera moves no connected client (only its reset target): move each one.
        # A client is listed once it has reported its camera, so its camera can be set.
        for client in self.server.get_clients().values():
            with client.atomic():
                # position first: setting it carries look_at along; then aim and level it
                client.camera.position = position
                client.camera.look_at = look_at
                client.camera.up_direction = up

    # --- frames ------------------------------------------------------------------------------
    def update(self, frame) -> None:
        """Show ``frame`` (an ``app.lab.Frame``): robot pose, rays and trail, atomically."""
        with self._lock:
            x, y, h = frame.pose
            pts, cols = ray_segments(frame.readings, self.sensor_range_mm)
            with self.server.atomic():
                self._robot.position = (x * MM, y * MM, 0.0)
                self._robot.wxyz = heading_wxyz(h)
                self._rays.points = pts
                self._rays.colors = cols
                self._update_trail(frame.trial_id, frame.path)
                if self.marked is not None and self._marked_trial is not None \
                        and frame.trial_id != self._marked_trial:  # the mark was another trial's
                    self.marked = self._marked_trial = None
                    self._hide_mark()
            # send now rather than at the end of viser's 1/60 s window: one websocket message
            # per frame, and the first frame of a trial leaves without waiting
            self.server.flush()
            self.frames += 1
            self._times.append(time.monotonic())
            self.last_frame = frame

    def mark(self, pose, label: str = "", trial_id: int | None = None) -> None:
        """A ghost of the robot at ``pose`` (x_mm, y_mm, heading_rad) with ``label`` above it
        (the step the trace points at) of trial ``trial_id``; None removes it. A frame of
        another trial removes it too (``update``): whichever page drew it, the mark belongs
        to its trial."""
        with self._lock:
            self.marked = None if pose is None else {
                "label": label, "pose": {"x_mm": pose[0], "y_mm": pose[1], "heading_rad": pose[2]}}
            self._marked_trial = None if pose is None else trial_id
            with self.server.atomic():
                if pose is None:
                    self._hide_mark()
                else:
                    x, y, h = pose
                    if self._marker is None:
                        self._marker = self.server.scene.add_frame("/marker", show_axes=False)
                        self.server.scene.add_cylinder(
                            "/marker/body", radius=BODY_RADIUS_MM * MM,
                            height=BODY_HEIGHT_MM * MM, color=MARKER_COLOUR, opacity=0.55,
                            position=(0.0, 0.0, BODY_HEIGHT_MM / 2 * MM), cast_shadow=False)
                        self.server.scene.add_box(
                            "/marker/heading", color=(60, 60, 70),
                            dimensions=(14 * MM, 22 * MM, 6 * MM),
                            position=((BODY_RADIUS_MM - 10) * MM, 0.0,
                                      (BODY_HEIGHT_MM + 3) * MM))
                    self._marker.position = (x * MM, y * MM, 0.0)
                    self._marker.wxyz = heading_wxyz(h)
                    self._marker.visible = True
                    if self._marker_label is None:
                        self._marker_label = self.server.scene.add_label(
                            "/marker_label", label, position=(x * MM, y * MM, 0.08),
                            anchor="bottom-center", font_screen_scale=1.2)
                    self._marker_label.text = label
                    self._marker_label.position = (x * MM, y * MM, 0.08)
                    self._marker_label.visible = True
            self.server.flush()

    def _hide_mark(self) -> None:
        for h in (self._marker, self._marker_label):
            if h is not None:
                h.visible = False

    def _update_trail(self, trial_id: int, path: np.ndarray) -> None:
        s = self.server.scene
        if trial_id != self._trail_trial or len(path) < self._trail_points:
            for handle in self._trail:
                handle.remove()
            self._trail = []
            self._trail_trial = trial_id
        self._trail_points = len(path)
        n_seg = len(path) - 1
        if n_seg < 1:
            return
        pts3 = np.zeros((len(path), 3), dtype=np.float32)
        pts3[:, :2] = path * MM
        pts3[:, 2] = 1.5 * MM
        n_chunks = (n_seg + TRAIL_CHUNK - 1) // TRAIL_CHUNK
        first = max(0, len(self._trail) - 1)  # the last drawn chunk may have grown
        for c in range(first, n_chunks):
            a, b = c * TRAIL_CHUNK, min((c + 1) * TRAIL_CHUNK, n_seg)
            seg = np.stack([pts3[a:b], pts3[a + 1:b + 1]], axis=1)
            if c < len(self._trail):
                self._trail[c].points = seg
            else:
                self._trail.append(s.add_line_segments(
                    f"/trail/t{c:03d}", seg, (191, 97, 106), thickness=2.5,
                    thickness_units="screen"))

    def stats(self) -> dict:
        """Frames pushed, and the rate over the last second (frames / s)."""
        with self._lock:
            now = time.monotonic()
            recent = [t for t in self._times if now - t <= 1.0]
            clients = len(self.server.get_clients())
            last = self.last_frame
            return {"frames": self.frames, "fps_last_second": len(recent), "clients": clients,
                    "port": self.server.get_port(), "marker": self.marked,
                    "last_frame": None if last is None else {
                        "trial_id": last.trial_id, "step": last.step,
                        "pose": {"x_mm": last.pose[0], "y_mm": last.pose[1],
                                 "heading_rad": last.pose[2]}}}
