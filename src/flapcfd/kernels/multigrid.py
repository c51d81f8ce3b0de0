"""Grid transfers of the FAS multigrid in pseudo time (docs/solver.md,
"Multigrid in pseudo time (FAS)").

A coarse level's nodes are fine nodes at the index lists ``ni_``, ``nj_``,
``nk_`` (increasing, first and last included): coarse cell (I, J, K) is the
union of the fine cells ni_[I] <= i < ni_[I+1], nj_[J] <= j < nj_[J+1],
nk_[K] <= k < nk_[K+1].  Restriction of the state is the volume-weighted
mean of the children, restriction of a cell-integrated quantity (the
residual R*) their sum; prolongation interpolates a coarse correction to the
fine cells with per-direction tables (lo, hi, w): fine cell i takes
(1 − w[i]) c[lo[i]] + w[i] c[hi[i]] per direction, tensor product over the
three (injection: lo = hi = the parent).  Padded arrays (PAD ghosts) for the
states, unpadded for the cell arrays, as in :mod:`flapcfd.kernels.flux`.
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel
from .flux import PAD


@kernel(parallel=True)
def restrict_mean(af, fo, volf, ni_, nj_, nk_, volc, ac, co):
    """ac (coarse) = the volume-weighted mean of the children of af (fine)
    in every coarse cell, for 4 components; ``fo`` and ``co`` are the ghost
    offsets of the two arrays (PAD for padded states, 0 for unpadded cell
    arrays such as the time levels of BDF2)."""
    nic, njc, nkc = volc.shape
    for I in prange(nic):
        for J in range(njc):
            for K in range(nkc):
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                a3 = 0.0
                for i in range(ni_[I], ni_[I + 1]):
                    for j in range(nj_[J], nj_[J + 1]):
                        for k in range(nk_[K], nk_[K + 1]):
                            v = volf[i, j, k]
                            a0 += v * af[i + fo, j + fo, k + fo, 0]
                            a1 += v * af[i + fo, j + fo, k + fo, 1]
                            a2 += v * af[i + fo, j + fo, k + fo, 2]
                            a3 += v * af[i + fo, j + fo, k + fo, 3]
                r = 1.0 / volc[I, J, K]
                ac[I + co, J + co, K + co, 0] = a0 * r
                ac[I + co, J + co, K + co, 1] = a1 * r
                ac[I + co, J + co, K + co, 2] = a2 * r
                ac[I + co, J + co, K + co, 3] = a3 * r


@kernel(parallel=True)
def fas_forcing(resc, resf, ni_, nj_, nk_, src):
    """src = resc − Σ_children resf per coarse cell: the FAS forcing that
    makes the coarse residual R*_c(q_c) − src equal the summed fine residual
    at the restricted state (resc = R*_c(I q) without forcing on entry);
    resc then holds that forced residual, Σ_children resf."""
    nic, njc, nkc = resc.shape[:3]
    for I in prange(nic):
        for J in range(njc):
            for K in range(nkc):
                a0 = 0.0
                a1 = 0.0
                a2 = 0.0
                a3 = 0.0
                for i in range(ni_[I], ni_[I + 1]):
                    for j in range(nj_[J], nj_[J + 1]):
                        for k in range(nk_[K], nk_[K + 1]):
                            a0 += resf[i, j, k, 0]
                            a1 += resf[i, j, k, 1]
                            a2 += resf[i, j, k, 2]
                            a3 += resf[i, j, k, 3]
                src[I, J, K, 0] = resc[I, J, K, 0] - a0
                resc[I, J, K, 0] = a0
                src[I, J, K, 1] = resc[I, J, K, 1] - a1
                resc[I, J, K, 1] = a1
                src[I, J, K, 2] = resc[I, J, K, 2] - a2
                resc[I, J, K, 2] = a2
                src[I, J, K, 3] = resc[I, J, K, 3] - a3
                resc[I, J, K, 3] = a3


@kernel(parallel=True)
def prolong_correction(qc, qc0, ilo, ihi, iw, jlo, jhi, jw, klo, khi, kw, damping, qf):
    """qf (padded, fine) += damping · P (qc − qc0) (padded, coarse), P the
    tensor-product interpolation of the tables (lo, hi, w) per direction."""
    nif = ilo.shape[0]
    njf = jlo.shape[0]
    nkf = klo.shape[0]
    for i in prange(nif):
        Ia = ilo[i] + PAD
        Ib = ihi[i] + PAD
        wi = iw[i]
        for j in range(njf):
            Ja = jlo[j] + PAD
            Jb = jhi[j] + PAD
            wj = jw[j]
            for k in range(nkf):
                Ka = klo[k] + PAD
                Kb = khi[k] + PAD
                wk = kw[k]
                for c in range(4):
                    d00 = ((1.0 - wk) * (qc[Ia, Ja, Ka, c] - qc0[Ia, Ja, Ka, c])
                           + wk * (qc[Ia, Ja, Kb, c] - qc0[Ia, Ja, Kb, c]))
                    d01 = ((1.0 - wk) * (qc[Ia, Jb, Ka, c] - qc0[Ia, Jb, Ka, c])
                           + wk * (qc[Ia, Jb, Kb, c] - qc0[Ia, Jb, Kb, c]))
                    d10 = ((1.0 - wk) * (qc[Ib, Ja, Ka, c] - qc0[Ib, Ja, Ka, c])
                           + wk * (qc[Ib, Ja, Kb, c] - qc0[Ib, Ja, Kb, c]))
                    d11 = ((1.0 - wk) * (qc[Ib, Jb, Ka, c] - qc0[Ib, Jb, Ka, c])
                           + wk * (qc[Ib, Jb, Kb, c] - qc0[Ib, Jb, Kb, c]))
                    d0 = (1.0 - wj) * d00 + wj * d01
                    d1 = (1.0 - wj) * d10 + wj * d11
                    qf[i + PAD, j + PAD, k + PAD, c] += damping * ((1.0 - wi) * d0 + wi * d1)
