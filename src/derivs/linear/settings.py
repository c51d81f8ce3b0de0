"""Parameters of the linear analysis (:class:`AnalysisSettings`), with the
study's values as defaults: the poles of the designs, the LQR weights, the
disturbance and length of the responses, the tolerances of the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from derivs.problem import CONTROLS, STATES

__all__ = ["AnalysisSettings"]


def _as_poles(values: Any, what: str) -> tuple[complex, ...]:
    out = []
    for v in values:
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                raise ValueError(f"{what}: a pole given as a pair must be [re, im], got {v!r}")
            v = complex(v[0], v[1])
        out.append(complex(v))
    if not all(math.isfinite(p.real) and math.isfinite(p.imag) for p in out):
        raise ValueError(f"{what}: poles must be finite")
    # A real gain matrix places only a set closed under conjugation.
    rest = sorted(out, key=lambda p: (p.real, p.imag))
    conj = sorted((p.conjugate() for p in out), key=lambda p: (p.real, p.imag))
    if not np.allclose(rest, conj, rtol=1e-12, atol=1e-14):
        raise ValueError(f"{what}: complex poles must come in conjugate pairs, got {out}")
    return tuple(out)


@dataclass(frozen=True)
class AnalysisSettings:
    """Parameters of the linear analysis, with the study's values as defaults.

    Attributes
    ----------
    vertical_pole : float
        Pole of the decoupled vertical equation (δw⁺ fed to ΔΦ or Δα1),
        per wing beat.  Default −0.14 (half-time ≈ 5 wing beats).
    longitudinal_poles : tuple of complex
        The three poles of the u–q–θ subsystem (δu⁺, δq⁺, δθ fed to Δφ̄ or
        Δα2).  Default −0.14 ± 0.144i, −0.14 (the published ones).  Pairs
        ``[re, im]`` are accepted.
    full_state_poles : tuple of complex or None
        Poles for the general full-state placement; ``None`` takes
        ``longitudinal_poles`` plus ``vertical_pole``.  A pole may repeat at
        most rank(B) times (the input matrix is column-compressed first, so
        the hoverfly's rank-3 B takes the repeated −0.14 as it is).
    full_state_controls : tuple of str
        Controls used by the full-state placement and the LQR design.
        Default: all four.
    lqr_Q : tuple of float
        Diagonal of the LQR state weight, one per state (δu⁺, δw⁺, δq⁺, δθ).
        Default all 1: the states are all of order one in their units
        (U, 1/t_w, rad) for the small disturbances considered.
    lqr_R : tuple of float or None
        Diagonal of the LQR control weight, one per ``full_state_controls``
        entry; ``None`` (default) weights every control (rad) by 1.
    disturbance : tuple of float
        Initial state of the responses, x(0) = [δu⁺, δw⁺, δq⁺, δθ].
        Default δu⁺ = 0.01 (a forward gust of 1 % of U), which excites every
        mode of the hoverfly.
    duration : float
        Length of the responses in wing beats (default 60: six doublings of
        the hoverfly's unstable mode, twelve halvings of the designed one).
    samples : int
        Number of instants of the responses, including t = 0 (default 601).
    rank_rtol : float
        Relative tolerance of the numerical rank tests (Kalman and PBH):
        a singular value counts when above ``rank_rtol`` times the largest.
    authority_threshold : float
        A control "moves" a mode when its modal input is at least this
        fraction of the strongest control's input to that mode (default
        0.05).  The effective per-mode controllability test uses it; 0 gives
        the strict mathematical test.
    """

    vertical_pole: float = -0.14
    longitudinal_poles: tuple[complex, ...] = (-0.14 + 0.144j, -0.14 - 0.144j, -0.14 + 0j)
    full_state_poles: tuple[complex, ...] | None = None
    full_state_controls: tuple[str, ...] = CONTROLS
    lqr_Q: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    lqr_R: tuple[float, ...] | None = None
    disturbance: tuple[float, ...] = (0.01, 0.0, 0.0, 0.0)
    duration: float = 60.0
    samples: int = 601
    rank_rtol: float = 1e-8
    authority_threshold: float = 0.05

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # normalise the frozen fields once
        if not math.isfinite(self.vertical_pole):
            raise ValueError("vertical_pole must be finite")
        set_(self, "vertical_pole", float(self.vertical_pole))
        lp = _as_poles(self.longitudinal_poles, "longitudinal_poles")
        if len(lp) != 3:
            raise ValueError(f"longitudinal_poles: need 3 poles (u, q, theta), got {len(lp)}")
        set_(self, "longitudinal_poles", lp)
        if self.full_state_poles is not None:
            fp = _as_poles(self.full_state_poles, "full_state_poles")
            if len(fp) != len(STATES):
                raise ValueError(f"full_state_poles: need {len(STATES)} poles, got {len(fp)}")
            set_(self, "full_state_poles", fp)
        ctl = tuple(self.full_state_controls)
        unknown = [c for c in ctl if c not in CONTROLS]
        if not ctl or unknown or len(set(ctl)) != len(ctl):
            raise ValueError(
                f"full_state_controls: need distinct names out of {', '.join(CONTROLS)}, "
                f"got {ctl}"
            )
        set_(self, "full_state_controls", ctl)
        q = tuple(float(v) for v in self.lqr_Q)
        if len(q) != len(STATES) or not all(math.isfinite(v) and v >= 0 for v in q):
            raise ValueError(f"lqr_Q: need {len(STATES)} finite weights >= 0, got {q}")
        set_(self, "lqr_Q", q)
        if self.lqr_R is not None:
            r = tuple(float(v) for v in self.lqr_R)
            if len(r) != len(ctl) or not all(math.isfinite(v) and v > 0 for v in r):
                raise ValueError(
                    f"lqr_R: need {len(ctl)} finite weights > 0 (one per full_state_controls "
                    f"entry), got {r}"
                )
            set_(self, "lqr_R", r)
        d = tuple(float(v) for v in self.disturbance)
        if len(d) != len(STATES) or not all(math.isfinite(v) for v in d):
            raise ValueError(f"disturbance: need {len(STATES)} finite values, got {d}")
        set_(self, "disturbance", d)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be > 0 wing beats, got {self.duration}")
        if int(self.samples) != self.samples or self.samples < 2:
            raise ValueError(f"samples must be an integer >= 2, got {self.samples}")
        set_(self, "samples", int(self.samples))
        if not 0 < self.rank_rtol < 1:
            raise ValueError(f"rank_rtol must lie in (0, 1), got {self.rank_rtol}")
        if not 0 <= self.authority_threshold < 1:
            raise ValueError(
                f"authority_threshold must lie in [0, 1), got {self.authority_threshold}"
            )

    @property
    def placement_poles(self) -> tuple[complex, ...]:
        """The poles the full-state placement uses."""
        if self.full_state_poles is not None:
            return self.full_state_poles
        return self.longitudinal_poles + (complex(self.vertical_pole),)

    @property
    def lqr_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """The LQR weight matrices (Q, R)."""
        r = self.lqr_R if self.lqr_R is not None else (1.0,) * len(self.full_state_controls)
        return np.diag(self.lqr_Q), np.diag(r)

    def to_dict(self) -> dict[str, Any]:
        """Plain types only (complex poles as ``[re, im]``); inverse of :meth:`from_dict`."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_poles") and v is not None:
                v = [[p.real, p.imag] for p in v]
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AnalysisSettings":
        """Settings from plain values (as :meth:`to_dict` writes them)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown analysis setting(s): {', '.join(unknown)}")
        vals = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        return cls(**vals)
