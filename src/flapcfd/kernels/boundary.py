"""Ghost cells, wall pressure and wall loads.

A boundary side is given by its ``axis`` (0, 1, 2 for i, j, k), ``hi``
(0: index 0, 1: the last index) and per boundary face a kind code, the
outward unit normal, the face centroid and the outward area vector.  Two
ghost layers are filled per side; edge and corner ghosts are never read
(every stencil is one-directional or face-neighbour only).

Kinds:

* PERIODIC: the ghosts are the cells at the other end of the axis.
* WALL: no-slip moving wall, u_ghost = 2 u_g(x_f) − u_in (layer 2 mirrors
  the second cell), so the face value is u_g; the pressure ghost carries
  the normal momentum equation at the wall, ∂p/∂n = (−a_wall + ν∇²u)·n,
  a_wall = dV + dΩ×x + Ω×(V + Ω×x) (see :func:`wall_pressure`).  The
  wall face's flux itself is exact, not upwinded (:func:`~.flux.wall_flux`).
* CUT (axis 0, low side only): the sheet beyond the root and tip; the
  ghosts are the cells on the other side of the sheet, j → nj−1−j (cell
  index; node index NJ−2−j), never a wall value.
* FARFIELD: characteristic condition: q_ghost = q_∞ + P₊(q_in − q_∞), P₊
  the projector on the characteristics leaving the domain (relative normal
  velocity, so the far boundary's motion through the still air counts).
* DIRICHLET: ghost values given (manufactured solutions).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ._jit import kernel
from .codes import CUT, FARFIELD, PERIODIC, WALL
from .flux import PAD, ac_outgoing_times, face_visc


@kernel(inline="always")
def _pidx(axis, pos, A, B):
    if axis == 0:
        return pos, A, B
    if axis == 1:
        return A, pos, B
    return A, B, pos


@kernel(inline="always")
def _layers(n, hi):
    """Padded positions (ghost 1, ghost 2, cell 1, cell 2) along the axis and
    the periodic sources of ghosts 1 and 2."""
    if hi:
        return n + PAD, n + PAD + 1, n + PAD - 1, n + PAD - 2, PAD, PAD + 1
    return PAD - 1, PAD - 2, PAD, PAD + 1, n + PAD - 1, n + PAD - 2


@kernel(inline="always")
def _copy(dst, src, G, C, nc):
    for c in range(nc):
        dst[G[0], G[1], G[2], c] = src[C[0], C[1], C[2], c]


@kernel(parallel=True)
def fill_ghosts(q, axis, hi, codes, nrm, xf, dval, V, Om, qinf, beta):
    """Fill the two ghost layers of ``q`` on one side (pressure of WALL
    ghosts provisional, set by :func:`wall_pressure`)."""
    n = q.shape[axis] - 2 * PAD
    nmir = q.shape[1] - 2 * PAD
    g1, g2, c1, c2, p1, p2 = _layers(n, hi)
    na, nb = codes.shape
    for a in prange(na):
        A = a + PAD
        for b in range(nb):
            B = b + PAD
            code = codes[a, b]
            G1 = _pidx(axis, g1, A, B)
            G2 = _pidx(axis, g2, A, B)
            C1 = _pidx(axis, c1, A, B)
            C2 = _pidx(axis, c2, A, B)
            if code == PERIODIC:
                _copy(q, q, G1, _pidx(axis, p1, A, B), 4)
                _copy(q, q, G2, _pidx(axis, p2, A, B), 4)
            elif code == CUT:
                Am = nmir - 1 - a + PAD
                _copy(q, q, G1, (c1, Am, B), 4)
                _copy(q, q, G2, (c2, Am, B), 4)
            elif code == WALL:
                x, y, z = xf[a, b, 0], xf[a, b, 1], xf[a, b, 2]
                uw = (V[0] + Om[1] * z - Om[2] * y, V[1] + Om[2] * x - Om[0] * z,
                      V[2] + Om[0] * y - Om[1] * x)
                for c in range(3):
                    q[G1[0], G1[1], G1[2], c + 1] = 2.0 * uw[c] - q[C1[0], C1[1], C1[2], c + 1]
                    q[G2[0], G2[1], G2[2], c + 1] = 2.0 * uw[c] - q[C2[0], C2[1], C2[2], c + 1]
                q[G1[0], G1[1], G1[2], 0] = q[C1[0], C1[1], C1[2], 0]
                q[G2[0], G2[1], G2[2], 0] = q[C2[0], C2[1], C2[2], 0]
            elif code == FARFIELD:
                x, y, z = xf[a, b, 0], xf[a, b, 1], xf[a, b, 2]
                nx, ny, nz = nrm[a, b, 0], nrm[a, b, 1], nrm[a, b, 2]
                wn = ((V[0] + Om[1] * z - Om[2] * y) * nx + (V[1] + Om[2] * x - Om[0] * z) * ny
                      + (V[2] + Om[0] * y - Om[1] * x) * nz)
                qi = q[C1[0], C1[1], C1[2]]
                o = ac_outgoing_times(qi[1], qi[2], qi[3], nx, ny, nz, wn, beta,
                                      qi[0] - qinf[0], qi[1] - qinf[1], qi[2] - qinf[2],
                                      qi[3] - qinf[3])
                for c in range(4):
                    q[G1[0], G1[1], G1[2], c] = qinf[c] + o[c]
                    q[G2[0], G2[1], G2[2], c] = qinf[c] + o[c]
            else:  # DIRICHLET
                for c in range(4):
                    q[G1[0], G1[1], G1[2], c] = dval[0, a, b, c]
                    q[G2[0], G2[1], G2[2], c] = dval[1, a, b, c]


@kernel(parallel=True)
def fill_ghost_gradients(grad, axis, hi, codes):
    """First ghost layer of the cell gradients: the real cell's gradient for
    PERIODIC and CUT, else the linear extrapolation 2 g₁ − g₂ from the two
    adjacent cells, so that the face mean ½(g_ghost + g₁) is a second-order
    face gradient (the face gradient's compact normal correction then fixes
    the normal part)."""
    n = grad.shape[axis] - 2 * PAD
    nmir = grad.shape[1] - 2 * PAD
    g1, g2, c1, c2, p1, p2 = _layers(n, hi)
    na, nb = codes.shape
    for a in prange(na):
        A = a + PAD
        for b in range(nb):
            B = b + PAD
            code = codes[a, b]
            G1 = _pidx(axis, g1, A, B)
            if code == PERIODIC:
                _copy(grad, grad, G1, _pidx(axis, p1, A, B), 9)
            elif code == CUT:
                _copy(grad, grad, G1, (c1, nmir - 1 - a + PAD, B), 9)
            elif n > 1:
                C1 = _pidx(axis, c1, A, B)
                C2 = _pidx(axis, c2, A, B)
                for c in range(9):
                    grad[G1[0], G1[1], G1[2], c] = (2.0 * grad[C1[0], C1[1], C1[2], c]
                                                    - grad[C2[0], C2[1], C2[2], c])
            else:
                _copy(grad, grad, G1, _pidx(axis, c1, A, B), 9)


@kernel
def cell_laplacian(q, grad, Gi, Gj, Gk, vol, i, j, k):
    """∇²u of interior cell (i, j, k) from its six viscous face gradients
    (``Gi``, ``Gj``, ``Gk``: the face geometry, :func:`~.flux.face_geometry`)."""
    I, J, K = i + PAD, j + PAD, k + PAD
    a = face_visc(q, grad, Gi, I + 1, J, K, 1, 0, 0)
    b = face_visc(q, grad, Gi, I, J, K, 1, 0, 0)
    c = face_visc(q, grad, Gj, I, J + 1, K, 0, 1, 0)
    d = face_visc(q, grad, Gj, I, J, K, 0, 1, 0)
    e = face_visc(q, grad, Gk, I, J, K + 1, 0, 0, 1)
    f = face_visc(q, grad, Gk, I, J, K, 0, 0, 1)
    rv = 1.0 / vol[i, j, k]
    return ((a[0] - b[0] + c[0] - d[0] + e[0] - f[0]) * rv,
            (a[1] - b[1] + c[1] - d[1] + e[1] - f[1]) * rv,
            (a[2] - b[2] + c[2] - d[2] + e[2] - f[2]) * rv)


@kernel
def wall_pressure(q, grad, xcg, Gi, Gj, Gk, vol, axis, hi, codes, nrm, xf, V, Om, dV, dOm, nu,
                  viscous):
    """Pressure ghosts of WALL faces from ∂p/∂n = (−a_wall + ν∇²u)·n.

    The viscous term (``viscous`` = 1) uses ∇²u of the wall cell, built from
    the velocity ghosts already in place; ``viscous`` = 0 drops it.
    """
    n = q.shape[axis] - 2 * PAD
    g1, g2, c1, c2, p1, p2 = _layers(n, hi)
    na, nb = codes.shape
    for a in range(na):
        A = a + PAD
        for b in range(nb):
            if codes[a, b] != WALL:
                continue
            B = b + PAD
            x, y, z = xf[a, b, 0], xf[a, b, 1], xf[a, b, 2]
            nx, ny, nz = nrm[a, b, 0], nrm[a, b, 1], nrm[a, b, 2]
            ug0 = V[0] + Om[1] * z - Om[2] * y
            ug1 = V[1] + Om[2] * x - Om[0] * z
            ug2 = V[2] + Om[0] * y - Om[1] * x
            ax = dV[0] + dOm[1] * z - dOm[2] * y + Om[1] * ug2 - Om[2] * ug1
            ay = dV[1] + dOm[2] * x - dOm[0] * z + Om[2] * ug0 - Om[0] * ug2
            az = dV[2] + dOm[0] * y - dOm[1] * x + Om[0] * ug1 - Om[1] * ug0
            dpdn = -(ax * nx + ay * ny + az * nz)
            C1 = _pidx(axis, c1, A, B)
            if viscous:
                lx, ly, lz = cell_laplacian(q, grad, Gi, Gj, Gk, vol,
                                            C1[0] - PAD, C1[1] - PAD, C1[2] - PAD)
                dpdn += nu * (lx * nx + ly * ny + lz * nz)
            for gpos, cpos in ((g1, c1), (g2, c2)):
                G = _pidx(axis, gpos, A, B)
                C = _pidx(axis, cpos, A, B)
                dn = ((xcg[G[0], G[1], G[2], 0] - xcg[C[0], C[1], C[2], 0]) * nx
                      + (xcg[G[0], G[1], G[2], 1] - xcg[C[0], C[1], C[2], 1]) * ny
                      + (xcg[G[0], G[1], G[2], 2] - xcg[C[0], C[1], C[2], 2]) * nz)
                q[G[0], G[1], G[2], 0] = q[C[0], C[1], C[2], 0] + dpdn * dn


@kernel
def wall_loads(q, grad, xcg, axis, hi, codes, sface, xf, nu, out):
    """Add the force and the moment about the origin that the fluid exerts
    on the WALL faces of one side to ``out[0:3]``, ``out[3:6]``.

    Traction σ·n with σ = −p I + ν(∇u + ∇uᵀ), n into the fluid; p and ∇u at
    the face from the cell and its ghost (the same face values the fluxes
    use).
    """
    n = q.shape[axis] - 2 * PAD
    g1, g2, c1, c2, p1, p2 = _layers(n, hi)
    na, nb = codes.shape
    gt = np.empty((3, 3))
    for a in range(na):
        A = a + PAD
        for b in range(nb):
            if codes[a, b] != WALL:
                continue
            B = b + PAD
            G = _pidx(axis, g1, A, B)
            C = _pidx(axis, c1, A, B)
            # area vector into the fluid
            sx, sy, sz = -sface[a, b, 0], -sface[a, b, 1], -sface[a, b, 2]
            pf = 0.5 * (q[C[0], C[1], C[2], 0] + q[G[0], G[1], G[2], 0])
            dx = xcg[C[0], C[1], C[2], 0] - xcg[G[0], G[1], G[2], 0]
            dy = xcg[C[0], C[1], C[2], 1] - xcg[G[0], G[1], G[2], 1]
            dz = xcg[C[0], C[1], C[2], 2] - xcg[G[0], G[1], G[2], 2]
            dd = dx * dx + dy * dy + dz * dz
            for m in range(3):
                g0 = 0.5 * (grad[C[0], C[1], C[2], 3 * m] + grad[G[0], G[1], G[2], 3 * m])
                g1_ = 0.5 * (grad[C[0], C[1], C[2], 3 * m + 1] + grad[G[0], G[1], G[2], 3 * m + 1])
                g2_ = 0.5 * (grad[C[0], C[1], C[2], 3 * m + 2] + grad[G[0], G[1], G[2], 3 * m + 2])
                corr = (q[C[0], C[1], C[2], m + 1] - q[G[0], G[1], G[2], m + 1]
                        - (g0 * dx + g1_ * dy + g2_ * dz)) / dd
                gt[m, 0] = g0 + corr * dx
                gt[m, 1] = g1_ + corr * dy
                gt[m, 2] = g2_ + corr * dz
            s = (sx, sy, sz)
            fx = -pf * sx
            fy = -pf * sy
            fz = -pf * sz
            for d in range(3):
                fx += nu * (gt[0, d] + gt[d, 0]) * s[d]
                fy += nu * (gt[1, d] + gt[d, 1]) * s[d]
                fz += nu * (gt[2, d] + gt[d, 2]) * s[d]
            x, y, z = xf[a, b, 0], xf[a, b, 1], xf[a, b, 2]
            out[0] += fx
            out[1] += fy
            out[2] += fz
            out[3] += y * fz - z * fy
            out[4] += z * fx - x * fz
            out[5] += x * fy - y * fx


@kernel
def first_nonfinite(q):
    """Padded-free index (i, j, k, c) of the first non-finite interior value,
    or (−1, −1, −1, −1)."""
    ni, nj, nk = q.shape[0] - 2 * PAD, q.shape[1] - 2 * PAD, q.shape[2] - 2 * PAD
    for i in range(ni):
        for j in range(nj):
            for k in range(nk):
                for c in range(4):
                    if not math.isfinite(q[i + PAD, j + PAD, k + PAD, c]):
                        return i, j, k, c
    return -1, -1, -1, -1
