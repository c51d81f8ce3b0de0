"""Run files and flow-field output (flapcfd.io.runfile)."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from fakes import fake_nodes
from flapcfd.config import ConfigError
from flapcfd.io.fields import FieldWriter
from flapcfd.io.h5 import atomic_h5
from flapcfd.io.runfile import (
    HISTORY_KEYS,
    RunRecord,
    read_record,
    read_run,
    read_state,
    write_run,
    write_state,
)
from flapcfd.io.provenance import read_stamp

N = 4


def record(steps=3 * N, status="running", state=None):
    rng = np.random.default_rng(1)
    h = {k: rng.normal(size=(steps, 3) if k in ("F_w", "M_w") else steps) for k in HISTORY_KEYS}
    h["t"] = np.arange(1, steps + 1) / N
    h["n_sub"] = np.arange(steps) % 7 + 1
    h["converged"] = np.arange(steps) % 3 > 0
    return RunRecord(case_text="[case]\nname = \"x\"\n", level="smoke", steps_per_cycle=N,
                     tau_c=7.676, Re=396.0, dt=7.676 / N, periodic_tolerance=0.005, history=h,
                     periodic=True, status=status, motion="Still()", grid_shape=(3, 4, 5),
                     state=state if state is not None else {"t": 1.5, "u": np.ones((2, 3))})


def test_state_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    state = {"t": 0.1 + 0.2, "step": 17, "done": True, "scheme": "lu-sgs",
             "flow": {"u": rng.normal(size=(3, 4, 5, 3)), "p": rng.normal(size=(3, 4, 5)),
                      "old": {"u": rng.normal(size=(2, 2))}}}
    with h5py.File(tmp_path / "s.h5", "w") as f:
        write_state(f.create_group("s"), state)
    with h5py.File(tmp_path / "s.h5") as f:
        back = read_state(f["s"])
    assert back["t"] == state["t"] and type(back["t"]) is float
    assert back["step"] == 17 and type(back["step"]) is int
    assert back["done"] is True and back["scheme"] == "lu-sgs"
    for key in ("u", "p"):
        np.testing.assert_array_equal(back["flow"][key], state["flow"][key])
    np.testing.assert_array_equal(back["flow"]["old"]["u"], state["flow"]["old"]["u"])


def test_unstorable_state_is_an_error(tmp_path):
    with h5py.File(tmp_path / "s.h5", "w") as f, pytest.raises(TypeError, match="'bad'"):
        write_state(f, {"bad": None})


def test_run_file_schema(tmp_path):
    rec = record()
    write_run(tmp_path / "r.h5", rec)
    with h5py.File(tmp_path / "r.h5") as f:
        s = read_stamp(f)
        assert s["format"] == "flapcfd-run" and s["input/case"] == rec.case_text
        assert f.attrs["level"] == "smoke" and f.attrs["steps_per_cycle"] == N
        assert f.attrs["periodic"] and f.attrs["cycles"] == 3 and f.attrs["steps"] == 3 * N
        for key in ("tau_c", "Re", "dt", "periodic_tolerance"):
            assert f.attrs[key] == getattr(rec, key)
        for key in HISTORY_KEYS:
            ds = f["history"][key]
            assert ds.shape[0] == 3 * N and "doc" in ds.attrs and "units" in ds.attrs
            if key != "t":
                assert ds.dims[0][0] == f["history/t"]
        assert f["history/n_sub"].dtype == np.int64 and f["history/converged"].dtype == bool
        for key in ("CV", "CH", "CM"):
            np.testing.assert_allclose(f["cycles"][key][()],
                                       rec.history[key].reshape(3, N).mean(axis=1), rtol=1e-15)
        np.testing.assert_array_equal(f["cycles/index"][()], [1, 2, 3])
        assert f["checkpoint"].attrs["step"] == 3 * N
        np.testing.assert_array_equal(f["checkpoint/solver/u"][()], np.ones((2, 3)))


def test_read_back(tmp_path):
    rec = record(steps=3 * N + 2)  # a checkpoint in the middle of cycle 4
    write_run(tmp_path / "r.h5", rec)
    back = read_record(tmp_path / "r.h5")
    for key in HISTORY_KEYS:
        np.testing.assert_array_equal(back.history[key], rec.history[key])
    assert back.state["t"] == 1.5 and back.steps == 3 * N + 2
    assert back.motion == "Still()" and back.grid_shape == (3, 4, 5)
    res = read_run(tmp_path / "r.h5")
    assert len(res.cycle_CV) == 3 and res.periodic
    np.testing.assert_array_equal(res.CM, rec.history["CM"])
    assert res.meta["path"] == str(tmp_path / "r.h5") and res.meta["level"] == "smoke"
    m = rec.history["CV"][:3 * N].reshape(3, N).mean(axis=1)
    assert res.meta["cycles"] == 3 and res.meta["change"] >= abs(m[2] - m[1])
    assert read_record(tmp_path / "r.h5", with_state=False).state is None


def test_not_a_run_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        read_run(tmp_path / "none.h5")
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(ConfigError, match="not a readable HDF5"):
        read_run(tmp_path / "text.h5")
    with h5py.File(tmp_path / "grid.h5", "w") as f:
        f.attrs["format"] = "flapcfd-grid"
    with pytest.raises(ConfigError, match="not a flapcfd run file.*flapcfd-grid"):
        read_run(tmp_path / "grid.h5")


def test_crash_while_writing_keeps_the_previous_file(tmp_path):
    path = tmp_path / "r.h5"
    write_run(path, record(steps=N))
    # the writer fails half way (the state cannot be stored): nothing changes
    with pytest.raises(TypeError):
        write_run(path, record(steps=2 * N, state={"u": np.zeros(3), "bad": object()}))
    assert read_record(path).steps == N
    assert not (tmp_path / "r.h5.tmp").exists()
    with pytest.raises(RuntimeError, match="crash"), atomic_h5(path) as f:
        f["x"] = 1.0
        raise RuntimeError("crash")
    assert read_record(path).steps == N and not (tmp_path / "r.h5.tmp").exists()
    with pytest.raises(KeyboardInterrupt), atomic_h5(path):
        raise KeyboardInterrupt
    assert read_record(path).steps == N


def check_xdmf(xmf, h5):
    """Every DataItem names an existing dataset of the stated shape; returns
    the grids' times."""
    root = ET.parse(xmf).getroot()
    assert root.tag == "Xdmf"
    times = []
    with h5py.File(h5) as f:
        for grid in root.iter("Grid"):
            if grid.get("GridType") != "Uniform":
                continue
            times.append(float(grid.find("Time").get("Value")))
            topo = grid.find("Topology")
            assert topo.get("TopologyType") == "3DSMesh"
            ndims = [int(d) for d in topo.get("Dimensions").split()]
            for item in grid.iter("DataItem"):
                name, path = item.text.split(":")
                assert name == h5.name
                dims = tuple(int(d) for d in item.get("Dimensions").split())
                assert f[path].shape == dims, path
            geo = grid.find("Geometry/DataItem")
            assert [int(d) for d in geo.get("Dimensions").split()] == ndims + [3]
            for att in grid.findall("Attribute"):
                assert att.get("Center") == "Cell"
                cdims = [int(d) for d in att.find("DataItem").get("Dimensions").split()]
                assert cdims[:3] == [n - 1 for n in ndims]
    return times


def test_xdmf_references_existing_datasets(tmp_path):
    nodes = fake_nodes()
    cells = tuple(n - 1 for n in nodes.shape[:3])
    w = FieldWriter(tmp_path / "out" / "flow", nodes, body=True)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([0.1, 0.0, -0.6])
    u = np.random.default_rng(0).normal(size=cells + (3,))
    for label, t in (("b", 2.5), ("a", 2.25), ("b", 3.5)):  # b is replaced
        w.write(label, t, {"p": np.full(cells, t), "u": u}, R_bw=R, origin_b=origin, cycle=3)
    for xmf in (w.xmf, w.xmf_body):
        assert check_xdmf(xmf, w.h5) == [2.25, 3.5]
    with h5py.File(w.h5) as f:
        assert f["snapshots/b/p"][0, 0, 0] == 3.5
        np.testing.assert_allclose(f["snapshots/a/u_body"][()], u @ R.T)
        np.testing.assert_allclose(f["snapshots/a/xyz_body"][1, 2, 3], R @ nodes[1, 2, 3] + origin)
        assert read_stamp(f)["format"] == "flapcfd-fields"
    again = FieldWriter(tmp_path / "out" / "flow", nodes, body=True)  # same grid: kept
    again.write("c", 4.0, {"p": np.zeros(cells), "u": u}, R_bw=R, origin_b=origin)
    assert check_xdmf(w.xmf, w.h5) == [2.25, 3.5, 4.0]
    FieldWriter(tmp_path / "out" / "flow", nodes + 1.0)  # another grid: replaced
    with h5py.File(w.h5) as f:
        assert "snapshots" not in f
    with pytest.raises(ValueError, match="do not fit"):
        w.write("c", 4.0, {"p": np.zeros(3), "u": u})
    with pytest.raises(ValueError, match="needs R_bw"):
        w.write("c", 4.0, {"p": np.zeros(cells), "u": u})


def test_vtk_series_is_read_back_by_meshio(tmp_path):
    """The .pvd time series and its .vtu files open in a third-party reader
    (meshio): points, hexahedra, cell data and times as written; the HDF5
    fields carry their description, unit and the case."""
    import xml.etree.ElementTree as ET

    meshio = pytest.importorskip("meshio")
    nodes = fake_nodes()
    cells = tuple(n - 1 for n in nodes.shape[:3])
    w = FieldWriter(tmp_path / "flow", nodes, body=True, case_text='[case]\nname = "x"\n')
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([0.1, 0.0, -0.6])
    rng = np.random.default_rng(3)
    written = {}
    for label, t in (("late", 2.5), ("early", 2.25)):
        p, u = rng.normal(size=cells), rng.normal(size=cells + (3,))
        written[label] = (p, u)
        w.write(label, t, {"p": p, "u": u}, R_bw=R, origin_b=origin)
    for pvd, body in ((w.pvd, False), (w.pvd_body, True)):
        sets = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
        assert [float(d.get("timestep")) for d in sets] == [2.25, 2.5]
        for d, label in zip(sets, ("early", "late")):
            m = meshio.read(pvd.parent / d.get("file"))
            p, u = written[label]
            xyz = nodes @ R.T + origin if body else nodes
            np.testing.assert_allclose(m.points, xyz.reshape(-1, 3, order="F"))
            assert m.cells[0].type == "hexahedron" and len(m.cells[0].data) == p.size
            np.testing.assert_allclose(np.ravel(m.cell_data["p"][0]), p.ravel(order="F"))
            uu = u @ R.T if body else u
            np.testing.assert_allclose(m.cell_data["u"][0], uu.reshape(-1, 3, order="F"))
    with h5py.File(w.h5) as f:
        assert f["snapshots/early/p"].attrs["units"] == "rho U^2"
        assert "wing-frame" in f["snapshots/early/u"].attrs["doc"]
        assert "name" in f["input/case"][()].decode()
