"""The validation module's pieces (tools.validation); the studies
themselves run the real solver and are run by hand (docs/validation.md)."""

import math

import numpy as np
import pytest

import flapcfd.solver.run
from fakes import fake_factory
from flapcfd.convergence import richardson
from flapcfd.wing.loads import revolving_lift_drag
from tools import markdown
from tools import validation as V
from flapcfd.wing.kinematics import RevolvingWing


def test_richardson_recovers_order_and_limit():
    f = [1.0 + 0.3 * h**2 for h in (1.5**2, 1.5, 1.0)]
    p, f0 = richardson(f, 1.5)
    assert p == pytest.approx(2.0, rel=1e-12) and f0 == pytest.approx(1.0, rel=1e-12)
    assert richardson([1.0, 1.2, 1.1], 1.5) is None  # oscillating
    assert richardson([1.0, 1.1, 1.3], 1.5) is None  # diverging


@pytest.mark.parametrize("order", [1.0, 1.5, 2.0, 3.0])
def test_richardson_with_two_ratios(order):
    """smoke -> coarse -> medium refine by about 2.04 and 1.5: the order and
    the limit of f = 1 + 0.3 h^p come back from the two ratios."""
    h = (2.04 * 1.5, 1.5, 1.0)
    f = [1.0 + 0.3 * x**order for x in h]
    p, f0 = richardson(f, (2.04, 1.5))
    assert p == pytest.approx(order, rel=1e-9) and f0 == pytest.approx(1.0, rel=1e-9)
    assert richardson([1.0, 1.2, 1.1], (2.04, 1.5)) is None
    # changes that fall by less than the order-0 limit (ln r1 / ln r2) match no order
    assert richardson([1.0, 1.1, 1.16], (2.04, 1.5)) is None


def test_dickinson_fit_values():
    CL, CD = V.dickinson_fit(np.radians([45.0]))
    assert CL[0] == pytest.approx(0.225 + 1.58 * math.sin(math.radians(2.13 * 45 - 7.2)))
    assert CD[0] == pytest.approx(1.92 - 1.55 * math.cos(math.radians(2.04 * 45 - 9.82)))


def test_lift_and_drag_of_a_revolving_wing():
    r2, area = 2.44, 4.2
    m = RevolvingWing(alpha=math.radians(30.0), r2=r2, ramp_time=1.0)
    t = np.array([2.0, 5.0, 9.0])
    fr = m.frame(t)
    # direction of motion of the r2 section by finite differences in body axes
    h = 1e-6
    pos = [np.einsum("nij,j->ni", m.frame(t + s).R_bw, [0.0, r2, 0.0]) for s in (-h, h)]
    e = (pos[1] - pos[0]) / (2 * h)
    e[:, 2] = 0.0
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    L, D = np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.7, 0.9])
    F_b = -D[:, None] * e + L[:, None] * np.array([0.0, 0.0, -1.0]) + 0.3 * np.cross(
        e, [0.0, 0.0, 1.0])  # plus a radial component, neither lift nor drag
    F_w = np.einsum("nji,nj->ni", fr.R_bw, F_b)
    CL, CD = revolving_lift_drag(m, t, F_w, area, r2)
    np.testing.assert_allclose(CL, L / (0.5 * area), rtol=1e-12)
    np.testing.assert_allclose(CD, D / (0.5 * area), rtol=1e-6)


def test_update_section_replaces_only_its_own_block(tmp_path):
    doc = tmp_path / "v.md"
    markdown.update_section(doc, "hover", "## Hover\n\nfirst", V._HEADER)
    markdown.update_section(doc, "revolving", "## Revolving\n\nR", V._HEADER)
    text = doc.read_text() + "\nhand-written notes\n"
    doc.write_text(text)
    markdown.update_section(doc, "hover", "## Hover\n\nsecond", V._HEADER)
    text = doc.read_text()
    assert text.startswith("# Validation") and "second" in text and "first" not in text
    assert text.index("Hover") < text.index("Revolving") < text.index("hand-written notes")
    assert text.count("<!-- BEGIN hover -->") == 1


def test_hover_study_tables_and_figures_on_the_fake(hoverfly_case, tmp_path, monkeypatch):
    monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory())
    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 8, "max_cycles": 4})
    runs = V.hover_study(case, ["smoke", "coarse", "medium"], tmp_path, progress=None)
    assert [r.cycles for r in runs] == [4, 4, 4]
    again = V.hover_study(case, ["smoke"], tmp_path, progress=None)  # reused, not rerun
    np.testing.assert_array_equal(again[0].result.CV, runs[0].result.CV)
    prod = {"command": "cmd", "date": "2026-12-16", "machine": "here"}
    assert "| smoke |" in V.hover_markdown(again, case.ref.W_plus, [], prod, tmp_path)
    figs = V._plot_hover(runs, case.ref.W_plus, tmp_path / "fig")
    for f in figs:
        assert f.is_file() and f.stat().st_size < 300_000
    md = V.hover_markdown(runs, case.ref.W_plus, figs, prod, tmp_path)
    assert md.count("| smoke | 6×7×5 | 120 | 8 | 4 |") == 1
    assert "changes do not decrease monotonically" in md  # identical fake results
    assert "](fig/hover-time-courses.png)" in md


def test_a_section_renders_again_from_its_kept_numbers(hoverfly_case, tmp_path, monkeypatch):
    """The page writer keeps the numbers beside the page; rendering from them
    (no runs) gives the same section."""
    monkeypatch.setattr(flapcfd.solver.run, "make_setup", fake_factory())
    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 8, "max_cycles": 3})
    runs = V.hover_study(case, ["smoke", "coarse"], tmp_path / "runs", progress=None)
    prod = {"command": "cmd", "date": "2026-12-16", "machine": "here"}
    data = V.hover_data(runs, case.ref.W_plus, prod)
    doc = tmp_path / "docs" / "validation.md"
    text = V.hover_markdown(runs, case.ref.W_plus, [], prod, doc.parent)
    kept = markdown.write_section(doc, "hover", text, data, V._HEADER)
    assert kept == tmp_path / "docs" / "data" / "validation.hover.json"
    back = markdown.section_data(doc, "hover")
    again = V.hover_runs(back)
    assert V.hover_markdown(again, back["W_plus"], [], back["produced"], doc.parent) == text
    with pytest.raises(FileNotFoundError, match="run the study"):
        markdown.section_data(doc, "revolving-coarse")
