"""Flow-field output: XDMF + HDF5, and VTK files every viewer opens.

Flow fields go to a pair ``<prefix>.h5`` / ``<prefix>.xmf`` (and
``<prefix>_body.xmf`` for body axes): a structured curvilinear grid
(XDMF ``3DSMesh``) with cell-centred pressure and velocity, one grid per
output time in a temporal collection.  The same snapshots are written as
VTK unstructured grids ``<prefix>_vtk/<label>.vtu`` with the time series
``<prefix>.pvd`` (``<prefix>_body.pvd``), which ParaView, meshio and pyvista
read (:mod:`flapcfd.io.vtk`).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from flapcfd.io.h5 import checked
from flapcfd.io.provenance import stamp
from flapcfd.io.vtk import write_pvd, write_vtu

__all__ = ["FieldWriter", "FIELD_DOCS"]

#: Description and unit of each field, on its HDF5 dataset (``doc``, ``unit``).
FIELD_DOCS = {
    "p": ("pressure relative to the still air far away, cell centres", "rho U^2"),
    "u": ("absolute velocity (relative to the still air), wing-frame components, "
          "cell centres", "U"),
    "u_body": ("absolute velocity, body-axes components, cell centres", "U"),
    "xyz_body": ("node coordinates in body axes (the grid moves with the wing)", "mean chord c"),
}


class FieldWriter:
    """Flow fields for ParaView: ``<prefix>.h5`` with the data and
    ``<prefix>.xmf`` (wing axes) / ``<prefix>_body.xmf`` (body axes, when
    ``body`` is true) describing them.

    Each :meth:`write` stores one snapshot under a label; writing the same
    label again replaces it (a run writes its chosen phases every cycle, so
    the files end up holding the last cycle).  An existing file on the same
    grid is kept and added to (a resumed run); any other is replaced.  The XDMF files list every
    snapshot in the HDF5 file, ordered by time, as a temporal collection.

    Parameters
    ----------
    prefix : path
        Output path without suffix.
    nodes : ndarray, shape (NI, NJ, NK, 3)
        Grid nodes, wing-frame coordinates (units of c).
    body : bool
        Also write body-axes geometry and velocity (the grid moves in body
        axes, so each snapshot carries its own node coordinates).
    case_text : str
        The resolved case, stored in ``/input/case`` like every file's.
    """

    def __init__(self, prefix: str | Path, nodes: np.ndarray, body: bool = False,
                 case_text: str = "") -> None:
        self.prefix = Path(prefix)
        self.h5 = self.prefix.with_name(self.prefix.name + ".h5")
        self.xmf = self.prefix.with_name(self.prefix.name + ".xmf")
        self.xmf_body = self.prefix.with_name(self.prefix.name + "_body.xmf")
        self.pvd = self.prefix.with_name(self.prefix.name + ".pvd")
        self.pvd_body = self.prefix.with_name(self.prefix.name + "_body.pvd")
        self.vtk_dir = self.prefix.with_name(self.prefix.name + "_vtk")
        self.nodes = np.asarray(nodes, dtype=np.float64)
        self.body = body
        self.prefix.parent.mkdir(parents=True, exist_ok=True)
        if self._same_grid():
            return  # a resumed run adds to the snapshots it wrote before
        for old in (*self.vtk_dir.glob("*.vtu"), self.pvd, self.pvd_body):
            old.unlink(missing_ok=True)  # another grid's snapshots
        with h5py.File(self.h5, "w") as f:
            stamp(f, "flapcfd-fields", {"case": case_text} if case_text else None)
            checked(f).create_dataset("grid/xyz", data=self.nodes)
            f["grid/xyz"].attrs["doc"] = "node coordinates, wing frame, units of c"
            f["grid/xyz"].attrs["units"] = "mean chord c"

    def _same_grid(self) -> bool:
        try:
            with h5py.File(self.h5, "r") as f:
                return (f.attrs.get("format") == "flapcfd-fields"
                        and np.array_equal(f["grid/xyz"][()], self.nodes))
        except (OSError, KeyError):
            return False

    def write(
        self,
        label: str,
        t: float,
        fields: Mapping[str, np.ndarray],
        R_bw: np.ndarray | None = None,
        origin_b: np.ndarray | None = None,
        **attrs: Any,
    ) -> None:
        """Store one snapshot and rewrite the XDMF files.

        Parameters
        ----------
        label : str
            Snapshot name (a group under ``/snapshots``).
        t : float
            Time of the snapshot (cycles); the XDMF time value.
        fields : mapping
            ``p`` (cells) and ``u`` (cells × 3, wing components), cell-centred.
        R_bw, origin_b : ndarray, optional
            Wing → body rotation and hinge position (needed when ``body``).
        **attrs
            Stored as attributes of the snapshot group (cycle, phase, ...).
        """
        cells = tuple(n - 1 for n in self.nodes.shape[:3])
        p = np.asarray(fields["p"], dtype=np.float64)
        u = np.asarray(fields["u"], dtype=np.float64)
        if p.shape != cells or u.shape != cells + (3,):
            raise ValueError(f"fields of shape {p.shape}, {u.shape} do not fit a grid of "
                             f"{cells} cells")
        if self.body and (R_bw is None or origin_b is None):
            raise ValueError("body-axes output needs R_bw and origin_b")
        with h5py.File(self.h5, "a") as f:
            snaps = f.require_group("snapshots")
            if label in snaps:
                del snaps[label]
            g = snaps.create_group(label)
            g.attrs["t"] = float(t)
            g.attrs.update(attrs)
            data = {"p": p, "u": u}
            if self.body:
                data["xyz_body"] = self.nodes @ R_bw.T + origin_b
                data["u_body"] = u @ R_bw.T
            for name, a in data.items():
                ds = checked(g).create_dataset(name, data=a)
                ds.attrs["doc"], ds.attrs["units"] = FIELD_DOCS[name]
            index = sorted(((float(s.attrs["t"]), name) for name, s in snaps.items()))
        self._write_xdmf(self.xmf, index, "grid/xyz", "{}/u")
        self.vtk_dir.mkdir(exist_ok=True)
        write_vtu(self.vtk_dir / f"{label}.vtu", self.nodes, {"p": p, "u": u})
        write_pvd(self.pvd, [(t_, self.vtk_dir.name + f"/{name}.vtu") for t_, name in index])
        if self.body:
            self._write_xdmf(self.xmf_body, index, "{}/xyz_body", "{}/u_body")
            write_vtu(self.vtk_dir / f"{label}_body.vtu", data["xyz_body"],
                      {"p": p, "u": data["u_body"]})
            write_pvd(self.pvd_body, [(t_, self.vtk_dir.name + f"/{name}_body.vtu")
                                      for t_, name in index])

    def _write_xdmf(self, path: Path, index: list[tuple[float, str]], xyz: str, u: str) -> None:
        NI, NJ, NK = self.nodes.shape[:3]
        ndim = f"{NI} {NJ} {NK}"
        cdim = f"{NI - 1} {NJ - 1} {NK - 1}"
        h5name = self.h5.name
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        coll = ET.SubElement(domain, "Grid", Name="flow", GridType="Collection",
                             CollectionType="Temporal")

        def item(parent: ET.Element, dims: str, dataset: str) -> None:
            di = ET.SubElement(parent, "DataItem", Dimensions=dims, NumberType="Float",
                               Precision="8", Format="HDF")
            di.text = f"{h5name}:/{dataset}"

        for t, name in index:
            snap = f"snapshots/{name}"
            g = ET.SubElement(coll, "Grid", Name=name, GridType="Uniform")
            ET.SubElement(g, "Time", Value=repr(t))
            ET.SubElement(g, "Topology", TopologyType="3DSMesh", Dimensions=ndim)
            geo = ET.SubElement(g, "Geometry", GeometryType="XYZ")
            item(geo, ndim + " 3", xyz.format(snap))
            pa = ET.SubElement(g, "Attribute", Name="p", AttributeType="Scalar", Center="Cell")
            item(pa, cdim, f"{snap}/p")
            ua = ET.SubElement(g, "Attribute", Name="u", AttributeType="Vector", Center="Cell")
            item(ua, cdim + " 3", u.format(snap))
        ET.indent(root)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")
        os.replace(tmp, path)
