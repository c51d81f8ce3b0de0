"""O-H grid (docs/method.md §6): levels, topology, sheet and wall, closure, volumes,
orthogonality, files and the ``flapcfd grid`` command."""

import h5py
import numpy as np
import pytest

from flapcfd.case import case_from_text
from flapcfd.cli import main
from flapcfd.config import ConfigError
from flapcfd.wing.geometry import Wing
from flapcfd.io.gridfile import read_grid, write_grid, write_plot3d
from flapcfd.mesh.grid import build_grid, geometric_stretching, get_level, load_levels
from flapcfd.mesh.quality import quality
from flapcfd.mesh.metrics import closure_errors, compute_metrics
from flapcfd.io.provenance import read_stamp


@pytest.fixture(scope="module")
def smoke(hoverfly_case):
    return build_grid(hoverfly_case, "smoke")


@pytest.fixture(scope="module")
def coarse(hoverfly_case):
    return build_grid(hoverfly_case, "coarse")


@pytest.fixture(scope="module")
def coarse_metrics(coarse):
    return compute_metrics(coarse.nodes)


def test_levels_file_defines_the_paper_grid_and_a_refinement_family():
    levels = load_levels()
    assert list(levels) == ["smoke", "coarse", "medium", "fine", "paper"]
    p = levels["paper"]
    assert p.shape == (93, 109, 78)
    assert (p.wall_spacing, p.outer_distance, p.steps_per_cycle) == (0.0015, 20.0, 384)
    s = levels["smoke"]
    assert (s.ni - 1) * (s.nj - 1) * (s.nk - 1) < 10_000
    cells = [np.array(levels[n].shape) - 1 for n in ("coarse", "medium", "fine")]
    for a, b in zip(cells, cells[1:]):
        assert np.allclose(b / a, 1.5)
    assert [levels[n].steps_per_cycle for n in ("smoke", "coarse", "medium")] == [48, 96, 192]


def test_unknown_level_lists_the_known_ones(hoverfly_case):
    with pytest.raises(ConfigError, match=r"levels\.toml: unknown grid level 'huge' "
                                          r"\(known levels: smoke, coarse, medium, fine, paper\)"):
        build_grid(hoverfly_case, "huge")


@pytest.mark.parametrize(
    "old,new,match",
    [
        ("nj = 25", "nj = 24", r"smoke\.nj = 24: must be odd"),
        ("nk = 21", "nk = 22", r"smoke\.nk = 22: root_cells \+ wing_cells \+ tip_cells = 20"),
        ("wall_spacing = 0.012", "wall_spacing = 2.0", r"smoke\.wall_spacing = 2\.0: cannot fit"),
        ("steps_per_cycle = 48", "step = 48", r"unknown key smoke\.step"),
    ],
)
def test_bad_levels_file_names_file_and_key(tmp_path, monkeypatch, repo_root, old, new, match):
    text = (repo_root / "grids" / "levels.toml").read_text()
    assert old in text
    (tmp_path / "levels.toml").write_text(text.replace(old, new, 1))
    monkeypatch.setenv("FLAPCFD_GRIDS", str(tmp_path))
    with pytest.raises(ConfigError, match=match) as err:
        get_level("smoke")
    assert str(err.value).startswith(str(tmp_path / "levels.toml"))


def test_span_spacing_that_cannot_fit_the_wing(hoverfly_case):
    from dataclasses import replace

    lv = replace(get_level("smoke"), span_end_spacing=0.5)
    with pytest.raises(ConfigError, match=r"smoke\.span_end_spacing = 0\.5: cannot fit on the"):
        build_grid(hoverfly_case, lv)


def test_geometric_stretching():
    s = geometric_stretching(92, 0.0015, 20.0)
    d = np.diff(s)
    assert s[0] == 0 and s[-1] == 20.0 and d[0] == pytest.approx(0.0015, rel=1e-9)
    assert np.allclose(d[1:] / d[:-1], d[1] / d[0])
    with pytest.raises(ValueError, match="cannot end"):
        geometric_stretching(10, 3.0, 20.0)


def test_grid_arrays_follow_architecture_md(smoke):
    ni, nj, nk = smoke.shape
    assert (ni, nj, nk) == (13, 25, 21)
    assert smoke.nodes.dtype == np.float64 and smoke.nodes.flags["C_CONTIGUOUS"]
    assert np.array_equal(smoke.nodes[:, -1], smoke.nodes[:, 0])  # periodic duplicate
    assert smoke.k_wall == (5, 15)
    assert np.array_equal(smoke.j_mirror, nj - 2 - np.arange(nj - 1))
    mask = smoke.wall_cells
    assert mask.shape == (nj - 1, nk - 1)
    assert mask[:, 5:15].all() and not mask[:, :5].any() and not mask[:, 15:].any()
    m = (nj - 1) // 2
    wall = smoke.nodes[0]
    assert np.all(wall[1:m, 6:15, 2] < 0) and np.all(wall[m + 1 : -1, 6:15, 2] > 0)
    assert np.all(wall[m, 6:15, 0] > wall[0, 6:15, 0])  # j = m is the leading edge (+x)
    y = smoke.nodes[0, 0, :, 1]
    assert np.all(np.diff(y) > 0)
    assert y[5] == 0.0 and y[15] == pytest.approx(9.3 / 2.2)
    assert y[0] == pytest.approx(-20.0) and y[-1] == pytest.approx(9.3 / 2.2 + 20.0)
    assert np.all(smoke.nodes[..., 1] == y[None, None, :])  # k planes are y = const


@pytest.mark.parametrize("level", ["smoke", "coarse"])
def test_sheet_beyond_the_span_and_wall_on_the_section_within(hoverfly_case, level):
    grid = build_grid(hoverfly_case, level)
    wing = Wing.from_case(hoverfly_case)
    k0, k1 = grid.k_wall
    nk = grid.shape[2]
    wall = grid.nodes[0]
    for k in [*range(k0 + 1), *range(k1, nk)]:
        assert np.array_equal(wall[:, k], wall[::-1, k] * [1, 1, -1])  # j and NJ-1-j
        assert np.all(wall[:, k, 2] == 0.0)
        # the whole plane is mirror-symmetric across the cut
        assert np.array_equal(grid.nodes[:, :, k], grid.nodes[:, ::-1, k] * [1, 1, -1])
    chord, x_mid, rho = wing.stations(wall[0, :, 1])
    for k in range(k0 + 1, k1):
        assert rho[k] > 0
        dist = wing.section.distance(wall[:, k, 0], wall[:, k, 2], chord[k], x_mid[k], rho[k])
        assert np.abs(dist).max() < 1e-12
    assert np.ptp(wall[:, k0 + 1 : k1, 2]) > 2 * wing.section.radius * 0.99


def test_first_spacing_and_outer_boundary(coarse, coarse_metrics):
    q = quality(coarse, coarse_metrics)
    assert q["wall_spacing_min"] == pytest.approx(0.0045, rel=0.01)
    assert q["wall_spacing_max"] == pytest.approx(0.0045, rel=0.01)
    assert 20.0 <= q["outer_distance_min"] < 20.01
    assert q["cells"] == 32 * 48 * 32


def test_face_vectors_and_moments_close_to_round_off(smoke, coarse_metrics):
    for m in (compute_metrics(smoke.nodes), coarse_metrics):
        rs, rm = closure_errors(m)
        assert rs < 1e-13 and rm < 1e-13


@pytest.mark.parametrize("level", ["smoke", "coarse", "medium"])
def test_positive_volumes(hoverfly_case, level):
    grid = build_grid(hoverfly_case, level)
    m = compute_metrics(grid.nodes)
    assert m.vol.min() > 0
    assert quality(grid, m)["negative_volumes"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("level", ["fine", "paper"])
def test_positive_volumes_large_levels(hoverfly_case, level):
    grid = build_grid(hoverfly_case, level)
    m = compute_metrics(grid.nodes)
    assert m.vol.min() > 0
    rs, rm = closure_errors(m)
    assert rs < 1e-13 and rm < 1e-13
    if level == "paper":
        q = quality(grid, m)
        assert q["wall_spacing_min"] == pytest.approx(0.0015, rel=0.02)
        assert q["outer_distance_min"] >= 20.0


def test_table_planform_grid(repo_root):
    from test_geometry import _beta_rows

    text = (repo_root / "cases" / "hoverfly.toml").read_text()
    body = ",\n".join(f"  [{r:.9f}, {le:.9f}, {te:.9f}]" for r, le, te in _beta_rows(sweep=-0.2))
    case = case_from_text(
        text.replace('planform = "beta"', f'planform = "table"\nplanform_table = [\n{body}\n]'),
        "table.toml",
    )
    grid = build_grid(case, "smoke")
    assert compute_metrics(grid.nodes).vol.min() > 0


def test_wall_grid_lines_are_orthogonal(coarse, coarse_metrics, hoverfly_case):
    k0, k1 = coarse.k_wall
    p = coarse.nodes
    normal = coarse_metrics.Si[0, :, k0 + 1 : k1 - 1]
    e = p[1] - p[0]
    leave = 0.25 * (e[:-1, :-1] + e[1:, :-1] + e[:-1, 1:] + e[1:, 1:])[:, k0 + 1 : k1 - 1]
    cos = np.einsum("...l,...l", normal, leave) / (
        np.linalg.norm(normal, axis=-1) * np.linalg.norm(leave, axis=-1)
    )
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    # faces on the flat sides of the plate (all four nodes): the planform does not tilt them
    x = p[0, :, k0 + 1 : k1, 0]
    centre = 0.5 * (x.max(axis=0) + x.min(axis=0))
    inside = np.abs(x - centre) < 0.5 * (x.max(axis=0) - x.min(axis=0)) - 0.016
    flat = inside[:-1, :-1] & inside[1:, :-1] & inside[:-1, 1:] & inside[1:, 1:]
    assert flat.sum() > 0.6 * flat.size
    assert angle[flat].max() < 1e-6
    q = quality(coarse, coarse_metrics)
    assert q["wall_orthogonality_plane_deg"] < 8.0  # around the rounded edges too
    # node by node, the line leaving the wall follows the section's normal in its plane
    wing = Wing.from_case(hoverfly_case)
    chord, x_mid, rho = wing.stations(p[0, 0, :, 1])
    for k in range(k0 + 1, k1):
        ell = 0.5 * chord[k] - rho[k]
        x, z = p[0, :, k, 0] - x_mid[k], p[0, :, k, 2]
        n = np.stack([x - np.clip(x, -ell, ell), z], axis=-1) / rho[k]
        t = (p[1, :, k] - p[0, :, k])[:, [0, 2]]
        sin = np.abs(n[:, 0] * t[:, 1] - n[:, 1] * t[:, 0]) / np.linalg.norm(t, axis=-1)
        assert np.degrees(np.arcsin(sin.max())) < 0.1


def test_hdf5_round_trip_with_provenance(smoke, hoverfly_case, tmp_path):
    path = tmp_path / "g.h5"
    write_grid(smoke, path, hoverfly_case)
    back = read_grid(path)
    assert np.array_equal(back.nodes, smoke.nodes)
    assert back.k_wall == smoke.k_wall and back.level == smoke.level
    with h5py.File(path) as f:
        info = read_stamp(f)
        assert f.attrs["level"] == "smoke"
    assert info["format"] == "flapcfd-grid"
    assert info["input/case"] == hoverfly_case.resolved_text()


def test_read_grid_rejects_other_files(tmp_path):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "flapcfd-run"
    with pytest.raises(ConfigError, match="not a flapcfd-grid file"):
        read_grid(path)


def test_plot3d_whole_format(smoke, tmp_path):
    path = tmp_path / "g.p3d"
    write_plot3d(smoke, path)
    lines = path.read_text().split("\n")
    assert lines[0] == "1" and lines[1] == "13 25 21"
    vals = np.array(" ".join(lines[2:]).split(), dtype=float)
    assert vals.size == 3 * smoke.nodes[..., 0].size
    xyz = vals.reshape(3, -1)
    for c in range(3):
        assert np.array_equal(xyz[c].reshape(smoke.shape, order="F"), smoke.nodes[..., c])


def test_cli_grid_writes_files_and_reports(repo_root, tmp_path, capsys):
    case = str(repo_root / "cases" / "hoverfly.toml")
    out, p3d, png = tmp_path / "g.h5", tmp_path / "g.p3d", tmp_path / "g.png"
    rc = main(["grid", case, "--level", "smoke", "--out", str(out), "--plot3d", str(p3d),
               "--png", str(png)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "planform (beta): S = 4.22727" in text
    assert "grid level 'smoke': 13 x 25 x 21 nodes" in text
    assert "0 cells with volume <= 0" in text
    assert out.stat().st_size > 0 and p3d.stat().st_size > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_grid_bad_level_is_a_clear_error(repo_root, capsys):
    rc = main(["grid", str(repo_root / "cases" / "hoverfly.toml"), "--level", "nope"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "unknown grid level 'nope' (known levels: smoke, coarse, medium, fine, paper)" in err
