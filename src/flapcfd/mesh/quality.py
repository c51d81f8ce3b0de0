"""Quality of an O-H grid: cell volumes, corner skewness, aspect ratio,
wall spacing and orthogonality, growth ratios, and a text report
(``docs/grid.md`` explains each number and how to read it)."""

from __future__ import annotations

from typing import Any

import numpy as np

from flapcfd.mesh.grid import Grid

__all__ = ["quality", "format_quality"]


def _corner_skewness(p: np.ndarray) -> np.ndarray:
    """Equiangle skewness of every cell: max |θ − 90°| / 90° over the 24 edge angles."""
    e = (p[1:] - p[:-1], p[:, 1:] - p[:, :-1], p[:, :, 1:] - p[:, :, :-1])
    cells = tuple(n - 1 for n in p.shape[:3])
    worst = np.zeros(cells)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                ei = e[0][:, b : b + cells[1], c : c + cells[2]] * (1 - 2 * a)
                ej = e[1][a : a + cells[0], :, c : c + cells[2]] * (1 - 2 * b)
                ek = e[2][a : a + cells[0], b : b + cells[1], :] * (1 - 2 * c)
                for u, v in ((ei, ej), (ej, ek), (ei, ek)):
                    cos = np.einsum("...l,...l", u, v) / (
                        np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1)
                    )
                    theta = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
                    np.maximum(worst, np.abs(theta - 90.0) / 90.0, out=worst)
    return worst


def _aspect_ratio(p: np.ndarray) -> np.ndarray:
    """Per cell: longest over shortest of the mean edge lengths in i, j and k."""

    def mean_len(e: np.ndarray, ax: int) -> np.ndarray:
        n = np.linalg.norm(e, axis=-1)
        axes = [a for a in range(3) if a != ax]
        for a in axes:
            n = 0.5 * (np.take(n, range(n.shape[a] - 1), axis=a)
                       + np.take(n, range(1, n.shape[a]), axis=a))
        return n

    li = mean_len(p[1:] - p[:-1], 0)
    lj = mean_len(p[:, 1:] - p[:, :-1], 1)
    lk = mean_len(p[:, :, 1:] - p[:, :, :-1], 2)
    stack = np.stack([li, lj, lk])
    return stack.max(axis=0) / stack.min(axis=0)


def quality(grid: Grid, metrics: Any) -> dict[str, Any]:
    """Quality figures of a grid.

    "Mid-span" below means the cells of the middle half of the wing's span,
    away from the root and tip, where the planform's edges are steep and
    the section closes to the sheet.

    Parameters
    ----------
    grid : Grid
    metrics : flapcfd.mesh.metrics.Metrics
        Its metrics (``compute_metrics(grid.nodes)``); volumes and wall face
        vectors come from there.

    Returns
    -------
    dict
        ``level``, ``nodes`` (NI, NJ, NK), ``cells``, ``wall_cells`` (k
        range), ``min_volume``, ``negative_volumes`` (cells with volume
        <= 0); ``max_skewness`` (equiangle skewness, max |θ − 90°|/90° over
        the edge angles of a cell: 0 ideal, 1 degenerate) with
        ``max_skewness_cell`` (i, j, k), ``skewness_p99`` (99th percentile)
        and ``max_skewness_midspan``; ``max_aspect_ratio``;
        ``wall_spacing_min`` / ``_max`` (first node off the wall);
        ``outer_distance_min`` (nearest outer-boundary node to the wing
        surface); ``normal_growth`` (largest ratio of successive normal
        spacings, mid-span); ``wall_orthogonality_plane_deg`` (largest
        angle, within the span planes, between a wall face's normal and the
        grid line leaving it; without the first and last wall cells, where
        the section closes to the sheet) and ``wall_orthogonality_max_deg``
        (the same in 3-D, all wall faces: this includes the slope of the
        planform's edges, large near root and tip, since the i lines lie in
        the span planes).
    """
    from scipy.spatial import cKDTree

    p = grid.nodes
    ni, nj, nk = grid.shape
    k0, k1 = grid.k_wall
    quarter = (k1 - k0) // 4
    mid = slice(k0 + quarter, k1 - quarter)
    vol = metrics.vol
    skew = _corner_skewness(p)
    worst = np.unravel_index(int(np.argmax(skew)), skew.shape)
    first = np.linalg.norm(p[1, :, k0 + 1 : k1] - p[0, :, k0 + 1 : k1], axis=-1)
    surface = p[0, :, k0 : k1 + 1].reshape(-1, 3)
    outer = np.concatenate(
        [p[-1].reshape(-1, 3), p[:, :, 0].reshape(-1, 3), p[:, :, -1].reshape(-1, 3)]
    )
    outer_min, _ = cKDTree(surface).query(outer)
    normal = metrics.Si[0, :, k0:k1]
    e = p[1] - p[0]
    leave = 0.25 * (e[:-1, :-1] + e[1:, :-1] + e[:-1, 1:] + e[1:, 1:])[:, k0:k1]
    cos = np.einsum("...l,...l", normal, leave) / (
        np.linalg.norm(normal, axis=-1) * np.linalg.norm(leave, axis=-1)
    )
    ortho = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    normal, leave = normal[:, 1:-1].copy(), leave[:, 1:-1].copy()
    normal[..., 1] = leave[..., 1] = 0.0
    cos = np.einsum("...l,...l", normal, leave) / (
        np.linalg.norm(normal, axis=-1) * np.linalg.norm(leave, axis=-1)
    )
    ortho_plane = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    spacing = np.linalg.norm(np.diff(p[:, :, (k0 + k1) // 2], axis=0), axis=-1)
    return {
        "level": grid.level.name,
        "nodes": (ni, nj, nk),
        "cells": grid.cells,
        "wall_cells": (k0, k1),
        "min_volume": float(vol.min()),
        "negative_volumes": int(np.count_nonzero(vol <= 0)),
        "max_skewness": float(skew.max()),
        "max_skewness_cell": tuple(int(v) for v in worst),
        "skewness_p99": float(np.percentile(skew, 99)),
        "max_skewness_midspan": float(skew[:, :, mid].max()),
        "max_aspect_ratio": float(_aspect_ratio(p).max()),
        "wall_spacing_min": float(first.min()),
        "wall_spacing_max": float(first.max()),
        "outer_distance_min": float(outer_min.min()),
        "normal_growth": float((spacing[1:] / spacing[:-1]).max()),
        "wall_orthogonality_max_deg": float(ortho.max()),
        "wall_orthogonality_plane_deg": float(ortho_plane.max()),
    }


def format_quality(q: dict[str, Any]) -> str:
    """The quality report of :func:`quality` as text."""
    ni, nj, nk = q["nodes"]
    k0, k1 = q["wall_cells"]
    return "\n".join([
        f"grid level {q['level']!r}: {ni} x {nj} x {nk} nodes (normal x around x span), "
        f"{q['cells']:,} cells",
        f"  wall:               span cells {k0} <= k < {k1} ({k1 - k0} of {nk - 1})",
        f"  wall spacing:       {q['wall_spacing_min']:.5f} .. {q['wall_spacing_max']:.5f} c",
        f"  outer distance:     {q['outer_distance_min']:.3f} c (nearest outer node to the wing)",
        f"  normal growth:      {q['normal_growth']:.3f} (largest ratio of successive spacings)",
        f"  min volume:         {q['min_volume']:.4e} c^3, "
        f"{q['negative_volumes']} cells with volume <= 0",
        f"  skewness:           max {q['max_skewness']:.3f} at cell {q['max_skewness_cell']}, "
        f"99 % of cells <= {q['skewness_p99']:.3f}, mid-span max {q['max_skewness_midspan']:.3f}",
        "                      (0: orthogonal corners, 1: a degenerate cell; the maximum 1 is"
        " expected at",
        "                      the collapsed cut cells beyond the span ends, where the section"
        " is a sheet;",
        "                      what matters is the 99 % value and mid-span, docs/grid.md)",
        f"  max aspect ratio:   {q['max_aspect_ratio']:.0f}",
        f"  wall orthogonality: {q['wall_orthogonality_plane_deg']:.2f} deg in the span planes, "
        f"{q['wall_orthogonality_max_deg']:.2f} deg in 3-D (planform edge slope)",
    ])
