"""Derivative sets: the published file, the case reference, HDF5 round trips
and a clear error for each kind of bad input."""

import shutil

import h5py
import numpy as np
import pytest

from derivs.derivset import (

    DerivativeSet,

    derivative_set_from_text,

)
from derivs.resultsfile import (
    load_derivative_set,
    read_derivative_set_h5,
    read_derivatives,
    write_derivatives,
)

from derivs.problem import CONTROL_NAMES, STABILITY_NAMES
from flapcfd.config import ConfigError
from flapcfd.io.provenance import stamp

# docs/method.md §9, in the order of STABILITY_NAMES and CONTROL_NAMES.
PUBLISHED_STABILITY = [-1.28, -0.04, 2.32, 0.01, -1.26, 0.05, -0.28, 0.0, -0.03]
PUBLISHED_CONTROL = [0, -2.06, 0.03, 0.04, -2.91, 0.03, -0.19, 0, -3.58, -3.08, 0.01, 0.53]


@pytest.fixture(scope="module")
def published_path(repo_root):
    return repo_root / "cases" / "hoverfly-published-derivatives.toml"


@pytest.fixture(scope="module")
def published(published_path):
    return load_derivative_set(published_path)


@pytest.fixture
def text(published_path):
    return published_path.read_text()


def test_published_file_holds_spec_numbers(published, published_path):
    assert list(published.stability_array()) == PUBLISHED_STABILITY
    assert list(published.control_array()) == PUBLISHED_CONTROL
    assert (published.m_plus, published.Iy_plus, published.g_plus) == (64.24, 11.65, 0.0227)
    assert published.wingbeat_frequency_hz == 160.0
    assert published.name == "hoverfly-published"
    assert published.text == published_path.read_text()
    assert published.has_control


def test_other_insect_has_no_control(repo_root):
    d = load_derivative_set(repo_root / "cases" / "example-other-insect-derivatives.toml")
    assert d.control is None and not d.has_control and d.control_array() is None
    assert d.m_plus != 64.24
    assert d.inputs() == {"derivatives": d.text}


def test_case_reference_gives_the_case_scaling(tmp_path, repo_root, text):
    shutil.copy(repo_root / "cases" / "hoverfly.toml", tmp_path / "hoverfly.toml")
    start, end = text.index("\n[insect]\n"), text.index("\n[stability]\n")
    ref_text = text[:start] + '\n[insect]\ncase = "hoverfly.toml"\n\n' + text[end:]
    path = tmp_path / "sub" / "set.toml"
    path.parent.mkdir()
    # relative to the derivative file, not to the working directory
    path.write_text(ref_text.replace('"hoverfly.toml"', '"../hoverfly.toml"'))
    d = load_derivative_set(path)
    # docs/method.md §2 reference values, to their printed digits
    assert d.m_plus == pytest.approx(64.24, abs=5e-3)
    assert d.Iy_plus == pytest.approx(11.65, abs=5e-3)
    assert d.g_plus == pytest.approx(0.0227, abs=5e-5)
    assert d.wingbeat_frequency_hz == 160.0
    assert d.case_text == (repo_root / "cases" / "hoverfly.toml").read_text()
    assert set(d.inputs()) == {"derivatives", "case"}


def test_case_reference_errors(tmp_path, text):
    start, end = text.index("\n[insect]\n"), text.index("\n[stability]\n")
    both = text[:start] + '\n[insect]\ncase = "hoverfly.toml"\nm_plus = 64.24\n\n' + text[end:]
    with pytest.raises(ConfigError, match=r"x\.toml: insect\.case and insect\.m_plus"):
        derivative_set_from_text(both, str(tmp_path / "x.toml"))
    missing = text[:start] + '\n[insect]\ncase = "nowhere.toml"\n\n' + text[end:]
    with pytest.raises(ConfigError, match=r"insect\.case = 'nowhere\.toml'.*file not found"):
        derivative_set_from_text(missing, str(tmp_path / "x.toml"))
    (tmp_path / "bad-case.toml").write_text("[case]\nname = 1\n")
    badcase = text[:start] + '\n[insect]\ncase = "bad-case.toml"\n\n' + text[end:]
    with pytest.raises(ConfigError, match=r"insect\.case = 'bad-case\.toml'.*case\.name"):
        derivative_set_from_text(badcase, str(tmp_path / "x.toml"))


def _edit(text, old, new):
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    "old,new,match",
    [
        ("Xu = -1.28", "Xu = -1.28\nXv = 1.0", r"unknown key stability\.Xv"),
        ("Zw = -1.26\n", "", r"missing key stability\.Zw"),
        ("Mq = -0.03", 'Mq = "small"', r"stability\.Mq = 'small': expected a number"),
        ("Mq = -0.03", "Mq = true", r"stability\.Mq = True: expected a number"),
        ("Mu = 2.32", "Mu = nan", r"stability\.Mu = nan is not finite"),
        ("Ma1 = 0.03", "Ma1 = inf", r"control\.Ma1 = inf is not finite"),
        ("Ma2 = 0.53\n", "", r"missing key control\.Ma2"),
        ("XPhi = 0.0", "XPhi = 0.0\nYPhi = 0.0", r"unknown key control\.YPhi"),
        ("m_plus = 64.24", "m_plus = -64.24", r"insect\.m_plus = -64\.24 is out of range"),
        ("m_plus = 64.24\n", "", r"missing key insect\.m_plus"),
        ("wingbeat_frequency_hz = 160.0", "wingbeat_frequency_hz = 0.0",
         r"insect\.wingbeat_frequency_hz = 0\.0 is out of range"),
        ("[stability]", "[stabilty]", r"unknown table or key \[stabilty\]"),
        ("[set]", "[set]\ncolour = 1", r"unknown key set\.colour"),
        ("Xu = -1.28", "Xu = = -1.28", r"not valid TOML"),
    ],
)
def test_bad_input_names_file_and_key(text, old, new, match):
    with pytest.raises(ConfigError, match=match) as err:
        derivative_set_from_text(_edit(text, old, new), "bad.toml")
    assert str(err.value).startswith("bad.toml")


def test_missing_stability_table_and_missing_file(text, tmp_path):
    start, end = text.index("\n[stability]\n"), text.index("\n[control]\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: missing table \[stability\]"):
        derivative_set_from_text(text[:start] + text[end:], "bad.toml")
    with pytest.raises(ConfigError, match=r"nothing\.toml: file not found"):
        load_derivative_set(tmp_path / "nothing.toml")


def test_constructor_checks_names():
    with pytest.raises(ConfigError, match="stability derivatives must be exactly"):
        DerivativeSet({"Xu": 1.0}, None, 1.0, 1.0, 0.0, 1.0)
    stab = dict(zip(STABILITY_NAMES, PUBLISHED_STABILITY))
    with pytest.raises(ConfigError, match="control derivatives must be exactly"):
        DerivativeSet(stab, {"XPhi": 0.0}, 1.0, 1.0, 0.0, 1.0)


def test_to_toml_round_trip(published):
    again = derivative_set_from_text(published.to_toml(), "again.toml")
    assert again.stability == published.stability
    assert again.control == published.control
    assert again.name == published.name and again.description == published.description


@pytest.mark.parametrize("with_control", [True, False])
def test_h5_round_trip(tmp_path, published, with_control):
    from dataclasses import replace

    d = published if with_control else replace(published, control=None)
    path = tmp_path / "d.h5"
    with h5py.File(path, "w") as f:
        write_derivatives(f, d)
    with h5py.File(path, "r") as f:
        g = f["derivatives"]
        assert list(g["stability"].attrs["names"]) == list(STABILITY_NAMES)
        assert list(g["stability"].attrs["units"]) == ["1"] * 9
        if with_control:
            assert list(g["control"].attrs["names"]) == list(CONTROL_NAMES)
            assert list(g["control"].attrs["units"]) == ["1/rad"] * 12
        else:
            assert "control" not in g
        back = read_derivatives(f)
    assert back.stability == d.stability
    assert back.control == d.control
    for k in ("m_plus", "Iy_plus", "g_plus", "wingbeat_frequency_hz", "name", "description"):
        assert getattr(back, k) == getattr(d, k)


def test_read_from_results_file(tmp_path, published):
    path = tmp_path / "results.h5"
    with h5py.File(path, "w") as f:
        stamp(f, "derivs-results", published.inputs())
        write_derivatives(f, published)
    d = load_derivative_set(path)  # recognised by content, not by name
    assert d.stability == published.stability and d.control == published.control
    assert d.text == published.text
    assert d.source == f"{path}:derivatives"


def test_results_file_errors(tmp_path, published):
    empty = tmp_path / "empty.h5"
    with h5py.File(empty, "w") as f:
        f.create_group("trim")
    with pytest.raises(ConfigError, match=r"empty\.h5: no 'derivatives/' group"):
        load_derivative_set(empty)
    broken = tmp_path / "broken.h5"
    with h5py.File(broken, "w") as f:
        write_derivatives(f, published)
        g = f["derivatives"]
        g["stability"][3] = np.nan
        del g.attrs["g_plus"]
        del g.attrs["sha256"]  # a set written by other means, without a checksum
    with pytest.raises(ConfigError, match=r"derivatives/stability: Xw not finite"):
        read_derivative_set_h5(broken)
    with h5py.File(broken, "a") as f:
        f["derivatives/stability"][3] = 0.01
    with pytest.raises(ConfigError, match=r"missing attribute\(s\) g_plus"):
        read_derivative_set_h5(broken)
