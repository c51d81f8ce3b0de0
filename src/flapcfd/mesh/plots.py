"""Figures of an O-H grid: planform with the surface grid, a section and a
spanwise cut (``flapcfd grid --png``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flapcfd.mesh.grid import Grid
from flapcfd.wing.geometry import Wing

__all__ = ["plot_grid"]


def plot_grid(grid: Grid, wing: Wing, path: str | Path) -> None:
    """Draw the planform with the wing's surface grid and grid slices to a PNG.

    Panels: planform (leading and trailing edge, span stations and the
    upper-surface j lines), the section near mid-span (the wing, the inner
    6 c, the leading edge), and the spanwise cut through the quarter-chord
    lines of both sides (the wing, the tip).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = grid.nodes
    ni, nj, nk = grid.shape
    m = (nj - 1) // 2
    k0, k1 = grid.k_wall
    pf = wing.planform
    y_mid = 0.5 * (pf.y_root + pf.y_tip)
    k_sec = int(np.argmin(np.abs(p[0, 0, :, 1] - y_mid)))
    fig, axes = plt.subplots(2, 3, figsize=(15, 9.5))
    lw = 0.35

    def mesh(ax: Any, a: np.ndarray, b: np.ndarray) -> None:
        ax.plot(a, b, "k-", lw=lw)
        ax.plot(a.T, b.T, "k-", lw=lw)
        ax.set_aspect("equal")

    ax = axes[0, 0]
    yy = np.linspace(pf.y_root, pf.y_tip, 600)
    top = p[0, m:, k0 : k1 + 1]
    mesh(ax, top[..., 1], top[..., 0])
    ax.plot(yy, pf.leading_edge(yy), "b-", lw=1.2, label="leading edge")
    ax.plot(yy, pf.trailing_edge(yy), "r-", lw=1.2, label="trailing edge")
    ax.axhline(0.0, color="g", lw=0.8, ls="--", label="pitch axis")
    ax.set(title="planform, upper-surface grid", xlabel="y (span) / c", ylabel="x / c")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.38), ncol=3)

    sec = p[:, :, k_sec]
    for ax, (xl, zl), title in (
        (axes[0, 1], ((-1.2, 0.6), (-0.7, 0.7)), "section"),
        (axes[0, 2], ((-6, 6), (-6, 6)), "section, inner 6 c"),
    ):
        mesh(ax, sec[..., 0], sec[..., 2])
        ax.set(xlim=xl, ylim=zl, title=f"{title} at y = {sec[0, 0, 1]:.2f} c",
               xlabel="x / c", ylabel="z / c")
    le = sec[:, m]
    ax = axes[1, 0]
    mesh(ax, sec[..., 0], sec[..., 2])
    h = wing.section.radius
    ax.set(xlim=(le[0, 0] - 4 * h, le[0, 0] + 2 * h), ylim=(-3 * h, 3 * h),
           title="leading edge", xlabel="x / c", ylabel="z / c")

    jl, ju = m // 2, nj - 1 - m // 2
    cut = np.concatenate([p[::-1, jl], p[1:, ju]], axis=0)
    for ax, (yl, zl), title in (
        (axes[1, 1], ((pf.y_root - 1.5, pf.y_tip + 1.5), (-1.5, 1.5)), "spanwise cut"),
        (axes[1, 2], ((pf.y_tip - 0.5, pf.y_tip + 0.5), (-0.25, 0.25)), "spanwise cut, tip"),
    ):
        mesh(ax, cut[..., 1], cut[..., 2])
        ax.set_aspect("auto")
        ax.axvspan(pf.y_root, pf.y_tip, color="c", alpha=0.15, lw=0)
        ax.set(xlim=yl, ylim=zl, title=f"{title} (j = {jl}, {ju}; shaded: wing)",
               xlabel="y / c", ylabel="z / c")
    fig.suptitle(f"grid level {grid.level.name!r}: {ni} x {nj} x {nk} nodes")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
