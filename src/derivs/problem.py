"""The problem's vocabulary, shared by every part of ``derivs``: what is
varied, what is measured, what the derivatives are called, and the inputs
of one aerodynamic evaluation (:class:`EvalPoint`) with the one way of
turning them into wing kinematics (:func:`kinematics_for`).

Floor: the bottom of ``derivs``; imports nothing of ``derivs``, and of
``flapcfd`` only the case and the kinematics.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from flapcfd.case import Case
from flapcfd.wing.kinematics import FlappingKinematics

__all__ = [
    "STATES",
    "CONTROLS",
    "VARIABLES",
    "FORCES",
    "STABILITY_NAMES",
    "CONTROL_NAMES",
    "CONTROL_SUFFIX",
    "STATE_LABELS",
    "CONTROL_LABELS",
    "VARIABLE_INFO",
    "LINEAR_RANGE",
    "derivative_name",
    "EvalPoint",
    "kinematics_for",
]

#: State names (δu⁺, δw⁺, δq⁺, δθ) and their order in the state vector x.
STATES = ("u", "w", "q", "theta")
#: Control names (ΔΦ, Δα1, Δφ̄, Δα2) and their order in the control vector c.
CONTROLS = ("Phi", "alpha1", "phi_bar", "alpha2")

#: Stability derivatives, row by row of (X, Z, M) against (u+, w+, q+).
STABILITY_NAMES = ("Xu", "Zu", "Mu", "Xw", "Zw", "Mw", "Xq", "Zq", "Mq")


#: Suffix of each control (Phi, alpha1, phi_bar, alpha2) in the derivative names.
CONTROL_SUFFIX = {"Phi": "Phi", "alpha1": "a1", "phi_bar": "phibar", "alpha2": "a2"}


#: How the report tables and figures write the states and the controls.
STATE_LABELS = {"u": "δu⁺", "w": "δw⁺", "q": "δq⁺", "theta": "δθ"}


#: (same for the controls)
CONTROL_LABELS = {"Phi": "ΔΦ", "alpha1": "Δα1", "phi_bar": "Δφ̄", "alpha2": "Δα2"}


#: Control derivatives per radian, (X, Z, M) against (Phi, alpha1, phi_bar, alpha2):
#: XPhi, ZPhi, MPhi, Xa1, ..., Xphibar, ..., Ma2.
CONTROL_NAMES = tuple(f + k for k in CONTROL_SUFFIX.values() for f in "XZM")

#: The seven quantities one series varies, in the order of the derivative
#: tables: body motion (u+, w+, q+) then controls (Delta Phi, Delta alpha1,
#: Delta phi_bar, Delta alpha2, radians).
VARIABLES = ("u", "w", "q", "Phi", "alpha1", "phi_bar", "alpha2")


#: Suffix of each variable in the derivative names (``Xu``, ``Ma1``, ...).
_SUFFIX = {"u": "u", "w": "w", "q": "q", **CONTROL_SUFFIX}


#: Where a linear response leaves the range a linear model holds in
#: (|δu⁺|, |δw⁺| in U, |δq⁺| in 1/t_w, |δθ| in rad): beyond it the figures say so.
LINEAR_RANGE = {"u": 0.2, "w": 0.2, "q": 0.5, "theta": 0.35}


#: The cycle-mean force and moment components of every evaluation.
FORCES = ("X", "Z", "M")


# Absolute resolution of the store key: inputs are radians, U and q t_w, all
# of order one, so 12 decimals keep distinct runs apart while absorbing the
# last-bit differences of recomputed floats.
_KEY_DECIMALS = 12


def derivative_name(force: str, variable: str) -> str:
    """Name of a derivative in the tables, e.g. ``("M", "alpha1") -> "Ma1"``."""
    return force + _SUFFIX[variable]


@dataclass(frozen=True)
class EvalPoint:
    """Inputs of one aerodynamic evaluation (radians, U and q t_w units).

    ``alpha_d``, ``alpha_u`` are the downstroke and upstroke angles of attack,
    ``phi_bar`` the mean stroke angle (positive towards the tail), ``Phi`` the
    stroke amplitude; ``u_plus``, ``w_plus`` the steady body velocity
    perturbations over U and ``q_plus`` the steady pitch rate times t_w.
    """

    alpha_d: float
    alpha_u: float
    phi_bar: float
    Phi: float
    u_plus: float = 0.0
    w_plus: float = 0.0
    q_plus: float = 0.0

    @classmethod
    def from_case(cls, case: Case) -> EvalPoint:
        """The point a case file describes: kinematics plus its controls and body motion."""
        kin, ctl, body = case["kinematics"], case["controls"], case["body_motion"]
        base = cls(
            alpha_d=math.radians(kin["alpha_d_deg"]),
            alpha_u=math.radians(kin["alpha_u_deg"]),
            phi_bar=math.radians(kin["phi_bar_deg"]),
            Phi=math.radians(kin["stroke_amplitude_deg"]),
            u_plus=body["u_plus"],
            w_plus=body["w_plus"],
            q_plus=body["q_plus"],
        )
        return base.with_controls(*(math.radians(ctl[f"delta_{n}_deg"])
                                    for n in ("Phi", "alpha1", "phi_bar", "alpha2")))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvalPoint:
        """Inverse of :meth:`as_dict` (extra keys are ignored)."""
        return cls(**{f.name: float(d[f.name]) for f in fields(cls)})

    def as_dict(self) -> dict[str, float]:
        """The inputs by name."""
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """The inputs as a vector in field order."""
        return np.array([getattr(self, f.name) for f in fields(self)])

    def key(self) -> str:
        """Canonical text naming this point in the run store.

        Every input rounded to 1e-12 (absolute), so that the same point
        recomputed along another arithmetic path gets the same key.
        """
        parts = []
        for f in fields(self):
            v = round(getattr(self, f.name), _KEY_DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0
            text = f"{v:.{_KEY_DECIMALS}f}".rstrip("0").rstrip(".")
            parts.append(f"{f.name}={text}")
        return ",".join(parts)

    def with_controls(
        self,
        delta_Phi: float = 0.0,
        delta_alpha1: float = 0.0,
        delta_phi_bar: float = 0.0,
        delta_alpha2: float = 0.0,
    ) -> EvalPoint:
        """Apply controls (radians, docs/method.md §3): Δα1 adds to both angles of
        attack, Δα2 adds to αd and subtracts from αu."""
        return replace(
            self,
            alpha_d=self.alpha_d + delta_alpha1 + delta_alpha2,
            alpha_u=self.alpha_u + delta_alpha1 - delta_alpha2,
            phi_bar=self.phi_bar + delta_phi_bar,
            Phi=self.Phi + delta_Phi,
        )

    def perturbed(self, variable: str, value: float) -> EvalPoint:
        """This point with one of :data:`VARIABLES` changed by ``value``."""
        if variable in ("u", "w", "q"):
            name = f"{variable}_plus"
            return replace(self, **{name: getattr(self, name) + value})
        if variable in ("Phi", "alpha1", "phi_bar", "alpha2"):
            return self.with_controls(**{f"delta_{variable}": value})
        raise KeyError(f"unknown variable {variable!r}; known: {', '.join(VARIABLES)}")

    def variable_offsets(self, origin: EvalPoint) -> np.ndarray:
        """This point's offsets from ``origin`` in :data:`VARIABLES` order
        (u+, w+, q+, ΔΦ, Δα1, Δφ̄, Δα2): the inverse of :meth:`perturbed`."""
        dd = self.alpha_d - origin.alpha_d
        du = self.alpha_u - origin.alpha_u
        return np.array([
            self.u_plus - origin.u_plus,
            self.w_plus - origin.w_plus,
            self.q_plus - origin.q_plus,
            self.Phi - origin.Phi,
            0.5 * (dd + du),
            self.phi_bar - origin.phi_bar,
            0.5 * (dd - du),
        ])

    def describe(self) -> str:
        """Short human-readable form (degrees) for progress lines."""
        text = ", ".join(f"{n} {math.degrees(getattr(self, n)):.3f}"
                         for n in ("alpha_d", "alpha_u", "phi_bar", "Phi")) + " deg"
        motion = [f"{n} {getattr(self, n):+.4g}" for n in ("u_plus", "w_plus", "q_plus")
                  if getattr(self, n) != 0.0]
        return text + ("; " + ", ".join(motion) if motion else "")


#: Label and unit of each varied quantity (code units: U, q t_w, radians).
VARIABLE_INFO: dict[str, tuple[str, str]] = {
    "u": (STATE_LABELS["u"], "U"),
    "w": (STATE_LABELS["w"], "U"),
    "q": (STATE_LABELS["q"], "1/t_w"),
    **{c: (label, "rad") for c, label in CONTROL_LABELS.items()},
}


def kinematics_for(case: Case, point: EvalPoint) -> FlappingKinematics:
    """The wing motion of ``point``: the case's kinematics (its reference
    speed U and τ_c, flip duration, stroke plane, hinge) with the point's
    amplitude, angles and body motion.  Both the CFD and the quasi-steady
    model fly exactly this motion."""
    return replace(
        FlappingKinematics.from_case(case), Phi=point.Phi, phi_bar=point.phi_bar,
        alpha_d=point.alpha_d, alpha_u=point.alpha_u, u_plus=point.u_plus,
        w_plus=point.w_plus, q=point.q_plus / case.ref.tau_c,
    )
