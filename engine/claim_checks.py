"""The claim checks of MODEL.md section 9: pure functions of measured arrays, each with its null.

Every function here takes what an analysis measured (a label grid, time constants, turn
activities, per-run figures) and returns a plain dict with ``holds`` (True / False, or None
where the input cannot test the claim) and the figures it was judged on. Nothing here runs a
trial: ``engine.claims`` measures and calls these, and the tests call them on constructed
cases where each must hold and where each must fail.

Ties in any ranking count for neither side: a tie never makes a claim hold.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .constants import TAU_RANGE

#: The unselected gene: a time constant uniform over the 32 levels of its 5-bit grid.
UNSELECTED_TAU = TAU_RANGE[0] + (TAU_RANGE[1] - TAU_RANGE[0]) * np.arange(32) / 31
UNSELECTED_TAU_MEDIAN = float(np.median(UNSELECTED_TAU))  # 35.5
#: "Memoryless" motor neurons: median tau at most the grid's second level (k <= 1).
MEMORYLESS_TAU = float(UNSELECTED_TAU[1])  # 3.23
#: Copies of the 32 levels in the reference sample of the Mann-Whitney test: the test then
#: compares the sample with the unselected distribution itself, not with one small draw.
_REFERENCE_COPIES = 50


def _label_regions(mask: np.ndarray) -> tuple[np.ndarray, int]:
    from scipy import ndimage

    return ndimage.label(mask)  # 4-connected by default


# --- time constants (S) ------------------------------------------------------------------------

def unselected_mean_reference(m: int) -> np.ndarray:
    """The distribution of the mean of ``m`` unselected genes: the mean of every combination
    of m of the 32 levels (32^m values), tiled to at least 1,600 values (for m = 1 the 32
    levels 50 times), so that the Mann-Whitney test compares a sample with the distribution
    itself, not with one small draw."""
    if m < 1:
        raise ValueError("a role has at least one neuron")
    grids = np.meshgrid(*([UNSELECTED_TAU] * m), indexing="ij")
    means = np.mean([g.ravel() for g in grids], axis=0)
    return np.tile(means, -(-_REFERENCE_COPIES * 32 // means.size))


def tau_against_unselected(values, side: str, alpha: float = 0.05) -> dict:
    """Are these evolved tau values selected ``side`` ("fast" or "slow") of the unselected
    gene? ``values`` is genomes x the role's neurons (a 1-D array: one neuron per genome).
    One value per genome, the mean over the role's neurons, so that two neurons of one genome
    do not count as two independent draws; the test is two-sided Mann-Whitney of those means
    against the mean of as many unselected genes (``unselected_mean_reference``). Holds when
    p < alpha and the median of the means lies on that side of 35.5 (exactly 35.5: neither).
    """
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    v = v.reshape(-1, 1) if v.ndim == 1 else v.reshape(v.shape[0], -1)
    per_genome = v.mean(axis=1) if v.size else np.zeros(0)
    m = int(v.shape[1]) if v.ndim == 2 and v.size else 1
    out = {"n": int(per_genome.size), "neurons_per_genome": m,
           "median": float(np.median(per_genome)) if per_genome.size else math.nan,
           "median_of_values": float(np.median(v)) if v.size else math.nan,
           "unselected_median": UNSELECTED_TAU_MEDIAN}
    if per_genome.size < 3:
        return {"holds": None, "p": None, "reason": "needs at least 3 genomes", **out}
    p = float(stats.mannwhitneyu(per_genome, unselected_mean_reference(m),
                                 alternative="two-sided").pvalue)
    med = out["median"]
    on_side = med < UNSELECTED_TAU_MEDIAN if side == "fast" else med > UNSELECTED_TAU_MEDIAN
    return {"holds": bool(p < alpha and on_side), "p": p, **out}


def tau_order(medians: dict[str, float]) -> dict:
    """The paper's order of the median time constants, motor < BN < TN (the order only: a tie
    breaks it)."""
    m, b, t = (float(medians[k]) for k in ("motor", "BN", "TN"))
    return {"holds": bool(m < b < t), "motor": m, "BN": b, "TN": t}


def motor_memoryless(values) -> dict:
    """The paper's median motor tau of 1: holds when the median is <= 3.23 (level k <= 1)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return {"holds": None, "median": math.nan, "threshold": MEMORYLESS_TAU}
    med = float(np.median(v))
    return {"holds": bool(med <= MEMORYLESS_TAU), "median": med, "threshold": MEMORYLESS_TAU}


def tn_largest(tau: np.ndarray, task: tuple[int, ...], alpha: float = 0.05) -> dict:
    """Per genome: is the largest tau a TN's (a tie with a non-TN: neither)? Over the
    genomes, the count against chance (len(task) / N per genome), one-sided binomial test."""
    from scipy import stats

    tau = np.atleast_2d(np.asarray(tau, dtype=np.float64))
    g, n = tau.shape
    at_top = tau == tau.max(axis=1, keepdims=True)
    in_task = np.zeros(n, dtype=bool)
    in_task[list(task)] = True
    # a tie between TNs is still a TN's largest; a tie with another neuron counts for neither
    is_tn = np.all(~at_top | in_task, axis=1)
    ties = int(np.sum(at_top.any(axis=1) & (at_top & in_task).any(axis=1) & ~is_tn))
    chance = len(task) / n
    k = int(is_tn.sum())
    if g < 3:
        return {"holds": None, "count": k, "genomes": g, "ties": ties, "chance": chance,
                "p": None, "per_genome": is_tn.tolist()}
    p = float(stats.binomtest(k, g, chance, alternative="greater").pvalue)
    return {"holds": bool(p < alpha), "count": k, "genomes": g, "ties": ties, "chance": chance,
            "p": p, "per_genome": is_tn.tolist()}


def tn_slower_than_motor(tn_mean, motor_mean, alpha: float = 0.02) -> dict:
    """Over genomes, the paired two-tailed t-test of mean TN tau against mean motor tau:
    holds when p < alpha (the paper: p << 0.02) and the TNs are slower."""
    from scipy import stats

    a = np.asarray(tn_mean, dtype=np.float64)
    b = np.asarray(motor_mean, dtype=np.float64)
    d = a - b
    out = {"n": int(d.size), "mean_difference": float(d.mean()) if d.size else math.nan,
           "t": None, "p": None, "holds": None}
    if d.size >= 3 and np.std(d) > 0:
        r = stats.ttest_rel(a, b)
        out.update(t=float(r.statistic), p=float(r.pvalue),
                   holds=bool(r.pvalue < alpha and d.mean() > 0))
    return out


def motor_fast(motor_tau, slow_tau) -> dict:
    """Fig. 3, one genome: the motor neurons much faster than the BNs and TNs, read as the
    largest motor tau at most half the smallest BN / TN tau (equal to half: holds)."""
    mo = np.asarray(motor_tau, dtype=np.float64).ravel()
    sl = np.asarray(slow_tau, dtype=np.float64).ravel()
    if mo.size == 0 or sl.size == 0:
        return {"holds": None, "largest_motor": math.nan, "smallest_slow": math.nan}
    return {"holds": bool(mo.max() * 2 <= sl.min()), "largest_motor": float(mo.max()),
            "smallest_slow": float(sl.min())}


def genome_tn_slower(tn_tau, motor_tau) -> dict:
    """One genome: mean TN tau above mean motor tau (equal: does not hold)."""
    tn = float(np.mean(tn_tau))
    mo = float(np.mean(motor_tau))
    return {"holds": bool(tn > mo), "tn": tn, "motor": mo}


def tn_map_goals(map_goals, evolved_goals) -> dict:
    """Fig. 6: every goal reached from the evolved TN pairs is reached from some cell of the
    map (None where no evolved session reaches a goal). A weak check: a 21 x 21 map usually
    holds every evolved goal, so it fails only for a map too coarse to show one."""
    found, evolved = sorted(set(map_goals)), sorted(set(evolved_goals))
    missing = sorted(set(evolved) - set(found))
    return {"holds": (not missing) if evolved else None, "map": found, "evolved": evolved,
            "extra": sorted(set(found) - set(evolved)), "missing": missing}


# --- BN clamp map (G) --------------------------------------------------------------------------

def bn_map_regions(labels: np.ndarray, left: int, right: int, collision: int,
                   main_share: float = 0.8, min_share: float = 0.05,
                   collision_share: float = 0.01) -> dict:
    """Fig. 4's three regions on a clamp map (rows = BN2, columns = BN1): L and R each have one
    4-connected region holding >= 80 % of their cells and >= 5 % of the map, and collisions
    cover >= 1 % of the map."""
    labels = np.asarray(labels)
    total = labels.size
    out = {"cells": int(total)}
    ok = True
    for name, code in (("L", left), ("R", right)):
        mask = labels == code
        cells = int(mask.sum())
        lab, n = _label_regions(mask)
        largest = int(np.bincount(lab.ravel())[1:].max()) if n else 0
        out[name] = {"cells": cells, "regions": int(n), "largest_region": largest,
                     "largest_share_of_map": largest / total}
        ok &= bool(cells and largest >= main_share * cells and largest >= min_share * total)
    c = int(np.sum(labels == collision))
    out["collision"] = {"cells": c, "share_of_map": c / total}
    ok &= bool(c >= collision_share * total)
    out["holds"] = bool(ok)
    return out


def lower_level_alone(clamp_collided, free_outcomes, max_collision_share: float = 0.2,
                      min_free_ok: int = 10) -> dict:
    """3.2.1: with the upper level cut the lower level avoids walls from home for the whole
    trial. ``clamp_collided``: per trial of the set of BN clamps (the clamp map's cells, each
    run to a goal, a collision or the step limit), whether it collided; at most 20 % may.
    ``free_outcomes``: the 12 sessions with the BNs free (outcome, -1 a collision); at least
    10 must run without collision."""
    c = np.asarray(clamp_collided, dtype=bool).ravel()
    free = np.asarray(free_outcomes).ravel()
    if c.size == 0 or free.size == 0:
        return {"holds": None, "clamp_trials": int(c.size), "free_sessions": int(free.size)}
    share = float(c.mean())
    ok_free = int(np.sum(free != -1))
    return {"holds": bool(share <= max_collision_share and ok_free >= min_free_ok),
            "clamp_trials": int(c.size), "clamp_collision_share": share,
            "free_sessions_without_collision": ok_free, "free_sessions": int(free.size)}


def bn_avoid_collision(steps_in_collision: int, steps_inside: int, steps_total: int,
                       map_collision_share: float, collided_sessions, max_fraction: float = 0.05,
                       min_inside: float = 0.5, min_map_share: float = 0.01) -> dict:
    """3.2.1, Fig. 4: the evolved controller's BN states stay out of the clamp map's collision
    region. Only steps whose BN state lies inside the map's window can be judged (the map says
    nothing beyond it), so the fraction is over those; the chance level is the map's collision
    share (BN states spread evenly over the window would land in collision cells that often).
    Not testable when the map has no collision region (< 1 % of its cells) or fewer than half
    of the steps lie inside the window. Holds when no session collides, and the fraction of
    the inside steps in collision cells is at most 5 % and at most half the map's share."""
    collided = list(collided_sessions)
    inside_share = steps_inside / steps_total if steps_total else 0.0
    out = {"steps": int(steps_total), "steps_inside": int(steps_inside),
           "inside_share": float(inside_share), "map_collision_share": float(map_collision_share),
           "collided_sessions": collided,
           "fraction": (steps_in_collision / steps_inside) if steps_inside else math.nan}
    if map_collision_share < min_map_share:
        return {"holds": None, "reason": "the clamp map has no collision region", **out}
    if inside_share < min_inside:
        return {"holds": None, "reason": "most BN states lie outside the clamp map's window",
                **out}
    f = out["fraction"]
    return {"holds": bool(not collided and f <= max_fraction and f <= map_collision_share / 2),
            **out}


# --- BN activity at turns (G) -------------------------------------------------------------------

def bn_turn_correlation(values: np.ndarray, sides, levels=None, min_r: float = 0.5,
                        alpha: float = 0.01) -> dict:
    """Per BN, the correlation of its activity before each junction turn (``values``: turns x
    BNs) with the turn's side (R = 1, L = 0); holds when some BN has |r| >= 0.5 and its p,
    Bonferroni-corrected over the BNs tried (p x the number of testable BNs), is below 0.01,
    over the pooled turns. Reported per junction level as well (``levels``: one per turn)."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    s = np.asarray(sides, dtype=np.float64)
    v = v.reshape(s.size, -1) if s.size else v.reshape(0, 2)

    def corr(vv, ss):
        rows = []
        for q in range(vv.shape[1]):
            if ss.size >= 3 and 0 < ss.sum() < ss.size and np.std(vv[:, q]) > 1e-12:
                r, p = stats.pearsonr(vv[:, q], ss)
                rows.append({"r": float(r), "p": float(p)})
            else:
                rows.append({"r": None, "p": None})
        return rows

    pooled = corr(v, s)
    out = {"turns": int(s.size), "left": int(np.sum(s == 0)), "right": int(np.sum(s == 1)),
           "pooled": pooled, "per_level": {}}
    if levels is not None:
        lv = np.asarray(levels)
        for level in sorted(set(lv.tolist())):
            m = lv == level
            out["per_level"][str(level)] = corr(v[m], s[m])
    testable = [c for c in pooled if c["r"] is not None]
    for c in testable:
        c["p_bonferroni"] = min(1.0, c["p"] * len(testable))
    out["holds"] = (None if not testable else
                    bool(any(abs(c["r"]) >= min_r and c["p_bonferroni"] < alpha
                             for c in testable)))
    return out


# --- TN map ordering (G) -----------------------------------------------------------------------

@njit
def _count_regions(classes):
    """4-connected regions of equal class over the cells with class >= 0 (flood fill)."""
    rows, cols = classes.shape
    seen = np.zeros((rows, cols), dtype=np.bool_)
    stack = np.empty((rows * cols, 2), dtype=np.int64)
    n = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if classes[r0, c0] < 0 or seen[r0, c0]:
                continue
            n += 1
            cls = classes[r0, c0]
            seen[r0, c0] = True
            top = 0
            stack[0, 0] = r0
            stack[0, 1] = c0
            top = 1
            while top > 0:
                top -= 1
                r = stack[top, 0]
                c = stack[top, 1]
                for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    rr = r + dr
                    cc = c + dc
                    if 0 <= rr < rows and 0 <= cc < cols and not seen[rr, cc] \
                            and classes[rr, cc] == cls:
                        seen[rr, cc] = True
                        stack[top, 0] = rr
                        stack[top, 1] = cc
                        top += 1
    return n


def count_class_regions(classes: np.ndarray) -> int:
    """The number of 4-connected regions of equal class over the cells with a class (>= 0)."""
    return int(_count_regions(np.ascontiguousarray(classes, dtype=np.int64)))


def _first_turn_classes(outcome: np.ndarray, seq_of: dict[int, str], depth: int,
                        within: str = "") -> np.ndarray:
    """Class per cell: the index of the goal's turn ``depth`` (0 L, 1 R) for goal cells whose
    sequence starts with ``within``; -1 elsewhere."""
    cls = np.full(outcome.shape, -1, dtype=np.int64)
    for g, s in seq_of.items():
        if len(s) >= depth and s.startswith(within):
            cls[outcome == g] = 0 if s[depth - 1] == "L" else 1
    return cls


def _regions_at(outcome: np.ndarray, seqs: dict[int, str], depth: int) -> int:
    """Regions of turn-``depth`` classes, counted within each class of the first depth - 1
    turns and summed."""
    groups = [""] if depth == 1 else sorted({s[:depth - 1] for s in seqs.values()
                                             if len(s) >= depth})
    return sum(count_class_regions(_first_turn_classes(outcome, seqs, depth, g))
               for g in groups)


def _best_reachable(seqs: dict[int, str], depth: int) -> float:
    """The largest share of null maps with more regions that any map could reach: a group of
    goals with a and b sequences of each turn has C(a + b, a) assignments, half as many
    distinct ones when a = b (swapping the turn names changes no region count)."""
    groups = [""] if depth == 1 else sorted({s[:depth - 1] for s in seqs.values()})
    same = 1.0
    for g in groups:
        turns = [s[depth - 1] for s in seqs.values() if s.startswith(g) and len(s) >= depth]
        a, b = turns.count("L"), turns.count("R")
        distinct = math.comb(a + b, a) / (2 if a == b else 1)
        same /= max(distinct, 1.0)
    return 1.0 - same


def tn_map_ordering(outcome: np.ndarray, goal_sequences: dict[int, str], n_null: int = 999,
                    seed: int = 0, quantile: float = 0.95) -> dict:
    """Fig. 6's topological order, against a null that keeps every cell's goal region.

    First turn: the number of 4-connected regions of first-turn classes on the map, against
    ``n_null`` maps in which the goals present swap their turn sequences by a random
    permutation; holds if the permutation p, (1 + the null maps with at most as many regions)
    / (1 + ``n_null``), is below 1 - ``quantile`` (0.05: with 999 null maps, at most 48 of
    them as ordered as the real one; a null map with as few regions counts against). Second
    turn: the same within each first-turn class (sequences
    permuted among that class's goals), region counts summed over the classes. With 8 goals a
    class holds 4, whose sequences can be paired in only 3 distinct ways: no map can beat 95 %
    of that null, so the level is reported as not testable (``holds`` None) whenever the null
    cannot reach the quantile. ``hierarchy`` tests both levels at once: first-turn plus
    second-turn regions, against permutations over all the goals present.
    """
    outcome = np.asarray(outcome)
    present = sorted(int(g) for g in np.unique(outcome[outcome > 0]) if g in goal_sequences)
    seqs = {g: goal_sequences[g] for g in present}
    rng = np.random.default_rng(seed)

    def test(real: int, null: np.ndarray, reachable: float) -> dict:
        fewer = float(np.mean(null > real))
        # the permutation p counts the real map as one of the maps (a null map with as few
        # regions counts against): it is never 0, and holds means p < 1 - quantile
        p = (1.0 + float(np.sum(null <= real))) / (1.0 + null.size)
        out = {"regions": real, "null_median": float(np.median(null)),
               "null_q05": float(np.quantile(null, 0.05)), "fraction_of_null_with_more": fewer,
               "p": p, "best_reachable": reachable}
        if reachable < quantile:
            out.update(holds=None, reason=f"the permutation null cannot reach {quantile:.0%} "
                                          f"with these goals (at most {reachable:.0%})")
        else:
            out["holds"] = bool(p < 1.0 - quantile)
        return out

    def classes(depth: int) -> bool:
        groups = [""] if depth == 1 else sorted({s[:depth - 1] for s in seqs.values()})
        return any(len({s[depth - 1] for s in seqs.values() if s.startswith(g)}) >= 2
                   for g in groups)

    result: dict = {"goals": present, "n_null": n_null, "seed": seed}
    for name, depth in (("first_turn", 1), ("second_turn", 2)):
        if not classes(depth):
            result[name] = {"holds": None, "regions": _regions_at(outcome, seqs, depth)
                            if seqs else 0, "reason": "fewer than two classes"}
            continue
        real = _regions_at(outcome, seqs, depth)
        null = np.empty(n_null, dtype=np.int64)
        groups = [""] if depth == 1 else sorted({s[:depth - 1] for s in seqs.values()})
        for t in range(n_null):
            swapped = dict(seqs)
            for g in groups:
                goals = [x for x in present if seqs[x].startswith(g)]
                perm = rng.permutation(len(goals))
                swapped.update({goals[i]: seqs[goals[perm[i]]] for i in range(len(goals))})
            null[t] = _regions_at(outcome, swapped, depth)
        result[name] = test(real, null, _best_reachable(seqs, depth))
    if classes(1) and classes(2):
        real = _regions_at(outcome, seqs, 1) + _regions_at(outcome, seqs, 2)
        null = np.empty(n_null, dtype=np.int64)
        for t in range(n_null):
            perm = rng.permutation(len(present))
            swapped = {present[i]: seqs[present[perm[i]]] for i in range(len(present))}
            null[t] = _regions_at(outcome, swapped, 1) + _regions_at(outcome, swapped, 2)
        reachable = 1.0 - _tree_symmetries(list(seqs.values())) / math.factorial(len(present))
        result["hierarchy"] = test(real, null, reachable)
    else:
        result["hierarchy"] = {"holds": None, "reason": "needs two classes at both turns"}
    return result


def _tree_symmetries(sequences: list[str]) -> int:
    """How many permutations of the goals leave every goal's region count unchanged at the
    first two turns, for a set of sequences: swapping the two turn names at a node of the
    tree, or two goals that agree on their first two turns."""
    from collections import Counter

    pairs = Counter(s[:2] for s in sequences)
    sym = 1
    for n in pairs.values():
        sym *= math.factorial(n)  # goals that share both turns are interchangeable
    firsts = Counter(s[:1] for s in sequences)
    for f in firsts:
        sub = Counter(s[1] for s in sequences if s[:1] == f)
        if len(sub) == 2 and sub["L"] == sub["R"]:
            sym *= 2  # the two second-turn classes under f can swap names
    if len(firsts) == 2:
        a, b = sorted(firsts)
        if sorted(Counter(s[1:2] for s in sequences if s[:1] == a).values()) == sorted(
                Counter(s[1:2] for s in sequences if s[:1] == b).values()):
            sym *= 2  # the two first-turn classes can swap names
    return sym


# --- cut lower level (G) --------------------------------------------------------------------------

def cut_lower_similarity(corr_means, rms_values, min_corr: float = 0.9,
                         max_rms: float = 0.1) -> dict:
    """Fig. 5 over the goal-reaching sessions: per session the mean gamma correlation >= 0.9
    and the RMS difference of A <= 0.1; holds when it holds for most (more than half) of them."""
    c = np.asarray(corr_means, dtype=np.float64)
    r = np.asarray(rms_values, dtype=np.float64)
    per = (c >= min_corr) & (r <= max_rms)
    if per.size == 0:
        return {"holds": None, "sessions": 0, "similar": 0}
    return {"holds": bool(per.sum() * 2 > per.size), "sessions": int(per.size),
            "similar": int(per.sum()), "per_session": per.tolist()}


# --- studies (S) ----------------------------------------------------------------------------------

def bottleneck_beats_full(paired: dict, alpha: float = 0.05) -> dict:
    """3.1: the paired difference (bottleneck - full) of the primary measure is > 0 with
    p < 0.05 (``paired``: engine.study_stats.paired_difference's dict)."""
    if paired.get("p") is None:
        return {"holds": None if paired.get("n", 0) < 2 else False, **paired}
    return {"holds": bool(paired["mean"] > 0 and paired["p"] < alpha), **paired}


def learning_faster(gens_a: dict[str, list[int]], gens_b: dict[str, list[int]],
                    alpha: float = 0.05) -> dict:
    """4.6: a learns faster than b if, for some k, its generations to first reach k goals are
    fewer (paired Wilcoxon, Holm-corrected over the k values, p < 0.05, the larger rank sum
    on a's side: ``engine.rank_tests``) and for no k more."""
    from .rank_tests import signed_rank_p, signed_rank_side
    from .screen import holm

    rows, ps = {}, []
    for k in sorted(gens_a, key=int):
        a = np.asarray(gens_a[k], dtype=np.float64)
        b = np.asarray(gens_b.get(k, []), dtype=np.float64)
        if a.size != b.size or a.size < 2 or not np.any(a != b):
            rows[k] = {"median_a": float(np.median(a)) if a.size else math.nan,
                       "median_b": float(np.median(b)) if b.size else math.nan, "p": None}
            ps.append(None)
            continue
        p = signed_rank_p(a - b)
        rows[k] = {"median_a": float(np.median(a)), "median_b": float(np.median(b)),
                   "mean_difference": float(np.mean(a - b)),
                   "median_difference": float(np.median(a - b)),
                   "side": signed_rank_side(a - b), "p": p}
        ps.append(p)
    adjusted = holm(ps)
    faster = slower = False
    for (k, row), q in zip(rows.items(), adjusted):
        row["p_holm"] = q
        # the side is the signed-rank test's own (the larger rank sum; equal: neither), as in
        # ``interference``: the median difference is 0 where most pairs tie at "never"
        if q is not None and q < alpha:
            faster |= row["side"] < 0
            slower |= row["side"] > 0
    testable = any(q is not None for q in adjusted)
    return {"holds": (bool(faster and not slower) if testable else None), "per_k": rows}


def interference(independence_a, independence_b, alpha: float = 0.05) -> dict:
    """3.2.4: TN independence of a (bottleneck) higher than of b (full), paired over runs
    (per run the mean over its sessions): Wilcoxon signed-rank p < 0.05 and a > b (the larger
    rank sum is the positive differences')."""
    from .rank_tests import signed_rank_p, signed_rank_side

    a = np.asarray(independence_a, dtype=np.float64)
    b = np.asarray(independence_b, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    out = {"n": int(a.size), "mean_a": float(a.mean()) if a.size else math.nan,
           "mean_b": float(b.mean()) if b.size else math.nan, "p": None, "holds": None}
    if a.size >= 3 and np.any(a != b):
        p = signed_rank_p(a - b)
        out.update(p=p, holds=bool(p < alpha and signed_rank_side(a - b) > 0))
    return out
