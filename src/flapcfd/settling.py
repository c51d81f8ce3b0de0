"""The periodic limit of a sequence of per-beat means, with an error estimate.

A run started from another flow approaches its periodic state beat by beat:
its cycle means m_1, m_2, ... drift towards a limit L.  This module models
that approach from the last beats (:data:`WINDOW`, default 4) and says
where the sequence is going and how well that is known
(:func:`estimate_limit`), and whether the *response* — the limit minus a
reference, e.g. the equilibrium's means — is settled to a relative
tolerance with an absolute floor (:func:`settled`).  It is pure numpy, knows
nothing of runs, and is used by :class:`flapcfd.solver.run.SettledResponse`
(when a run stops) and by ``derivs`` (what a run's value and error bar are).

The model (docs/pipeline.md, "When a run ends").  With d_i = m_{i+1} − m_i
the changes over the window and q_i = d_{i+1}/d_i their ratios:

- **constant**: every change is zero (to 1e-13 of the values' size): the
  last value, error the largest change;
- **geometric**: at least two ratios, all of one sign, all below
  :data:`MAX_RATIO` (0.9) in size, the last two within :data:`RATIO_TOL`
  (0.15) of each other: m_n → L = m_last + d_last q/(1 − q) with q the last
  ratio (Aitken's Δ² on the last three beats).  Its error is the largest
  change of that tail when q is off by its spread s = max(|q_last −
  q_prev|, :data:`RATIO_FLOOR`): the tail with ratio q − s, and the tail with
  ratios that start at q + s and, if they were rising, go on rising by as
  much every beat (up to :data:`RATIO_CAP`) — an approach slower than
  geometric (1/n) has rising ratios;
- **oscillation** (from :data:`OSC_MIN_BEATS` beats on, where the
  geometric model does not hold): a damped oscillation about the limit,
  m_{i+2} − L = a (m_{i+1} − L) + b (m_i − L), fitted by least squares
  to the last :data:`OSC_WINDOW` beats (the linear prediction of Prony's
  method: m_{i+2} = a m_{i+1} + b m_i + c, L = c/(1 − a − b)).  It is
  taken where the two roots of z² = a z + b are a complex pair of modulus
  at most :data:`RATIO_CAP` whose period fits in the window.  Its error is
  the larger of three standard errors of L (the fit's residuals through
  its covariance) and twice the largest change of L when the window is
  shortened by two and by four beats (the model's own uncertainty: a
  slower component the model does not hold moves L with the window, and
  the limit lies beyond the shortest window's value); the response of a body
  pitching at constant q, whose wake is swept round the body, approaches
  its limit this way (docs/pipeline.md);
- **last** (otherwise): the last value.  Changes of one sign: the error is
  the tail of a geometric approach at the largest ratio seen, at least
  :data:`MAX_RATIO` and at most :data:`RATIO_CAP` (9 to 19 times the last
  change); changes of both signs (an oscillation, noise): twice the largest
  change of the window.  With one beat the error is infinite.

The error is meant as a bound, not a standard deviation; the tests
(tests/test_settling.py) check that it bounds the true error for geometric
approaches (ratios −0.8 to 0.85), for 1/n up to beat 16, for alternating,
damped oscillating (periods 5–12 beats, moduli 0.8–0.93, with a second
slower component and noise) and constant sequences.  No rule on a few beats bounds every sequence:
an approach as slow as 1/√n, or 1/n far out, is underestimated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "WINDOW",
    "MAX_RATIO",
    "RATIO_TOL",
    "RATIO_FLOOR",
    "RATIO_CAP",
    "OSC_MIN_BEATS",
    "OSC_WINDOW",
    "LimitEstimate",
    "ResponseTarget",
    "estimate_limit",
    "settled",
    "tolerance",
]

#: Beats the model looks at (the last ones): three changes, two ratios.
WINDOW = 4
#: Largest ratio of successive changes for which the limit is extrapolated.
MAX_RATIO = 0.9
#: Largest difference of the last two ratios that counts as consistent.
RATIO_TOL = 0.15
#: Smallest ratio uncertainty assumed in a geometric extrapolation.
RATIO_FLOOR = 0.02
#: Largest ratio the error estimates assume (a tail of at most 19 changes).
RATIO_CAP = 0.95

#: Fewest beats before the damped-oscillation model is tried.
OSC_MIN_BEATS = 12
#: Beats the damped-oscillation model is fitted to (the last ones): at
#: least 1.5 periods of the q series' 9-13-beat swings (docs/pipeline.md).
OSC_WINDOW = 20

#: Changes below this fraction of the values' size count as zero.
_ZERO = 1e-13


@dataclass(frozen=True)
class LimitEstimate:
    """Where a sequence of per-beat means is going.

    Attributes
    ----------
    value : float
        The estimated limit: the extrapolated one (``method ==
        "geometric"``) or the last value.
    error : float
        Estimated bound of ``|value − limit|`` (``inf`` with a single beat).
    method : str
        ``"geometric"``, ``"oscillation"``, ``"last"`` or ``"constant"``
        (see the module doc).
    ratio : float
        The last ratio of successive changes (``nan`` when there is none);
        with ``"oscillation"`` the modulus of the fitted roots (the decay
        of the oscillation per beat).
    last : float
        The last value of the sequence.
    beats : int
        Length of the sequence.
    """

    value: float
    error: float
    method: str
    ratio: float
    last: float
    beats: int


@dataclass(frozen=True)
class ResponseTarget:
    """What a run's response is judged against: the ``reference`` (X⁺, Z⁺,
    M⁺) it is measured from, the relative tolerance ``rtol`` and the
    absolute floor ``atol`` (:func:`settled`).  Plain data, so that it
    travels to other processes."""

    reference: tuple[float, float, float]
    rtol: float
    atol: float


def _tail(d: float, q0: float, rise: float, cap: float) -> float:
    """d (q_1 + q_1 q_2 + ...) with q_j = min(q0 + (j − 1) rise, cap)."""
    total, term = 0.0, d
    for j in range(10000):
        term *= min(q0 + j * rise, cap)
        total += term
        if abs(term) <= 1e-16 * abs(d) or term == 0.0:
            break
    return total


def _geometric_tail(d: float, q: float) -> float:
    return d * q / (1.0 - q)


def _prony(s: np.ndarray) -> tuple[float, float, complex] | None:
    """Fit m_{i+2} = a m_{i+1} + b m_i + c to ``s``: (L, standard error of
    L, a root), or ``None`` where the system is singular or 1 − a − b
    vanishes."""
    A = np.column_stack([s[1:-1], s[:-2], np.ones(s.size - 2)])
    rhs = s[2:]
    try:
        ata_inv = np.linalg.inv(A.T @ A)
    except np.linalg.LinAlgError:
        return None
    a, b, c = ata_inv @ (A.T @ rhs)
    den = 1.0 - a - b
    if not math.isfinite(den) or abs(den) < 1e-12:
        return None
    L = c / den
    r = rhs - A @ np.array([a, b, c])
    s2 = float(r @ r) / max(rhs.size - 3, 1)
    g = np.array([L / den, L / den, 1.0 / den])
    var = float(g @ ata_inv @ g) * s2
    root = complex(0.5 * a, 0.5 * math.sqrt(-(a * a + 4.0 * b))) if a * a + 4.0 * b < 0 \
        else complex(0.5 * (a + math.copysign(math.sqrt(a * a + 4.0 * b), a)), 0.0)
    return float(L), math.sqrt(max(var, 0.0)), root


def _oscillation(s: np.ndarray) -> tuple[float, float, float] | None:
    """The damped-oscillation model on the last :data:`OSC_WINDOW` beats of
    ``s`` (at least :data:`OSC_MIN_BEATS`): (limit, error, modulus), or
    ``None`` where it does not hold."""
    if s.size < OSC_MIN_BEATS:
        return None
    k = min(s.size, OSC_WINDOW)
    fit = _prony(s[-k:])
    if fit is None:
        return None
    L, se, root = fit
    rho, theta = abs(root), abs(math.atan2(root.imag, root.real))
    if root.imag == 0.0 or rho > RATIO_CAP or theta * k < 2.0 * math.pi * (1.0 - 1e-9):
        return None
    shorter = [_prony(s[-m:]) for m in (k - 2, k - 4)]
    if any(f is None for f in shorter):
        return None
    spread = max(abs(f[0] - L) for f in shorter)
    return L, max(3.0 * se, 2.0 * spread), rho


def estimate_limit(values: Sequence[float] | np.ndarray, window: int = WINDOW,
                   max_ratio: float = MAX_RATIO, ratio_tol: float = RATIO_TOL) -> LimitEstimate:
    """Estimate the limit of a sequence of per-beat means and its error.

    Parameters
    ----------
    values
        One mean per completed beat, oldest first (at least one).
    window
        How many of the last beats the model looks at (>= 3).
    max_ratio
        Largest ratio of successive changes that is extrapolated (< 1).
    ratio_tol
        Largest difference of the last two ratios that counts as consistent.

    Returns
    -------
    LimitEstimate
    """
    s = np.asarray(values, dtype=float).ravel()
    if s.size == 0:
        raise ValueError("estimate_limit needs at least one value")
    if window < 3:
        raise ValueError(f"window = {window}: needs at least 3 beats")
    if not 0.0 < max_ratio < 1.0:
        raise ValueError(f"max_ratio = {max_ratio}: must lie in (0, 1)")
    n = int(s.size)
    full = s
    s = s[-window:]
    last = float(s[-1])
    if s.size < 2:
        return LimitEstimate(last, math.inf, "last", math.nan, last, n)
    d = np.diff(s)
    size = float(np.max(np.abs(s)))
    if np.all(np.abs(d) <= _ZERO * size):
        return LimitEstimate(last, float(np.max(np.abs(d))), "constant", math.nan, last, n)
    dl = float(d[-1])
    q = d[1:] / d[:-1] if d.size >= 2 and np.all(d[:-1] != 0.0) else np.zeros(0)
    ratio = float(q[-1]) if q.size else math.nan
    one_sign = bool(q.size) and (bool(np.all(q > 0)) or bool(np.all(q < 0)))
    if (q.size >= 2 and one_sign and bool(np.all(np.abs(q) < max_ratio))
            and abs(q[-1] - q[-2]) <= ratio_tol):
        qq = float(q[-1])
        spread = max(abs(float(q[-1] - q[-2])), RATIO_FLOOR)
        tail = _geometric_tail(dl, qq)
        if qq > 0:
            rise = max(float(q[-1] - q[-2]), 0.0)
            hi = _tail(dl, min(qq + spread, RATIO_CAP), rise, RATIO_CAP)
            lo = _geometric_tail(dl, max(qq - spread, 0.0))
        else:
            hi = _geometric_tail(dl, max(qq - spread, -RATIO_CAP))
            lo = _geometric_tail(dl, min(qq + spread, 0.0))
        error = max(abs(hi - tail), abs(tail - lo))
        return LimitEstimate(last + tail, error, "geometric", qq, last, n)
    osc = _oscillation(full)
    if osc is not None:
        return LimitEstimate(osc[0], osc[1], "oscillation", osc[2], last, n)
    if np.all(d > 0) or np.all(d < 0):
        qh = min(max(float(np.max(q)) if q.size else 0.0, max_ratio), RATIO_CAP)
        return LimitEstimate(last, abs(_geometric_tail(dl, qh)), "last", ratio, last, n)
    return LimitEstimate(last, 2.0 * float(np.max(np.abs(d))), "last", ratio, last, n)


def tolerance(response: float, rtol: float, atol: float) -> float:
    """The accepted error of a response: ``max(rtol |response|, atol)``."""
    return max(rtol * abs(response), atol)


def settled(estimates: Sequence[LimitEstimate], reference: Sequence[float], rtol: float,
            atol: float) -> bool:
    """Whether every response ``estimate.value − reference`` is known to
    its tolerance: ``error <= max(rtol |response|, atol)`` for each."""
    if len(estimates) != len(reference):
        raise ValueError("one reference value per estimate")
    return all(e.error <= tolerance(e.value - r, rtol, atol)
               for e, r in zip(estimates, reference))
