"""Every claim check of MODEL.md section 9 on constructed cases: one where it must hold, one
where it must fail (and ties, which count for neither side)."""

import numpy as np
import pytest

from engine import claim_checks as C

# --- time constants ------------------------------------------------------------------------------

def test_tau_against_the_unselected_gene():
    fast = [1.0, 1.0, 3.2, 1.0, 5.5, 1.0, 3.2, 1.0, 1.0, 7.7] * 2
    slow = [70.0, 65.5, 61.1, 70.0, 56.6, 67.8] * 3
    unselected = C.UNSELECTED_TAU[np.random.default_rng(0).integers(0, 32, 40)]
    assert C.tau_against_unselected(fast, "fast")["holds"] is True
    assert C.tau_against_unselected(fast, "slow")["holds"] is False  # wrong side
    assert C.tau_against_unselected(slow, "slow")["holds"] is True
    r = C.tau_against_unselected(unselected, "slow")
    assert r["holds"] is False and r["p"] > 0.05  # chance alone: no selection either way
    assert C.tau_against_unselected(unselected, "fast")["holds"] is False
    assert C.tau_against_unselected([1.0, 2.0], "fast")["holds"] is None
    # a median exactly at the unselected median is on neither side, however small p is
    at = [35.5] * 30
    assert C.tau_against_unselected(at, "fast")["holds"] is False
    assert C.tau_against_unselected(at, "slow")["holds"] is False
    assert C.UNSELECTED_TAU_MEDIAN == pytest.approx(35.5)


def test_tau_is_judged_one_value_per_genome_against_the_mean_of_unselected_genes():
    rng = np.random.default_rng(2)
    ref = C.unselected_mean_reference(2)
    assert ref.size >= 1600 and np.median(ref) == pytest.approx(35.5)
    assert C.unselected_mean_reference(1).size == 32 * 50
    fast = C.UNSELECTED_TAU[rng.integers(0, 6, size=(20, 2))]  # levels 0-5: tau <= 12.1
    r = C.tau_against_unselected(fast, "fast")
    assert r["holds"] is True and r["n"] == 20 and r["neurons_per_genome"] == 2
    unselected = C.UNSELECTED_TAU[rng.integers(0, 32, size=(20, 2))]
    assert C.tau_against_unselected(unselected, "fast")["holds"] is False
    assert C.tau_against_unselected(unselected, "slow")["holds"] is False
    # one slow neuron and one fast neuron per genome: the role is not selected either way,
    # though each half alone would be
    mixed = np.c_[C.UNSELECTED_TAU[rng.integers(0, 4, 20)], C.UNSELECTED_TAU[
        rng.integers(28, 32, 20)]]
    assert C.tau_against_unselected(mixed[:, 0], "fast")["holds"] is True
    assert C.tau_against_unselected(mixed, "fast")["holds"] is False
    # the same 40 values counted as 40 genomes look far more certain than as 20 genomes
    pseudo = C.tau_against_unselected(fast.ravel(), "fast")["p"]
    assert pseudo < C.tau_against_unselected(fast, "fast")["p"]
    assert C.tau_against_unselected(fast[:2], "fast")["holds"] is None


def test_tau_order_is_strict():
    assert C.tau_order({"motor": 1, "BN": 41, "TN": 52})["holds"] is True
    assert C.tau_order({"motor": 16.6, "BN": 41, "TN": 33})["holds"] is False
    assert C.tau_order({"motor": 1, "BN": 41, "TN": 41})["holds"] is False  # a tie


def test_motor_fast_and_tn_slower_per_genome():
    assert C.motor_fast([1.0, 3.2], [41.0, 52.0, 6.4])["holds"] is True  # 3.2 * 2 <= 6.4
    assert C.motor_fast([1.0, 14.4], [21.0, 50.0])["holds"] is False
    assert C.motor_fast([], [1.0])["holds"] is None
    assert C.genome_tn_slower([52.0, 41.0], [1.0, 3.2])["holds"] is True
    assert C.genome_tn_slower([14.4, 29.9], [63.3, 14.4])["holds"] is False
    assert C.genome_tn_slower([10.0], [10.0])["holds"] is False  # equal: does not hold


def test_tn_map_goals():
    assert C.tn_map_goals([1, 2, 5, 7], [5, 7, 7])["holds"] is True
    r = C.tn_map_goals([1, 2, 5], [5, 7])
    assert r["holds"] is False and r["missing"] == [7] and r["extra"] == [1, 2]
    assert C.tn_map_goals([1, 2], [])["holds"] is None


def test_motor_memoryless_is_the_median_near_one_not_the_order():
    assert C.motor_memoryless([1.0, 1.0, 3.2258, 12.0])["holds"] is True
    assert C.motor_memoryless([16.6, 12.1, 1.0])["holds"] is False  # fast-ish, not memoryless
    assert C.MEMORYLESS_TAU == pytest.approx(1 + 69 / 31)


def test_tn_largest_against_chance_with_ties_for_neither():
    task = (9, 10)
    rng = np.random.default_rng(1)
    base = rng.uniform(1, 30, size=(12, 11))
    tn_top = base.copy()
    tn_top[:, 9] = 60.0
    assert C.tn_largest(tn_top, task)["holds"] is True
    motor_top = base.copy()
    motor_top[:, 0] = 60.0
    r = C.tn_largest(motor_top, task)
    assert r["holds"] is False and r["count"] == 0
    tied = base.copy()
    tied[:, 0] = 60.0
    tied[:, 9] = 60.0  # a TN ties a motor neuron for the largest: counts for neither
    r = C.tn_largest(tied, task)
    assert r["count"] == 0 and r["ties"] == 12 and r["holds"] is False
    assert C.tn_largest(tn_top[:2], task)["holds"] is None


def test_tn_slower_than_motor_paired():
    tn = [50.0, 60.0, 45.0, 52.0]
    motor = [10.0, 12.0, 16.0, 8.0]
    assert C.tn_slower_than_motor(tn, motor)["holds"] is True
    assert C.tn_slower_than_motor(motor, tn)["holds"] is False
    assert C.tn_slower_than_motor([50.0, 10.0, 30.0, 20.0], [40.0, 20.0, 25.0, 25.0])[
        "holds"] is False


# --- BN clamp map -----------------------------------------------------------------------------

L, R, X, N = 1, 2, 3, 0


def _three_regions(n=21):
    m = np.full((n, n), N)
    m[:, : n // 2 - 1] = L
    m[:, n // 2 + 2:] = R
    m[: n // 4, n // 2 - 1: n // 2 + 2] = X
    return m


def test_bn_regions_hold_for_three_blobs_and_fail_when_scattered():
    m = _three_regions()
    assert C.bn_map_regions(m, L, R, X)["holds"] is True
    scattered = np.random.default_rng(3).permutation(m.ravel()).reshape(m.shape)
    r = C.bn_map_regions(scattered, L, R, X)
    assert r["holds"] is False and r["L"]["regions"] > 1
    no_collision = m.copy()
    no_collision[no_collision == X] = N
    assert C.bn_map_regions(no_collision, L, R, X)["holds"] is False
    tiny_right = m.copy()
    tiny_right[tiny_right == R] = N
    tiny_right[0, -1] = R  # one R cell: one region, but < 5 % of the map
    assert C.bn_map_regions(tiny_right, L, R, X)["holds"] is False


def test_lower_level_alone():
    safe = np.zeros(441, dtype=bool)
    safe[:88] = True  # 20 % of the clamped whole trials collide: still holds
    assert C.lower_level_alone(safe, [0] * 10 + [-1] * 2)["holds"] is True
    assert C.lower_level_alone(safe, [0] * 9 + [-1] * 3)["holds"] is False
    crashy = np.zeros(441, dtype=bool)
    crashy[:89] = True
    r = C.lower_level_alone(crashy, [3] * 12)
    assert r["holds"] is False and r["clamp_collision_share"] > 0.2
    assert C.lower_level_alone([], [0] * 12)["holds"] is None


def test_bn_avoid_collision_judges_only_the_steps_inside_the_window():
    # 1 % of the inside steps in collision cells, the map 30 % collision: holds
    assert C.bn_avoid_collision(10, 1000, 1200, 0.3, [])["holds"] is True
    # a session collided: fails however few steps are in the region
    assert C.bn_avoid_collision(0, 1000, 1000, 0.3, [4])["holds"] is False
    # 4 % of the steps against a map with 6 % collision cells: under 5 %, but no better
    # than half of chance
    assert C.bn_avoid_collision(40, 1000, 1000, 0.06, [])["holds"] is False
    # 10 % in the region: fails
    assert C.bn_avoid_collision(100, 1000, 1000, 0.5, [])["holds"] is False
    # most steps outside the window: the map cannot say (it held vacuously before)
    r = C.bn_avoid_collision(0, 80, 10000, 0.3, [])
    assert r["holds"] is None and "outside" in r["reason"]
    # a map without a collision region: nothing to stay out of
    assert C.bn_avoid_collision(0, 1000, 1000, 0.0, [])["holds"] is None


def test_bn_turn_correlation():
    rng = np.random.default_rng(4)
    sides = np.array([0, 1] * 15)
    bn1 = sides * 0.6 + rng.normal(0, 0.1, sides.size)
    bn2 = rng.uniform(0, 1, sides.size)
    levels = np.repeat([1, 2, 3], 10)
    r = C.bn_turn_correlation(np.c_[bn1, bn2], sides, levels)
    assert r["holds"] is True and r["pooled"][0]["r"] > 0.9
    assert set(r["per_level"]) == {"1", "2", "3"}
    noise = C.bn_turn_correlation(np.c_[bn2, rng.uniform(0, 1, sides.size)], sides)
    assert noise["holds"] is False
    assert C.bn_turn_correlation(np.c_[bn1, bn2][:4], [0, 0, 0, 0])["holds"] is None
    # two BNs tried: each p counts twice. A BN with r = 0.51 over 26 turns (p about 0.008)
    # would hold uncorrected; corrected it does not
    sides26 = np.array([0, 1] * 13, dtype=float)
    sc = sides26 - sides26.mean()
    e = rng.normal(0, 1, 26)
    e -= e.mean()
    e -= sc * (e @ sc) / (sc @ sc)
    bn = 0.51 * sc / np.linalg.norm(sc) + np.sqrt(1 - 0.51 ** 2) * e / np.linalg.norm(e)
    r = C.bn_turn_correlation(np.c_[bn, rng.uniform(0, 1, 26)], sides26)
    q = r["pooled"][0]
    assert q["r"] == pytest.approx(0.51) and 0.005 < q["p"] < 0.01
    assert q["p_bonferroni"] == pytest.approx(min(1.0, 2 * q["p"]))
    assert r["holds"] is False


# --- TN map ordering -----------------------------------------------------------------------------

SEQ = {1: "LLL", 2: "LLR", 3: "LRL", 4: "LRR", 5: "RLL", 6: "RLR", 7: "RRL", 8: "RRR"}


def test_tn_map_ordering_holds_for_an_ordered_map_and_fails_for_a_permuted_one():
    # 8 goal stripes in tree order: first-turn halves, then second-turn quarters
    ordered = np.repeat(np.arange(1, 9), 3)[None, :].repeat(12, axis=0)
    r = C.tn_map_ordering(ordered, SEQ, n_null=199)
    assert r["first_turn"]["holds"] is True and r["first_turn"]["regions"] == 2
    # within a first-turn class 4 goals pair up in only 3 ways: not testable at 95 %
    assert r["second_turn"]["holds"] is None and r["second_turn"]["regions"] == 4
    assert r["second_turn"]["best_reachable"] == pytest.approx(1 - 1 / 9)
    # both turns at once, against every permutation of the 8 goals: 315 distinct layouts
    assert r["hierarchy"]["holds"] is True
    assert r["hierarchy"]["best_reachable"] == pytest.approx(1 - 1 / 315)
    # the same stripes with the goals in an order that interleaves first turns
    interleaved = {1: 1, 2: 5, 3: 2, 4: 6, 5: 3, 6: 7, 7: 4, 8: 8}
    mixed = np.vectorize(interleaved.get)(ordered)
    r = C.tn_map_ordering(mixed, SEQ, n_null=199)
    assert r["first_turn"]["holds"] is False and r["first_turn"]["regions"] == 8
    assert r["hierarchy"]["holds"] is False
    # first turns ordered but the second turns interleaved within each half
    half = {1: 1, 2: 3, 3: 2, 4: 4, 5: 5, 6: 7, 7: 6, 8: 8}
    r = C.tn_map_ordering(np.vectorize(half.get)(ordered), SEQ, n_null=199)
    assert r["first_turn"]["holds"] is True and r["second_turn"]["regions"] == 8
    one_class = np.where(ordered <= 4, ordered, 0)  # only L-first goals: nothing to order
    assert C.tn_map_ordering(one_class, SEQ, n_null=50)["first_turn"]["holds"] is None


SEQ16 = {i + 1: "".join("LR"[(i >> (3 - b)) & 1] for b in range(4)) for i in range(16)}


def test_second_turn_order_is_testable_with_16_goals():
    """On the 16-goal maze a first-turn class holds 8 goals, 4 of each second turn: 35
    distinct layouts each, 35 x 35 over the two classes, so the within-class null can reach 95 %
    (it cannot with 8 goals)."""
    assert SEQ16[1] == "LLLL" and SEQ16[16] == "RRRR" and SEQ16[6] == "LRLR"
    ordered = np.repeat(np.arange(1, 17), 2)[None, :].repeat(10, axis=0)  # tree order
    r = C.tn_map_ordering(ordered, SEQ16, n_null=199)
    assert r["second_turn"]["best_reachable"] == pytest.approx(1 - 1 / 35 ** 2)
    assert r["second_turn"]["holds"] is True and r["second_turn"]["regions"] == 4
    # first turns still in halves, second turns alternating within each half
    swap = {}
    for first in "LR":
        goals = [g for g, q in SEQ16.items() if q[0] == first]
        by_second = {t: [g for g in goals if SEQ16[g][1] == t] for t in "LR"}
        order = [x for pair in zip(by_second["L"], by_second["R"]) for x in pair]
        swap.update(dict(zip(goals, order)))
    mixed = np.vectorize(swap.get)(ordered)
    r = C.tn_map_ordering(mixed, SEQ16, n_null=199)
    assert r["first_turn"]["holds"] is True
    assert r["second_turn"]["holds"] is False and r["second_turn"]["regions"] == 16


def test_tn_map_ordering_p_counts_the_real_map():
    ordered = np.repeat(np.arange(1, 9), 3)[None, :].repeat(12, axis=0)
    r = C.tn_map_ordering(ordered, SEQ, n_null=199)["first_turn"]
    assert r["p"] >= 1 / 200 and r["holds"] is True
    # 19 null maps: p is at least 1/20 = 0.05, never below it, so nothing can hold
    r = C.tn_map_ordering(ordered, SEQ, n_null=19)["first_turn"]
    assert r["p"] >= 1 / 20 and r["holds"] is False


def test_tn_map_ordering_is_deterministic():
    m = np.random.default_rng(5).integers(0, 9, size=(10, 10))
    assert C.tn_map_ordering(m, SEQ, n_null=99) == C.tn_map_ordering(m, SEQ, n_null=99)


# --- cut lower, studies ---------------------------------------------------------------------------

def test_cut_lower_similarity_most_sessions():
    assert C.cut_lower_similarity([0.95, 0.97, 0.5], [0.05, 0.02, 0.3])["holds"] is True
    assert C.cut_lower_similarity([0.95, 0.5], [0.05, 0.3])["holds"] is False  # half: not most
    assert C.cut_lower_similarity([], [])["holds"] is None


def test_bottleneck_beats_full():
    from engine.study_stats import paired_difference

    assert C.bottleneck_beats_full(paired_difference([5, 6, 5, 7, 6], [2, 3, 2, 1, 3]))[
        "holds"] is True
    assert C.bottleneck_beats_full(paired_difference([3.6, 3.0, 4.1, 3.2], [4.0, 4.5, 4.2,
                                                                             3.9]))[
        "holds"] is False
    assert C.bottleneck_beats_full(paired_difference([4, 5, 4], [4, 5, 4]))["holds"] is False


def test_learning_faster():
    fast = {"3": [10, 12, 9, 11, 8, 10, 9, 12], "4": [20, 25, 22, 21, 19, 23, 20, 24]}
    slow = {"3": [40, 45, 39, 41, 38, 44, 42, 47], "4": [80, 85, 82, 81, 79, 90, 88, 84]}
    assert C.learning_faster(fast, slow)["holds"] is True
    assert C.learning_faster(slow, fast)["holds"] is False
    same = {"3": [10, 12, 9, 11, 8, 10, 9, 12]}
    assert C.learning_faster(same, same)["holds"] is None


def test_interference():
    hi = [0.95, 0.9, 0.97, 0.92, 0.96, 0.94]
    lo = [0.6, 0.7, 0.5, 0.65, 0.55, 0.72]
    assert C.interference(hi, lo)["holds"] is True
    assert C.interference(lo, hi)["holds"] is False


def test_region_count_equals_scipy_labelling():
    from scipy import ndimage

    rng = np.random.default_rng(0)
    for _ in range(200):
        m = rng.integers(-1, 3, size=(rng.integers(1, 15), rng.integers(1, 15)))
        ref = sum(ndimage.label(m == c)[1] for c in np.unique(m[m >= 0]))
        assert C.count_class_regions(m) == ref
