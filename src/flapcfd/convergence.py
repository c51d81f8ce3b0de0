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


def richardson(values: Sequence[float], ratio: float) -> tuple[float, float] | None:
    """Observed order and extrapolated value from three solutions on grids
    refined by a constant ``ratio`` (coarse to fine); ``None`` unless the
    changes decrease monotonically."""
    f1, f2, f3 = values[-3:]
    d1, d2 = f2 - f1, f3 - f2
    if d1 == 0 or d2 == 0 or d2 / d1 <= 0 or abs(d2) >= abs(d1):
        return None
    p = math.log(d1 / d2) / math.log(ratio)
    return p, f3 + d2 / (ratio**p - 1)
