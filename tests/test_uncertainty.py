"""Series runs judged by their response, and the error bars of the
derivatives and modes (derivs.uncertainty), through the pipeline's CFD path
with a stand-in solver whose per-beat means approach an analytic model's
(fakes.ApproachSolver), and on the analytic stand-in."""

import json
import math

import h5py
import numpy as np
import pytest

from fakes import approach_factory
from derivs.aero import AnalyticAero, CFDAero
from derivs.case import derivs_case
from derivs.cli import main
from derivs.pipeline import run_pipeline
from derivs.problem import CONTROL_NAMES, STABILITY_NAMES
from derivs.resultsfile import open_results, read_run, read_uncertainty
from derivs.series import beat_means
from derivs.uncertainty import DERIVATIVE_NAMES, combine, mode_uncertainty
from flapcfd.case import case_from_text
from flapcfd.config import ConfigError
from flapcfd.settling import estimate_limit, settled

#: The 3-point series (central differences) on 8 steps per cycle, with room
#: for the runs to settle.
EXTRA = """
[series]
u_plus = [-0.1, 0.1]
w_plus = [-0.1, 0.1]
q_plus = [-0.4, 0.4]
delta_Phi_deg = [-4.0, 4.0]
delta_alpha1_deg = [-4.0, 4.0]
delta_phi_bar_deg = [-4.0, 4.0]
delta_alpha2_deg = [-4.0, 4.0]
fit_order = 1
"""


def _dcase(hoverfly_case, extra=""):
    text = (hoverfly_case.text.replace('level = "coarse"', 'level = "smoke"\nsteps_per_cycle = 8'
                                       '\nmax_cycles = 20') + EXTRA + extra)
    dcase = derivs_case(case_from_text(text, hoverfly_case.source))
    assert dcase.case["cfd"]["max_cycles"] == 20 and dcase.case["cfd"]["steps_per_cycle"] == 8
    return dcase


@pytest.fixture(scope="module")
def cfd_run(hoverfly_case, tmp_path_factory):
    """The pipeline through CFDAero with the approaching stand-in solver."""
    dcase = _dcase(hoverfly_case)
    truth = AnalyticAero(dcase.case, nonlinearity=0.0)
    out = tmp_path_factory.mktemp("approach") / "r.h5"
    model = CFDAero(dcase.case, "smoke", out.with_suffix(".runs"),
                    setup_factory=approach_factory(truth))
    return dcase, truth, run_pipeline(dcase, model, out, log=lambda _: None)


def _ok(result, n, reference, rtol, atol):
    means = beat_means(result)
    est = [estimate_limit(means[f][:n]) for f in ("X", "Z", "M")]
    return settled(est, reference, rtol, atol)


def test_series_runs_stop_when_their_response_settles_and_not_before(cfd_run):
    dcase, truth, res = cfd_run
    eq = res.equilibrium.result
    reference = [estimate_limit(beat_means(eq)[f]).value for f in ("X", "Z", "M")]
    rtol, atol = dcase.series.response_rtol, dcase.series.response_atol
    lengths = []
    with open_results(res.out) as f:
        for s in res.series.values():
            for key in s.keys:
                if key == res.equilibrium.point.key():
                    continue
                run = read_run(f, key)
                n = len(run.cycle_CV)
                lengths.append(n)
                assert run.periodic and run.meta["stop"]["rule"] == "response"
                assert run.meta["stop"]["reference"] == pytest.approx(reference, abs=1e-12)
                assert _ok(run, n, reference, rtol, atol), key
                assert n == dcase.case["cfd"]["min_cycles"] or not _ok(
                    run, n - 1, reference, rtol, atol), key
    assert min(lengths) >= 4 and max(lengths) < 20


def test_derivatives_are_within_their_error_bars_of_the_model(cfd_run):
    """The stand-in is linear: a central difference of the exact limits is
    exact, so what is left is the beat convergence, which the error bar
    bounds; the fit part of a 3-point central difference is not used."""
    _, truth, res = cfd_run
    u = res.uncertainty
    values = {**res.derivatives.stability, **res.derivatives.control}
    exact = truth.derivatives
    for name in DERIVATIVE_NAMES:
        assert math.isnan(u.parts["fit"][name]) and math.isnan(u.parts["level"][name])
        assert u.total[name] == u.parts["beats"][name] > 0.0
        assert abs(values[name] - exact[name]) <= u.total[name], name
    # the history by beat ends near the derivative and starts far from it
    zw = u.by_beat["Zw"]
    assert abs(zw[-1] - values["Zw"]) < abs(zw[0] - values["Zw"])


def test_uncertainty_in_json_and_hdf5_with_names_and_units(cfd_run):
    _, _, res = cfd_run
    summary = json.loads(res.to_json())
    d = summary["derivatives"]
    assert set(d["uncertainty"]) == set(DERIVATIVE_NAMES)
    assert set(d["uncertainty_parts"]) == {"beats", "fit", "level"}
    assert d["uncertainty"]["Zw"] == pytest.approx(res.uncertainty.total["Zw"])
    assert d["uncertainty_parts"]["fit"]["Zw"] is None  # central difference
    assert summary["fits"]["Zw"]["beat_error"] == pytest.approx(res.uncertainty.total["Zw"])
    for mode in summary["modes"]:
        mu = mode["uncertainty"]
        assert mu["index"] == mode["index"] and len(mu["eigenvalue_error"]) == 2
    with h5py.File(res.out, "r") as f:
        g = f["uncertainty"]
        assert list(g["names"].asstr()[()]) == list(DERIVATIVE_NAMES)
        units = ["1"] * len(STABILITY_NAMES) + ["1/rad"] * len(CONTROL_NAMES)
        for key in ("total", "beats", "fit", "level", "by_beat"):
            assert [u.decode() if isinstance(u, bytes) else u
                    for u in g[key].attrs["units"]] == units, key
        assert g["by_beat"].shape == (21, g["beat"].shape[0])
        assert g["modes/error_real"].attrs["units"] == "1/wing beat"
        assert g["modes/period_error"].attrs["units"] == "wing beats"
        assert g["modes/index"].shape == (4,)
        s = f["series/w"]
        assert s["Z_beats"].shape == (3, int(max(s["n_beats"][()])))
        assert s["Z_error"].attrs["units"] == "1 (Z+)"
    with open_results(res.out) as f:
        stored = read_uncertainty(f)
    assert stored.total == pytest.approx(res.uncertainty.total)
    np.testing.assert_allclose(stored.by_beat["Zw"][: res.uncertainty.by_beat["Zw"].size],
                               res.uncertainty.by_beat["Zw"])


def test_a_tighter_tolerance_runs_longer_and_narrows_the_error_bars(cfd_run, hoverfly_case,
                                                                    tmp_path):
    dcase, truth, loose = cfd_run
    tight_case = _dcase(hoverfly_case, "response_rtol = 0.002\nresponse_atol = 0.0001\n")
    out = tmp_path / "tight.h5"
    model = CFDAero(tight_case.case, "smoke", out.with_suffix(".runs"),
                    setup_factory=approach_factory(truth))
    tight = run_pipeline(tight_case, model, out, log=lambda _: None)
    for var in ("w", "alpha1"):
        assert tight.series[var].n_beats.sum() > loose.series[var].n_beats.sum()
    assert tight.uncertainty.total["Zw"] < loose.uncertainty.total["Zw"]
    # and the modes' error bars shrink with them
    lo = max(m.error_real for m in loose.uncertainty.modes)
    hi = max(m.error_real for m in tight.uncertainty.modes)
    assert hi < lo


def test_mode_error_bars_react_to_the_derivative_errors(cfd_run):
    _, _, res = cfd_run
    dset = res.derivatives
    errors = {n: 0.01 for n in DERIVATIVE_NAMES}
    one = mode_uncertainty(dset, errors)
    two = mode_uncertainty(dset, {n: 0.02 for n in DERIVATIVE_NAMES})
    for a, b in zip(one, two):
        assert b.error_real == pytest.approx(2 * a.error_real, rel=0.02)
        assert b.error_imag == pytest.approx(2 * a.error_imag, rel=0.02, abs=1e-12)
    # only the stability derivatives enter A
    only_control = mode_uncertainty(dset, {n: 0.1 for n in CONTROL_NAMES})
    assert all(m.error_real == 0.0 and m.error_imag == 0.0 for m in only_control)
    # one derivative alone: the error is that of moving it (Mu moves the oscillation)
    mu = mode_uncertainty(dset, {"Mu": 0.05})
    assert mu[0].error_real > 0 and mu[0].period_error > 0
    assert math.isnan(mu[2].period_error) and mu[2].time_to_half_error > 0
    assert all(math.isinf(m.error_real) for m in mode_uncertainty(dset, {"Zw": math.inf}))


def test_combine_is_root_sum_of_squares_of_the_parts_present():
    assert combine({"beats": 3.0, "fit": 4.0, "level": math.nan}) == pytest.approx(5.0)
    assert math.isnan(combine({"beats": math.nan}))


def test_compare_with_another_level_adds_the_level_part(hoverfly_case, tmp_path, capsys):
    """``derivs run --compare`` on the analytic stand-in: the 'other level'
    is the published set, so the level part is |D - D_published|."""
    from derivs.resultsfile import load_derivative_set

    case = tmp_path / "hover.toml"
    case.write_text(hoverfly_case.text)
    published = hoverfly_case.source.replace("hoverfly.toml", "hoverfly-published-derivatives.toml")
    out = tmp_path / "a.h5"
    assert main(["run", str(case), "--aero", "analytic", "--out", str(out), "--quiet",
                 "--json", "--compare", published]) == 0
    summary = json.loads(capsys.readouterr().out)
    d = summary["derivatives"]
    pub = load_derivative_set(published)
    for name in ("Zw", "Mu", "Za1"):
        value = d["stability"].get(name, (d["control"] or {}).get(name))
        expected = pub.stability.get(name, (pub.control or {}).get(name))
        level = d["uncertainty_parts"]["level"][name]
        assert level == pytest.approx(abs(value - expected), abs=1e-12)
        parts = [d["uncertainty_parts"][p][name] for p in ("beats", "fit", "level")]
        assert d["uncertainty"][name] == pytest.approx(
            math.sqrt(sum(p * p for p in parts if p is not None)))
    assert d["compare"] == published
    with open_results(out) as f:
        assert read_uncertainty(f).compare == published
    # a compare file that does not exist is refused before anything is written
    other = tmp_path / "b.h5"
    assert main(["run", str(case), "--aero", "analytic", "--out", str(other), "--quiet",
                 "--compare", str(tmp_path / "missing.h5")]) == 2
    assert not other.exists()


def test_response_tolerances_are_validated(hoverfly_case):
    for extra, key in (("[series]\nresponse_rtol = -0.1\n", "series.response_rtol"),
                       ("[series]\nresponse_atol = 2.0\n", "series.response_atol"),
                       ("[series]\nresponse_rtol = 0.0\nresponse_atol = 0.0\n",
                        "series.response_rtol")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            derivs_case(case_from_text(hoverfly_case.text + "\n" + extra, hoverfly_case.source))
