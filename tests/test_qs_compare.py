"""``python -m tools.qs_compare``: the quasi-steady model beside another
model's results, term by term (here the analytic stand-in plays the CFD)."""

import pytest

from derivs.aero import AnalyticAero

from derivs.problem import EvalPoint
from derivs.aero_qs import QuasiSteadyAero
from derivs.case import derivs_case
from derivs.pipeline import run_pipeline
from tools.qs_compare import comparison_section, main


@pytest.fixture(scope="module")
def files(hoverfly_case, tmp_path_factory):
    dcase = derivs_case(hoverfly_case)
    d = tmp_path_factory.mktemp("qs_compare")
    qs = run_pipeline(dcase, QuasiSteadyAero(dcase.case), d / "qs.h5", log=lambda _: None)
    other = run_pipeline(dcase, AnalyticAero(dcase.case), d / "analytic.h5", log=lambda _: None)
    return qs, other


def test_section_sets_the_two_models_side_by_side(files, hoverfly_case, tmp_path):
    qs, other = files
    fig = tmp_path / "f.png"
    text = comparison_section(qs.out, other.out, figure=fig, figure_link="f.png")
    assert fig.stat().st_size > 1000 and "![C_V, C_H, C_M" in text
    point = EvalPoint.from_case(hoverfly_case)
    q = QuasiSteadyAero(hoverfly_case).evaluate(point)
    a = AnalyticAero(hoverfly_case).evaluate(point)
    assert f"| C̄_V | {a.cycle_CV[-1]:+.4f} | {q.cycle_CV[-1]:+.4f} |" in text
    e_q, e_a = qs.equilibrium.summary(), other.equilibrium.summary()
    assert f"| αd (deg) | {e_a['alpha_d']:.3f} | {e_q['alpha_d']:.3f} | 33 |" in text
    zw_a, zw_q = other.derivatives.stability["Zw"], qs.derivatives.stability["Zw"]
    assert f"| Zw⁺ | {zw_a:+.4f} | {zw_q:+.4f} | -1.26 | {zw_q / zw_a:.2f} |" in text
    assert "| Ma2⁺ |" in text
    lam = qs.analysis.modes[0].eigenvalue
    assert f"{lam.real:+.4f} {abs(lam.imag):+.4f}i" in text


def test_command_line_writes_the_section_and_refuses_wrong_files(files, tmp_path, capsys):
    qs, other = files
    doc = tmp_path / "qs.md"
    doc.write_text("# QS\n\ntext\n")
    assert main([str(qs.out), str(other.out), "--doc", str(doc),
                 "--figure", str(tmp_path / "fig.png")]) == 0
    body = doc.read_text()
    assert body.startswith("# QS\n\ntext\n") and "<!-- BEGIN qs-vs-cfd -->" in body
    assert "](fig.png)" in body
    assert main([str(other.out), str(qs.out), "--doc", str(doc), "--figure", ""]) == 2
    assert "expected 'quasi-steady'" in capsys.readouterr().err
    assert main([str(qs.out), str(qs.out), "--doc", str(doc), "--figure", ""]) == 2
    assert "give a CFD results file" in capsys.readouterr().err
