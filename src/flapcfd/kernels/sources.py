"""Cell sources: the frame term, the BDF2 physical-time term, a given
(manufactured) source; the LU-SGS diagonal; the residual norm and the discrete ∇·u.

The unsteady residual of cell c (vol dq/dτ = −R*) is

    R*_p = R_p − β vol s_p,
    R*_u = R_u + vol Ω×u + vol (3u − 4uⁿ + uⁿ⁻¹)/(2Δt) − vol s_u,

with R the face fluxes.  The discrete divergence is the one the scheme
conserves, ∇·u = R*_p/(β vol): the net numerical volume flux of the cell
(which vanishes at pseudo-convergence), not the central Σ ū_f·S_f.
Ω×u alone is the frame term of the absolute
velocity in wing-frame components (docs/method.md §7, §12).
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel
from .flux import PAD


@kernel(parallel=True)
def add_sources(q, qn, qnm1, vol, src, has_src, Om, rdt, lam_i, lam_j, lam_k, cfl_inv, beta,
                res, diag, sq_partial, div_partial, divsq_partial, weight, has_weight,
                wsq_partial, wdivsq_partial, rows, coeffs=True):
    """Add the cell sources to ``res`` (in place) and fill the LU-SGS
    diagonal ``diag`` (…, 2: continuity, momentum).

    Parameters
    ----------
    q : (ni+4, nj+4, nk+4, 4) padded current iterate.
    qn, qnm1 : (ni, nj, nk, 4) time levels n and n−1.
    src : (ni, nj, nk, 4) cell-integrated source (continuity row already
        times β), read only if ``has_src``.
    rdt : 1/Δt (0 for a steady problem).
    cfl_inv : 1/CFL of the local pseudo-time step, vol/Δτ = Σ_f lam_f / CFL.
    sq_partial : (ni,) per-slab sums of ((R*_p/β)² + |R*_u|²)/vol, i.e. of
        vol·|r|² with r = R*/vol the residual per unit volume: the squared
        L2 norm of the residual field (tiny cells at the tip's edges weigh
        by their volume, not as much as the largest cells).
    div_partial : (ni,) per-slab max |R*_p|/(β vol).
    divsq_partial : (ni,) per-slab sums of vol (R*_p/(β vol))²: the squared
        L2 norm of ∇·u.  Per-slab partial reductions keep the results
        independent of the thread count.
    weight : (ni, nj, nk) cell weight, read only if ``has_weight``
        (otherwise any array, e.g. (1, 1, 1)).
    wsq_partial, wdivsq_partial : (ni,) if ``has_weight``: the per-slab
        sums of ``sq_partial`` and ``divsq_partial`` with every cell
        weighted by ``weight`` — the norms restricted to part of the grid
        (the span cells of ``convergence = "span"`` and
        ``divergence_region = "span"``) in the same pass, the same values
        as :func:`weighted_residual_norm`; untouched otherwise.
    rows : only the i rows < ``rows`` (their slabs' partial sums); the
        others keep their values.
    coeffs : false: ``diag`` is left as it is (a residual whose
        coefficients no sweep uses; its face coefficients were not made).
    """
    nj, nk = vol.shape[1], vol.shape[2]
    ox, oy, oz = Om[0], Om[1], Om[2]
    for i in prange(rows):
        I = i + PAD
        acc = 0.0
        dacc = 0.0
        dmax = 0.0
        wacc = 0.0
        wdacc = 0.0
        for j in range(nj):
            J = j + PAD
            for k in range(nk):
                K = k + PAD
                v = vol[i, j, k]
                ux, uy, uz = q[I, J, K, 1], q[I, J, K, 2], q[I, J, K, 3]
                r0 = res[i, j, k, 0]
                r1 = res[i, j, k, 1] + v * (oy * uz - oz * uy)
                r2 = res[i, j, k, 2] + v * (oz * ux - ox * uz)
                r3 = res[i, j, k, 3] + v * (ox * uy - oy * ux)
                if rdt != 0.0:
                    c = v * rdt
                    r1 += c * (1.5 * ux - 2.0 * qn[i, j, k, 1] + 0.5 * qnm1[i, j, k, 1])
                    r2 += c * (1.5 * uy - 2.0 * qn[i, j, k, 2] + 0.5 * qnm1[i, j, k, 2])
                    r3 += c * (1.5 * uz - 2.0 * qn[i, j, k, 3] + 0.5 * qnm1[i, j, k, 3])
                if has_src:
                    r0 -= src[i, j, k, 0]
                    r1 -= src[i, j, k, 1]
                    r2 -= src[i, j, k, 2]
                    r3 -= src[i, j, k, 3]
                res[i, j, k, 0] = r0
                res[i, j, k, 1] = r1
                res[i, j, k, 2] = r2
                res[i, j, k, 3] = r3
                if coeffs:
                    sl = (lam_i[i, j, k] + lam_i[i + 1, j, k] + lam_j[i, j, k]
                          + lam_j[i, j + 1, k] + lam_k[i, j, k] + lam_k[i, j, k + 1])
                    d0 = (1.0 + cfl_inv) * sl
                    diag[i, j, k, 0] = d0
                    diag[i, j, k, 1] = d0 + 1.5 * v * rdt
                rv = 1.0 / v
                dv = r0 * rv / beta
                acc += (dv * dv + (r1 * rv) ** 2 + (r2 * rv) ** 2 + (r3 * rv) ** 2) * v
                dacc += dv * dv * v
                dmax = max(dmax, abs(dv))
                if has_weight:
                    w = weight[i, j, k]
                    if w != 0.0:
                        wacc += w * (dv * dv + (r1 * rv) ** 2 + (r2 * rv) ** 2
                                     + (r3 * rv) ** 2) * v
                        wdacc += w * (dv * dv) * v
        sq_partial[i] = acc
        div_partial[i] = dmax
        divsq_partial[i] = dacc
        if has_weight:
            wsq_partial[i] = wacc
            wdivsq_partial[i] = wdacc


@kernel(parallel=True)
def weighted_residual_norm(res, vol, weight, beta, sq_partial, divsq_partial):
    """Per-slab sums of weight·vol·|r|² with r = R*/vol (continuity row over
    β), for a cell weight (ni, nj, nk): the squared residual norm of
    :func:`add_sources` restricted to, or weighted over, part of the grid
    (the convergence test ``convergence = "span"``), and in
    ``divsq_partial`` those of weight·vol·(∇·u)², ∇·u = R*_p/(β vol) (the
    squared L2 ∇·u so restricted, ``divergence_region = "span"``).  Reads
    ``res`` only (a separate pass; inside a step :func:`add_sources` gives
    the same sums); the per-slab partial sums keep the result independent
    of the thread count."""
    ni, nj, nk = vol.shape
    for i in prange(ni):
        acc = 0.0
        dacc = 0.0
        for j in range(nj):
            for k in range(nk):
                w = weight[i, j, k]
                if w == 0.0:
                    continue
                rv = 1.0 / vol[i, j, k]
                dv = res[i, j, k, 0] * rv / beta
                acc += w * (dv * dv + (res[i, j, k, 1] * rv) ** 2 + (res[i, j, k, 2] * rv) ** 2
                            + (res[i, j, k, 3] * rv) ** 2) * vol[i, j, k]
                dacc += w * (dv * dv) * vol[i, j, k]
        sq_partial[i] = acc
        divsq_partial[i] = dacc
