"""From the right wing's surface loads to the insect's force and moment
coefficients (docs/method.md §3, §4, §7, §12).

The flow solver gives the right wing's force F_w and its moment about the
hinge M_w in wing-frame components, CFD units (rho U² c̄² and rho U² c̄³).
Here they become body-axis loads about the centre of mass,

    F_b = R_bw F_w,    M_cm = R_bw M_w + r_H x F_b    (r_H = origin_b),

the left wing is the mirror image in the body x-z plane (a force maps as
P F, a moment as -P M, P = diag(1, -1, 1)), and both wings together give

    C_H = X⁺,  C_V = -Z⁺,  C_M = M⁺,
    X⁺ = X / (½ rho U² St) = 2 X_cfd / (St/c̄²),  M⁺ = 2 M_cfd / (St/c̄²).

Every function works on one instant or on arrays of instants: the loads
carry the time axes in front of their last axis (length 3), and a batched
:class:`~flapcfd.wing.kinematics.FrameState` must have the same time axes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from flapcfd.wing.kinematics import MIRROR, FrameState

if TYPE_CHECKING:
    from flapcfd.case import Reference

__all__ = ["body_loads", "mirror_loads", "both_wings", "st_c2", "coefficients",
           "revolving_lift_drag"]

Array = npt.NDArray[np.float64]


def body_loads(state: FrameState, F_w: npt.ArrayLike, M_w: npt.ArrayLike) -> tuple[Array, Array]:
    """The right wing's force and moment about the CM in body axes.

    Parameters
    ----------
    state : FrameState
        The right wing's frame (gives R_bw and the hinge position r_H).
    F_w : array_like, shape (..., 3)
        Force on the wing, wing components, units rho U² c̄².
    M_w : array_like, shape (..., 3)
        Moment about the wing-frame origin (the hinge), wing components,
        units rho U² c̄³.

    Returns
    -------
    F_b, M_cm : ndarray, shape (..., 3)
        Force in body axes and moment about the CM, M_cm = R_bw M_w + r_H x F_b.
    """
    R = state.R_bw
    F_b = np.matmul(R, np.asarray(F_w, dtype=float)[..., None])[..., 0]
    M_b = np.matmul(R, np.asarray(M_w, dtype=float)[..., None])[..., 0]
    return F_b, M_b + np.cross(state.origin_b, F_b)


def mirror_loads(F_b: npt.ArrayLike, M_b: npt.ArrayLike) -> tuple[Array, Array]:
    """The left wing's loads from the right wing's (body axes, about a point
    in the symmetry plane such as the CM).

    Parameters
    ----------
    F_b, M_b : array_like, shape (..., 3)
        The right wing's force and moment.

    Returns
    -------
    F_left, M_left : ndarray, shape (..., 3)
        P F_b and -P M_b with P = diag(1, -1, 1): the force is a polar
        vector, the moment an axial one.
    """
    return np.asarray(F_b, dtype=float) * MIRROR, -np.asarray(M_b, dtype=float) * MIRROR


def both_wings(state: FrameState, F_w: npt.ArrayLike, M_w: npt.ArrayLike) -> tuple[Array, Array]:
    """Force and moment about the CM of both wings, body axes, CFD units.

    Parameters are those of :func:`body_loads`.  The x and z force and the
    pitching (y) moment are twice the right wing's; the other components
    cancel (they come out as exact zeros).

    Returns
    -------
    F, M : ndarray, shape (..., 3)
    """
    F_r, M_r = body_loads(state, F_w, M_w)
    F_l, M_l = mirror_loads(F_r, M_r)
    return F_r + F_l, M_r + M_l


def st_c2(ref: Reference) -> float:
    """Area of both wings in CFD units, St/c̄² (= 2 R/c̄ for c̄ = S/R)."""
    return ref.St / ref.c**2


def coefficients(
    state: FrameState, F_w: npt.ArrayLike, M_w: npt.ArrayLike, St_c2: float
) -> tuple[Array, Array, Array]:
    """The insect's force and pitching-moment coefficients (docs/method.md §4, §7).

    Parameters
    ----------
    state : FrameState
        The right wing's frame.
    F_w, M_w : array_like, shape (..., 3)
        The right wing's force and moment about the hinge, wing components,
        CFD units (see :func:`body_loads`).
    St_c2 : float
        Area of both wings over c̄² (:func:`st_c2`).

    Returns
    -------
    CV, CH, CM : ndarray, shape (...)
        C_V = -Z⁺, C_H = X⁺, C_M = M⁺ (nose-up positive) of both wings about
        the CM, on ½ rho U² St and ½ rho U² St c̄.
    """
    F, M = both_wings(state, F_w, M_w)
    scale = 2.0 / St_c2
    return -scale * F[..., 2], scale * F[..., 0], scale * M[..., 1]


def revolving_lift_drag(motion, t: np.ndarray, F_w: np.ndarray, area: float,
              r: float) -> tuple[np.ndarray, np.ndarray]:
    """Lift and drag coefficients of one wing on ½ρU²S (U = 1, the speed
    of the section at radius r once started).

    Lift is the upward (−z) body component of the force, drag the component
    against the horizontal direction of motion of the section at radius r.

    Parameters
    ----------
    motion : object
        The wing's motion (``frame(t)`` for an array of times).
    t : ndarray
        CFD times of the samples.
    F_w : ndarray, shape (len(t), 3)
        Force on the wing, wing components, ρU²c².
    area : float
        Area of one wing, S/c².
    r : float
        Radius of the reference section, units c.
    """
    fr = motion.frame(np.asarray(t, dtype=float))
    F_b = np.einsum("nij,nj->ni", fr.R_bw, F_w)
    u_w = fr.V + np.cross(fr.Omega, np.array([0.0, r, 0.0]))
    e = np.einsum("nij,nj->ni", fr.R_bw, u_w)
    e[:, 2] = 0.0
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    q = 0.5 * area
    return -F_b[:, 2] / q, -np.einsum("ni,ni->n", F_b, e) / q
