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
    assert f"| αd (deg) | {e_a['alpha_d_deg']:.3f} | {e_q['alpha_d_deg']:.3f} | 33 |" in text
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


def test_the_section_and_figure_render_again_from_the_kept_numbers(files, tmp_path, capsys):
    """The command line keeps the numbers beside the page; ``--from-json``
    renders the same section and figure from them, with the results files
    gone."""
    from tools import markdown
    from tools.qs_compare import comparison_data, comparison_markdown

    qs, other = files
    q, a = tmp_path / "qs.h5", tmp_path / "analytic.h5"
    q.write_bytes(qs.out.read_bytes())
    a.write_bytes(other.out.read_bytes())
    doc, fig = tmp_path / "docs" / "qs.md", tmp_path / "docs" / "figures" / "f.png"
    assert main([str(q), str(a), "--doc", str(doc), "--figure", str(fig)]) == 0
    written, drawn = doc.read_text(), fig.read_bytes()
    assert "](figures/f.png)" in written
    assert markdown.data_path(doc, "qs-vs-cfd") == tmp_path / "docs" / "data" / "qs.qs-vs-cfd.json"
    expected = comparison_section(q, a, figure=tmp_path / "g.png", figure_link="figures/f.png")
    assert f"<!-- BEGIN qs-vs-cfd -->\n{expected}\n<!-- END qs-vs-cfd -->" in written
    assert comparison_markdown(comparison_data(q, a)) == comparison_section(q, a)
    q.unlink()
    a.unlink()
    fig.unlink()
    kept = markdown.section_data(doc, "qs-vs-cfd")
    assert comparison_markdown(kept, figure=tmp_path / "h.png",
                               figure_link="figures/f.png") == expected
    doc.write_text("# QS\n")
    assert main(["--from-json", "--doc", str(doc), "--figure", str(fig)]) == 0
    assert "numbers kept in" in capsys.readouterr().out
    assert doc.read_text() == "# QS\n\n" + written[written.index("<!-- BEGIN"):]
    assert fig.read_bytes() == drawn  # the time courses were kept exactly


def test_command_line_needs_two_files_or_from_json(files, tmp_path, capsys):
    qs, other = files
    doc = tmp_path / "qs.md"
    with pytest.raises(SystemExit) as e:
        main([str(qs.out), "--doc", str(doc)])
    assert e.value.code == 2
    assert "give the two results files" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--from-json", str(qs.out), "--doc", str(doc)])
    assert "drop QS" in capsys.readouterr().err
    assert main(["--from-json", "--doc", str(doc), "--figure", ""]) == 2
    assert "no numbers kept for section 'qs-vs-cfd'" in capsys.readouterr().err
