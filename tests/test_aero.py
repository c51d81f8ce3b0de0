"""The aerodynamic-model interface: evaluation points, the analytic stand-in,
the CFD adapter's mapping of points onto cases, and the registry."""

import math
from pathlib import Path

import numpy as np
import pytest

from derivs.aero import AERO_MODELS, AnalyticAero, CFDAero, make_model
from derivs.aero_qs import QuasiSteadyAero

from derivs.problem import (
    CONTROL_NAMES,
    EvalPoint,
    FORCES,
    STABILITY_NAMES,
    VARIABLES,
    derivative_name,
    kinematics_for,
)
from flapcfd.config import ConfigError
from flapcfd.wing.kinematics import FlappingKinematics
from flapcfd.results import cycle_means


@pytest.fixture()
def point():
    return EvalPoint(alpha_d=0.58, alpha_u=0.6, phi_bar=0.04, Phi=math.pi / 2)


def test_derivative_names_match_the_derivative_tables():
    names = [derivative_name(f, v) for v in VARIABLES for f in FORCES]
    assert tuple(names) == STABILITY_NAMES + CONTROL_NAMES


def test_key_is_canonical(point):
    # the same point along another arithmetic path, and -0.0, give the same key
    a, b = EvalPoint(0.1 + 0.2, 0.5, 0.0, 1.0), EvalPoint(0.3, 0.5, 0.0, 1.0)
    assert a.alpha_d != b.alpha_d and a.key() == b.key()
    assert EvalPoint(0.5, 0.5, -0.0, 1.0).key() == EvalPoint(0.5, 0.5, 0.0, 1.0).key()
    # a change at the 1e-9 level is a different run
    assert point.perturbed("u", 1e-9).key() != point.key()
    assert "/" not in point.key()  # usable as an HDF5 group name


def test_perturbations_and_offsets_are_inverse(point):
    for i, var in enumerate(VARIABLES):
        p = point.perturbed(var, 0.03)
        expected = np.zeros(len(VARIABLES))
        expected[i] = 0.03
        np.testing.assert_allclose(p.variable_offsets(point), expected, atol=1e-15)
    p = point.perturbed("alpha2", 0.02)
    assert p.alpha_d == pytest.approx(point.alpha_d + 0.02)
    assert p.alpha_u == pytest.approx(point.alpha_u - 0.02)
    with pytest.raises(KeyError, match="unknown variable"):
        point.perturbed("v", 0.1)


def test_point_from_case_applies_controls(hoverfly_case):
    case = hoverfly_case.with_values(controls={"delta_alpha1_deg": 2.0, "delta_alpha2_deg": 1.0,
                                               "delta_Phi_deg": -3.0})
    p = EvalPoint.from_case(case)
    assert math.degrees(p.alpha_d) == pytest.approx(36.0)
    assert math.degrees(p.alpha_u) == pytest.approx(34.0)
    assert math.degrees(p.Phi) == pytest.approx(87.0)
    assert EvalPoint.from_dict(p.as_dict()) == p


def test_standin_equilibrium_and_derivatives(hoverfly_case):
    m = AnalyticAero(hoverfly_case)
    np.testing.assert_allclose(m.forces(m.equilibrium), [0.0, -hoverfly_case.ref.W_plus, 0.0],
                               atol=1e-15)
    assert m.derivatives["Mphibar"] == -3.58 and m.derivatives["Xu"] == -1.28
    # the equilibrium lies away from the case's kinematics, so the trim has work to do
    start = EvalPoint.from_case(hoverfly_case)
    assert np.max(np.abs(m.forces(start) - m.forces(m.equilibrium))) > 0.02
    # exact Jacobian against central differences, away from the equilibrium
    p = m.equilibrium.perturbed("alpha1", 0.03).perturbed("q", 0.2)
    J = m.jacobian(p)
    h = 1e-6
    for var in VARIABLES:
        fd = (m.forces(p.perturbed(var, h)) - m.forces(p.perturbed(var, -h))) / (2 * h)
        np.testing.assert_allclose([J[derivative_name(f, var)] for f in FORCES], fd,
                                   rtol=1e-6, atol=1e-7)


def test_standin_histories_average_to_its_forces(hoverfly_case):
    m = AnalyticAero(hoverfly_case)
    p = m.equilibrium.perturbed("w", 0.1)
    r = m.evaluate(p)
    X, Z, M = m.forces(p)
    assert (r.X, r.Z, r.M) == pytest.approx((X, Z, M), abs=1e-13)
    n = m.steps_per_cycle
    np.testing.assert_allclose(cycle_means(r.CH, n), X, atol=1e-13)
    assert r.periodic and r.t[-1] == pytest.approx(m.n_cycles)
    assert np.ptp(r.CV) > 1.0  # real oscillation, not a constant


def test_standin_settings_identify_it(hoverfly_case):
    a, b = AnalyticAero(hoverfly_case), AnalyticAero(hoverfly_case, seed=6)
    assert a.settings() == AnalyticAero(hoverfly_case).settings()
    assert a.settings() != b.settings()


def test_cfd_adapter_maps_points_onto_cases(hoverfly_case, tmp_path):
    m = CFDAero(hoverfly_case, "tiny", tmp_path)
    p = EvalPoint.from_case(hoverfly_case).perturbed("Phi", math.radians(4.0)).perturbed(
        "q", 0.2).perturbed("alpha2", math.radians(1.0))
    c = m.case_for(p)
    assert c["kinematics"]["alpha_d_deg"] == pytest.approx(34.0)
    assert c["kinematics"]["alpha_u_deg"] == pytest.approx(32.0)
    assert c["controls"]["delta_Phi_deg"] == pytest.approx(4.0)
    assert c["kinematics"]["stroke_amplitude_deg"] == 90.0  # U, tau_c and dt stay the case's
    assert c.ref.U == pytest.approx(hoverfly_case.ref.U)
    assert c["body_motion"]["q_plus"] == pytest.approx(0.2)
    assert c["cfd"]["level"] == "tiny"
    assert EvalPoint.from_case(c).key() == p.key()
    assert m.run_file(p) != m.run_file(p.perturbed("u", 0.05))
    assert m.settings()["level"] == "tiny"


def test_registry(hoverfly_case, tmp_path):
    assert {"cfd", "quasi-steady", "analytic"} <= set(AERO_MODELS)
    assert make_model("analytic", hoverfly_case, None, tmp_path).name == "analytic"
    with pytest.raises(ConfigError, match="unknown aerodynamic model 'xfoil'"):
        make_model("xfoil", hoverfly_case, None, tmp_path)


def test_cfd_adapter_restarts(hoverfly_case, tmp_path, monkeypatch):
    """A new point starts from the flow it is given; a point whose run file
    exists (an attempt cut short) continues from that file's checkpoint, and
    starts again if the file cannot be continued."""
    from flapcfd.solver import run

    calls = []

    def fake_run_case(case, level=None, out=None, restart=None, initial_flow=None,
                      progress=None, motion=None, threads=0):
        calls.append({"out": out, "restart": restart, "initial_flow": initial_flow})
        assert motion == kinematics_for(m.case, p) and threads == 3
        if restart is not None and Path(restart).read_text() == "broken":
            raise run.RestartMismatch(f"{restart}: the run file holds no checkpoint")
        Path(out).write_text("run file")
        return AnalyticAero(hoverfly_case).evaluate(EvalPoint.from_case(case))

    monkeypatch.setattr(run, "run_case", fake_run_case)
    m = CFDAero(hoverfly_case, "smoke", tmp_path)
    p = EvalPoint.from_case(hoverfly_case).perturbed("w", 0.05)
    m.evaluate(p, restart="flow.h5", threads=3)
    out = m.run_file(p)
    assert calls[-1] == {"out": out, "restart": None, "initial_flow": "flow.h5"}
    m.evaluate(p, restart="flow.h5", threads=3)
    assert calls[-1] == {"out": out, "restart": out, "initial_flow": None}
    out.write_text("broken")
    lines = []
    r = m.evaluate(p, restart="flow.h5", progress=lines.append, threads=3)
    assert calls[-2]["restart"] == out and calls[-1]["initial_flow"] == "flow.h5"
    assert "starting again" in lines[0]
    assert r.meta["model"] == "analytic"  # whatever run_case returned comes back


def _busy_point(case):
    return EvalPoint.from_case(case).perturbed("Phi", math.radians(3.0)).perturbed(
        "alpha1", math.radians(-2.0)).perturbed("alpha2", math.radians(1.5)).perturbed(
        "phi_bar", math.radians(2.5)).perturbed("u", 0.05).perturbed("w", -0.04).perturbed(
        "q", 0.3)


def test_both_models_fly_one_kinematics(hoverfly_case, tmp_path):
    """The CFD and the quasi-steady model turn a point into its wing motion by
    one function; the case the CFD records for the point describes the same
    motion (to rounding through degrees)."""
    p = _busy_point(hoverfly_case)
    kin = kinematics_for(hoverfly_case, p)
    cfd = CFDAero(hoverfly_case, "smoke", tmp_path)
    recorded = FlappingKinematics.from_case(cfd.case_for(p))
    for s in np.linspace(0.0, 1.0, 17):
        a, b = kin.frame(s * kin.tau_c), recorded.frame(s * kin.tau_c)
        for name in ("R_bw", "origin_b", "V", "Omega", "dV", "dOmega"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12,
                                       err_msg=name)
    qs = QuasiSteadyAero(hoverfly_case)
    assert qs.evaluate(p).X == qs.model.evaluate(kin).X


def test_store_identity_is_the_physics_signature(hoverfly_case, tmp_path):
    """The run store reuses CFD runs by the same signature the restart check
    uses: run controls and [quasi_steady] do not change it, the flow's keys do."""
    base = CFDAero(hoverfly_case, "smoke", tmp_path).settings()
    same = [hoverfly_case.with_values(cfd={"max_cycles": 20, "periodic_tolerance": 0.001}),
            hoverfly_case.with_values(quasi_steady={"cl_rate": 2.5}),
            hoverfly_case.with_values(case={"name": "renamed"})]
    for c in same:
        assert CFDAero(c, "smoke", tmp_path).settings() == base
    for change in ({"cfd": {"beta": 20.0}}, {"fluid": {"kinematic_viscosity_m2_s": 1.6e-5}},
                   {"wing": {"pitch_axis": 0.3}}):
        assert CFDAero(hoverfly_case.with_values(**change), "smoke", tmp_path).settings() != base
    assert CFDAero(hoverfly_case, "coarse", tmp_path).settings() != base
    # what each point sets never identifies the runs
    moved = hoverfly_case.with_values(kinematics={"alpha_d_deg": 20.0},
                                      controls={"delta_alpha2_deg": 1.0})
    assert CFDAero(moved, "smoke", tmp_path).settings() == base
