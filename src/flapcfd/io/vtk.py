"""VTK XML unstructured-grid files (``.vtu``) with a ``.pvd`` time series:
the flow fields in a form that ParaView, VisIt, meshio and pyvista all read
(the XDMF files of :mod:`flapcfd.io.fields` need ParaView's Xdmf3 reader and
an absolute or ``./`` path, and meshio cannot read them).

The structured O-H grid is written as hexahedra: points in VTK's structured
order (i fastest, then j, then k), cell (i, j, k) with its eight corners in
VTK's hexahedron order, cell data flattened the same way.  Arrays are
inline base64 binary (little-endian, a UInt64 byte count before each), so a
file is self-contained.
"""

from __future__ import annotations

import base64
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["write_vtu", "write_pvd", "VTK_HEXAHEDRON"]

#: VTK's cell-type code of a hexahedron.
VTK_HEXAHEDRON = 12


def _encoded(a: np.ndarray) -> str:
    raw = np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
    return base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")


def _array(parent: ET.Element, name: str, a: np.ndarray, components: int = 1) -> None:
    kinds = {np.dtype(np.float64): "Float64", np.dtype(np.int64): "Int64",
             np.dtype(np.uint8): "UInt8"}
    el = ET.SubElement(parent, "DataArray", type=kinds[a.dtype], Name=name,
                       NumberOfComponents=str(components), format="binary")
    el.text = _encoded(a)


def _hexahedra(ni: int, nj: int, nk: int) -> np.ndarray:
    """Corner point indices (cells, 8) of the structured grid's cells, i fastest."""
    i, j, k = np.meshgrid(np.arange(ni - 1), np.arange(nj - 1), np.arange(nk - 1), indexing="ij")
    i, j, k = (x.ravel(order="F") for x in (i, j, k))

    def p(di: int, dj: int, dk: int) -> np.ndarray:
        return (i + di) + ni * ((j + dj) + nj * (k + dk))

    return np.stack([p(0, 0, 0), p(1, 0, 0), p(1, 1, 0), p(0, 1, 0),
                     p(0, 0, 1), p(1, 0, 1), p(1, 1, 1), p(0, 1, 1)], axis=1)


def write_vtu(path: str | Path, nodes: np.ndarray, cell_data: Mapping[str, np.ndarray]) -> Path:
    """Write one snapshot.

    Parameters
    ----------
    path
        The ``.vtu`` file (written atomically).
    nodes : ndarray, shape (NI, NJ, NK, 3)
        Node coordinates.
    cell_data
        Arrays of shape (NI−1, NJ−1, NK−1) (scalars) or (…, 3) (vectors).
    """
    path = Path(path)
    ni, nj, nk = nodes.shape[:3]
    cells = (ni - 1) * (nj - 1) * (nk - 1)
    root = ET.Element("VTKFile", type="UnstructuredGrid", version="1.0",
                      byte_order="LittleEndian", header_type="UInt64")
    piece = ET.SubElement(ET.SubElement(root, "UnstructuredGrid"), "Piece",
                          NumberOfPoints=str(ni * nj * nk), NumberOfCells=str(cells))
    pts = ET.SubElement(piece, "Points")
    _array(pts, "Points", np.asarray(nodes, dtype=np.float64).reshape(-1, 3, order="F"), 3)
    cl = ET.SubElement(piece, "Cells")
    _array(cl, "connectivity", _hexahedra(ni, nj, nk).ravel().astype(np.int64))
    _array(cl, "offsets", (8 * np.arange(1, cells + 1)).astype(np.int64))
    _array(cl, "types", np.full(cells, VTK_HEXAHEDRON, dtype=np.uint8))
    cd = ET.SubElement(piece, "CellData")
    for name, a in cell_data.items():
        a = np.asarray(a, dtype=np.float64)
        comps = a.shape[3] if a.ndim == 4 else 1
        if a.shape[:3] != (ni - 1, nj - 1, nk - 1):
            raise ValueError(f"{name}: shape {a.shape} does not fit {cells} cells")
        flat = a.reshape(-1, comps, order="F") if comps > 1 else a.ravel(order="F")
        _array(cd, name, flat, comps)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    os.replace(tmp, path)
    return path


def write_pvd(path: str | Path, entries: Sequence[tuple[float, str | Path]]) -> Path:
    """A ParaView time series: ``entries`` of (time, file), the files named
    relative to the ``.pvd`` file's folder."""
    path = Path(path)
    root = ET.Element("VTKFile", type="Collection", version="1.0", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, f in sorted(entries, key=lambda e: e[0]):
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0",
                      file=str(Path(f).relative_to(path.parent) if Path(f).is_absolute()
                               else f))
    ET.indent(root)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    os.replace(tmp, path)
    return path
