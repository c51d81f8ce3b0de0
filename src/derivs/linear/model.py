"""The linear model ẋ = A x + B c of docs/method.md §10 .

State x = [δu⁺, δw⁺, δq⁺, δθ] (:data:`derivs.problem.STATES`), controls
c = [ΔΦ, Δα1, Δφ̄, Δα2] (:data:`derivs.problem.CONTROLS`), time in wing beats.  A and B
(:class:`LinearModel`, :func:`system_matrices`) come from a
:class:`~derivs.derivset.DerivativeSet`: the derivatives scaled by m⁺, Iy⁺,
g⁺.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derivs.derivset import DerivativeSet
from derivs.problem import CONTROL_SUFFIX, CONTROLS

__all__ = ["LinearModel", "system_matrices"]


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B c in wing-beat time (docs/method.md §10).

    Attributes
    ----------
    A : ndarray, shape (4, 4)
        System matrix, per wing beat.
    B : ndarray, shape (4, 4) or None
        Control matrix (columns ΔΦ, Δα1, Δφ̄, Δα2, per radian and wing beat;
        last row zero), ``None`` without control derivatives.
    wingbeat_frequency_hz : float
        Converts wing beats into seconds.
    """

    A: np.ndarray
    B: np.ndarray | None
    wingbeat_frequency_hz: float

    @classmethod
    def from_derivatives(cls, dset: DerivativeSet) -> "LinearModel":
        """Build A and B from a derivative set (unrounded)."""
        A, B = system_matrices(dset)
        return cls(A=A, B=B, wingbeat_frequency_hz=dset.wingbeat_frequency_hz)


def system_matrices(dset: DerivativeSet) -> tuple[np.ndarray, np.ndarray | None]:
    """A and B of docs/method.md §10 from the derivatives and m⁺, Iy⁺, g⁺.

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 4) or None
        ``None`` when the set has no control derivatives.
    """
    s, m, inertia, g = dset.stability, dset.m_plus, dset.Iy_plus, dset.g_plus
    A = np.array(
        [
            [s["Xu"] / m, s["Xw"] / m, s["Xq"] / m, -g],
            [s["Zu"] / m, s["Zw"] / m, s["Zq"] / m, 0.0],
            [s["Mu"] / inertia, s["Mw"] / inertia, s["Mq"] / inertia, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    if dset.control is None:
        return A, None
    c = dset.control
    suffix = [CONTROL_SUFFIX[k] for k in CONTROLS]
    B = np.array(
        [
            [c["X" + k] / m for k in suffix],
            [c["Z" + k] / m for k in suffix],
            [c["M" + k] / inertia for k in suffix],
            [0.0] * len(suffix),
        ]
    )
    return A, B
