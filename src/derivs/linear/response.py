"""Open- and closed-loop responses to an initial disturbance
(:class:`Response`, :func:`response`), exact for the linear system.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from derivs.linear.design import Design
from derivs.linear.model import LinearModel
from derivs.problem import STATES
from derivs.linear.settings import AnalysisSettings

__all__ = ["Response", "response"]


@dataclass(frozen=True)
class Response:
    """Response of ẋ = F x from x(0) = the disturbance.

    Attributes
    ----------
    name : str
        ``"open_loop"`` or the design's name.
    t : ndarray, shape (nt,)
        Time in wing beats.
    x : ndarray, shape (nt, 4)
        States δu⁺, δw⁺, δq⁺, δθ.
    c : ndarray, shape (nt, 4) or None
        Controls K x (rad) of a closed loop; ``None`` for the open loop.
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    c: np.ndarray | None


def response(
    model: LinearModel, settings: AnalysisSettings, design: Design | None = None
) -> Response:
    """Open-loop (``design=None``) or closed-loop response to
    ``settings.disturbance`` over ``settings.duration`` wing beats.

    Exact for the linear system: x(t_k) = exp(F Δt)ᵏ x(0) with
    F = A + B K (:func:`scipy.linalg.expm`).
    """
    F = model.A if design is None else model.A + model.B @ design.K
    t = np.linspace(0.0, settings.duration, settings.samples)
    step = scipy.linalg.expm(F * (t[1] - t[0]))
    x = np.empty((t.size, len(STATES)))
    x[0] = settings.disturbance
    for k in range(1, t.size):
        x[k] = step @ x[k - 1]
    if design is None:
        return Response(name="open_loop", t=t, x=x, c=None)
    return Response(name=design.name, t=t, x=x, c=x @ design.K.T)
