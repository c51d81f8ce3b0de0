"""The body's longitudinal equations of motion and their coupling with the
aerodynamics in time (docs/free-flight.md).

Body axes as in docs/method.md §3 (x forward, z down, the CM the origin), θ
the pitch angle of x above the horizontal, the earth axes x_E forward and
z_E down.  In the flight-dynamics units of docs/method.md §4 (speed U, time
t_w, force ½ρU²S_t, moment ½ρU²S_t c̄) the rigid body obeys

    m (u̇ + q w) = X − m g sin θ,     m (ẇ − q u) = Z + m g cos θ,
    I_y q̇ = M,                        θ̇ = q,
    ẋ_E = u cos θ + w sin θ,          ż_E = −u sin θ + w cos θ,

with m = m⁺, I_y = I_y⁺, g = g⁺ and X, Z, M = X⁺, Z⁺, M⁺ the wings' force
and moment about the CM; positions are in U t_w.  Linearized about hover
(Z = −m g) these are the equations of docs/method.md §10.

Coupling (:class:`Coupler`): the aerodynamic loads at a time level depend on
the body's motion at that level (the wing's velocity and acceleration), so
each step is a predictor–corrector, P(EC)E: predict the state at t_{n+1}
with second-order Adams–Bashforth and its rate by linear extrapolation, let
the aerodynamics advance to t_{n+1} with that motion (one CFD time step, or
one evaluation of the quasi-steady model), correct the state with the
trapezoidal rule (Adams–Moulton 2) using the new loads, and evaluate the
rate again at the corrected state.  The loads are computed once per step;
the scheme is second order in time (tests/test_flight.py measures it) and,
the body being ~64 times heavier than the fluid of the reference volume,
stable without sub-iterating the coupling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flapcfd.case import Reference

__all__ = ["STATE_NAMES", "STATE_UNITS", "RigidBody", "Coupler", "periodic_oscillation"]

#: The body's state in order: u⁺, w⁺ (U), q⁺ (1/t_w), θ (rad), x_E, z_E (U t_w).
STATE_NAMES = ("u", "w", "q", "theta", "x", "z")
#: Units of the state.
STATE_UNITS = {"u": "U", "w": "U", "q": "1/t_w", "theta": "rad", "x": "U t_w", "z": "U t_w"}


@dataclass(frozen=True)
class RigidBody:
    """Mass, pitch inertia and gravity, flight-dynamics units.

    Attributes
    ----------
    m : float
        m⁺ = m / (½ ρ U S_t t_w).
    Iy : float
        I_y⁺ = I_y / (½ ρ U² S_t c̄ t_w²).
    g : float
        g⁺ = g t_w / U.
    """

    m: float
    Iy: float
    g: float

    @classmethod
    def from_reference(cls, ref: Reference) -> RigidBody:
        """The insect of a case (``case.ref``)."""
        return cls(m=ref.m_plus, Iy=ref.Iy_plus, g=ref.g_plus)

    @property
    def weight(self) -> float:
        """W⁺ = m⁺ g⁺."""
        return self.m * self.g

    def rates(self, y: np.ndarray, loads: np.ndarray) -> np.ndarray:
        """dy/dt⁺ of the state ``y`` (:data:`STATE_NAMES`) under the loads
        (X⁺, Z⁺, M⁺)."""
        u, w, q, th = y[0], y[1], y[2], y[3]
        X, Z, M = loads
        s, c = math.sin(th), math.cos(th)
        return np.array([
            X / self.m - self.g * s - q * w,
            Z / self.m + self.g * c + q * u,
            M / self.Iy,
            q,
            u * c + w * s,
            -u * s + w * c,
        ])


class Coupler:
    """The P(EC)E step of the module docstring, for any aerodynamics.

    Parameters
    ----------
    body : RigidBody
    h : float
        Time step in wing beats.
    y0 : array_like, shape (6,)
        State at the start.
    loads0 : array_like, shape (3,)
        Loads at the start.

    Attributes
    ----------
    y, rate : ndarray
        State and its rate at the current time level.
    previous_rate : ndarray or None
        The rate one step earlier (``None`` before the first step, which
        then predicts with Euler and a constant rate).
    """

    def __init__(self, body: RigidBody, h: float, y0: np.ndarray, loads0: np.ndarray) -> None:
        self.body, self.h = body, float(h)
        self.y = np.array(y0, dtype=float)
        self.rate = body.rates(self.y, np.asarray(loads0, dtype=float))
        self.previous_rate: np.ndarray | None = None

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """The predicted state and rate at the next time level (AB2 and
        linear extrapolation)."""
        a, ap = self.rate, self.previous_rate
        if ap is None:
            return self.y + self.h * a, a.copy()
        return self.y + 0.5 * self.h * (3.0 * a - ap), 2.0 * a - ap

    def correct(self, y_pred: np.ndarray, loads: np.ndarray) -> None:
        """Advance to the next level with the loads computed there (for the
        motion of ``y_pred``): trapezoidal corrector, then the rate at the
        corrected state."""
        loads = np.asarray(loads, dtype=float)
        a_new = self.body.rates(y_pred, loads)
        y_new = self.y + 0.5 * self.h * (self.rate + a_new)
        self.previous_rate = self.rate
        self.y = y_new
        self.rate = self.body.rates(y_new, loads)

    def hold(self, y: np.ndarray) -> None:
        """Keep the body at ``y`` (a held body): the rate is zero and the
        history of rates restarts at the release."""
        self.y = np.array(y, dtype=float)
        self.rate = np.zeros_like(self.y)
        self.previous_rate = None

    def release(self, y: np.ndarray, loads: np.ndarray) -> None:
        """Let the body go from state ``y`` under ``loads``."""
        self.y = np.array(y, dtype=float)
        self.rate = self.body.rates(self.y, np.asarray(loads, dtype=float))
        self.previous_rate = None

    def state(self) -> dict[str, np.ndarray]:
        """Everything for an exact restart."""
        out = {"y": self.y.copy(), "rate": self.rate.copy()}
        if self.previous_rate is not None:
            out["previous_rate"] = self.previous_rate.copy()
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a :meth:`state`."""
        self.y = np.array(state["y"], dtype=float)
        self.rate = np.array(state["rate"], dtype=float)
        prev = state.get("previous_rate")
        self.previous_rate = None if prev is None else np.array(prev, dtype=float)


def periodic_oscillation(loads: np.ndarray, body: RigidBody) -> np.ndarray:
    """The body's periodic oscillation under one wing beat of hover loads,
    to first order, at every sample.

    A body released from rest at some phase of the beat would carry, ever
    after, the mean of the velocity its first beat's loads give it; hovering
    on the periodic orbit it instead oscillates about zero.  With the loads'
    beat means removed (the trim's residual is not part of the oscillation)
    and the state small, the body axes stay those of hover and

        q̇ = M/I_y,  θ̇ = q,  u̇ = X/m − g θ,  ẇ = (Z + W)/m,

    solved for the zero-mean periodic solution by Fourier series
    (each harmonic divided by i k 2π; time in wing beats).

    Parameters
    ----------
    loads : ndarray, shape (N, 3)
        X⁺, Z⁺, M⁺ at the N steps of one beat, t_n = n/N, n = 1..N (the last
        sample is the beat's end, phase 0 of the next).
    body : RigidBody

    Returns
    -------
    ndarray, shape (N, 4)
        δu⁺, δw⁺, δq⁺, δθ of the oscillation at the same samples; the last
        row is the state at phase 0 (a beat start).
    """
    a = np.asarray(loads, dtype=float)
    n = a.shape[0]
    if a.ndim != 2 or a.shape[1] != 3 or n < 4:
        raise ValueError(f"loads of one beat must have shape (N >= 4, 3), not {a.shape}")
    k = np.fft.fftfreq(n, d=1.0 / n)
    iw = 1j * 2.0 * np.pi * k
    iw[0] = 1.0
    keep = (k != 0) & (np.abs(k) < n / 2)  # no mean, no Nyquist term

    def integral(spectrum: np.ndarray) -> np.ndarray:
        return np.where(keep, spectrum / iw, 0.0)

    A = np.fft.fft(a - a.mean(axis=0), axis=0)
    Q = integral(A[:, 2] / body.Iy)
    TH = integral(Q)
    U = integral(A[:, 0] / body.m - body.g * TH)
    W = integral(A[:, 1] / body.m)
    return np.real(np.fft.ifft(np.column_stack([U, W, Q, TH]), axis=0))
