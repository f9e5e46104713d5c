"""The readings of MODEL.md section 9 and the full11 network: each does what it says, and the
default reading is today's model bit for bit."""

import json

import numpy as np
import pytest

from engine import evolution
from engine import kernels as K
from engine.conditions import CONDITION_TABLE, ConditionError, Conditions, conditions_markdown
from engine.evaluate import evaluate_population
from engine.genome import decode, decode_population, encode, genome_table, random_population
from engine.genome_file import Genome, genome_from_dict, load_genome
from engine.maze import maze_arrays
from engine.network import topology
from engine.trial import (
    SENSORS,
    Lesion,
    LesionError,
    condition_vector,
    flag_vector,
    kernel_maze,
    run_trial,
)


def test_the_dataclass_defaults_are_the_tables():
    c = Conditions()
    for f in CONDITION_TABLE:
        if f.name != "segment_lengths_mm":
            assert getattr(c, f.name) == f.default, f.name
    md = conditions_markdown()
    for f in CONDITION_TABLE:
        assert f"`{f.name}`" in md


@pytest.mark.parametrize("name,bad", [("f_oa_norm", "steps"), ("weight_grid", 0),
                                      ("motor_noise_schedule", "never"), ("net_substeps", 0),
                                      ("net_substeps", 21), ("net_substeps", 1.5)])
def test_readings_refuse_values_outside_their_choices(name, bad):
    with pytest.raises(ConditionError, match=name):
        Conditions(**{name: bad})


def test_a_file_made_before_the_readings_existed_loads_under_the_defaults():
    g = load_genome("genomes/bottleneck-best.json")
    d = g.to_dict()
    for name in ("net_substeps", "f_oa_norm", "motor_noise_schedule", "weight_grid"):
        d["conditions"].pop(name)
    again = genome_from_dict(json.loads(json.dumps(d)))
    assert again.conditions == g.conditions


# --- net_substeps ----------------------------------------------------------------------------

def _euler(params, gamma, inputs, substeps):
    """Plain-numpy Euler steps with inputs held (the kernel's order of sums is not needed:
    compared to 1e-12)."""
    act = 1.0 / (1.0 + np.exp(-(gamma - params.theta)))
    for _ in range(substeps):
        drive = params.w @ act
        drive[:5] += params.ws @ inputs
        gamma = gamma + (-gamma + drive) / params.tau
        act = 1.0 / (1.0 + np.exp(-(gamma - params.theta)))
    return gamma


@pytest.mark.parametrize("substeps", [1, 3])
def test_net_substeps_runs_that_many_euler_steps_per_control_step(substeps):
    params = load_genome("genomes/bottleneck-best.json").params
    cond = Conditions(net_substeps=substeps)
    r = run_trial(params, cond, trace=True, session=1, max_steps=5)
    g0 = np.zeros(11)
    g0[[9, 10]] = params.tn0[0]
    first = _euler(params, g0, r.trace.inputs[0], substeps)
    assert np.allclose(r.trace.gamma[0], first, atol=1e-12)
    second = _euler(params, r.trace.gamma[0], r.trace.inputs[1], substeps)
    assert np.allclose(r.trace.gamma[1], second, atol=1e-12)
    if substeps > 1:  # and it is not the one-step model
        assert not np.allclose(r.trace.gamma[0], _euler(params, g0, r.trace.inputs[0], 1))


def test_net_substeps_kernel_matches_py_func():
    cond = Conditions(net_substeps=3)
    bits = random_population("bottleneck", 1, np.random.default_rng(5))
    d = decode_population("bottleneck", bits)
    n = 11
    args = (1.0 / d["tau"], d["theta"], d["w"], d["ws"], np.zeros(2, np.int64),
            np.zeros((2, n)), np.zeros(n, np.bool_), np.zeros((2, n)),
            np.array([3, 4], np.uint64), SENSORS, *kernel_maze(cond),
            maze_arrays(cond).home, condition_vector(cond), flag_vector(True, True), 120)

    def outputs():
        return (np.empty(2, np.int64), np.empty(2, np.int64), np.empty(2, np.int64),
                np.empty(2), np.empty(2, np.int64), np.zeros((2, K.MAX_EXITS, 3), np.int64))

    jit, py = outputs(), outputs()
    K.run_batch(*args, *jit, 1)
    K.run_batch.py_func(*args, *py, 1)
    for a, b in zip(jit, py):
        assert np.array_equal(a, b)


# --- f_oa_norm ---------------------------------------------------------------------------------

def test_f_oa_steps_run_divides_by_the_steps_the_trials_ran():
    bits = random_population("full", 6, np.random.default_rng(2))
    base = evaluate_population("full", bits, Conditions(), run_seed=1, threads=1)
    per = evaluate_population("full", bits, Conditions(f_oa_norm="steps_run"), run_seed=1,
                              threads=1)
    assert np.array_equal(base.trial_steps, per.trial_steps)  # same trials
    steps = base.trial_steps.reshape(6, -1).sum(axis=1)
    assert np.allclose(per.f_oa * steps, base.f_oa * 24 * 2000)
    assert np.all(per.f_oa >= base.f_oa) and np.all(per.f_oa <= 1.0)
    assert np.array_equal(per.f_goal, base.f_goal)


# --- motor_noise_schedule ----------------------------------------------------------------------

@pytest.mark.parametrize("schedule,noise_after", [("until_goals", False), ("always", True)])
def test_motor_noise_schedule(monkeypatch, tmp_path, schedule, noise_after):
    real = evolution.evaluate_population

    def scoring(*a, **kw):  # every best scores a goal twice: F_goal 20
        ev = real(*a, **kw)
        ev.f_goal[:] = 20.0
        ev.fitness[:] = ev.f_oa + 20.0
        return ev

    monkeypatch.setattr(evolution, "evaluate_population", scoring)
    cfg = evolution.RunConfig("full", 2, 3, Conditions(motor_noise_schedule=schedule),
                              population=8)
    run = evolution.EvolutionRun(cfg, tmp_path / "r", threads=1)
    run.step()
    assert run.motor_noise is noise_after
    run.step()
    assert run.history[1]["motor_noise"] is noise_after


# --- weight_grid ---------------------------------------------------------------------------------

def test_zero_weight_grid_holds_zero_for_weights_only():
    t = genome_table("bottleneck")
    levels = np.full(t.n_params, 16)
    from engine.genome import levels_to_bits
    bits = levels_to_bits(levels)
    zero = decode("bottleneck", bits, "zero")
    ends = decode("bottleneck", bits)
    top = topology("bottleneck")
    assert np.all(zero.w[top.weight_mask] == 0.0) and np.all(zero.ws == 0.0)
    assert np.all(ends.ws == pytest.approx(-5 + 10 * 16 / 31))
    assert np.array_equal(zero.tau, ends.tau) and np.array_equal(zero.tn0, ends.tn0)
    assert np.array_equal(zero.theta, ends.theta)
    assert t.field("w").values("zero")[-1] == pytest.approx(5 - 10 / 32)


def test_zero_weight_grid_round_trips_and_genomes_replay_on_their_grid():
    bits = random_population("full", 1, np.random.default_rng(9))[0]
    p = decode("full", bits, "zero")
    assert np.array_equal(encode(p, "zero"), bits)
    g = Genome("full", bits, Conditions(weight_grid="zero"))
    assert np.array_equal(g.params.ws, p.ws)
    again = genome_from_dict(g.to_dict())
    assert np.array_equal(again.params.w, p.w)
    assert not np.array_equal(Genome("full", bits).params.ws, p.ws)


def test_evaluation_decodes_on_the_conditions_grid():
    bits = random_population("full", 4, np.random.default_rng(11))
    a = evaluate_population("full", bits, Conditions(weight_grid="zero"), run_seed=2, threads=1)
    b = evaluate_population("full", bits, Conditions(), run_seed=2, threads=1)
    assert not np.array_equal(a.trial_steps, b.trial_steps)


# --- full11 ------------------------------------------------------------------------------------

def test_full11_is_the_eleven_neuron_fully_connected_network():
    top = topology("full11")
    assert top.n_neurons == 11 and len(top.allowed) == 121
    assert top.motor == (0, 1) and top.task == (9, 10) and not top.has_levels
    assert genome_table("full11").n_bits == (11 + 11 + 121 + 40 + 24) * 5
    bits = random_population("full11", 3, np.random.default_rng(1))
    ev = evaluate_population("full11", bits, run_seed=1, threads=1)
    assert ev.trial_steps.shape == (3, 12, 2) and np.all(ev.trial_steps >= 1)
    p = decode("full11", bits[0])
    with pytest.raises(LesionError, match="no levels"):
        run_trial(p, lesion=Lesion(cut_upper=True))
    with pytest.raises(LesionError):
        run_trial(p, bn_clamp=(1.0, 2.0))
