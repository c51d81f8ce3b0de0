"""A run's flow carried to another grid level or time step: the start of a
run from a neighbour's periodic flow (docs/solver.md, "Starting from
another level's flow").

A run file's checkpoint holds both time levels of BDF2 on its own grid.
:func:`initial_state` gives the state a solver on another grid (any level
of the O-H family, any planform) or with another time step starts from:

* **space** — both time levels are interpolated from the source's cell
  centroids to the target's (:mod:`flapcfd.kernels.interpolation`: a
  stencil walk from the nearest centroid, trilinear interpolation; exact
  for linear fields, second order for smooth ones, the value on the hull
  between the wall and the first centroids);
* **time** — the previous level is moved to the target's step by the
  linear extrapolation q(t − Δt') = qⁿ + (Δt'/Δt)(qⁿ⁻¹ − qⁿ).

Same grid and same step: the checkpoint's state, unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flapcfd.kernels import interpolation as ki

#: Stencil-walk steps per point before it falls back to its nearest centroid.
MAX_WALK = 64


@dataclass(frozen=True)
class Transfer:
    """What :func:`interpolate_cells` did: the points inside the source's
    centroid hull, clamped to its faces (wall layer, outer layer, span ends)
    and not located (given the nearest centroid's value)."""

    inside: int
    clamped: int
    not_found: int

    def describe(self) -> str:
        """The counts in a sentence, for the run's log."""
        n = self.inside + self.clamped + self.not_found
        return (f"{n} cells interpolated: {self.inside} inside the source's centroids, "
                f"{self.clamped} on its hull, {self.not_found} from the nearest centroid")


def locate_points(xs: np.ndarray, xt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The dual cells (n, 3), local coordinates (n, 3) and statuses (n,)
    (:data:`~flapcfd.kernels.interpolation.INSIDE`, ``CLAMPED``,
    ``NOT_FOUND``) of the points ``xt`` (..., 3) among the centroids ``xs``
    (I, J, K, 3), j periodic (:func:`flapcfd.kernels.interpolation.locate`,
    each walk starting from the point's nearest centroid)."""
    from scipy.spatial import cKDTree

    I, J, K = xs.shape[:3]
    if min(I, K) < 2 or J < 2:
        raise ValueError(f"source grid of {I}x{J}x{K} cells: too small to interpolate from")
    pts = np.ascontiguousarray(xt.reshape(-1, 3), dtype=np.float64)
    src = np.ascontiguousarray(xs, dtype=np.float64)
    nearest = cKDTree(src.reshape(-1, 3)).query(pts)[1]
    start = np.stack(np.unravel_index(nearest, (I, J, K)), axis=1).astype(np.int64)
    cell = np.empty_like(start)
    frac = np.empty((len(pts), 3))
    status = np.empty(len(pts), dtype=np.int8)
    ki.locate(src, pts, start, cell, frac, status, MAX_WALK)
    return cell, frac, status


def interpolate_cells(xs: np.ndarray, fields: list[np.ndarray], xt: np.ndarray
                      ) -> tuple[list[np.ndarray], Transfer]:
    """Cell fields on the centroids ``xs`` (I, J, K, 3) (j periodic)
    interpolated to the points ``xt`` (..., 3).

    Each field is (I, J, K, m); the result (..., m) for each, and the
    :class:`Transfer` counts.
    """
    cell, frac, status = locate_points(xs, xt)
    out = []
    for f in fields:
        v = np.ascontiguousarray(f, dtype=np.float64)
        res = np.empty((len(cell), v.shape[3]))
        ki.interpolate(v, cell, frac, res)
        out.append(res.reshape(*xt.shape[:-1], v.shape[3]))
    counts = np.bincount(status, minlength=3)
    return out, Transfer(int(counts[ki.INSIDE]), int(counts[ki.CLAMPED]),
                         int(counts[ki.NOT_FOUND]))


def source_centroids(case_text: str, level: str, grid_shape: tuple[int, ...],
                     label: str) -> np.ndarray:
    """The cell centroids of the grid a run file was computed on, rebuilt
    from its stored case and level; ``ValueError`` (naming ``label``) when
    the level's definition no longer gives the stored grid."""
    from flapcfd.case import case_from_text
    from flapcfd.mesh.grid import build_grid
    from flapcfd.mesh.metrics import compute_metrics

    grid = build_grid(case_from_text(case_text, f"{label} (stored case)"), level)
    if tuple(grid.shape) != tuple(grid_shape):
        raise ValueError(f"{label}: level {level!r} now gives a grid of {grid.shape} nodes, "
                         f"the run was computed on {tuple(grid_shape)}")
    return compute_metrics(grid.nodes).xc


def initial_state(rec: Any, label: str, xt: np.ndarray, dt: float, same_grid: bool
                  ) -> tuple[dict[str, Any], str | None]:
    """The solver state a run with cell centroids ``xt`` and time step
    ``dt`` starts from, from the run record ``rec``'s checkpoint (the end of
    a cycle), and a sentence saying how it was carried over (``None``: the
    checkpoint's state as it is).

    ``same_grid``: the target grid is the source's (same level and grid
    keys); its state is then used as it is where the step is the same too.
    """
    state = rec.state
    ratio = dt / rec.dt
    if same_grid and math.isclose(ratio, 1.0, rel_tol=1e-12):
        return dict(state), None
    q, qp = np.asarray(state["q"]), np.asarray(state["q_prev"])
    if same_grid and tuple(xt.shape[:3]) != q.shape[:3]:
        raise ValueError(f"{label}: its state has {q.shape[:3]} cells, the grid {xt.shape[:3]}")
    what = []
    if not same_grid:
        xs = source_centroids(rec.case_text, rec.level, rec.grid_shape, label)
        (q, qp), info = interpolate_cells(xs, [q, qp], xt)
        what.append(f"interpolated from its {rec.level} grid ({info.describe()})")
    if not math.isclose(ratio, 1.0, rel_tol=1e-12):
        qp = q + ratio * (qp - q)
        what.append(f"the previous time level moved from its step {rec.dt:.6g} to {dt:.6g}")
    new = dict(state)
    new["q"], new["q_prev"] = np.ascontiguousarray(q), np.ascontiguousarray(qp)
    return new, "; ".join(what)
