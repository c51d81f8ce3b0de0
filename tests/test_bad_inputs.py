"""Issue 15, class 4: no traceback for any input a user can give.

Unreadable case and derivative-set files, physically absurd values and
derived quantities, degenerate derivative sets, a full disk, a diverging
CFD evaluation and Ctrl-C inside ``derivs run``: each gives a message
naming the file and the key or option (or, for a degenerate set, an
analysis that says what it skipped)."""

import os
import resource
import signal
import subprocess
import sys

import h5py
import pytest
from fakes import fake_factory

import flapcfd.solver.run
from derivs.cli import main as derivs_main
from derivs.derivset import derivative_set_from_text
from derivs.resultsfile import load_derivative_set, open_results, read_linear, run_keys
from flapcfd.case import case_from_text, load_case
from flapcfd.config import ConfigError


@pytest.fixture(scope="module")
def hover_text(repo_root):
    return (repo_root / "cases" / "hoverfly.toml").read_text()


@pytest.fixture(scope="module")
def set_text(repo_root):
    return (repo_root / "cases" / "hoverfly-published-derivatives.toml").read_text()


@pytest.mark.parametrize("content, msg", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe binary", "not UTF-8 text .*binary"),
    ("[case]\nname = 'x'\n".encode("utf-16"), "not UTF-8 text .*UTF-16"),
    (b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deeply"),
])
def test_unreadable_files_name_the_file(content, msg, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=f"bad.toml: .*{msg}"):
        load_case(path)
    with pytest.raises(ConfigError, match=f"bad.toml: .*{msg}"):
        load_derivative_set(path)


def test_a_binary_base_case(tmp_path, hover_text):
    (tmp_path / "base.toml").write_bytes(b"\x00\xff\xfe\x01")
    path = tmp_path / "v.toml"
    path.write_text("[case]\nname = 'v'\nextends = 'base.toml'\n")
    with pytest.raises(ConfigError, match=r"v.toml: case.extends = 'base.toml': .*base.toml: "
                                          "not a TOML file"):
        load_case(path)


@pytest.mark.parametrize("old, new, key", [
    ("density_kg_m3 = 1.23", "density_kg_m3 = 1e308", r"fluid\.density_kg_m3 = 1e\+308"),
    ("gravity_m_s2 = 9.81", "gravity_m_s2 = 1e308", r"fluid\.gravity_m_s2 = 1e\+308"),
    ("Ib_kg_m2 = 2.4e-10", "Ib_kg_m2 = 1e308", r"insect\.Ib_kg_m2 = 1e\+308"),
    ("frequency_hz = 160.0", "frequency_hz = 1e308", r"kinematics\.frequency_hz = 1e\+308"),
    ("mass_mg = 27.3", "mass_mg = " + "9" * 400, r"insect\.mass_mg = 9+ is not finite"),
    # in range one by one, absurd together: the derived quantities name their inputs
    ("kinematic_viscosity_m2_s = 1.5e-5", "kinematic_viscosity_m2_s = 1e-8",
     r"Reynolds number Re = c U / nu = 5\.9\d*e\+05 is outside .* fluid\.kinematic_viscosity"),
    ("density_kg_m3 = 1.23", "density_kg_m3 = 1500.0",
     r"non-dimensional mass m\+ = 0\.05.* fluid\.density_kg_m3 = 1500\.0"),
    ("gravity_m_s2 = 9.81", "gravity_m_s2 = 99.0\ndensity_kg_m3 = 0.01",
     r"W\+ = .* is outside"),
])
def test_absurd_physical_values_name_the_key(old, new, key, hover_text):
    text = hover_text.replace(old, new)
    if "\ndensity_kg_m3 = 0.01" in new:
        text = text.replace("density_kg_m3 = 1.23\n", "")
    assert text != hover_text
    with pytest.raises(ConfigError, match=key):
        case_from_text(text, "case.toml")


@pytest.mark.parametrize("old, new, key", [
    ("m_plus = 64.24", "m_plus = 1e-308", r"insect\.m_plus = 1e-308 is out of range"),
    ("Xu = -1.28", "Xu = 1e308", r"stability\.Xu = 1e\+308 is out of range"),
    ("Za1 = -2.91", "Za1 = -1e308", r"control\.Za1 = -1e\+308 is out of range"),
])
def test_absurd_derivative_sets_name_the_key(old, new, key, set_text):
    with pytest.raises(ConfigError, match=key):
        derivative_set_from_text(set_text.replace(old, new), "set.toml")


def test_a_degenerate_set_is_analysed_as_far_as_it_goes(set_text, tmp_path, capsys):
    import re

    zero = re.sub(r"^(\w+) = -?[0-9.]+$", r"\1 = 0.0", set_text.split("[stability]")[1],
                  flags=re.MULTILINE)
    path = tmp_path / "zero.toml"
    path.write_text(set_text.split("[stability]")[0] + "[stability]" + zero)
    out = tmp_path / "zero.h5"
    assert derivs_main(["analyze", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "every stability derivative is zero" in text
    assert "every control derivative is zero" in text
    assert "controllability left out" in text and "design lqr left out" in text
    with open_results(out) as f:
        analysis = read_linear(f)
    assert analysis.controllability is None and not analysis.designs
    assert any("degenerate" in n for n in analysis.notes)


@pytest.fixture
def case_file(tmp_path, hover_text):
    path = tmp_path / "hover.toml"
    path.write_text(hover_text.replace('level = "coarse"', 'level = "smoke"\nsteps_per_cycle = 8'))
    return path


def test_a_full_disk_says_so_and_keeps_the_runs(case_file, tmp_path, repo_root):
    out = tmp_path / "r.h5"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (600_000, 600_000))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(repo_root / "src"),
                                                       os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-m", "derivs.cli", "run", str(case_file),
                           "--aero", "analytic", "--out", str(out)], capture_output=True,
                          text=True, preexec_fn=limit, env=env, cwd=tmp_path, timeout=120,
                          check=False)
    err = proc.stderr
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"derivs: error: {out}: cannot write it: a file-size limit")
    assert "finished run(s) stored in" in last and "kept" in last and "derivs run" in last
    with open_results(out) as f:  # still readable, with the runs finished before
        assert len(run_keys(f)) > 0
    assert not (tmp_path / "r.h5.tmp").exists()


@pytest.fixture
def fake(monkeypatch):
    def use(**opts):
        monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory(**opts))
    return use


def test_a_diverging_cfd_evaluation_is_a_message(case_file, tmp_path, fake, capsys):
    fake(diverge_at=3)
    out = tmp_path / "r.h5"
    assert derivs_main(["run", str(case_file), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("derivs: error: the CFD run at ") and "diverged at step 3" in err
    assert "cell" in err and "steps_per_cycle" in err
    assert not out.exists()  # nothing finished: no file that blocks the next try


def test_ctrl_c_gives_the_command_that_resumes(case_file, tmp_path, fake, capsys):
    fake(interrupt_at=12)
    out = tmp_path / "r.h5"
    assert derivs_main(["run", str(case_file), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--restart" not in err
    assert f"derivs run {case_file} --aero cfd --out {out}" in err
    assert "interrupted" in err
    with h5py.File(out.with_suffix(".runs") / next(iter(
            os.listdir(out.with_suffix(".runs")))), "r") as f:
        assert f.attrs["status"] in ("interrupted", "running")
