"""The run store: round trip, resume, locking, settings mismatch, and crash
safety of a write cut short by a kill."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from derivs.aero import AnalyticAero
from derivs.store import RunStore, StoreLockedError, StoreMismatchError
from flapcfd.io.provenance import read_stamp

SETTINGS = {"model": "analytic", "level": "none"}


def _open(path, settings=SETTINGS):
    return RunStore(path, "analytic", settings, {"case": "[case]\nname = 'x'\n"}, "stand-in")


@pytest.fixture()
def model(hoverfly_case):
    return AnalyticAero(hoverfly_case)


def test_round_trip(tmp_path, model):
    p = model.equilibrium.perturbed("u", 0.05)
    r = model.evaluate(p)
    r.meta.update({"conv": np.arange(4.0), "nested": {"a": np.ones(2), "b": 3},
                   "count": np.int64(7), "flag": np.bool_(True),
                   "checkpoint": str(tmp_path / "c.h5")})
    with _open(tmp_path / "r.h5") as store:
        assert store.get(p) is None and p not in store
        rec = store.save(p, r, wall_s=1.5)
        assert p in store and len(store) == 1 and rec.index == 0
        back = store.get(p)
    for name in ("t", "CV", "CH", "CM", "cycle_CV", "cycle_CH", "cycle_CM"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    assert (back.X, back.Z, back.M, back.periodic) == (r.X, r.Z, r.M, True)
    np.testing.assert_array_equal(back.meta["conv"], np.arange(4.0))
    assert back.meta["nested"]["b"] == 3 and back.meta["count"] == 7 and back.meta["flag"] is True
    assert rec.checkpoint == str(tmp_path / "c.h5")
    with h5py.File(tmp_path / "r.h5", "r") as f:
        stamp = read_stamp(f)
        assert stamp["format"] == "derivs-results" and "input/case" in stamp
        assert list(f["runs"]) == ["0000"]
        g = f["runs"]["0000"]
        assert g.attrs["key"] == p.key() and g.attrs["index"] == 0
        assert g.attrs["u_plus"] == pytest.approx(p.u_plus) and g.attrs["X"] == r.X
        assert json.loads(f["runs"].attrs["settings"]) == SETTINGS


def test_reopen_resumes_and_refuses_duplicates(tmp_path, model):
    pts = [model.equilibrium.perturbed("w", v) for v in (0.05, 0.1)]
    with _open(tmp_path / "r.h5") as store:
        store.save(pts[0], model.evaluate(pts[0]), 1.0)
        first_session = store.session
    with _open(tmp_path / "r.h5") as store:
        assert pts[0] in store and pts[1] not in store
        store.save(pts[1], model.evaluate(pts[1]), 1.0)
        with pytest.raises(ValueError, match="stored already"):
            store.save(pts[0], model.evaluate(pts[0]), 1.0)
        recs = store.records()
        assert [r.index for r in recs] == [0, 1]
        assert recs[0].session == first_session != recs[1].session


def test_second_writer_is_refused(tmp_path):
    with _open(tmp_path / "r.h5"):
        with pytest.raises(StoreLockedError) as err:
            _open(tmp_path / "r.h5")
        msg = str(err.value)
        assert str(tmp_path / "r.h5") in msg and f"pid {os.getpid()}" in msg
        assert "another derivs pipeline" in msg
    # released on close
    _open(tmp_path / "r.h5").close()
    assert not (tmp_path / "r.h5.lock").exists()


def test_stale_lock_is_taken_over(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "r.h5.lock").write_text(json.dumps(
        {"pid": dead.pid, "host": os.uname().nodename, "since": "earlier"}))
    with pytest.warns(UserWarning, match=f"left by pid {dead.pid}, which is no longer running"):
        store = _open(tmp_path / "r.h5")
    store.close()


def test_other_settings_are_refused(tmp_path):
    _open(tmp_path / "r.h5").close()
    with pytest.raises(StoreMismatchError, match="other settings .differing: level"):
        _open(tmp_path / "r.h5", {"model": "analytic", "level": "fine"})


def test_not_a_results_file_is_refused(tmp_path):
    with h5py.File(tmp_path / "g.h5", "w") as f:
        f.attrs["format"] = "flapcfd-grid"
    with pytest.raises(StoreMismatchError, match="not a derivs results file"):
        _open(tmp_path / "g.h5")


def test_nearest_restart(tmp_path, model):
    eq = model.equilibrium
    with _open(tmp_path / "r.h5") as store:
        assert store.nearest_restart(eq) is None
        for v, periodic in ((0.1, True), (0.3, True), (0.2, False)):
            p = eq.perturbed("q", v)
            r = model.evaluate(p)
            r.periodic = periodic
            ck = tmp_path / f"run{v}.h5"
            ck.write_text("")
            r.meta["checkpoint"] = str(ck)
            store.save(p, r, 1.0)
        # 0.2 is nearest to 0.22 but not periodic: the periodic 0.3 is next
        assert store.nearest_restart(eq.perturbed("q", 0.22)) == str(tmp_path / "run0.3.h5")
        (tmp_path / "run0.3.h5").unlink()  # a checkpoint that is gone is not offered
        assert store.nearest_restart(eq.perturbed("q", 0.22)) == str(tmp_path / "run0.1.h5")


def test_kill_during_a_write_loses_nothing_finished(tmp_path, model, repo_root):
    """A process killed in the middle of writing a run leaves the results file
    as it was before that write: earlier runs intact, no partial run."""
    path = tmp_path / "r.h5"
    script = textwrap.dedent(f"""
        import os, signal
        from derivs.aero import AnalyticAero
        from derivs.store import RunStore
        from flapcfd.case import load_case
        m = AnalyticAero(load_case({str(repo_root / "cases" / "hoverfly.toml")!r}))
        s = RunStore({str(path)!r}, "analytic", {SETTINGS!r}, {{"case": "x"}})
        p0 = m.equilibrium.perturbed("u", 0.05)
        s.save(p0, m.evaluate(p0), 1.0)
        with s.transaction() as f:
            g = f["runs"].create_group("half-written")
            g.attrs["X"] = 1.0
            g.create_dataset("t", data=[1.0, 2.0])
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    # the transaction is built in memory: the temporary file exists only while
    # its image is written out at the end
    assert (tmp_path / "r.h5.lock").exists()
    (tmp_path / "r.h5.tmp").write_bytes(b"a write cut short")  # as if killed then
    with pytest.warns(UserWarning, match="no longer running"):
        store = _open(path)
    with store:
        assert len(store) == 1
        p0 = model.equilibrium.perturbed("u", 0.05)
        assert store.get(p0).X == pytest.approx(model.evaluate(p0).X)
    assert not (tmp_path / "r.h5.tmp").exists()
    with h5py.File(path, "r") as f:
        assert list(f["runs"]) == ["0000"] and f["runs/0000"].attrs["key"] == p0.key()



def test_readers_are_not_locked_out_during_a_transaction(tmp_path, model):
    """A transaction works on a copy: another process can read the results
    file meanwhile (``derivs report`` on a running pipeline)."""
    p = model.equilibrium.perturbed("u", 0.05)
    with _open(tmp_path / "r.h5") as store:
        store.save(p, model.evaluate(p), 1.0)
        with store.transaction():
            proc = subprocess.run(
                [sys.executable, "-c", "import h5py, sys; f = h5py.File(sys.argv[1], 'r'); "
                 "print(len(f['runs']))", str(tmp_path / "r.h5")],
                capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1"
