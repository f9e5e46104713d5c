"""The Wilcoxon signed-rank test, one rule for every test of the project (MODEL.md section 9).

SciPy's ``method="auto"`` has meant different things in different versions (before 1.15 a
sample with zeros or ties went to the normal approximation at any size; since, a small one goes
to an exhaustive permutation test), so the rule is written out here and SciPy is told exactly
what to do:

- zero differences are dropped (Wilcoxon's own rule, ``zero_method="wilcox"``);
- with no zero and no tie among at most 50 differences: the exact null distribution;
- with a zero or a tie among at most 13: all 2^n sign flips (an exhaustive permutation test);
- otherwise the normal approximation with the tie correction and no continuity correction.

Where a test decides a side, it is the side of the larger of the two signed-rank sums (the
ranks of |d| over the non-zero differences, ties given their mean rank): the statistic the test
itself is built on. The median of the differences is not: where many pairs tie (two runs that
never reach k goals both count 201), it can be 0 while the test is significant.
"""

from __future__ import annotations

import numpy as np

EXACT_MAX = 50
PERMUTATION_MAX = 13


def _method(d: np.ndarray):
    from scipy import stats

    nonzero = d[d != 0]
    ties = np.unique(np.abs(nonzero)).size < nonzero.size
    if d.size > EXACT_MAX:
        return "asymptotic"
    if not ties and nonzero.size == d.size:
        return "exact"
    if d.size <= PERMUTATION_MAX:
        return stats.PermutationMethod()  # 2^13 < its 9999 resamples: every sign flip
    return "asymptotic"


def signed_rank_p(d, alternative: str = "two-sided") -> float:
    """The signed-rank p of paired differences ``d`` (the rule of the module docstring)."""
    from scipy import stats

    d = np.asarray(d, dtype=np.float64)
    return float(stats.wilcoxon(d, zero_method="wilcox", correction=False,
                                alternative=alternative, method=_method(d)).pvalue)


def signed_rank_side(d) -> int:
    """+1 if the positive differences' rank sum is the larger, -1 if the negative's, 0 if they
    are equal (or every difference is 0)."""
    from scipy import stats

    d = np.asarray(d, dtype=np.float64)
    nonzero = d[d != 0]
    if nonzero.size == 0:
        return 0
    ranks = stats.rankdata(np.abs(nonzero))
    plus = float(ranks[nonzero > 0].sum())
    minus = float(ranks[nonzero < 0].sum())
    return (plus > minus) - (plus < minus)
