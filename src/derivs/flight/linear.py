"""The linear theory beside a simulated flight (docs/free-flight.md): the
linear model's response to the same release and the same feedback law, the
eigenvalues that law gives when the controls are updated once per wing beat,
and the fit of growth rate and period to a simulated flight.

* :func:`linear_flight`: ẋ = A x + B c(t) from x(0) = the disturbance, with
  c(t) the simulation's control signal (:class:`ControlSchedule`: c = K x
  at each beat start, clipped, blended over ``blend``) recomputed from the
  linear state, integrated beat by beat (scipy's DOP853, tolerances far
  below the plotted scale); without a controller the exact exp(A t) x0.
* :func:`sampled_eigenvalues`: the per-beat map of that law, on the state
  (x_k, c_{k−1}) at the beat starts: x_{k+1} = Φ x_k + Γ0 c_{k−1} +
  Γ1 (K x_k − c_{k−1}), c_k = K x_k, with Φ = exp(A), Γ0 = ∫₀¹ e^{A(1−s)} B ds
  and Γ1 = ∫₀¹ e^{A(1−s)} B F(s/blend) ds; λ = ln μ per beat for its
  eigenvalues μ.  Without limits active this is exact for the linear model;
  it tends to the continuous design's eig(A + B K) as the feedback acts
  faster than the modes.
* :func:`fit_flight`: a sequence of per-beat states (the simulation gives
  its beat means: the cycle-averaged state the linear model describes; for
  a linear system the means x̄_k = ∫₀¹ e^{As} ds x_k follow the same
  recursion as the beat starts) fitted by the affine recursion
  x_{k+1} = Σ_l Φ_l x_{k−l} + b over ``lags`` beats by least squares
  (the constant b takes up a steady offset, e.g. a free-flight equilibrium
  that differs from the held-body trim); λ = ln μ of its companion matrix.
  The growth rate and period of the oscillation are those of the complex
  pair with the largest real part; a closed loop is fitted over two beats
  (its law remembers the last update).  Modes the response hardly contains
  (below 1 % of it) are dropped: a least-squares fit returns some
  eigenvalue for them whatever the data, e.g. a spurious growing one in a
  direction that only holds a steady offset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.linalg

from flapcfd.wing.kinematics import flip_law

from derivs.flight.control import ControlSchedule, Controller
from derivs.linear.model import LinearModel

__all__ = ["linear_flight", "sampled_eigenvalues", "FlightFit", "fit_flight",
           "within_beat_amplitude"]


def linear_flight(model: LinearModel, x0: np.ndarray, t: np.ndarray,
                  controller: Controller | None = None,
                  blend: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """The linear model's flight from ``x0`` at times ``t`` (wing beats from
    the release, increasing, ≥ 0).

    Returns
    -------
    x : ndarray, shape (nt, 4)
        δu⁺, δw⁺, δq⁺, δθ.
    c : ndarray, shape (nt, 4)
        The controls (rad), zero in open loop.
    """
    t = np.asarray(t, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    A = model.A
    if controller is None:
        dt = np.diff(t)
        if t.size > 2 and np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
            # equal steps (a simulation's times): propagate by exp(A dt)
            step = scipy.linalg.expm(A * dt[0])
            x = np.empty((t.size, x0.size))
            x[0] = scipy.linalg.expm(A * t[0]) @ x0
            for k in range(1, t.size):
                x[k] = step @ x[k - 1]
        else:
            x = np.array([scipy.linalg.expm(A * tk) @ x0 for tk in t])
        return x, np.zeros((t.size, 4))
    if model.B is None:
        raise ValueError("a closed loop needs the control derivatives (B)")
    B = model.B
    schedule = ControlSchedule(blend)
    x = np.empty((t.size, 4))
    c = np.empty((t.size, 4))
    xk = x0.copy()
    n_beats = int(math.ceil(float(t[-1]))) if t.size else 0
    for k in range(max(n_beats, 1)):
        schedule.update(float(k), controller(xk))

        def rhs(s: float, y: np.ndarray) -> np.ndarray:
            return A @ y + B @ schedule(np.array(s))[0]

        inside = (t >= k) & ((t < k + 1) | ((k == n_beats - 1) & (t <= k + 1)))
        ev = t[inside]
        sol = scipy.integrate.solve_ivp(rhs, (k, k + 1), xk, method="DOP853", rtol=1e-11,
                                        atol=1e-14, dense_output=True)
        if ev.size:
            x[inside] = sol.sol(ev).T
            c[inside] = schedule(ev)[0]
        xk = sol.y[:, -1]
    return x, c


def sampled_eigenvalues(model: LinearModel, K: np.ndarray, blend: float) -> np.ndarray:
    """Eigenvalues (per wing beat) of the linear model under c = K x updated
    at every beat start and blended over ``blend`` (module docstring),
    sorted by decreasing real part; the map's zero eigenvalues (the
    controls' memory that the next update erases) are left out."""
    A, B = model.A, model.B
    if B is None:
        raise ValueError("a closed loop needs the control derivatives (B)")
    Phi = scipy.linalg.expm(A)

    def kernel(s: float, blended: bool) -> np.ndarray:
        E = scipy.linalg.expm(A * (1.0 - s)) @ B
        return E * (flip_law(min(s / blend, 1.0))[0] if blended else 1.0)

    G0 = scipy.integrate.quad_vec(lambda s: kernel(s, False), 0.0, 1.0, epsabs=1e-13)[0]
    G1 = (scipy.integrate.quad_vec(lambda s: kernel(s, True), 0.0, blend, epsabs=1e-13)[0]
          + scipy.integrate.quad_vec(lambda s: kernel(s, False), blend, 1.0, epsabs=1e-13)[0])
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = Phi + G1 @ K
    M[:n, n:] = G0 - G1
    M[n:, :n] = K
    mu = np.linalg.eigvals(M)
    mu = mu[np.abs(mu) > 1e-10]
    lam = np.log(mu.astype(complex))
    return lam[np.argsort(-lam.real, kind="stable")]


@dataclass(frozen=True)
class FlightFit:
    """Growth rate and period fitted to a flight's per-beat states.

    Attributes
    ----------
    eigenvalues : ndarray, complex
        λ per wing beat of the fitted recursion, by decreasing real part.
    growth_rate : float
        Re λ of the oscillation (the complex pair with the largest real
        part), or of the largest real λ when none is complex; per wing beat.
    period : float or None
        2π/|Im λ| of the oscillation, wing beats (``None``: no complex pair).
    dominant : float
        The largest Re λ of all: the slowest decay (or fastest growth), per
        wing beat; for a closed loop, its decay rate.
    beats : tuple of int
        First and last beat-start index used.
    lags : int
        Beats in the recursion.
    residual : float
        RMS misfit of the recursion relative to the RMS of the samples.
    """

    eigenvalues: np.ndarray
    growth_rate: float
    period: float | None
    dominant: float
    beats: tuple[int, int]
    lags: int
    residual: float

    def summary(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"growth_rate": self.growth_rate, "period": self.period,
                "dominant": self.dominant,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
                "beats": list(self.beats), "lags": self.lags, "residual": self.residual,
                "units": "per wing beat (growth_rate, dominant, eigenvalues), wing beats (period)"}


def fit_flight(x: np.ndarray, skip: int = 2, lags: int = 1,
               min_share: float = 0.01) -> FlightFit:
    """Fit the per-beat states ``x`` (shape (n, 4), one row per wing beat
    after the release: beat means or beat starts) from row ``skip`` on
    (module docstring).  Modes whose share of the response (the norm of
    their part of it, the data fitted by the modes' time series, over the
    norm of the data less the fixed point) is below ``min_share`` are left
    out: the data do not determine them."""
    x = np.asarray(x, dtype=float)
    X = x[skip:]
    n, d = X.shape
    rows = n - lags
    if rows < d * lags + 2:
        raise ValueError(f"{n} beat-start samples after skipping {skip}: too few to fit a "
                         f"{lags}-beat recursion of {d} states (need {d * lags + 2 + lags})")
    lhs = np.hstack([X[lags - 1 - l: n - 1 - l] for l in range(lags)] + [np.ones((rows, 1))])
    rhs = X[lags:]
    scale = np.abs(X).max(axis=0)
    scale[scale == 0.0] = 1.0
    lhs_s = lhs.copy()
    for l in range(lags):
        lhs_s[:, l * d:(l + 1) * d] /= scale
    coef, *_ = np.linalg.lstsq(lhs_s, rhs / scale, rcond=1e-10)
    misfit = lhs_s @ coef - rhs / scale
    residual = float(np.sqrt(np.mean(misfit**2)) / max(np.sqrt(np.mean((rhs / scale)**2)),
                                                        1e-300))
    # back to unscaled blocks: x_{k+1} = sum_l Phi_l x_{k-l} + b
    blocks = [(np.diag(scale) @ coef[l * d:(l + 1) * d].T @ np.diag(1.0 / scale))
              for l in range(lags)]
    C = np.zeros((d * lags, d * lags))
    C[:d, :] = np.hstack(blocks)
    if lags > 1:
        C[d:, :-d] = np.eye(d * (lags - 1))
    mu, vec = np.linalg.eig(C)
    # each mode's share of the response: the data less the recursion's fixed
    # point fitted (least squares) by the modes' own time series
    # a_i v_i mu_i^k; a mode the data hardly hold is not determined by them
    b = np.diag(scale) @ coef[-1]
    fixed = np.linalg.lstsq(np.eye(d) - sum(blocks), b, rcond=None)[0]
    Z = (X[lags - 1:] - fixed) / scale  # the first block of z_k, k = 0 .. rows
    k = np.arange(Z.shape[0])[:, None]
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        powers = mu[None, :] ** k
        G = (powers[:, None, :] * (vec[:d] / scale[:, None])[None, :, :]).reshape(-1, mu.size)
        ok = np.all(np.isfinite(G), axis=0)
        amp = np.zeros(mu.size, dtype=complex)
        amp[ok] = np.linalg.lstsq(G[:, ok], Z.reshape(-1).astype(complex), rcond=None)[0]
        part = np.where(ok, np.linalg.norm(G * amp[None, :], axis=0), 0.0)
    share = part / max(float(np.linalg.norm(Z)), 1e-300)
    keep = (np.abs(mu) > 1e-8) & (share >= min_share)
    lam = np.log(mu[keep].astype(complex))
    lam = lam[np.argsort(-lam.real, kind="stable")]
    osc = lam[np.abs(lam.imag) > 1e-9]
    if osc.size:
        top = osc[np.argmax(osc.real)]
        growth, period = float(top.real), float(2.0 * math.pi / abs(top.imag))
    else:
        growth, period = float(lam.real.max()) if lam.size else float("nan"), None
    dominant = float(lam.real.max()) if lam.size else float("nan")
    return FlightFit(eigenvalues=lam, growth_rate=growth, period=period, dominant=dominant,
                     beats=(skip, skip + n - 1), lags=lags, residual=residual)


def within_beat_amplitude(x: np.ndarray, steps_per_beat: int) -> np.ndarray:
    """Median over the beats of the within-beat peak-to-peak excursion of each
    column of ``x`` (shape (n_beats · steps_per_beat + 1, m), sampled at
    every step from a beat start) about the straight line joining the beat's
    start and end values: the oscillation the cycle-averaged model ignores."""
    x = np.asarray(x, dtype=float)
    n = (x.shape[0] - 1) // steps_per_beat
    if n < 1:
        return np.full(x.shape[1], np.nan)
    s = np.linspace(0.0, 1.0, steps_per_beat + 1)[:, None]
    out = []
    for k in range(n):
        seg = x[k * steps_per_beat:(k + 1) * steps_per_beat + 1]
        line = seg[0] + (seg[-1] - seg[0]) * s
        dev = seg - line
        out.append(dev.max(axis=0) - dev.min(axis=0))
    return np.median(np.array(out), axis=0)
