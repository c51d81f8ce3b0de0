"""Finite-volume metrics of a structured grid with bilinear faces.

Every face is the bilinear patch through its four nodes.  On such a patch
x(s, t) is bilinear and dS = x_s × x_t ds dt is bilinear too, so the face
integrals

    S = ∫ dS,   M = ∫ x × dS,   ∫ x·dS,   ∫ x∘x∘dS

are polynomials of degree ≤ 3 in s and in t and a 2 × 2 Gauss rule gives
them exactly.  Neighbouring patches share their straight edges, so each cell
is closed and Σ±S = 0, Σ±M = 0 hold to round-off (∮ dS = 0 and
∮ x × dS = −∫ ∇×x dV = 0): the grid flux ∫ u_g·dS = V·S + Ω·M of a rigid
motion then satisfies the discrete geometric conservation law exactly.
Volumes follow from V = ⅓ ∮ x·dS and centroids from ∫ x_i dV = ½ ∮ x_i² dS_i.

Array conventions are those of ``docs/architecture.md``: nodes (NI, NJ, NK,
3); face vectors point towards increasing index whatever the handedness of
the index directions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Metrics", "compute_metrics", "face_integrals", "closure_errors"]

_G = 0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)  # 2-point Gauss on [0, 1]


def face_integrals(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray):
    """Exact integrals over bilinear patches with corners a, b, c, d (cyclic).

    Parameters
    ----------
    a, b, c, d : ndarray, shape (..., 3)
        Corners in order, x(s, t) = (1−s)(1−t) a + s(1−t) b + s t c + (1−s) t d.

    Returns
    -------
    S, M, xdS, xxdS : ndarray, shape (..., 3), (..., 3), (...), (..., 3)
        ∫dS, ∫x × dS, ∫x·dS and ∫(x_i² dS_i)_i, with dS = x_s × x_t ds dt.
    """
    S = np.zeros(np.broadcast_shapes(a.shape, b.shape), dtype=np.float64)
    M = np.zeros_like(S)
    xx = np.zeros_like(S)
    xd = np.zeros(S.shape[:-1])
    for s in _G:
        for t in _G:
            x = (1 - s) * (1 - t) * a + s * (1 - t) * b + s * t * c + (1 - s) * t * d
            xs = (1 - t) * (b - a) + t * (c - d)
            xt = (1 - s) * (d - a) + s * (c - b)
            dS = 0.25 * np.cross(xs, xt)  # Gauss weight 1/4 on the unit square
            S += dS
            M += np.cross(x, dS)
            xd += np.einsum("...i,...i->...", x, dS)
            xx += x * x * dS
    return S, M, xd, xx


@dataclass(frozen=True)
class Metrics:
    """Face vectors, face moments, volumes and centroids (see module doc).

    Shapes for nodes (NI, NJ, NK): cells (NI−1, NJ−1, NK−1); i-faces
    (NI, NJ−1, NK−1); j-faces (NI−1, NJ, NK−1); k-faces (NI−1, NJ−1, NK).
    """

    vol: np.ndarray
    xc: np.ndarray
    Si: np.ndarray
    Sj: np.ndarray
    Sk: np.ndarray
    Mi: np.ndarray
    Mj: np.ndarray
    Mk: np.ndarray
    xi: np.ndarray
    xj: np.ndarray
    xk: np.ndarray
    right_handed: bool

    @property
    def shape(self) -> tuple[int, int, int]:
        """Shape of the cell arrays, (NI−1, NJ−1, NK−1)."""
        return self.vol.shape


def _faces(nodes: np.ndarray, axis: int):
    """Corners of the faces normal to index ``axis``, cyclic in the order
    (axis+1, axis+2), so that x_s × x_t points to +axis for a right-handed
    index triple."""
    n = nodes
    e1, e2 = (axis + 1) % 3, (axis + 2) % 3

    def sl(o1: int, o2: int):
        idx = [slice(None)] * 3
        idx[e1] = slice(o1, n.shape[e1] - 1 + o1)
        idx[e2] = slice(o2, n.shape[e2] - 1 + o2)
        return n[tuple(idx)]

    return sl(0, 0), sl(1, 0), sl(1, 1), sl(0, 1)


def _close(fi: np.ndarray, fj: np.ndarray, fk: np.ndarray) -> np.ndarray:
    """Per-cell sum of face quantities with the outward sign (high − low)."""
    return (fi[1:] - fi[:-1]) + (fj[:, 1:] - fj[:, :-1]) + (fk[:, :, 1:] - fk[:, :, :-1])


def compute_metrics(nodes: np.ndarray) -> Metrics:
    """Metrics of the grid ``nodes`` (NI, NJ, NK, 3), exact for bilinear faces.

    Raises
    ------
    ValueError
        If the array has the wrong shape or contains non-finite values.
    """
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    if nodes.ndim != 4 or nodes.shape[3] != 3 or min(nodes.shape[:3]) < 2:
        raise ValueError(f"grid nodes must have shape (NI, NJ, NK, 3), got {nodes.shape}")
    if not np.all(np.isfinite(nodes)):
        raise ValueError("grid nodes contain non-finite coordinates")
    S, M, XD, XX, XF = [], [], [], [], []
    for axis in range(3):
        s, m, xd, xx = face_integrals(*_faces(nodes, axis))
        # face centroid: ∫ x (n̂·dS) / |S| with n̂ = S/|S| (a polynomial, exact)
        area2 = np.einsum("...i,...i->...", s, s)
        xf = np.zeros_like(s)
        a, b, c, d = _faces(nodes, axis)
        for gs in _G:
            for gt in _G:
                x = (1 - gs) * (1 - gt) * a + gs * (1 - gt) * b + gs * gt * c + (1 - gs) * gt * d
                xs = (1 - gt) * (b - a) + gt * (c - d)
                xt = (1 - gs) * (d - a) + gs * (c - b)
                w = 0.25 * np.einsum("...i,...i->...", np.cross(xs, xt), s)
                xf += x * w[..., None]
        with np.errstate(invalid="ignore", divide="ignore"):
            xf = np.where(area2[..., None] > 0, xf / area2[..., None], 0.25 * (a + b + c + d))
        S.append(s), M.append(m), XD.append(xd), XX.append(xx), XF.append(xf)

    vol = _close(*XD) / 3.0
    sign = 1.0 if vol.sum() >= 0 else -1.0
    vol = sign * vol
    xc = 0.5 * sign * _close(*XX) / np.where(vol == 0, 1.0, vol)[..., None]
    return Metrics(
        vol=vol, xc=xc,
        Si=sign * S[0], Sj=sign * S[1], Sk=sign * S[2],
        Mi=sign * M[0], Mj=sign * M[1], Mk=sign * M[2],
        xi=XF[0], xj=XF[1], xk=XF[2],
        right_handed=sign > 0,
    )


def closure_errors(m: Metrics) -> tuple[float, float]:
    """Largest per-cell |Σ±S| and |Σ±M|, relative to the cell's largest face
    area (and that area times the cell's distance from the origin plus its
    size, for M)."""
    cs = _close(m.Si, m.Sj, m.Sk)
    cm = _close(m.Mi, m.Mj, m.Mk)
    amax = np.maximum.reduce([
        np.linalg.norm(m.Si[1:], axis=-1), np.linalg.norm(m.Si[:-1], axis=-1),
        np.linalg.norm(m.Sj[:, 1:], axis=-1), np.linalg.norm(m.Sj[:, :-1], axis=-1),
        np.linalg.norm(m.Sk[:, :, 1:], axis=-1), np.linalg.norm(m.Sk[:, :, :-1], axis=-1),
    ])
    amax = np.where(amax > 0, amax, 1.0)
    size = np.sqrt(amax)
    rs = np.linalg.norm(cs, axis=-1) / amax
    rm = np.linalg.norm(cm, axis=-1) / (amax * (np.linalg.norm(m.xc, axis=-1) + size))
    return float(rs.max()), float(rm.max())
