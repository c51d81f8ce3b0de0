"""Case files: the docs/method.md §2 reference quantities and clear errors."""

import pytest

from flapcfd.case import case_from_text, load_case
from flapcfd.config import ConfigError


def test_reference_quantities_match_spec(hoverfly_case):
    r = hoverfly_case.ref
    assert r.U == pytest.approx(2.702, abs=5e-4)
    assert r.Re == pytest.approx(396, abs=1)
    assert r.t_w == pytest.approx(6.25e-3)
    assert r.tau_c == pytest.approx(7.676, abs=5e-4)
    assert r.m_plus == pytest.approx(64.24, abs=5e-3)
    assert r.Iy_plus == pytest.approx(11.65, abs=5e-3)
    assert r.g_plus == pytest.approx(0.0227, abs=5e-5)
    assert r.W_plus == pytest.approx(1.46, abs=5e-3)
    assert r.Iy == pytest.approx(1.84e-10, rel=2e-3)
    assert r.r_hinge[0] == pytest.approx(0.113, abs=1e-3)
    assert r.r_hinge[2] == pytest.approx(-0.641, abs=1e-3)


def _edit(text, old, new):
    assert old in text
    return text.replace(old, new)


@pytest.fixture
def text(repo_root):
    return (repo_root / "cases" / "hoverfly.toml").read_text()


@pytest.mark.parametrize(
    "old,new,match",
    [
        ("mass_mg = 27.3", "mass_mg = 27.3\nmas_mg = 1.0", r"unknown key insect\.mas_mg"),
        ("mass_mg = 27.3\n", "", r"missing key insect\.mass_mg"),
        ("mass_mg = 27.3", 'mass_mg = "heavy"', r"insect\.mass_mg = 'heavy': expected a number"),
        ("mass_mg = 27.3", "mass_mg = -1.0", r"insect\.mass_mg = -1\.0 is out of range"),
        ("alpha_d_deg = 33.0", "alpha_d_deg = 95.0", r"kinematics\.alpha_d_deg"),
        ('planform = "beta"', 'planform = "elliptic"', r"wing\.planform = 'elliptic'"),
        ("[cfd]", "[cfdd]", r"unknown table or key \[cfdd\]"),
        ("mean_chord_mm = 2.2", "mean_chord_mm = 3.0", r"insect\.mean_chord_mm"),
        ("Ib_kg_m2 = 2.4e-10", "Ib_kg_m2 = 1e-11", r"insect\.Ib_kg_m2"),
    ],
)
def test_bad_input_names_file_and_key(text, old, new, match):
    with pytest.raises(ConfigError, match=match) as err:
        case_from_text(_edit(text, old, new), "bad.toml")
    assert str(err.value).startswith("bad.toml")


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="nothere.toml: file not found"):
        load_case(tmp_path / "nothere.toml")
    p = tmp_path / "broken.toml"
    p.write_text("[insect\nmass = 1")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_case(p)


def test_resolved_text_round_trips_with_defaults(hoverfly_case):
    again = case_from_text(hoverfly_case.resolved_text(), "resolved")
    assert again.tables == hoverfly_case.tables
    assert "delta_alpha2_deg = 0.0" in hoverfly_case.resolved_text()


def test_with_values_validates(hoverfly_case):
    c = hoverfly_case.with_values(controls={"delta_alpha1_deg": 2.0})
    assert c["controls"]["delta_alpha1_deg"] == 2.0
    with pytest.raises(ConfigError, match=r"kinematics\.alpha_d_deg with the controls gives -25"):
        hoverfly_case.with_values(controls={"delta_alpha2_deg": -58.0})


def test_a_case_extends_another(repo_root, hoverfly_case):
    """cases/hoverfly-3point.toml: hoverfly.toml's tables, its own [case] and
    [series]; the resolved text stands alone."""
    variant = load_case(repo_root / "cases" / "hoverfly-3point.toml")
    assert variant.name == "hoverfly-3point"
    assert variant["case"]["extends"] == "hoverfly.toml"
    for t, v in hoverfly_case.tables.items():
        if t not in ("case", "series"):
            assert variant[t] == v, t
    assert variant["series"]["fit_order"] == 1
    assert variant["series"]["w_plus"] == [-0.1, 0.1]
    again = case_from_text(variant.resolved_text(), "/nowhere/resolved.toml")
    assert "extends" not in variant.resolved_text()
    assert {t: v for t, v in again.tables.items() if t != "case"} == {
        t: v for t, v in variant.tables.items() if t != "case"}


def test_extends_errors_name_both_files(tmp_path, text):
    (tmp_path / "base.toml").write_text(_edit(text, "mass_mg = 27.3", "mass_mg = -1.0"))
    child = tmp_path / "child.toml"
    child.write_text('[case]\nname = "child"\nextends = "base.toml"\n')
    with pytest.raises(ConfigError, match=r"child\.toml: case\.extends = 'base\.toml': .*"
                                          r"base\.toml: insect\.mass_mg = -1\.0"):
        load_case(child)
    child.write_text('[case]\nname = "child"\nextends = "missing.toml"\n')
    with pytest.raises(ConfigError, match=r"child\.toml: case\.extends = 'missing\.toml': "
                                          r".*missing\.toml: file not found"):
        load_case(child)
    child.write_text('[case]\nname = "child"\nextends = "child.toml"\n')
    with pytest.raises(ConfigError, match="leads back to itself"):
        load_case(child)


def test_sheet_lines_reaches_the_solver_and_leaves_old_signatures_alone(hoverfly_case):
    """[cfd] sheet_lines is a case key: it sets the solver's option, and at
    its default (off) it stays out of the physics signature, so run stores
    and checkpoints written before the key existed stay valid."""
    from flapcfd.case import physics_signature
    from flapcfd.solver.flow import SolverSettings

    assert SolverSettings.from_case(hoverfly_case).sheet_lines is False
    assert "sheet_lines" not in physics_signature(hoverfly_case)["cfd"]
    on = hoverfly_case.with_values(cfd={"sheet_lines": True})
    assert SolverSettings.from_case(on).sheet_lines is True
    assert physics_signature(on)["cfd"]["sheet_lines"] is True


def test_relaxation_keys_reach_the_solver_and_leave_old_signatures_alone(hoverfly_case):
    """[cfd] relaxation and line_refactor set the solver's options; at their
    defaults (LU-SGS, as before the keys existed) they stay out of the
    physics signature; a relaxation the case files do not offer is refused
    naming the key."""
    from flapcfd.case import physics_signature
    from flapcfd.solver.flow import SolverSettings

    st = SolverSettings.from_case(hoverfly_case)
    assert (st.relaxation, st.line_refactor) == ("lusgs", 0)
    cfd = physics_signature(hoverfly_case)["cfd"]
    assert "relaxation" not in cfd and "line_refactor" not in cfd
    on = hoverfly_case.with_values(cfd={"relaxation": "iline", "line_refactor": 4})
    st = SolverSettings.from_case(on)
    assert (st.relaxation, st.line_refactor) == ("iline", 4)
    assert physics_signature(on)["cfd"]["relaxation"] == "iline"
    with pytest.raises(ConfigError, match="relaxation"):
        hoverfly_case.with_values(cfd={"relaxation": "gmres"})
    with pytest.raises(ConfigError, match="line_refactor"):
        hoverfly_case.with_values(cfd={"line_refactor": -1})


def test_sheet_rows_reaches_the_solver_and_leaves_old_signatures_alone(hoverfly_case):
    """[cfd] sheet_rows sets the solver's option; at its default (1, the
    cut row alone, as before the key existed) it stays out of the physics
    signature; out of range it is refused naming the key."""
    from flapcfd.case import physics_signature
    from flapcfd.solver.flow import SolverSettings

    assert SolverSettings.from_case(hoverfly_case).sheet_rows == 1
    assert "sheet_rows" not in physics_signature(hoverfly_case)["cfd"]
    on = hoverfly_case.with_values(cfd={"sheet_lines": True, "sheet_rows": 3})
    assert SolverSettings.from_case(on).sheet_rows == 3
    assert physics_signature(on)["cfd"]["sheet_rows"] == 3
    with pytest.raises(ConfigError, match="sheet_rows"):
        hoverfly_case.with_values(cfd={"sheet_rows": 0})
    with pytest.raises(ValueError, match="sheet_rows must be >= 1"):
        SolverSettings(sheet_rows=0)


def test_stored_signatures_match_with_or_without_keys_at_their_defaults(hoverfly_case):
    """A signature stored before the multigrid keys existed (no mg_* keys)
    and one stored while they were spelled out at their defaults both match
    today's: normalized_signature drops SIGNATURE_DEFAULTS keys at their
    value; a key off its default still tells the flows apart."""
    from flapcfd.case import SIGNATURE_DEFAULTS, normalized_signature, physics_signature

    today = physics_signature(hoverfly_case)
    assert "multigrid_levels" not in today["cfd"]
    spelled = {t: dict(v) for t, v in today.items()}
    for (t, k), v in SIGNATURE_DEFAULTS.items():
        spelled.setdefault(t, {})[k] = v
    assert normalized_signature(spelled) == today
    assert normalized_signature(today) == today
    fas = physics_signature(hoverfly_case.with_values(cfd={"multigrid_levels": 4}))
    assert fas != today and fas["cfd"]["multigrid_levels"] == 4
