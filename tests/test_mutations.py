"""Issue 15, property test: randomly mutated case files and derivative sets
(a fixed seed, a few hundred of each) given to the loaders give either a
clean :class:`~flapcfd.config.ConfigError` that names the file, or a valid
object whose numbers are all finite -- never another exception, never an
accepted NaN."""

import math
import random
import re

import numpy as np
import pytest

from derivs.case import load_derivs_case
from derivs.linear import analyze
from derivs.resultsfile import load_derivative_set
from flapcfd.case import load_case
from flapcfd.config import ConfigError

N_CASES = 300
VALUES = ["0", "-1", "1", "1e308", "-1e308", "1e-308", "nan", "inf", "-inf", "+inf",
          "\"text\"", "true", "[1, 2]", "{ a = 1 }", "1000000000000000000000000000000",
          "9" * 40, "1e3", "0.0", "-0.0", "[]", "[[1, 2, 3]]", "\"\"", "1979-05-27",
          "0x10", "1_000", "[nan]", "\"../x.toml\""]
NOISE = [b"\x00", b"\xff\xfe", b"\x89", b"[", b"]", b"=", b"\"", b"\n[[x]]\n", b"\t",
         b"[" * 3000, b"\xe2\x82"]


def _mutate(text: str, rng: random.Random) -> bytes:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(7)
        i = rng.randrange(len(lines))
        line = lines[i]
        if kind <= 2 and "=" in line:  # another value
            key = line.split("=", 1)[0]
            lines[i] = f"{key}= {rng.choice(VALUES)}"
        elif kind == 3:
            del lines[i]
        elif kind == 4:
            lines.insert(i, line)
        elif kind == 5 and line.startswith("["):
            lines[i] = rng.choice(["[nosuch]", "[[insect]]", "[insect.x]", "[]", "[ case ]"])
        else:
            lines.insert(i, rng.choice(["extra = 1", "x.y = 2", "[fluid]",
                                        "extends = \"nosuch.toml\"", "case = \"nosuch.toml\""]))
    data = "\n".join(lines).encode()
    if rng.random() < 0.25:
        pos = rng.randrange(len(data))
        data = data[:pos] + rng.choice(NOISE) + data[pos:]
    if rng.random() < 0.05:
        data = data[: rng.randrange(len(data))]
    return data


def _finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(_finite(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


def _check(path, load, valid) -> str:
    try:
        obj = load(path)
    except ConfigError as exc:
        msg = str(exc)
        assert str(path) in msg or path.name in msg, msg
        assert "\n" not in msg.strip() or "known" in msg, msg
        return "error"
    valid(obj)
    return "valid"


def _valid_case(case) -> None:
    assert _finite(case.tables)
    ref = case.ref
    assert all(math.isfinite(getattr(ref, k)) for k in
               ("Re", "tau_c", "m_plus", "Iy_plus", "g_plus", "W_plus", "U", "Iy"))


@pytest.mark.parametrize("loader", ["case", "derivs-case"])
def test_mutated_case_files(loader, repo_root, tmp_path):
    text = (repo_root / "cases" / "hoverfly.toml").read_text()
    rng = random.Random(15 if loader == "case" else 16)
    load = load_case if loader == "case" else load_derivs_case
    valid = _valid_case if loader == "case" else (lambda d: _valid_case(d.case))
    seen = {"error": 0, "valid": 0}
    for n in range(N_CASES):
        path = tmp_path / f"case{n}.toml"
        path.write_bytes(_mutate(text, rng))
        seen[_check(path, load, valid)] += 1
    assert seen["error"] > 50 and seen["valid"] >= 5, seen


def test_mutated_derivative_sets(repo_root, tmp_path):
    text = (repo_root / "cases" / "hoverfly-published-derivatives.toml").read_text()
    rng = random.Random(17)
    analysed = 0

    def valid(dset):
        nonlocal analysed
        assert np.isfinite(dset.stability_array()).all()
        if dset.control is not None:
            assert np.isfinite(dset.control_array()).all()
        assert all(math.isfinite(getattr(dset, k)) for k in
                   ("m_plus", "Iy_plus", "g_plus", "wingbeat_frequency_hz"))
        if analysed < 8:  # the analysis of a valid set never fails either
            analyze(dset)
            analysed += 1

    seen = {"error": 0, "valid": 0}
    for n in range(N_CASES):
        path = tmp_path / f"set{n}.toml"
        path.write_bytes(_mutate(text, rng))
        seen[_check(path, load_derivative_set, valid)] += 1
    assert seen["error"] > 50 and seen["valid"] >= 5, seen


def test_the_mutations_are_not_all_harmless():
    rng = random.Random(0)
    texts = {_mutate("[a]\nx = 1\ny = 2\n", rng) for _ in range(50)}
    assert len(texts) > 20 and any(re.search(rb"nan|inf", t) for t in texts)
