"""State-feedback designs (:class:`Design`): the study's decoupled
stabilization for four control pairs (:data:`DECOUPLED_PAIRS`), general
full-state pole placement (:func:`place`) and LQR, each with the closed-loop
eigenvalues of the full coupled 4-state system.

Sign convention of gains: the controls are c = K x (not −K x), as in the
paper's ΔΦ = k1 δw⁺ and Δφ̄ = k2 δu⁺ + k3 δq⁺ + k4 δθ; the closed loop is
ẋ = (A + B K) x.  K always has one row per control of
:data:`~derivs.linear.model.CONTROLS` (rows of unused controls are zero)
and one column per state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, STATES
from derivs.linear.settings import AnalysisSettings

__all__ = [
    "DECOUPLED_PAIRS",
    "Design",
    "DesignError",
    "place",
    "decoupled_design",
    "placement_design",
    "lqr_design",
]

#: The study's decoupled design: a vertical control (fed δw⁺) with a
#: longitudinal one (fed δu⁺, δq⁺, δθ).  The first pair is the paper's.
DECOUPLED_PAIRS = (
    ("Phi", "phi_bar"),
    ("alpha1", "phi_bar"),
    ("Phi", "alpha2"),
    ("alpha1", "alpha2"),
)
#: Row and column of δw⁺ in the state vector.
_VERTICAL = STATES.index("w")
_LONGITUDINAL = tuple(STATES.index(s) for s in ("u", "q", "theta"))


class DesignError(ValueError):
    """A stabilization design that cannot be made (uncontrollable subsystem,
    poles that cannot be placed, no stabilizing Riccati solution)."""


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
    bv = B[_VERTICAL, jv]
    if bv == 0:
        raise DesignError(
            f"{vertical} does not act on the vertical equation (B[w, {vertical}] = 0)"
        )
    k1 = (settings.vertical_pole - A[_VERTICAL, _VERTICAL]) / bv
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
    K[jv, _VERTICAL] = k1
    K[jl, idx] = k
    gains = {"k1": float(k1), "k2": float(k[0]), "k3": float(k[1]), "k4": float(k[2])}
    meaning = {
        "k1": f"{vertical} per w+",
        "k2": f"{longitudinal} per u+",
        "k3": f"{longitudinal} per q+",
        "k4": f"{longitudinal} per theta",
    }
    subsystem = np.concatenate(
        [_sorted_eig(A3 + np.outer(b3, k)), [complex(A[_VERTICAL, _VERTICAL] + bv * k1)]]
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


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(z, dtype=complex)]
