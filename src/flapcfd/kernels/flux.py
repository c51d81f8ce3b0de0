"""Face fluxes of the artificial-compressibility system in the wing frame.

State per cell q = (p, u, v, w): pressure and absolute velocity in wing-frame
components.  Through a face with area vector S (from the left cell L to the
right cell R) and grid flux W = ∫u_g·dS = V·S + Ω·M the inviscid flux is

    F(q) = ( β U,  u (U − W) + p S ),   U = u·S,

and its Jacobian is A = [[0, β Sᵀ], [S, (U − W) I + u Sᵀ]].

Dissipation matrix (flux-difference splitting, Rogers & Kwak style)
-----------------------------------------------------------------
The numerical flux is F = ½[F(q_L) + F(q_R)] − ½|A(q̄)| (q_R − q_L) with
q̄ = ½(q_L + q_R).  The arithmetic mean is the exact Roe average of this
system: F is at most quadratic in u, so F(q_R) − F(q_L) = A(q̄)(q_R − q_L)
holds identically, and the flux reduces to the upwind flux F(q_L) or F(q_R)
when all characteristic speeds have one sign.  A is diagonalisable with real
eigenvalues

    λ₀ = U − W (twice: the two tangential velocity directions, relative
                 normal speed),
    λ± = (U − W/2) ± sqrt((U − W/2)² + β|S|²)    (λ₊ > 0 > λ₋),

the eigen-structure of the AC system with the relative normal velocity
(for W = 0 it is Rogers & Kwak's U ± sqrt(U² + β|S|²)).  Because A has at
most three distinct eigenvalues, |A| = R|Λ|R⁻¹ equals the quadratic
p(A) that interpolates |λ| at λ₊, λ₀, λ₋ (Sylvester), evaluated in Newton
form with two matrix-vector products.  The divided differences stay bounded
when λ₀ approaches λ₊ or λ₋ (their sign-split forms never divide by a small
number), so no eigenvector matrix, which degenerates there, is needed.

β of the pseudo time (``beta_tau``): the β above is the discretisation's
(it sets the dissipation, so the flow); the sweeps may iterate with
another, β_τ.  The residual kernels then return the continuity row times
β_τ/β — the system diag(β_τ/β, 1, 1, 1) R = 0, whose solution is that of
R = 0 — and the faces' coefficients from max|λ(A(β_τ))|: the row-scaled
Jacobian's inviscid part is exactly A(β_τ).

Reconstruction: MUSCL κ = 1/3 without limiter (third-order upwind-biased in
index space), or first order.

Viscous flux (Laplacian form, docs/method.md §7): −ν (∇u)_f · S with the face gradient

    (∇u)_f = ḡ + [(u_R − u_L) − ḡ·d] ⊗ d / |d|²,   d = x_R − x_L,

ḡ the mean of the two Green–Gauss cell gradients: second order on smooth
grids, all metric terms kept (the cross-derivatives come from ḡ), and the
d-directional part is the compact difference, so there is no odd-even
decoupling.
The face kernels take it as ḡ·T + (u_R − u_L) d·S/|d|² with T = S −
(d·S/|d|²) d, from the per-face geometry of :func:`face_geometry` (the grid
is rigid in the wing frame, so it is made once).

Array layout: cell arrays are padded by two ghost layers on every side,
shape (ni+4, nj+4, nk+4, c); interior cell (i, j, k) is at (i+2, j+2, k+2).
Face arrays are unpadded with the metrics' shapes.  The residual R (ni, nj,
nk, 4) collects the outward fluxes, so that vol dq/dτ = −R.
"""

from __future__ import annotations

import math

from numba import prange

from ._jit import kernel
from .codes import WALL

PAD = 2


@kernel(inline="always")
def ac_jac_times(p, ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3):
    """A(q; S, W) v for the AC flux Jacobian (see module doc)."""
    sv = sx * v1 + sy * v2 + sz * v3
    ur = ux * sx + uy * sy + uz * sz - w
    return (
        beta * sv,
        sx * v0 + ur * v1 + ux * sv,
        sy * v0 + ur * v2 + uy * sv,
        sz * v0 + ur * v3 + uz * sv,
    )


@kernel(inline="always")
def ac_eigenvalues(ux, uy, uz, sx, sy, sz, w, beta):
    """(λ₊, λ₀, λ₋) of A(q; S, W): λ₀ = U − W, λ± = h ± sqrt(h² + β|S|²)."""
    un = ux * sx + uy * sy + uz * sz
    h = un - 0.5 * w
    r = math.sqrt(h * h + beta * (sx * sx + sy * sy + sz * sz))
    return h + r, un - w, h - r


@kernel(inline="always")
def _matfun_times(f_a, fab, fabc, a, b, ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3):
    """p(A) v with p(λ) = f_a + fab (λ − a) + fabc (λ − a)(λ − b)."""
    t0, t1, t2, t3 = ac_jac_times(0.0, ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3)
    t0 -= a * v0
    t1 -= a * v1
    t2 -= a * v2
    t3 -= a * v3
    s0, s1, s2, s3 = ac_jac_times(0.0, ux, uy, uz, sx, sy, sz, w, beta, t0, t1, t2, t3)
    s0 -= b * t0
    s1 -= b * t1
    s2 -= b * t2
    s3 -= b * t3
    return (
        f_a * v0 + fab * t0 + fabc * s0,
        f_a * v1 + fab * t1 + fabc * s1,
        f_a * v2 + fab * t2 + fabc * s2,
        f_a * v3 + fab * t3 + fabc * s3,
    )


@kernel(inline="always")
def ac_abs_times(ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3):
    """|A| v and the spectral radius max|λ| of A(q; S, W)."""
    a, b, c = ac_eigenvalues(ux, uy, uz, sx, sy, sz, w, beta)
    # divided differences of |λ| at a > 0 > c and b, in forms that never
    # divide by a small number (a − b ≥ a when b < 0, b − c ≥ −c when b > 0)
    fab = 1.0 if b >= 0.0 else (a + b) / (a - b)
    fbc = -1.0 if b <= 0.0 else (b + c) / (b - c)
    fabc = (fab - fbc) / (a - c)
    r = _matfun_times(a, fab, fabc, a, b, ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3)
    return r[0], r[1], r[2], r[3], max(a, -c, abs(b))


@kernel(inline="always")
def ac_outgoing_times(ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3):
    """P₊ v = ½(I + sign A) v: the part of v carried by characteristics
    leaving through S (λ > 0; λ = 0 counts half)."""
    a, b, c = ac_eigenvalues(ux, uy, uz, sx, sy, sz, w, beta)
    sb = 1.0 if b > 0.0 else (-1.0 if b < 0.0 else 0.0)
    fab = (1.0 - sb) / (a - b)
    fbc = (sb + 1.0) / (b - c)
    fabc = (fab - fbc) / (a - c)
    r = _matfun_times(1.0, fab, fabc, a, b, ux, uy, uz, sx, sy, sz, w, beta, v0, v1, v2, v3)
    return 0.5 * (v0 + r[0]), 0.5 * (v1 + r[1]), 0.5 * (v2 + r[2]), 0.5 * (v3 + r[3])


@kernel
def face_geometry(xcg, S, di, dj, dk, G):
    """The viscous geometry of the faces of one direction (d = (di, dj, dk)),
    S (n0, n1, n2, 3), into G (n0, n1, n2, 5): face (a, b, c) lies between
    the padded cells (a, b, c) + PAD − d and (a, b, c) + PAD, and with the
    centroid difference d = x_R − x_L (ghosts included) it holds

        T = S − (d·S/|d|²) d,   d·S/|d|²,   |S|²/|d·S|,

    the tangential part of S that the mean cell gradient enters through,
    the compact difference's coefficient, and the ν-free coefficient of the
    normal difference in the sweeps (see :func:`face_visc`).  The grid is
    rigid in the wing frame, so these are made once per grid."""
    n0, n1, n2 = S.shape[0], S.shape[1], S.shape[2]
    for a in range(n0):
        for b in range(n1):
            for c in range(n2):
                I, J, K = a + PAD, b + PAD, c + PAD
                IL, JL, KL = I - di, J - dj, K - dk
                dx = xcg[I, J, K, 0] - xcg[IL, JL, KL, 0]
                dy = xcg[I, J, K, 1] - xcg[IL, JL, KL, 1]
                dz = xcg[I, J, K, 2] - xcg[IL, JL, KL, 2]
                sx, sy, sz = S[a, b, c, 0], S[a, b, c, 1], S[a, b, c, 2]
                dd = dx * dx + dy * dy + dz * dz
                ds = (dx * sx + dy * sy + dz * sz) / dd
                G[a, b, c, 0] = sx - ds * dx
                G[a, b, c, 1] = sy - ds * dy
                G[a, b, c, 2] = sz - ds * dz
                G[a, b, c, 3] = ds
                G[a, b, c, 4] = (sx * sx + sy * sy + sz * sz) / max(abs(ds) * dd, 1e-300)


@kernel(inline="always")
def face_visc(q, grad, G, I, J, K, di, dj, dk):
    """(∇u)_f · S on the face between padded cells (I−d) and (I, J, K), and
    ν-free coefficient |S|²/(d·S) of its compact normal difference; ``G``
    the face geometry of that direction (:func:`face_geometry`), the face
    at (I, J, K) − PAD.  With ḡ the mean cell gradient,

        (∇u)_f · S = ḡ·S + [(u_R − u_L) − ḡ·d] d·S/|d|² = ḡ·T + (u_R − u_L) d·S/|d|²."""
    IL, JL, KL = I - di, J - dj, K - dk
    a, b, c = I - PAD, J - PAD, K - PAD
    tx, ty, tz, ds = G[a, b, c, 0], G[a, b, c, 1], G[a, b, c, 2], G[a, b, c, 3]
    out0 = 0.0
    out1 = 0.0
    out2 = 0.0
    for m in range(3):
        g0 = grad[I, J, K, 3 * m] + grad[IL, JL, KL, 3 * m]
        g1 = grad[I, J, K, 3 * m + 1] + grad[IL, JL, KL, 3 * m + 1]
        g2 = grad[I, J, K, 3 * m + 2] + grad[IL, JL, KL, 3 * m + 2]
        val = 0.5 * (g0 * tx + g1 * ty + g2 * tz) + (q[I, J, K, m + 1] - q[IL, JL, KL, m + 1]) * ds
        if m == 0:
            out0 = val
        elif m == 1:
            out1 = val
        else:
            out2 = val
    return out0, out1, out2, G[a, b, c, 4]


@kernel(inline="always")
def face_flux(q, grad, G, I, J, K, di, dj, dk, sx, sy, sz, w, beta, beta_tau, nu, omega,
              muscl, coeffs=True):
    """Numerical flux (inviscid FDS + viscous) through the face between
    padded cells (I−d) and (I, J, K), and the face's LU-SGS coefficient
    ½ω·max|λ| + ν|S|²/(d·S).

    ``beta`` is the β of the discretisation (the flux and its dissipation
    |A(β)|); ``beta_tau`` the β of the pseudo-time iteration: the
    continuity row comes back times β_τ/β (so that it reads β_τ × the
    numerical volume flux) and max|λ| is that of A(β_τ).  The converged
    solution does not depend on β_τ.  ``coeffs`` false: the coefficient is
    not evaluated (0 is returned in its place), for a residual whose
    coefficients no sweep uses.

    Returns
    -------
    f0, f1, f2, f3, lam : float
    """
    IL, JL, KL = I - di, J - dj, K - dk
    ILL, JLL, KLL = I - 2 * di, J - 2 * dj, K - 2 * dk
    IR, JR, KR = I + di, J + dj, K + dk
    # MUSCL κ = 1/3: q_L + (1/6)(q_L − q_LL) + (1/3)(q_R − q_L), mirrored on R
    c1 = muscl / 6.0
    c2 = muscl / 3.0
    qa = q[ILL, JLL, KLL]
    qb = q[IL, JL, KL]
    qc = q[I, J, K]
    qd = q[IR, JR, KR]
    pL = qb[0] + c1 * (qb[0] - qa[0]) + c2 * (qc[0] - qb[0])
    uL = qb[1] + c1 * (qb[1] - qa[1]) + c2 * (qc[1] - qb[1])
    vL = qb[2] + c1 * (qb[2] - qa[2]) + c2 * (qc[2] - qb[2])
    wL = qb[3] + c1 * (qb[3] - qa[3]) + c2 * (qc[3] - qb[3])
    pR = qc[0] - c1 * (qd[0] - qc[0]) - c2 * (qc[0] - qb[0])
    uR = qc[1] - c1 * (qd[1] - qc[1]) - c2 * (qc[1] - qb[1])
    vR = qc[2] - c1 * (qd[2] - qc[2]) - c2 * (qc[2] - qb[2])
    wR = qc[3] - c1 * (qd[3] - qc[3]) - c2 * (qc[3] - qb[3])

    UL = uL * sx + vL * sy + wL * sz
    UR = uR * sx + vR * sy + wR * sz
    f0 = 0.5 * beta * (UL + UR)
    f1 = 0.5 * (uL * (UL - w) + pL * sx + uR * (UR - w) + pR * sx)
    f2 = 0.5 * (vL * (UL - w) + pL * sy + vR * (UR - w) + pR * sy)
    f3 = 0.5 * (wL * (UL - w) + pL * sz + wR * (UR - w) + pR * sz)
    d0, d1, d2, d3, rad = ac_abs_times(
        0.5 * (uL + uR), 0.5 * (vL + vR), 0.5 * (wL + wR), sx, sy, sz, w, beta,
        pR - pL, uR - uL, vR - vL, wR - wL,
    )
    gx, gy, gz, cv = face_visc(q, grad, G, I, J, K, di, dj, dk)
    lam = 0.0
    if coeffs:
        if beta_tau != beta:
            a, b, c = ac_eigenvalues(0.5 * (uL + uR), 0.5 * (vL + vR), 0.5 * (wL + wR), sx, sy,
                                     sz, w, beta_tau)
            rad = max(a, -c, abs(b))
        lam = 0.5 * omega * rad + nu * cv
    return (
        (beta_tau / beta) * (f0 - 0.5 * d0),
        f1 - 0.5 * d1 - nu * gx,
        f2 - 0.5 * d2 - nu * gy,
        f3 - 0.5 * d3 - nu * gz,
        lam,
    )


@kernel(inline="always")
def wall_flux(q, grad, G, I, J, K, di, dj, dk, sx, sy, sz, w, beta_tau, nu, omega, coeffs=True):
    """Flux through a wall face between the ghost (I−d) and the cell
    (I, J, K), same returns as :func:`face_flux` (the wall's flux does not
    depend on the discretisation's β: only ``beta_tau`` enters).

    No fluid crosses a wall: the volume flux is the grid flux W itself (the
    exact face integral, so the geometric conservation law holds for wall
    cells too) and the momentum flux u(U − W) vanishes, leaving the wall
    pressure ½(p_cell + p_ghost) S and the viscous flux.  Upwinding the
    ghost pair instead would let the jump of the pressure ghost leak a
    spurious volume flux through the wall.
    """
    IL, JL, KL = I - di, J - dj, K - dk
    pw = 0.5 * (q[I, J, K, 0] + q[IL, JL, KL, 0])
    gx, gy, gz, cv = face_visc(q, grad, G, I, J, K, di, dj, dk)
    lam = 0.0
    if coeffs:
        rad = ac_eigenvalues(0.5 * (q[I, J, K, 1] + q[IL, JL, KL, 1]),
                             0.5 * (q[I, J, K, 2] + q[IL, JL, KL, 2]),
                             0.5 * (q[I, J, K, 3] + q[IL, JL, KL, 3]), sx, sy, sz, w, beta_tau)
        lam = 0.5 * omega * max(rad[0], -rad[2], abs(rad[1])) + nu * cv
    return (beta_tau * w, pw * sx - nu * gx, pw * sy - nu * gy, pw * sz - nu * gz, lam)


@kernel(inline="always")
def _flux(q, grad, G, I, J, K, di, dj, dk, sx, sy, sz, w, beta, beta_tau, nu, omega, muscl,
          wall, coeffs):
    if wall:
        return wall_flux(q, grad, G, I, J, K, di, dj, dk, sx, sy, sz, w, beta_tau, nu, omega,
                         coeffs)
    return face_flux(q, grad, G, I, J, K, di, dj, dk, sx, sy, sz, w, beta, beta_tau, nu, omega,
                     muscl, coeffs)


@kernel(parallel=True)
def add_jk_fluxes(q, grad, Gj, Gk, Sj, Wj, Sk, Wk, res, lam_j, lam_k, beta, beta_tau, nu, omega_k,
                  muscl, cj0, cj1, ck0, ck1, rows, coeffs=True):
    """Set ``res`` to the j- and k-face fluxes (prange over i-slabs: each
    thread owns the cells of its slab) and store the faces' LU-SGS
    coefficients in ``lam_j``, ``lam_k``.  ``omega_k`` (nk,): the ω of the
    coefficients per k section (a k face takes the larger of its two
    cells').  ``cj0``, ``cj1``, ``ck0``, ``ck1``: kind codes of the
    boundary faces (jmin, jmax, kmin, kmax), whose WALL faces take
    :func:`wall_flux`.  ``beta``, ``beta_tau``: as in :func:`face_flux`.
    Only the i rows < ``rows`` (the others keep their values).  ``coeffs``
    false: the coefficients are neither evaluated nor stored (a residual
    whose coefficients no sweep uses: the restriction's in a FAS cycle)."""
    nj, nk = res.shape[1], res.shape[2]
    for i in prange(rows):
        I = i + PAD
        for j in range(nj):
            for k in range(nk):
                for c in range(4):
                    res[i, j, k, c] = 0.0
        for f in range(nj + 1):
            for k in range(nk):
                wall = (f == 0 and cj0[i, k] == WALL) or (f == nj and cj1[i, k] == WALL)
                F0, F1, F2, F3, lm = _flux(
                    q, grad, Gj, I, f + PAD, k + PAD, 0, 1, 0,
                    Sj[i, f, k, 0], Sj[i, f, k, 1], Sj[i, f, k, 2], Wj[i, f, k],
                    beta, beta_tau, nu, omega_k[k], muscl, wall, coeffs,
                )
                if coeffs:
                    lam_j[i, f, k] = lm
                if f > 0:
                    res[i, f - 1, k, 0] += F0
                    res[i, f - 1, k, 1] += F1
                    res[i, f - 1, k, 2] += F2
                    res[i, f - 1, k, 3] += F3
                if f < nj:
                    res[i, f, k, 0] -= F0
                    res[i, f, k, 1] -= F1
                    res[i, f, k, 2] -= F2
                    res[i, f, k, 3] -= F3
        for j in range(nj):
            for f in range(nk + 1):
                wall = (f == 0 and ck0[i, j] == WALL) or (f == nk and ck1[i, j] == WALL)
                om = omega_k[min(f, nk - 1)]
                if f > 0:
                    om = max(om, omega_k[f - 1])
                F0, F1, F2, F3, lm = _flux(
                    q, grad, Gk, I, j + PAD, f + PAD, 0, 0, 1,
                    Sk[i, j, f, 0], Sk[i, j, f, 1], Sk[i, j, f, 2], Wk[i, j, f],
                    beta, beta_tau, nu, om, muscl, wall, coeffs,
                )
                if coeffs:
                    lam_k[i, j, f] = lm
                if f > 0:
                    res[i, j, f - 1, 0] += F0
                    res[i, j, f - 1, 1] += F1
                    res[i, j, f - 1, 2] += F2
                    res[i, j, f - 1, 3] += F3
                if f < nk:
                    res[i, j, f, 0] -= F0
                    res[i, j, f, 1] -= F1
                    res[i, j, f, 2] -= F2
                    res[i, j, f, 3] -= F3


@kernel(parallel=True)
def add_i_fluxes(q, grad, Gi, Si, Wi, res, lam_i, beta, beta_tau, nu, omega_k, muscl, ci0, ci1,
                 rows, coeffs=True):
    """Add the i-face fluxes to ``res`` (prange over j-slabs) and store the
    faces' LU-SGS coefficients in ``lam_i``; ``beta``, ``beta_tau``,
    ``omega_k``, ``ci0``, ``ci1`` as in :func:`add_jk_fluxes` (for imin,
    imax).  Only the cells of the i rows < ``rows``: the faces 0 … rows,
    the cells beyond untouched.  ``coeffs`` as in :func:`add_jk_fluxes`."""
    ni, nj, nk = res.shape[0], res.shape[1], res.shape[2]
    for j in prange(nj):
        J = j + PAD
        for f in range(rows + 1):
            for k in range(nk):
                wall = (f == 0 and ci0[j, k] == WALL) or (f == ni and ci1[j, k] == WALL)
                F0, F1, F2, F3, lm = _flux(
                    q, grad, Gi, f + PAD, J, k + PAD, 1, 0, 0,
                    Si[f, j, k, 0], Si[f, j, k, 1], Si[f, j, k, 2], Wi[f, j, k],
                    beta, beta_tau, nu, omega_k[k], muscl, wall, coeffs,
                )
                if coeffs:
                    lam_i[f, j, k] = lm
                if f > 0:
                    res[f - 1, j, k, 0] += F0
                    res[f - 1, j, k, 1] += F1
                    res[f - 1, j, k, 2] += F2
                    res[f - 1, j, k, 3] += F3
                if f < rows:
                    res[f, j, k, 0] -= F0
                    res[f, j, k, 1] -= F1
                    res[f, j, k, 2] -= F2
                    res[f, j, k, 3] -= F3
