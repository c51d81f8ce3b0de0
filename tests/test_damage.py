"""Issue 15, class 1: damaged data is never read silently.

Bytes flipped inside a dataset (caught by HDF5's Fletcher32 filter) or an
attribute changed behind the writer's back (caught by the group's SHA-256
content hash) make every read that the results depend on fail with an error
naming the file and the damaged item; a resumed pipeline evaluates a damaged
stored run again instead of reusing it.  Files written before checksums
were recorded are read unverified.
"""

import h5py
import numpy as np
import pytest
from fakes import fake_factory

import flapcfd.solver.run
from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.cli import main as derivs_main
from derivs.pipeline import run_pipeline
from derivs.resultsfile import load_derivative_set, run_name
from flapcfd.cli import main as flapcfd_main
from flapcfd.io.h5 import HASH_ATTR, DamagedError, verify
from flapcfd.io.runfile import read_record


def flip(path, dataset: str) -> None:
    """Invert one byte in the middle of ``dataset``'s stored data."""
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        if ds.chunks:
            info = ds.id.get_chunk_info(0)
            offset, size = info.byte_offset, info.size
        else:
            offset, size = ds.id.get_offset(), ds.id.get_storage_size()
    with open(path, "r+b") as fh:
        fh.seek(offset + size // 2)
        b = fh.read(1)
        fh.seek(offset + size // 2)
        fh.write(bytes([b[0] ^ 0xFF]))


def strip_hashes(path) -> None:
    """Make a file look as if written before checksums were recorded."""
    with h5py.File(path, "r+") as f:
        def visit(name, obj):
            if HASH_ATTR in obj.attrs:
                del obj.attrs[HASH_ATTR]
        f.visititems(visit)


@pytest.fixture(scope="module")
def pipeline_file(hoverfly_case, tmp_path_factory):
    folder = tmp_path_factory.mktemp("damage")
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), folder / "r.h5", log=lambda _: None)
    return folder / "r.h5", res


@pytest.fixture()
def analyzed(tmp_path, repo_root):
    out = tmp_path / "a.h5"
    published = repo_root / "cases" / "hoverfly-published-derivatives.toml"
    assert derivs_main(["analyze", str(published), "--out", str(out), "--figures",
                        str(tmp_path / "fig")]) == 0
    return out


def test_every_numeric_dataset_carries_fletcher32(analyzed):
    with h5py.File(analyzed, "r") as f:
        unfiltered = []

        def visit(name, obj):
            if (isinstance(obj, h5py.Dataset) and obj.dtype.kind in "biufc"
                    and obj.shape and obj.size and not obj.fletcher32):
                unfiltered.append(name)
        f.visititems(visit)
        assert not unfiltered
        for g in ("input", "derivatives", "linear"):
            assert verify(f[g]) is True


@pytest.mark.parametrize("dataset", ["derivatives/stability", "linear/A"])
def test_flipped_dataset_bytes_fail_analyze_and_report(analyzed, dataset, tmp_path, capsys):
    flip(analyzed, dataset)
    capsys.readouterr()
    assert derivs_main(["analyze", str(analyzed)]) == 2
    err = capsys.readouterr().err
    assert str(analyzed) in err and "damaged" in err and dataset.split("/")[0] in err
    assert "Traceback" not in err


def test_changed_attribute_is_caught_by_the_hash(analyzed, capsys):
    with h5py.File(analyzed, "r+") as f:
        f["derivatives"].attrs["m_plus"] = 65.0
    with pytest.raises(DamagedError, match=r"/derivatives is damaged .*SHA-256"):
        load_derivative_set(analyzed)
    assert derivs_main(["analyze", str(analyzed)]) == 2


def test_report_refuses_a_damaged_results_file(pipeline_file, tmp_path, capsys):
    import shutil

    path = tmp_path / "r.h5"
    shutil.copyfile(pipeline_file[0], path)
    flip(path, "fits/Xu/coefficients")
    assert derivs_main(["report", str(path), "--out", str(tmp_path / "rep"),
                        "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: /fits" in err and "damaged" in err


def test_resume_recomputes_a_damaged_stored_run(pipeline_file, hoverfly_case, tmp_path):
    import shutil

    path = tmp_path / "r.h5"
    shutil.copyfile(pipeline_file[0], path)
    with h5py.File(path, "r") as f:
        name = sorted(f["runs"])[3]
        key = f["runs"][name].attrs["key"]
    flip(path, f"runs/{name}/cycle_CV")
    lines: list[str] = []
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), path, log=lines.append)
    damaged = [s for s in lines if "damaged" in s]
    assert len(damaged) == 1 and f"runs/{name}" in damaged[0] and "evaluated again" in damaged[0]
    assert res.n_evaluated == 1
    first = pipeline_file[1].derivatives
    assert res.derivatives.stability == first.stability
    assert res.derivatives.control == first.control
    with h5py.File(path, "r") as f:
        # the damaged run is gone; its recomputed copy is the newest run
        assert name not in f["runs"]
        assert verify(f["runs"][run_name(f, key)]) is True
        assert run_name(f, key) == max(f["runs"])


def test_files_without_checksums_are_read_unverified(pipeline_file, hoverfly_case, tmp_path):
    import shutil

    path = tmp_path / "old.h5"
    shutil.copyfile(pipeline_file[0], path)
    strip_hashes(path)
    dset = load_derivative_set(path)
    assert dset.stability == pipeline_file[1].derivatives.stability
    lines: list[str] = []
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), path, log=lines.append)
    assert res.n_evaluated == 0
    assert any("reused unverified" in s for s in lines)


def test_restart_from_a_damaged_checkpoint_is_refused(case_file, tmp_path, monkeypatch,
                                                      capsys):
    monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory())
    out = tmp_path / "r.h5"
    assert flapcfd_main(["run", str(case_file), "--cycles", "2", "--out", str(out),
                         "--quiet"]) == 0
    import shutil

    shutil.copyfile(out, tmp_path / "attr.h5")
    with h5py.File(tmp_path / "attr.h5", "r+") as f:  # the state's scalars are attributes
        f["checkpoint/solver"].attrs["a"] = f["checkpoint/solver"].attrs["a"] * 1.001
    with pytest.raises(DamagedError, match="/checkpoint is damaged"):
        read_record(tmp_path / "attr.h5")
    flip(out, "checkpoint/solver/flow/p")
    with pytest.raises(DamagedError, match="checkpoint"):
        read_record(out)
    capsys.readouterr()
    assert flapcfd_main(["run", str(case_file), "--cycles", "3", "--restart", str(out),
                         "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "checkpoint" in err and "damaged" in err
    # the histories are covered too
    assert np.isfinite(read_record(tmp_path / "r.h5", with_state=False).history["CV"]).all()


def test_changed_root_attributes_of_a_run_file(case_file, tmp_path, monkeypatch):
    monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory())
    out = tmp_path / "r.h5"
    assert flapcfd_main(["run", str(case_file), "--cycles", "1", "--out", str(out),
                         "--quiet"]) == 0
    with h5py.File(out, "r+") as f:
        f.attrs["dt"] = f.attrs["dt"] * 1.01
    with pytest.raises(DamagedError, match="the attribute set of / is damaged"):
        read_record(out)


def test_random_byte_flips_never_pass_silently(analyzed, tmp_path):
    """A corpus of damaged copies (one bit flipped anywhere, a fixed seed):
    each read gives the intact numbers or a ConfigError, nothing else."""
    import random

    from derivs.resultsfile import open_results, read_linear, stored_settings
    from flapcfd.config import ConfigError

    good = load_derivative_set(analyzed)
    with open_results(analyzed) as f:
        A = read_linear(f).model.A
    data = analyzed.read_bytes()
    rng = random.Random(15)
    outcome = {"same": 0, "error": 0}
    for n in range(120):
        d = bytearray(data)
        d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        path = tmp_path / "x.h5"
        path.write_bytes(bytes(d))
        try:
            dset = load_derivative_set(path)
            stored_settings(path)
            with open_results(path) as f:
                A2 = read_linear(f).model.A
        except ConfigError as exc:
            assert str(path) in str(exc)
            outcome["error"] += 1
            continue
        assert (dset.stability, dset.control, dset.m_plus, dset.Iy_plus, dset.g_plus) == (
            good.stability, good.control, good.m_plus, good.Iy_plus, good.g_plus)
        assert np.array_equal(A, A2)
        outcome["same"] += 1
    assert outcome["error"] > 20, outcome


def test_resume_rebuilds_a_file_with_a_damaged_outcome_group(pipeline_file, hoverfly_case,
                                                             tmp_path):
    """A damaged group the pipeline computes (series/ here) is left out and
    computed again; the file is rewritten from its intact parts, never
    edited in place."""
    import shutil

    path = tmp_path / "r.h5"
    shutil.copyfile(pipeline_file[0], path)
    flip(path, "series/u/X")
    lines: list[str] = []
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), path, log=lines.append)
    assert any("series/ is damaged" in s and "computed again" in s for s in lines)
    assert res.n_evaluated == 0
    assert res.derivatives.stability == pipeline_file[1].derivatives.stability
    with h5py.File(path, "r") as f:
        assert verify(f["series"]) is True
