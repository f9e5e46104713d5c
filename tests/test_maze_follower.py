"""A scripted centreline follower drives the kernel robot to every goal (MODEL.md section 1).

The follower is test code: it reads the pose and sends integer wheel commands through
``engine.kernels.robot_step`` (the same motion, collision, goal and turn bookkeeping as a
network-driven trial). It drives along the corridor centre lines, stops at each junction
centre, turns in place to face the chosen arm, and goes on until a goal ends the trial.
"""

import math

import numpy as np
import pytest

from engine import kernels as K
from engine.conditions import Conditions
from engine.constants import AXLE_MM, BODY_RADIUS_MM
from engine.maze import build_maze
from engine.trial import condition_vector, flag_vector, kernel_maze


class Robot:
    def __init__(self, cond: Conditions):
        self.cond = cond
        self.maze = build_maze(cond)
        self.arrays = kernel_maze(cond)
        self.cv = condition_vector(cond)
        self.flags = flag_vector(False, False)
        x, y, h = self.maze.home
        self.fs = np.zeros(K.N_FSTATE)
        self.fs[[K.S_X, K.S_Y, K.S_H, K.S_COS, K.S_SIN]] = x, y, h, math.cos(h), math.sin(h)
        self.ist = np.zeros(K.N_ISTATE, np.int64)
        self.ist[K.I_OUTCOME] = K.OUT_RUNNING
        self.ist[K.I_JUNCTION] = -1
        self.rng = np.zeros(1, np.uint64)
        self.exits = np.zeros((K.MAX_EXITS, 3), np.int64)
        self.outcome = K.OUT_RUNNING

    @property
    def pose(self):
        return self.fs[K.S_X], self.fs[K.S_Y], self.fs[K.S_H]

    @property
    def steps(self):
        return int(self.ist[K.I_STEP])

    def step(self, cl: int, cr: int) -> int:
        assert self.outcome == K.OUT_RUNNING
        assert cl == int(cl) and cr == int(cr) and max(abs(cl), abs(cr)) <= self.cond.cmd_max
        self.outcome = K.robot_step(float(cl), float(cr), self.fs, self.ist, self.rng,
                                    *self.arrays, self.cv, self.flags, self.exits)
        self.ist[K.I_STEP] += 1
        return self.outcome

    def exit_list(self):
        n = int(self.ist[K.I_NEXITS])
        return [(int(j), "LR"[int(s)]) for j, s, _ in self.exits[:n]]


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def follow(cond: Conditions, sequence: str, top: int = 10, max_steps: int = 6000) -> Robot:
    """Drive the turn ``sequence`` along the centre lines, turning in place at junctions."""
    robot = Robot(cond)
    maze = robot.maze
    mm_per_unit = cond.mm_s_per_unit * cond.dt_s  # distance per step per command unit
    rad_per_unit = 2.0 * mm_per_unit / AXLE_MM  # in-place turn per step per command unit
    by_path = {j.path: j for j in maze.junctions}
    plan = []
    for k, side in enumerate(sequence):
        j = by_path[sequence[:k]]
        plan.append(("drive", j.centre, j.arrival))
        arm = j.left if side == "L" else (-j.left[0], -j.left[1])
        plan.append(("turn", math.atan2(arm[1], arm[0])))
    goal = maze.goals[maze.goal_of_sequence(sequence) - 1]
    plan.append(("drive", goal.centre, arm))

    for item in plan:
        if item[0] == "turn":
            while robot.outcome == K.OUT_RUNNING:
                u = int(np.clip(round(wrap(item[1] - robot.pose[2]) / rad_per_unit), -top, top))
                if u == 0:
                    break
                robot.step(-u, u)
            continue
        _, (px, py), (dx, dy) = item
        while robot.outcome == K.OUT_RUNNING and robot.steps < max_steps:
            x, y, h = robot.pose
            remaining = (px - x) * dx + (py - y) * dy
            u = min(top, int(round(remaining / mm_per_unit)))
            if u <= 0:
                break
            lateral = dx * (y - py) - dy * (x - px)  # > 0: left of the centre line
            k = 0
            if u == top:  # steer only at cruising speed
                correction = wrap(math.atan2(dy, dx) - h) - 0.01 * lateral
                k = int(np.clip(round(correction / (rad_per_unit / 2)), -2, 2))
            robot.step(u - max(k, 0), u + min(k, 0))
        if robot.outcome != K.OUT_RUNNING:
            break
    return robot


def all_sequences(depth):
    return ["".join("LR"[(g >> (depth - 1 - k)) & 1] for k in range(depth))
            for g in range(2 ** depth)]


@pytest.mark.parametrize("sequence", all_sequences(3))
def test_follower_reaches_every_goal_of_the_default_maze(sequence):
    cond = Conditions()
    robot = follow(cond, sequence)
    # MODEL.md section 1: g = 1 + 4 b1 + 2 b2 + b3, L = 0, R = 1
    b = [1 if t == "R" else 0 for t in sequence]
    number = 1 + 4 * b[0] + 2 * b[1] + b[2]
    assert robot.outcome == number, f"{sequence}: outcome {robot.outcome} at {robot.pose}"
    assert [s for _, s in robot.exit_list()] == list(sequence)
    # the exits happened at the junctions along the path
    maze = robot.maze
    assert [maze.junctions[j].path for j, _ in robot.exit_list()] == \
        [sequence[:k] for k in range(3)]
    # MODEL.md section 1: about 715 steps at 80 mm/s (pure path length 645)
    assert 0.9 * 715 <= robot.steps <= 1.1 * 715
    # it ended inside goal arm ``number``, 200 mm or more past its last junction
    goal = maze.goals[number - 1]
    x0, x1, y0, y1 = goal.region
    x, y, _ = robot.pose
    assert x0 <= x <= x1 and y0 <= y <= y1
    j3 = maze.junctions[goal.junction].centre
    assert math.hypot(x - j3[0], y - j3[1]) >= 200.0


def test_goal_centres_and_numbers_are_the_specs():
    maze = build_maze(Conditions())
    centres = {1: (-350, 50), 2: (-850, 50), 3: (-850, 850), 4: (-350, 850),
               5: (350, 850), 6: (850, 850), 7: (850, 50), 8: (350, 50)}
    for g in maze.goals:
        assert g.centre == pytest.approx(centres[g.number])
    assert maze.goal_of_sequence("RLR") == 6  # as in the paper


def test_follower_at_half_speed_takes_about_1450_steps():
    robot = follow(Conditions(), "RLR", top=5)
    assert robot.outcome == 6
    assert 0.9 * 1450 <= robot.steps <= 1.1 * 1450


@pytest.mark.slow
def test_follower_reaches_all_16_goals_of_the_depth_4_maze():
    cond = Conditions(depth=4)
    maze = build_maze(cond)
    reached = set()
    for sequence in all_sequences(4):
        robot = follow(cond, sequence)
        assert robot.outcome == maze.goal_of_sequence(sequence), (sequence, robot.outcome)
        assert "".join(s for _, s in robot.exit_list()) == sequence
        reached.add(robot.outcome)
    assert reached == set(range(1, 17))


def test_driving_straight_into_the_facing_wall_of_j1_collides():
    cond = Conditions()
    robot = Robot(cond)
    facing_wall_y = 530.0
    last_y = robot.pose[1]
    while robot.outcome == K.OUT_RUNNING and robot.steps < 1000:
        last_y = robot.pose[1]
        robot.step(10, 10)
    assert robot.outcome == K.OUT_COLLISION
    # the first step that brings the body within its radius of the wall
    y = robot.pose[1]
    assert last_y <= facing_wall_y - BODY_RADIUS_MM < y
    assert abs(robot.pose[0]) < 1e-9
    assert robot.exit_list() == []  # straight through J1: no turn recorded
