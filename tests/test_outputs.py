"""Issue 15, classes 2 and 3: an output path holding a file of another kind
is refused unless ``--force``; every option and output path is checked
before a file is created; a file a failed command created before its first
result is removed, so the corrected command is not blocked by it."""

import h5py
import pytest
from fakes import fake_factory

import flapcfd.solver.run
from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.cli import main as derivs_main
from derivs.pipeline import run_pipeline
from flapcfd.cli import main as flapcfd_main
from flapcfd.config import ConfigError
from flapcfd.io.h5 import check_output


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory())


@pytest.fixture
def results(tmp_path, case_file):
    out = tmp_path / "results.h5"
    assert derivs_main(["run", str(case_file), "--aero", "analytic", "--out", str(out)]) == 0
    return out


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1
    return err


def test_flapcfd_run_refuses_files_of_another_kind(case_file, tmp_path, results, fake, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    for target in (notes, results):
        before = target.read_bytes()
        capsys.readouterr()
        assert flapcfd_main(["run", str(case_file), "--cycles", "1", "--out", str(target),
                             "--quiet"]) == 2
        err = _error(capsys)
        assert str(target) in err and "--force" in err
        assert target.read_bytes() == before
    # a run file of its own kind is replaced as documented; --force replaces the others
    assert flapcfd_main(["run", str(case_file), "--cycles", "1", "--out", str(notes),
                         "--quiet", "--force"]) == 0
    assert h5py.is_hdf5(notes)
    assert flapcfd_main(["run", str(case_file), "--cycles", "1", "--out", str(notes),
                         "--quiet"]) == 0


def test_analyze_refuses_a_pipelines_file_and_other_kinds(results, tmp_path, capsys):
    before = results.read_bytes()
    capsys.readouterr()
    assert derivs_main(["analyze", str(results), "--out", str(tmp_path / "copy.h5")]) == 0
    assert derivs_main(["analyze", str(tmp_path / "copy.h5"), "--out", str(results)]) == 2
    err = _error(capsys)
    assert "pipeline's results file" in err and "runs" in err and "--force" in err
    assert results.read_bytes() == before
    notes = tmp_path / "notes.txt"
    notes.write_text("x\n")
    assert derivs_main(["analyze", str(results), "--out", str(notes)]) == 2
    assert "not an HDF5 file" in _error(capsys) and notes.read_text() == "x\n"
    # an analyze file of its own kind is replaced; --force replaces the rest
    assert derivs_main(["analyze", str(results), "--out", str(tmp_path / "copy.h5")]) == 0
    assert derivs_main(["analyze", str(results), "--out", str(notes), "--force"]) == 0
    assert h5py.is_hdf5(notes)


def test_derivs_run_refuses_another_kind_unless_forced(case_file, tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("x\n")
    argv = ["run", str(case_file), "--aero", "analytic", "--out", str(notes)]
    assert derivs_main(argv) == 2
    assert "not an HDF5 file" in _error(capsys) and notes.read_text() == "x\n"
    assert derivs_main([*argv, "--force"]) == 0
    assert h5py.is_hdf5(notes)


@pytest.mark.parametrize("where", ["under-a-file", "proc", "sys", "folder"])
def test_bad_output_paths_are_refused_before_anything_runs(where, case_file, tmp_path, fake,
                                                           capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    (tmp_path / "dir").mkdir()
    out = {"under-a-file": blocker / "r.h5", "proc": "/proc/r.h5", "sys": "/sys/r.h5",
           "folder": tmp_path / "dir"}[where]
    assert flapcfd_main(["run", str(case_file), "--out", str(out), "--quiet"]) == 2
    assert str(out) in _error(capsys)
    assert derivs_main(["run", str(case_file), "--aero", "analytic", "--out", str(out)]) == 2
    _error(capsys)
    assert derivs_main(["analyze", str(case_file.parent / "none.toml")]) == 2


def test_report_out_that_is_a_file(results, tmp_path, capsys):
    target = tmp_path / "report.md"
    target.write_text("x")
    assert derivs_main(["report", str(results), "--out", str(target), "--no-figures"]) == 2
    assert "not a folder" in _error(capsys) and target.read_text() == "x"


def test_restart_with_initial_flow_is_an_option_error(case_file, tmp_path, fake, capsys):
    out = tmp_path / "r.h5"
    assert flapcfd_main(["run", str(case_file), "--cycles", "1", "--out", str(out),
                         "--quiet"]) == 0
    assert flapcfd_main(["run", str(case_file), "--restart", str(out), "--initial-flow",
                         str(out)]) == 2
    assert "exclude each other" in _error(capsys)


def test_check_output_allows_its_own_kind(results, tmp_path):
    assert check_output(results, "derivs-results") == results
    with pytest.raises(ConfigError, match="another kind .format = 'derivs-results'"):
        check_output(results, "flapcfd-run")
    assert check_output(tmp_path / "new" / "deeper" / "r.h5", "flapcfd-run")


def test_a_typo_leaves_no_debris(case_file, tmp_path, capsys):
    out = tmp_path / "r.h5"
    assert derivs_main(["run", str(case_file), "--level", "nosuch", "--out", str(out)]) == 2
    err = _error(capsys)
    assert "--level nosuch" in err and "unknown grid level" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hover.toml"]


def test_a_pipeline_failing_before_its_first_result_removes_its_file(hoverfly_case, tmp_path,
                                                                    case_file, capsys):
    class Broken(AnalyticAero):
        def evaluate(self, point, restart=None, progress=None, threads=0, target=None):
            raise ConfigError("the first evaluation fails")

    out = tmp_path / "r.h5"
    dcase = derivs_case(hoverfly_case)
    with pytest.raises(ConfigError, match="first evaluation"):
        run_pipeline(dcase, Broken(dcase.case), out, log=lambda _: None)
    assert not out.exists() and not (tmp_path / "r.h5.lock").exists()
    # the corrected command is not blocked
    assert derivs_main(["run", str(case_file), "--aero", "analytic", "--out", str(out)]) == 0


def test_flapcfd_grid_refuses_before_building(case_file, tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("x\n")
    assert flapcfd_main(["grid", str(case_file), "--out", str(notes)]) == 2
    assert "not an HDF5 file" in _error(capsys) and notes.read_text() == "x\n"
    assert flapcfd_main(["grid", str(case_file), "--level", "nosuch"]) == 2
    assert "unknown grid level 'nosuch'" in _error(capsys)
