"""OpenFOAM polyMesh of the O-H grid (ASCII): :func:`polymesh`,
:func:`write_openfoam` and, to check what was written, :func:`read_polymesh`.

The structured grid (``docs/architecture.md``) becomes an unstructured
polyMesh with one hexahedron per cell and no duplicate points:

- j is periodic: the nodes j = NJ−1 are the nodes j = 0, and the faces
  j = 0 / j = NJ−1 are one internal face between the cells j = 0 and
  j = NJ−2;
- beyond the span ends the i = 0 nodes j and NJ−1−j coincide (the sheet,
  ``docs/grid.md``) in every node plane outside the wall's span, the two
  span-end planes included: they are merged, and the i = 0 faces there are
  internal faces between each cell j and its mirror NJ−2−j
  (:attr:`flapcfd.mesh.grid.Grid.j_mirror`), as in the flow solver's cut;
- patches: ``wing`` (type ``wall``), the i = 0 faces on the span, and
  ``farfield`` (type ``patch``), the faces i = NI−1, k = 0 and k = NK−1.

Cells are numbered i fastest, then j, then k; internal faces are in
OpenFOAM's upper-triangular order (by owner, then neighbour; owner <
neighbour), each oriented from its owner to its neighbour; boundary faces
point out of the domain.  The cells at the sheet's trailing and leading
edges beyond the span share two faces with their mirror cell (the cut face
and the periodic or the leading-edge j face): OpenFOAM allows this
(``checkMesh`` reports "neighbouring cells with multiple in between
faces").  No face of the grid's levels is degenerate; a grid with a face of
zero area is refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapcfd import __version__
from flapcfd.mesh.grid import Grid

__all__ = ["PATCH_TYPES", "PolyMesh", "face_areas", "polymesh", "read_polymesh", "write_openfoam"]

#: The patches and their OpenFOAM types, in the order of the boundary file.
PATCH_TYPES = {"wing": "wall", "farfield": "patch"}

#: Relative tolerance of the coincidence of merged nodes (of the grid's extent).
_MERGE_TOL = 1e-12


@dataclass(frozen=True)
class PolyMesh:
    """An OpenFOAM polyMesh in memory.

    Attributes
    ----------
    points : ndarray, shape (n_points, 3)
        Point coordinates (units of the grid: c̄).
    faces : ndarray of int, shape (n_faces, 4)
        The four point labels of each (quadrilateral) face, ordered so that
        the right-hand normal points from owner to neighbour (out of the
        domain on a boundary).
    owner : ndarray of int, shape (n_faces,)
    neighbour : ndarray of int, shape (n_internal_faces,)
    patches : dict of str to (int, int)
        Per patch (in file order) its start face and its number of faces.
    n_cells : int
    """

    points: np.ndarray
    faces: np.ndarray
    owner: np.ndarray
    neighbour: np.ndarray
    patches: dict[str, tuple[int, int]]
    n_cells: int

    @property
    def n_internal_faces(self) -> int:
        """Faces between two cells (listed first)."""
        return len(self.neighbour)


def _node_labels(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Point labels of every node (NI, NJ, NK), coincident nodes merged, and
    the points."""
    ni, nj, nk = grid.shape
    x = grid.nodes
    ids = np.arange(ni * nj * nk).reshape((ni, nj, nk), order="F")
    ids[:, nj - 1, :] = ids[:, 0, :]
    sheet = [k for k in range(nk) if k <= grid.k_wall[0] or k >= grid.k_wall[1]]
    scale = float(np.abs(x).max())
    for name, a, b in (
        ("the periodic nodes j = NJ-1", x[:, nj - 1], x[:, 0]),
        ("the sheet's mirror nodes", x[0][::-1][:, sheet], x[0][:, sheet]),
    ):
        gap = float(np.linalg.norm(a - b, axis=-1).max())
        if gap > _MERGE_TOL * scale:
            raise ValueError(f"{name} do not coincide (gap {gap:.3g} c): not an O-H grid "
                             "with a sheet beyond the span")
    js = np.arange(1, (nj - 1) // 2)  # j = 0 is merged with j = NJ-1 already
    for k in sheet:
        ids[0, nj - 1 - js, k] = ids[0, js, k]
    used, labels = np.unique(ids, return_inverse=True)
    points = x.reshape((-1, 3), order="F")[used]
    return labels.reshape(ids.shape), points


def _handedness(x: np.ndarray) -> int:
    """+1 when (i, j, k) is a right-handed triple in x, −1 when left-handed."""
    di = x[1:, :-1, :-1] - x[:-1, :-1, :-1]
    dj = x[:-1, 1:, :-1] - x[:-1, :-1, :-1]
    dk = x[:-1, :-1, 1:] - x[:-1, :-1, :-1]
    det = np.einsum("...i,...i", di, np.cross(dj, dk))
    signs = np.sign(det[np.abs(det) > 1e-12 * np.abs(det).max()])
    s = int(np.sign(signs.sum()))
    if not np.all(signs == s):
        raise ValueError("the grid's cells are not all of one orientation")
    return s


def polymesh(grid: Grid) -> PolyMesh:
    """The polyMesh of an O-H grid (see the module's docstring).

    Raises
    ------
    ValueError
        If the grid's periodic or sheet nodes do not coincide, its cells are
        not all of one orientation, or a face has zero area.
    """
    ni, nj, nk = grid.shape
    nid, points = _node_labels(grid)
    ci, cj, ck = ni - 1, nj - 1, nk - 1
    cell = np.arange(ci * cj * ck).reshape((ci, cj, ck), order="F")
    flip = _handedness(grid.nodes) < 0

    def quads(a, b, c, d, reverse):
        """Faces from four corner label arrays, a→b→c→d the normal to
        increasing index in a right-handed grid; ``reverse`` for the
        opposite normal."""
        q = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
        return q[:, ::-1] if reverse != flip else q

    def iface(i, js, ks, reverse):
        J, K = np.meshgrid(js, ks, indexing="ij")
        return quads(nid[i, J, K], nid[i, J + 1, K], nid[i, J + 1, K + 1], nid[i, J, K + 1],
                     reverse)

    def jface(is_, j, ks, reverse):
        I, K = np.meshgrid(is_, ks, indexing="ij")
        return quads(nid[I, j, K], nid[I, j, K + 1], nid[I + 1, j, K + 1], nid[I + 1, j, K],
                     reverse)

    def kface(is_, js, k, reverse):
        I, J = np.meshgrid(is_, js, indexing="ij")
        return quads(nid[I, J, k], nid[I + 1, J, k], nid[I + 1, J + 1, k], nid[I, J + 1, k],
                     reverse)

    internal: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    ri, rj, rk = np.arange(ci), np.arange(cj), np.arange(ck)
    for i in range(1, ci):  # i faces between cells
        internal.append((iface(i, rj, rk, False), cell[i - 1].ravel(), cell[i].ravel()))
    for j in range(1, cj):
        internal.append((jface(ri, j, rk, False), cell[:, j - 1].ravel(), cell[:, j].ravel()))
    # periodic j: face j = 0 between cell j = 0 (owner, on its +j side) and j = NJ-2
    internal.append((jface(ri, 0, rk, True), cell[:, 0].ravel(), cell[:, cj - 1].ravel()))
    for k in range(1, ck):
        internal.append((kface(ri, rj, k, False), cell[:, :, k - 1].ravel(),
                         cell[:, :, k].ravel()))
    cut = np.array([k for k in range(ck) if not grid.k_wall[0] <= k < grid.k_wall[1]], int)
    wall = np.arange(grid.k_wall[0], grid.k_wall[1])
    half = np.arange(cj // 2)  # cells j < NJ-2-j own the cut face to their mirror
    if cut.size:
        J, K = np.meshgrid(half, cut, indexing="ij")
        internal.append((iface(0, half, cut, True), cell[0, J, K].ravel(),
                         cell[0, cj - 1 - J, K].ravel()))
    faces = np.concatenate([f for f, _, _ in internal])
    owner = np.concatenate([o for _, o, _ in internal])
    neighbour = np.concatenate([n for _, _, n in internal])
    order = np.lexsort((neighbour, owner))
    faces, owner, neighbour = faces[order], owner[order], neighbour[order]

    J, K = np.meshgrid(rj, wall, indexing="ij")
    wing = (iface(0, rj, wall, True), cell[0, J, K].ravel())
    J, K = np.meshgrid(rj, rk, indexing="ij")
    far = [(iface(ci, rj, rk, False), cell[ci - 1, J, K].ravel())]
    I, J = np.meshgrid(ri, rj, indexing="ij")
    far += [(kface(ri, rj, 0, True), cell[I, J, 0].ravel()),
            (kface(ri, rj, ck, False), cell[I, J, ck - 1].ravel())]
    patches, start = {}, len(faces)
    all_faces, all_owner = [faces], [owner]
    for name, parts in (("wing", [wing]), ("farfield", far)):
        f = np.concatenate([p[0] for p in parts])
        o = np.concatenate([p[1] for p in parts])
        by_owner = np.argsort(o, kind="stable")
        all_faces.append(f[by_owner])
        all_owner.append(o[by_owner])
        patches[name] = (start, len(f))
        start += len(f)
    mesh = PolyMesh(points=points, faces=np.concatenate(all_faces),
                    owner=np.concatenate(all_owner), neighbour=neighbour, patches=patches,
                    n_cells=ci * cj * ck)
    area = np.linalg.norm(face_areas(mesh.points, mesh.faces), axis=-1)
    if area.min() <= 1e-14 * float(np.abs(points).max()) ** 2:
        raise ValueError(f"{int((area <= 0).sum())} faces of zero area: OpenFOAM refuses "
                         "degenerate faces")
    return mesh


def face_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area vectors of quadrilateral faces as OpenFOAM computes them: the
    sum of the triangles from the mean of the corners to each edge."""
    p = points[faces]  # (n, 4, 3)
    centre = p.mean(axis=1, keepdims=True)
    return 0.5 * np.cross(p - centre, np.roll(p, -1, axis=1) - centre).sum(axis=1)


def _header(cls: str, obj: str, note: str = "") -> str:
    note = f'    note        "{note}";\n' if note else ""
    return (
        "/*--------------------------------*- C++ -*----------------------------------*\\\n"
        f"  written by flapcfd {__version__} (flapcfd.io.openfoam), units of the mean chord\n"
        "\\*---------------------------------------------------------------------------*/\n"
        "FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
        f"    class       {cls};\n{note}    location    \"constant/polyMesh\";\n"
        f"    object      {obj};\n}}\n\n"
    )


def _labels(values: np.ndarray) -> str:
    return f"{len(values)}\n(\n" + "\n".join(map(str, values.tolist())) + "\n)\n"


_SYSTEM = {
    "controlDict": "application     pimpleFoam;\nstartFrom       startTime;\nstartTime       0;\n"
                   "stopAt          endTime;\nendTime         0;\ndeltaT          1;\n"
                   "writeControl    timeStep;\nwriteInterval   1;\n",
    "fvSchemes": "ddtSchemes {}\ngradSchemes {}\ndivSchemes {}\nlaplacianSchemes {}\n"
                 "interpolationSchemes {}\nsnGradSchemes {}\n",
    "fvSolution": "",
}


def write_openfoam(grid: Grid, folder: str | Path) -> PolyMesh:
    """Write an OpenFOAM case folder holding the grid's polyMesh (ASCII).

    Writes ``constant/polyMesh/points``, ``faces``, ``owner``,
    ``neighbour`` and ``boundary`` (replacing earlier ones), minimal
    dictionaries ``system/controlDict``, ``fvSchemes`` and ``fvSolution``
    (empty schemes: enough for a case folder that tools open, not for a
    solver run) where the folder has none (a solver's own are kept), and an empty
    ``<folder name>.foam`` for ParaView.  Coordinates are in units of the
    mean chord c̄ (``transformPoints`` scales them to metres).

    Returns
    -------
    PolyMesh
        What was written.
    """
    mesh = polymesh(grid)
    folder = Path(folder)
    poly = folder / "constant" / "polyMesh"
    poly.mkdir(parents=True, exist_ok=True)
    (folder / "system").mkdir(exist_ok=True)
    with open(poly / "points", "w") as fh:
        fh.write(_header("vectorField", "points"))
        fh.write(f"{len(mesh.points)}\n(\n")
        np.savetxt(fh, mesh.points, fmt="(%.17g %.17g %.17g)")
        fh.write(")\n")
    with open(poly / "faces", "w") as fh:
        fh.write(_header("faceList", "faces"))
        fh.write(f"{len(mesh.faces)}\n(\n")
        np.savetxt(fh, mesh.faces, fmt="4(%d %d %d %d)")
        fh.write(")\n")
    note = (f"nPoints:{len(mesh.points)}  nCells:{mesh.n_cells}  nFaces:{len(mesh.faces)}  "
            f"nInternalFaces:{mesh.n_internal_faces}")
    (poly / "owner").write_text(_header("labelList", "owner", note) + _labels(mesh.owner))
    (poly / "neighbour").write_text(_header("labelList", "neighbour", note)
                                    + _labels(mesh.neighbour))
    body = [f"{len(mesh.patches)}\n("]
    for name, (start, n) in mesh.patches.items():
        kind = PATCH_TYPES[name]
        group = f"\n        inGroups        1({kind});" if kind == "wall" else ""
        body.append(f"    {name}\n    {{\n        type            {kind};{group}\n"
                    f"        nFaces          {n};\n        startFace       {start};\n    }}")
    (poly / "boundary").write_text(_header("polyBoundaryMesh", "boundary")
                                   + "\n".join(body) + "\n)\n")
    for name, text in _SYSTEM.items():
        path = folder / "system" / name
        if not path.exists():
            path.write_text(_header("dictionary", name).replace('"constant/polyMesh"',
                                                                 '"system"') + text)
    (folder / f"{folder.resolve().name}.foam").touch()
    return mesh


def _body(path: Path) -> str:
    """A file's text after its FoamFile header, comments removed."""
    text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.DOTALL)
    text = re.sub(r"//[^\n]*", "", text)
    return text[text.index("}", text.index("FoamFile")) + 1:]


def _list(path: Path) -> list[str]:
    body = _body(path)
    m = re.match(r"\s*(\d+)\s*\(", body)
    if m is None:
        raise ValueError(f"{path}: not an OpenFOAM list")
    inner = body[m.end(): body.rindex(")")]
    return inner.split("\n") if inner.strip() else []


def read_polymesh(folder: str | Path) -> PolyMesh:
    """Read back a polyMesh that :func:`write_openfoam` wrote (quadrilateral
    faces, ASCII; not a general OpenFOAM reader)."""
    poly = Path(folder) / "constant" / "polyMesh"
    nums = re.compile(r"[-+0-9.eE]+")
    points = np.array([[float(v) for v in nums.findall(line)]
                       for line in _list(poly / "points") if line.strip()])
    faces = np.array([[int(v) for v in nums.findall(line)][1:]
                      for line in _list(poly / "faces") if line.strip()], dtype=np.int64)
    owner = np.array([int(v) for v in _list(poly / "owner") if v.strip()], dtype=np.int64)
    neighbour = np.array([int(v) for v in _list(poly / "neighbour") if v.strip()],
                         dtype=np.int64)
    patches = {}
    for name, block in re.findall(r"(\w+)\s*\{([^}]*)\}", _body(poly / "boundary")):
        n = int(re.search(r"nFaces\s+(\d+);", block).group(1))
        start = int(re.search(r"startFace\s+(\d+);", block).group(1))
        patches[name] = (start, n)
    return PolyMesh(points=points, faces=faces, owner=owner, neighbour=neighbour,
                    patches=patches, n_cells=int(max(owner.max(), neighbour.max())) + 1)
