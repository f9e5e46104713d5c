"""The maze: an H-tree of T-junctions built from the conditions (MODEL.md section 1).

Free space is the union of axis-aligned corridor rectangles; the walls are the boundary of that
union, found by coordinate compression (a cell of the compressed grid is free when its centre
is in a corridor; a cell edge between a free and a walled cell is wall; collinear edges merge).
Depth 3 with the default lengths gives the model's 8 goals and 32 wall segments; depth 4 is the
same code with other numbers.

Tree: the stem runs from home (0, 0) along +y to J1. A junction at level k (1..depth) is reached
along its arrival direction ``a``; its side arms run along ``p = rot90(a)`` (left) and ``-p``
(right) for ``L_k`` to the next junctions or, at the last level, to the goal centres. Goal
number g = 1 + sum_k b_k 2^(depth-k), b_k = 0 for a left turn at level k, 1 for a right.

For the kernels the maze becomes flat float64/int arrays (``MazeArrays``), including a uniform
grid that lists, per cell, the walls that a sensor ray or the body of a robot centred in that
cell can reach: rays then test a handful of walls instead of all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .conditions import Conditions
from .constants import BODY_RADIUS_MM, CHECKPOINT_MM, GOAL_DEPTH_MM, SENSOR_ORIGIN_MAX_MM

CULL_CELL_MM = 20.0
#: one character a goal, as a map's cell shows it (the lab's TN map, ``ctrnn-lab tn-map``'s
#: text): goal k is GOAL_CHARS[k - 1], so goals 10-16 of the 16-goal maze are a-g
GOAL_CHARS = "123456789abcdefghijklmnopqrstuvwxyz"


def goal_char(goal: int) -> str:
    """Goal ``goal``'s one character in a map's cell."""
    return GOAL_CHARS[goal - 1]


@dataclass(frozen=True)
class Junction:
    """A T-junction: level, centre, arrival and left directions, the turns that lead to it."""
    index: int
    level: int  # 1..depth
    centre: tuple[float, float]
    arrival: tuple[float, float]  # unit vector along which the robot arrives
    left: tuple[float, float]  # rot90(arrival)
    path: str  # turns taken to get here ("" for J1)


@dataclass(frozen=True)
class Goal:
    """A goal: number, canonical turn sequence, centre, last junction, region where it counts."""
    number: int  # 1..2**depth
    sequence: str  # canonical turn sequence, e.g. "RLR"
    centre: tuple[float, float]
    junction: int  # index of the last junction
    region: tuple[float, float, float, float]  # x0, x1, y0, y1 where the goal counts


@dataclass(frozen=True)
class MazeSpec:
    """The maze of some conditions: corridors, walls, junctions, goals, P1 / P2, home pose."""
    conditions: Conditions
    corridors: tuple[tuple[float, float, float, float], ...]  # x0, x1, y0, y1
    walls: np.ndarray  # (W, 4) x0, y0, x1, y1 with x0 <= x1, y0 <= y1, axis-aligned
    junctions: tuple[Junction, ...]
    goals: tuple[Goal, ...]
    checkpoints: tuple[tuple[float, float, float, float], ...]  # P1 (left), P2 (right) regions
    home: tuple[float, float, float]  # x, y, heading_rad

    @property
    def n_goals(self) -> int:
        """Number of goals (2 ** depth)."""
        return len(self.goals)

    def goal_of_sequence(self, seq: str) -> int:
        """The goal whose canonical turn sequence is ``seq`` (ValueError if none)."""
        for g in self.goals:
            if g.sequence == seq:
                return g.number
        raise ValueError(f"no goal has the turn sequence {seq!r}")

    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) in mm of the union of the corridors."""
        c = np.array(self.corridors)
        return (float(c[:, 0].min()), float(c[:, 1].max()), float(c[:, 2].min()),
                float(c[:, 3].max()))

    def is_free(self, x: float, y: float) -> bool:
        """True when (x, y) lies in some corridor, edges included."""
        return any(x0 <= x <= x1 and y0 <= y <= y1 for x0, x1, y0, y1 in self.corridors)


def _rot90(v):
    return (-v[1], v[0])


def _rect_along(c, d, lo, hi, half):
    """Axis-aligned rectangle from c + d*lo to c + d*hi, half-width ``half`` across d."""
    pts = [(c[0] + d[0] * s, c[1] + d[1] * s) for s in (lo, hi)]
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    if d[0] != 0:  # along x
        return (min(xs), max(xs), c[1] - half, c[1] + half)
    return (c[0] - half, c[0] + half, min(ys), max(ys))


@lru_cache(maxsize=32)
def build_maze(conditions: Conditions | None = None) -> MazeSpec:
    """The maze of MODEL.md section 1 for ``conditions`` (cached)."""
    cond = conditions or Conditions()
    w = cond.corridor_width_mm
    half = w / 2.0
    L = cond.segment_lengths_mm
    depth = cond.depth
    home = (0.0, 0.0)
    up = (0.0, 1.0)
    j1 = (0.0, L[0])
    corridors = [_rect_along(home, up, -half, L[0] + half, half)]
    junctions: list[Junction] = []
    goals: list[Goal] = []

    def visit(level, centre, arrival, path):
        idx = len(junctions)
        left = _rot90(arrival)
        junctions.append(Junction(idx, level, centre, arrival, left, path))
        length = L[level]
        corridors.append(_rect_along(centre, left, -(length + half), length + half, half))
        for turn, sign in (("L", 1.0), ("R", -1.0)):
            d = (left[0] * sign, left[1] * sign)
            child = (centre[0] + d[0] * length, centre[1] + d[1] * length)
            if level < depth:
                visit(level + 1, child, d, path + turn)
            else:
                seq = path + turn
                number = 1 + sum((1 << (depth - 1 - k)) for k, t in enumerate(seq) if t == "R")
                region = _rect_along(centre, d, GOAL_DEPTH_MM, length + half, half)
                goals.append(Goal(number, seq, child, idx, region))

    visit(1, j1, up, "")
    goals.sort(key=lambda g: g.number)
    jl = junctions[0]
    checkpoints = tuple(
        _rect_along(jl.centre, (jl.left[0] * s, jl.left[1] * s), CHECKPOINT_MM, L[1] + half, half)
        for s in (1.0, -1.0))
    _check_separation(corridors, junctions, depth)
    walls = union_boundary(corridors)
    return MazeSpec(cond, tuple(corridors), walls, tuple(junctions), tuple(goals), checkpoints,
                    (0.0, 0.0, math.pi / 2))


def _check_separation(corridors, junctions, depth) -> None:
    """Corridors that are not parent and child must not touch (else the tree has shortcuts)."""
    # corridor 0 is the stem, corridor k+1 belongs to junction k; parent of junction k's
    # corridor is the corridor of the junction it was reached from.
    parent = {1: 0}
    by_path = {j.path: j.index for j in junctions}
    for j in junctions[1:]:
        parent[j.index + 1] = by_path[j.path[:-1]] + 1
    n = len(corridors)
    for a in range(n):
        for b in range(a + 1, n):
            if parent.get(b) == a or parent.get(a) == b:
                continue
            ra, rb = corridors[a], corridors[b]
            gap_x = max(rb[0] - ra[1], ra[0] - rb[1])
            gap_y = max(rb[2] - ra[3], ra[2] - rb[3])
            if max(gap_x, gap_y) < 2 * BODY_RADIUS_MM:
                from .conditions import ConditionError
                raise ConditionError(
                    f"maze corridors {a} and {b} are {max(gap_x, gap_y):.0f} mm apart (at least "
                    f"{2 * BODY_RADIUS_MM:.0f} mm of wall needed): choose other segment_lengths_mm")


def union_boundary(rects) -> np.ndarray:
    """Boundary of a union of axis-aligned rectangles as merged axis-aligned segments."""
    xs = sorted({v for r in rects for v in (r[0], r[1])})
    ys = sorted({v for r in rects for v in (r[2], r[3])})
    nx, ny = len(xs) - 1, len(ys) - 1
    inside = np.zeros((nx + 2, ny + 2), dtype=bool)  # padded by one walled cell each side
    for i in range(nx):
        cx = 0.5 * (xs[i] + xs[i + 1])
        for j in range(ny):
            cy = 0.5 * (ys[j] + ys[j + 1])
            inside[i + 1, j + 1] = any(r[0] <= cx <= r[1] and r[2] <= cy <= r[3] for r in rects)
    segs = []
    # vertical edges at xs[i], between cells i-1 and i (padded indices i and i+1)
    for i in range(nx + 1):
        run = None
        for j in range(ny + 1):
            side = (int(inside[i, j + 1]) - int(inside[i + 1, j + 1])) if j < ny else 0
            if run is not None and side != run[1]:
                segs.append((xs[i], ys[run[0]], xs[i], ys[j]))
                run = None
            if run is None and side != 0:
                run = (j, side)
    for j in range(ny + 1):
        run = None
        for i in range(nx + 1):
            side = (int(inside[i + 1, j]) - int(inside[i + 1, j + 1])) if i < nx else 0
            if run is not None and side != run[1]:
                segs.append((xs[run[0]], ys[j], xs[i], ys[j]))
                run = None
            if run is None and side != 0:
                run = (i, side)
    return np.array(segs, dtype=np.float64)


# --- flat arrays for the kernels --------------------------------------------------------------

@dataclass(frozen=True)
class MazeArrays:
    """The maze as flat arrays for the kernels, with the wall-culling grid."""
    walls: np.ndarray  # (W, 4) float64
    grid: np.ndarray  # (5,) float64: x0, y0, cell_mm, nx, ny
    cell_start: np.ndarray  # (nx*ny + 1,) int64
    # int64 wall indices: cell c owns cell_walls[cell_start[c]:cell_start[c+1]]
    cell_walls: np.ndarray
    junctions: np.ndarray  # (J, 6) float64: cx, cy, ax, ay, lx, ly
    goals: np.ndarray  # (G, 4) float64 goal regions x0, x1, y0, y1; row g-1 is goal g
    goal_paths: np.ndarray  # (G,) int64: bits of the canonical path (for reporting)
    checkpoints: np.ndarray  # (2, 4) float64: P1, P2 regions
    home: np.ndarray  # (3,) x, y, heading

    def as_tuple(self):
        """The arrays in the kernels' argument order (walls ... checkpoints, home)."""
        return (self.walls, self.grid, self.cell_start, self.cell_walls, self.junctions,
                self.goals, self.checkpoints, self.home)


#: The conditions that shape the maze itself (the rest shape the robot, its network or the GA).
MAZE_CONDITIONS = ("corridor_width_mm", "segment_lengths_mm", "depth")


def on_paper_maze(conditions: Conditions) -> bool:
    """True when ``conditions`` keep the paper's maze: every ``MAZE_CONDITIONS`` one at its
    default (8 goals, the paper's corridors)."""
    here, default = conditions.to_dict(), Conditions().to_dict()
    return all(here[k] == default[k] for k in MAZE_CONDITIONS)


def reach_mm(conditions: Conditions) -> float:
    """How far from the robot centre a ray or the body can touch a wall."""
    return max(SENSOR_ORIGIN_MAX_MM + conditions.sensor_range_mm, BODY_RADIUS_MM) + 1.0


@lru_cache(maxsize=32)
def maze_arrays(conditions: Conditions | None = None) -> MazeArrays:
    """The kernels' read-only arrays of the maze for ``conditions`` (cached)."""
    cond = conditions or Conditions()
    maze = build_maze(cond)
    walls = maze.walls
    reach = reach_mm(cond)
    bx0, bx1, by0, by1 = maze.bounds()
    cell = CULL_CELL_MM
    gx0, gy0 = bx0 - cell, by0 - cell
    nx = int(math.ceil((bx1 - bx0) / cell)) + 2
    ny = int(math.ceil((by1 - by0) / cell)) + 2
    cx0 = gx0 + cell * np.arange(nx)
    cy0 = gy0 + cell * np.arange(ny)
    lists = []
    # distance between each cell rectangle and each wall segment (both axis-aligned boxes)
    for i in range(nx):
        dx = np.maximum(0.0, np.maximum(walls[:, 0] - (cx0[i] + cell), cx0[i] - walls[:, 2]))
        for j in range(ny):
            dy = np.maximum(0.0, np.maximum(walls[:, 1] - (cy0[j] + cell), cy0[j] - walls[:, 3]))
            lists.append(np.nonzero(dx * dx + dy * dy <= reach * reach)[0])
    # cell index c = i * ny + j
    counts = np.array([len(x) for x in lists])
    cell_start = np.zeros(len(lists) + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    cell_walls = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
    junctions = np.array([(*j.centre, *j.arrival, *j.left) for j in maze.junctions],
                         dtype=np.float64)
    goals = np.array([g.region for g in maze.goals], dtype=np.float64)
    goal_paths = np.array([sum(1 << (len(g.sequence) - 1 - k) for k, t in enumerate(g.sequence)
                               if t == "R") for g in maze.goals], dtype=np.int64)
    for a in (walls, junctions, goals, cell_start, cell_walls):
        a.setflags(write=False)
    return MazeArrays(walls, np.array([gx0, gy0, cell, nx, ny], dtype=np.float64), cell_start,
                      cell_walls, junctions, goals, goal_paths,
                      np.array(maze.checkpoints, dtype=np.float64), np.array(maze.home))
