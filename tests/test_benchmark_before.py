"""``benchmarks/converged_beat.py --before REF``: the solver of another git
revision unpacked as the package ``flapcfd_before``, importable beside
today's and apart from it."""

from __future__ import annotations

import subprocess
import sys
import tempfile

import pytest

import flapcfd.solver.flow


@pytest.fixture
def converged_beat(repo_root):
    if subprocess.run(["git", "-C", str(repo_root), "rev-parse", "HEAD"],
                      capture_output=True).returncode:
        pytest.skip("not a git checkout")
    sys.path.insert(0, str(repo_root / "benchmarks"))
    try:
        import converged_beat
    finally:
        sys.path.pop(0)
    return converged_beat


def test_before_package_is_another_revisions_solver_beside_todays(converged_beat, repo_root,
                                                                  tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = list(sys.path)
    try:
        pkg = converged_beat.before_package("HEAD", repo_root)
        import flapcfd_before.mesh.grid
        import flapcfd_before.solver.flow

        assert pkg.__name__ == "flapcfd_before"
        sha = subprocess.run(["git", "-C", str(repo_root), "rev-parse", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        root = tmp_path / f"flapcfd-before-{sha[:12]}" / "src" / "flapcfd_before"
        assert flapcfd_before.solver.flow.__file__ == str(root / "solver" / "flow.py")
        assert flapcfd_before.solver.flow.FlowSolver is not flapcfd.solver.flow.FlowSolver
        assert (flapcfd_before.mesh.grid.grids_dir() / "levels.toml").is_file()
        for f in root.rglob("*.py"):  # no import of today's package is left
            text = f.read_text()
            assert "from flapcfd." not in text and "import flapcfd." not in text, f
        # a second call takes the unpacked copy as it is
        assert converged_beat.before_package("HEAD", repo_root) is pkg
        with pytest.raises(SystemExit, match="no-such-revision"):
            converged_beat.before_package("no-such-revision", repo_root)
    finally:
        sys.path[:] = path
        for name in [m for m in sys.modules if m.split(".")[0] == "flapcfd_before"]:
            del sys.modules[name]
