"""Genome encode / decode (MODEL.md section 4): property tests over the one genome table."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.genome import (
    LEVELS,
    bits_from_string,
    bits_to_levels,
    bits_to_string,
    decode,
    decode_population,
    encode,
    genome_table,
    levels_to_bits,
    n_bits,
)
from engine.network import topology

KINDS = ["bottleneck", "full"]


def bit_arrays(kind):
    n = n_bits(kind)
    return st.lists(st.integers(0, 1), min_size=n, max_size=n).map(
        lambda b: np.array(b, dtype=np.uint8))


def test_bit_counts():
    assert n_bits("bottleneck") == 835
    assert n_bits("full") == 815
    assert genome_table("bottleneck").n_params == 167
    assert genome_table("full").n_params == 163
    assert len(topology("bottleneck").allowed) == 81
    assert len(topology("full").allowed) == 81


def test_field_order_and_sizes():
    for kind, n in (("bottleneck", 11), ("full", 9)):
        t = genome_table(kind)
        assert [f.name for f in t.fields] == ["tau", "theta", "w", "ws", "tn0"]
        assert [f.count for f in t.fields] == [n, n, 81, 40, 24]
        assert [f.offset for f in t.fields] == [0, n, 2 * n, 2 * n + 81, 2 * n + 121]


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_decode_then_encode_gives_the_bits_back(kind, data):
    bits = data.draw(bit_arrays(kind))
    params = decode(kind, bits)
    assert np.array_equal(encode(params), bits)
    assert bits_from_string(bits_to_string(bits), kind).tolist() == bits.tolist()


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_levels_round_trip_and_values_on_the_grid(kind, data):
    t = genome_table(kind)
    levels = np.array(data.draw(st.lists(st.integers(0, LEVELS), min_size=t.n_params,
                                         max_size=t.n_params)))
    bits = levels_to_bits(levels)
    assert np.array_equal(bits_to_levels(bits), levels)
    p = decode(kind, bits)
    # value = lo + (hi - lo) * k / 31 field by field
    tau = genome_table(kind).field("tau")
    k_tau = levels[tau.offset:tau.offset + tau.count]
    assert np.allclose(p.tau, 1.0 + 69.0 * k_tau / 31.0, rtol=0, atol=1e-12)
    ws = t.field("ws")
    k_ws = levels[ws.offset:ws.offset + ws.count].reshape(5, 8)
    assert np.allclose(p.ws, -5.0 + 10.0 * k_ws / 31.0, rtol=0, atol=1e-12)
    tn0 = t.field("tn0")
    k_tn = levels[tn0.offset:tn0.offset + tn0.count].reshape(12, 2)
    assert np.allclose(p.tn0, -10.0 + 20.0 * k_tn / 31.0, rtol=0, atol=1e-12)
    assert np.all((p.tau >= 1.0) & (p.tau <= 70.0))
    assert np.all((p.theta >= -1.0) & (p.theta <= 1.0))


@pytest.mark.parametrize("kind", KINDS)
def test_all_ones_and_all_zeros(kind):
    top = topology(kind)
    ones = decode(kind, np.ones(n_bits(kind), np.uint8))
    zeros = decode(kind, np.zeros(n_bits(kind), np.uint8))
    mask = top.weight_mask
    assert np.all(ones.w[mask] == 5.0) and np.all(zeros.w[mask] == -5.0)
    # weights outside the allowed pairs are structurally zero, whatever the bits
    assert np.all(ones.w[~mask] == 0.0) and np.all(zeros.w[~mask] == 0.0)
    assert np.all(ones.tau == 70.0) and np.all(zeros.tau == 1.0)
    assert np.all(ones.theta == 1.0) and np.all(zeros.theta == -1.0)
    assert np.all(ones.ws == 5.0) and np.all(ones.tn0 == 10.0) and np.all(zeros.tn0 == -10.0)


def test_bottleneck_structure():
    mask = topology("bottleneck").weight_mask
    lower, upper, bn = range(0, 7), range(7, 11), (5, 6)
    assert mask.sum() == 81
    for i in range(11):
        for j in range(11):
            allowed = (i < 7 and j < 7) or (i >= 5 and j >= 5)
            assert mask[i, j] == allowed, (i, j)
    # no weight joins the lower level (0-4) and the upper level (7-10) directly
    assert not mask[np.ix_(range(0, 5), upper)].any()
    assert not mask[np.ix_(upper, range(0, 5))].any()
    assert mask[np.ix_(bn, lower)].all() and mask[np.ix_(bn, upper)].all()
    assert topology("full").weight_mask.all()


def test_weights_are_row_major_over_the_allowed_pairs():
    # setting the levels of the q-th w parameter sets w at the q-th allowed pair (i, j),
    # i (receiving) outer
    for kind in KINDS:
        t = genome_table(kind)
        allowed = topology(kind).allowed
        assert list(allowed) == sorted(allowed)
        f = t.field("w")
        for q in (0, 1, 40, 80):
            levels = np.zeros(t.n_params, np.int64)
            levels[f.offset + q] = LEVELS
            p = decode(kind, levels_to_bits(levels))
            i, j = allowed[q]
            assert p.w[i, j] == 5.0
            assert np.count_nonzero(p.w == 5.0) == 1


def test_most_significant_bit_first():
    t = genome_table("full")
    bits = np.zeros(t.n_bits, np.uint8)
    bits[0] = 1  # tau of neuron 0: level 16
    assert decode("full", bits).tau[0] == pytest.approx(1.0 + 69.0 * 16 / 31)
    bits[:5] = [0, 0, 0, 0, 1]  # level 1
    assert decode("full", bits).tau[0] == pytest.approx(1.0 + 69.0 / 31)


def test_decode_population_matches_decode():
    rng = np.random.default_rng(3)
    for kind in KINDS:
        bits = rng.integers(0, 2, (5, n_bits(kind)), dtype=np.uint8)
        d = decode_population(kind, bits)
        for p in range(5):
            one = decode(kind, bits[p])
            for name in ("tau", "theta", "w", "ws", "tn0"):
                assert np.array_equal(d[name][p], getattr(one, name))


def test_bad_bit_strings_are_refused():
    with pytest.raises(ValueError, match="835 bits"):
        bits_from_string("01" * 10, "bottleneck")
    with pytest.raises(ValueError, match="only 0 and 1"):
        bits_from_string("012" + "0" * 832, "bottleneck")
    with pytest.raises(ValueError, match="815 bits"):
        decode("full", np.zeros(835, np.uint8))
