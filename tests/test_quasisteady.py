"""Quasi-steady blade-element model (flapcfd.wing.quasisteady, derivs.aero_qs):
known limits, mirror symmetry, the hover balance, derivative signs against
the published CFD (docs/method.md §9) and the whole pipeline in seconds."""

import math
import time

import numpy as np
import pytest

from flapcfd.config import ConfigError
from flapcfd.wing.kinematics import FlappingKinematics, FrameState, TranslatingWing, mirror_frame
from flapcfd.wing.loads import body_loads, both_wings, coefficients
from flapcfd.wing.quasisteady import CoefficientCurves, QuasiSteadyModel

P = np.array([1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def model(hoverfly_case):
    return QuasiSteadyModel.from_case(hoverfly_case)


def _dickinson(alpha_deg):
    """The 1999 fit as printed (angles in degrees)."""
    a = np.radians
    return (0.225 + 1.58 * np.sin(a(2.13 * alpha_deg - 7.20)),
            1.92 - 1.55 * np.cos(a(2.04 * alpha_deg - 9.82)))


class _Fixed:
    """One given FrameState at every time (a motion frozen at an instant)."""

    period = None

    def __init__(self, state):
        self.state = state

    def frame(self, t):
        n = np.size(t)

        def tile(a):
            return np.broadcast_to(a, (n,) + np.shape(a)).copy()

        s = self.state
        return FrameState(t=np.asarray(t, float), R_bw=tile(s.R_bw), origin_b=tile(s.origin_b),
                          V=tile(s.V), Omega=tile(s.Omega), dV=tile(s.dV), dOmega=tile(s.dOmega))


class _Mirrored:
    """The left wing: the mirror image of a motion's frame."""

    def __init__(self, motion):
        self.motion = motion
        self.period = motion.period

    def frame(self, t):
        return mirror_frame(self.motion.frame(t))


# ------------------------------------------------------------ known limits


def test_default_curves_are_the_published_fit():
    alpha = np.array([0.0, 9.0, 33.0, 45.0, 90.0])
    CL, CD = CoefficientCurves()(np.radians(alpha))
    CL_ref, CD_ref = _dickinson(alpha)
    np.testing.assert_allclose(CL, CL_ref, rtol=1e-13)
    np.testing.assert_allclose(CD, CD_ref, rtol=1e-13)
    assert CL[2] == pytest.approx(1.634, abs=1e-3)  # hoverfly's 33 deg


@pytest.mark.parametrize("alpha_deg", [5.0, 20.0, 33.0, 60.0, 85.0])
def test_translating_wing_returns_the_coefficient_curves(model, alpha_deg, hoverfly_case):
    """Constant speed and attitude: rotational and added-mass terms vanish and
    C_V, -C_H are the curve's C_L, C_D (reference area St = 2 S)."""
    motion = TranslatingWing(math.radians(alpha_deg), ramp_time=1.0)
    loads = model.wing_loads(motion, [1.5, 3.0, 7.0])
    for name in ("rotational", "added_mass"):
        F, M = loads.terms[name]
        assert np.max(np.abs(F)) < 1e-14 and np.max(np.abs(M)) < 1e-14
    CV, CH, _ = coefficients(loads.state, loads.force, loads.moment, model.St_c2)
    S_c2 = hoverfly_case.ref.S / hoverfly_case.ref.c**2
    scale = S_c2 / model.elements.area  # Gauss-Legendre area is S to 3e-6
    CL, CD = _dickinson(alpha_deg)
    np.testing.assert_allclose(CV * scale, CL, rtol=1e-12)
    np.testing.assert_allclose(-CH * scale, CD, rtol=1e-12)
    np.testing.assert_allclose(model.elements.area, S_c2, rtol=1e-5)
    np.testing.assert_allclose(loads.alpha, math.radians(alpha_deg), rtol=1e-12)


def test_translational_force_acts_at_the_centre_of_pressure(model):
    """The normal force's moment about the span axis puts it at the quarter
    chord: M_y = -(a - 1/4) Σwc² / Σwc · F_z for a uniform speed."""
    loads = model.wing_loads(TranslatingWing(math.radians(40.0), 1.0), [4.0])
    F, M = loads.terms["translational"]
    el = model.elements
    a = el.leading_edge / el.chord
    np.testing.assert_allclose(a, 0.2, rtol=1e-12)
    arm = (0.2 - 0.25) * np.sum(el.weight * el.chord**2) / el.area
    assert M[0, 1] == pytest.approx(-arm * F[0, 2], rel=1e-12)
    np.testing.assert_allclose(M[0, 0], np.sum(el.weight * el.r * el.chord) / el.area * F[0, 2],
                               rtol=1e-12)


def test_zero_angle_of_attack_gives_no_lift(model, hoverfly_case):
    """At α = 0 a symmetric plate has no lift, whatever the curve: the lift
    is odd in the signed angle of attack.  The Dickinson fit itself does not
    vanish there (C_L(0) = 0.027), so just above zero the model's lift is
    that curve value; a curve with C_L(0) = 0 (flat plate, 1.8 sin 2α) is
    continuous through zero."""
    at = [3.0]
    zero = model.wing_loads(TranslatingWing(0.0, 1.0), at)
    CV, CH, _ = coefficients(zero.state, zero.force, zero.moment, model.St_c2)
    assert CV[0] == 0.0
    CD0 = _dickinson(0.0)[1]
    assert -CH[0] * hoverfly_case.ref.S / hoverfly_case.ref.c**2 / model.elements.area == (
        pytest.approx(CD0, rel=1e-12))
    small = model.wing_loads(TranslatingWing(1e-9, 1.0), at)
    CV, _, _ = coefficients(small.state, small.force, small.moment, model.St_c2)
    scale = hoverfly_case.ref.S / hoverfly_case.ref.c**2 / model.elements.area
    assert CV[0] * scale == pytest.approx(_dickinson(0.0)[0], rel=1e-6)

    flat = hoverfly_case.with_values(quasi_steady={
        "cl_offset": 0.0, "cl_amplitude": 1.8, "cl_rate": 2.0, "cl_phase_deg": 0.0})
    plate = QuasiSteadyModel.from_case(flat)
    for alpha, expected in ((0.0, 0.0), (1e-4, 1.8 * math.sin(2e-4))):
        loads = plate.wing_loads(TranslatingWing(alpha, 1.0), at)
        CV, _, _ = coefficients(loads.state, loads.force, loads.moment, plate.St_c2)
        assert CV[0] * scale == pytest.approx(expected, rel=1e-6, abs=1e-15)


def test_added_mass_of_an_accelerating_plate(model):
    """During the start the only unsteady term is added mass: (π/4) ρ c² per
    unit span times the normal acceleration, against it."""
    alpha = math.radians(30.0)
    motion = TranslatingWing(alpha, ramp_time=2.0)
    t = np.array([0.5, 1.0, 1.5])
    loads = model.wing_loads(motion, t)
    accel = motion.frame(t).dV  # wing components of the carriage's acceleration
    el = model.elements
    m_a = 0.25 * np.pi * np.sum(el.weight * el.chord**2)
    F, _ = loads.terms["added_mass"]
    np.testing.assert_allclose(F[:, 2], -m_a * accel[:, 2], rtol=1e-12)
    np.testing.assert_allclose(accel[:, 2], np.sin(alpha) * np.linalg.norm(accel, axis=1),
                               rtol=1e-12)
    assert np.max(np.abs(F[:, :2])) < 1e-15  # no rotation: the impulse keeps its direction
    assert np.max(np.abs(loads.terms["rotational"][0])) < 1e-15


def test_rotational_force_of_a_pitching_plate(model):
    """Translation at speed U with pitch rate ω about the pitch axis: the
    Kramer force -π(3/4 - x̂0) U ω c² per unit span along z_w, C_rot = 1.728
    for the pitch axis at 0.2 c (Sane & Dickinson 2002)."""
    alpha, U, omega = math.radians(25.0), 1.3, 0.4
    state = FrameState(t=0.0, R_bw=np.eye(3), origin_b=np.zeros(3),
                       V=np.array([U * math.cos(alpha), 0.0, U * math.sin(alpha)]),
                       Omega=np.array([0.0, omega, 0.0]), dV=np.zeros(3), dOmega=np.zeros(3))
    loads = model.wing_loads(_Fixed(state), [0.0])
    el = model.elements
    C_rot = math.pi * (0.75 - 0.2)
    assert C_rot == pytest.approx(1.728, abs=1e-3)
    F, _ = loads.terms["rotational"]
    np.testing.assert_allclose(F[0], [0.0, 0.0, -C_rot * U * omega * np.sum(el.weight
                                                                            * el.chord**2)],
                               rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------ symmetry


def test_left_wing_is_the_mirror_image(model, hoverfly_case):
    """The model applied to the mirrored frame (left wing) gives the mirrored
    loads, P F and -P M, for an asymmetric stroke, a tilted stroke plane and
    body motion; both wings together have no side force, roll or yaw."""
    case = hoverfly_case.with_values(
        controls={"delta_alpha2_deg": 6.0, "delta_phi_bar_deg": 3.0},
        kinematics={"stroke_plane_deg": 15.0},
        body_motion={"u_plus": 0.1, "w_plus": -0.05, "q_plus": 0.3},
    )
    right = FlappingKinematics.from_case(case)
    t = right.period * np.arange(1, 61) / 60
    R = model.wing_loads(right, t)
    L = model.wing_loads(_Mirrored(right), t)
    F_r, M_r = body_loads(R.state, R.force, R.moment)
    F_l, M_l = body_loads(L.state, L.force, L.moment)
    np.testing.assert_allclose(F_l, F_r * P, atol=1e-12)
    np.testing.assert_allclose(M_l, -M_r * P, atol=1e-12)
    F, M = both_wings(R.state, R.force, R.moment)
    np.testing.assert_allclose(F, F_r + F_l, atol=1e-12)
    np.testing.assert_allclose(M, M_r + M_l, atol=1e-12)
    assert np.max(np.abs(F[:, 1])) == 0.0 and np.max(np.abs(M[:, [0, 2]])) == 0.0
    assert np.max(np.abs(F_r[:, 1])) > 0.1  # the single wing does have a side force


# ------------------------------------------------------------ hover


def test_hover_at_the_published_equilibrium(model, hoverfly_case):
    """At αd = αu = 33°, φ̄ = 2.4° the Drosophila fit gives C̄_V ≈ 2.02, 1.39
    times the weight W⁺ = 1.46 that the CFD balances there (its C_L(33°) =
    1.63 is above what the hoverfly's CFD implies); X̄⁺ and M̄⁺ stay small.
    The added-mass force, minus the rate of change of a periodic impulse,
    has zero cycle mean."""
    res = model.evaluate(hoverfly_case)
    W = hoverfly_case.ref.W_plus
    assert res.periodic and res.cycle_CV.shape == (1,)
    assert res.t[-1] == 1.0 and res.CV.shape == (model.samples_per_cycle,)
    assert 1.9 < -res.Z < 2.1 and -res.Z / W == pytest.approx(1.39, abs=0.02)
    assert abs(res.X) < 0.02 and abs(res.M) < 0.02
    terms = res.meta["terms"]
    total = sum(terms[k]["CV"] for k in terms)
    assert total == pytest.approx(-res.Z, rel=1e-12)
    assert terms["translational"]["CV"] == pytest.approx(2.02, abs=0.01)
    fine = model.evaluate(hoverfly_case, samples_per_cycle=1920).meta["terms"]["added_mass"]
    assert abs(terms["added_mass"]["CV"]) < 1e-3 and abs(fine["CV"]) < 1e-5
    assert abs(fine["CH"]) < 1e-10


def test_sample_count_converges(model, hoverfly_case):
    """Cycle means converge like N⁻² (kinks of the flip acceleration); the
    default 240 samples are within 3e-4 of the limit."""
    kin = FlappingKinematics.from_case(hoverfly_case.with_values(body_motion={"u_plus": 0.1}))
    fine = model.evaluate(kin, 3840)
    res = model.evaluate(kin)
    for a, b in ((res.Z, fine.Z), (res.X, fine.X), (res.M, fine.M)):
        assert abs(a - b) < 3e-4


def test_added_mass_choices(hoverfly_case):
    """'normal' (Sane & Dickinson 2001, normal part only) has a spurious mean
    lift of about 0.4 in hover; 'none' drops the term; translation is the same."""
    res = {}
    for choice in ("impulse", "normal", "none"):
        m = QuasiSteadyModel.from_case(hoverfly_case.with_values(quasi_steady={
            "added_mass": choice}))
        res[choice] = m.evaluate(hoverfly_case).meta["terms"]
    assert res["normal"]["added_mass"]["CV"] == pytest.approx(0.42, abs=0.03)
    assert res["none"]["added_mass"] == {"CV": 0.0, "CH": 0.0, "CM": 0.0}
    assert res["normal"]["translational"] == res["impulse"]["translational"]


# ------------------------------------------------------------ derivatives


@pytest.fixture(scope="module")
def qs_equilibrium(hoverfly_case):
    from derivs.aero_qs import quasi_steady_initial_guess

    return quasi_steady_initial_guess(hoverfly_case)


def test_quasi_steady_trim(qs_equilibrium, hoverfly_case):
    """The quasi-steady equilibrium: lower angles of attack than the CFD's 33°
    (the fit lifts more), φ̄ close to the published 2.4°."""
    from derivs.problem import EvalPoint
    from derivs.aero_qs import QuasiSteadyAero

    a_d, a_u, phi_bar = qs_equilibrium
    res = QuasiSteadyAero(hoverfly_case).evaluate(
        EvalPoint(alpha_d=a_d, alpha_u=a_u, phi_bar=phi_bar, Phi=math.radians(90.0)))
    assert max(abs(res.X), abs(res.Z + hoverfly_case.ref.W_plus), abs(res.M)) < 0.01
    assert 15.0 < math.degrees(a_d) < 25.0 and 15.0 < math.degrees(a_u) < 25.0
    assert 1.0 < math.degrees(phi_bar) < 4.0


def test_derivative_signs_match_the_published_ones(qs_equilibrium, hoverfly_case):
    """Central differences at the quasi-steady equilibrium: the signs of the
    large published derivatives (|value| > 0.1, docs/method.md §9) except M_α2, which
    the quasi-steady model gets negative (docs/quasi-steady.md)."""
    from derivs.problem import EvalPoint
    from derivs.aero_qs import QuasiSteadyAero

    aero = QuasiSteadyAero(hoverfly_case)
    a_d, a_u, phi_bar = qs_equilibrium
    eq = EvalPoint(alpha_d=a_d, alpha_u=a_u, phi_bar=phi_bar, Phi=math.radians(90.0))
    steps = {"u": 0.02, "w": 0.02, "q": 0.05, "Phi": 0.02, "alpha1": 0.02, "phi_bar": 0.02,
             "alpha2": 0.02}

    def d(force, var):
        hi, lo = (aero.evaluate(eq.perturbed(var, s * steps[var])) for s in (1.0, -1.0))
        return (getattr(hi, force) - getattr(lo, force)) / (2.0 * steps[var])

    negative = [("X", "u"), ("Z", "w"), ("X", "q"), ("Z", "Phi"), ("Z", "alpha1"),
                ("X", "phi_bar"), ("M", "phi_bar"), ("X", "alpha2"), ("M", "q")]
    for force, var in negative:
        assert d(force, var) < -0.1, (force, var)
    assert d("M", "u") > 0.5
    assert d("M", "alpha2") < 0.0  # published +0.53: the known disagreement


# ------------------------------------------------------------ case table


def test_case_table_errors(hoverfly_case):
    with pytest.raises(ConfigError, match=r"quasi_steady\.added_mass = 'some'"):
        hoverfly_case.with_values(quasi_steady={"added_mass": "some"})
    with pytest.raises(ConfigError, match=r"unknown key quasi_steady\.cl_ofset"):
        hoverfly_case.with_values(quasi_steady={"cl_ofset": 0.0})
    bad = hoverfly_case.with_values(quasi_steady={"coefficient_table": [[0, 0, 0], [90, 0, 2]]})
    with pytest.raises(ConfigError, match=r"quasi_steady\.coefficient_table is given"):
        QuasiSteadyModel.from_case(bad)
    short = hoverfly_case.with_values(quasi_steady={
        "curves": "table", "coefficient_table": [[0, 0, 0], [60, 1, 2]]})
    with pytest.raises(ConfigError, match=r"cover 0\.\.90"):
        QuasiSteadyModel.from_case(short)


def test_coefficient_table_replaces_the_fit(hoverfly_case):
    rows = [[float(a), *map(float, _dickinson(a))] for a in range(0, 91, 1)]
    tab = QuasiSteadyModel.from_case(hoverfly_case.with_values(quasi_steady={
        "curves": "table", "coefficient_table": rows}))
    fit = QuasiSteadyModel.from_case(hoverfly_case)
    a, b = tab.evaluate(hoverfly_case), fit.evaluate(hoverfly_case)
    assert a.Z == pytest.approx(b.Z, rel=2e-4)
    assert tab.settings()["table"][1][0] == pytest.approx(math.radians(1.0))


# ------------------------------------------------------------ pipeline


def test_pipeline_end_to_end_in_seconds(repo_root, tmp_path, capsys):
    """``derivs run CASE --aero quasi-steady``: trim, series, fits, derivatives
    and the linear analysis (the wall time is printed, not asserted)."""
    import json

    from derivs.cli import main

    out = tmp_path / "qs.h5"
    t0 = time.perf_counter()
    rc = main(["run", str(repo_root / "cases" / "hoverfly.toml"), "--aero", "quasi-steady",
               "--out", str(out), "--json"])
    wall = time.perf_counter() - t0
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    summary = json.loads(captured.out)
    with capsys.disabled():
        print(f"\nderivs run --aero quasi-steady: {wall:.2f} s, "
              f"{summary['evaluations']['evaluated']} evaluations")
    eq = summary["equilibrium"]
    assert eq["converged"] and summary["aero_model"] == "quasi-steady"
    assert eq["alpha_d_deg"] == pytest.approx(19.9, abs=0.5)  # degrees in the summary
    d = summary["derivatives"]
    assert d["stability"]["Xu"] < 0 and d["control"]["Mphibar"] < 0 and d["control"]["ZPhi"] < 0
    assert summary["evaluations"]["evaluated"] > 30 and out.is_file()
