"""The OpenFOAM polyMesh of the O-H grid (flapcfd.io.openfoam, docs/grid.md
"Files"): read back from the files, every cell closed and of positive
volume (the solver's volumes), OpenFOAM's face order, the periodic and cut
faces internal, the patches, refusals and ``flapcfd grid --openfoam``."""

import numpy as np
import pytest

from flapcfd.cli import main
from flapcfd.io.openfoam import face_areas, polymesh, read_polymesh, write_openfoam
from flapcfd.mesh.grid import Grid, build_grid
from flapcfd.mesh.metrics import compute_metrics


@pytest.fixture(scope="module")
def smoke(hoverfly_case):
    return build_grid(hoverfly_case, "smoke")


@pytest.fixture(scope="module")
def written(smoke, tmp_path_factory):
    folder = tmp_path_factory.mktemp("foam") / "case"
    mem = write_openfoam(smoke, folder)
    return folder, mem, read_polymesh(folder)


def _cell_sums(mesh):
    """Per cell: the sum of its outward face area vectors, the sum of their
    magnitudes and the volume (divergence theorem, x·S/3 at face centres)."""
    S = face_areas(mesh.points, mesh.faces)
    n = mesh.n_internal_faces
    centre = mesh.points[mesh.faces].mean(axis=1)
    total, size, vol = np.zeros((mesh.n_cells, 3)), np.zeros(mesh.n_cells), np.zeros(mesh.n_cells)
    np.add.at(total, mesh.owner, S)
    np.add.at(total, mesh.neighbour, -S[:n])
    mag = np.linalg.norm(S, axis=1)
    np.add.at(size, mesh.owner, mag)
    np.add.at(size, mesh.neighbour, mag[:n])
    xs = (centre * S).sum(axis=1) / 3.0
    np.add.at(vol, mesh.owner, xs)
    np.add.at(vol, mesh.neighbour, -xs[:n])
    return total, size, vol


def test_files_read_back_exactly(written):
    folder, mem, back = written
    np.testing.assert_array_equal(back.points, mem.points)
    np.testing.assert_array_equal(back.faces, mem.faces)
    np.testing.assert_array_equal(back.owner, mem.owner)
    np.testing.assert_array_equal(back.neighbour, mem.neighbour)
    assert back.patches == mem.patches and back.n_cells == mem.n_cells
    for name in ("controlDict", "fvSchemes", "fvSolution"):
        assert "FoamFile" in (folder / "system" / name).read_text()
    assert (folder / "case.foam").is_file()
    boundary = (folder / "constant" / "polyMesh" / "boundary").read_text()
    assert "type            wall;" in boundary and "type            patch;" in boundary


def test_every_cell_is_closed_with_the_solvers_volume(written, smoke):
    _, _, mesh = written
    total, size, vol = _cell_sums(mesh)
    assert (np.linalg.norm(total, axis=1) / size).max() < 1e-14
    assert vol.min() > 0
    solver = compute_metrics(smoke.nodes).vol.ravel(order="F")  # cells i fastest
    np.testing.assert_allclose(vol, solver, rtol=1e-9, atol=1e-13)


def test_face_order_and_topology(written, smoke):
    _, _, mesh = written
    n, cells = mesh.n_internal_faces, mesh.n_cells
    own = mesh.owner[:n]
    assert (own < mesh.neighbour).all()
    key = own.astype(np.int64) * cells + mesh.neighbour
    assert (np.diff(key) >= 0).all()  # upper-triangular: by owner, then neighbour
    # every face has four distinct points, every point is used
    assert all(len(set(f)) == 4 for f in mesh.faces.tolist())
    assert np.array_equal(np.unique(mesh.faces), np.arange(len(mesh.points)))
    # each cell has six faces
    count = np.bincount(mesh.owner, minlength=cells) + np.bincount(mesh.neighbour,
                                                                   minlength=cells)
    assert (count == 6).all()
    # no face repeats (the coincident periodic and cut faces are merged)
    assert len({tuple(sorted(f)) for f in mesh.faces.tolist()}) == len(mesh.faces)
    # the cut beyond the span: cell (0, j, k) meets its mirror NJ-2-j; at the
    # trailing and leading edges across two faces (10 cut planes x 2 edges)
    ni, nj, _ = smoke.shape
    ci, cj = ni - 1, nj - 1
    k = 0
    for j in range(cj):
        c, mirror = j * ci + k * ci * cj, smoke.j_mirror[j] * ci + k * ci * cj
        lo, hi = min(c, mirror), max(c, mirror)
        shared = int(((own == lo) & (mesh.neighbour == hi)).sum())
        assert shared == (2 if j in (0, cj - 1, cj // 2 - 1, cj // 2) else 1), j
    assert len(key) - len(np.unique(key)) == 20
    # the wall: the i = 0 faces on the span
    start, count = mesh.patches["wing"]
    owners = mesh.owner[start:start + count]
    k0, k1 = smoke.k_wall
    assert count == cj * (k1 - k0) and (owners % ci == 0).all()
    assert set(owners // (ci * cj)) == set(range(k0, k1))


def test_boundary_is_closed_and_wing_normals_point_into_the_wing(written, smoke):
    _, _, mesh = written
    S = face_areas(mesh.points, mesh.faces)
    n = mesh.n_internal_faces
    assert np.abs(S[n:].sum(axis=0)).max() < 1e-12 * np.abs(S[n:]).sum()
    start, count = mesh.patches["wing"]
    wing = S[start:start + count]
    centre = mesh.points[mesh.faces[start:start + count]].mean(axis=1)
    # out of the fluid is into the wing: towards the chord line z = 0
    assert (wing[:, 2] * centre[:, 2] <= 1e-15).all() and (wing[:, 2] * centre[:, 2]).min() < 0


def test_left_handed_and_right_handed_grids_give_the_same_closed_mesh(smoke):
    flipped = Grid(np.ascontiguousarray(smoke.nodes * np.array([1.0, -1.0, 1.0])), smoke.level,
                   smoke.k_wall)
    mesh = polymesh(flipped)
    _, _, vol = _cell_sums(mesh)
    assert vol.min() > 0


def test_grids_that_do_not_coincide_are_refused(smoke):
    nodes = smoke.nodes.copy()
    nodes[0, 3, 0, 2] += 1e-6  # a sheet node off its mirror
    with pytest.raises(ValueError, match="sheet's mirror nodes do not coincide"):
        polymesh(Grid(nodes, smoke.level, smoke.k_wall))
    nodes = smoke.nodes.copy()
    nodes[4, -1, 7, 0] += 1e-6
    with pytest.raises(ValueError, match="periodic nodes"):
        polymesh(Grid(nodes, smoke.level, smoke.k_wall))


def test_existing_solver_files_are_kept(smoke, tmp_path):
    (tmp_path / "system").mkdir()
    (tmp_path / "system" / "controlDict").write_text("mine")
    write_openfoam(smoke, tmp_path)
    assert (tmp_path / "system" / "controlDict").read_text() == "mine"
    assert (tmp_path / "system" / "fvSchemes").is_file()


def test_cli_grid_openfoam(repo_root, tmp_path, capsys):
    """``--openfoam DIR`` writes the case and says what it holds; a DIR that
    is a file is refused before anything is built."""
    case = str(repo_root / "cases" / "hoverfly.toml")
    out = tmp_path / "foam"
    assert main(["grid", case, "--level", "smoke", "--openfoam", str(out)]) == 0
    text = capsys.readouterr().out
    assert ("5760 cells, 6420 points, 16632 internal faces, patches wing 240, farfield 1056"
            in text)
    assert (out / "constant" / "polyMesh" / "faces").is_file()
    (tmp_path / "file").write_text("x")
    assert main(["grid", case, "--level", "smoke", "--openfoam", str(tmp_path / "file")]) == 2
    captured = capsys.readouterr()
    assert f"--openfoam {tmp_path / 'file'}: exists and is not a folder" in captured.err
    assert "planform" not in captured.out
