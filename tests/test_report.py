"""``derivs report``: Markdown with figures from a finished results file."""

import re

import h5py
import pytest

from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.cli import main
from derivs.resultsfile import load_derivative_set
from derivs.pipeline import run_pipeline
from derivs.report import default_report_dir, write_report
from flapcfd.config import ConfigError
from flapcfd.io.h5 import ROOT_HASH_ATTR, attrs_hash


@pytest.fixture(scope="module")
def results(hoverfly_case, tmp_path_factory):
    dcase = derivs_case(hoverfly_case)
    out = tmp_path_factory.mktemp("report") / "hoverfly-analytic.h5"
    return run_pipeline(dcase, AnalyticAero(dcase.case), out, log=lambda _: None)


def test_report_has_every_section_and_figure(results, repo_root, capsys):
    assert main(["report", str(results.out)]) == 0
    folder = default_report_dir(results.out)
    assert capsys.readouterr().out.strip() == f"wrote {folder / 'report.md'}"
    text = (folder / "report.md").read_text()
    for heading in ("## Equilibrium", "## Series and fits", "## Derivatives",
                    "## Linear analysis"):
        assert heading in text
    # every figure the report links exists
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert {"equilibrium.png", "series_stability.png", "series_control.png",
            "beats_stability.png", "beats_control.png", "eigenvalues.png"} <= set(links)
    assert "Modes with error bars" in text and "| time to double |" in text
    for name in links:
        assert (folder / name).stat().st_size > 1000, name
    # the equilibrium found, in degrees, and the model's own description
    alpha_d = results.equilibrium.summary()["alpha_d_deg"]
    assert f"| αd (deg) | {alpha_d:.3f} | 33 |" in text
    assert "analytic stand-in" in text


def test_derivatives_beside_the_published_ones(results, repo_root, tmp_path):
    # the case's published set is found by convention beside the case file
    path = write_report(results.out, tmp_path, figures=False)
    text = path.read_text()
    assert "![" not in text and not list(tmp_path.glob("*.png"))
    published = load_derivative_set(repo_root / "cases" / "hoverfly-published-derivatives.toml")
    mu = results.derivatives.stability["Mu"]
    err = results.uncertainty.total["Mu"]
    ratio = mu / published.stability["Mu"]
    # value ± error bar, beat convergence, fit std. error, residual, published, ratio
    assert re.search(re.escape(f"| Mu⁺ | {mu:+.4f} ± {err:.4f} |") + r" [^|]+ \| [^|]+ \| "
                     + r"[^|]+ " + re.escape(f"| +2.32 | {ratio:.3f} |"), text)
    assert "| derivative | this run ± error | beat convergence | fit std. error |" in text
    assert "| Zq⁺ |" in text and "| +0.00 | — |" in text  # no ratio to a published 0
    assert "from the published derivatives" in text  # eigenvalues beside the published ones


def test_explicit_published_set_and_no_published_set(results, repo_root, tmp_path):
    other = repo_root / "cases" / "example-other-insect-derivatives.toml"
    text = write_report(results.out, tmp_path / "a", published=other, figures=False).read_text()
    assert str(other) in text
    assert "| XPhi⁺ |" in text and "| — | — |" in text  # that set has no control table
    # a copy whose case source has no published set beside it
    copy = tmp_path / "copy.h5"
    copy.write_bytes(results.out.read_bytes())
    with h5py.File(copy, "a") as f:
        f.attrs["case_source"] = str(tmp_path / "elsewhere.toml")
        f.attrs[ROOT_HASH_ATTR] = attrs_hash(f)  # as if written so
    text = write_report(copy, tmp_path / "b", figures=False).read_text()
    assert "No published set to compare with (give one with" in text and "| ratio |" not in text
    assert "--published FILE" in text


def test_unfinished_file_is_refused(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["format"] = "derivs-results"
    with pytest.raises(ConfigError, match="not a finished derivs results file"):
        write_report(tmp_path / "x.h5")


def test_another_results_file_is_named_by_its_model(results, tmp_path):
    """``derivs report qs.h5 --published cfd.h5``: the compared column is
    headed by the other file's model, not called "published"."""
    text = write_report(results.out, tmp_path / "c", published=results.out,
                        figures=False).read_text()
    assert "Compared with the analytic values" in text
    assert "| analytic | ratio |" in text and "| published |" not in text
    assert "from the analytic derivatives" in text
    mu = results.derivatives.stability["Mu"]
    assert f"| {mu:+.2f} | 1.000 |" in text


def test_a_case_that_extends_another_takes_its_published_set(repo_root, tmp_path):
    from derivs.report import published_set_for

    cases = repo_root / "cases"
    pub = cases / "hoverfly-published-derivatives.toml"
    assert published_set_for(str(cases / "hoverfly.toml"), "hoverfly") == pub
    assert published_set_for(str(cases / "hoverfly-3point.toml"), "hoverfly-3point") == pub
    lone = tmp_path / "lone.toml"
    lone.write_text((cases / "hoverfly.toml").read_text().replace('"hoverfly"', '"lone"'))
    assert published_set_for(str(lone), "lone") is None
