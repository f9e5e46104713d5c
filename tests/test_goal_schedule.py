"""Modularly varying goals (MODEL.md section 10): which goals each generation rewards, F_goal
over them only, goal counts over all, the history's record of it, and adaptation speed."""

import json

import numpy as np
import pytest

from engine import evolution
from engine.conditions import ConditionError, Conditions
from engine.evaluate import evaluate_population
from engine.fitness import goal_fitness, goals_reached_in
from engine.genome import random_population
from engine.genome_file import genome_from_dict, load_genome
from engine.goal_schedule import (
    adaptation,
    adaptation_summary,
    goal_mask,
    period,
    rewarded_goals,
    rewarded_set,
)
from engine.maze import build_maze


def test_goal_schedule_values():
    assert Conditions().goal_schedule == "all" and period(Conditions()) is None
    c = Conditions().with_overrides(["goal_schedule=mvg:20"])
    assert period(c) == 20 and c.label() == "goal_schedule=mvg:20"
    for bad in ("mvg:0", "mvg:", "mvg:-3", "mvg:10000", "some", 20):
        with pytest.raises(ConditionError, match="goal_schedule"):
            Conditions(goal_schedule=bad)


def test_files_and_runs_made_before_the_section_10_conditions_load_under_their_defaults():
    g = load_genome("genomes/bottleneck-best.json")
    d = g.to_dict()
    for name in ("connection_cost", "goal_schedule"):
        d["conditions"].pop(name)
    assert genome_from_dict(json.loads(json.dumps(d))).conditions == g.conditions
    cfg = evolution.RunConfig("bottleneck", 3, 1).to_dict()
    for name in ("connection_cost", "goal_schedule"):
        cfg["conditions"].pop(name)
    assert evolution.RunConfig.from_dict(cfg) == evolution.RunConfig("bottleneck", 3, 1)


def test_the_rewarded_set_alternates_every_n_generations_starting_with_l():
    c = Conditions(goal_schedule="mvg:3")
    assert [rewarded_set(c, g) for g in range(9)] == list("LLLRRRLLL")
    assert rewarded_set(Conditions(), 5) == "all" and rewarded_goals(Conditions(), 5) is None
    assert np.array_equal(rewarded_goals(c, 4), goal_mask(c, "R"))


@pytest.mark.parametrize("depth", [3, 4])
def test_the_sets_are_the_goals_whose_sequence_starts_with_that_turn(depth):
    c = Conditions(depth=depth)
    maze = build_maze(c)
    for side in "LR":
        mask = goal_mask(c, side)
        assert mask.sum() == 2 ** (depth - 1)
        assert [g.number for g in maze.goals if g.sequence[0] == side] == list(
            np.nonzero(mask)[0] + 1)
    assert not (goal_mask(c, "L") & goal_mask(c, "R")).any()


def test_f_goal_counts_only_the_rewarded_goals_and_goals_reached_all():
    goals = np.zeros((1, 12, 2), np.int64)
    goals[0, 0] = (1, 1)  # goal 1 twice: 20 (L)
    goals[0, 1] = (6, 6)  # goal 6 twice: 20 (R)
    goals[0, 2] = (3, -1)  # goal 3 once: 10 (L)
    c = Conditions()
    assert goal_fitness(goals, 8)[0][0] == 50.0
    f, reached = goal_fitness(goals, 8, goal_mask(c, "L"))
    assert f[0] == 30.0 and reached[0] == 2
    f, reached = goal_fitness(goals, 8, goal_mask(c, "R"))
    assert f[0] == 20.0 and reached[0] == 2
    assert goals_reached_in(goals, 8, goal_mask(c, "L"))[0] == 1
    with pytest.raises(ValueError, match="shape"):
        goal_fitness(goals, 8, np.ones(16, bool))


def test_evaluation_with_a_rewarded_set():
    bits = random_population("full", 6, np.random.default_rng(7))
    c = Conditions(goal_schedule="mvg:5")
    base = evaluate_population("full", bits, c, run_seed=3, threads=1)
    half = evaluate_population("full", bits, c, run_seed=3, threads=1,
                               rewarded=goal_mask(c, "R"))
    assert np.array_equal(base.trial_goals, half.trial_goals)
    assert np.array_equal(base.goals_reached, half.goals_reached)
    assert np.array_equal(half.f_goal, goal_fitness(base.trial_goals, 8, goal_mask(c, "R"))[0])
    assert np.array_equal(half.fitness, half.f_oa + half.f_goal)


def test_evolution_rewards_the_scheduled_set_and_records_it(monkeypatch, tmp_path):
    real = evolution.evaluate_population
    calls = []

    def spy(*a, **kw):
        calls.append((kw.get("seed_tag"), kw.get("rewarded")))
        return real(*a, **kw)

    monkeypatch.setattr(evolution, "evaluate_population", spy)
    c = Conditions(goal_schedule="mvg:2")
    run = evolution.EvolutionRun(evolution.RunConfig("full", 5, 3, c, population=8),
                                 tmp_path / "r", threads=1)
    result = run.run()
    gens = [r for tag, r in calls if tag is None]
    assert [("L" if np.array_equal(r, goal_mask(c, "L")) else "R") for r in gens] == list("LLRRL")
    assert all(r is None for tag, r in calls if tag is not None)  # the re-evaluation: all goals
    assert [h["rewarded"] for h in run.history] == list("LLRRL")
    assert all(0 <= h["best_goals_rewarded"] <= h["best_goals"] for h in run.history)
    assert result["adaptation"] == adaptation_summary(run.history)
    assert [s["generation"] for s in result["adaptation"]["switches"]] == [2, 4]


def test_a_default_run_records_what_it_always_did(tmp_path):
    run = evolution.EvolutionRun(evolution.RunConfig("full", 1, 3, population=8),
                                 tmp_path / "r", threads=1)
    result = run.run()
    assert set(run.history[0]) == {"generation", "best_fitness", "mean_fitness", "best_f_oa",
                                   "best_f_goal", "best_goals", "max_goals", "motor_noise",
                                   "seconds", "steps"}
    assert "adaptation" not in result and "graph" not in result


def _history(sets_and_counts):
    return [{"generation": g, "rewarded": s, "best_goals_rewarded": k, "best_goals": 4}
            for g, (s, k) in enumerate(sets_and_counts)]


def test_adaptation_speed_on_a_constructed_history():
    h = _history([("L", 1), ("L", 2), ("L", 3),  # before the first switch: 3 goals of L
                  ("R", 0), ("R", 1), ("R", 3),  # R reaches 3 two generations after it
                  ("L", 3), ("L", 2), ("L", 4),  # target 3 (R's last): at once
                  ("R", 1), ("R", 2), ("R", 3),  # target 4: never in this period
                  ("L", 0)])  # target 3, and the run ends: watched 1 generation
    sw = adaptation(h)
    assert [(s.generation, s.before, s.after, s.target, s.generations, s.censored_after)
            for s in sw] == [(3, "L", "R", 3, 2, 3), (6, "R", "L", 3, 0, 3),
                             (9, "L", "R", 4, None, 3), (12, "R", "L", 3, None, 1)]
    summary = adaptation_summary(h)
    assert summary["speeds"] == [2, 0] and summary["censored"] == 2


def test_a_history_without_a_schedule_has_no_switches():
    h = [{"generation": g, "best_goals": 3} for g in range(5)]
    assert adaptation(h) == [] and adaptation_summary(h)["speeds"] == []
