"""The examples of examples/ and the Python interface they use."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    proc = subprocess.run([sys.executable, str(script), str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "figures:" in proc.stdout
    assert list((tmp_path / "figures").glob("*.png"))


def test_the_package_offers_the_interface():
    import derivs
    from derivs import api

    for name in api.__all__:
        assert getattr(derivs, name) is getattr(api, name)
        assert name in dir(derivs)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        derivs.nothing  # noqa: B018


def test_run_study_is_derivs_run(hoverfly_case, tmp_path):
    """The function gives the command's results: same file, same numbers."""
    from derivs import load_case, run_study

    case = load_case(hoverfly_case.source)
    res = run_study(case, aero="analytic", out=tmp_path / "a.h5")
    proc = subprocess.run([sys.executable, "-m", "derivs.cli", "run", hoverfly_case.source,
                           "--aero", "analytic", "--out", str(tmp_path / "b.h5"), "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    import json

    cli = json.loads(proc.stdout)
    for name, v in res.derivatives.stability.items():
        assert cli["derivatives"]["stability"][name] == pytest.approx(v, abs=1e-12)
