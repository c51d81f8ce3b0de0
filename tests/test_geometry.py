"""Wing geometry: planform moments (docs/method.md §5), the section, clear errors."""

import numpy as np
import pytest

from flapcfd.case import case_from_text
from flapcfd.config import ConfigError
from flapcfd.wing.geometry import (
    END_CHORD,
    MOMENT_TOLERANCE,
    Planform,
    Section,
    Wing,
    beta_chord,
    beta_parameters,
    graded_breaks,
    planform_moments,
    shape_law_r1,
    stadium_arclength,
    stadium_point,
    two_sided_stretching,
)


@pytest.fixture(scope="module")
def text(repo_root):
    return (repo_root / "cases" / "hoverfly.toml").read_text()


def _with(text, old, new):
    assert old in text
    return case_from_text(text.replace(old, new), "wing.toml")


def _table_case(text, rows):
    body = ",\n".join(f"  [{r:.9f}, {le:.9f}, {te:.9f}]" for r, le, te in rows)
    return _with(text, 'planform = "beta"', f'planform = "table"\nplanform_table = [\n{body}\n]')


def _beta_rows(n=161, offset=0.0, sweep=0.0, a=0.2):
    """Rows of the hoverfly's unclosed beta planform, cosine-spaced towards both ends."""
    p, q, _ = beta_parameters(0.578)
    r = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, n))
    c = beta_chord(r, p, q)
    return [(ri, offset + sweep * ri + a * ci, offset + sweep * ri - (1 - a) * ci)
            for ri, ci in zip(r, c)]


def test_beta_parameters_are_ellingtons():
    p, q, r1 = beta_parameters(0.578)
    assert r1 == pytest.approx(0.523, abs=1e-3)
    assert p == pytest.approx(1.63, abs=0.005)
    assert q == pytest.approx(1.49, abs=0.005)
    assert 0.929 * r1**0.732 == pytest.approx(0.578, rel=1e-12)


def test_quadrature_reproduces_the_beta_functions_moments():
    p, q, _ = beta_parameters(0.578)
    m = planform_moments(lambda r: beta_chord(r, p, q), 0.0, 1.0, 1.0, graded_breaks(0.0, 1.0))
    assert m["S"] == pytest.approx(1.0, abs=1e-9)
    assert m["r1_hat"] == pytest.approx(p / (p + q), abs=1e-9)
    assert m["r2_hat"] == pytest.approx(np.sqrt(p * (p + 1) / ((p + q) * (p + q + 1))), abs=1e-9)


def test_hoverfly_planform_matches_the_case(hoverfly_case):
    pf = Planform.from_case(hoverfly_case)
    err = pf.errors()
    assert abs(err["S"]) < 1e-10  # rescaled to S exactly
    assert abs(err["cbar"]) < 1e-10
    assert 0 < abs(err["r2_hat"]) < 0.1 * MOMENT_TOLERANCE  # the closure's small effect
    assert pf.R == pytest.approx(9.3 / 2.2)


def test_beta_closure_is_smooth_and_sections_follow_the_pitch_axis(hoverfly_case):
    pf = Planform.from_case(hoverfly_case)
    y = np.linspace(0.0, pf.R, 20001)
    c = pf.chord(y)
    assert c.min() == pytest.approx(END_CHORD, rel=1e-3)
    assert c[0] == pytest.approx(c.min()) and c[-1] == pytest.approx(c.min())
    eps = 1e-7  # zero slope at both ends: the closure meets the end chord tangentially
    for end, inward in ((0.0, 1.0), (pf.R, -1.0)):
        assert abs(pf.chord(end + inward * eps) - pf.chord(end)) / eps < 0.05
    assert np.all(np.abs(np.diff(c, 2)) < 1e-3)  # no kinks on a 2e-4 c sampling
    assert np.allclose(pf.leading_edge(y), 0.2 * c)
    assert np.allclose(pf.trailing_edge(y), -0.8 * c)
    assert pf.chord(-3.0) == pytest.approx(c[0]) and pf.chord(pf.R + 3) == pytest.approx(c[-1])


def test_table_planform_unswept_keeps_every_section_on_the_pitch_axis(text):
    case = _table_case(text, _beta_rows(offset=0.7))
    pf = Planform.from_case(case)
    assert pf.kind == "table"
    assert max(abs(e) for e in pf.errors().values()) < MOMENT_TOLERANCE
    y = np.linspace(0.0, pf.R, 50)
    c = pf.chord(y)
    assert np.allclose(pf.leading_edge(y), 0.2 * c, atol=1e-12)
    assert np.allclose(pf.trailing_edge(y), -0.8 * c, atol=1e-12)


def test_table_planform_swept_keeps_its_outline(text):
    case = _table_case(text, _beta_rows(sweep=-0.3))
    pf = Planform.from_case(case)
    y = np.linspace(0.3, pf.R - 0.3, 50)
    le = pf.leading_edge(y)
    # the outline is kept (up to one chordwise shift) ...
    expected = -0.3 * y / pf.R + 0.2 * pf.chord(y)
    assert np.allclose(le - expected, (le - expected)[0], atol=1e-4)  # PCHIP of each edge
    # ... and the pitch axis lies 0.2 chord behind the leading edge on chord-weighted average
    yy = np.linspace(0.0, pf.R, 200001)
    c = pf.chord(yy)
    mean = np.trapezoid(c * (pf.leading_edge(yy) - 0.2 * c), yy) / np.trapezoid(c, yy)
    assert abs(mean) < 1e-6


@pytest.mark.parametrize(
    "rows,match",
    [
        ([(0.0, 0.1, 0.0), (0.5, 0.3, 0.5), (1.0, 0.1, 0.0)], r"row 1 .*negative or zero chord"),
        ([(0.0, 0.1, 0.0), (0.6, 0.3, -0.5), (0.5, 0.3, -0.5), (1.0, 0.1, 0.0)],
         r"increase strictly"),
        ([(0.0, 0.1, 0.0), (0.5, 0.3, -0.5), (0.9, 0.1, 0.0)], r"end at the tip"),
        ([(0.0, 0.3, -1.2), (0.5, 0.3, -1.2), (1.0, 0.3, -1.2)], r"S = .*off the case's value"),
    ],
)
def test_bad_tables_name_the_key(text, rows, match):
    with pytest.raises(ConfigError, match=r"wing\.planform_table: .*" + match) as err:
        Planform.from_case(_table_case(text, rows))
    assert str(err.value).startswith("wing.toml")


def test_thickness_larger_than_the_end_chord_is_an_error(text):
    case = _with(text, "thickness_over_chord = 0.03", "thickness_over_chord = 0.12")
    with pytest.raises(ConfigError, match=r"wing\.toml: wing\.thickness_over_chord = 0\.12 is not"):
        Wing.from_case(case)


def test_impossible_beta_planform_is_an_error(text):
    case = _with(text, "r2_over_R = 0.578", "r2_over_R = 0.45")
    with pytest.raises(ConfigError, match=r"wing\.toml: insect\.r2_over_R = 0\.45 gives no beta"):
        Planform.from_case(case)


@pytest.mark.parametrize("dr1", [-0.015, 0.0, 0.015])
def test_r1_key_sets_the_beta_planforms_first_moment_and_keeps_r2(hoverfly_case, dr1):
    """wing.r1_over_R (0: the shape law) is the planform's quadrature r̂1, up
    to the small effect of the closure onto the end chord; S, c̄ and r̂2 stay."""
    r1 = shape_law_r1(0.578) + dr1
    case = hoverfly_case.with_values(wing={"r1_over_R": r1}) if dr1 else hoverfly_case
    pf = Planform.from_case(case)
    assert pf.moments["r1_hat"] == pytest.approx(r1, abs=1.5e-3)
    assert pf.moments["r2_hat"] == pytest.approx(0.578, rel=1e-3)
    assert abs(pf.errors()["S"]) < 1e-10 and abs(pf.errors()["cbar"]) < 1e-10
    p, q, used = beta_parameters(0.578, r1 if dr1 else 0.0)
    assert used == pytest.approx(r1, rel=1e-12)
    assert p / (p + q) == pytest.approx(r1, rel=1e-12)  # the unclosed beta function's r̂1
    assert np.sqrt(p * (p + 1) / ((p + q) * (p + q + 1))) == pytest.approx(0.578, rel=1e-12)


def test_shape_law_value_given_explicitly_is_the_default_planform(hoverfly_case):
    pf0 = Planform.from_case(hoverfly_case)
    pf1 = Planform.from_case(hoverfly_case.with_values(wing={"r1_over_R": shape_law_r1(0.578)}))
    y = np.linspace(0.0, pf0.R, 57)
    np.testing.assert_allclose(pf1.chord(y), pf0.chord(y), rtol=1e-12)


@pytest.mark.parametrize("r1", [0.49, 0.578, 0.6])
def test_r1_key_without_a_closing_beta_planform_is_an_error_naming_it(text, r1):
    case = _with(text, "pitch_axis = 0.2", f"pitch_axis = 0.2\nr1_over_R = {r1}")
    with pytest.raises(ConfigError, match=rf"wing\.toml: wing\.r1_over_R = {r1:g} with "
                       r"insect\.r2_over_R = 0\.578 gives no beta-function planform .*p > 1"):
        Planform.from_case(case)


def test_r1_key_with_a_table_planform_is_an_error(text):
    rows = _beta_rows()
    body = ",\n".join(f"  [{r:.9f}, {le:.9f}, {te:.9f}]" for r, le, te in rows)
    bad = text.replace('planform = "beta"', f'planform = "table"\nr1_over_R = 0.52\n'
                       f'planform_table = [\n{body}\n]')
    with pytest.raises(ConfigError, match=r"wing\.r1_over_R = 0\.52 is given but "
                       r"wing\.planform = 'table'"):
        case_from_text(bad, "wing.toml")


def test_r1_key_at_its_default_leaves_the_physics_signature_as_before(hoverfly_case):
    """Results files and checkpoints written before the key existed keep
    their signature: the key enters it only when set."""
    from flapcfd.case import physics_signature

    assert "r1_over_R" not in physics_signature(hoverfly_case)["wing"]
    moved = hoverfly_case.with_values(wing={"r1_over_R": 0.51})
    assert physics_signature(moved)["wing"]["r1_over_R"] == 0.51


def test_stadium_arclength_inverts_stadium_point():
    s = np.linspace(0.0, np.pi * 0.02 + 2 * 0.4, 501)
    x, z = stadium_point(0.4, 0.02, s)
    assert np.all(z <= 0)
    assert np.allclose(stadium_arclength(0.4, 0.02, x, z), s, atol=1e-13)
    assert np.allclose(np.hypot(np.diff(x), np.diff(z)), np.diff(s), rtol=1e-3)


def test_two_sided_stretching_has_the_end_spacing():
    s = two_sided_stretching(30, 0.004, 1.2)
    assert s[0] == 0 and s[-1] == 1.2
    d = np.diff(s)
    assert d[0] == pytest.approx(0.004, rel=1e-9) and d[-1] == pytest.approx(0.004, rel=1e-9)
    assert np.all(d > 0) and d.max() > 10 * d[0]
    with pytest.raises(ValueError, match="does not fit"):
        two_sided_stretching(30, 0.05, 1.2)


def test_section_outline_is_the_o_curve_of_architecture_md():
    sec = Section(0.03)
    m = 20
    frac = sec.wall_fractions(m, 0.004)
    x, z = sec.outline(frac, chord=1.2, x_mid=-0.36, rho=sec.radius)
    assert len(x) == 2 * m + 1
    assert (x[0], z[0]) == (x[-1], z[-1]) == pytest.approx((-0.96, 0.0))  # TE, repeated
    assert (x[m], z[m]) == pytest.approx((0.24, 0.0))  # LE
    assert np.all(z[1:m] < 0) and np.all(z[m + 1 : -1] > 0)  # lower side first
    assert np.allclose(x, x[::-1]) and np.allclose(z, -z[::-1])
    assert np.allclose(sec.distance(x, z, 1.2, -0.36, sec.radius), 0.0, atol=1e-14)
    gap = np.hypot(np.diff(x), np.diff(z))
    scale = sec.perimeter_half(1.2, sec.radius) / sec.perimeter_half(1.0, sec.radius)
    assert gap[0] == pytest.approx(0.004 * scale, rel=0.01)  # the edge spacing, scaled
    assert gap[0] < gap[m // 2] / 5 and gap[m - 1] < gap[m // 2] / 5


def test_sheet_outline_has_coincident_sides():
    sec = Section(0.03)
    frac = sec.wall_fractions(12, 0.01)
    x, z = sec.outline(frac, chord=0.1, x_mid=-0.03, rho=0.0)
    assert np.array_equal(x, x[::-1]) and np.array_equal(np.abs(z), np.zeros_like(z))
    assert x.min() == pytest.approx(-0.08) and x.max() == pytest.approx(0.02)


def test_thickness_closes_at_root_and_tip(hoverfly_case):
    wing = Wing.from_case(hoverfly_case)
    h = wing.section.radius
    R = wing.planform.R
    y = np.array([-1.0, 0.0, 0.5 * h, h, 2.0, R - h, R - 0.5 * h, R, R + 1])
    assert wing.half_thickness(y) == pytest.approx(
        [0, 0, h * np.sqrt(0.75), h, h, h, h * np.sqrt(0.75), 0, 0]
    )
