"""Least-squares polynomial fits through a series and their derivative at
equilibrium (docs/method.md §9)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PolyFit", "fit_polynomial"]


@dataclass(frozen=True)
class PolyFit:
    """A polynomial y(x) = Σ a_k x^k fitted to points (x, y) by least squares.

    ``x`` is the offset from equilibrium, so the derivative at equilibrium
    is a_1.  ``residual_rms`` is sqrt(mean of squared residuals);
    ``stderr`` the standard error of a_1 from the residual variance
    (SSR / (n − order − 1)) and the normal equations, ``nan`` when the fit
    has no degrees of freedom left (it then passes through every point).
    ``weights`` are the slope's weights, a_1 = Σ w_i y_i (a least-squares
    fit is linear in y), so that errors of the points carry into the slope.

    :attr:`slope_error` is what the error budget takes as the fit's part
    (docs/pipeline.md, "Error bars"): ``stderr``, except for a straight
    line through three points symmetric about 0 (the 3-point central
    difference), whose one residual degree of freedom measures only the
    curvature, which does not enter a central difference: ``nan`` there (its
    error, the cubic term h² f‴/6, cannot be told from three points).
    """

    order: int
    coefficients: np.ndarray  # a_0 .. a_order
    x: np.ndarray
    y: np.ndarray
    residual_rms: float
    stderr: float
    weights: np.ndarray

    @property
    def central_difference(self) -> bool:
        """A straight line through three points symmetric about 0."""
        xs = np.sort(self.x)
        return (self.order == 1 and self.x.size == 3
                and bool(np.allclose(xs, -xs[::-1], rtol=0, atol=1e-12 * np.max(np.abs(xs)))))

    @property
    def slope_error(self) -> float:
        """The fit's part of the slope's error (see the class doc)."""
        return math.nan if self.central_difference else self.stderr

    @property
    def derivative(self) -> float:
        """dy/dx at x = 0 (the equilibrium)."""
        return float(self.coefficients[1])

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        """The fitted polynomial at ``x``."""
        return np.polynomial.polynomial.polyval(np.asarray(x, dtype=float), self.coefficients)


def fit_polynomial(x: np.ndarray, y: np.ndarray, order: int) -> PolyFit:
    """Fit a polynomial of ``order`` through (x, y) by least squares.

    Parameters
    ----------
    x, y : array_like
        Offsets of the varied quantity from equilibrium and the values there;
        at least ``order + 1`` distinct x.
    order : int
        Polynomial order, >= 1.

    Returns
    -------
    PolyFit
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if order < 1:
        raise ValueError(f"fit order must be >= 1, not {order}")
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError("x and y must be 1-D arrays of the same length")
    n, p = x.size, order + 1
    if np.unique(x).size < p:
        raise ValueError(f"a fit of order {order} needs at least {p} distinct points, got {n}")
    # Columns scaled to unit range keep the normal matrix well conditioned
    # for offsets of a few hundredths (radians) and higher orders.
    scale = float(np.max(np.abs(x)))
    V = np.vander(x / scale, p, increasing=True)
    c_scaled, *_ = np.linalg.lstsq(V, y, rcond=None)
    powers = scale ** np.arange(p)
    coefficients = c_scaled / powers
    weights = np.linalg.pinv(V)[1] / scale
    resid = y - V @ c_scaled
    ssr = float(resid @ resid)
    if n > p:
        cov = ssr / (n - p) * np.linalg.inv(V.T @ V)
        stderr = float(np.sqrt(cov[1, 1]) / scale)
    else:
        stderr = float("nan")
    return PolyFit(order=order, coefficients=coefficients, x=x, y=y,
                   residual_rms=float(np.sqrt(ssr / n)), stderr=stderr, weights=weights)
