"""The ``flapcfd run`` command, on the fake solver of fakes.py."""

import re

import h5py
import pytest

import flapcfd.solver.run
from fakes import fake_factory
from flapcfd.cli import build_parser, main
from flapcfd.io.runfile import read_record


@pytest.fixture
def fake(monkeypatch):
    def use(**opts):
        monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory(**opts))

    use()
    return use


def test_options_parse():
    a = build_parser().parse_args(
        ["run", "c.toml", "--level", "coarse", "--cycles", "3", "--out", "r.h5",
         "--fields-at", "0.25,0.5", "--fields-out", "f", "--fields-body", "--quiet",
         "--checkpoint-every", "10", "--progress-every", "5", "--initial-flow", "p.h5"])
    assert (a.level, a.cycles, a.out, a.fields_at, a.fields_out) == (
        "coarse", 3, "r.h5", [0.25, 0.5], "f")
    assert a.fields_body and a.quiet and a.checkpoint_every == 10 and a.progress_every == 5
    assert a.initial_flow == "p.h5" and a.restart is None


@pytest.mark.parametrize("argv, msg", [
    (["--fields-at", "0.5,x"], "numbers separated by commas"),
    (["--fields-at", "1.5"], r"\[0, 1\]"),
    (["--cycles", "0"], "at least 1"),
    (["--checkpoint-every", "-1"], "at least 0"),
])
def test_bad_options_are_refused(argv, msg, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "c.toml", *argv])
    assert re.search(msg, capsys.readouterr().err)


def test_run_writes_the_run_file_and_prints_progress(case_file, tmp_path, fake, capsys):
    out = tmp_path / "r.h5"
    assert main(["run", str(case_file), "--cycles", "2", "--out", str(out),
                 "--fields-at", "0.5", "--progress-every", "4"]) == 0
    text = capsys.readouterr().out
    assert text.count(" s/step") == 4 and text.count("done: mean CV") == 2
    assert "hoverfly at level smoke: 2 cycles" in text and "C_V +1." in text
    rec = read_record(out)
    assert rec.steps == 16 and rec.status == "finished" and rec.level == "smoke"
    with h5py.File(tmp_path / "r_fields.h5") as f:
        assert list(f["snapshots"]) == ["phase_0.5000"]
    assert main(["run", str(case_file), "--cycles", "3", "--restart", str(out), "--quiet"]) == 0
    assert read_record(out).steps == 24
    assert "done: mean" not in capsys.readouterr().out


def test_wrong_restart_file_is_refused(case_file, tmp_path, fake, capsys):
    out = tmp_path / "r.h5"
    assert main(["run", str(case_file), "--cycles", "1", "--out", str(out), "--quiet"]) == 0
    rc = main(["run", str(case_file), "--level", "coarse", "--restart", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "cfd.level = 'smoke' there, 'coarse' here" in err
    assert main(["run", str(case_file), "--restart", str(tmp_path / "none.h5")]) == 2
    assert "run file not found" in capsys.readouterr().err


def test_divergence_exit_status_and_message(case_file, tmp_path, fake, capsys):
    fake(diverge_at=11)
    rc = main(["run", str(case_file), "--cycles", "2", "--out", str(tmp_path / "r.h5"),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 3
    assert "run diverged at step 11 (cycle 2, step 3 of 8)" in err and "(2, 1, 3)" in err
    assert read_record(tmp_path / "r.h5").steps == 8


def test_interrupt_exit_status_and_message(case_file, tmp_path, fake, capsys):
    fake(interrupt_at=12)
    out = tmp_path / "r.h5"
    rc = main(["run", str(case_file), "--cycles", "2", "--out", str(out), "--quiet",
               "--checkpoint-every", "3"])
    err = capsys.readouterr().err
    assert rc == 130
    assert f"last checkpoint (step 9) is kept in {out}" in err
    assert f"resume with: flapcfd run {case_file} --level smoke --restart {out}" in err


def test_version_and_help_are_for_users(capsys):
    from derivs.cli import main as derivs_main

    for m, name in ((main, "flapcfd"), (derivs_main, "derivs")):
        with pytest.raises(SystemExit) as e:
            m(["--version"])
        assert e.value.code == 0 and capsys.readouterr().out.startswith(f"{name} 0.")
        with pytest.raises(SystemExit):
            m(["--help"])
        text = capsys.readouterr().out
        assert "examples:" in text and "verb subcommands" not in text
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "smoke, coarse, medium, fine, paper" in capsys.readouterr().out


def test_run_json_summary_and_cycle_one_wording(case_file, tmp_path, fake, capsys):
    import json

    assert main(["run", str(case_file), "--cycles", "1", "--out", str(tmp_path / "r.h5")]) == 0
    out = capsys.readouterr().out
    assert "periodicity is judged from cycle 2 on" in out
    assert "periodicity not judged (it needs 2 cycles)" in out and "change inf" not in out
    assert main(["run", str(case_file), "--cycles", "3", "--out", str(tmp_path / "s.h5"),
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["format"] == "flapcfd-run-summary" and s["cycles"] == 3
    assert len(s["cycle_means"]["CV"]) == 3 and s["steps_per_cycle"] == 8


def test_first_run_says_the_kernels_are_prepared(case_file, monkeypatch):
    """A solver with numba kernels gets a notice before its first step in a
    process (compiling takes minutes on a fresh machine)."""
    from flapcfd.case import load_case
    from flapcfd.solver.run import run_case

    factory = fake_factory()

    def jit_factory(*a):
        setup = factory(*a)
        setup.solver.jit = True
        return setup

    monkeypatch.setattr(flapcfd.solver.run, "_KERNELS_READY", False)
    lines = []
    run_case(load_case(case_file), cycles=1, progress=lines.append, setup_factory=jit_factory)
    assert any("preparing the solver kernels" in x and "flapcfd compile" in x for x in lines)
    lines.clear()
    run_case(load_case(case_file), cycles=1, progress=lines.append, setup_factory=jit_factory)
    assert not any("preparing the solver kernels" in x for x in lines)  # once per process
