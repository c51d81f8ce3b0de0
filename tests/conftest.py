"""Shared test set-up: numba's on-disk cache inside the repository, so that
compiled kernels are reused across test runs (CI compiles once per run), and
the repository root on the path for the page writers of ``tools/``."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the page writers in tools/ (not installed)
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def hoverfly_case():
    from flapcfd.case import load_case

    return load_case(ROOT / "cases" / "hoverfly.toml")


@pytest.fixture
def case_file(tmp_path, repo_root):
    """The hoverfly case file on level smoke with 8 steps per cycle (for the
    fake solver of fakes.py), written into the test's folder."""
    text = (repo_root / "cases" / "hoverfly.toml").read_text()
    path = tmp_path / "hover.toml"
    path.write_text(text.replace('level = "coarse"', 'level = "smoke"\nsteps_per_cycle = 8'))
    return path
