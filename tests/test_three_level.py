"""The three-level network and its comparison networks (MODEL.md section 10): structure,
genome sizes, what each level cut cuts, and a tiny evolution of each on the 16-goal maze."""

import argparse

import numba
import numpy as np
import pytest

from engine import evolution
from engine.conditions import Conditions
from engine.evaluate import evaluate_population
from engine.experiment import run_experiment
from engine.genome import decode, genome_table, random_population
from engine.genome_file import load_genome
from engine.graph import network_separators
from engine.network import NETWORK_KINDS, topology
from engine.trial import Lesion, LesionError, clamp_arrays, lesion_masks, run_trial
from test_kernels import test_network_step_matches_py_func as _network_step_check

LOWER, MIDDLE, TOP = range(0, 7), range(5, 11), range(9, 15)
DEPTH4 = Conditions(depth=4)


def _pairs(a, b):
    """Both directions between the neuron sets a and b."""
    return {(i, j) for i in a for j in b} | {(j, i) for i in a for j in b}


def _cut(top, lesion):
    wm, sm = lesion_masks(top, lesion)
    assert np.all(sm == 1.0)  # a level cut never touches the sensor weights
    return {tuple(int(v) for v in c) for c in np.argwhere((wm == 0) & top.weight_mask)}


def test_three_level_is_three_fully_connected_blocks_sharing_two_bns_each():
    top = topology("three-level")
    assert top.n_neurons == 15 and len(top.allowed) == 49 + 36 + 36 - 4 - 4 == 113
    for i in range(15):
        for j in range(15):
            inside = any(i in b and j in b for b in (LOWER, MIDDLE, TOP))
            assert top.weight_mask[i, j] == inside, (i, j)
    assert top.motor == (0, 1) and top.task == (13, 14)
    assert top.bottleneck == (5, 6) and top.neurons("bottleneck2") == (9, 10)
    assert [top.neuron_label(i) for i in (5, 6, 9, 10, 7, 11)] == [
        "BN1", "BN2", "BN3", "BN4", "middle 1", "upper 1"]
    assert [b.neurons for b in top.bottlenecks] == [(5, 6), (9, 10)]
    assert top.bottlenecks[0].below == (0, 1, 2, 3, 4)
    assert top.bottlenecks[0].above == (7, 8, 9, 10)
    assert top.bottlenecks[1].below == (5, 6, 7, 8)
    assert top.bottlenecks[1].above == (11, 12, 13, 14)


def test_bottleneck15_is_the_two_level_network_of_as_many_neurons():
    top = topology("bottleneck15")
    assert top.n_neurons == 15 and len(top.allowed) == 49 + 100 - 4 == 145
    upper = range(5, 15)
    for i in range(15):
        for j in range(15):
            assert top.weight_mask[i, j] == ((i in LOWER and j in LOWER)
                                             or (i in upper and j in upper))
    assert top.motor == (0, 1) and top.task == (13, 14) and top.bottleneck == (5, 6)
    assert top.bottlenecks[0].above == tuple(range(7, 15))
    # three-level is bottleneck15 with its upper level split by BN3, BN4
    three = topology("three-level")
    assert np.all(top.weight_mask[three.weight_mask])


def test_genome_sizes_and_the_equal_genome_of_full11():
    sizes = {k: (genome_table(k).n_params, genome_table(k).n_bits) for k in NETWORK_KINDS}
    assert sizes == {"bottleneck": (167, 835), "full": (163, 815), "full11": (207, 1035),
                     "masked": (328, 1156), "three-level": (207, 1035),
                     "bottleneck15": (239, 1195)}
    # full11 is the fully connected network of the nearest weight count to three-level's 113
    # (10 x 10 = 100 and 11 x 11 = 121): 121
    assert min((abs(n * n - 113), n) for n in range(2, 20))[1] == 11


def test_separators_of_the_fixed_topologies():
    three = topology("three-level")
    sep = network_separators(three, three.weight_mask)
    assert sep.size == 2 and sep.sets == ((5, 6), (9, 10))
    b15 = topology("bottleneck15")
    assert network_separators(b15, b15.weight_mask).sets == ((5, 6),)
    assert network_separators(topology("full11"), topology("full11").weight_mask).size is None


def test_what_each_cut_of_three_level_cuts():
    top = topology("three-level")
    assert _cut(top, Lesion(cut_lower=True)) == _pairs((5, 6), range(0, 5))
    assert _cut(top, Lesion(cut_upper=True)) == _pairs((9, 10), range(11, 15))
    assert _cut(top, Lesion(cut_bottlenecks=((0, "above"),))) == _pairs((5, 6), range(7, 11))
    assert _cut(top, Lesion(cut_bottlenecks=((1, "below"),))) == _pairs((9, 10), range(5, 9))
    assert _cut(top, Lesion(cut_bottlenecks=((0, "below"),))) == _cut(top, Lesion(cut_lower=True))
    assert _cut(top, Lesion(cut_bottlenecks=((1, "above"),))) == _cut(top, Lesion(cut_upper=True))
    for bad in (((2, "below"),), ((0, "sideways"),), ((-1, "above"),)):
        with pytest.raises(LesionError, match="bottlenecks 0-1"):
            lesion_masks(top, Lesion(cut_bottlenecks=bad))
    mask, _ = clamp_arrays(top, (1.0, 2.0))
    assert np.nonzero(mask)[0].tolist() == [5, 6]


def test_the_two_level_cuts_are_as_before():
    # the definition the bottleneck network always had: BNs from the neurons 0-4 (lower) and
    # from 7-10 (upper), both directions
    bot = topology("bottleneck")
    assert _cut(bot, Lesion(cut_lower=True)) == _pairs((5, 6), range(0, 5))
    assert _cut(bot, Lesion(cut_upper=True)) == _pairs((5, 6), range(7, 11))
    assert _cut(bot, Lesion(cut_bottlenecks=((0, "above"),))) == _cut(bot, Lesion(cut_upper=True))
    b15 = topology("bottleneck15")
    assert _cut(b15, Lesion(cut_upper=True)) == _pairs((5, 6), range(7, 15))
    with pytest.raises(LesionError, match="no levels"):
        lesion_masks(topology("full11"), Lesion(cut_bottlenecks=((0, "below"),)))


def _motor_trace(params, tn0, lesion):
    r = run_trial(params, DEPTH4, tn0=tn0, lesion=lesion, trace=True, max_steps=150)
    return r.trace.gamma[:, :2]


@pytest.mark.parametrize("lesion", [Lesion(cut_lower=True), Lesion(cut_upper=True),
                                    Lesion(cut_bottlenecks=((0, "above"),)),
                                    Lesion(cut_bottlenecks=((1, "below"),))])
def test_any_cut_of_three_level_leaves_the_motors_deaf_to_the_tns(lesion):
    p = decode("three-level", random_population("three-level", 1, np.random.default_rng(2))[0])
    a, b = (-8.0, 7.0), (9.0, -9.0)
    assert not np.array_equal(_motor_trace(p, a, Lesion()), _motor_trace(p, b, Lesion()))
    assert np.array_equal(_motor_trace(p, a, lesion), _motor_trace(p, b, lesion))


def test_every_kind_evaluates_on_the_16_goal_maze():
    for kind in ("three-level", "bottleneck15"):
        bits = random_population(kind, 3, np.random.default_rng(1))
        ev = evaluate_population(kind, bits, DEPTH4, run_seed=1, threads=1)
        assert ev.trial_goals.shape == (3, 12, 2) and np.all(ev.trial_goals <= 16)
        assert np.all(ev.trial_steps >= 1)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["three-level", "bottleneck15"])
def test_a_tiny_evolution_on_the_16_goal_maze(tmp_path, kind):
    cfg = evolution.RunConfig(kind, 2, 4, DEPTH4, population=8)
    run = evolution.EvolutionRun(cfg, tmp_path / "r", threads=1)
    result = run.run()
    assert len(run.history) == 2 and result["generations"] == 2
    champion = load_genome(tmp_path / "r" / "champion.json", kind)
    assert champion.conditions.n_goals == 16 and champion.params.topology.kind == kind


def test_the_command_line_offers_every_kind(tmp_path):
    from app.commands import evolve

    parser = argparse.ArgumentParser()
    evolve.register(parser.add_subparsers())
    for kind in NETWORK_KINDS:
        assert parser.parse_args(["evolve", "--net", kind, "--out", "x"]).net == kind
    with pytest.raises(evolution.RunError, match="three-level.*bottleneck15"):
        run_experiment(tmp_path / "s", 1, 1, kinds=["no-such-kind"])


def test_the_cut_lower_comparison_runs_the_middle_and_top_levels_on_their_own():
    from engine.analysis import cut_lower_comparison

    p = decode("three-level", random_population("three-level", 1, np.random.default_rng(2))[0])
    c = cut_lower_comparison(p, DEPTH4, session=1, max_steps=120)
    assert c.neurons == (5, 6, 13, 14) and c.labels == ("BN1", "BN2", "TN1", "TN2")
    # the autonomous run of neurons 5-14 is the cut robot's own, step for step
    k = min(c.cut.steps, c.steps)
    assert k >= 1
    assert np.array_equal(c.cut_gamma[:k], c.cut.trace.gamma[:k, list(c.neurons)])


def test_the_network_step_kernel_on_fifteen_neurons():
    # 15 = three blocks of four rows and a last block of three: the kernel's four-row sums
    # against its own Python and a one-row-at-a-time sum in the definition's order
    _network_step_check(15)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_three_level_evaluation_is_the_same_on_one_and_two_threads():
    bits = random_population("three-level", 6, np.random.default_rng(6))
    a = evaluate_population("three-level", bits, DEPTH4, run_seed=4, generation=2, threads=1)
    b = evaluate_population("three-level", bits, DEPTH4, run_seed=4, generation=2, threads=2)
    for name in ("fitness", "f_oa", "f_goal", "trial_goals", "trial_steps"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_the_bn_clamp_holds_either_pair_and_defaults_to_bn1_bn2():
    top = topology("three-level")
    default = clamp_arrays(top, (1.0, 2.0))
    for a, b in zip(default, clamp_arrays(top, (1.0, 2.0), 0)):
        assert np.array_equal(a, b)
    mask, val = clamp_arrays(top, (1.0, 2.0), 1)
    assert np.nonzero(mask)[0].tolist() == [9, 10] and val[9] == 1.0 and val[10] == 2.0
    assert not clamp_arrays(top, None, 1)[0].any()
    for bad in (2, -1, True):
        with pytest.raises(LesionError, match="bottlenecks 0-1"):
            clamp_arrays(top, (1.0, 2.0), bad)
    with pytest.raises(LesionError, match="one bottleneck"):
        clamp_arrays(topology("bottleneck"), (1.0, 2.0), 1)
    p = decode("three-level", random_population("three-level", 1, np.random.default_rng(2))[0])
    r = run_trial(p, DEPTH4, session=1, bn_clamp=(3.0, -4.0), clamp_bottleneck=1, trace=True,
                  max_steps=40)
    np.testing.assert_array_equal(r.trace.gamma[:, [9, 10]], np.tile([3.0, -4.0], (40, 1)))
    assert not np.allclose(r.trace.gamma[:, [5, 6]], [3.0, -4.0])


def test_a_lesion_has_one_form_per_network():
    two = Lesion(cut_bottlenecks=((0, "below"), (1, "above"), (1, "below"), (1, "below")))
    assert two.canonical(2) == Lesion(cut_lower=True, cut_upper=True,
                                      cut_bottlenecks=((1, "below"),))
    assert Lesion(cut_bottlenecks=((0, "above"),)).canonical(1) == Lesion(cut_upper=True)
    assert Lesion(cut_bottlenecks=((1, "above"), (0, "above"))).canonical(2) == Lesion(
        cut_upper=True, cut_bottlenecks=((0, "above"),))
    assert Lesion(cut_lower=True).canonical(0) == Lesion(cut_lower=True)  # no levels: as is
    top = topology("three-level")
    for lesion in (two, Lesion(cut_bottlenecks=((0, "above"),))):
        for a, b in zip(lesion_masks(top, lesion), lesion_masks(top, lesion.canonical(2))):
            assert np.array_equal(a, b)
    assert top.bottleneck_label(0) == "BN1-BN2" and top.bottleneck_label(1) == "BN3-BN4"
