"""Eigenvalues and natural modes of A (:class:`Mode`, :func:`eigen_modes`):
kind, stability, period and time to double or half, eigenvectors relative
to δθ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from derivs.problem import STATES

__all__ = ["Mode", "eigen_modes"]


@dataclass(frozen=True)
class Mode:
    """One natural mode (eigenvalue and eigenvector of A).

    Attributes
    ----------
    index : int
        1-based position in the ordering of :func:`eigen_modes`.
    eigenvalue : complex
        Per wing beat.
    kind : str
        ``"oscillatory"`` (complex), ``"subsidence"`` (real, negative) or
        ``"divergence"`` (real, zero or positive).
    stable : bool
        Re λ < 0.
    period, time_to_double, time_to_half : float or None
        In wing beats: 2π/|Im λ| for oscillatory modes; ln 2/Re λ when
        Re λ > 0; ln 2/|Re λ| when Re λ < 0; ``None`` where not applicable.
    wingbeat_frequency_hz : float
        For the values in seconds (``period_s`` ...).
    eigenvector : ndarray, complex, shape (4,)
        As numpy.linalg.eig returns it (unit 2-norm); the partner of a
        complex pair holds the exact conjugate.
    reference : int
        State index the eigenvector is made relative to in :attr:`relative`:
        δθ (3), unless δθ does not take part in the mode (|η_θ| below 1e-8
        of the largest component), then the largest component.
    """

    index: int
    eigenvalue: complex
    kind: str
    stable: bool
    period: float | None
    time_to_double: float | None
    time_to_half: float | None
    wingbeat_frequency_hz: float
    eigenvector: np.ndarray
    reference: int

    @property
    def period_s(self) -> float | None:
        """Period in seconds."""
        return None if self.period is None else self.period / self.wingbeat_frequency_hz

    @property
    def time_to_double_s(self) -> float | None:
        """Time to double in seconds."""
        t = self.time_to_double
        return None if t is None else t / self.wingbeat_frequency_hz

    @property
    def time_to_half_s(self) -> float | None:
        """Time to half in seconds."""
        t = self.time_to_half
        return None if t is None else t / self.wingbeat_frequency_hz

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency ω_n = |λ|, radians per wing beat."""
        return float(abs(self.eigenvalue))

    @property
    def natural_frequency_hz(self) -> float:
        """ω_n in Hz (cycles per second): |λ| n / 2π."""
        return self.natural_frequency * self.wingbeat_frequency_hz / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """ζ = −Re λ / |λ|: between 0 and 1 for a stable oscillation, negative
        for an unstable one, ±1 for a real mode (``nan`` for λ = 0)."""
        w = abs(self.eigenvalue)
        return float(-self.eigenvalue.real / w) if w > 0 else math.nan

    @property
    def relative(self) -> np.ndarray:
        """Eigenvector divided by its :attr:`reference` component (δθ)."""
        return self.eigenvector / self.eigenvector[self.reference]

    @property
    def magnitude(self) -> np.ndarray:
        """Magnitudes of :attr:`relative`."""
        return np.abs(self.relative)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phases of :attr:`relative` in degrees, in (−180, 180]."""
        ph = np.degrees(np.angle(self.relative))
        return np.where(ph <= -180.0, ph + 360.0, ph) + 0.0  # + 0.0: no "-0" phases

    def summary(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "index": self.index,
            "kind": self.kind,
            "stable": self.stable,
            "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
            "period": self.period,
            "time_to_double": self.time_to_double,
            "time_to_half": self.time_to_half,
            "period_s": self.period_s,
            "time_to_double_s": self.time_to_double_s,
            "time_to_half_s": self.time_to_half_s,
            "eigenvector_reference": STATES[self.reference],
            "eigenvector": {
                s: {"magnitude": float(mag), "phase_deg": float(ph)}
                for s, mag, ph in zip(STATES, self.magnitude, self.phase_deg)
            },
        }


def _classify(lam: complex) -> tuple[str, bool, float | None, float | None, float | None]:
    re, im = lam.real, lam.imag
    kind = "oscillatory" if im != 0 else ("subsidence" if re < 0 else "divergence")
    period = 2 * math.pi / abs(im) if im != 0 else None
    double = math.log(2) / re if re > 0 else None
    half = math.log(2) / -re if re < 0 else None
    return kind, re < 0, period, double, half


def eigen_modes(A: np.ndarray, wingbeat_frequency_hz: float) -> tuple[Mode, ...]:
    """Eigenvalues and eigenvectors of A as :class:`Mode` objects, ordered.

    Order: complex pairs first (by decreasing real part; within a pair the
    positive imaginary part first), then real eigenvalues by decreasing
    magnitude.  For the hoverfly this is the paper's λ1,2 (oscillatory),
    λ3 (fast subsidence), λ4 (slow subsidence).  numpy returns the
    eigenvalues of a real matrix with exactly conjugate pairs and exactly
    zero imaginary parts for the real ones, which the classification uses.
    """
    w, V = np.linalg.eig(np.asarray(A, dtype=float))
    w = w.astype(complex)
    V = V.astype(complex)
    upper = sorted(np.flatnonzero(w.imag > 0), key=lambda i: (-w[i].real, -w[i].imag))
    real = sorted(np.flatnonzero(w.imag == 0), key=lambda i: -abs(w[i].real))
    ordered: list[tuple[complex, np.ndarray]] = []
    for i in upper:
        ordered.append((complex(w[i]), V[:, i]))
        ordered.append((complex(w[i]).conjugate(), V[:, i].conj()))
    ordered += [(complex(w[i].real, 0.0), V[:, i].real.astype(complex)) for i in real]
    modes = []
    for k, (lam, vec) in enumerate(ordered):
        kind, stable, period, double, half = _classify(lam)
        theta = STATES.index("theta")
        ref = theta if abs(vec[theta]) > 1e-8 * np.max(np.abs(vec)) else int(np.argmax(np.abs(vec)))
        modes.append(
            Mode(
                index=k + 1, eigenvalue=lam, kind=kind, stable=stable, period=period,
                time_to_double=double, time_to_half=half,
                wingbeat_frequency_hz=wingbeat_frequency_hz, eigenvector=vec, reference=ref,
            )
        )
    return tuple(modes)
