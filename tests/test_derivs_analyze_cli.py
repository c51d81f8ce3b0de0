"""`derivs analyze`: report, JSON, results file with provenance, figures,
re-analysis of a results file, another insect, and clear errors."""

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from derivs.cli import main
from derivs.resultsfile import VERSION
from flapcfd.io.provenance import read_stamp

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def published(repo_root):
    return repo_root / "cases" / "hoverfly-published-derivatives.toml"


@pytest.fixture(scope="module")
def other(repo_root):
    return repo_root / "cases" / "example-other-insect-derivatives.toml"


@pytest.fixture(scope="module")
def results(tmp_path_factory, published):
    """One full run with a results file and figures (the slow part, shared)."""
    folder = tmp_path_factory.mktemp("analyze")
    out = folder / "published.h5"
    assert main(["analyze", str(published), "--out", str(out)]) == 0
    return out


def _json(capsys, argv):
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_report_lists_the_published_results(capsys, published):
    assert main(["analyze", str(published)]) == 0
    text = capsys.readouterr().out
    for expected in (
        "System matrix A", "Control matrix B", "0.0744 + 0.1444i", "-0.1713", "-0.0196",
        "oscillatory", "unstable", "Eigenvectors relative to δθ", "A_nn = M⁻¹ A M",
        "B_n = M⁻¹ B", "Kalman rank",
        "2 controls: ΔΦ + Δφ̄; ΔΦ + Δα2; Δα1 + Δφ̄; Δα1 + Δα2",
        "1 control: none", "k1 = 3.7542", "k2 = 0.0577", "k3 = 1.2930", "k4 = 0.2278",
    ):
        assert expected in text, expected
    assert "wrote" not in text  # no --out, no --figures: no files


def test_results_file_and_figures(results, published):
    figures = Path(str(results.with_suffix("")) + "_figures")
    names = sorted(p.name for p in figures.iterdir())
    assert names == ["controls_closed_loop.png", "eigenvalues.png", "response_closed_loop.png",
                     "response_open_loop.png", "step_responses.png"]
    for p in figures.iterdir():
        assert p.read_bytes()[:8] == PNG
    with h5py.File(results, "r") as f:
        s = read_stamp(f)
        assert s["format"] == "derivs-results" and s["format_version"] == VERSION == "2.0"
        assert s["creator"] == "flapcfd" and s["creator_version"]
        assert s["input/derivatives"] == published.read_text()
        for name in ("linear/A", "linear/B", "linear/eigenvalues", "linear/eigenvectors",
                     "linear/modal_A", "linear/modal_B", "derivatives/stability",
                     "derivatives/control"):
            assert name in f, name
        assert list(f["derivatives/control"].attrs["units"]) == ["1/rad"] * 12
        assert f["linear/A"][1, 1] == pytest.approx(-1.26 / 64.24, rel=1e-15)
        assert f["linear/designs/Phi+phi_bar/gains"][2] == pytest.approx(1.293, abs=5e-4)


def test_json_summary(capsys, published):
    doc = _json(capsys, ["analyze", str(published), "--json"])
    for key in ("eigenvalues", "modes", "A", "B", "modal_A", "modal_B",
                "controllable_subsets", "designs"):
        assert key in doc, key
    lam = np.array(doc["eigenvalues"])
    assert np.abs(lam - [[0.074, 0.144], [0.074, -0.144], [-0.171, 0], [-0.020, 0]]).max() < 5e-4
    kinds = [(m["kind"], m["stable"]) for m in doc["modes"]]
    assert kinds == [("oscillatory", False)] * 2 + [("subsidence", True)] * 2
    assert doc["modes"][2]["time_to_half"] == pytest.approx(np.log(2) / 0.17126, rel=1e-4)
    assert doc["modes"][3]["eigenvector"]["w"]["magnitude"] > 100  # the vertical mode
    d = doc["designs"]["Phi+phi_bar"]
    assert {k: round(v, 3) for k, v in d["gains"].items()} == {
        "k1": 3.754, "k2": 0.058, "k3": 1.293, "k4": 0.228}
    assert all(re < 0 for re, _ in d["closed_loop_eigenvalues"])
    assert set(doc["designs"]) == {"Phi+phi_bar", "alpha1+phi_bar", "Phi+alpha2",
                                   "alpha1+alpha2", "placement", "lqr"}
    assert len(doc["controllable_subsets"]) == 9 and doc["files"] == []


def test_reanalysing_the_results_file(capsys, results, published):
    first = _json(capsys, ["analyze", str(published), "--json"])
    again = _json(capsys, ["analyze", str(results), "--json"])
    for key in ("A", "B", "eigenvalues", "modes", "modal_A", "modal_B", "designs",
                "controllable_subsets", "settings"):
        assert again[key] == first[key], key
    assert again["source"] == f"{results}:derivatives"


def test_other_insect(capsys, other, tmp_path):
    out = tmp_path / "other.h5"
    doc = _json(capsys, ["analyze", str(other), "--json", "--out", str(out),
                         "--figures", str(tmp_path / "figs")])
    assert doc["B"] is None and doc["designs"] == {} and doc["controllable_subsets"] is None
    assert len(doc["modes"]) == 4 and doc["modal_A"] is not None
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "eigenvalues.png", "response_open_loop.png"]
    with h5py.File(out, "r") as f:
        assert "derivatives/control" not in f and "linear/B" not in f
        assert "linear/modal_A" in f
    assert main(["analyze", str(other)]) == 0
    assert "No control derivatives." in capsys.readouterr().out


def test_errors_name_file_and_key(capsys, published, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(published.read_text().replace("Zw = -1.26", "Zw = -1.26e"))
    assert main(["analyze", str(bad)]) == 2
    assert "bad.toml: not valid TOML" in capsys.readouterr().err
    bad.write_text(published.read_text().replace("Mphibar", "Mphi_bar"))
    assert main(["analyze", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "derivs: error:" in err and "bad.toml: unknown key control.Mphi_bar" in err
    assert main(["analyze", str(tmp_path / "none.toml")]) == 2
    assert "none.toml: file not found" in capsys.readouterr().err


def test_refuses_to_overwrite_its_input(capsys, results):
    assert main(["analyze", str(results), "--out", str(results)]) == 2
    assert "is the input file" in capsys.readouterr().err


def test_console_script(published):
    script = Path(sys.executable).parent / "derivs"
    proc = subprocess.run([str(script), "analyze", str(published), "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["designs"]["Phi+phi_bar"]["gains"]["k4"] == pytest.approx(0.228, abs=5e-4)


def test_figures_flag_without_a_folder_and_the_mat_file(published, tmp_path, monkeypatch,
                                                        capsys):
    import scipy.io

    monkeypatch.chdir(tmp_path)
    assert main(["analyze", str(published), "--figures", "--mat", "m.mat"]) == 0
    out = capsys.readouterr().out
    folders = [p for p in tmp_path.iterdir() if p.is_dir() and p.name.endswith("_figures")]
    assert len(folders) == 1 and list(folders[0].glob("*.png"))
    assert "wrote m.mat" in out
    back = scipy.io.loadmat(tmp_path / "m.mat")
    assert back["A"].shape == (4, 4) and back["B"].shape == (4, 4)
    assert any(k.startswith("K_") for k in back)


def test_run_quiet_and_the_cfd_plan(hoverfly_case, tmp_path, capsys):
    from derivs.case import load_derivs_case
    from derivs.cli import _cfd_plan

    assert main(["run", hoverfly_case.source, "--aero", "analytic", "--quiet",
                 "--out", str(tmp_path / "q.h5")]) == 0
    assert capsys.readouterr().err == ""  # no progress lines
    plan = _cfd_plan(load_derivs_case(hoverfly_case.source), None)
    assert "about 32 CFD evaluations" in plan and "--aero quasi-steady" in plan
    assert "expect roughly" in plan and "resume" in plan


def test_json_summaries_say_what_they_are(published, hoverfly_case, tmp_path, capsys):
    """Both summaries carry a format name and version, the analysed
    derivatives with m+, Iy+, g+, the gain convention, and name angles by unit."""
    a = _json(capsys, ["analyze", str(published), "--json"])
    assert a["format"] == "derivs-analysis-summary" and a["format_version"] >= 2
    assert a["derivatives"]["m_plus"] == pytest.approx(64.24)
    assert a["derivatives"]["stability"]["Xu"] == pytest.approx(-1.28)
    assert "c = +K x" in a["gain_convention"]
    r = _json(capsys, ["run", hoverfly_case.source, "--aero", "analytic", "--json", "--quiet",
                       "--out", str(tmp_path / "r.h5")])
    assert r["format"] == "derivs-run-summary"
    assert {"alpha_d_deg", "alpha_u_deg", "phi_bar_deg", "Phi_deg"} <= set(r["equilibrium"])
    assert "alpha_d" not in r["equilibrium"]
    assert r["derivatives"]["g_plus"] == pytest.approx(hoverfly_case.ref.g_plus)
