"""Format versions of the results file (docs/hdf5-schema.md, "Pipeline
groups"; docs/pipeline.md): version 2.0 names the runs by number with the
point's key as an attribute; a version-1.0 file (runs named by their key)
is read as it is and upgraded by a resume; a file of a newer version is
refused with a message naming the file and the versions."""

import shutil

import h5py
import pytest

from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.cli import main as derivs_main
from derivs.pipeline import run_pipeline
from derivs.resultsfile import (
    VERSION,
    load_derivative_set,
    open_results,
    read_equilibrium,
    read_run,
    read_run_index,
    read_series,
    run_keys,
)
from derivs.store import StoreMismatchError
from flapcfd.config import ConfigError
from flapcfd.io.h5 import ROOT_HASH_ATTR, attrs_hash, seal, verify


@pytest.fixture(scope="module")
def pipeline_file(hoverfly_case, tmp_path_factory):
    folder = tmp_path_factory.mktemp("version")
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), folder / "r.h5", log=lambda _: None)
    return folder / "r.h5", res


def _set_version(f: h5py.File, version: str) -> None:
    f.attrs["format_version"] = version
    f.attrs[ROOT_HASH_ATTR] = attrs_hash(f)


def downgrade(path) -> None:
    """Rewrite a file in the layout of version 1.0: runs named by their key,
    no ``key`` attribute (the checksums recomputed as a 1.0 writer did)."""
    with h5py.File(path, "r+") as f:
        runs = f["runs"]
        for name in list(runs):
            key = runs[name].attrs["key"]
            runs.move(name, key)
            del runs[key].attrs["key"]
            seal(runs[key])
        _set_version(f, "1.0")


def test_runs_are_named_by_number_with_their_key(pipeline_file):
    path, res = pipeline_file
    with h5py.File(path, "r") as f:
        assert f.attrs["format_version"] == VERSION == "2.0"
        names = list(f["runs"])
        assert names == [f"{i:04d}" for i in range(res.n_evaluated)]
        keys = [f["runs"][n].attrs["key"] for n in names]
        assert len(set(keys)) == len(keys) and all("alpha_d=" in k for k in keys)
        eq = read_equilibrium(f)
        assert eq.key in keys
        # a run is read by its key or its name alike
        name = names[keys.index(eq.key)]
        assert (read_run(f, eq.key).cycle_CV == read_run(f, name).cycle_CV).all()


def test_a_version_1_file_is_read_as_it_is(pipeline_file, tmp_path, capsys):
    path = tmp_path / "old.h5"
    shutil.copyfile(pipeline_file[0], path)
    downgrade(path)
    with open_results(path) as f:
        assert f.attrs["format_version"] == "1.0"
        keys = run_keys(f)
        assert keys == list(f["runs"])  # the names are the keys
        index = read_run_index(f)
        assert all(index[k]["key"] == k for k in keys)
        eq = read_equilibrium(f)
        assert read_run(f, eq.key).periodic
        assert all(k in keys for s in read_series(f).values() for k in s.keys)
    dset = load_derivative_set(path)
    assert dset.stability == pipeline_file[1].derivatives.stability
    assert derivs_main(["report", str(path), "--out", str(tmp_path / "rep"), "--no-figures"]) == 0


def test_a_resume_upgrades_a_version_1_file(pipeline_file, hoverfly_case, tmp_path):
    path = tmp_path / "old.h5"
    shutil.copyfile(pipeline_file[0], path)
    with h5py.File(path, "r") as f:
        before = {f["runs"][n].attrs["key"]: n for n in f["runs"]}
    downgrade(path)
    dcase = derivs_case(hoverfly_case)
    res = run_pipeline(dcase, AnalyticAero(dcase.case), path, log=lambda _: None)
    assert res.n_evaluated == 0 and res.n_reused == len(before)
    assert res.derivatives.stability == pipeline_file[1].derivatives.stability
    with h5py.File(path, "r") as f:
        assert f.attrs["format_version"] == "2.0"
        after = {f["runs"][n].attrs["key"]: n for n in f["runs"]}
        assert after == before  # renamed in the order they finished
        assert all(verify(f["runs"][n]) is True for n in f["runs"])
        assert all(f["runs"][n].attrs["index"] == int(n) for n in f["runs"])


def test_a_newer_version_is_refused_naming_file_and_versions(pipeline_file, hoverfly_case,
                                                            tmp_path, capsys):
    path = tmp_path / "new.h5"
    shutil.copyfile(pipeline_file[0], path)
    with h5py.File(path, "r+") as f:
        _set_version(f, "3.0")
    message = (f"{path}: results file format version 3.0 is newer than this derivs "
               r"\(.*\) reads \(up to 2.0\)")
    with pytest.raises(ConfigError, match=message):
        open_results(path)
    assert derivs_main(["report", str(path), "--out", str(tmp_path / "rep"),
                        "--no-figures"]) == 2
    assert "format version 3.0 is newer" in capsys.readouterr().err
    dcase = derivs_case(hoverfly_case)
    with pytest.raises(StoreMismatchError, match="format version 3.0 is newer"):
        run_pipeline(dcase, AnalyticAero(dcase.case), path, log=lambda _: None)
    with h5py.File(path, "r") as f:  # left as it was
        assert f.attrs["format_version"] == "3.0"
