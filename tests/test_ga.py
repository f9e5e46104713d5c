"""GA operators (paper section 2.1, MODEL.md section 6)."""

import numpy as np

from engine import ga
from engine.genome import n_bits


def test_selection_keeps_top_20_stable():
    fit = np.array([3.0, 7.0, 7.0, 1.0] + [0.0] * 76)
    parents = ga.select_parents(fit)
    assert len(parents) == 20
    assert list(parents[:4]) == [1, 2, 0, 3]  # ties to the lower index, then by fitness
    assert list(parents[4:]) == list(range(4, 20))


def test_each_parent_four_children_one_unmutated_elite_copy():
    rng = np.random.default_rng(0)
    pop = rng.integers(0, 2, size=(80, n_bits("bottleneck")), dtype=np.uint8)
    fit = rng.random(80)
    nxt = ga.next_population(pop, fit, run_seed=5, generation=3)
    parents = ga.select_parents(fit)
    assert nxt.shape == pop.shape
    # row 0 is the best parent, unmutated
    assert np.array_equal(nxt[0], pop[parents[0]])
    for r, p in enumerate(parents):
        kids = nxt[4 * r:4 * r + 4]
        # each child is its parent with a few flips (2 % of 835 bits: about 17)
        dist = (kids != pop[p]).sum(axis=1)
        if r == 0:
            assert dist[0] == 0
            assert np.all(dist[1:] > 0)
        assert np.all(dist < 60)
        # the child is much closer to its own parent than to any other parent
        others = [q for q in parents if q != p]
        assert all((kids != pop[q]).sum(axis=1).min() > dist.max() for q in others[:5])


def test_mutation_rate_is_two_percent():
    pop = np.zeros((80, n_bits("bottleneck")), dtype=np.uint8)
    flips = []
    for gen in range(50):
        nxt = ga.next_population(pop, np.zeros(80), run_seed=1, generation=gen)
        flips.append(nxt[1:].mean())  # row 0 is the unmutated elite
    rate = float(np.mean(flips))
    n = 50 * 79 * n_bits("bottleneck")
    se = np.sqrt(0.02 * 0.98 / n)
    assert abs(rate - 0.02) < 5 * se, rate


def test_streams_are_deterministic_and_distinct():
    a = ga.next_population(np.zeros((80, 815), np.uint8), np.zeros(80), 1, 0)
    b = ga.next_population(np.zeros((80, 815), np.uint8), np.zeros(80), 1, 0)
    c = ga.next_population(np.zeros((80, 815), np.uint8), np.zeros(80), 1, 1)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.array_equal(ga.initial_population("full", 3), ga.initial_population("full", 3))
    assert not np.array_equal(ga.initial_population("full", 3), ga.initial_population("full", 4))
