"""Grid files: HDF5 with provenance (:func:`write_grid`, :func:`read_grid`)
and PLOT3D for other tools (:func:`write_plot3d`)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np

from flapcfd.case import Case
from flapcfd.io.h5 import checked, open_h5
from flapcfd.io.provenance import stamp
from flapcfd.mesh.grid import Grid, Level

__all__ = ["GRID_FORMAT", "write_grid", "read_grid", "write_plot3d"]


GRID_FORMAT = "flapcfd-grid"


def write_grid(grid: Grid, path: str | Path, case: Case) -> None:
    """Write a grid to HDF5 with provenance.

    Layout: root attributes from :func:`flapcfd.io.provenance.stamp` (format
    ``flapcfd-grid``, the case text in ``/input/case``) plus ``level`` and
    ``k_wall``; dataset ``/nodes`` (NI, NJ, NK, 3); group ``/level`` whose
    attributes are the level's parameters; group ``/planform`` with the
    planform's moments (``S``, ``cbar``, ``r1_hat``, ``r2_hat``, units of c̄).
    """
    from flapcfd.wing.geometry import Planform

    with h5py.File(path, "w") as f:
        stamp(f, GRID_FORMAT, {"case": case.resolved_text()})
        f.attrs["level"] = grid.level.name
        f.attrs["k_wall"] = np.asarray(grid.k_wall, dtype=np.int64)
        ds = checked(f).create_dataset("nodes", data=grid.nodes)
        ds.attrs["units"] = "mean chord"
        ds.attrs["axes"] = "i (normal), j (around), k (span), xyz (wing frame)"
        g = f.create_group("level")
        for key, val in asdict(grid.level).items():
            g.attrs[key] = val
        pg = f.create_group("planform")
        for key, val in Planform.from_case(case).moments.items():
            pg.attrs[key] = val


def read_grid(path: str | Path) -> Grid:
    """Read a grid written by :func:`write_grid`.

    Raises
    ------
    ConfigError
        If the file is missing, not HDF5 or not a flapcfd grid.
    """
    with open_h5(path, GRID_FORMAT) as f:
        nodes = np.ascontiguousarray(f["nodes"][...], dtype=np.float64)
        attrs = {k: v.item() if hasattr(v, "item") else v for k, v in f["level"].attrs.items()}
        k_wall = tuple(int(v) for v in f.attrs["k_wall"])
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in attrs.items()}
    return Grid(nodes, Level(**attrs), k_wall)  # type: ignore[arg-type]


def write_plot3d(grid: Grid, path: str | Path) -> None:
    """Write a PLOT3D whole-format ASCII grid (single block).

    Lines: the block count ``1``, ``NI NJ NK``, then all x, all y, all z
    (units of c̄), i running fastest (Fortran order), four values a line.
    No blanking: OpenFOAM reads it with ``plot3dToFoam -noBlank``.
    """
    ni, nj, nk = grid.shape
    with open(path, "w") as f:
        f.write(f"1\n{ni} {nj} {nk}\n")
        for c in range(3):
            vals = grid.nodes[..., c].ravel(order="F")
            full = len(vals) // 4 * 4
            np.savetxt(f, vals[:full].reshape(-1, 4), fmt="%.16e")
            if full < len(vals):
                np.savetxt(f, vals[full:][None, :], fmt="%.16e")
