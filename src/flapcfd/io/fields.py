"""Flow-field output for ParaView (XDMF + HDF5).

Flow fields go to a pair ``<prefix>.h5`` / ``<prefix>.xmf`` (and
``<prefix>_body.xmf`` for body axes): a structured curvilinear grid
(XDMF ``3DSMesh``) with cell-centred pressure and velocity, one grid per
output time in a temporal collection.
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

__all__ = ["FieldWriter"]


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
    """

    def __init__(self, prefix: str | Path, nodes: np.ndarray, body: bool = False) -> None:
        self.prefix = Path(prefix)
        self.h5 = self.prefix.with_name(self.prefix.name + ".h5")
        self.xmf = self.prefix.with_name(self.prefix.name + ".xmf")
        self.xmf_body = self.prefix.with_name(self.prefix.name + "_body.xmf")
        self.nodes = np.asarray(nodes, dtype=np.float64)
        self.body = body
        self.prefix.parent.mkdir(parents=True, exist_ok=True)
        if self._same_grid():
            return  # a resumed run adds to the snapshots it wrote before
        with h5py.File(self.h5, "w") as f:
            stamp(f, "flapcfd-fields")
            checked(f).create_dataset("grid/xyz", data=self.nodes)
            f["grid/xyz"].attrs["doc"] = "node coordinates, wing frame, units of c"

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
            checked(g).create_dataset("p", data=p)
            checked(g).create_dataset("u", data=u)
            if self.body:
                checked(g).create_dataset("xyz_body", data=self.nodes @ R_bw.T + origin_b)
                checked(g).create_dataset("u_body", data=u @ R_bw.T)
            index = sorted(((float(s.attrs["t"]), name) for name, s in snaps.items()))
        self._write_xdmf(self.xmf, index, "grid/xyz", "{}/u")
        if self.body:
            self._write_xdmf(self.xmf_body, index, "{}/xyz_body", "{}/u_body")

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
