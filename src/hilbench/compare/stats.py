"""Fisher's exact test of two failure rates, and the Wilson interval beside each.

Written here (about twenty lines) rather than taken from SciPy: the bench needs the
one test, and the test suite checks it against `scipy.stats.fisher_exact` on every
2x2 table up to a size, so the numbers are SciPy's.
"""

from __future__ import annotations

import math

from hilbench.campaign.summary import wilson

__all__ = ["fisher_exact", "wilson"]

#: Tables whose probability is within this relative margin of the observed one's count as
#: "as extreme": floating-point ties (SciPy uses the same margin).
_TIE = 1 + 1e-7


def _log_choose(n: int, k: int) -> float:
    return math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1)


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided p-value of Fisher's exact test on the 2x2 table [[a, b], [c, d]].

    Rows are the two builds, columns failed / passed. The p-value is the probability,
    with the margins fixed and no difference between the rows, of a table at most as
    likely as the one observed.
    """
    if min(a, b, c, d) < 0:
        raise ValueError(f"counts must be >= 0 (got {a}, {b}, {c}, {d})")
    row1, row2, col1 = a + b, c + d, a + c
    n = row1 + row2
    if row1 == 0 or row2 == 0 or col1 == 0 or col1 == n:
        return 1.0
    lo, hi = max(0, col1 - row2), min(col1, row1)
    base = _log_choose(n, col1)

    def pmf(x: int) -> float:
        return math.exp(_log_choose(row1, x) + _log_choose(row2, col1 - x) - base)

    observed = pmf(a) * _TIE
    p = sum(q for q in (pmf(x) for x in range(lo, hi + 1)) if q <= observed)
    return min(1.0, p)
