"""Aggregation coarse space for the pseudo-time iteration (two-level).

Cells are grouped into index-space boxes (aggregates); with the piecewise-
constant prolongation P and the restriction Pᵀ (sums over the aggregate)
the coarse operator is the Galerkin product Pᵀ A P of the first-order
implicit operator of the sweeps,

    A[c, c] = D_c (the 4×4 wall block in the wall cells),
    A[c, nb] = ½ A(q_nb; S_f, W_f) − λ_f I   (S_f, W_f outward from c),

over the interior faces, the cut faces (mirror cells) and the periodic j
faces (the couplings the sweeps keep), i.e. every block of A added into its
aggregates' pair ("additive correction multigrid").  The slow modes of the
sweeps are smooth and global (the pressure field in the large far-field
cells, where the physical time term makes the pseudo-time system
elliptic); the coarse solve removes them.
"""

from __future__ import annotations

from ._jit import kernel
from .codes import CUT
from .flux import PAD


@kernel(inline="always")
def _add_block(q, I, J, K, sx, sy, sz, w, lam, beta, C, Cn, diag_blk, rows, cols, vals, n):
    """Add ½A(q[I,J,K]; S, W) − λ I into the coarse pair (C, Cn)."""
    ux, uy, uz = q[I, J, K, 1], q[I, J, K, 2], q[I, J, K, 3]
    ur = ux * sx + uy * sy + uz * sz - w
    s = (sx, sy, sz)
    u = (ux, uy, uz)
    if C == Cn:
        blk = diag_blk[C]
        blk[0, 0] -= lam
        for r in range(3):
            blk[0, 1 + r] += 0.5 * beta * s[r]
            blk[1 + r, 0] += 0.5 * s[r]
            blk[1 + r, 1 + r] += 0.5 * ur - lam
            for c in range(3):
                blk[1 + r, 1 + c] += 0.5 * u[r] * s[c]
        return n
    rows[n] = C
    cols[n] = Cn
    v = vals[n]
    for a in range(4):
        for c in range(4):
            v[a, c] = 0.0
    v[0, 0] = -lam
    for r in range(3):
        v[0, 1 + r] = 0.5 * beta * s[r]
        v[1 + r, 0] = 0.5 * s[r]
        v[1 + r, 1 + r] = 0.5 * ur - lam
        for c in range(3):
            v[1 + r, 1 + c] += 0.5 * u[r] * s[c]
    return n + 1


@kernel
def coarse_operator(q, diag, wslot, wblk, cut0, cut_implicit, j_periodic, Si, Sj, Sk, Wi, Wj,
                    Wk, lam_i, lam_j, lam_k, beta, theta, agg, diag_blk, rows, cols, vals):
    """Galerkin coarse operator of the first-order implicit operator.

    agg (ni, nj, nk) int: aggregate of every cell.  Out: diag_blk (nc, 4,
    4) the aggregates' diagonal blocks; rows, cols (m,), vals (m, 4, 4) the
    off-diagonal block entries between different aggregates (duplicates to
    be summed), m ≥ 6 ni nj nk.  Returns their number.

    ``theta`` scales the first-order dissipation (every λ, in the diagonal
    Σλ(1 + 1/CFL) and in the neighbour terms): 1 is the sweeps' operator;
    smaller values bring the coarse operator closer to the true Jacobian
    for the smooth modes, whose MUSCL dissipation is far below λ."""
    ni, nj, nk = diag.shape[0], diag.shape[1], diag.shape[2]
    for C in range(diag_blk.shape[0]):
        for a in range(4):
            for c in range(4):
                diag_blk[C, a, c] = 0.0
    n = 0
    for i in range(ni):
        for j in range(nj):
            for k in range(nk):
                C = agg[i, j, k]
                s = wslot[i, j, k]
                red = (1.0 - theta) * diag[i, j, k, 0]
                if s >= 0:
                    for a in range(4):
                        for c in range(4):
                            diag_blk[C, a, c] += wblk[s, a, c]
                        diag_blk[C, a, a] -= red
                else:
                    diag_blk[C, 0, 0] += diag[i, j, k, 0] - red
                    for a in range(1, 4):
                        diag_blk[C, a, a] += diag[i, j, k, 1] - red
                I, J, K = i + PAD, j + PAD, k + PAD
                if i > 0:
                    n = _add_block(q, I - 1, J, K, -Si[i, j, k, 0], -Si[i, j, k, 1],
                                   -Si[i, j, k, 2], -Wi[i, j, k], theta * lam_i[i, j, k], beta, C,
                                   agg[i - 1, j, k], diag_blk, rows, cols, vals, n)
                elif cut_implicit and cut0[j, k] == CUT:
                    n = _add_block(q, I - 1, J, K, -Si[0, j, k, 0], -Si[0, j, k, 1],
                                   -Si[0, j, k, 2], -Wi[0, j, k], theta * lam_i[0, j, k], beta, C,
                                   agg[0, nj - 1 - j, k], diag_blk, rows, cols, vals, n)
                if i < ni - 1:
                    n = _add_block(q, I + 1, J, K, Si[i + 1, j, k, 0], Si[i + 1, j, k, 1],
                                   Si[i + 1, j, k, 2], Wi[i + 1, j, k], theta * lam_i[i + 1, j, k],
                                   beta, C, agg[i + 1, j, k], diag_blk, rows, cols, vals, n)
                if j > 0:
                    n = _add_block(q, I, J - 1, K, -Sj[i, j, k, 0], -Sj[i, j, k, 1],
                                   -Sj[i, j, k, 2], -Wj[i, j, k], theta * lam_j[i, j, k], beta, C,
                                   agg[i, j - 1, k], diag_blk, rows, cols, vals, n)
                elif j_periodic:
                    n = _add_block(q, I, J - 1, K, -Sj[i, 0, k, 0], -Sj[i, 0, k, 1],
                                   -Sj[i, 0, k, 2], -Wj[i, 0, k], theta * lam_j[i, 0, k], beta, C,
                                   agg[i, nj - 1, k], diag_blk, rows, cols, vals, n)
                if j < nj - 1:
                    n = _add_block(q, I, J + 1, K, Sj[i, j + 1, k, 0], Sj[i, j + 1, k, 1],
                                   Sj[i, j + 1, k, 2], Wj[i, j + 1, k], theta * lam_j[i, j + 1, k],
                                   beta, C, agg[i, j + 1, k], diag_blk, rows, cols, vals, n)
                elif j_periodic:
                    n = _add_block(q, I, J + 1, K, Sj[i, nj, k, 0], Sj[i, nj, k, 1],
                                   Sj[i, nj, k, 2], Wj[i, nj, k], theta * lam_j[i, nj, k], beta, C,
                                   agg[i, 0, k], diag_blk, rows, cols, vals, n)
                if k > 0:
                    n = _add_block(q, I, J, K - 1, -Sk[i, j, k, 0], -Sk[i, j, k, 1],
                                   -Sk[i, j, k, 2], -Wk[i, j, k], theta * lam_k[i, j, k], beta, C,
                                   agg[i, j, k - 1], diag_blk, rows, cols, vals, n)
                if k < nk - 1:
                    n = _add_block(q, I, J, K + 1, Sk[i, j, k + 1, 0], Sk[i, j, k + 1, 1],
                                   Sk[i, j, k + 1, 2], Wk[i, j, k + 1], theta * lam_k[i, j, k + 1],
                                   beta, C, agg[i, j, k + 1], diag_blk, rows, cols, vals, n)
    return n
