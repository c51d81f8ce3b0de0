"""Third-party readers of the grid exports: VTK's PLOT3D reader (ParaView's
PLOT3D Reader) with the settings docs/grid.md states, and VTK's OpenFOAM
reader on the polyMesh that ``flapcfd grid --openfoam`` writes."""

import re

import numpy as np
import pytest
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOParallel import vtkMultiBlockPLOT3DReader

from flapcfd.io.gridfile import write_plot3d
from flapcfd.mesh.grid import build_grid


@pytest.fixture(scope="module")
def smoke(hoverfly_case):
    return build_grid(hoverfly_case, "smoke")


def _documented_plot3d_calls(repo_root) -> list[tuple[str, int]]:
    """The VTK calls of the PLOT3D settings table in docs/grid.md."""
    text = (repo_root / "docs" / "grid.md").read_text()
    table = text[text.index("| property | VTK call | why |"):]
    table = table[: table.index("\n\n")]
    calls = re.findall(r"`(Set\w+)\((\d+)\)`", table)
    return [(name, int(value)) for name, value in calls]


def _read_plot3d(path, calls):
    reader = vtkMultiBlockPLOT3DReader()
    reader.SetXYZFileName(str(path))
    for name, value in calls:
        getattr(reader, name)(value)
    reader.Update()
    blocks = reader.GetOutput()
    return blocks.GetNumberOfBlocks(), blocks.GetBlock(0)


def test_plot3d_reads_in_vtk_with_the_documented_settings(smoke, repo_root, tmp_path):
    calls = _documented_plot3d_calls(repo_root)
    assert {name for name, _ in calls} >= {
        "SetAutoDetectFormat", "SetBinaryFile", "SetByteOrder", "SetMultiGrid",
        "SetHasByteCount", "SetIBlanking", "SetTwoDimensionalGeometry", "SetDoublePrecision"}
    path = tmp_path / "grid.p3d"
    write_plot3d(smoke, path)
    n_blocks, block = _read_plot3d(path, calls)
    ni, nj, nk = smoke.shape
    assert n_blocks == 1 and block.GetNumberOfPoints() == ni * nj * nk == 6825
    dims = [0, 0, 0]
    block.GetDimensions(dims)
    assert dims == [ni, nj, nk]
    points = vtk_to_numpy(block.GetPoints().GetData())
    assert points.dtype == np.float64
    expected = smoke.nodes.transpose(2, 1, 0, 3).reshape(-1, 3)  # i fastest
    np.testing.assert_array_equal(points, expected)
    # a few by hand: the trailing edge at the root's far plane, the outer
    # leading-edge node at mid-span
    np.testing.assert_array_equal(points[0], smoke.nodes[0, 0, 0])
    m, k = (nj - 1) // 2, nk // 2
    np.testing.assert_array_equal(points[ni - 1 + ni * (m + nj * k)], smoke.nodes[-1, m, k])


def test_the_documented_settings_matter(smoke, repo_root, tmp_path):
    """Multi Grid off misreads the file, Double Precision off rounds it: the
    table's values are the ones that read it exactly."""
    calls = dict(_documented_plot3d_calls(repo_root))
    path = tmp_path / "grid.p3d"
    write_plot3d(smoke, path)
    _, block = _read_plot3d(path, {**calls, "SetMultiGrid": 0}.items())
    assert block is None or block.GetNumberOfPoints() != smoke.nodes[..., 0].size
    _, block = _read_plot3d(path, {**calls, "SetDoublePrecision": 0}.items())
    points = vtk_to_numpy(block.GetPoints().GetData())
    error = np.abs(points - smoke.nodes.transpose(2, 1, 0, 3).reshape(-1, 3)).max()
    assert points.dtype == np.float32 and 1e-8 < error < 1e-5


def test_openfoam_case_reads_in_vtk(smoke, tmp_path):
    """vtkOpenFOAMReader (ParaView's OpenFOAM reader) on the written case:
    one hexahedron per cell, the merged points, the patches and their faces."""
    from vtkmodules.vtkIOGeometry import vtkOpenFOAMReader

    from flapcfd.io.openfoam import write_openfoam

    folder = tmp_path / "hover"
    write_openfoam(smoke, folder)
    reader = vtkOpenFOAMReader()
    reader.SetFileName(str(folder / "hover.foam"))
    reader.UpdateInformation()
    arrays = [reader.GetPatchArrayName(i) for i in range(reader.GetNumberOfPatchArrays())]
    assert arrays == ["internalMesh", "group/wall", "patch/wing", "patch/farfield"]
    reader.EnableAllPatchArrays()
    reader.Update()
    out = reader.GetOutput()
    blocks = {out.GetMetaData(i).Get(out.NAME()): out.GetBlock(i)
              for i in range(out.GetNumberOfBlocks())}
    assert set(blocks) == {"internalMesh", "boundary"}
    mesh, boundary = blocks["internalMesh"], blocks["boundary"]
    ni, nj, nk = smoke.shape
    assert mesh.GetNumberOfCells() == smoke.cells == 5760
    assert set(vtk_to_numpy(mesh.GetCellTypes()).tolist()) == {12}  # VTK_HEXAHEDRON
    # the periodic nodes j = NJ-1 and the sheet's mirror nodes are merged:
    # 13 x 21 and 11 per plane on the 12 node planes beyond and at the span ends
    assert mesh.GetNumberOfPoints() == ni * nj * nk - ni * nk - 11 * 12 == 6420
    patches = {boundary.GetMetaData(i).Get(boundary.NAME()):
               boundary.GetBlock(i).GetNumberOfCells() for i in range(boundary.GetNumberOfBlocks())}
    k0, k1 = smoke.k_wall
    assert patches == {"wing": (nj - 1) * (k1 - k0),
                       "farfield": (nj - 1) * (nk - 1) + 2 * (ni - 1) * (nj - 1)}
    assert patches == {"wing": 240, "farfield": 1056}
    bounds = mesh.GetBounds()  # the reader keeps float32 points
    np.testing.assert_allclose(bounds, [smoke.nodes[..., c].min() if h == 0 else
                                        smoke.nodes[..., c].max()
                                        for c in range(3) for h in (0, 1)], rtol=1e-7)
