"""The masked network, connection_cost and the graph measures (MODEL.md section 10).

Each new piece does what it says on hand-built cases, and the kinds that existed before keep
their genomes, initial populations and fitness exactly."""

import hashlib

import numba
import numpy as np
import pytest

from engine import evolution
from engine.conditions import ConditionError, Conditions
from engine.evaluate import evaluate_population
from engine.ga import initial_population, next_population
from engine.genome import (
    connection_counts,
    decode,
    decode_population,
    encode,
    genome_table,
    random_population,
)
from engine.genome_file import load_genome
from engine.graph import (
    genome_topology,
    graph_measures,
    modularity,
    network_separators,
    separators,
)
from engine.live import levels_unavailable
from engine.network import NetworkParams, topology
from engine.trial import Lesion, LesionError, clamp_arrays, lesion_masks, run_trial

N = 11
MOTORS, TNS, CANDIDATES = (0, 1), (9, 10), tuple(range(2, 9))


def _adj(edges, n=N):
    """(n, n) bool with a[i, j] for each (i, j): w_ij on (j -> i)."""
    a = np.zeros((n, n), dtype=bool)
    for i, j in edges:
        a[i, j] = True
    return a


def _both(pairs):
    return [e for i, j in pairs for e in ((i, j), (j, i))]


def _masked_params(enabled, weight=1.0, seed=0):
    """Masked parameters with the given connections on (weight ``weight``), the rest random."""
    base = decode("masked", random_population("masked", 1, np.random.default_rng(seed))[0])
    enabled = np.asarray(enabled, dtype=bool)
    return NetworkParams("masked", base.tau, base.theta, np.where(enabled, weight, 0.0),
                         base.ws, base.tn0, enabled)


# --- the genome --------------------------------------------------------------------------------

def test_masked_genome_table_has_an_enable_bit_per_connection_after_the_weights():
    t = genome_table("masked")
    assert [f.name for f in t.fields] == ["tau", "theta", "w", "enable", "ws", "tn0"]
    assert [f.count for f in t.fields] == [11, 11, 121, 121, 40, 24]
    assert [f.bits for f in t.fields] == [5, 5, 5, 1, 5, 5]
    assert t.field("enable").bit_offset == 5 * (11 + 11 + 121)
    assert t.field("ws").bit_offset == 5 * (11 + 11 + 121) + 121
    assert t.n_bits == 5 * (11 + 11 + 121 + 40 + 24) + 121 == 1156
    top = topology("masked")
    assert top.allowed == tuple((i, j) for i in range(11) for j in range(11))
    assert top.roles == topology("bottleneck").roles and top.masked and not top.has_levels


def test_enable_bits_switch_their_connection_and_only_it():
    t = genome_table("masked")
    allowed = topology("masked").allowed
    levels = np.zeros(t.n_params, np.int64)
    w = t.field("w")
    levels[w.offset:w.offset + w.count] = 31  # every weight gene +5
    bits = t.levels_to_bits(levels)
    off = decode("masked", bits)
    assert not off.enabled.any() and np.all(off.w == 0.0)
    e = t.field("enable")
    for q in (0, 1, 57, 120):
        b = bits.copy()
        b[e.bit_offset + q] = 1
        p = decode("masked", b)
        i, j = allowed[q]
        assert p.enabled[i, j] and p.enabled.sum() == 1
        assert p.w[i, j] == 5.0 and np.count_nonzero(p.w) == 1
        assert connection_counts("masked", b)[0] == 1
    every_third = bits.copy()
    every_third[e.bit_offset + np.arange(0, 121, 3)] = 1
    p = decode("masked", every_third)
    assert p.enabled.sum() == 41 == connection_counts("masked", every_third)[0]
    assert np.all(p.w[p.enabled] == 5.0) and np.all(p.w[~p.enabled] == 0.0)


def test_decode_population_matches_decode_for_masked():
    bits = random_population("masked", 4, np.random.default_rng(3))
    d = decode_population("masked", bits)
    for k in range(4):
        one = decode("masked", bits[k])
        assert np.array_equal(d["w"][k], one.w) and np.array_equal(d["enabled"][k], one.enabled)
    assert np.array_equal(connection_counts("masked", bits), d["enabled"].sum(axis=(1, 2)))


def test_encode_decode_round_trip_keeps_every_bit_but_the_silent_weight_genes():
    t = genome_table("masked")
    bits = random_population("masked", 1, np.random.default_rng(8))[0]
    p = decode("masked", bits)
    again = encode(p)
    q = decode("masked", again)
    for name in ("tau", "theta", "w", "ws", "tn0", "enabled"):
        assert np.array_equal(getattr(q, name), getattr(p, name)), name
    w, e = t.field("w"), t.field("enable")
    on = bits[e.bit_offset:e.bit_offset + e.count].astype(bool)
    silent = np.zeros(t.n_bits, bool)
    for k in np.nonzero(~on)[0]:
        silent[w.bit_offset + 5 * k:w.bit_offset + 5 * k + 5] = True
    assert np.array_equal(again[~silent], bits[~silent])
    assert 0 < silent.sum() < t.n_bits


def test_network_params_check_the_enable_mask():
    p = _masked_params(_adj([(0, 9)]))
    with pytest.raises(ValueError, match="off"):
        NetworkParams("masked", p.tau, p.theta, np.ones((N, N)), p.ws, p.tn0, p.enabled)
    b = decode("bottleneck", random_population("bottleneck", 1, np.random.default_rng(1))[0])
    with pytest.raises(ValueError, match="no enable bits"):
        NetworkParams("bottleneck", b.tau, b.theta, b.w, b.ws, b.tn0, b.w != 0)
    read = NetworkParams("masked", p.tau, p.theta, p.w, p.ws, p.tn0)  # enabled read as w != 0
    assert np.array_equal(read.enabled, p.w != 0)


def test_initial_enable_bits_are_one_with_probability_one_half_from_the_run_seed():
    pop = initial_population("masked", 4)
    e = genome_table("masked").field("enable")
    on = pop[:, e.bit_offset:e.bit_offset + e.count]
    # 80 x 121 fair bits: the mean is within 4 standard deviations (0.0057) of 1/2
    assert abs(on.mean() - 0.5) < 0.023
    assert np.array_equal(pop, initial_population("masked", 4))
    assert not np.array_equal(pop, initial_population("masked", 5))


# The initial populations of the kinds that existed before masked, as they were (integer
# streams of PCG64 from the run seed: the same on every machine).
_OLD_POPULATIONS = {"bottleneck": "d56dd476df5bdd90", "full": "17a73b04739f5356",
                    "full11": "1cbf16805e5086f2"}


@pytest.mark.parametrize("kind", sorted(_OLD_POPULATIONS))
def test_the_older_kinds_initial_populations_are_unchanged(kind):
    pop = initial_population(kind, 7, 8)
    assert hashlib.sha256(pop.tobytes()).hexdigest()[:16] == _OLD_POPULATIONS[kind]


# --- connection_cost ---------------------------------------------------------------------------

def test_connection_cost_subtracts_cost_times_enabled_connections():
    bits = random_population("masked", 6, np.random.default_rng(4))
    base = evaluate_population("masked", bits, Conditions(), run_seed=2, threads=1)
    cost = evaluate_population("masked", bits, Conditions(connection_cost=0.1), run_seed=2,
                               threads=1)
    counts = connection_counts("masked", bits)
    assert np.array_equal(base.connections, counts) and len(set(counts.tolist())) > 1
    assert np.array_equal(base.fitness, base.f_oa + base.f_goal)  # cost 0: F exactly
    assert np.array_equal(cost.f_oa, base.f_oa) and np.array_equal(cost.f_goal, base.f_goal)
    assert np.allclose(cost.fitness, base.fitness - 0.1 * counts, rtol=0, atol=1e-12)
    assert np.array_equal(cost.goals_reached, base.goals_reached)


def test_connection_cost_on_a_fixed_kind_is_a_constant_that_leaves_selection_alone():
    bits = random_population("bottleneck", 8, np.random.default_rng(5))
    base = evaluate_population("bottleneck", bits, Conditions(), run_seed=3, threads=1)
    cost = evaluate_population("bottleneck", bits, Conditions(connection_cost=0.25), run_seed=3,
                               threads=1)
    assert np.array_equal(base.connections, np.full(8, 81))
    assert np.allclose(cost.fitness, base.fitness - 0.25 * 81, rtol=0, atol=1e-12)
    assert np.array_equal(next_population(bits, base.fitness, 3, 0),
                          next_population(bits, cost.fitness, 3, 0))


@pytest.mark.parametrize("bad", [-0.1, 101, "x"])
def test_connection_cost_refuses_values_out_of_range(bad):
    with pytest.raises(ConditionError, match="connection_cost"):
        Conditions(connection_cost=bad)


# --- graph measures: modularity ----------------------------------------------------------------

def test_modularity_of_two_disjoint_triangles_is_one_half():
    q, groups = modularity(_adj(_both([(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)]), 6))
    assert q == pytest.approx(0.5)
    assert groups == ((0, 1, 2), (3, 4, 5))


def test_modularity_of_two_triangles_joined_by_one_edge():
    # m = 7; each triangle: 3 edges inside, degree sum 7: Q = 2 (3/7 - (7/14)^2) = 5/14
    edges = _both([(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5), (2, 3)])
    q, groups = modularity(_adj(edges, 6))
    assert q == pytest.approx(5 / 14)
    assert groups == ((0, 1, 2), (3, 4, 5))


def test_modularity_ignores_direction_and_self_connections_and_is_zero_without_structure():
    one_way = _adj([(1, 0), (2, 1), (2, 0), (4, 3), (5, 4), (5, 3)], 6)
    loops = one_way | np.eye(6, dtype=bool)
    assert modularity(one_way)[0] == pytest.approx(0.5) == modularity(loops)[0]
    assert modularity(np.zeros((N, N), bool)) == (0.0, (tuple(range(N)), ()))
    assert modularity(np.ones((N, N), bool))[0] == 0.0  # a complete graph: no split helps


def test_modularity_of_the_bottleneck_topology():
    # m = 21 + 15 - 1 = 35 edges; the split lower {0..4} / {5..10}: 10 and 15 edges inside,
    # degree sums 30 and 40: Q = 25/35 - (30^2 + 40^2)/70^2
    q, groups = modularity(topology("bottleneck").weight_mask)
    assert q == pytest.approx(25 / 35 - 2500 / 4900)
    assert groups == ((0, 1, 2, 3, 4), (5, 6, 7, 8, 9, 10))


# --- graph measures: separators ----------------------------------------------------------------

def test_the_bottleneck_topology_is_separated_by_its_bns_alone():
    sep = network_separators(topology("bottleneck"), topology("bottleneck").weight_mask)
    assert sep.size == 2 and sep.sets == ((5, 6),) and sep.is_bottleneck
    assert sep.candidates == CANDIDATES


def test_a_full_graph_has_no_separator_and_without_direct_links_needs_all_seven():
    full = np.ones((N, N), bool)
    sep = separators(full, TNS, MOTORS, CANDIDATES)
    assert sep.size is None and sep.first is None and not sep.is_bottleneck
    no_direct = full.copy()
    for t in TNS:
        for m in MOTORS:
            no_direct[t, m] = no_direct[m, t] = False
    sep = separators(no_direct, TNS, MOTORS, CANDIDATES)
    assert sep.size == 7 and sep.sets == (CANDIDATES,)


def test_apart_already_needs_no_separator():
    sep = separators(_adj(_both([(0, 2), (9, 7)])), TNS, MOTORS, CANDIDATES)
    assert sep.none_needed and sep.sets == ((),) and sep.size == 0


def test_every_minimum_separator_is_listed_in_combination_order():
    chain = _both([(0, 3), (3, 7), (7, 9), (7, 10), (1, 3)])
    sep = separators(_adj(chain), TNS, MOTORS, CANDIDATES)
    assert sep.size == 1 and sep.sets == ((3,), (7,)) and sep.first == (3,)
    ladder = _both([(m, b) for m in MOTORS for b in (2, 4)] + [(b, c) for b in (2, 4)
                                                               for c in (3, 8)]
                   + [(c, t) for c in (3, 8) for t in TNS])
    sep = separators(_adj(ladder), TNS, MOTORS, CANDIDATES)
    assert sep.size == 2 and sep.sets == ((2, 4), (3, 8)) and sep.first == (2, 4)


def test_the_directed_separator_counts_only_paths_that_follow_the_connections():
    # TN1 -> 4 <- motor L: joined when direction is ignored, no directed path either way
    a = _adj([(4, 9), (4, 0)])
    assert separators(a, TNS, MOTORS, CANDIDATES).sets == ((4,),)
    assert separators(a, TNS, MOTORS, CANDIDATES, directed=True).none_needed
    # TN1 -> 4 -> motor L: a directed path, cut by 4 either way
    b = _adj([(4, 9), (0, 4)])
    assert separators(b, TNS, MOTORS, CANDIDATES, directed=True).sets == ((4,),)


def test_graph_measures_of_a_genome():
    ladder = _both([(m, b) for m in MOTORS for b in (2, 4)] + [(b, c) for b in (2, 4)
                                                               for c in (3, 8)]
                   + [(c, t) for c in (3, 8) for t in TNS])
    p = _masked_params(_adj(ladder))
    g = graph_measures(p)
    assert g["connections"] == len(ladder) == int(p.enabled.sum())
    assert g["separator"]["sets"] == [[2, 4], [3, 8]] and g["two_neuron_separator"]
    assert g["modularity"] == pytest.approx(modularity(p.enabled)[0])
    assert g["separator_directed"]["size"] == 2


# --- levels on an emerged separator ------------------------------------------------------------

def test_a_masked_genome_with_the_bottleneck_mask_has_the_bottleneck_networks_levels():
    mask = topology("bottleneck").weight_mask
    p = _masked_params(mask)
    top = p.topology
    assert top.has_levels and top.bottlenecks == topology("bottleneck").bottlenecks
    assert top.roles == topology("bottleneck").roles
    for lesion in (Lesion(cut_lower=True), Lesion(cut_upper=True),
                   Lesion(cut_lower=True, cut_upper=True)):
        wm, sm = lesion_masks(top, lesion)
        ref, ref_s = lesion_masks(topology("bottleneck"), lesion)
        assert np.array_equal(wm, ref) and np.array_equal(sm, ref_s)
    assert np.array_equal(clamp_arrays(top, (1.0, -2.0))[0],
                          clamp_arrays(topology("bottleneck"), (1.0, -2.0))[0])
    assert levels_unavailable(top) is None


def test_cuts_on_an_emerged_separator_cut_its_two_sides_and_leave_the_rest():
    ladder = _both([(m, b) for m in MOTORS for b in (2, 4)] + [(b, c) for b in (2, 4)
                                                               for c in (3, 8)]
                   + [(c, t) for c in (3, 8) for t in TNS] + [(5, 6), (6, 2)])
    p = _masked_params(_adj(ladder))
    top = p.topology
    assert top.bottleneck == (2, 4) and top.neuron_label(2) == "BN1"
    (b,) = top.bottlenecks
    assert b.below == (0, 1) and b.above == (3, 8, 9, 10)
    assert top.roles[5] == "hidden" and top.roles[6] == "hidden" and top.roles[7] == "hidden"
    wm, _ = lesion_masks(top, Lesion(cut_lower=True))
    cut = np.argwhere(wm == 0)
    assert {tuple(c) for c in cut} == {(i, j) for i, j in _both([(x, y) for x in (2, 4)
                                                                 for y in (0, 1)])}
    wm, _ = lesion_masks(top, Lesion(cut_upper=True))
    assert {tuple(c) for c in np.argwhere(wm == 0)} == set(
        _both([(x, y) for x in (2, 4) for y in (3, 8, 9, 10)]))
    mask, val = clamp_arrays(top, (3.0, -4.0))
    assert np.nonzero(mask)[0].tolist() == [2, 4] and val[2] == 3.0 and val[4] == -4.0
    r = run_trial(p, lesion=Lesion(cut_upper=True), bn_clamp=(3.0, -4.0), session=1,
                  max_steps=50)
    assert r.steps >= 1


def test_a_masked_genome_without_a_two_neuron_separator_has_no_levels():
    p = _masked_params(np.ones((N, N), bool))
    assert not p.topology.has_levels and p.topology is topology("masked")
    assert "no levels" in levels_unavailable(p.topology)
    with pytest.raises(LesionError, match="no levels"):
        run_trial(p, lesion=Lesion(cut_lower=True), max_steps=5)
    with pytest.raises(LesionError):
        run_trial(p, bn_clamp=(1.0, 1.0), max_steps=5)
    one = _masked_params(_adj(_both([(0, 3), (3, 9)])))  # a one-neuron separator
    assert not one.topology.has_levels
    assert genome_topology(topology("masked"), one.enabled) is topology("masked")


# --- evaluation and evolution ------------------------------------------------------------------

@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_masked_evaluation_is_the_same_on_one_and_two_threads():
    bits = random_population("masked", 6, np.random.default_rng(6))
    cond = Conditions(connection_cost=0.1)
    a = evaluate_population("masked", bits, cond, run_seed=4, generation=2, threads=1)
    b = evaluate_population("masked", bits, cond, run_seed=4, generation=2, threads=2)
    for name in ("fitness", "f_oa", "f_goal", "trial_goals", "trial_steps", "connections"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.slow
def test_a_tiny_masked_evolution_records_connections_and_the_champions_graph(tmp_path):
    cfg = evolution.RunConfig("masked", 2, 3, Conditions(connection_cost=0.1), population=8)
    run = evolution.EvolutionRun(cfg, tmp_path / "r", threads=1)
    result = run.run()
    for h in run.history:
        g = load_genome(tmp_path / "r" / "best" / f"gen-{h['generation']:04d}.json", "masked")
        assert h["best_connections"] == int(connection_counts("masked", g.bits)[0])
        assert h["best_fitness"] == pytest.approx(h["best_f_oa"] + h["best_f_goal"]
                                                  - 0.1 * h["best_connections"])
    champion = load_genome(tmp_path / "r" / "champion.json", "masked")
    assert result["graph"] == graph_measures(champion.params)
    assert result["graph"]["connections"] == run.history[-1]["best_connections"]
