"""The signed-rank test's written-out rule (engine.rank_tests), checked against p values
computed here from first principles, and the side it gives a claim."""

import itertools
import math

import numpy as np
import pytest

from engine import claim_checks as C
from engine.rank_tests import signed_rank_p, signed_rank_side


def _ranks(v):
    """Mean ranks (1-based) of v, ties sharing their mean."""
    order = np.argsort(v, kind="stable")
    ranks = np.empty(v.size)
    i = 0
    while i < v.size:
        j = i
        while j + 1 < v.size and v[order[j + 1]] == v[order[i]]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def _flips_p(d):
    """Two-sided p over all 2^n sign flips of the non-zero differences' ranks."""
    d = d[d != 0]
    r = _ranks(np.abs(d))
    observed = r[d > 0].sum()
    centre = r.sum() / 2
    dev = [abs(sum(ri for ri, s in zip(r, signs) if s) - centre)
           for signs in itertools.product((0, 1), repeat=d.size)]
    return np.mean(np.array(dev) >= abs(observed - centre) - 1e-9)


def _normal_p(d):
    """Two-sided normal approximation with the tie correction, no continuity correction."""
    d = d[d != 0]
    n = d.size
    r = _ranks(np.abs(d))
    _, counts = np.unique(np.abs(d), return_counts=True)
    var = (n * (n + 1) * (2 * n + 1) - np.sum(counts ** 3 - counts) / 2) / 24
    z = (r[d > 0].sum() - n * (n + 1) / 4) / math.sqrt(var)
    return math.erfc(abs(z) / math.sqrt(2))


def test_no_zero_no_tie_is_exact():
    d = np.array([1.5, -0.5, 2.5, 3.5, 4.5, -5.5, 6.5, 7.5])
    assert signed_rank_p(d) == pytest.approx(_flips_p(d), abs=1e-12)


def test_ties_or_zeros_in_a_small_sample_flip_every_sign():
    for d in (np.array([1.0, 1.0, 2.0, -3.0, 4.0, 4.0, 5.0, 6.0, -1.0]),
              np.array([0.0, 2.0, 3.0, -1.0, 4.0, 5.0, 6.0, 7.0, 8.0, 0.0, 9.0, 10.0, 11.0])):
        assert signed_rank_p(d) == pytest.approx(_flips_p(d), abs=1e-12)


def test_ties_in_a_larger_sample_take_the_normal_approximation():
    d = np.array([-40.0] * 8 + [0.0] * 12 + [3.0, -2.0, 5.0, 5.0, 1.0, -7.0])
    assert signed_rank_p(d) == pytest.approx(_normal_p(d), rel=1e-9)


def test_the_side_is_the_larger_rank_sum():
    assert signed_rank_side([-40.0] * 8 + [0.0] * 12) == -1
    assert signed_rank_side([1.0, -2.0, 3.0]) == 1  # ranks 1 + 3 against 2
    assert signed_rank_side([1.0, -1.0, 0.0]) == 0
    assert signed_rank_side([0.0, 0.0]) == 0


def test_learning_faster_is_not_hidden_by_pairs_that_never_reach_k():
    """8 pairs where a reaches k goals in 10 generations and b in 50, 12 where neither ever
    does (both 201): the median difference is 0, the test significant, a faster."""
    a = {k: [10] * 8 + [201] * 12 for k in ("3", "4", "5", "6")}
    b = {k: [50] * 8 + [201] * 12 for k in ("3", "4", "5", "6")}
    out = C.learning_faster(a, b)
    assert all(row["median_difference"] == 0 and row["p_holm"] < 0.05
               for row in out["per_k"].values())
    assert out["holds"] is True
    assert C.learning_faster(b, a)["holds"] is False
