"""LU-SGS (Yoon & Jameson) for the pseudo-time system.

Linearising each face flux as F ≈ ½[F(q_c) + F(q_nb)] − λ_f (q_nb − q_c)
with the scalar λ_f = ½ω·max|λ(A_f)| + ν|S_f|²/(d·S_f) (``lam`` arrays from
the flux kernels) gives, with Σ_f A_c(S_f) = 0 by the closure of the faces
and of the grid fluxes,

    D Δq_c + Σ_nb [½ A(q_nb; S_f, W_f) − λ_f] Δq_nb = −R*_c,
    D = (1 + 1/CFL) Σ_f λ_f  (+ 3 vol/(2Δt) for the momentum rows),

S_f, W_f outward from c.  (D + L) D⁻¹ (D + U) Δq = −R* is solved by one
forward and one backward sweep; A(q_nb) Δq_nb is evaluated exactly
(matrix-free), D is a scalar per row, so nothing is inverted.  Ghost cells
have Δq = 0 (explicit boundary conditions), with two exceptions:

* wall cells (``wslot`` ≥ 0) take a 4×4 block D instead of the scalar one,
  holding the wall flux's true dependence on the cell
  (:func:`wall_block_diagonal`, inverted once per sub-iteration);
* across the cut (``cut_implicit``; i = 0 faces coded CUT in ``cut0``) the
  mirror cell j' = nj−1−j is a real neighbour: the cells j ≥ nj/2 take
  the mirror's new Δq in the forward sweep (their L part), the cells
  j < nj/2 in the backward sweep (their U part) — the mirror always comes
  earlier in the respective sweep, in both orderings;
* across a periodic j axis (``j_periodic``) likewise: cell j = nj−1 takes
  its neighbour j = 0 in the forward sweep, cell 0 its neighbour nj−1 in
  the backward sweep.

Orderings (``SolverSettings.sweep``):

* ``"hyperplane"``: the sweeps run over the hyperplanes i + j = const of
  k-pencils.  Every pencil of a hyperplane is independent (its i−1 and j−1
  neighbours lie on the previous one, its k−1 neighbour earlier in the same
  pencil), so the pencils run in parallel, each walking contiguous memory:
  the exact LU-SGS, independent of the number of threads, at the price of
  one synchronisation per hyperplane (ni + nj per sweep).
* ``"kblocks"``: the span is cut into blocks swept concurrently in plain
  lexicographic order, the k-coupling across block ends dropped from the
  implicit operator: two synchronisations per sub-iteration.
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel
from .codes import CUT
from .flux import PAD, ac_jac_times


@kernel(inline="always")
def _offdiag(q, dq, I, J, K, sx, sy, sz, w, lam, beta):
    """[½ A(q_nb; S, W) − λ] Δq_nb for the padded neighbour (I, J, K)."""
    d0, d1, d2, d3 = dq[I, J, K, 0], dq[I, J, K, 1], dq[I, J, K, 2], dq[I, J, K, 3]
    a0, a1, a2, a3 = ac_jac_times(q[I, J, K, 0], q[I, J, K, 1], q[I, J, K, 2], q[I, J, K, 3],
                                  sx, sy, sz, w, beta, d0, d1, d2, d3)
    return 0.5 * a0 - lam * d0, 0.5 * a1 - lam * d1, 0.5 * a2 - lam * d2, 0.5 * a3 - lam * d3


@kernel(inline="always")
def _lower(q, dq, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, i, j, k, with_k):
    """Σ over the i−1, j−1 and (if ``with_k``) k−1 neighbours."""
    I, J, K = i + PAD, j + PAD, k + PAD
    a = _offdiag(q, dq, I - 1, J, K, -Si[i, j, k, 0], -Si[i, j, k, 1], -Si[i, j, k, 2],
                 -Wi[i, j, k], lam_i[i, j, k], beta)
    b = _offdiag(q, dq, I, J - 1, K, -Sj[i, j, k, 0], -Sj[i, j, k, 1], -Sj[i, j, k, 2],
                 -Wj[i, j, k], lam_j[i, j, k], beta)
    if not with_k:
        return a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]
    c = _offdiag(q, dq, I, J, K - 1, -Sk[i, j, k, 0], -Sk[i, j, k, 1], -Sk[i, j, k, 2],
                 -Wk[i, j, k], lam_k[i, j, k], beta)
    return a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2], a[3] + b[3] + c[3]


@kernel(inline="always")
def _upper(q, dq, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, i, j, k, with_k):
    """Σ over the i+1, j+1 and (if ``with_k``) k+1 neighbours."""
    I, J, K = i + PAD, j + PAD, k + PAD
    a = _offdiag(q, dq, I + 1, J, K, Si[i + 1, j, k, 0], Si[i + 1, j, k, 1], Si[i + 1, j, k, 2],
                 Wi[i + 1, j, k], lam_i[i + 1, j, k], beta)
    b = _offdiag(q, dq, I, J + 1, K, Sj[i, j + 1, k, 0], Sj[i, j + 1, k, 1], Sj[i, j + 1, k, 2],
                 Wj[i, j + 1, k], lam_j[i, j + 1, k], beta)
    if not with_k:
        return a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]
    c = _offdiag(q, dq, I, J, K + 1, Sk[i, j, k + 1, 0], Sk[i, j, k + 1, 1], Sk[i, j, k + 1, 2],
                 Wk[i, j, k + 1], lam_k[i, j, k + 1], beta)
    return a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2], a[3] + b[3] + c[3]


@kernel(inline="always")
def _forward_cell(q, res, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta,
                  dq, i, j, k, with_k, cut0, cut_implicit, j_periodic):
    I, J, K = i + PAD, j + PAD, k + PAD
    nj = res.shape[1]
    if cut_implicit and i == 0 and 2 * j >= nj and cut0[j, k] == CUT:
        # the mirror cell across the cut came earlier in this sweep
        for c in range(4):
            dq[PAD - 1, J, K, c] = dq[PAD, nj - 1 - j + PAD, K, c]
    o = _lower(q, dq, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, i, j, k, with_k)
    if i == 0:
        for c in range(4):
            dq[PAD - 1, J, K, c] = 0.0
    if j_periodic and j == nj - 1:
        # the periodic neighbour j + 1 ≡ 0 came earlier in this sweep
        for c in range(4):
            dq[I, J + 1, K, c] = dq[I, PAD, K, c]
        m = _offdiag(q, dq, I, J + 1, K, Sj[i, nj, k, 0], Sj[i, nj, k, 1], Sj[i, nj, k, 2],
                     Wj[i, nj, k], lam_j[i, nj, k], beta)
        for c in range(4):
            dq[I, J + 1, K, c] = 0.0
        o = (o[0] + m[0], o[1] + m[1], o[2] + m[2], o[3] + m[3])
    r0 = -res[i, j, k, 0] - o[0]
    r1 = -res[i, j, k, 1] - o[1]
    r2 = -res[i, j, k, 2] - o[2]
    r3 = -res[i, j, k, 3] - o[3]
    s = wslot[i, j, k]
    if s >= 0:
        for c in range(4):
            dq[I, J, K, c] = (dblk[s, c, 0] * r0 + dblk[s, c, 1] * r1 + dblk[s, c, 2] * r2
                              + dblk[s, c, 3] * r3)
        return
    dq[I, J, K, 0] = r0 / diag[i, j, k, 0]
    rd = 1.0 / diag[i, j, k, 1]
    dq[I, J, K, 1] = r1 * rd
    dq[I, J, K, 2] = r2 * rd
    dq[I, J, K, 3] = r3 * rd


@kernel(inline="always")
def _backward_cell(q, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, dq,
                   i, j, k, with_k, cut0, cut_implicit, j_periodic):
    o = _upper(q, dq, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, i, j, k, with_k)
    I, J, K = i + PAD, j + PAD, k + PAD
    nj = diag.shape[1]
    if cut_implicit and i == 0 and 2 * j < nj and cut0[j, k] == CUT:
        # the mirror cell across the cut: later in the forward order, so
        # its final Δq is known in the backward sweep
        for c in range(4):
            dq[PAD - 1, J, K, c] = dq[PAD, nj - 1 - j + PAD, K, c]
        m = _offdiag(q, dq, PAD - 1, J, K, -Si[0, j, k, 0], -Si[0, j, k, 1], -Si[0, j, k, 2],
                     -Wi[0, j, k], lam_i[0, j, k], beta)
        for c in range(4):
            dq[PAD - 1, J, K, c] = 0.0
        o = (o[0] + m[0], o[1] + m[1], o[2] + m[2], o[3] + m[3])
    if j_periodic and j == 0:
        # the periodic neighbour j − 1 ≡ nj − 1: later in the forward order
        for c in range(4):
            dq[I, J - 1, K, c] = dq[I, nj - 1 + PAD, K, c]
        m = _offdiag(q, dq, I, J - 1, K, -Sj[i, 0, k, 0], -Sj[i, 0, k, 1], -Sj[i, 0, k, 2],
                     -Wj[i, 0, k], lam_j[i, 0, k], beta)
        for c in range(4):
            dq[I, J - 1, K, c] = 0.0
        o = (o[0] + m[0], o[1] + m[1], o[2] + m[2], o[3] + m[3])
    s = wslot[i, j, k]
    if s >= 0:
        for c in range(4):
            dq[I, J, K, c] -= (dblk[s, c, 0] * o[0] + dblk[s, c, 1] * o[1]
                               + dblk[s, c, 2] * o[2] + dblk[s, c, 3] * o[3])
        return
    dq[I, J, K, 0] -= o[0] / diag[i, j, k, 0]
    rd = 1.0 / diag[i, j, k, 1]
    dq[I, J, K, 1] -= o[1] * rd
    dq[I, J, K, 2] -= o[2] * rd
    dq[I, J, K, 3] -= o[3] * rd


@kernel(parallel=True)
def lusgs_sweeps(q, res, diag, wslot, dblk, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj,
                 Wk, lam_i, lam_j, lam_k, beta, dq):
    """Δq (padded, ghosts must be zero) from one LU-SGS forward and backward
    sweep on the residual ``res``."""
    ni, nj, nk = res.shape[0], res.shape[1], res.shape[2]
    nlev = ni + nj - 1
    for lev in range(nlev):
        for i in prange(max(0, lev - nj + 1), min(ni, lev + 1)):
            j = lev - i
            for k in range(nk):
                _forward_cell(q, res, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j,
                              lam_k, beta, dq, i, j, k, True, cut0, cut_implicit, j_periodic)
    for lev in range(nlev - 1, -1, -1):
        for i in prange(max(0, lev - nj + 1), min(ni, lev + 1)):
            j = lev - i
            for k in range(nk - 1, -1, -1):
                _backward_cell(q, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j,
                               lam_k, beta, dq, i, j, k, True, cut0, cut_implicit, j_periodic)


@kernel(parallel=True)
def lusgs_sweeps_kblocks(q, res, diag, wslot, dblk, cut0, cut_implicit, j_periodic, Si, Sj, Sk,
                         Wi, Wj, Wk, lam_i, lam_j, lam_k, beta, dq, nblocks):
    """As :func:`lusgs_sweeps`, but with the k range cut into ``nblocks``
    blocks swept independently (one parallel region per sweep instead of one
    per hyperplane); the k-coupling across block ends is left out of the
    implicit operator.  The result depends on ``nblocks``, not on the number
    of threads."""
    ni, nj, nk = res.shape[0], res.shape[1], res.shape[2]
    for b in prange(nblocks):
        k0, k1 = b * nk // nblocks, (b + 1) * nk // nblocks
        for i in range(ni):
            for j in range(nj):
                for k in range(k0, k1):
                    _forward_cell(q, res, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j,
                                  lam_k, beta, dq, i, j, k, k > k0, cut0, cut_implicit,
                                  j_periodic)
    for b in prange(nblocks):
        k0, k1 = b * nk // nblocks, (b + 1) * nk // nblocks
        for i in range(ni - 1, -1, -1):
            for j in range(nj - 1, -1, -1):
                for k in range(k1 - 1, k0 - 1, -1):
                    _backward_cell(q, diag, wslot, dblk, Si, Sj, Sk, Wi, Wj, Wk, lam_i, lam_j,
                                   lam_k, beta, dq, i, j, k, k < k1 - 1, cut0, cut_implicit,
                                   j_periodic)


@kernel(parallel=True)
def apply_update(q, dq, rows):
    """q += Δq on the interior cells of the i rows < ``rows``."""
    nj, nk = q.shape[1] - 2 * PAD, q.shape[2] - 2 * PAD
    for i in prange(rows):
        I = i + PAD
        for j in range(nj):
            J = j + PAD
            for k in range(nk):
                K = k + PAD
                for c in range(4):
                    q[I, J, K, c] += dq[I, J, K, c]


@kernel(inline="always")
def _invert4(a, w):
    """Invert the 4×4 matrix ``a`` in place (Gauss–Jordan with partial
    pivoting; ``w`` a (4, 8) work array)."""
    for r in range(4):
        for c in range(4):
            w[r, c] = a[r, c]
            w[r, 4 + c] = 1.0 if r == c else 0.0
    for c in range(4):
        piv = c
        for r in range(c + 1, 4):
            if abs(w[r, c]) > abs(w[piv, c]):
                piv = r
        if piv != c:
            for m in range(8):
                w[c, m], w[piv, m] = w[piv, m], w[c, m]
        rp = 1.0 / w[c, c]
        for m in range(8):
            w[c, m] *= rp
        for r in range(4):
            if r != c:
                f = w[r, c]
                if f != 0.0:
                    for m in range(8):
                        w[r, m] -= f * w[c, m]
    for r in range(4):
        for c in range(4):
            a[r, c] = w[r, 4 + c]


@kernel
def wall_block_diagonal(q, diag, lam_i, lam_j, lam_k, Si, Sj, Sk, Wi, Wj, Wk, slot_cell,
                        wf_slot, wf_face, wf_ds, beta, nu, dblk, work):
    """Inverse 4×4 LU-SGS diagonal blocks of the wall cells (point-implicit
    wall condition).

    For a cell with a wall face w the scalar diagonal D = Σ_f λ_f counts
    that face as ½A(q_c; S_w, W_w) + λ_w (through Σ_f A_c(S_f) = 0), as if
    the ghost were an independent neighbour with Δq = 0.  The wall flux
    really depends on the cell through its ghosts only: the pressure
    ½(p_c + p_ghost) S_w with p_ghost − p_c fixed, the viscous flux through
    u_ghost = 2u_g − u_c, nothing in the volume flux βW.  The block is

        D_w = D − Σ_w [λ_w I + ½A(q_c; S_w, W_w) − J_w],
        J_w = [[0, 0], [S_w, 2ν (d·S_w)/|d|² I]],

    S_w, W_w outward, d from the cell centroid to the ghost's (the exact
    derivative of the compact viscous difference); the p–u coupling through
    β and S_w, which the scalar diagonal cannot represent, is kept.

    Parameters
    ----------
    slot_cell : (ns, 3) int — interior cell (i, j, k) of each block.
    wf_slot : (nf,) int — block of each wall face.
    wf_face : (nf, 5) int — axis, face index (a, b, c) in that axis' face
        arrays, orientation (+1: the face arrays' S points out of the cell).
    wf_ds : (nf,) — 2 (d·S_w)/|d|².
    dblk : (ns, 4, 4) out — the inverted blocks.
    work : (4, 8) work array.
    """
    wall_block_matrix(q, diag, lam_i, lam_j, lam_k, Si, Sj, Sk, Wi, Wj, Wk, slot_cell, wf_slot,
                      wf_face, wf_ds, beta, nu, dblk)
    for s in range(slot_cell.shape[0]):
        _invert4(dblk[s], work)


@kernel
def wall_block_matrix(q, diag, lam_i, lam_j, lam_k, Si, Sj, Sk, Wi, Wj, Wk, slot_cell,
                      wf_slot, wf_face, wf_ds, beta, nu, dblk):
    """The wall cells' 4×4 blocks of :func:`wall_block_diagonal`, not
    inverted (the line solver of :mod:`flapcfd.kernels.lines` takes them
    as they are, with ``wf_ds`` = 2|S_w|²/(d·S_w) in place of the compact
    difference's 2(d·S_w)/|d|²; :func:`wall_block_diagonal` inverts
    them)."""
    ns = slot_cell.shape[0]
    for s in range(ns):
        i, j, k = slot_cell[s, 0], slot_cell[s, 1], slot_cell[s, 2]
        for r in range(4):
            for c in range(4):
                dblk[s, r, c] = 0.0
        dblk[s, 0, 0] = diag[i, j, k, 0]
        for r in range(1, 4):
            dblk[s, r, r] = diag[i, j, k, 1]
    for f in range(wf_slot.shape[0]):
        s = wf_slot[f]
        i, j, k = slot_cell[s, 0], slot_cell[s, 1], slot_cell[s, 2]
        ax, a, b, c, sg = wf_face[f, 0], wf_face[f, 1], wf_face[f, 2], wf_face[f, 3], wf_face[f, 4]
        if ax == 0:
            sx, sy, sz, w, lam = Si[a, b, c, 0], Si[a, b, c, 1], Si[a, b, c, 2], Wi[a, b, c], \
                lam_i[a, b, c]
        elif ax == 1:
            sx, sy, sz, w, lam = Sj[a, b, c, 0], Sj[a, b, c, 1], Sj[a, b, c, 2], Wj[a, b, c], \
                lam_j[a, b, c]
        else:
            sx, sy, sz, w, lam = Sk[a, b, c, 0], Sk[a, b, c, 1], Sk[a, b, c, 2], Wk[a, b, c], \
                lam_k[a, b, c]
        sx *= sg
        sy *= sg
        sz *= sg
        w *= sg
        I, J, K = i + PAD, j + PAD, k + PAD
        ux, uy, uz = q[I, J, K, 1], q[I, J, K, 2], q[I, J, K, 3]
        ur = ux * sx + uy * sy + uz * sz - w
        S = (sx, sy, sz)
        u = (ux, uy, uz)
        for r in range(4):
            dblk[s, r, r] -= lam
        for r in range(3):
            dblk[s, 0, 1 + r] -= 0.5 * beta * S[r]
            # −½ S (from −½A) + S (the wall pressure of J_w)
            dblk[s, 1 + r, 0] += 0.5 * S[r]
            dblk[s, 1 + r, 1 + r] += nu * wf_ds[f] - 0.5 * ur
            for cc in range(3):
                dblk[s, 1 + r, 1 + cc] -= 0.5 * u[r] * S[cc]


