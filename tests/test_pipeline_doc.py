"""``python -m tools.pipeline_doc``: a validation section read back from a results file."""

import re

import pytest

from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.pipeline import run_pipeline
from tools.pipeline_doc import load_summary, main, pipeline_section
from tools.markdown import update_section


@pytest.fixture(scope="module")
def results(hoverfly_case, tmp_path_factory):
    dcase = derivs_case(hoverfly_case)
    out = tmp_path_factory.mktemp("pipeline_doc") / "hoverfly-analytic.h5"
    return run_pipeline(dcase, AnalyticAero(dcase.case), out, log=lambda _: None)


def test_section_holds_the_files_numbers(results):
    text = pipeline_section(results.out, title="T", command="make run", wall_s=600.0,
                            load="1.00–2.00 (mean 1.50, 3 samples)", commit="abc1234")
    e = results.equilibrium.summary()
    assert f"| αd (deg) | {e['alpha_d_deg']:.3f} | 33 |" in text
    assert f"| φ̄ (deg) | {e['phi_bar_deg']:.3f} | 2.4 |" in text
    mu = results.derivatives.stability["Mu"]
    err = results.uncertainty.total["Mu"]
    assert f"| Mu⁺ | {mu:+.4f} ± {err:.4f} | +2.32 | {mu / 2.32:.3f} |" in text
    assert "| Zq⁺ |" in text and "| +0.00 | — |" in text
    lam = results.analysis.modes[0].eigenvalue
    e = results.uncertainty.modes[0]
    assert (f"| λ1 | {lam.real:+.4f} ± {e.error_real:.4f} "
            f"| {lam.imag:+.4f} ± {e.error_imag:.4f} |") in text
    assert "+0.0744 +0.1444i" in text  # the published derivatives' oscillatory pair
    n = results.n_evaluated
    assert f"{n} evaluations, {n} periodic" in text
    assert "wall time of the whole job 600 s (10.0 min)" in text
    assert "commit abc1234" in text and "`make run`" in text


def test_replace_section_keeps_the_rest(tmp_path):
    doc = tmp_path / "v.md"
    doc.write_text("# V\n\n<!-- BEGIN a -->\nold\n<!-- END a -->\n\ntail\n")
    update_section(doc, "a", "new\n")
    assert doc.read_text() == "# V\n\n<!-- BEGIN a -->\nnew\n<!-- END a -->\n\ntail\n"
    update_section(doc, "b", "more")
    assert doc.read_text().endswith("tail\n\n<!-- BEGIN b -->\nmore\n<!-- END b -->\n")


def test_command_line_with_load_samples(results, tmp_path, capsys):
    load = tmp_path / "load.txt"
    load.write_text(" 09:13:35 up 1:17,  0 user,  load average: 2.72, 3.42, 4.19\n"
                    " 09:14:05 up 1:18,  0 user,  load average: 3.10, 3.40, 4.10\n")
    assert load_summary(load) == "2.72–3.10 (mean 2.91, 2 samples)"
    doc = tmp_path / "validation.md"
    assert main([str(results.out), "--doc", str(doc), "--section", "pipeline-x",
                 "--command", "derivs run", "--load-samples", str(load)]) == 0
    text = doc.read_text()
    assert re.search(r"<!-- BEGIN pipeline-x -->\n## The whole pipeline with the CFD, level \?",
                     text)
    assert "load average during the job 2.72–3.10" in text
    assert "wrote section pipeline-x" in capsys.readouterr().out


def test_compare_column(results):
    text = pipeline_section(results.out, title="T", command="c",
                            compare=((results.out, "same file"),))
    mu = results.derivatives.stability["Mu"]
    assert "| same file | difference |" in text
    assert f"| {mu:+.4f} | +0.0000 |" in text
    two = pipeline_section(results.out, title="T", command="c",
                           compare=((results.out, "a"), (results.out, "b")))
    assert "| a | b |" in two and "| difference |" not in two
    assert f"| {mu:+.4f} | {mu:+.4f} |" in two


def test_pipeline_elapsed_from_the_log(tmp_path):
    from tools.pipeline_doc import pipeline_elapsed

    log = tmp_path / "run.log"
    log.write_text("[derivs] evaluation 1/~33 done: x (1.0 s, rank 1); ~32 left, elapsed "
                   "0:01:56, ~0:30:47 to go\n    [rank 0] noise elapsed 9:99:99\n"
                   "[derivs] evaluation 33/33 done: y (2.0 s, rank 1); 0 left, elapsed 0:14:50\n"
                   "[derivs] done: 33 evaluated\n")
    assert pipeline_elapsed(log) == 890.0


def test_runs_of_another_case_in_the_store_are_not_counted(hoverfly_case, repo_root, results,
                                                          tmp_path):
    """The 3-point case on a copy of the 28-point file: its section counts the
    runs it used, and says how many more the file holds."""
    from flapcfd.case import load_case

    variant = derivs_case(load_case(repo_root / "cases" / "hoverfly-3point.toml"))
    copy = tmp_path / "three.h5"
    copy.write_bytes(results.out.read_bytes())
    three = run_pipeline(variant, AnalyticAero(variant.case), copy, log=lambda _: None)
    assert three.n_evaluated == 0  # every point was in the store
    text = pipeline_section(copy, title="T", command="derivs run")
    n_used = results.n_evaluated - 14
    assert f"{n_used} evaluations, {n_used} periodic" in text
    assert "the file holds 14 more stored runs (another case's), not used" in text
    assert "series of u 2, w 2, q 2" in text and "fit order 1" in text
    # the 28-point file beside it: equilibrium, derivatives and eigenvalues
    text = pipeline_section(copy, title="T", command="derivs run",
                            compare=((results.out, "28-point"),))
    ad = f"{results.equilibrium.summary()['alpha_d_deg']:.3f}"
    assert f"| αd (deg) | {ad} | 33 | {ad} |" in text
    assert "| mode | Re λ | Im λ | kind | 28-point | published | kind |" in text
    lam = results.analysis.modes[0].eigenvalue
    z = re.escape(f"{lam.real:+.4f} {lam.imag:+.4f}i")
    assert re.search(rf"\| λ1 \| [^|]+ \| [^|]+ \| [^|]+ \| {z} \| \+0\.0744 \+0\.1444i \|",
                     text)
    assert "| derivative | this run ± error | published | ratio | beats | fit | beats < 3 % " \
           "| fit residual (RMS) | 28-point | difference |" in text
    # and the same from the numbers kept of it (the unused runs, the comparison)
    from tools.pipeline_doc import pipeline_data, pipeline_markdown

    data = pipeline_data(copy, title="T", command="derivs run",
                         compare=((results.out, "28-point"),))
    assert pipeline_markdown(_kept(tmp_path / "v.md", "three", text, data)) == text


def _kept(doc, section, text, data):
    """``data`` through the JSON that :func:`tools.markdown.write_section` keeps."""
    from tools import markdown

    markdown.write_section(doc, section, text, data)
    return markdown.section_data(doc, section)


def test_a_section_renders_again_from_its_kept_numbers(results, tmp_path, capsys):
    """The command line keeps the section's numbers beside the page;
    ``--from-json`` renders the same bytes from them, with the results files
    gone."""
    from tools import markdown
    from tools.pipeline_doc import pipeline_data, pipeline_markdown

    files = tmp_path / "results"
    files.mkdir()
    this, other = files / "this.h5", files / "other.h5"
    this.write_bytes(results.out.read_bytes())
    other.write_bytes(results.out.read_bytes())
    load, log, note = tmp_path / "load.txt", tmp_path / "run.log", tmp_path / "note.md"
    load.write_text(" 09:13:35 up 1:17,  0 user,  load average: 2.72, 3.42, 4.19\n")
    log.write_text("[derivs] evaluation 33/33 done: y (2.0 s, rank 1); 0 left, elapsed 0:14:50\n")
    note.write_text("A note.\n")
    doc = tmp_path / "docs" / "validation.md"
    doc.parent.mkdir()
    doc.write_text("# V\n\nhand-written\n")
    assert main([str(this), "--doc", str(doc), "--section", "pipeline-x", "--command", "make run",
                 "--wall-s", "900", "--pipeline-log", str(log), "--load-samples", str(load),
                 "--commit", "abc1234", "--compare", str(other), "other", "--figure",
                 "figures/a.png", "--note-file", str(note)]) == 0
    assert "numbers kept in" in capsys.readouterr().out
    written = doc.read_text()
    kept = markdown.data_path(doc, "pipeline-x")
    assert kept == tmp_path / "docs" / "data" / "validation.pipeline-x.json"
    expected = pipeline_section(this, title="The whole pipeline with the CFD, level ?",
                                command="make run", wall_s=900.0,
                                load="2.72–2.72 (mean 2.72, 1 samples)", commit="abc1234",
                                note="A note.", compare=((other, "other"),),
                                figures=("figures/a.png",), pipeline_s=890.0)
    assert f"<!-- BEGIN pipeline-x -->\n{expected}<!-- END pipeline-x -->" in written
    this.unlink()
    other.unlink()
    assert pipeline_markdown(markdown.section_data(doc, "pipeline-x")) == expected
    doc.write_text("# V\n\nhand-written\n\n<!-- BEGIN pipeline-x -->\nold\n<!-- END pipeline-x -->\n")
    assert main(["--from-json", "--doc", str(doc), "--section", "pipeline-x"]) == 0
    assert doc.read_text() == written

    # two compared files (no difference column), straight through the JSON
    data = pipeline_data(results.out, title="T", command="c",
                         compare=((results.out, "a"), (results.out, "b")))
    assert (pipeline_markdown(_kept(doc, "two", "", data))
            == pipeline_section(results.out, title="T", command="c",
                                compare=((results.out, "a"), (results.out, "b"))))


def test_command_line_needs_a_results_file_or_from_json(results, tmp_path, capsys):
    doc = tmp_path / "validation.md"
    with pytest.raises(SystemExit) as e:
        main(["--doc", str(doc), "--section", "s", "--command", "c"])
    assert e.value.code == 2
    assert "give the results file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(results.out), "--doc", str(doc), "--section", "s"])
    assert "--command is required" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--from-json", str(results.out), "--doc", str(doc), "--section", "s",
              "--command", "c"])
    assert "drop RESULTS, --command" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--from-json", "--doc", str(doc), "--section", "s"])
    assert "no numbers kept for section 's'" in capsys.readouterr().err


def _with_error_bars(results, path, beats, fit=None, level=None, compare=""):
    """A copy of the results file at ``path`` whose error bars have the
    ``beats`` part (by name, 0.001 for the others), the ``fit`` and ``level``
    parts given (``nan`` for the others); their totals and the modes' error
    bars from :mod:`derivs.uncertainty`."""
    import math

    from derivs.resultsfile import open_results, write_uncertainty
    from derivs.uncertainty import DERIVATIVE_NAMES, Uncertainty, mode_uncertainty, totals

    path.write_bytes(results.out.read_bytes())
    parts = {"beats": {n: beats.get(n, 0.001) for n in DERIVATIVE_NAMES},
             "fit": {n: (fit or {}).get(n, math.nan) for n in DERIVATIVE_NAMES},
             "level": {n: (level or {}).get(n, math.nan) for n in DERIVATIVE_NAMES}}
    total = totals(parts)
    u = Uncertainty(parts=parts, total=total, by_beat=results.uncertainty.by_beat,
                    modes=mode_uncertainty(results.derivatives, total), compare=compare,
                    compare_name="other" if compare else "")
    with open_results(path, "a") as f:
        write_uncertainty(f, u)
    return u


def _row(text, name):
    """The cells of the table row of derivative ``name``."""
    line = next(x for x in text.splitlines() if x.startswith(f"| {name}⁺ |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_error_bars_their_parts_and_the_beat_criterion(results, tmp_path):
    """Each derivative as value ± error bar with its parts, and whether its
    beat part meets the criterion: below 3 % of |D|, or 0.01 where |D| < 0.3."""
    import math

    from tools.pipeline_doc import pipeline_data, pipeline_markdown

    v = {**results.derivatives.stability, **results.derivatives.control}
    assert abs(v["Xu"]) > 0.3 and abs(v["Zw"]) > 0.3
    assert abs(v["Zu"]) < 0.3 and abs(v["Mq"]) < 0.3
    beats = {"Xu": 0.029 * abs(v["Xu"]), "Zw": 0.031 * abs(v["Zw"]),  # 3 %: meets, does not
             "Zu": 0.009, "Mq": 0.011}                              # 0.01: meets, does not
    copy = tmp_path / "bars.h5"
    u = _with_error_bars(results, copy, beats, fit={"Xu": 0.004})
    text = pipeline_section(copy, title="T", command="c")
    assert ("| derivative | this run ± error | published | ratio | beats | fit | beats < 3 % "
            "| fit residual (RMS) |") in text
    assert "std. error" not in text  # the fit part is the standard error: once
    xu = _row(text, "Xu")
    assert xu[1] == f"{v['Xu']:+.4f} ± {math.hypot(beats['Xu'], 0.004):.4f}"
    assert xu[4:7] == [f"{beats['Xu']:.2e}", "4.00e-03", "yes"]
    assert _row(text, "Zw")[1] == f"{v['Zw']:+.4f} ± {beats['Zw']:.4f}"
    assert _row(text, "Zw")[4:7] == [f"{beats['Zw']:.2e}", "—", "**no**"]
    assert _row(text, "Zu")[6] == "yes" and _row(text, "Mq")[6] == "**no**"
    assert _row(text, "Ma2")[6] == "yes"  # a control derivative, 0.001
    assert ("Beat convergence: 19 of 21 derivatives meet the criterion; not: "
            f"Zw⁺ {v['Zw']:+.4f}: beats {beats['Zw']:.4f} = 3.1 % of |D| "
            f"(limit {0.03 * abs(v['Zw']):.4f}); "
            f"Mq⁺ {v['Mq']:+.4f}: beats 0.0110 (limit 0.01, |D| < 0.3).") in text
    assert "no level part: no other grid level was compared" in text
    # the modes: real and imaginary parts, period and time to double with their bars
    m, lam = u.modes[0], results.analysis.modes[0]
    assert "| mode | Re λ | Im λ | kind | published | kind |" in text
    e_im = f"{m.error_imag:.4f}" if round(m.error_imag, 4) else f"{m.error_imag:.1g}"
    assert (f"| λ1 | {lam.eigenvalue.real:+.4f} ± {m.error_real:.4f} "
            f"| {lam.eigenvalue.imag:+.4f} ± {e_im} | oscillatory, unstable; "
            f"doubles in {lam.time_to_double:.2f} ± {m.time_to_double_error:.2f}, "
            f"period {lam.period:.2f} ± {m.period_error:.2f} |") in text
    # these bars' modes, not the run's own
    assert f"{m.error_real:.4f}" != f"{results.uncertainty.modes[0].error_real:.4f}"
    # the same from the numbers kept of it
    data = pipeline_data(copy, title="T", command="c")
    assert pipeline_markdown(_kept(tmp_path / "v.md", "bars", text, data)) == text


def test_a_file_without_error_bars(results, tmp_path, capsys):
    """A results file written before the error bars: the tables as before,
    and a sentence that it carries none."""
    from derivs.resultsfile import open_results
    from tools.pipeline_doc import pipeline_data, pipeline_markdown

    old = tmp_path / "old.h5"
    old.write_bytes(results.out.read_bytes())
    with open_results(old, "a") as f:
        del f["uncertainty"]
    text = pipeline_section(old, title="T", command="c")
    assert "The results file carries no error bars (no `uncertainty/` group)" in text
    assert ("| derivative | this run | published | ratio | fit residual (RMS) | std. error |"
            in text)
    mu = results.derivatives.stability["Mu"]
    assert f"| Mu⁺ | {mu:+.4f} | +2.32 |" in text
    assert "| mode | this run | kind | published | kind |" in text
    assert "beats < 3 %" not in text and "Beat convergence" not in text
    data = pipeline_data(old, title="T", command="c")
    assert data["uncertainty"] is None
    assert pipeline_markdown(_kept(tmp_path / "v.md", "old", text, data)) == text
    del data["uncertainty"]  # numbers kept before the error bars were
    assert pipeline_markdown(data) == text
    with pytest.raises(ValueError, match="no error bars stored"):
        pipeline_data(old, title="T", command="c", level_compare=old)
    with pytest.raises(SystemExit):
        main([str(old), "--doc", str(tmp_path / "v.md"), "--section", "s", "--command", "c",
              "--level-compare", str(results.out)])
    assert "no error bars stored (no uncertainty/ group)" in capsys.readouterr().err


def test_the_level_part_from_another_file(results, repo_root, tmp_path, capsys):
    """``--level-compare OTHER``: |D − D_other| becomes the level part, the
    error bars and the modes' are combined again with it; a file whose level
    part is stored already keeps its own."""
    import math

    from derivs.resultsfile import load_derivative_set
    from derivs.uncertainty import mode_uncertainty
    from tools import markdown
    from tools.pipeline_doc import pipeline_markdown

    other = repo_root / "cases" / "hoverfly-published-derivatives.toml"
    theirs = load_derivative_set(other)
    v = {**results.derivatives.stability, **results.derivatives.control}
    text = pipeline_section(results.out, title="T", command="c", level_compare=other)
    assert "| beats | fit | level | beats < 3 % |" in text
    assert re.search(r"level, \|D − D_other\| against `[^`]*cases/hoverfly-published-derivatives"
                     rf"\.toml` \({theirs.name}; given to this section's command\)", text)
    stored = results.uncertainty
    level = abs(v["Ma2"] - theirs.control["Ma2"])
    row = _row(text, "Ma2")
    total = math.sqrt(stored.parts["beats"]["Ma2"] ** 2 + stored.parts["fit"]["Ma2"] ** 2
                      + level ** 2)
    assert row[1] == f"{v['Ma2']:+.4f} ± {total:.4f}" and row[6] == f"{level:.2e}"
    assert row[7] == "yes"  # the criterion is the beat part's alone
    modes = mode_uncertainty(results.derivatives,
                             {n: math.sqrt(sum(stored.parts[p][n] ** 2 for p in ("beats", "fit"))
                                           + (v[n] - theirs.stability[n]) ** 2)
                              for n in results.derivatives.stability})
    assert f"{modes[0].eigenvalue.real:+.4f} ± {modes[0].error_real:.4f} |" in text
    # the command line, and again from the kept numbers
    doc = tmp_path / "validation.md"
    assert main([str(results.out), "--doc", str(doc), "--section", "lv", "--command", "c",
                 "--title", "T", "--level-compare", str(other)]) == 0
    assert f"<!-- BEGIN lv -->\n{text}<!-- END lv -->" in doc.read_text()
    assert pipeline_markdown(markdown.section_data(doc, "lv")) == text
    with pytest.raises(SystemExit):
        main(["--from-json", "--doc", str(doc), "--section", "lv", "--level-compare", "x"])
    assert "drop --level-compare" in capsys.readouterr().err
    # a level part stored by derivs run --compare is the file's own
    copy = tmp_path / "stored.h5"
    _with_error_bars(results, copy, {}, level={"Xu": 0.05}, compare="coarse.h5")
    text = pipeline_section(copy, title="T", command="c")
    assert ("level, |D − D_other| against `coarse.h5` (other; stored in the results file by "
            "`derivs run --compare`)") in text
    assert _row(text, "Xu")[6] == "5.00e-02" and _row(text, "Zu")[6] == "—"
    with pytest.raises(ValueError, match="already comes from coarse.h5"):
        pipeline_section(copy, title="T", command="c", level_compare=other)
