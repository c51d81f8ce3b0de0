"""Line-implicit relaxation in the wall-normal (i) direction.

Same first-order linearisation as :mod:`flapcfd.kernels.lusgs`:

    D Δq_c + Σ_nb [½ A(q_nb; S_f, W_f) − λ_f] Δq_nb = −R*_c,

D the scalar diagonal (the 4×4 wall block, not inverted, in the wall
cells, with the viscous coefficient of the normal distance, 2|S|²/(d·S):
see ``FlowSolver._blocks``).  Here the i-neighbours are kept implicit: each (j, k) line is a
block-tridiagonal system in i,

    L_i Δq_{i−1} + D_i Δq_i + U_i Δq_{i+1} = −R*_i − Σ_{j,k nb} O_nb Δq_nb,

L_i = ½A(q_{i−1}; −S_i, −W_i) − λ_i I, U_i = ½A(q_{i+1}; S_{i+1}, W_{i+1})
− λ_{i+1} I, solved exactly by the block Thomas algorithm (4×4 blocks,
Gauss–Jordan inversion of the pivots, :func:`iline_factor`, once per
physical step or every few sweeps, which also stores C_i = Minv_i U_i;
the sweeps apply L_i matrix-free at the current iterate and back-substitute
with the stored C_i, so between factorisations the i coupling of the
lines is partly the factorisation's iterate's: the line solve is exact at
that iterate, an approximation after it, as the pivots already were).
The j and k neighbours enter the right-hand side: a
symmetric line Gauss–Seidel over the j planes (forward j = 0 … nj − 1,
then backward, from Δq = 0), the line relaxation of INS3D (Rogers & Kwak)
with the lines of one plane independent of each other — the k coupling,
the weakest of the three on the wing grids, taken Jacobi-wise (left out
of the forward pass, with the forward Δq in the backward one) — so that
each thread can take a range of k and sweep its lines through all the
planes, k-contiguously, without waiting for the others.  With
the k coupling dropped this is (D̃ + L)D̃⁻¹(D̃ + U)Δq = −R*, D̃ the line
blocks, the LU-SGS form with the line operator as its diagonal.

The mirror line across the cut (i = 0 faces coded CUT) and the periodic j
neighbour are taken with their latest values when their plane comes
earlier in the sweep (forward: the cells j ≥ nj/2 at the cut, j = nj − 1
across the period; backward: all).  Ghost cells otherwise have Δq = 0.
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel
from .codes import CUT
from .flux import PAD, ac_jac_times
from .lusgs import _invert4


@kernel(inline="always")
def _od_v(q, Iq, Jq, Kq, d0, d1, d2, d3, sx, sy, sz, w, lam, beta):
    """[½ A(q[Iq,Jq,Kq]; S, W) − λ] d for a given vector d."""
    a0, a1, a2, a3 = ac_jac_times(q[Iq, Jq, Kq, 0], q[Iq, Jq, Kq, 1], q[Iq, Jq, Kq, 2],
                                  q[Iq, Jq, Kq, 3], sx, sy, sz, w, beta, d0, d1, d2, d3)
    return 0.5 * a0 - lam * d0, 0.5 * a1 - lam * d1, 0.5 * a2 - lam * d2, 0.5 * a3 - lam * d3


@kernel(inline="always")
def _od(q, dq, Iq, Jq, Kq, Id, Jd, Kd, sx, sy, sz, w, lam, beta):
    """[½ A(q[Iq,Jq,Kq]; S, W) − λ] Δq[Id,Jd,Kd]."""
    return _od_v(q, Iq, Jq, Kq, dq[Id, Jd, Kd, 0], dq[Id, Jd, Kd, 1], dq[Id, Jd, Kd, 2],
                 dq[Id, Jd, Kd, 3], sx, sy, sz, w, lam, beta)


@kernel(inline="always")
def _offdiag_block(q, I, J, K, sx, sy, sz, w, lam, beta, out):
    """out = ½ A(q[I,J,K]; S, W) − λ I as a 4×4 matrix."""
    ux, uy, uz = q[I, J, K, 1], q[I, J, K, 2], q[I, J, K, 3]
    ur = ux * sx + uy * sy + uz * sz - w
    out[0, 0] = -lam
    out[0, 1] = 0.5 * beta * sx
    out[0, 2] = 0.5 * beta * sy
    out[0, 3] = 0.5 * beta * sz
    out[1, 0] = 0.5 * sx
    out[1, 1] = 0.5 * (ur + ux * sx) - lam
    out[1, 2] = 0.5 * ux * sy
    out[1, 3] = 0.5 * ux * sz
    out[2, 0] = 0.5 * sy
    out[2, 1] = 0.5 * uy * sx
    out[2, 2] = 0.5 * (ur + uy * sy) - lam
    out[2, 3] = 0.5 * uy * sz
    out[3, 0] = 0.5 * sz
    out[3, 1] = 0.5 * uz * sx
    out[3, 2] = 0.5 * uz * sy
    out[3, 3] = 0.5 * (ur + uz * sz) - lam


@kernel(parallel=True)
def iline_factor(q, diag, wslot, wblk, Si, Wi, lam_i, beta, Minv, C, M, B, W8):
    """Factor the i-line block-tridiagonal operators: the inverse pivots

        Minv_i = (D_i − L_i C_{i−1})⁻¹,   C_i = Minv_i U_i,

    of every cell, both (nj, ni, nk, 4, 4) (plane-major: a sweep reads a
    plane's blocks in one run of memory), for :func:`iline_sweeps` (its
    back substitution Δq_i −= C_i Δq_{i+1}; C of the last row is not
    written).  Work: M, B (nj, 4, 4), W8 (nj, 4, 8)."""
    ni, nj, nk = diag.shape[0], diag.shape[1], diag.shape[2]
    for j in prange(nj):
        J = j + PAD
        Mj, Bj, Wj8 = M[j], B[j], W8[j]
        for i in range(ni):
            I = i + PAD
            for k in range(nk):
                K = k + PAD
                s = wslot[i, j, k]
                if s >= 0:
                    for a in range(4):
                        for c in range(4):
                            Mj[a, c] = wblk[s, a, c]
                else:
                    for a in range(4):
                        for c in range(4):
                            Mj[a, c] = 0.0
                    Mj[0, 0] = diag[i, j, k, 0]
                    d1 = diag[i, j, k, 1]
                    Mj[1, 1] = d1
                    Mj[2, 2] = d1
                    Mj[3, 3] = d1
                if i > 0:
                    _offdiag_block(q, I - 1, J, K, -Si[i, j, k, 0], -Si[i, j, k, 1],
                                   -Si[i, j, k, 2], -Wi[i, j, k], lam_i[i, j, k], beta, Bj)
                    for a in range(4):
                        for c in range(4):
                            acc = Mj[a, c]
                            for m in range(4):
                                acc -= Bj[a, m] * C[j, i - 1, k, m, c]
                            Mj[a, c] = acc
                _invert4(Mj, Wj8)
                for a in range(4):
                    for c in range(4):
                        Minv[j, i, k, a, c] = Mj[a, c]
                if i < ni - 1:
                    _offdiag_block(q, I + 1, J, K, Si[i + 1, j, k, 0], Si[i + 1, j, k, 1],
                                   Si[i + 1, j, k, 2], Wi[i + 1, j, k], lam_i[i + 1, j, k],
                                   beta, Bj)
                    for a in range(4):
                        for c in range(4):
                            acc = 0.0
                            for m in range(4):
                                acc += Mj[a, m] * Bj[m, c]
                            C[j, i, k, a, c] = acc


@kernel(inline="always")
def _mirror_od(q, dq, Si, Wi, lam_i, beta, j, k):
    """The coupling of the cut cell (0, j, k) to its mirror (0, nj − 1 − j, k)
    across the i = 0 face, with the mirror's current Δq."""
    nj = dq.shape[1] - 2 * PAD
    return _od(q, dq, PAD - 1, j + PAD, k + PAD, PAD, nj - 1 - j + PAD, k + PAD,
               -Si[0, j, k, 0], -Si[0, j, k, 1], -Si[0, j, k, 2], -Wi[0, j, k], lam_i[0, j, k],
               beta)


@kernel(inline="always")
def _forward_rhs(q, res, dq, Si, Sj, Wi, Wj, lam_i, lam_j, beta, i, j, k, cut0, cut_implicit,
                 j_periodic):
    """−R*_c − the neighbours of the planes before j in the forward pass:
    the plane j − 1, the periodic neighbour (plane 0, at j = nj − 1), the
    mirror across the cut (plane nj − 1 − j, when 2j ≥ nj).  None of them
    changes before the backward pass reaches plane j, so the backward pass
    takes this part as it is (:func:`iline_sweeps`)."""
    nj = res.shape[1]
    I, J, K = i + PAD, j + PAD, k + PAD
    o0 = o1 = o2 = o3 = 0.0
    if j > 0:
        a = _od(q, dq, I, J - 1, K, I, J - 1, K, -Sj[i, j, k, 0], -Sj[i, j, k, 1],
                -Sj[i, j, k, 2], -Wj[i, j, k], lam_j[i, j, k], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if j == nj - 1 and j_periodic:
        a = _od(q, dq, I, J + 1, K, I, PAD, K, Sj[i, nj, k, 0], Sj[i, nj, k, 1],
                Sj[i, nj, k, 2], Wj[i, nj, k], lam_j[i, nj, k], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if cut_implicit and i == 0 and cut0[j, k] == CUT and 2 * j >= nj:
        a = _mirror_od(q, dq, Si, Wi, lam_i, beta, j, k)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    return (-res[i, j, k, 0] - o0, -res[i, j, k, 1] - o1, -res[i, j, k, 2] - o2,
            -res[i, j, k, 3] - o3)


@kernel(inline="always")
def _backward_terms(q, dq, dqf, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, i, j, k,
                    cut0, cut_implicit, j_periodic):
    """The neighbours the backward pass adds to :func:`_forward_rhs`: the
    plane j + 1 and the periodic plane nj − 1 (at j = 0) with their latest
    Δq, the lines k ± 1 with their forward Δq (``dqf``), the mirror across
    the cut when 2j < nj (its plane already swept backwards)."""
    nj, nk = dqf.shape[0], dqf.shape[2]
    I, J, K = i + PAD, j + PAD, k + PAD
    o0 = o1 = o2 = o3 = 0.0
    if j < nj - 1:
        a = _od(q, dq, I, J + 1, K, I, J + 1, K, Sj[i, j + 1, k, 0], Sj[i, j + 1, k, 1],
                Sj[i, j + 1, k, 2], Wj[i, j + 1, k], lam_j[i, j + 1, k], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if j == 0 and j_periodic:
        a = _od(q, dq, I, J - 1, K, I, nj - 1 + PAD, K, -Sj[i, 0, k, 0], -Sj[i, 0, k, 1],
                -Sj[i, 0, k, 2], -Wj[i, 0, k], lam_j[i, 0, k], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if k > 0:
        a = _od_v(q, I, J, K - 1, dqf[j, i, k - 1, 0], dqf[j, i, k - 1, 1],
                  dqf[j, i, k - 1, 2], dqf[j, i, k - 1, 3], -Sk[i, j, k, 0], -Sk[i, j, k, 1],
                  -Sk[i, j, k, 2], -Wk[i, j, k], lam_k[i, j, k], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if k < nk - 1:
        a = _od_v(q, I, J, K + 1, dqf[j, i, k + 1, 0], dqf[j, i, k + 1, 1],
                  dqf[j, i, k + 1, 2], dqf[j, i, k + 1, 3], Sk[i, j, k + 1, 0],
                  Sk[i, j, k + 1, 1], Sk[i, j, k + 1, 2], Wk[i, j, k + 1],
                  lam_k[i, j, k + 1], beta)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    if cut_implicit and i == 0 and cut0[j, k] == CUT and 2 * j < nj:
        a = _mirror_od(q, dq, Si, Wi, lam_i, beta, j, k)
        o0 += a[0]
        o1 += a[1]
        o2 += a[2]
        o3 += a[3]
    return o0, o1, o2, o3


@kernel(inline="always")
def _chunk_lines(q, res, Minv, C, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj, Wk,
                 lam_i, lam_j, lam_k, beta, dq, dqf, bf, j, fwd, ka, kb, rows):
    """The i lines k = ka … kb − 1 of plane j, rows 0 … rows − 1, solved
    exactly (i outermost, so that the lines' cells are read
    k-contiguously).  Forward: the right-hand side of
    :func:`_forward_rhs`, kept in ``bf``, and the forward Δq kept in
    ``dqf``; backward: ``bf`` less :func:`_backward_terms`."""
    J = j + PAD
    for i in range(rows):
        I = i + PAD
        for k in range(ka, kb):
            K = k + PAD
            if fwd:
                b0, b1, b2, b3 = _forward_rhs(q, res, dq, Si, Sj, Wi, Wj, lam_i, lam_j, beta,
                                              i, j, k, cut0, cut_implicit, j_periodic)
                bf[j, i, k, 0] = b0
                bf[j, i, k, 1] = b1
                bf[j, i, k, 2] = b2
                bf[j, i, k, 3] = b3
            else:
                o = _backward_terms(q, dq, dqf, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k,
                                    beta, i, j, k, cut0, cut_implicit, j_periodic)
                b0 = bf[j, i, k, 0] - o[0]
                b1 = bf[j, i, k, 1] - o[1]
                b2 = bf[j, i, k, 2] - o[2]
                b3 = bf[j, i, k, 3] - o[3]
            if i > 0:
                a = _od(q, dq, I - 1, J, K, I - 1, J, K, -Si[i, j, k, 0], -Si[i, j, k, 1],
                        -Si[i, j, k, 2], -Wi[i, j, k], lam_i[i, j, k], beta)
                b0 -= a[0]
                b1 -= a[1]
                b2 -= a[2]
                b3 -= a[3]
            for c in range(4):
                dq[I, J, K, c] = (Minv[j, i, k, c, 0] * b0 + Minv[j, i, k, c, 1] * b1
                                  + Minv[j, i, k, c, 2] * b2 + Minv[j, i, k, c, 3] * b3)
    if fwd:
        for k in range(ka, kb):
            for c in range(4):
                dqf[j, rows - 1, k, c] = dq[rows - 1 + PAD, J, k + PAD, c]
    for i in range(rows - 2, -1, -1):
        I = i + PAD
        for k in range(ka, kb):
            K = k + PAD
            d0, d1, d2, d3 = dq[I + 1, J, K, 0], dq[I + 1, J, K, 1], dq[I + 1, J, K, 2], \
                dq[I + 1, J, K, 3]
            for c in range(4):
                v = dq[I, J, K, c] - (C[j, i, k, c, 0] * d0 + C[j, i, k, c, 1] * d1
                                      + C[j, i, k, c, 2] * d2 + C[j, i, k, c, 3] * d3)
                dq[I, J, K, c] = v
                if fwd:
                    dqf[j, i, k, c] = v


@kernel(parallel=True)
def iline_sweeps(q, res, Minv, C, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj, Wk, lam_i,
                 lam_j, lam_k, beta, dq, dqf, bf, nchunks, rows):
    """Δq (padded, ghosts must be zero) from one forward and one backward
    line Gauss–Seidel pass over the j planes, the i lines solved exactly
    (pivots ``Minv`` and back-substitution blocks ``C`` from
    :func:`iline_factor`), the lines of a plane independent of each other
    (the k coupling Jacobi: dropped in the forward pass, from the forward
    Δq in the backward one).

    The k range is cut into ``nchunks`` chunks, and each chunk's lines go
    through all the planes on their own: in the forward pass a line couples
    only to lines of the same k (planes j ± 1, the mirror across the cut,
    the periodic neighbour), and in the backward pass the k ± 1 lines enter
    with their forward Δq, kept in ``dqf`` (nj, ni, nk, 4).  So a sweep is
    two parallel regions, not one or two per plane.  The result depends on
    neither ``nchunks`` nor the number of threads.  The couplings of the
    forward right-hand side have not changed when the backward pass comes
    to their plane, so that part is kept in ``bf`` (nj, ni, nk, 4) and not
    evaluated twice.

    ``rows`` < ni: the lines cut after row ``rows`` − 1, Δq = 0 beyond (the
    pivots of the whole lines are those of the cut ones: the elimination
    runs from i = 0 outwards); Δq of the rows beyond is not written."""
    nj, nk = res.shape[1], res.shape[2]
    for ch in prange(nchunks):
        ka, kb = ch * nk // nchunks, (ch + 1) * nk // nchunks
        for j in range(nj):
            _chunk_lines(q, res, Minv, C, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj,
                         Wk, lam_i, lam_j, lam_k, beta, dq, dqf, bf, j, True, ka, kb, rows)
    for ch in prange(nchunks):
        ka, kb = ch * nk // nchunks, (ch + 1) * nk // nchunks
        for j in range(nj - 1, -1, -1):
            _chunk_lines(q, res, Minv, C, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj,
                         Wk, lam_i, lam_j, lam_k, beta, dq, dqf, bf, j, False, ka, kb, rows)


@kernel
def block_tridiag_solve(L, D, U, rhs, x, C, r, M, W8):
    """Block Thomas solve of L_i x_{i−1} + D_i x_i + U_i x_{i+1} = rhs_i
    (L, D, U (n, 4, 4), rhs, x (n, 4); L_0 and U_{n−1} ignored), with the
    elimination of :func:`iline_sweeps` (for tests)."""
    n = D.shape[0]
    for i in range(n):
        b = [rhs[i, 0], rhs[i, 1], rhs[i, 2], rhs[i, 3]]
        for a in range(4):
            for c in range(4):
                M[a, c] = D[i, a, c]
        if i > 0:
            for a in range(4):
                for c in range(4):
                    acc = M[a, c]
                    for m in range(4):
                        acc -= L[i, a, m] * C[i - 1, m, c]
                    M[a, c] = acc
            for a in range(4):
                acc = b[a]
                for m in range(4):
                    acc -= L[i, a, m] * r[i - 1, m]
                b[a] = acc
        _invert4(M, W8)
        for a in range(4):
            r[i, a] = M[a, 0] * b[0] + M[a, 1] * b[1] + M[a, 2] * b[2] + M[a, 3] * b[3]
        if i < n - 1:
            for a in range(4):
                for c in range(4):
                    acc = 0.0
                    for m in range(4):
                        acc += M[a, m] * U[i, m, c]
                    C[i, a, c] = acc
    for a in range(4):
        x[n - 1, a] = r[n - 1, a]
    for i in range(n - 2, -1, -1):
        for a in range(4):
            x[i, a] = r[i, a] - (C[i, a, 0] * x[i + 1, 0] + C[i, a, 1] * x[i + 1, 1]
                                 + C[i, a, 2] * x[i + 1, 2] + C[i, a, 3] * x[i + 1, 3])


@kernel(inline="always")
def _add_od_block(q, I, J, K, sx, sy, sz, w, lam, beta, out, B):
    """out += ½ A(q[I,J,K]; S, W) − λ I (B: 4×4 work)."""
    _offdiag_block(q, I, J, K, sx, sy, sz, w, lam, beta, B)
    for a in range(4):
        for c in range(4):
            out[a, c] += B[a, c]


@kernel
def jline_sheet_relax(q, res, diag, sheet_k, cut0, cut_implicit, Si, Sj, Sk, Wi, Wj, Wk, lam_i,
                      lam_j, lam_k, beta, dq, Lw, Dw, Uw, C, r, M, B, W8, rows):
    """One line Gauss–Seidel pass along j on the rows i = 0, …, rows − 1 of
    the span sections ``sheet_k`` (beyond root and tip), row after row, with
    the current Δq of the other neighbours: the collapsed cut cells at the
    leading and trailing edges, and the first rows beside them, are thin in
    j (their large faces are j faces), so their stiff direction is j, which
    no i line and no point sweep relaxes.  Each row is solved in all
    sections before it is written (:func:`_sheet_row`), so the result does
    not depend on the thread count; rows i ≥ 1 have no cut face and take
    their i ± 1 neighbours explicitly.

    The line runs j0 = nj/4, …, nj − 1, 0, …, j0 − 1 (periodic in j), so
    that it holds both the trailing-edge seam (nj − 1 | 0) and the leading
    edge (nj/2 − 1 | nj/2); there the cut face joins the same two cells as
    the j face, and its block (mirror = line neighbour) goes into the
    line's off-diagonal; other mirrors and the break j0 − 1 | j0 are taken
    explicitly.  Δq of those rows is overwritten.  Work per section s:
    Lw, Dw, Uw, C (ns, nj, 4, 4), r (ns, nj, 4), M, B (ns, 4, 4), W8 (ns,
    4, 8)."""
    nj = res.shape[1]
    ni = res.shape[0]
    j0 = nj // 4
    for i in range(min(rows, ni)):
        _sheet_row(q, res, diag, sheet_k, cut0, cut_implicit, Si, Sj, Sk, Wi, Wj, Wk, lam_i,
                   lam_j, lam_k, beta, dq, Lw, Dw, Uw, C, r, M, B, W8, i, j0)


@kernel(parallel=True)
def _sheet_row(q, res, diag, sheet_k, cut0, cut_implicit, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j,
               lam_k, beta, dq, Lw, Dw, Uw, C, r, M, B, W8, i, j0):
    """Row ``i`` of :func:`jline_sheet_relax` in every section."""
    nj = res.shape[1]
    ni = res.shape[0]
    for s in prange(sheet_k.shape[0]):
        k = sheet_k[s]
        K = k + PAD
        Ls, Ds, Us, Cs, rs, Ms, Bs, Ws = Lw[s], Dw[s], Uw[s], C[s], r[s], M[s], B[s], W8[s]
        for t in range(nj):
            j = (j0 + t) % nj
            J = j + PAD
            jm = (j - 1) % nj  # previous in the line (t > 0)
            jp = (j + 1) % nj  # next in the line (t < nj − 1)
            mir = nj - 1 - j
            I = PAD + i
            # right-hand side: −R − explicit neighbours
            o0 = o1 = o2 = o3 = 0.0
            if i + 1 < ni:
                a = _od(q, dq, I + 1, J, K, I + 1, J, K, Si[i + 1, j, k, 0], Si[i + 1, j, k, 1],
                        Si[i + 1, j, k, 2], Wi[i + 1, j, k], lam_i[i + 1, j, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            if i > 0:
                a = _od(q, dq, I - 1, J, K, I - 1, J, K, -Si[i, j, k, 0], -Si[i, j, k, 1],
                        -Si[i, j, k, 2], -Wi[i, j, k], lam_i[i, j, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            if k > 0:
                a = _od(q, dq, I, J, K - 1, I, J, K - 1, -Sk[i, j, k, 0], -Sk[i, j, k, 1],
                        -Sk[i, j, k, 2], -Wk[i, j, k], lam_k[i, j, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            if k < res.shape[2] - 1:
                a = _od(q, dq, I, J, K + 1, I, J, K + 1, Sk[i, j, k + 1, 0], Sk[i, j, k + 1, 1],
                        Sk[i, j, k + 1, 2], Wk[i, j, k + 1], lam_k[i, j, k + 1], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            cut = i == 0 and cut_implicit and cut0[j, k] == CUT
            in_line_m = t > 0 and mir == jm
            in_line_p = t < nj - 1 and mir == jp
            if cut and not in_line_m and not in_line_p:
                a = _od(q, dq, PAD - 1, J, K, PAD, mir + PAD, K, -Si[0, j, k, 0],
                        -Si[0, j, k, 1], -Si[0, j, k, 2], -Wi[0, j, k], lam_i[0, j, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            if t == 0:  # the break: j − 1 explicit
                a = _od(q, dq, I, J - 1, K, I, jm + PAD, K, -Sj[i, j, k, 0], -Sj[i, j, k, 1],
                        -Sj[i, j, k, 2], -Wj[i, j, k], lam_j[i, j, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            if t == nj - 1:  # the break: j + 1 explicit
                a = _od(q, dq, I, J + 1, K, I, jp + PAD, K, Sj[i, j + 1, k, 0],
                        Sj[i, j + 1, k, 1], Sj[i, j + 1, k, 2], Wj[i, j + 1, k],
                        lam_j[i, j + 1, k], beta)
                o0 += a[0]
                o1 += a[1]
                o2 += a[2]
                o3 += a[3]
            rs[t, 0] = -res[i, j, k, 0] - o0
            rs[t, 1] = -res[i, j, k, 1] - o1
            rs[t, 2] = -res[i, j, k, 2] - o2
            rs[t, 3] = -res[i, j, k, 3] - o3
            # blocks
            for a in range(4):
                for c in range(4):
                    Ds[t, a, c] = 0.0
                    Ls[t, a, c] = 0.0
                    Us[t, a, c] = 0.0
            Ds[t, 0, 0] = diag[i, j, k, 0]
            for a in range(1, 4):
                Ds[t, a, a] = diag[i, j, k, 1]
            if t > 0:
                # j face j (between jm and j), outward from j: −Sj[i, j]
                _add_od_block(q, I, J - 1, K, -Sj[i, j, k, 0], -Sj[i, j, k, 1],
                              -Sj[i, j, k, 2], -Wj[i, j, k], lam_j[i, j, k], beta, Ls[t], Bs)
                if cut and in_line_m:
                    _add_od_block(q, PAD - 1, J, K, -Si[0, j, k, 0], -Si[0, j, k, 1],
                                  -Si[0, j, k, 2], -Wi[0, j, k], lam_i[0, j, k], beta, Ls[t],
                                  Bs)
            if t < nj - 1:
                _add_od_block(q, I, J + 1, K, Sj[i, j + 1, k, 0], Sj[i, j + 1, k, 1],
                              Sj[i, j + 1, k, 2], Wj[i, j + 1, k], lam_j[i, j + 1, k], beta,
                              Us[t], Bs)
                if cut and in_line_p:
                    _add_od_block(q, PAD - 1, J, K, -Si[0, j, k, 0], -Si[0, j, k, 1],
                                  -Si[0, j, k, 2], -Wi[0, j, k], lam_i[0, j, k], beta, Us[t],
                                  Bs)
        # block Thomas
        for t in range(nj):
            for a in range(4):
                for c in range(4):
                    Ms[a, c] = Ds[t, a, c]
            b0, b1, b2, b3 = rs[t, 0], rs[t, 1], rs[t, 2], rs[t, 3]
            if t > 0:
                for a in range(4):
                    for c in range(4):
                        acc = Ms[a, c]
                        for m in range(4):
                            acc -= Ls[t, a, m] * Cs[t - 1, m, c]
                        Ms[a, c] = acc
                b0 -= (Ls[t, 0, 0] * rs[t - 1, 0] + Ls[t, 0, 1] * rs[t - 1, 1]
                       + Ls[t, 0, 2] * rs[t - 1, 2] + Ls[t, 0, 3] * rs[t - 1, 3])
                b1 -= (Ls[t, 1, 0] * rs[t - 1, 0] + Ls[t, 1, 1] * rs[t - 1, 1]
                       + Ls[t, 1, 2] * rs[t - 1, 2] + Ls[t, 1, 3] * rs[t - 1, 3])
                b2 -= (Ls[t, 2, 0] * rs[t - 1, 0] + Ls[t, 2, 1] * rs[t - 1, 1]
                       + Ls[t, 2, 2] * rs[t - 1, 2] + Ls[t, 2, 3] * rs[t - 1, 3])
                b3 -= (Ls[t, 3, 0] * rs[t - 1, 0] + Ls[t, 3, 1] * rs[t - 1, 1]
                       + Ls[t, 3, 2] * rs[t - 1, 2] + Ls[t, 3, 3] * rs[t - 1, 3])
            _invert4(Ms, Ws)
            for a in range(4):
                rs[t, a] = Ms[a, 0] * b0 + Ms[a, 1] * b1 + Ms[a, 2] * b2 + Ms[a, 3] * b3
            if t < nj - 1:
                for a in range(4):
                    for c in range(4):
                        acc = 0.0
                        for m in range(4):
                            acc += Ms[a, m] * Us[t, m, c]
                        Cs[t, a, c] = acc
        for t in range(nj - 2, -1, -1):
            for a in range(4):
                rs[t, a] -= (Cs[t, a, 0] * rs[t + 1, 0] + Cs[t, a, 1] * rs[t + 1, 1]
                             + Cs[t, a, 2] * rs[t + 1, 2] + Cs[t, a, 3] * rs[t + 1, 3])
    # written after all sections are solved: a section reads its k ± 1
    # neighbours' Δq, independent of the thread count
    for s in prange(sheet_k.shape[0]):
        K = sheet_k[s] + PAD
        for t in range(nj):
            j = (j0 + t) % nj
            for a in range(4):
                dq[PAD + i, j + PAD, K, a] = r[s, t, a]
