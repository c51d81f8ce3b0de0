"""Wing motion as one rigid motion of the wing frame (docs/method.md §3, §4, §7).

Every motion (the flapping kinematics with its controls and body motion, and
the validation motions) is reduced to a :class:`FrameState`: the orientation
and origin of the wing frame in the body frame, and the velocity, angular
velocity and their rates of the wing frame relative to the still air, in
wing-frame components.  The frames are those of ``docs/architecture.md``.

Composition, with body components unless marked ``_w``:

* wing orientation relative to the body, R_bw = A_beta Rz(phi) Ry(psi),
  A_beta = Ry(-beta) = [e_x', e_y, e_z'] the stroke-plane axes, so that
  e_s = R_bw e_y, e_f = A_beta Rz(phi) e_x, x_w = cos(psi) e_f + sin(psi) e_u
  with e_u = -e_z';
* relative angular velocity, from dR_bw/dt = [omega_rel]x R_bw,
  omega_rel = dphi/dt e_z' + dpsi/dt e_s: flapping about the stroke-plane
  normal e_z' (pointing down, so that phi grows towards the tail) and the
  flip about the span y_w = e_s (psi grows leading edge up);
* body: CM velocity v_cm (constant body components for the derivative runs,
  varying in free flight), rate omega_b = (0, q, 0), nose-up positive;
* Omega_w = R_bw^T (omega_b + omega_rel), V_w = R_bw^T v_H with the hinge
  velocity v_H = v_cm + omega_b x r_H;
* for a vector v given by body components, d/dt (R_bw^T v) =
  R_bw^T (dv/dt - omega_rel x v) (dv/dt the rate of the body components),
  hence dV_w = R_bw^T (dv_cm/dt + domega_b/dt x r_H - omega_rel x v_H) and
  dOmega_w = R_bw^T (domega_b/dt + domega_rel/dt - omega_rel x omega_b),
  with domega_rel/dt = ddphi e_z' + ddpsi e_s - dpsi dphi e_f
  (de_s/dt = -dphi e_f).

All times and rates are in CFD units (time c̄/U) unless a name says per
cycle; angles are radians.  Every function accepts a scalar or an array of
times; a :class:`FrameState` built from an array of times carries that array
shape in front of its vector and matrix axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from flapcfd.case import Case

__all__ = [
    "MIRROR",
    "Motion",
    "FrameState",
    "FlappingKinematics",
    "BodyMotion",
    "FreeKinematics",
    "RevolvingWing",
    "TranslatingWing",
    "flip_law",
    "mirror_frame",
]

Array = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: The mirror y -> -y in the body x-z plane, as the diagonal P acting on body
#: components: a vector v of the right wing is P v for the left one, a moment
#: (an axial vector) -P M (docs/method.md §12).
MIRROR = np.array([1.0, -1.0, 1.0])
# D acts on the wing components of the left wing's frame (x_wL = P x_w,
# y_wL = P y_w, z_wL = -P z_w), so that R_bw(left) = P R_bw D stays a proper rotation.
_D = np.array([1.0, 1.0, -1.0])


@dataclass(frozen=True, eq=False)
class FrameState:
    """The wing frame at one instant (or at an array of instants).

    Attributes
    ----------
    t : float or ndarray
        CFD time (c̄/U).
    R_bw : ndarray, shape (..., 3, 3)
        Rotation from wing-frame to body components, ``v_b = R_bw @ v_w``.
    origin_b : ndarray, shape (..., 3)
        Wing-frame origin (the hinge) relative to the CM, body axes, units c̄.
    V : ndarray, shape (..., 3)
        Velocity of the origin relative to the still air, wing components, U.
    Omega : ndarray, shape (..., 3)
        Angular velocity of the wing frame relative to the air, wing
        components, U/c̄.
    dV, dOmega : ndarray, shape (..., 3)
        Time derivatives of the wing components of ``V`` and ``Omega``.

    The leading axes ``...`` are empty for one instant and equal the shape
    of the time array otherwise.
    """

    t: float | Array
    R_bw: Array
    origin_b: Array
    V: Array
    Omega: Array
    dV: Array
    dOmega: Array

    def _per_point(self, a: Array, x: Array) -> Array:
        # batch axes of the state first, then the point axes of x
        return a.reshape(a.shape[:-1] + (1,) * (x.ndim - 1) + (3,))

    def wall_velocity(self, x: ArrayLike) -> Array:
        """Velocity u_g = V + Omega x x of points fixed in the wing frame.

        Parameters
        ----------
        x : array_like, shape (..., 3)
            Wing-frame positions (units c̄).

        Returns
        -------
        ndarray, shape ``batch + x.shape``
            Velocities relative to the still air, wing components (units U);
            ``batch`` is the state's time shape (empty for one instant).
        """
        x = np.asarray(x, dtype=float)
        V, Om = self._per_point(self.V, x), self._per_point(self.Omega, x)
        return V + np.cross(Om, x)

    def acceleration(self, x: ArrayLike) -> Array:
        """Inertial acceleration dV + dOmega x x + Omega x (V + Omega x x).

        Parameters
        ----------
        x : array_like, shape (..., 3)
            Wing-frame positions (units c̄).

        Returns
        -------
        ndarray, shape ``batch + x.shape``
            Accelerations relative to the still air, wing components
            (units U²/c̄).
        """
        x = np.asarray(x, dtype=float)
        dV, dOm = self._per_point(self.dV, x), self._per_point(self.dOmega, x)
        Om = self._per_point(self.Omega, x)
        return dV + np.cross(dOm, x) + np.cross(Om, self.wall_velocity(x))


def mirror_frame(state: FrameState) -> FrameState:
    """The left wing's frame: the mirror image of the right wing's in the
    body x-z plane (docs/method.md §3).

    The left wing frame has x_wL = P x_w (leading edge), y_wL = P y_w (root
    to tip, now towards -y) and z_wL = -P z_w, P = diag(1, -1, 1), so that
    ``R_bw`` stays a proper rotation: R_bwL = P R_bw D with D = diag(1, 1, -1).
    A right-wing point at wing coordinates x corresponds to the left-wing
    point D x; velocities (polar vectors) map as D, angular velocities
    (axial vectors) as -D.

    Parameters
    ----------
    state : FrameState
        The right wing's frame.

    Returns
    -------
    FrameState
        The left wing's frame.
    """
    return FrameState(
        t=state.t,
        R_bw=state.R_bw * MIRROR[:, None] * _D[None, :],
        origin_b=state.origin_b * MIRROR,
        V=state.V * _D,
        Omega=-state.Omega * _D,
        dV=state.dV * _D,
        dOmega=-state.dOmega * _D,
    )


def flip_law(sigma: ArrayLike) -> tuple[Array, Array, Array]:
    """The flip law F(s) = s - sin(2 pi s)/(2 pi) and its first two derivatives.

    F rises from 0 to 1 on 0 <= s <= 1 with F' = 1 - cos(2 pi s) and
    F'' = 2 pi sin(2 pi s), both zero at the ends (docs/method.md §3).

    Parameters
    ----------
    sigma : array_like
        Phase within the flip, 0..1.

    Returns
    -------
    F, dF, ddF : ndarray
        F(sigma), F'(sigma), F''(sigma).
    """
    s = np.asarray(sigma, dtype=float)
    w = 2.0 * np.pi * s
    return s - np.sin(w) / (2.0 * np.pi), 1.0 - np.cos(w), 2.0 * np.pi * np.sin(w)


def _smooth_start(t: ArrayLike, ramp_time: float) -> tuple[Array, Array, Array]:
    """Distance, speed and acceleration of a start from rest to unit speed
    whose speed follows the flip law F(t/T) over 0 <= t <= T (T = ramp_time)."""
    t = np.asarray(t, dtype=float)
    sig = np.clip(t / ramp_time, 0.0, 1.0)
    F, dF, _ = flip_law(sig)
    # integral of F from 0 to sig; equals 1/2 at sig = 1
    dist_ramp = ramp_time * (0.5 * sig**2 + (np.cos(2.0 * np.pi * sig) - 1.0) / (4.0 * np.pi**2))
    dist = np.where(t > ramp_time, 0.5 * ramp_time + (t - ramp_time), dist_ramp)
    accel = np.where((t > 0.0) & (t < ramp_time), dF / ramp_time, 0.0)
    return dist, F, accel


def _vec(*components: ArrayLike) -> Array:
    return np.stack(np.broadcast_arrays(*components), axis=-1).astype(float)


def _rt(R: Array, v: Array) -> Array:
    """R^T v on the last axes."""
    return np.einsum("...ji,...j->...i", R, v)


def _compose(
    t: ArrayLike,
    beta: float,
    phi: tuple[Array, Array, Array],
    psi: tuple[Array, Array, Array],
    r_hinge: ArrayLike,
    v_cm: tuple[Array, Array],
    q: ArrayLike,
    dq: ArrayLike = 0.0,
) -> FrameState:
    """Compose stroke-plane tilt, flapping, flip and body motion into a
    FrameState (formulas in the module docstring).

    ``phi`` and ``psi`` are (angle, rate, second rate) in CFD time; ``v_cm``
    is (CM velocity, the time derivative of its body components) in body
    components; ``q`` the body pitch rate and ``dq`` its time derivative
    (CFD units), scalars or arrays of the shape of ``t``.
    """
    t = np.asarray(t, dtype=float)
    ph, dph, ddph = (np.broadcast_to(a, t.shape) for a in phi)
    ps, dps, ddps = (np.broadcast_to(a, t.shape) for a in psi)
    zero = np.zeros(t.shape)
    cb, sb = math.cos(beta), math.sin(beta)
    ex = np.array([cb, 0.0, sb])
    ey = np.array([0.0, 1.0, 0.0])
    ez = np.array([-sb, 0.0, cb])
    cph, sph = np.cos(ph)[..., None], np.sin(ph)[..., None]
    cps, sps = np.cos(ps)[..., None], np.sin(ps)[..., None]
    e_s = cph * ey - sph * ex
    e_f = cph * ex + sph * ey
    x_w = cps * e_f - sps * ez
    z_w = np.cross(x_w, e_s)
    R = np.stack([x_w, e_s, z_w], axis=-1)

    w_rel = dph[..., None] * ez + dps[..., None] * e_s
    dw_rel = ddph[..., None] * ez + ddps[..., None] * e_s - (dps * dph)[..., None] * e_f
    w_b = _vec(zero, q, zero)
    dw_b = _vec(zero, dq, zero)
    r_H = np.broadcast_to(np.asarray(r_hinge, dtype=float), t.shape + (3,))
    v_H = np.broadcast_to(v_cm[0], t.shape + (3,)) + np.cross(w_b, r_H)
    # r_H is fixed in the body: d/dt of the body components of v_H
    dv_H = np.broadcast_to(v_cm[1], t.shape + (3,)) + np.cross(dw_b, r_H)
    return FrameState(
        t=float(t) if t.ndim == 0 else t,
        R_bw=R,
        origin_b=np.array(r_H),
        V=_rt(R, v_H),
        Omega=_rt(R, w_b + w_rel),
        dV=_rt(R, dv_H - np.cross(w_rel, v_H)),
        dOmega=_rt(R, dw_b + dw_rel - np.cross(w_rel, w_b)),
    )


#: (value, first and second time derivative) of a kinematic parameter
Triple = tuple[ArrayLike, ArrayLike, ArrayLike]


def _stroke(s: ArrayLike, tau_c: float, Phi: Triple, phi_bar: Triple) -> tuple[Array, Array, Array]:
    """phi = phi_bar + (Phi/2) cos(2 pi s) and its two CFD-time derivatives,
    for an amplitude and mean angle that may vary in time (their rates in
    ``Phi``, ``phi_bar``; zero rates give the fixed kinematics)."""
    w = 2.0 * np.pi * np.asarray(s, dtype=float)
    k = 2.0 * np.pi / tau_c
    a, da, dda = (0.5 * np.asarray(v, dtype=float) for v in Phi)
    pb, dpb, ddpb = (np.asarray(v, dtype=float) for v in phi_bar)
    cw, sw = np.cos(w), np.sin(w)
    return (pb + a * cw,
            dpb + da * cw - a * k * sw,
            ddpb + dda * cw - 2.0 * da * k * sw - a * k**2 * cw)


def _attitude(s: ArrayLike, tau_c: float, f: float, alpha_d: Triple,
              alpha_u: Triple) -> tuple[Array, Array, Array]:
    """The chord attitude psi of docs/method.md §3 and its two CFD-time
    derivatives, for angles of attack that may vary in time.

    In each phase psi = a + b F(sigma) with a, b linear in alpha_d, alpha_u
    (dorsal flip: a = pi - alpha_u, b = -(pi - alpha_d - alpha_u); ventral
    flip: a = alpha_d, b = pi - alpha_d - alpha_u; translations: a = the
    angle, b = 0), so psi' = a' + b' F + b F' sigma' and
    psi'' = a'' + b'' F + 2 b' F' sigma' + b F'' sigma'^2.
    """
    ad, dad, ddad = (np.asarray(v, dtype=float) for v in alpha_d)
    au, dau, ddau = (np.asarray(v, dtype=float) for v in alpha_u)
    span, dspan, ddspan = np.pi - ad - au, -dad - dau, -ddad - ddau
    # time since the start of the dorsal flip, in cycles
    u = np.mod(np.asarray(s, dtype=float) + 0.5 * f, 1.0)
    dorsal = u < f
    ventral = (u >= 0.5) & (u < 0.5 + f)
    down = (u >= f) & (u < 0.5)
    sig = np.clip(np.where(dorsal, u, u - 0.5) / f, 0.0, 1.0)
    F, dF, ddF = flip_law(sig)
    dt_r = f * tau_c

    def pick(up: ArrayLike, d: ArrayLike, v: ArrayLike, tr: ArrayLike) -> Array:
        # dorsal flip, ventral flip, downstroke, upstroke (default)
        return np.select([dorsal, ventral, down], [np.broadcast_to(x, u.shape)
                                                   for x in (up, d, tr)], default=v)

    a = pick(np.pi - au, ad, np.pi - au, ad)
    da = pick(-dau, dad, -dau, dad)
    dda = pick(-ddau, ddad, -ddau, ddad)
    sign = np.select([dorsal, ventral], [-1.0, 1.0], default=0.0)
    b, db, ddb = sign * span, sign * dspan, sign * ddspan
    return (a + b * F,
            da + db * F + b * dF / dt_r,
            dda + ddb * F + 2.0 * db * dF / dt_r + b * ddF / dt_r**2)


def _out(a: Array) -> Array:
    # numpy scalar for a scalar argument, array otherwise
    return a[()]



class Motion(Protocol):
    """What every wing-frame motion offers (:class:`FlappingKinematics`, the
    validation motions): the frame state at CFD time ``t`` and the length of
    one cycle (``None`` for a motion that does not repeat)."""

    @property
    def period(self) -> float | None:
        """One cycle in CFD time, or ``None``."""
        ...

    def frame(self, t: ArrayLike) -> FrameState:
        """The frame's state at CFD time ``t``."""
        ...

@dataclass(frozen=True)
class FlappingKinematics:
    """Flapping and flip kinematics with controls and body motion (docs/method.md §3).

    Angles in radians with the controls already applied; rates and times in
    CFD units.  Functions of the cycle fraction s = t/tau_c (t = 0 is the
    dorsal reversal, the downstroke 0 < s < 1/2) return derivatives with
    respect to CFD time t, not s.

    Attributes
    ----------
    Phi : float
        Stroke amplitude.
    phi_bar : float
        Mean stroke angle, positive towards the tail.
    alpha_d, alpha_u : float
        Downstroke and upstroke angles of attack.
    tau_c : float
        Cycle length in CFD time (U t_w / c̄).
    flip_fraction : float
        Flip duration as a fraction of the cycle, in (0, 1/2].
    beta : float
        Stroke-plane angle (> 0: front lower).
    r_hinge : tuple of 3 floats
        Hinge relative to the CM, body axes, units c̄.
    u_plus, w_plus : float
        Body (CM) velocity along body x and z, units U.
    q : float
        Body pitch rate in **CFD units** (q⁺/tau_c), nose-up positive.
    """

    Phi: float
    phi_bar: float
    alpha_d: float
    alpha_u: float
    tau_c: float
    flip_fraction: float = 0.25
    beta: float = 0.0
    r_hinge: tuple[float, float, float] = (0.0, 0.0, 0.0)
    u_plus: float = 0.0
    w_plus: float = 0.0
    q: float = 0.0

    def __post_init__(self) -> None:
        if not self.tau_c > 0.0:
            raise ValueError(f"tau_c = {self.tau_c} must be positive")
        if not 0.0 < self.flip_fraction <= 0.5:
            raise ValueError(f"flip_fraction = {self.flip_fraction} must lie in (0, 0.5]")
        r = tuple(float(c) for c in self.r_hinge)
        if len(r) != 3:
            raise ValueError(f"r_hinge = {self.r_hinge} must have 3 components")
        object.__setattr__(self, "r_hinge", r)

    @classmethod
    def from_case(cls, case: Case) -> FlappingKinematics:
        """The kinematics of a case: its ``[kinematics]`` with the
        ``[controls]`` added and its ``[body_motion]`` (q⁺ converted to CFD
        units with tau_c)."""
        kin, ctl, body = case["kinematics"], case["controls"], case["body_motion"]
        ref = case.ref
        rad = math.radians
        return cls(
            Phi=rad(kin["stroke_amplitude_deg"] + ctl["delta_Phi_deg"]),
            phi_bar=rad(kin["phi_bar_deg"] + ctl["delta_phi_bar_deg"]),
            alpha_d=rad(kin["alpha_d_deg"] + ctl["delta_alpha1_deg"] + ctl["delta_alpha2_deg"]),
            alpha_u=rad(kin["alpha_u_deg"] + ctl["delta_alpha1_deg"] - ctl["delta_alpha2_deg"]),
            tau_c=ref.tau_c,
            flip_fraction=kin["flip_fraction"],
            beta=rad(kin["stroke_plane_deg"]),
            r_hinge=ref.r_hinge,
            u_plus=body["u_plus"],
            w_plus=body["w_plus"],
            q=body["q_plus"] / ref.tau_c,
        )

    @property
    def period(self) -> float:
        """One wing-beat cycle in CFD time, tau_c."""
        return self.tau_c

    def _phi_all(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        return _stroke(s, self.tau_c, (self.Phi, 0.0, 0.0), (self.phi_bar, 0.0, 0.0))

    def _psi_all(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        return _attitude(s, self.tau_c, self.flip_fraction, (self.alpha_d, 0.0, 0.0),
                         (self.alpha_u, 0.0, 0.0))

    def phi(self, s: ArrayLike) -> Array:
        """Positional angle phi = phi_bar + (Phi/2) cos(2 pi s)."""
        return _out(self._phi_all(s)[0])

    def dphi(self, s: ArrayLike) -> Array:
        """d phi / dt (CFD time) at cycle fraction s."""
        return _out(self._phi_all(s)[1])

    def ddphi(self, s: ArrayLike) -> Array:
        """d² phi / dt² (CFD time) at cycle fraction s."""
        return _out(self._phi_all(s)[2])

    def psi(self, s: ArrayLike) -> Array:
        """Chord attitude psi from the forward stroke direction, upward:
        alpha_d in the downstroke, pi - alpha_u in the upstroke, flips
        centred on the reversals (ventral at s = 1/2 rising, dorsal at
        s = 0 falling)."""
        return _out(self._psi_all(s)[0])

    def dpsi(self, s: ArrayLike) -> Array:
        """d psi / dt (CFD time) at cycle fraction s."""
        return _out(self._psi_all(s)[1])

    def ddpsi(self, s: ArrayLike) -> Array:
        """d² psi / dt² (CFD time) at cycle fraction s."""
        return _out(self._psi_all(s)[2])

    def frame(self, t: ArrayLike) -> FrameState:
        """The right wing's frame at CFD time(s) t.

        Parameters
        ----------
        t : float or array_like
            CFD time (c̄/U); t = 0 is the dorsal reversal.

        Returns
        -------
        FrameState
        """
        t = np.asarray(t, dtype=float)
        s = t / self.tau_c
        v_cm = _vec(self.u_plus, 0.0, self.w_plus)
        return _compose(
            t, self.beta, self._phi_all(s), self._psi_all(s), self.r_hinge,
            (v_cm, np.zeros(3)), self.q,
        )


@dataclass(frozen=True)
class BodyMotion:
    """The body's motion at one instant or an array of instants, CFD units.

    Attributes
    ----------
    v_cm : ndarray, shape (..., 3)
        CM velocity relative to the still air, body components (U).
    dv_cm : ndarray, shape (..., 3)
        Time derivative of those body components (U²/c̄).
    q, dq : ndarray, shape (...)
        Pitch rate (U/c̄), nose-up positive, and its time derivative.
    """

    v_cm: Array
    dv_cm: Array
    q: Array
    dq: Array


class ControlSignal(Protocol):
    """The four controls as functions of CFD time: ``(c, dc, ddc)``, each of
    shape ``t.shape + (4,)``, in the order ΔΦ, Δα1, Δφ̄, Δα2 (radians and
    their CFD-time derivatives)."""

    def __call__(self, t: Array) -> tuple[Array, Array, Array]:
        ...


class BodySignal(Protocol):
    """The body's motion as a function of CFD time."""

    def __call__(self, t: Array) -> BodyMotion:
        ...


@dataclass(frozen=True, eq=False)
class FreeKinematics:
    """Flapping kinematics whose controls and body motion vary in time: the
    wing motion of a body in free flight (docs/method.md §3; the free-flight
    simulation of ``derivs simulate`` supplies both signals).

    ``base`` gives the fixed kinematics (its own controls already applied,
    its body motion unused); ``controls(t)`` adds ΔΦ, Δα1, Δφ̄, Δα2 as in
    :meth:`FlappingKinematics.from_case`, with their rates entering the
    flapping and flip rates; ``body(t)`` gives the CM velocity, pitch rate
    and their rates.  The signals are called with the time array of
    :meth:`frame` and may change between calls (a flight simulation extends
    them step by step), so the motion is what they say at the moment of the
    call.
    """

    base: FlappingKinematics
    controls: ControlSignal
    body: BodySignal

    @property
    def period(self) -> float:
        """The wing-beat cycle of the base kinematics, tau_c."""
        return self.base.tau_c

    def frame(self, t: ArrayLike) -> FrameState:
        """The right wing's frame at CFD time(s) t."""
        k = self.base
        t = np.asarray(t, dtype=float)
        s = t / k.tau_c
        c, dc, ddc = (np.asarray(x, dtype=float) for x in self.controls(t))
        b = self.body(t)
        Phi = (k.Phi + c[..., 0], dc[..., 0], ddc[..., 0])
        phi_bar = (k.phi_bar + c[..., 2], dc[..., 2], ddc[..., 2])
        alpha_d = tuple(base + x[..., 1] + x[..., 3]
                        for base, x in zip((k.alpha_d, 0.0, 0.0), (c, dc, ddc)))
        alpha_u = tuple(base + x[..., 1] - x[..., 3]
                        for base, x in zip((k.alpha_u, 0.0, 0.0), (c, dc, ddc)))
        return _compose(
            t, k.beta, _stroke(s, k.tau_c, Phi, phi_bar),
            _attitude(s, k.tau_c, k.flip_fraction, alpha_d, alpha_u), k.r_hinge,
            (np.asarray(b.v_cm, dtype=float), np.asarray(b.dv_cm, dtype=float)),
            np.asarray(b.q, dtype=float), np.asarray(b.dq, dtype=float),
        )


@dataclass(frozen=True)
class RevolvingWing:
    """Validation motion: a wing revolving about the vertical axis through its
    root at constant angle of attack, started smoothly from rest (the
    revolving-wing experiments of Usherwood & Ellington).

    The body frame is the fixed tank: x, y, z (down) with the wing root at
    the origin, the span along +y at t = 0 and the wing moving towards +x,
    leading edge up.  The angular speed rises as Omega_0 F(t/T) (the flip law
    F, so the angular acceleration starts and ends at zero) to
    Omega_0 = 1/r2, where the r2 section moves at unit speed (U).

    Attributes
    ----------
    alpha : float
        Angle of attack (radians).
    r2 : float
        Radius of the section that reaches unit speed, units c̄ (for a case:
        ``ref.r2 / ref.c``).
    ramp_time : float
        Duration T of the start (CFD time), > 0.
    """

    alpha: float
    r2: float
    ramp_time: float

    def __post_init__(self) -> None:
        if not self.r2 > 0.0 or not self.ramp_time > 0.0:
            raise ValueError("r2 and ramp_time must be positive")

    @property
    def period(self) -> None:
        """Not periodic."""
        return None

    def distance(self, t: ArrayLike) -> Array:
        """Chords travelled by the r2 section since the start."""
        return _out(_smooth_start(t, self.ramp_time)[0])

    def frame(self, t: ArrayLike) -> FrameState:
        """The wing frame at CFD time(s) t (at rest for t <= 0)."""
        t = np.asarray(t, dtype=float)
        dist, speed, accel = _smooth_start(t, self.ramp_time)
        # moving forward means phi decreasing (phi > 0 towards the tail)
        phi = (-dist / self.r2, -speed / self.r2, -accel / self.r2)
        psi = (np.full(t.shape, self.alpha), np.zeros(t.shape), np.zeros(t.shape))
        return _compose(t, 0.0, phi, psi, np.zeros(3), (np.zeros(3), np.zeros(3)), 0.0)


@dataclass(frozen=True)
class TranslatingWing:
    """Validation motion: a wing translating at constant angle of attack,
    started smoothly from rest to unit speed.

    The body frame is the carriage that moves with the wing (x forward along
    the motion, z down), so the wing frame's origin stays at the body origin
    and the carriage moves at speed F(t/T) (the flip law) along +x, then at
    unit speed.  The span is along +y, the chord at angle alpha to +x,
    leading edge up.

    Attributes
    ----------
    alpha : float
        Angle of attack (radians).
    ramp_time : float
        Duration T of the start (CFD time), > 0.
    """

    alpha: float
    ramp_time: float

    def __post_init__(self) -> None:
        if not self.ramp_time > 0.0:
            raise ValueError("ramp_time must be positive")

    @property
    def period(self) -> None:
        """Not periodic."""
        return None

    def distance(self, t: ArrayLike) -> Array:
        """Chords travelled since the start."""
        return _out(_smooth_start(t, self.ramp_time)[0])

    def frame(self, t: ArrayLike) -> FrameState:
        """The wing frame at CFD time(s) t (at rest for t <= 0)."""
        t = np.asarray(t, dtype=float)
        _, speed, accel = _smooth_start(t, self.ramp_time)
        zero = np.zeros(t.shape)
        phi = (zero, zero, zero)
        psi = (np.full(t.shape, self.alpha), zero, zero)
        v_cm = (_vec(speed, zero, zero), _vec(accel, zero, zero))
        return _compose(t, 0.0, phi, psi, np.zeros(3), v_cm, 0.0)
