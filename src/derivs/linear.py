"""Linear longitudinal flight dynamics of a hovering insect (SPEC §10).

State x = [δu⁺, δw⁺, δq⁺, δθ], controls c = [ΔΦ, Δα1, Δφ̄, Δα2], time in
wing beats: ẋ = A x + B c.  From a :class:`~derivs.derivset.DerivativeSet`
this module computes

- A and B (:class:`LinearModel`);
- eigenvalues and modes (:class:`Mode`): kind, stability, period and time to
  double or half, eigenvectors relative to δθ;
- the modal decomposition x = M ξ (:class:`ModalDecomposition`) with the
  modal control matrix and which control moves which mode;
- controllability of every non-empty subset of the controls
  (:class:`Controllability`);
- the study's decoupled stabilization for four control pairs, general
  full-state pole placement and LQR (:class:`Design`), each with the
  closed-loop eigenvalues of the full coupled 4-state system;
- open- and closed-loop responses to an initial disturbance
  (:class:`Response`).

:func:`analyze` does all of it and returns a :class:`LinearAnalysis`, which
writes itself to JSON and HDF5 (``docs/hdf5-schema.md``).  The functions are
pure: no files are touched except by the ``write_h5`` methods and
:func:`write_results`.

Sign convention of gains: the controls are c = K x (not −K x), as in the
paper's ΔΦ = k1 δw⁺ and Δφ̄ = k2 δu⁺ + k3 δq⁺ + k4 δθ; the closed loop is
ẋ = (A + B K) x.  K always has one row per control of :data:`CONTROLS`
(rows of unused controls are zero) and one column per state.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import scipy.linalg

from flapcfd.io.provenance import h5_text, stamp

from derivs import __version__
from derivs.derivset import CONTROL_SUFFIX, DerivativeSet

__all__ = [
    "STATES",
    "CONTROLS",
    "DECOUPLED_PAIRS",
    "AnalysisSettings",
    "LinearModel",
    "Mode",
    "ModalDecomposition",
    "Controllability",
    "Design",
    "DesignError",
    "Response",
    "LinearAnalysis",
    "system_matrices",
    "eigen_modes",
    "modal_decomposition",
    "modal_authority",
    "controllability",
    "place",
    "decoupled_design",
    "placement_design",
    "lqr_design",
    "response",
    "analyze",
    "write_results",
    "stored_settings",
]

#: State names (δu⁺, δw⁺, δq⁺, δθ) and their order in x.
STATES = ("u", "w", "q", "theta")
#: Control names (ΔΦ, Δα1, Δφ̄, Δα2) and their order in c.
CONTROLS = ("Phi", "alpha1", "phi_bar", "alpha2")
#: The study's decoupled design: a vertical control (fed δw⁺) with a
#: longitudinal one (fed δu⁺, δq⁺, δθ).  The first pair is the paper's.
DECOUPLED_PAIRS = (
    ("Phi", "phi_bar"),
    ("alpha1", "phi_bar"),
    ("Phi", "alpha2"),
    ("alpha1", "alpha2"),
)
_W = STATES.index("w")
_LONGITUDINAL = tuple(STATES.index(s) for s in ("u", "q", "theta"))


class DesignError(ValueError):
    """A stabilization design that cannot be made (uncontrollable subsystem,
    poles that cannot be placed, no stabilizing Riccati solution)."""


# --------------------------------------------------------------------------- settings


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


# --------------------------------------------------------------------------- model


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B c in wing-beat time (SPEC §10).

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
    """A and B of SPEC §10 from the derivatives and m⁺, Iy⁺, g⁺.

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


# --------------------------------------------------------------------------- modes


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


# --------------------------------------------------------------------------- modal form


@dataclass(frozen=True)
class ModalDecomposition:
    """x = M ξ, ξ̇ = A_nn ξ + B_n c (SPEC §10).

    Attributes
    ----------
    M : ndarray, shape (4, 4)
        Real modal matrix.  Column i belongs to mode i (in the order of
        :func:`eigen_modes`): a complex pair (η, η̄) gives the columns
        2 Re η, 2 Im η; a real mode its eigenvector.  For the hoverfly this
        is the paper's M = [2 Re η1, 2 Im η1, η3, η4].
    A_nn : ndarray, shape (4, 4)
        M⁻¹ A M: real block-diagonal, a block [[σ, ω], [−ω, σ]] for each
        pair λ = σ ± iω, the eigenvalue on the diagonal for a real mode.
    B_n : ndarray, shape (4, 4) or None
        M⁻¹ B: row i is the input of every control to modal coordinate ξ_i.
    authority : ndarray, shape (4 modes, 4 controls) or None
        :func:`modal_authority`: how strongly each control moves each mode,
        relative to the strongest control of that mode.
    moves : ndarray of bool, same shape, or None
        ``authority >= settings.authority_threshold``.
    """

    M: np.ndarray
    A_nn: np.ndarray
    B_n: np.ndarray | None
    authority: np.ndarray | None
    moves: np.ndarray | None


def modal_authority(modes: tuple[Mode, ...], B: np.ndarray) -> np.ndarray:
    """Relative modal input |wᵢᴴ bⱼ| / maxⱼ |wᵢᴴ bⱼ| of control j to mode i.

    wᵢ are the left eigenvectors (rows of V⁻¹).  This is the PBH eigenvector
    test made graded: mode i is uncontrollable from control j exactly when
    wᵢᴴ bⱼ = 0.  Dividing by the strongest control of the same mode makes the
    number independent of how the eigenvectors are scaled.  A mode that no
    control moves gets a row of zeros.
    """
    V = np.column_stack([m.eigenvector for m in modes])
    inputs = np.abs(np.linalg.solve(V, B))
    top = inputs.max(axis=1, keepdims=True)
    return np.divide(inputs, top, out=np.zeros_like(inputs), where=top > 0)


def modal_decomposition(
    model: LinearModel, modes: tuple[Mode, ...], threshold: float = 0.05
) -> ModalDecomposition:
    """The real modal form of ``model`` from its ordered ``modes``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When A is defective (the eigenvectors do not span the state space).
    """
    cols = []
    for mode in modes:
        v = mode.eigenvector
        if mode.eigenvalue.imag > 0:
            cols.append(2 * v.real)
        elif mode.eigenvalue.imag < 0:
            cols.append(2 * v.conj().imag)  # the partner stores conj(η): 2 Im η
        else:
            cols.append(v.real)
    M = np.column_stack(cols)
    if np.linalg.cond(M) > 1e12:
        raise np.linalg.LinAlgError("A is defective: the eigenvectors do not span the state space")
    A_nn = np.linalg.solve(M, model.A @ M)
    if model.B is None:
        return ModalDecomposition(M=M, A_nn=A_nn, B_n=None, authority=None, moves=None)
    authority = modal_authority(modes, model.B)
    return ModalDecomposition(
        M=M, A_nn=A_nn, B_n=np.linalg.solve(M, model.B), authority=authority,
        moves=authority >= threshold,
    )


# --------------------------------------------------------------------------- controllability


@dataclass(frozen=True)
class Controllability:
    """Controllability of every non-empty subset of the controls.

    Attributes
    ----------
    subsets : tuple of tuple of str
        The 15 subsets, by size, then in :data:`CONTROLS` order.
    kalman_rank : ndarray of int
        Numerical rank of [B_S, Â B_S, Â² B_S, Â³ B_S] with Â = A/ρ(A) (the
        scaling keeps the blocks of comparable size; the rank is that of the
        unscaled matrix), counting singular values above ``rank_rtol`` times
        the largest.
    kalman_sigma_ratio : ndarray
        Smallest over largest singular value of that matrix: how far from
        uncontrollable.
    pbh_margin : ndarray, shape (15, 4 modes)
        σ_min / σ_max of [A − λᵢ I, B_S] (strict PBH rank test per mode).
    authority : ndarray, shape (15, 4 modes)
        The strongest :func:`modal_authority` of the subset's controls on
        each mode.
    rank_rtol, authority_threshold : float
        The tolerances used.
    """

    subsets: tuple[tuple[str, ...], ...]
    kalman_rank: np.ndarray
    kalman_sigma_ratio: np.ndarray
    pbh_margin: np.ndarray
    authority: np.ndarray
    rank_rtol: float
    authority_threshold: float

    @property
    def kalman_controllable(self) -> np.ndarray:
        """Full Kalman rank (the strict mathematical test), per subset."""
        return self.kalman_rank == len(STATES)

    @property
    def mode_controllable(self) -> np.ndarray:
        """Per subset and mode: the PBH rank test passes and some control of
        the subset moves the mode (authority ≥ threshold)."""
        return (self.pbh_margin > self.rank_rtol) & (self.authority >= self.authority_threshold)

    @property
    def controllable(self) -> np.ndarray:
        """Per subset: Kalman rank full and every mode effectively controllable."""
        return self.kalman_controllable & self.mode_controllable.all(axis=1)

    @property
    def controllable_subsets(self) -> list[tuple[str, ...]]:
        """The subsets that make the flight controllable (:attr:`controllable`)."""
        return [s for s, ok in zip(self.subsets, self.controllable) if ok]

    @property
    def kalman_controllable_subsets(self) -> list[tuple[str, ...]]:
        """The subsets with full Kalman rank, however weak some mode's input."""
        return [s for s, ok in zip(self.subsets, self.kalman_controllable) if ok]


def _subsets() -> tuple[tuple[str, ...], ...]:
    return tuple(
        s for k in range(1, len(CONTROLS) + 1) for s in itertools.combinations(CONTROLS, k)
    )


def controllability(
    model: LinearModel,
    modes: tuple[Mode, ...],
    rank_rtol: float = 1e-8,
    authority_threshold: float = 0.05,
) -> Controllability:
    """Kalman rank and per-mode PBH tests for all 15 control subsets."""
    A, B = model.A, model.B
    if B is None:
        raise ValueError("controllability needs control derivatives (B)")
    n = len(STATES)
    rho = max(np.max(np.abs(np.linalg.eigvals(A))), np.finfo(float).tiny)
    A_hat = A / rho
    authority = modal_authority(modes, B)
    subsets = _subsets()
    ranks, ratios, margins, auth = [], [], [], []
    for s in subsets:
        Bs = B[:, [CONTROLS.index(c) for c in s]]
        blocks = [Bs]
        for _ in range(n - 1):
            blocks.append(A_hat @ blocks[-1])
        sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
        ranks.append(int(np.sum(sv > rank_rtol * sv[0])) if sv[0] > 0 else 0)
        ratios.append(sv[n - 1] / sv[0] if sv[0] > 0 else 0.0)
        row = []
        for mode in modes:
            svm = np.linalg.svd(
                np.hstack([A - mode.eigenvalue * np.eye(n), Bs]), compute_uv=False
            )
            row.append(svm[n - 1] / svm[0])
        margins.append(row)
        auth.append(authority[:, [CONTROLS.index(c) for c in s]].max(axis=1))
    return Controllability(
        subsets=subsets,
        kalman_rank=np.array(ranks, dtype=int),
        kalman_sigma_ratio=np.array(ratios),
        pbh_margin=np.array(margins),
        authority=np.array(auth),
        rank_rtol=rank_rtol,
        authority_threshold=authority_threshold,
    )


# --------------------------------------------------------------------------- designs


@dataclass(frozen=True)
class Design:
    """A state-feedback law c = K x and its closed loop.

    Attributes
    ----------
    name : str
        ``"Phi+phi_bar"`` etc. for the decoupled designs, ``"placement"``,
        ``"lqr"``.
    kind : str
        ``"decoupled"``, ``"placement"`` or ``"lqr"``.
    controls : tuple of str
        The controls the law uses.
    K : ndarray, shape (4 controls, 4 states)
        Gain matrix, c = K x; zero rows for unused controls.
    gains : dict
        The gains by name.  Decoupled designs: ``k1`` (vertical control per
        δw⁺), ``k2``, ``k3``, ``k4`` (longitudinal control per δu⁺, δq⁺, δθ),
        the paper's names.  Others: ``"<control>/<state>"`` for every entry
        of the used rows.
    gain_meaning : dict
        What each gain multiplies, in words.
    target_poles : ndarray, complex
        The poles asked for (empty for LQR).
    closed_loop_eigenvalues : ndarray, complex
        Eigenvalues of A + B K, the full coupled 4-state system, sorted by
        real part.
    subsystem_eigenvalues : ndarray, complex
        Decoupled designs: eigenvalues of the designed subsystems (u–q–θ
        then w), which equal the target poles; empty otherwise.
    """

    name: str
    kind: str
    controls: tuple[str, ...]
    K: np.ndarray
    gains: dict[str, float]
    gain_meaning: dict[str, str]
    target_poles: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    subsystem_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))

    @property
    def stable(self) -> bool:
        """All closed-loop eigenvalues of the full system in the left half-plane."""
        return bool(np.all(self.closed_loop_eigenvalues.real < 0))

    def summary(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "kind": self.kind,
            "controls": list(self.controls),
            "gains": dict(self.gains),
            "gain_meaning": dict(self.gain_meaning),
            "K": self.K.tolist(),
            "target_poles": _pairs(self.target_poles),
            "closed_loop_eigenvalues": _pairs(self.closed_loop_eigenvalues),
            "subsystem_eigenvalues": _pairs(self.subsystem_eigenvalues),
            "stable": self.stable,
        }


def _sorted_eig(F: np.ndarray) -> np.ndarray:
    """Eigenvalues by real part (equal to 1e-9 counts as equal, so that
    conjugate pairs stay together), then imaginary part."""
    lam = np.linalg.eigvals(F).astype(complex)
    return lam[np.lexsort((lam.imag, np.round(lam.real, 9)))]


def _ackermann(A: np.ndarray, b: np.ndarray, poles: tuple[complex, ...]) -> np.ndarray:
    """Single-input gain k (1, n) with eig(A + b k) = poles (repeated ones too)."""
    n = A.shape[0]
    C = np.column_stack([np.linalg.matrix_power(A, i) @ b for i in range(n)])
    sv = np.linalg.svd(C, compute_uv=False)
    if sv[-1] <= 1e-12 * sv[0]:
        raise DesignError("the subsystem is not controllable from this control")
    coeffs = np.real(np.poly(poles))
    char = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(coeffs))
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return -(np.linalg.solve(C.T, e_n) @ char)[None, :]


def place(A: np.ndarray, B: np.ndarray, poles: tuple[complex, ...]) -> np.ndarray:
    """Gain K (m, n) with eig(A + B K) = ``poles`` (c = K x convention).

    B is first compressed to its column space (B = U Σ Vᵀ, B_r = B V_r),
    because :func:`scipy.signal.place_poles` rejects a rank-deficient B, as
    the hoverfly's is (its δθ row is zero); then K = V_r K_r.  A single
    effective input uses Ackermann's formula, which also places repeated
    poles; more inputs use ``place_poles`` (a pole may repeat at most
    rank(B) times there).

    Raises
    ------
    DesignError
        Uncontrollable, or poles that ``place_poles`` cannot place.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    _, s, Vt = np.linalg.svd(B)
    r = int(np.sum(s > 1e-12 * s[0])) if s.size and s[0] > 0 else 0
    if r == 0:
        raise DesignError("the controls do not act on the system (B = 0)")
    Vr = Vt[:r].T
    Br = B @ Vr
    if r == 1:
        Kr = _ackermann(A, Br[:, 0], poles)
    else:
        import scipy.signal  # here, not at the top: importing it costs a second and more

        try:
            Kr = -scipy.signal.place_poles(A, Br, np.asarray(poles)).gain_matrix
        except ValueError as exc:
            raise DesignError(f"poles cannot be placed: {exc}") from None
    return Vr @ Kr


def decoupled_design(
    model: LinearModel, vertical: str, longitudinal: str, settings: AnalysisSettings
) -> Design:
    """The study's decoupled stabilization with one control pair.

    The vertical equation ẇ = (Z_w/m) w + (Z_c/m) c_v alone gives
    k1 = (λ_v − Z_w/m) / (Z_c/m) for ``settings.vertical_pole``; the u–q–θ
    subsystem (rows and columns u, q, θ of A, the longitudinal control's
    column of B) gets ``settings.longitudinal_poles`` by Ackermann's formula
    (scipy's ``place_poles`` cannot place the repeated −0.14 with one input).
    The gains are computed from the given matrices; the coupling they
    neglect shows in the closed-loop eigenvalues of the full system.

    Parameters
    ----------
    vertical : {"Phi", "alpha1"}
        Control fed with δw⁺.
    longitudinal : {"phi_bar", "alpha2"}
        Control fed with δu⁺, δq⁺, δθ.

    Raises
    ------
    DesignError
        When a subsystem is not controllable from its control.
    """
    A, B = model.A, model.B
    if B is None:
        raise DesignError("a design needs control derivatives (B)")
    jv, jl = CONTROLS.index(vertical), CONTROLS.index(longitudinal)
    bv = B[_W, jv]
    if bv == 0:
        raise DesignError(
            f"{vertical} does not act on the vertical equation (B[w, {vertical}] = 0)"
        )
    k1 = (settings.vertical_pole - A[_W, _W]) / bv
    idx = list(_LONGITUDINAL)
    A3 = A[np.ix_(idx, idx)]
    b3 = B[idx, jl]
    try:
        k = _ackermann(A3, b3, settings.longitudinal_poles)[0]
    except DesignError:
        raise DesignError(
            f"the u-q-theta subsystem is not controllable from {longitudinal}"
        ) from None
    K = np.zeros((len(CONTROLS), len(STATES)))
    K[jv, _W] = k1
    K[jl, idx] = k
    gains = {"k1": float(k1), "k2": float(k[0]), "k3": float(k[1]), "k4": float(k[2])}
    meaning = {
        "k1": f"{vertical} per w+",
        "k2": f"{longitudinal} per u+",
        "k3": f"{longitudinal} per q+",
        "k4": f"{longitudinal} per theta",
    }
    subsystem = np.concatenate(
        [_sorted_eig(A3 + np.outer(b3, k)), [complex(A[_W, _W] + bv * k1)]]
    )
    return Design(
        name=f"{vertical}+{longitudinal}", kind="decoupled", controls=(vertical, longitudinal),
        K=K, gains=gains, gain_meaning=meaning,
        target_poles=np.array(settings.longitudinal_poles + (complex(settings.vertical_pole),)),
        closed_loop_eigenvalues=_sorted_eig(A + B @ K), subsystem_eigenvalues=subsystem,
    )


def _full_gains(K: np.ndarray, controls: tuple[str, ...]) -> tuple[dict, dict]:
    gains, meaning = {}, {}
    for c in controls:
        for s in STATES:
            key = f"{c}/{s}"
            gains[key] = float(K[CONTROLS.index(c), STATES.index(s)])
            meaning[key] = f"{c} per {s if s == 'theta' else s + '+'}"
    return gains, meaning


def placement_design(model: LinearModel, settings: AnalysisSettings) -> Design:
    """Full-state pole placement with ``settings.full_state_controls`` at
    ``settings.placement_poles`` (see :func:`place`)."""
    if model.B is None:
        raise DesignError("a design needs control derivatives (B)")
    ctl = settings.full_state_controls
    cols = [CONTROLS.index(c) for c in ctl]
    K = np.zeros((len(CONTROLS), len(STATES)))
    K[cols, :] = place(model.A, model.B[:, cols], settings.placement_poles)
    gains, meaning = _full_gains(K, ctl)
    return Design(
        name="placement", kind="placement", controls=ctl, K=K, gains=gains,
        gain_meaning=meaning, target_poles=np.array(settings.placement_poles),
        closed_loop_eigenvalues=_sorted_eig(model.A + model.B @ K),
    )


def lqr_design(model: LinearModel, settings: AnalysisSettings) -> Design:
    """Infinite-horizon LQR, minimising ∫ (xᵀQx + cᵀRc) dt with the
    weights of ``settings`` (:func:`scipy.linalg.solve_continuous_are`);
    c = K x with K = −R⁻¹ B_Sᵀ P."""
    if model.B is None:
        raise DesignError("a design needs control derivatives (B)")
    ctl = settings.full_state_controls
    cols = [CONTROLS.index(c) for c in ctl]
    Bs = model.B[:, cols]
    Q, R = settings.lqr_weights
    try:
        P = scipy.linalg.solve_continuous_are(model.A, Bs, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"no stabilizing LQR solution: {exc}") from None
    K = np.zeros((len(CONTROLS), len(STATES)))
    K[cols, :] = -np.linalg.solve(R, Bs.T @ P)
    gains, meaning = _full_gains(K, ctl)
    return Design(
        name="lqr", kind="lqr", controls=ctl, K=K, gains=gains, gain_meaning=meaning,
        target_poles=np.zeros(0, complex),
        closed_loop_eigenvalues=_sorted_eig(model.A + model.B @ K),
    )


# --------------------------------------------------------------------------- responses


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


# --------------------------------------------------------------------------- analysis


@dataclass(frozen=True)
class LinearAnalysis:
    """Everything SPEC §10 asks for, for one derivative set.

    Attributes
    ----------
    name : str
        The derivative set's name.
    settings : AnalysisSettings
    model : LinearModel
    modes : tuple of Mode
    modal : ModalDecomposition or None
        ``None`` when A is defective (see ``notes``).
    controllability : Controllability or None
        ``None`` without control derivatives.
    designs : dict of str to Design
        Decoupled designs by pair name, then ``"placement"`` and ``"lqr"``;
        empty without control derivatives.
    responses : dict of str to Response
        ``"open_loop"`` and one per design.
    notes : tuple of str
        What was left out and why (no control table, infeasible designs).
    """

    name: str
    settings: AnalysisSettings
    model: LinearModel
    modes: tuple[Mode, ...]
    modal: ModalDecomposition | None
    controllability: Controllability | None
    designs: dict[str, Design]
    responses: dict[str, Response]
    notes: tuple[str, ...] = ()

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A in mode order."""
        return np.array([m.eigenvalue for m in self.modes])

    @property
    def eigenvectors(self) -> np.ndarray:
        """Eigenvectors (columns, unit norm) in mode order."""
        return np.column_stack([m.eigenvector for m in self.modes])

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (see ``docs/hdf5-schema.md`` for the meanings)."""
        m = self.model
        out: dict[str, Any] = {
            "name": self.name,
            "states": list(STATES),
            "controls": list(CONTROLS),
            "time_unit": "wing beat",
            "wingbeat_frequency_hz": m.wingbeat_frequency_hz,
            "settings": self.settings.to_dict(),
            "A": m.A.tolist(),
            "B": None if m.B is None else m.B.tolist(),
            "eigenvalues": _pairs(self.eigenvalues),
            "stable": bool(all(mode.stable for mode in self.modes)),
            "modes": [mode.summary() for mode in self.modes],
            "modal_M": None,
            "modal_A": None,
            "modal_B": None,
            "mode_control_authority": None,
            "controllability": None,
            "controllable_subsets": None,
            "kalman_controllable_subsets": None,
            "designs": {k: d.summary() for k, d in self.designs.items()},
            "notes": list(self.notes),
        }
        if self.modal is not None:
            out["modal_M"] = self.modal.M.tolist()
            out["modal_A"] = self.modal.A_nn.tolist()
            if self.modal.B_n is not None:
                out["modal_B"] = self.modal.B_n.tolist()
                out["mode_control_authority"] = self.modal.authority.tolist()
        c = self.controllability
        if c is not None:
            out["controllability"] = [
                {
                    "controls": list(s),
                    "kalman_rank": int(c.kalman_rank[i]),
                    "kalman_sigma_ratio": float(c.kalman_sigma_ratio[i]),
                    "pbh_margin": c.pbh_margin[i].tolist(),
                    "authority": c.authority[i].tolist(),
                    "mode_controllable": c.mode_controllable[i].tolist(),
                    "controllable": bool(c.controllable[i]),
                }
                for i, s in enumerate(c.subsets)
            ]
            out["controllable_subsets"] = [list(s) for s in c.controllable_subsets]
            out["kalman_controllable_subsets"] = [list(s) for s in c.kalman_controllable_subsets]
        return out

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`summary` as JSON text (strict JSON: no NaN or infinity)."""
        return json.dumps(self.summary(), indent=indent, allow_nan=False)

    def write_h5(self, group: h5py.Group) -> None:
        """Write into ``group`` (the ``linear/`` group of a results file)."""
        for key in list(group):
            del group[key]
        m = self.model
        group.attrs["name"] = self.name
        group.attrs["states"] = list(STATES)
        group.attrs["controls"] = list(CONTROLS)
        group.attrs["time_unit"] = "wing beat"
        group.attrs["wingbeat_frequency_hz"] = m.wingbeat_frequency_hz
        group.attrs["settings"] = json.dumps(self.settings.to_dict())
        group.attrs["notes"] = _strs(self.notes)
        _ds(group, "A", m.A, rows=STATES, cols=STATES, units="1/wing beat")
        if m.B is not None:
            _ds(group, "B", m.B, rows=STATES, cols=CONTROLS, units="1/(rad wing beat)")
        group["eigenvalues"] = self.eigenvalues
        group["eigenvalues"].attrs["units"] = "1/wing beat"
        _ds(group, "eigenvectors", self.eigenvectors, rows=STATES, cols=None, units="1")
        g = group.create_group("modes")
        g["index"] = np.array([mode.index for mode in self.modes])
        g["kind"] = np.array([mode.kind for mode in self.modes], dtype=h5py.string_dtype())
        g["stable"] = np.array([mode.stable for mode in self.modes])
        for key in ("period", "time_to_double", "time_to_half"):
            g[key] = np.array([_nan(getattr(mode, key)) for mode in self.modes])
            g[key].attrs["units"] = "wing beats"
            g[key + "_s"] = np.array([_nan(getattr(mode, key + "_s")) for mode in self.modes])
            g[key + "_s"].attrs["units"] = "s"
        g["reference"] = np.array([mode.reference for mode in self.modes])
        _ds(g, "eigenvector_magnitude", np.column_stack([mode.magnitude for mode in self.modes]),
            rows=STATES, cols=None, units="1 (relative to the reference state)")
        _ds(g, "eigenvector_phase_deg", np.column_stack([mode.phase_deg for mode in self.modes]),
            rows=STATES, cols=None, units="deg (relative to the reference state)")
        if self.modal is not None:
            _ds(group, "modal_M", self.modal.M, rows=STATES, cols=None, units="1")
            _ds(group, "modal_A", self.modal.A_nn, rows=None, cols=None, units="1/wing beat")
            if self.modal.B_n is not None:
                _ds(group, "modal_B", self.modal.B_n, rows=None, cols=CONTROLS,
                    units="1/(rad wing beat)")
                _ds(group, "mode_control_authority", self.modal.authority, rows=None,
                    cols=CONTROLS, units="1")
                group["mode_control_authority"].attrs["threshold"] = (
                    self.settings.authority_threshold
                )
        c = self.controllability
        if c is not None:
            g = group.create_group("controllability")
            g["subsets"] = np.array(["+".join(s) for s in c.subsets], dtype=h5py.string_dtype())
            g["kalman_rank"] = c.kalman_rank
            g["kalman_sigma_ratio"] = c.kalman_sigma_ratio
            g["pbh_margin"] = c.pbh_margin
            g["authority"] = c.authority
            g["controllable"] = c.controllable
            g.attrs["rank_rtol"] = c.rank_rtol
            g.attrs["authority_threshold"] = c.authority_threshold
        g = group.create_group("designs")
        g.attrs["order"] = _strs(self.designs)
        for name, d in self.designs.items():
            dg = g.create_group(name)
            dg.attrs["kind"] = d.kind
            dg.attrs["controls"] = list(d.controls)
            dg.attrs["gain_names"] = list(d.gains)
            dg.attrs["gain_meaning"] = [d.gain_meaning[k] for k in d.gains]
            dg["gains"] = np.array(list(d.gains.values()), dtype=float)
            _ds(dg, "K", d.K, rows=CONTROLS, cols=STATES, units="rad per state unit")
            dg["target_poles"] = d.target_poles.astype(complex)
            dg["closed_loop_eigenvalues"] = d.closed_loop_eigenvalues
            dg["subsystem_eigenvalues"] = d.subsystem_eigenvalues.astype(complex)
        g = group.create_group("responses")
        g.attrs["order"] = _strs(self.responses)
        for name, r in self.responses.items():
            rg = g.create_group(name)
            rg["t"] = r.t
            rg["t"].attrs["units"] = "wing beats"
            _ds(rg, "x", r.x, rows=None, cols=STATES, units="u+, w+, q+, rad")
            if r.c is not None:
                _ds(rg, "c", r.c, rows=None, cols=CONTROLS, units="rad")

    @classmethod
    def read_h5(cls, group: h5py.Group) -> "LinearAnalysis":
        """Read what :meth:`write_h5` wrote."""
        n_hz = float(group.attrs["wingbeat_frequency_hz"])
        settings = AnalysisSettings.from_dict(json.loads(h5_text(group.attrs["settings"])))
        model = LinearModel(
            A=group["A"][()], B=group["B"][()] if "B" in group else None,
            wingbeat_frequency_hz=n_hz,
        )
        g = group["modes"]
        lam, vec = group["eigenvalues"][()], group["eigenvectors"][()]
        modes = tuple(
            Mode(
                index=int(g["index"][i]), eigenvalue=complex(lam[i]), kind=h5_text(g["kind"][i]),
                stable=bool(g["stable"][i]), period=_none(g["period"][i]),
                time_to_double=_none(g["time_to_double"][i]),
                time_to_half=_none(g["time_to_half"][i]), wingbeat_frequency_hz=n_hz,
                eigenvector=vec[:, i], reference=int(g["reference"][i]),
            )
            for i in range(lam.size)
        )
        modal = None
        if "modal_M" in group:
            has_b = "modal_B" in group
            authority = group["mode_control_authority"][()] if has_b else None
            modal = ModalDecomposition(
                M=group["modal_M"][()], A_nn=group["modal_A"][()],
                B_n=group["modal_B"][()] if has_b else None, authority=authority,
                moves=None if authority is None else authority >= settings.authority_threshold,
            )
        ctrl = None
        if "controllability" in group:
            g = group["controllability"]
            ctrl = Controllability(
                subsets=tuple(tuple(h5_text(s).split("+")) for s in g["subsets"][()]),
                kalman_rank=g["kalman_rank"][()], kalman_sigma_ratio=g["kalman_sigma_ratio"][()],
                pbh_margin=g["pbh_margin"][()], authority=g["authority"][()],
                rank_rtol=float(g.attrs["rank_rtol"]),
                authority_threshold=float(g.attrs["authority_threshold"]),
            )
        designs = {}
        g = group["designs"]
        for name in (h5_text(s) for s in g.attrs["order"]):
            dg = g[name]
            names = [h5_text(s) for s in dg.attrs["gain_names"]]
            designs[name] = Design(
                name=name, kind=h5_text(dg.attrs["kind"]),
                controls=tuple(h5_text(s) for s in dg.attrs["controls"]), K=dg["K"][()],
                gains={k: float(v) for k, v in zip(names, dg["gains"][()])},
                gain_meaning=dict(zip(names, (h5_text(s) for s in dg.attrs["gain_meaning"]))),
                target_poles=dg["target_poles"][()],
                closed_loop_eigenvalues=dg["closed_loop_eigenvalues"][()],
                subsystem_eigenvalues=dg["subsystem_eigenvalues"][()],
            )
        responses = {}
        g = group["responses"]
        for name in (h5_text(s) for s in g.attrs["order"]):
            rg = g[name]
            responses[name] = Response(
                name=name, t=rg["t"][()], x=rg["x"][()], c=rg["c"][()] if "c" in rg else None
            )
        return cls(
            name=h5_text(group.attrs["name"]), settings=settings, model=model, modes=modes,
            modal=modal, controllability=ctrl, designs=designs, responses=responses,
            notes=tuple(h5_text(s) for s in group.attrs["notes"]),
        )


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(z, dtype=complex)]


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def _none(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _strs(items) -> np.ndarray:
    """A string array for an HDF5 attribute (also when empty)."""
    return np.array(list(items), dtype=h5py.string_dtype())


def _ds(group: h5py.Group, name: str, data: np.ndarray, rows, cols, units: str) -> None:
    ds = group.create_dataset(name, data=data)
    if rows is not None:
        ds.attrs["rows"] = list(rows)
    if cols is not None:
        ds.attrs["columns"] = list(cols)
    ds.attrs["units"] = units


def analyze(dset: DerivativeSet, settings: AnalysisSettings | None = None) -> LinearAnalysis:
    """The whole linear analysis of SPEC §10 for a derivative set.

    Without control derivatives it stops after the modes and the modal
    form of A.  A design that cannot be made is left out with a note.
    """
    settings = settings or AnalysisSettings()
    model = LinearModel.from_derivatives(dset)
    modes = eigen_modes(model.A, model.wingbeat_frequency_hz)
    notes: list[str] = []
    try:
        modal = modal_decomposition(model, modes, settings.authority_threshold)
    except np.linalg.LinAlgError as exc:
        modal = None
        notes.append(f"no modal decomposition: {exc}")
    designs: dict[str, Design] = {}
    ctrl = None
    if model.B is None:
        notes.append("no control derivatives: controllability and designs left out")
    else:
        ctrl = controllability(model, modes, settings.rank_rtol, settings.authority_threshold)
        makers = [
            (f"{v}+{lg}", lambda v=v, lg=lg: decoupled_design(model, v, lg, settings))
            for v, lg in DECOUPLED_PAIRS
        ]
        makers += [
            ("placement", lambda: placement_design(model, settings)),
            ("lqr", lambda: lqr_design(model, settings)),
        ]
        for name, make in makers:
            try:
                designs[name] = make()
            except DesignError as exc:
                notes.append(f"design {name} left out: {exc}")
    responses = {"open_loop": response(model, settings)}
    for name, d in designs.items():
        responses[name] = response(model, settings, d)
    return LinearAnalysis(
        name=dset.name, settings=settings, model=model, modes=modes, modal=modal,
        controllability=ctrl, designs=designs, responses=responses, notes=tuple(notes),
    )


def write_results(path: str | Path, dset: DerivativeSet, analysis: LinearAnalysis) -> None:
    """A results HDF5 file with provenance, ``derivatives/`` and ``linear/``.

    The file is created (or replaced).  Its root attributes are those of
    :func:`flapcfd.io.provenance.stamp` with ``format = "derivs-results"``; the
    derivative set's input text (and that of a referenced case) is in
    ``/input``.
    """
    with h5py.File(path, "w") as f:
        stamp(f, "derivs-results", dset.inputs())
        f.attrs["derivs_version"] = __version__
        dset.write_h5(f.create_group("derivatives"))
        analysis.write_h5(f.create_group("linear"))


def stored_settings(path: str | Path) -> AnalysisSettings | None:
    """The settings an earlier analysis stored in a results file
    (``linear/`` attribute ``settings``), so that re-analysing the file
    repeats it; ``None`` for a file that is not HDF5 or holds none."""
    path = Path(path)
    if not (path.is_file() and h5py.is_hdf5(path)):
        return None
    with h5py.File(path, "r") as f:
        if "linear" not in f or "settings" not in f["linear"].attrs:
            return None
        return AnalysisSettings.from_dict(json.loads(h5_text(f["linear"].attrs["settings"])))
