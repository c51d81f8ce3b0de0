"""Convergence estimates for studies on a sequence of grids or time steps.

:func:`richardson` estimates the observed order and the extrapolated limit
from three solutions refined by a constant ratio (Roache's generalised
Richardson extrapolation); it refuses when the changes do not decrease
monotonically, as they must in the asymptotic range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["richardson"]


def richardson(values: Sequence[float],
               ratio: float | tuple[float, float]) -> tuple[float, float] | None:
    """Observed order and extrapolated value from three solutions (coarse to
    fine) on grids or time steps refined by ``ratio``: one constant ratio,
    or the two ratios (coarse to middle, middle to fine) where they differ
    (the order then solves d1/d2 = r2^p (r1^p − 1)/(r2^p − 1) by
    bisection).  ``None`` unless the changes d1 = f2 − f1, d2 = f3 − f2
    decrease monotonically, and, for two ratios, unless an order in
    (0, 10] matches them."""
    f1, f2, f3 = values[-3:]
    d1, d2 = f2 - f1, f3 - f2
    if d1 == 0 or d2 == 0 or d2 / d1 <= 0 or abs(d2) >= abs(d1):
        return None
    r1, r2 = (ratio, ratio) if isinstance(ratio, (int, float)) else ratio
    if r1 == r2:
        p = math.log(d1 / d2) / math.log(r1)
    else:
        def g(q: float) -> float:
            return r2**q * (r1**q - 1.0) / (r2**q - 1.0)

        target, lo, hi = d1 / d2, 1e-6, 10.0
        if not g(lo) < target <= g(hi):
            return None
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if g(mid) < target else (lo, mid)
        p = 0.5 * (lo + hi)
    return p, f3 + d2 / (r2**p - 1)
