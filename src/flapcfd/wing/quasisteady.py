"""Blade-element quasi-steady aerodynamics of a flapping wing: the instant
second backend beside the CFD (equations and sources in
``docs/quasi-steady.md``).

Each spanwise blade element of the right wing is a flat-plate section in the
wing frame's x_w-z_w plane (x_w towards the leading edge, z_w = x_w × y_w),
spanning x_w ∈ [-(1-a) c, a c] at y_w = r (a = ``wing.pitch_axis``).  Its
velocity relative to the still air comes from the same rigid motion as the
CFD's grid (:class:`flapcfd.wing.kinematics.FrameState`, u_g = V + Ω × x), so the
flapping, the flip, the stroke-plane tilt, the hinge offset and the body's
δu, δw and q all enter exactly as they do in the CFD.  With v = (v_x, v_z)
the section-plane velocity of the pitch-axis point (the spanwise component is
ignored) and ρ = 1 (CFD units), per unit span:

* translation (Dickinson, Lehmann & Sane 1999): α = atan(|v_z| / |v_x|) ∈
  [0, π/2]; drag ½|v|²c C_D(α) against v, lift ½|v|²c C_L(α) normal to v
  towards the side the plate is not moving into (odd in the signed angle of
  attack, as for any symmetric plate);
* rotational circulation (Kramer effect; Sane & Dickinson 2002):
  -C_rot |v| c² Ω_y along z_w, C_rot = π (3/4 - x̂0), x̂0 = the pitch axis'
  distance behind the leading edge over the chord, Ω_y the frame's rate about
  the span (flip plus the body's q cos φ);
* added mass (Sane & Dickinson 2001; Theodorsen's non-circulatory force) of
  the section's impulse I = (π/4) c² v_n z_w, v_n = z_w · u_g at mid-chord:
  F = -dI/dt - Ω × I (``added_mass = 'impulse'``, whose cycle mean vanishes
  in hover as for any periodic potential flow) or its normal part
  -(π/4) c² dv_n/dt z_w alone (``'normal'``), with dv_n/dt = dV_z +
  (dΩ × x_mid)_z, which contains the "U α̇" term.

Translational and rotational forces act at ``centre_of_pressure`` (chord
fraction behind the leading edge), the added-mass force at mid-chord; their
moments about the hinge, with the force, go through
:func:`flapcfd.wing.loads.coefficients`, so the frames, the left wing's mirror
image and the coefficients are the CFD's.  Everything is vectorized over
time samples × blade elements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from flapcfd.case import DICKINSON_1999_DRAG, DICKINSON_1999_LIFT
from flapcfd.config import ConfigError
from flapcfd.wing.geometry import Planform
from flapcfd.wing.kinematics import FlappingKinematics, FrameState, Motion
from flapcfd.wing.loads import coefficients, st_c2
from flapcfd.results import RunResult, cycle_means

if TYPE_CHECKING:
    from flapcfd.case import Case

__all__ = [
    "CoefficientCurves",
    "BladeElements",
    "WingLoads",
    "QuasiSteadyModel",
    "TERMS",
    "ADDED_MASS_MODELS",
    "blade_elements",
    "curves_from_table",
]

Array = npt.NDArray[np.float64]


#: The force terms, in the order of :attr:`WingLoads.terms`.
TERMS = ("translational", "rotational", "added_mass")


@dataclass(frozen=True)
class CoefficientCurves:
    """Translational force coefficients C_L(α), C_D(α) for 0 <= α <= π/2.

    Either the sinusoidal fit C_L = a0 + a1 sin(a2 α - a3),
    C_D = b0 - b1 cos(b2 α - b3) (``table`` empty; phases a3, b3 in
    radians here), or linear interpolation in ``table`` (rows α [rad],
    C_L, C_D, α increasing and covering [0, π/2]).
    """

    lift: tuple[float, float, float, float] = (
        DICKINSON_1999_LIFT[0], DICKINSON_1999_LIFT[1], DICKINSON_1999_LIFT[2],
        math.radians(DICKINSON_1999_LIFT[3]),
    )
    drag: tuple[float, float, float, float] = (
        DICKINSON_1999_DRAG[0], DICKINSON_1999_DRAG[1], DICKINSON_1999_DRAG[2],
        math.radians(DICKINSON_1999_DRAG[3]),
    )
    table: tuple[tuple[float, float, float], ...] = ()

    def __call__(self, alpha: npt.ArrayLike) -> tuple[Array, Array]:
        """C_L and C_D at angle(s) of attack ``alpha`` (radians, 0..π/2)."""
        alpha = np.asarray(alpha, dtype=float)
        if self.table:
            tab = np.asarray(self.table, dtype=float)
            return np.interp(alpha, tab[:, 0], tab[:, 1]), np.interp(alpha, tab[:, 0], tab[:, 2])
        a0, a1, a2, a3 = self.lift
        b0, b1, b2, b3 = self.drag
        return a0 + a1 * np.sin(a2 * alpha - a3), b0 - b1 * np.cos(b2 * alpha - b3)


@dataclass(frozen=True)
class BladeElements:
    """Spanwise quadrature of one wing: stations ``r`` (from the hinge along
    y_w), local chords ``chord``, leading-edge positions ``leading_edge``
    (x_w; a c for the beta planform) and weights ``weight``, all in units of
    c̄, so that Σ weight f(r) ≈ ∫ f dr over the span."""

    r: Array
    chord: Array
    leading_edge: Array
    weight: Array

    @property
    def area(self) -> float:
        """Area of the wing by this quadrature, units c̄²."""
        return float(np.sum(self.weight * self.chord))


@dataclass(frozen=True)
class WingLoads:
    """The right wing's loads at a set of instants, by term.

    Attributes
    ----------
    state : FrameState
        The wing frame at the instants (batched over time).
    terms : dict of str to (F_w, M_w)
        For each of :data:`TERMS`: force (units ρU²c̄²) and moment about the
        hinge (ρU²c̄³), wing components, shape (n_t, 3).
    alpha : ndarray, shape (n_t, n_elements)
        Angle of attack of every blade element, radians, 0..π/2.
    """

    state: FrameState
    terms: dict[str, tuple[Array, Array]]
    alpha: Array

    @property
    def force(self) -> Array:
        """Total force, wing components, shape (n_t, 3)."""
        return sum(F for F, _ in self.terms.values())

    @property
    def moment(self) -> Array:
        """Total moment about the hinge, wing components, shape (n_t, 3)."""
        return sum(M for _, M in self.terms.values())


def _integrate(
    w: Array, xi: Array, r: Array, Fx: Array, Fy: Array, Fz: Array
) -> tuple[Array, Array]:
    """Force Σ w F and moment about the hinge Σ w (x × F) of forces per unit
    span (Fx, Fy, Fz) applied at x = (xi, r, 0); the last axis is the span."""
    force = np.stack([np.sum(w * Fx, -1), np.sum(w * Fy, -1), np.sum(w * Fz, -1)], -1)
    moment = np.stack(
        [np.sum(w * r * Fz, -1), -np.sum(w * xi * Fz, -1), np.sum(w * (xi * Fy - r * Fx), -1)],
        -1,
    )
    return force, moment


#: Added-mass models (``quasi_steady.added_mass``).
ADDED_MASS_MODELS = ("impulse", "normal", "none")


class QuasiSteadyModel:
    """Blade-element quasi-steady model of one flapping wing (module docstring).

    Parameters
    ----------
    elements : BladeElements
        Spanwise quadrature of the wing, with each station's leading edge:
        the pitch axis (x_w = 0) lies x̂0 = leading_edge / chord behind it.
    curves : CoefficientCurves
        Translational C_L(α), C_D(α).
    centre_of_pressure : float
        Where the translational and rotational forces act, fraction of the
        local chord behind the leading edge.
    rotational : bool
        Include the rotational-circulation force.
    added_mass : {'impulse', 'normal', 'none'}
        'impulse': minus the rate of change of each section's added-mass
        impulse (π/4) c² v_n z_w, rotation of z_w included, so that its
        cycle mean vanishes in hover as in potential flow; 'normal': the
        normal part only, -(π/4) c² dv_n/dt z_w (Sane & Dickinson 2001);
        'none': left out.
    St_c2 : float
        Area of both wings over c̄², the coefficients' reference area.
    samples_per_cycle : int
        Default time samples per cycle for :meth:`evaluate`.
    """

    name = "quasi-steady"

    def __init__(
        self,
        elements: BladeElements,
        curves: CoefficientCurves,
        centre_of_pressure: float,
        rotational: bool,
        added_mass: str,
        St_c2: float,
        samples_per_cycle: int,
    ) -> None:
        if added_mass not in ADDED_MASS_MODELS:
            raise ValueError(f"added_mass = {added_mass!r}: must be one of "
                             f"{', '.join(ADDED_MASS_MODELS)}")
        self.elements = elements
        self.curves = curves
        self.centre_of_pressure = float(centre_of_pressure)
        self.rotational = bool(rotational)
        self.added_mass = added_mass
        self.St_c2 = float(St_c2)
        self.samples_per_cycle = int(samples_per_cycle)

    @classmethod
    def from_case(cls, case: Case) -> QuasiSteadyModel:
        """The model of a case: its planform and pitch axis
        (:class:`flapcfd.wing.geometry.Planform`) and its ``[quasi_steady]``
        table (keys and defaults in ``docs/case-files.md``)."""
        qs = case["quasi_steady"]
        return cls(
            elements=blade_elements(Planform.from_case(case), qs["blade_elements"]),
            curves=curves_from_table(qs, case.source),
            centre_of_pressure=qs["centre_of_pressure"],
            rotational=qs["rotational"],
            added_mass=qs["added_mass"],
            St_c2=st_c2(case.ref),
            samples_per_cycle=qs["samples_per_cycle"],
        )

    def settings(self) -> dict[str, Any]:
        """The parameters that fix the model's answers (JSON-serialisable)."""
        return {
            "lift_fit": list(self.curves.lift),
            "drag_fit": list(self.curves.drag),
            "table": [list(row) for row in self.curves.table],
            "centre_of_pressure": self.centre_of_pressure,
            "rotational": self.rotational,
            "added_mass": self.added_mass,
            "blade_elements": int(self.elements.r.size),
            "samples_per_cycle": self.samples_per_cycle,
        }

    def wing_loads(self, motion: Motion, t: npt.ArrayLike) -> WingLoads:
        """The right wing's force and hinge moment, by term, at times t.

        Parameters
        ----------
        motion : object with ``frame(t)``
            The wing-frame motion (:mod:`flapcfd.wing.kinematics`).
        t : array_like, shape (n_t,)
            CFD times.

        Returns
        -------
        WingLoads
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        state = motion.frame(t)
        el = self.elements
        r, c, w = el.r, el.chord, el.weight
        x0 = el.leading_edge / c  # pitch axis behind the leading edge, chord fraction
        V, Om = state.V[..., None, :], state.Omega[..., None, :]
        dV, dOm = state.dV[..., None, :], state.dOmega[..., None, :]
        zero = np.zeros(t.shape + r.shape)

        # translation: section-plane velocity of the pitch-axis point (xi = 0),
        # u_g = V + Omega x (0, r, 0); shape (n_t, n_el)
        vx = V[..., 0] - Om[..., 2] * r
        vz = V[..., 2] + Om[..., 0] * r
        speed = np.hypot(vx, vz)
        alpha = np.arctan2(np.abs(vz), np.abs(vx))
        CL, CD = self.curves(alpha)
        # ½|v|²c C_L along the normal to v on the side the plate is not
        # moving into, ½|v|²c C_D against v
        half = 0.5 * c * speed
        Fx = half * (CL * np.abs(vz) * np.sign(vx) - CD * vx)
        Fz = -half * (CL * np.abs(vx) * np.sign(vz) + CD * vz)
        xi_cp = el.leading_edge - self.centre_of_pressure * c
        terms = {"translational": _integrate(w, xi_cp, r, Fx, zero, Fz)}

        # rotational circulation of the pitch rate about the span axis, normal
        # to the chord
        if self.rotational:
            Fz = -np.pi * (0.75 - x0) * speed * c**2 * Om[..., 1]
            terms["rotational"] = _integrate(w, xi_cp, r, zero, zero, Fz)

        # added mass at mid-chord: normal velocity v_n and its rate of change
        # in the wing frame, dv_n/dt = dV_z + (dOmega x x_mid)_z
        if self.added_mass != "none":
            xi_mid = el.leading_edge - 0.5 * c
            vn = V[..., 2] + Om[..., 0] * r - Om[..., 1] * xi_mid
            dvn = dV[..., 2] + dOm[..., 0] * r - dOm[..., 1] * xi_mid
            m_a = 0.25 * np.pi * c**2
            Fz = -m_a * dvn
            if self.added_mass == "impulse":
                # the impulse m_a v_n z_w turns with the frame: -m_a v_n Omega x z_w
                Fx, Fy = -m_a * vn * Om[..., 1], m_a * vn * Om[..., 0]
            else:
                Fx = Fy = zero
            terms["added_mass"] = _integrate(w, xi_mid, r, Fx, Fy, Fz)
        zeros3 = np.zeros(t.shape + (3,))
        return WingLoads(state=state, terms={k: terms.get(k, (zeros3, zeros3)) for k in TERMS},
                         alpha=alpha)

    def evaluate(
        self, case_or_kinematics: Case | Motion, samples_per_cycle: int | None = None
    ) -> RunResult:
        """One wing-beat cycle of C_V, C_H, C_M (both wings, about the CM).

        A quasi-steady model has no memory, so one cycle is the periodic
        state exactly: the result holds one cycle sampled at t_n = n τ/N,
        n = 1..N (``results.cycle_means``' convention) and ``periodic`` is
        true.

        Parameters
        ----------
        case_or_kinematics : Case or periodic motion
            A case (its :class:`~flapcfd.wing.kinematics.FlappingKinematics`) or
            any motion with ``frame`` and a ``period``.
        samples_per_cycle : int, optional
            N; default the model's.

        Returns
        -------
        RunResult
            ``meta`` holds the model's settings and the cycle-mean C_V, C_H,
            C_M of each term (``meta["terms"]``).
        """
        motion = case_or_kinematics
        if not hasattr(motion, "frame"):
            motion = FlappingKinematics.from_case(motion)
        period = motion.period
        if period is None:
            raise ValueError("evaluate needs a periodic motion; use wing_loads for others")
        n = int(samples_per_cycle or self.samples_per_cycle)
        t = period * np.arange(1, n + 1) / n
        loads = self.wing_loads(motion, t)
        CV, CH, CM = coefficients(loads.state, loads.force, loads.moment, self.St_c2)
        term_means = {}
        for name, (F, M) in loads.terms.items():
            cv, ch, cm = coefficients(loads.state, F, M, self.St_c2)
            term_means[name] = {"CV": float(cv.mean()), "CH": float(ch.mean()),
                                "CM": float(cm.mean())}
        return RunResult(
            t=t / period, CV=CV, CH=CH, CM=CM,
            cycle_CV=cycle_means(CV, n), cycle_CH=cycle_means(CH, n),
            cycle_CM=cycle_means(CM, n), periodic=True,
            meta={"model": self.name, "samples_per_cycle": n, "settings": self.settings(),
                  "terms": term_means},
        )


def blade_elements(planform: Planform, n: int) -> BladeElements:
    """Gauss-Legendre blade elements over the span of a planform.

    Parameters
    ----------
    planform : flapcfd.wing.geometry.Planform
        The wing's outline (units c̄), including its smooth closure at root
        and tip.
    n : int
        Number of blade elements (40 integrate the hoverfly's area and r̂2
        to 3e-6).

    Returns
    -------
    BladeElements
    """
    x, w = np.polynomial.legendre.leggauss(n)
    half = 0.5 * (planform.y_tip - planform.y_root)
    r = planform.y_root + half * (x + 1.0)
    return BladeElements(r=r, chord=planform.chord(r), leading_edge=planform.leading_edge(r),
                         weight=half * w)


def curves_from_table(qs: dict[str, Any], source: str) -> CoefficientCurves:
    """The coefficient curves of a ``[quasi_steady]`` table (degrees in the
    file, radians here); errors name the file and key."""
    where = f"{source}: quasi_steady"
    if qs["curves"] == "fit":
        if qs["coefficient_table"]:
            raise ConfigError(f"{where}.coefficient_table is given but quasi_steady.curves = "
                              "'fit'")
        return CoefficientCurves(
            lift=(qs["cl_offset"], qs["cl_amplitude"], qs["cl_rate"],
                  math.radians(qs["cl_phase_deg"])),
            drag=(qs["cd_offset"], qs["cd_amplitude"], qs["cd_rate"],
                  math.radians(qs["cd_phase_deg"])),
        )
    rows = qs["coefficient_table"]
    if len(rows) < 2 or any(len(row) != 3 for row in rows):
        raise ConfigError(f"{where}.coefficient_table needs at least 2 rows [alpha_deg, CL, CD]")
    a = [row[0] for row in rows]
    if any(b <= a_ for a_, b in zip(a, a[1:])) or a[0] > 0.0 or a[-1] < 90.0:
        raise ConfigError(f"{where}.coefficient_table: alpha_deg must increase and cover 0..90")
    return CoefficientCurves(
        table=tuple((math.radians(row[0]), row[1], row[2]) for row in rows))
