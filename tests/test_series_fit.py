"""Least-squares fits, series assembly and the derivs case tables."""

import math

import numpy as np
import pytest

from derivs.aero import AnalyticAero

from derivs.problem import EvalPoint
from derivs.case import SERIES_KEYS, derivs_case
from derivs.pipeline import requested_start
from derivs.fit import fit_polynomial
from derivs.series import build_series, derivative_set, series_points
from flapcfd.case import case_from_text
from flapcfd.config import ConfigError


def test_fit_recovers_a_polynomial_exactly():
    x = np.array([-0.2, -0.1, 0.0, 0.1, 0.2])
    y = 1.5 - 2.0 * x + 3.0 * x**2 + 0.5 * x**3
    fit = fit_polynomial(x, y, 3)
    np.testing.assert_allclose(fit.coefficients, [1.5, -2.0, 3.0, 0.5], atol=1e-10)
    assert fit.derivative == pytest.approx(-2.0, abs=1e-12)
    assert fit.residual_rms < 1e-14
    np.testing.assert_allclose(fit(x), y, atol=1e-14)


def test_quadratic_fit_of_a_cubic_has_the_known_bias_and_residual():
    # symmetric points: the x^3 term leaks into the slope as sum(x^4)/sum(x^2)
    a = 0.05
    x = np.array([-2, -1, 0, 1, 2]) * a
    c3 = 7.0
    fit = fit_polynomial(x, 0.3 * x + c3 * x**3, 2)
    bias = c3 * np.sum(x**4) / np.sum(x**2)
    assert fit.derivative == pytest.approx(0.3 + bias, rel=1e-12)
    resid = c3 * (x**3 - np.sum(x**4) / np.sum(x**2) * x)
    assert fit.residual_rms == pytest.approx(np.sqrt(np.mean(resid**2)), rel=1e-10)
    # standard error: residual variance over (n - 3) and the normal equations
    se = np.sqrt(np.sum(resid**2) / 2 / np.sum(x**2))
    assert fit.stderr == pytest.approx(se, rel=1e-10)


def test_fit_without_degrees_of_freedom_has_no_stderr():
    fit = fit_polynomial([-1.0, 0.0, 1.0], [1.0, 0.0, 3.0], 2)
    assert math.isnan(fit.stderr) and fit.residual_rms < 1e-15
    with pytest.raises(ValueError, match="at least 3 distinct"):
        fit_polynomial([0.0, 1.0, 1.0], [0.0, 1.0, 1.0], 2)


def test_series_about_equilibrium_give_the_model_derivatives(hoverfly_case):
    # cubic fits of a model that is cubic along every series are exact
    model = AnalyticAero(hoverfly_case)
    dcase = derivs_case(hoverfly_case)
    eq = model.equilibrium
    pts = series_points(eq, dcase.series)
    assert [len(v) for v in pts.values()] == [4] * 7
    series = {var: build_series(var, eq, model.evaluate(eq), p, [model.evaluate(q) for q in p], 3)
              for var, p in pts.items()}
    s = series["alpha1"]
    np.testing.assert_allclose(np.degrees(s.offsets), [-4, -2, 0, 2, 4], atol=1e-12)
    assert s.keys[2] == eq.key()
    dset = derivative_set(series, hoverfly_case.ref, "t", "", "test")
    got = {**dset.stability, **dset.control}
    for name, known in model.derivatives.items():
        assert got[name] == pytest.approx(known, abs=1e-9), name
    assert dset.m_plus == pytest.approx(hoverfly_case.ref.m_plus)


def test_default_tables(hoverfly_case):
    d = derivs_case(hoverfly_case)
    assert d.trim.tolerance == 0.01 and d.trim.method == "broyden" and d.trim.start == "case"
    assert requested_start(d) == EvalPoint.from_case(hoverfly_case)
    assert d.trim.steps == pytest.approx((math.radians(2.0),) * 3)
    assert d.series.fit_order == 2
    assert d.series.offsets["u"] == (-0.1, -0.05, 0.05, 0.1)
    assert d.series.offsets["q"] == (-0.4, -0.2, 0.2, 0.4)
    assert d.series.offsets["phi_bar"] == pytest.approx(tuple(np.radians([-4, -2, 2, 4])))
    assert d.series.n_points == 28
    assert d.analysis.vertical_pole == -0.14
    # the resolved case shows every value used
    text = d.case.resolved_text()
    assert "[series]" in text and "fit_order = 2" in text and "tolerance = 0.01" in text
    again = derivs_case(case_from_text(text))
    assert again.series == d.series and again.trim == d.trim and again.analysis == d.analysis


def _with(hoverfly_case, extra: str):
    return case_from_text(hoverfly_case.text + "\n" + extra, "c.toml")


def test_tables_from_the_file(hoverfly_case):
    d = derivs_case(_with(hoverfly_case, """
[trim]
tolerance = 0.001
method = "newton"
step_alpha2_deg = 1.0
start = "quasi-steady"
[series]
delta_alpha1_deg = [3.0, -3.0, 1.5]
fit_order = 3
u_plus = [-0.1, 0.05, 0.1]
w_plus = [-0.1, 0.05, 0.1]
q_plus = [-0.4, 0.2, 0.4]
delta_Phi_deg = [-4.0, 2.0, 4.0]
delta_phi_bar_deg = [-4.0, 2.0, 4.0]
delta_alpha2_deg = [-4.0, 2.0, 4.0]
[analysis]
vertical_pole = -0.2
longitudinal_poles = [[-0.2, 0.1], [-0.2, -0.1], [-0.3, 0.0]]
full_state_controls = "Phi, phi_bar"
"""))
    assert d.trim.method == "newton" and d.trim.tolerance == 0.001
    assert d.trim.steps[1] == pytest.approx(math.radians(1.0))
    assert d.trim.start == "quasi-steady"
    assert d.series.offsets["alpha1"] == pytest.approx(tuple(np.radians([-3.0, 1.5, 3.0])))
    assert d.series.fit_order == 3
    assert d.analysis.vertical_pole == -0.2
    assert d.analysis.longitudinal_poles[0] == complex(-0.2, 0.1)
    assert d.analysis.full_state_controls == ("Phi", "phi_bar")


@pytest.mark.parametrize("extra, message", [
    ("[trim]\ntolerence = 0.01", "unknown key trim.tolerence"),
    ("[trim]\ntolerance = 0.0", "trim.tolerance = 0.0 is out of range"),
    ("[trim]\nmethod = 'secant'", "trim.method = 'secant': must be one of broyden, newton"),
    ("[trim]\nstart = 'cfd'", "trim.start = 'cfd': must be one of case, quasi-steady"),
    ("[series]\nu_plus = [-0.1, 0.0, 0.1]", "series.u_plus contains 0"),
    ("[series]\nw_plus = [0.1, 0.1]", "series.w_plus repeats a value"),
    ("[series]\nq_plus = [0.2]", "series.q_plus has 1 offsets; a fit of order 2"),
    ("[series]\ndelta_alpha2_deg = [40.0]", r"series.delta_alpha2_deg\[0\] = 40.0 is out of range"),
    ("[analysis]\nfull_state_controls = 'Phi theta'", r"\[analysis\] full_state_controls"),
    ("[analysis]\nlongitudinal_poles = [[-0.1, 0.1]]", r"\[analysis\] longitudinal_poles"),
    ("[body_motion]\nu_plus = 0.1", "body_motion.u_plus = 0.1: the pipeline trims at hover"),
])
def test_table_errors_name_file_and_key(hoverfly_case, extra, message):
    with pytest.raises(ConfigError, match=message) as err:
        derivs_case(_with(hoverfly_case, extra))
    assert str(err.value).startswith("c.toml")


def test_series_keys_cover_every_variable():
    from derivs.problem import VARIABLES

    assert tuple(SERIES_KEYS) == VARIABLES


def test_series_points_vary_one_quantity(hoverfly_case):
    eq = EvalPoint.from_case(hoverfly_case)
    pts = series_points(eq, derivs_case(hoverfly_case).series)
    for i, (var, points) in enumerate(pts.items()):
        for p in points:
            off = p.variable_offsets(eq)
            assert np.count_nonzero(np.abs(off) > 1e-15) == 1 and off[i] != 0.0, var
