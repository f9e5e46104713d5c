"""Evaluation of a whole population: 12 sessions x 2 trials per individual, in parallel.

Trial (individual p, session m, trial t) of generation ``generation`` in run ``run_seed`` gets
the noise seed ``derive_seeds(TAG_TRIAL, run_seed, generation, p, m, t)``: results do not depend
on the thread count or the order the trials run in (MODEL.md section 6).

F = F_OA + F_goal - connection_cost x connections (MODEL.md section 10; the default cost 0
leaves F = F_OA + F_goal exactly). F_goal sums the ``rewarded`` goals only, when given (the
caller's ``goal_schedule``, ``engine.goal_schedule.rewarded_goals``); goals reached counts all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conditions import Conditions
from .constants import MAX_STEPS, N_SESSIONS, N_TRIALS
from .fitness import connection_penalty, goal_fitness, obstacle_fitness, obstacle_fitness_per_step
from .genome import connection_counts, decode_population
from .network import topology
from .seeds import TAG_TRIAL, derive_seeds
from .trial import BatchResult, run_trials


@dataclass
class PopulationEval:
    """Fitness and trial outcomes of one population's evaluation (12 sessions x 2 trials)."""
    fitness: np.ndarray  # (P,) F = F_OA + F_goal - connection_cost x connections
    f_oa: np.ndarray  # (P,)
    f_goal: np.ndarray  # (P,)
    goals_reached: np.ndarray  # (P,) goals that scored 20
    trial_goals: np.ndarray  # (P, 12, 2): goal number, 0 timeout, -1 collision
    trial_steps: np.ndarray  # (P, 12, 2)
    batch: BatchResult
    connections: np.ndarray | None = None  # (P,) enabled connections of each genome

    @property
    def total_steps(self) -> int:
        """Steps run by all trials of the evaluation."""
        return int(self.trial_steps.sum())


def evaluate_population(kind: str, bits: np.ndarray, conditions: Conditions | None = None, *,
                        run_seed: int = 0, generation: int = 0, motor_noise: bool = True,
                        sensor_noise: bool = True, threads: int | None = None,
                        seed_tag: int = TAG_TRIAL, max_steps: int = MAX_STEPS,
                        rewarded: np.ndarray | None = None) -> PopulationEval:
    """F, F_OA, F_goal and goals of every genome of ``bits`` (P, n_bits), in parallel.

    ``rewarded`` (n_goals,) bool: the goals F_goal counts (None: all)."""
    cond = conditions or Conditions()
    top = topology(kind)
    bits = np.atleast_2d(np.asarray(bits, dtype=np.uint8))
    d = decode_population(kind, bits, cond.weight_grid)
    p = bits.shape[0]
    m, t, n = N_SESSIONS, N_TRIALS, top.n_neurons
    pi, mi, ti = np.indices((p, m, t))
    gamma0 = np.zeros((p, m, t, n))
    tn = list(top.task)
    gamma0[..., tn] = d["tn0"][:, :, None, :]
    seeds = derive_seeds(seed_tag, run_seed, generation, pi, mi, ti)
    res = run_trials(d["tau"], d["theta"], d["w"], d["ws"], pi.ravel(), gamma0.reshape(-1, n),
                     seeds.ravel(), cond, sensor_noise=sensor_noise, motor_noise=motor_noise,
                     threads=threads, max_steps=max_steps)
    goals = res.outcome.reshape(p, m, t)
    f_goal, reached = goal_fitness(goals, cond.n_goals, rewarded)
    steps = res.steps.reshape(p, m, t)
    if cond.f_oa_norm == "steps_run":  # a reading of MODEL.md section 9
        f_oa = obstacle_fitness_per_step(res.f_oa_sum.reshape(p, m, t), steps)
    else:
        f_oa = obstacle_fitness(res.f_oa_sum.reshape(p, m, t), max_steps)
    connections = connection_counts(kind, bits)
    fitness = connection_penalty(f_oa + f_goal, connections, cond.connection_cost)
    return PopulationEval(fitness, f_oa, f_goal, reached, goals, steps, res, connections)


def session_outcomes(params, conditions: Conditions | None = None, *, sensor_noise: bool = False,
                     motor_noise: bool = False, seed: int = 0,
                     threads: int | None = None) -> list[dict]:
    """One trial per evolved session (noise off by default): goal, sequence, steps per session."""
    cond = conditions or Conditions()
    top = params.topology
    m = params.tn0.shape[0]
    gamma0 = np.zeros((m, top.n_neurons))
    gamma0[:, list(top.task)] = params.tn0
    seeds = derive_seeds(TAG_TRIAL, seed, 0, 0, np.arange(m), 0)
    res = run_trials(params.tau, params.theta, params.w, params.ws, np.zeros(m, np.int64), gamma0,
                     seeds, cond, sensor_noise=sensor_noise, motor_noise=motor_noise,
                     threads=threads)
    out = []
    for k in range(m):
        o = int(res.outcome[k])
        out.append({"session": k + 1, "tn0": [float(v) for v in params.tn0[k]],
                    "goal": o, "sequence": res.sequence(k, cond), "steps": int(res.steps[k])})
    return out
