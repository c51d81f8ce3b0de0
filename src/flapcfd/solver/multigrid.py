"""FAS geometric multigrid in pseudo time (docs/solver.md, "Multigrid in
pseudo time (FAS)").

Coarse levels are node subsamples of the fine grid (:func:`coarse_indices`):
every coarse cell is the union of its fine children, and its metrics are
the sums of theirs (:func:`agglomerate_metrics`: volumes, face vectors and
face moments add, so each coarse cell is closed and the grid fluxes keep the
discrete geometric conservation law).  A coarse level is another
:class:`~flapcfd.solver.flow.FlowSolver` on the subsampled nodes, with the
same motion, Re, Δt, boundaries and settings and the subsampled ``k_wall``;
its cell-integrated source slot holds the FAS forcing.  One cycle
(:meth:`Multigrid.cycle`) on level ℓ: ``mg_pre`` sweeps; restrict the state
(volume-weighted mean) and the residual (sum); forcing
src = R*_c(I q) − Σ R*_f; ``mg_cycle`` V (one) or W (two) coarse visits,
``mg_coarse`` sweeps on the coarsest; q += ``mg_damping`` · P(q_c − I q);
``mg_post`` sweeps.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import numpy.typing as npt

from flapcfd.kernels.flux import PAD
from flapcfd.kernels.multigrid import fas_forcing, prolong_correction, restrict_mean
from flapcfd.mesh.metrics import Metrics

__all__ = ["coarse_indices", "level_indices", "agglomerate_metrics", "prolongation_table",
           "Multigrid", "MIN_COARSE_CELLS"]

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: a coarse level is built only while every direction keeps this many cells
MIN_COARSE_CELLS = 3


def _segment(a: int, b: int) -> list[int]:
    """Node indices a..b subsampled: every other one; an odd number of
    cells (≥ 3) takes one coarse cell of 3 fine cells in the middle of the
    segment, a single cell stays."""
    n = b - a
    if n <= 2:
        return [a, b] if n else [a]
    if n % 2 == 0:
        return list(range(a, b + 1, 2))
    pairs = (n - 3) // 2
    before = pairs // 2
    out = [a + 2 * m for m in range(before + 1)]
    out.append(out[-1] + 3)
    while out[-1] < b:
        out.append(out[-1] + 2)
    return out


def coarse_indices(n_nodes: int, breaks: tuple[int, ...] = (), mirror: bool = False) -> IntArray:
    """The coarse node indices of one direction of ``n_nodes`` fine nodes:
    the first, the last and every break kept, every other index inside
    each segment between them (:func:`_segment`); with ``mirror`` (j, odd
    ``n_nodes``) the first half up to the middle node, mirrored, so that
    node n−1−j is kept with node j (the cut sheet's mirror cells)."""
    last = n_nodes - 1
    if mirror:
        if last % 2:
            raise ValueError("a mirrored direction needs an even number of cells")
        half = coarse_indices(last // 2 + 1, tuple(b for b in breaks if b <= last // 2))
        return np.concatenate([half, last - half[::-1][1:]]).astype(np.int64)
    cuts = sorted({0, last, *[int(b) for b in breaks if 0 < b < last]})
    out: list[int] = [0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        out.extend(_segment(a, b)[1:])
    return np.asarray(out, dtype=np.int64)


def level_indices(shape: tuple[int, int, int], k_wall: tuple[int, int] | None
                  ) -> tuple[IntArray, IntArray, IntArray]:
    """Coarse node indices (i, j, k) of a grid of ``shape`` nodes: j
    mirrored about the middle node (the leading edge of the O-H grid), the
    span ends ``k_wall`` kept in k."""
    ni, nj, nk = shape
    kb = tuple(int(k) for k in k_wall) if k_wall is not None else ()
    mirror = (nj - 1) % 2 == 0
    return (coarse_indices(ni), coarse_indices(nj, mirror=mirror), coarse_indices(nk, kb))


def _sum_blocks(a: Array, starts: tuple[IntArray | None, ...]) -> Array:
    """Sums of ``a`` over the index blocks [starts[d][m], starts[d][m+1]) of
    every axis d with starts (None: that axis kept)."""
    for axis, s in enumerate(starts):
        if s is not None:
            a = np.add.reduceat(a, s, axis=axis)
    return a


def agglomerate_metrics(m: Metrics, idx: tuple[IntArray, IntArray, IntArray]) -> Metrics:
    """The metrics of the coarse grid whose cells are the unions of the
    fine cells of ``m`` between the node indices ``idx``: volumes, face
    vectors and face moments summed over the children and the fine faces
    covered, centroids volume-weighted, face centroids area-weighted."""
    ii, jj, kk = idx
    cs = (ii[:-1], jj[:-1], kk[:-1])
    vol = _sum_blocks(m.vol, cs)
    xc = _sum_blocks(m.vol[..., None] * m.xc, cs) / np.where(vol == 0, 1.0, vol)[..., None]
    out = {"vol": vol, "xc": xc}
    for axis, (S, M, X, name) in enumerate(((m.Si, m.Mi, m.xi, "i"), (m.Sj, m.Mj, m.xj, "j"),
                                            (m.Sk, m.Mk, m.xk, "k"))):
        sel = [slice(None)] * 3
        sel[axis] = idx[axis]
        S, M, X = S[tuple(sel)], M[tuple(sel)], X[tuple(sel)]
        starts = tuple(None if d == axis else cs[d] for d in range(3))
        area = np.linalg.norm(S, axis=-1)[..., None]
        asum = _sum_blocks(area, starts)
        counts = _sum_blocks(np.ones_like(area), starts)
        xw = _sum_blocks(area * X, starts)
        xm = _sum_blocks(X, starts) / counts
        out["S" + name] = _sum_blocks(S, starts)
        out["M" + name] = _sum_blocks(M, starts)
        out["x" + name] = np.where(asum > 0, xw / np.where(asum > 0, asum, 1.0), xm)
    return Metrics(right_handed=m.right_handed,
                   **{k: np.ascontiguousarray(v) for k, v in out.items()})


def prolongation_table(idx: IntArray, kind: str, periodic: bool = False
                       ) -> tuple[IntArray, IntArray, Array]:
    """(lo, hi, w) of one direction for the fine cells 0..idx[-1]−1:
    ``"injection"``: lo = hi = the parent, w = 0; ``"trilinear"``: linear
    interpolation between the two coarse cells whose centres (in index
    coordinates, (idx[I] + idx[I+1])/2) bracket the fine centre i + ½,
    wrapped around a periodic direction, constant beyond the outer centres
    otherwise."""
    nf = int(idx[-1])
    nc = len(idx) - 1
    fc = np.arange(nf) + 0.5
    parent = (np.searchsorted(idx, np.arange(nf), side="right") - 1).astype(np.int64)
    if kind == "injection" or nc == 1:
        return parent, parent.copy(), np.zeros(nf)
    cc = 0.5 * (idx[:-1] + idx[1:]).astype(float)
    if periodic:
        cc_ext = np.concatenate([[cc[-1] - nf], cc, [cc[0] + nf]])
        pos = np.searchsorted(cc_ext, fc, side="right") - 1
        w = (fc - cc_ext[pos]) / (cc_ext[pos + 1] - cc_ext[pos])
        lo = (pos - 1) % nc
        hi = pos % nc
        return lo.astype(np.int64), hi.astype(np.int64), w
    pos = np.searchsorted(cc, fc, side="right") - 1
    lo = np.clip(pos, 0, nc - 1)
    hi = np.clip(pos + 1, 0, nc - 1)
    w = np.where(lo == hi, 0.0, (fc - cc[lo]) / np.where(lo == hi, 1.0, cc[hi] - cc[lo]))
    return lo.astype(np.int64), hi.astype(np.int64), w


@dataclasses.dataclass
class _Transfer:
    """The transfer between a level and the next coarser one."""

    idx: tuple[IntArray, IntArray, IntArray]  # coarse node indices into the fine nodes
    tables: dict[str, tuple[Array, ...]]  # prolongation tables per kind (9 arrays)
    q0: Array  # the restricted state I q (padded, coarse)


def coarse_settings(st):  # noqa: ANN001, ANN201 (a SolverSettings)
    """The settings of the coarse levels: the fine ones without multigrid,
    with the global convergence norms (never tested there)."""
    return dataclasses.replace(st, multigrid_levels=0, convergence="global",
                               divergence_region="global", sweep_region="all")


class Multigrid:
    """The levels and transfers of the FAS cycle of a fine
    :class:`~flapcfd.solver.flow.FlowSolver`: up to ``levels`` levels (the
    fine one included), fewer where a direction would drop below
    :data:`MIN_COARSE_CELLS` cells."""

    def __init__(self, fine: Any, levels: int) -> None:
        solver = type(fine)  # a coarse level is a solver of the fine one's class
        self.levels: list[Any] = [fine]
        #: the levels asked for (``multigrid_levels``)
        self.requested = int(levels)
        self.transfers: list[_Transfer] = []
        nodes, k_wall = fine._nodes, fine._k_wall
        metrics = fine.metrics
        cst = coarse_settings(fine.settings)
        periodic_j = bool(fine._j_periodic)
        while len(self.levels) < levels:
            idx = level_indices(nodes.shape[:3], k_wall)
            cells = [len(a) - 1 for a in idx]
            if min(cells) < MIN_COARSE_CELLS or cells == [n - 1 for n in nodes.shape[:3]]:
                break
            cnodes = np.ascontiguousarray(nodes[np.ix_(*idx)])
            cm = agglomerate_metrics(metrics, idx)
            ckw = None
            if k_wall is not None:
                ckw = tuple(int(np.searchsorted(idx[2], k)) for k in k_wall)
            c = solver(cnodes, ckw, fine.motion, fine.Re, fine.dt, cst,
                           boundaries=fine._boundaries, dirichlet=fine._dirichlet,
                           freestream=fine._qinf, metrics=cm)
            c._enable_forcing()
            tables = {}
            for kind in ("injection", "trilinear"):
                t = [prolongation_table(idx[0], kind), prolongation_table(idx[1], kind,
                                                                          periodic_j),
                     prolongation_table(idx[2], kind)]
                tables[kind] = tuple(a for tab in t for a in tab)
            self.transfers.append(_Transfer(idx, tables, np.zeros_like(c._q)))
            self.levels.append(c)
            nodes, k_wall, metrics = cnodes, ckw, cm
        #: the cells of every level
        self.cells = [int(np.prod(s.shape)) for s in self.levels]

    # ------------------------------------------------------------------ per step
    def start_step(self, t: float) -> None:
        """Frame at t, the fine settings and the restricted time levels on
        every coarse level (at the start of a physical step)."""
        cst = coarse_settings(self.levels[0].settings)
        fine = self.levels[0]
        for f, c, tr in zip(self.levels[:-1], self.levels[1:], self.transfers):
            c.settings = cst
            if c.motion is not fine.motion:  # the fine solver's motion was replaced
                c.motion = fine.motion
                c._frame_time = None
            c._set_frame(t)
            ii, jj, kk = tr.idx
            restrict_mean(f._qn, 0, f._vol, ii, jj, kk, c._vol, c._qn, 0)
            restrict_mean(f._qnm1, 0, f._vol, ii, jj, kk, c._vol, c._qnm1, 0)

    def cycle(self, level: int = 0, fresh: bool = True) -> None:
        """One FAS cycle on ``level``; ``fresh``: its work array already
        holds R* of the current iterate (and the diagonal)."""
        st = self.levels[0].settings
        s = self.levels[level]
        if level == len(self.levels) - 1:
            for n in range(st.mg_coarse):
                if n or not fresh:
                    s.residual()
                s._sweep()
            return
        for n in range(st.mg_pre):
            if n or not fresh:
                s.residual()
            s._sweep()
        if st.mg_pre or not fresh:
            s.residual(coefficients=False)  # restricted only: the post sweeps make their own
        c, tr = self.levels[level + 1], self.transfers[level]
        ii, jj, kk = tr.idx
        restrict_mean(s._q, PAD, s._vol, ii, jj, kk, c._vol, c._q, PAD)
        tr.q0[...] = c._q
        c._has_src = False
        c.residual()
        fas_forcing(c._res, s._res, ii, jj, kk, c._src)
        c._has_src = True
        for g in range(2 if st.mg_cycle == "W" else 1):
            self.cycle(level + 1, fresh=g == 0)
        prolong_correction(c._q, tr.q0, *tr.tables[st.mg_prolong], float(st.mg_damping), s._q)
        for _ in range(st.mg_post):
            s.residual()
            s._sweep()

    def work_per_cycle(self) -> tuple[float, float]:
        """Nominal cost of a cycle: (residual evaluations, sweeps) in units
        of the fine grid's (the coarse levels by their cell counts), the
        convergence test's residual of the fine level not counted (a
        LU-SGS sub-iteration is one residual and one sweep by the same
        count; on the hover grids a residual costs about 3 sweeps)."""
        st = self.levels[0].settings
        gamma = 2 if st.mg_cycle == "W" else 1
        res = sweeps = 0.0
        visits = 1.0
        last = len(self.levels) - 1
        for m, n in enumerate(self.cells):
            r = visits * n / self.cells[0]
            if m == last:
                # the first of the coarsest sweeps reuses the forcing's residual
                res += r * (st.mg_coarse - 1)
                sweeps += r * st.mg_coarse
            else:
                # pre sweeps (the first on the given residual), the residual
                # for the restriction, post sweeps; the next level's R*(I q)
                res += r * (max(st.mg_pre - 1, 0) + (1 if st.mg_pre else 0) + st.mg_post)
                sweeps += r * (st.mg_pre + st.mg_post)
                res += visits * self.cells[m + 1] / self.cells[0]
                if gamma == 2:  # the second visit starts with a fresh residual
                    res += visits * self.cells[m + 1] / self.cells[0]
            visits *= gamma
        return res, sweeps
