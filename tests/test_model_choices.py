"""``python -m tools.model_choices``: the model-choice variants and their case
files, a quick quasi-steady run of two variants, the criterion's arithmetic,
the reading of (here quasi-steady) results files in place of the CFD study's,
and the JSON round trip of the page sections."""

import math

import pytest

from flapcfd.case import load_case, physics_signature
from flapcfd.wing.geometry import Planform, shape_law_r1
from tools import markdown
from tools import model_choices as mc

BASE = "cases/hoverfly.toml"


@pytest.mark.parametrize("variant", [*mc.VARIANTS, mc.RECOMMENDED], ids=lambda v: v.name)
def test_each_variant_has_a_case_file_that_differs_from_the_default_by_its_keys(repo_root,
                                                                                 variant):
    """The alternatives are kept as case files extending hoverfly.toml; each
    loads and holds exactly the default case with the variant's keys."""
    base = load_case(repo_root / BASE)
    case = variant.load(repo_root)
    expected = base.with_values(**variant.keys) if variant.keys else base
    assert physics_signature(case) == physics_signature(expected)
    assert {t: v for t, v in case.tables.items() if t != "case"} == \
        {t: v for t, v in expected.tables.items() if t != "case"}
    if variant.keys:
        stem = variant.case_file.rsplit("/", 1)[-1].removesuffix(".toml")
        assert case.name == stem and case["case"]["extends"] == "hoverfly.toml"


def test_the_variants_span_the_choices_of_the_issue():
    axes = sorted(v.keys["wing"]["pitch_axis"] for v in mc.VARIANTS if v.group == "pitch axis")
    assert axes == [0.3, 0.4, 0.5] and mc.VARIANTS[0].keys == {}
    r1 = sorted(v.keys["wing"]["r1_over_R"] for v in mc.VARIANTS if v.group == "r̂1")
    assert [round(r - shape_law_r1(0.578), 3) for r in r1] == [-0.015, 0.015]
    flips = sorted(v.keys["kinematics"]["flip_fraction"] for v in mc.VARIANTS
                   if v.group == "flip duration")
    assert flips == [0.2, 0.3]


def test_r1_case_files_give_the_planform_their_first_moment(repo_root):
    for v in mc.VARIANTS:
        if v.group == "r̂1":
            pf = Planform.from_case(v.load(repo_root))
            assert pf.moments["r1_hat"] == pytest.approx(v.keys["wing"]["r1_over_R"], abs=1.5e-3)
            assert pf.moments["r2_hat"] == pytest.approx(0.578, rel=1e-3)


def test_crossings_are_piecewise_linear():
    assert mc._crossings([0.2, 0.3, 0.4], [-1.0, 0.0, 1.0], 0.5) == [pytest.approx(0.35)]
    assert mc._crossings([0.4, 0.2], [1.0, -1.0], 0.0) == [pytest.approx(0.3)]
    assert mc._crossings([0.2, 0.4], [-1.0, -0.5], 0.53) == []
    assert mc._crossings([0.2, 0.3, 0.4], [0.0, 1.0, 0.0], 0.5) == [pytest.approx(0.25),
                                                                     pytest.approx(0.35)]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The default and the axis-0.4 variant through the quasi-steady pipeline,
    the recommended combination being the latter (so it is not run twice),
    and the r̂1 + 0.015 variant."""
    variants = (mc.VARIANTS[0], next(v for v in mc.VARIANTS if v.name == "axis-0.4"),
                next(v for v in mc.VARIANTS if v.name == "r1-0.538"))
    work = tmp_path_factory.mktemp("model_choices")
    return mc.qs_data(variants, mc.RECOMMENDED, workdir=work), work


def test_quick_qs_run_gives_trim_derivatives_and_mode(quick):
    data, work = quick
    assert [v["name"] for v in data["variants"]] == ["default", "axis-0.4", "r1-0.538"]
    assert data["recommended"] == "axis-0.4"
    d0, d4, dr = data["variants"]
    assert len(d0["derivatives"]) == 21 and d0["model"] == "quasi-steady"
    assert d4["choices"]["pitch_axis"] == 0.4 and d0["choices"]["pitch_axis"] == 0.2
    assert dr["choices"]["r1_over_R"] == pytest.approx(0.5379)
    # the pitch axis moves M_alpha2 up towards the published +0.53 (docs/quasi-steady.md)
    assert d4["derivatives"]["Ma2"] - d0["derivatives"]["Ma2"] > 0.8
    for v in data["variants"]:
        assert max(abs(r) for r in v["residual"]) < 0.01 and v["converged"]
        lam = v["lambda1"]
        assert lam["real"] > 0 and lam["imag"] > 0
        assert lam["period"] == pytest.approx(2 * math.pi / lam["imag"])
        assert lam["doubling"] == pytest.approx(math.log(2) / lam["real"])
    text = mc.qs_markdown(data)
    t = d4["trim"]
    assert f"| pitch axis 0.4 ★ | {t['alpha_d']:.2f} | {t['alpha_u']:.2f} | " in text
    assert "| **published** | 33 | 33 | 2.4 |" in text
    assert "| M_α2⁺ (cal.) | +0.53 | " in text and "| X_u⁺ (val.) | −1.28 | " in text
    assert "`cases/hoverfly-axis-0.4.toml`" in text
    assert (work / "axis-0.4.h5").exists() and not (work / "recommended.h5").exists()


def test_calibration_and_validation_arithmetic(quick):
    data, _ = quick
    cal = mc.calibration(data)["quasi-steady"]
    d0, d4, dr = data["variants"]
    e = cal["Ma2"]
    assert e["axes"] == [0.2, 0.4]
    assert e["slope_per_0.1"] == pytest.approx(0.5 * (d4["derivatives"]["Ma2"]
                                                      - d0["derivatives"]["Ma2"]))
    shift = e["shifts"]["r1-0.538"]
    assert shift["change"] == pytest.approx(dr["derivatives"]["Ma2"] - d0["derivatives"]["Ma2"])
    assert shift["axis_shift"] == pytest.approx(-shift["change"] / (10 * e["slope_per_0.1"]))
    m = mc.validation(d0, data["published"])
    assert m["of"] == len(mc.VALIDATION) and 0 <= m["signs"] <= m["of"]
    assert m["alpha_error"] == pytest.approx(max(abs(d0["trim"]["alpha_d"] - 33),
                                                 abs(d0["trim"]["alpha_u"] - 33)))
    assert not set(mc.CALIBRATION) & set(mc.VALIDATION)
    assert all(abs(data["published"][n]) >= 0.1 for n in mc.VALIDATION + mc.CALIBRATION)


def test_sensitivity_is_the_change_over_each_choices_range(quick):
    data, _ = quick
    d0, d4, dr = data["variants"]
    sens = mc.sensitivity(data)
    assert list(sens) == ["pitch axis", "r̂1"]  # no flip variant in this set
    assert sens["pitch axis"]["range"] == (0.2, 0.4)
    pub = data["published"]
    assert sens["pitch axis"]["by"]["Ma2"] == pytest.approx(
        (d4["derivatives"]["Ma2"] - d0["derivatives"]["Ma2"]) / abs(pub["Ma2"]))
    assert sens["r̂1"]["by"]["Zq"] == pytest.approx(
        (dr["derivatives"]["Zq"] - d0["derivatives"]["Zq"]) / 0.1)  # |published| < 0.1
    assert "| derivative | published | pitch axis 0.2 → 0.4 | r̂1 0.5229 → 0.5379 |" in \
        mc.qs_markdown(data)


def test_cfd_reader_takes_the_files_that_exist_and_lists_the_rest(quick, tmp_path):
    _, work = quick
    files = [work / "default.h5", work / "axis-0.4.h5", tmp_path / "pipeline3-coarse-axis0.3.h5"]
    data = mc.cfd_data(files)
    assert [v["name"] for v in data["variants"]] == ["default", "axis-0.4"]
    assert data["missing"] == [str(files[2])]
    text = mc.cfd_markdown(data)
    assert "Not there yet: `pipeline3-coarse-axis0.3.h5`." in text
    assert "quasi-steady, axis 0.4 (5-point)" in text
    assert "| published | quasi-steady a 0.2 | quasi-steady a 0.4 |" in text
    busy = tmp_path / "busy.h5"
    busy.write_bytes((work / "default.h5").read_bytes())
    (tmp_path / "busy.h5.lock").write_text("pid\n")
    assert mc.cfd_data([busy])["unfinished"] == [
        "busy.h5: being written (its pipeline's lock file is there)"]
    (tmp_path / "half.h5").write_bytes(b"not hdf5")
    assert mc.cfd_data([tmp_path / "half.h5"])["unfinished"][0].startswith("half.h5: ")
    empty = mc.cfd_markdown(mc.cfd_data(mc.cfd_files(tmp_path)))
    assert "No finished CFD pipeline file was found." in empty
    assert "`pipeline3-smoke-axis0.2.h5`" in empty and "`pipeline3-coarse-axis0.5.h5`" in empty


def test_sections_render_again_from_the_kept_numbers(quick, tmp_path, monkeypatch, capsys):
    data, work = quick
    doc = tmp_path / "docs" / "choices.md"
    doc.parent.mkdir()
    doc.write_text("# Choices\n\nhand-written\n")
    monkeypatch.setattr(mc, "qs_data", lambda: data)
    assert mc.main(["qs", "--doc", str(doc)]) == 0
    assert mc.main(["cfd", str(work / "default.h5"), "--study-dir", str(tmp_path / "study"),
                    "--doc", str(doc)]) == 0
    written = doc.read_text()
    assert written.startswith("# Choices\n\nhand-written\n")
    assert "<!-- BEGIN model-choices-qs -->" in written
    assert "<!-- BEGIN model-choices-cfd -->" in written
    assert "`pipeline3-coarse-axis0.4.h5`" in written  # the study's, not there
    assert "| quasi-steady, axis 0.2 (5-point) |" in written  # the file given
    kept = markdown.data_path(doc, "model-choices-qs")
    assert kept == tmp_path / "docs" / "data" / "choices.model-choices-qs.json"
    assert mc.qs_markdown(markdown.section_data(doc, "model-choices-qs")) == mc.qs_markdown(data)
    doc.write_text("# Choices\n")
    capsys.readouterr()
    assert mc.main(["qs", "--from-json", "--doc", str(doc)]) == 0
    assert mc.main(["cfd", "--from-json", "--doc", str(doc)]) == 0
    assert doc.read_text() == "# Choices\n\n" + written[written.index("<!-- BEGIN"):]
    assert "numbers kept in" in capsys.readouterr().out


def test_command_line_errors(tmp_path, capsys):
    doc = tmp_path / "c.md"
    assert mc.main(["qs", "--from-json", "--doc", str(doc)]) == 2
    assert "no numbers kept for section 'model-choices-qs'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mc.main(["cfd", "--from-json", "x.h5", "--doc", str(doc)])
    assert "drop the files" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mc.main(["qs", "--from-json", "--no-doc"])


def test_cfd_keeps_the_variants_whose_files_a_new_checkout_lacks(quick, tmp_path, capsys):
    """Results stay out of git: the variants of the last rendering whose
    files are not read now stay, marked kept; a file read now replaces its
    kept numbers; ``--fresh`` reads the files alone."""
    _, work = quick
    doc = tmp_path / "choices.md"
    study = tmp_path / "study"
    study.mkdir()
    (study / "pipeline3-coarse-axis0.4.h5").write_bytes((work / "axis-0.4.h5").read_bytes())
    assert mc.main(["cfd", str(work / "default.h5"), "--study-dir", str(study),
                    "--doc", str(doc)]) == 0
    first = markdown.section_data(doc, "model-choices-cfd")
    assert [v["name"] for v in first["variants"]] == ["pipeline3-coarse-axis0.4", "default"]
    (study / "pipeline3-coarse-axis0.4.h5").unlink()  # a new checkout: only another file
    (study / "pipeline3-coarse-axis0.4-r1-0.538.h5").write_bytes(
        (work / "r1-0.538.h5").read_bytes())
    assert mc.main(["cfd", "--study-dir", str(study), "--doc", str(doc)]) == 0
    data = markdown.section_data(doc, "model-choices-cfd")
    names = [v["name"] for v in data["variants"]]
    assert names == ["pipeline3-coarse-axis0.4", "default", "pipeline3-coarse-axis0.4-r1-0.538"]
    assert [bool(v.get("kept")) for v in data["variants"]] == [True, True, False]
    assert data["variants"][0]["derivatives"] == first["variants"][0]["derivatives"]
    assert not any("pipeline3-coarse-axis0.4.h5" in p for p in data["missing"])
    text = doc.read_text()
    assert ("kept at an earlier rendering (their results files were not read this time): "
            "`pipeline3-coarse-axis0.4`, `default`.") in text
    # the r1 variant's change is taken against the kept axis variant at the same axis
    cal = mc.calibration(data)
    assert "pipeline3-coarse-axis0.4-r1-0.538" in cal["quasi-steady"]["Ma2"]["shifts"]
    capsys.readouterr()
    assert mc.main(["cfd", "--fresh", "--study-dir", str(study), "--doc", str(doc)]) == 0
    data = markdown.section_data(doc, "model-choices-cfd")
    assert [v["name"] for v in data["variants"]] == ["pipeline3-coarse-axis0.4-r1-0.538"]
