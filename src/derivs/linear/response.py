"""Open- and closed-loop responses to an initial disturbance
(:class:`Response`, :func:`response`), exact for the linear system, and the
responses to a control input a control engineer expects besides:
a step of one control (:func:`step_response`) and any given control
history (:func:`forced_response`), both by :func:`scipy.signal.lsim`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from derivs.linear.design import Design
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, STATES
from derivs.linear.settings import AnalysisSettings

__all__ = ["Response", "response", "ControlResponse", "step_response", "forced_response"]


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


@dataclass(frozen=True)
class ControlResponse:
    """Response of ẋ = A x + B c from rest to a control history.

    Attributes
    ----------
    name : str
        What was applied, e.g. ``"step Phi 0.01 rad"``.
    t : ndarray, shape (nt,)
        Time in wing beats.
    c : ndarray, shape (nt, 4)
        The controls ΔΦ, Δα1, Δφ̄, Δα2 (rad) at each time.
    x : ndarray, shape (nt, 4)
        States δu⁺, δw⁺, δq⁺, δθ.
    """

    name: str
    t: np.ndarray
    c: np.ndarray
    x: np.ndarray


def forced_response(model: LinearModel, t: np.ndarray, c: np.ndarray, *,
                    name: str = "forced", x0: np.ndarray | None = None) -> ControlResponse:
    """The response to the control history ``c`` (shape (len(t), 4), rad) at
    the times ``t`` (wing beats), from ``x0`` (default rest), by
    :func:`scipy.signal.lsim` (controls linear between the samples).

    Raises
    ------
    ValueError
        Without control derivatives (B), or for arrays of the wrong shape.
    """
    if model.B is None:
        raise ValueError("a forced response needs the control derivatives (matrix B)")
    t = np.asarray(t, dtype=float)
    c = np.asarray(c, dtype=float)
    if c.shape != (t.size, len(CONTROLS)):
        raise ValueError(f"controls must have shape ({t.size}, {len(CONTROLS)}), not {c.shape}")
    n = len(STATES)
    system = scipy.signal.StateSpace(model.A, model.B, np.eye(n), np.zeros((n, len(CONTROLS))))
    _, _, x = scipy.signal.lsim(system, c, t, X0=x0, interp=True)
    return ControlResponse(name=name, t=t, c=c, x=np.asarray(x).reshape(t.size, n))


def step_response(model: LinearModel, control: str, amplitude: float = 0.01,
                  duration: float = 40.0, samples: int = 401) -> ControlResponse:
    """The response from rest to a step of one control of ``amplitude`` rad
    held from t = 0 over ``duration`` wing beats (:func:`forced_response`)."""
    if control not in CONTROLS:
        raise ValueError(f"unknown control {control!r}; known: {', '.join(CONTROLS)}")
    t = np.linspace(0.0, duration, samples)
    c = np.zeros((samples, len(CONTROLS)))
    c[:, CONTROLS.index(control)] = amplitude
    return forced_response(model, t, c, name=f"step {control} {amplitude:g} rad")
