"""Fitness F = F_OA + F_goal (paper Eqs. 4-6, MODEL.md section 5).

- F_OA: the per-step term Vbar (1 - sqrt(dV)) (1 - Smax), summed in the kernel over every step
  of all 24 trials (the colliding step included), divided by 24 * 2000: crashing early does not
  pay.
- F_goal: per session with trial goals (g1, g2): g1 = g2 = g gives goal g 20; g1 != g2 gives g1
  10 and g2 0; a single goal gives it 10. F_goal = sum over goals of the max over sessions.
- Goals reached: the number of goals that scored 20 (the paper's performance measure).
- Readings of MODEL.md section 10: under ``goal_schedule`` F_goal sums only the rewarded goals
  (goals reached still counts all); ``connection_cost`` subtracts cost x connections
  (``connection_penalty``).
"""

from __future__ import annotations

import numpy as np

from .constants import GOAL_REWARD, MAX_STEPS


def session_rewards(goals: np.ndarray, n_goals: int) -> np.ndarray:
    """(P, M, 2) trial goals (<= 0: none) -> (P, M, n_goals) reward of each goal per session."""
    goals = np.asarray(goals)
    p, m, _ = goals.shape
    g1, g2 = goals[..., 0], goals[..., 1]
    r = np.zeros((p, m, n_goals + 1))
    pi, mi = np.indices((p, m))
    award1 = np.where(g1 > 0, np.where(g1 == g2, 2 * GOAL_REWARD, GOAL_REWARD), 0.0)
    r[pi, mi, np.clip(g1, 0, None)] = award1
    lone2 = (g2 > 0) & (g1 <= 0)
    r2 = np.where(lone2, GOAL_REWARD, 0.0)
    idx2 = np.where(lone2, g2, 0)
    np.maximum.at(r, (pi, mi, idx2), r2)
    return r[..., 1:]


def goal_fitness(goals: np.ndarray, n_goals: int,
                 rewarded: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(P, M, 2) -> (F_goal (P,), goals reached (P,)).

    ``rewarded`` (n_goals,) bool, goal g at index g - 1: F_goal sums only those goals (None:
    all); goals reached always counts every goal."""
    best = session_rewards(goals, n_goals).max(axis=1)
    reached = (best >= 2 * GOAL_REWARD).sum(axis=1)
    if rewarded is None:
        return best.sum(axis=1), reached
    rewarded = np.asarray(rewarded, dtype=bool)
    if rewarded.shape != (n_goals,):
        raise ValueError(f"rewarded has shape {rewarded.shape}, expected ({n_goals},)")
    return (best * rewarded).sum(axis=1), reached


def goals_reached_in(goals: np.ndarray, n_goals: int, which: np.ndarray) -> np.ndarray:
    """(P, M, 2) -> (P,) the goals of the mask ``which`` (n_goals,) that scored 20."""
    best = session_rewards(goals, n_goals).max(axis=1)
    return ((best >= 2 * GOAL_REWARD) & np.asarray(which, dtype=bool)).sum(axis=1)


def connection_penalty(fitness: np.ndarray, connections: np.ndarray,
                       cost: float) -> np.ndarray:
    """F - cost x connections; ``fitness`` itself (the same array) when cost is 0."""
    if cost == 0:
        return fitness
    return fitness - cost * np.asarray(connections, dtype=np.float64)


def obstacle_fitness(fsum: np.ndarray, max_steps: int = MAX_STEPS) -> np.ndarray:
    """(P, M, T) per-trial sums of f_t -> F_OA (P,) in [0, 1]."""
    fsum = np.asarray(fsum)
    n_trials = fsum.shape[1] * fsum.shape[2]
    return fsum.reshape(fsum.shape[0], -1).sum(axis=1) / (n_trials * max_steps)


def reached_goals(goals: np.ndarray, n_goals: int) -> list[list[int]]:
    """Which goals each individual reached repeatedly (scored 20)."""
    best = session_rewards(goals, n_goals).max(axis=1)
    return [list(np.nonzero(row >= 2 * GOAL_REWARD)[0] + 1) for row in best]


def obstacle_fitness_per_step(fsum: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(P, M, T) per-trial sums of f_t and steps run -> F_OA (P,) over the steps run.

    The ``f_oa_norm = steps_run`` reading: the mean of f_t over every step the trials ran, in
    [0, 1]; an individual that ran no step at all scores 0."""
    fsum = np.asarray(fsum, dtype=np.float64)
    steps = np.asarray(steps)
    total = steps.reshape(steps.shape[0], -1).sum(axis=1)
    s = fsum.reshape(fsum.shape[0], -1).sum(axis=1)
    return np.where(total > 0, s / np.maximum(total, 1), 0.0)
