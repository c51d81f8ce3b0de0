"""Free flight (derivs.flight, docs/free-flight.md): the wing motion with
time-varying body motion and controls, the rigid body and its coupling in
time, the hover's periodic oscillation, the control schedule, the linear
comparison and fit, the quasi-steady flight against the quasi-steady
pipeline, and the command with its file, checkpoints and resume."""

import json
import re
import math
from dataclasses import replace

import numpy as np
import pytest

from flapcfd.wing.kinematics import BodyMotion, FlappingKinematics, FreeKinematics

from derivs.case import load_derivs_case
from derivs.flight.body import Coupler, RigidBody, periodic_oscillation
from derivs.flight.control import ControlSchedule, Controller
from derivs.flight.linear import fit_flight, linear_flight, sampled_eigenvalues
from derivs.flight.simfile import Source, load_source, read_simulation, run_simulation
from derivs.flight.simulate import FlightSettings
from derivs.linear import analyze
from derivs.resultsfile import load_derivative_set


@pytest.fixture(scope="module")
def dcase(repo_root):
    return load_derivs_case(repo_root / "cases" / "hoverfly.toml")


@pytest.fixture(scope="module")
def qs_source(dcase):
    """The case's quasi-steady pipeline (equilibrium, derivatives, designs)."""
    return load_source(dcase, None, "quasi-steady")


@pytest.fixture(scope="module")
def published(repo_root, dcase):
    """The published derivatives with the case's unrounded m⁺, I_y⁺, g⁺ (the
    published set carries them rounded, which the body's own would not match)."""
    dset = load_derivative_set(repo_root / "cases" / "hoverfly-published-derivatives.toml")
    ref = dcase.case.ref
    return analyze(replace(dset, m_plus=ref.m_plus, Iy_plus=ref.Iy_plus, g_plus=ref.g_plus))


# --------------------------------------------------------------------------- kinematics


def _constant(u, w, q):
    def body(t):
        t = np.asarray(t, dtype=float)
        one = np.ones(t.shape)
        return BodyMotion(v_cm=np.stack([u * one, 0 * one, w * one], -1),
                          dv_cm=np.zeros(t.shape + (3,)), q=q * one, dq=0 * one)
    return body


def _controls(c, dc=None, ddc=None):
    c = np.asarray(c, dtype=float)

    def signal(t):
        t = np.asarray(t, dtype=float)
        z = np.zeros(t.shape + (4,))
        return (z + c, z + (0 if dc is None else dc), z + (0 if ddc is None else ddc))
    return signal


def _same_frame(a, b, tol=1e-13):
    for name in ("R_bw", "origin_b", "V", "Omega", "dV", "dOmega"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=tol, rtol=0,
                                   err_msg=name)


def test_free_kinematics_at_constant_body_motion_and_controls_is_the_fixed_one(hoverfly_case):
    base = FlappingKinematics.from_case(hoverfly_case)
    tau = base.tau_c
    t = np.linspace(0.0, 2 * tau, 37)
    ctl = np.radians([3.0, -2.0, 1.5, 2.5])  # Phi, alpha1, phi_bar, alpha2
    q = 0.3 / tau
    free = FreeKinematics(base, _controls(ctl), _constant(0.05, -0.07, q))
    fixed = replace(base, Phi=base.Phi + ctl[0], phi_bar=base.phi_bar + ctl[2],
                    alpha_d=base.alpha_d + ctl[1] + ctl[3], alpha_u=base.alpha_u + ctl[1] - ctl[3],
                    u_plus=0.05, w_plus=-0.07, q=q)
    _same_frame(free.frame(t), fixed.frame(t))


def test_free_kinematics_rates_are_the_derivatives_of_the_motion(hoverfly_case):
    """Varying controls and body motion: dV, dOmega equal the time
    derivatives of the wing components of V and Omega (central
    differences), so the rates of the controls and of the body enter
    consistently."""
    base = FlappingKinematics.from_case(hoverfly_case)
    tau = base.tau_c
    w = 2 * math.pi / tau
    amp = np.radians([4.0, 3.0, -2.0, 5.0])

    def controls(t):
        t = np.asarray(t, dtype=float)[..., None]
        return amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)

    def body(t):
        t = np.asarray(t, dtype=float)
        z = np.zeros(t.shape)
        u, du = 0.03 * np.sin(0.7 * t), 0.021 * np.cos(0.7 * t)
        ww, dw = 0.02 * np.cos(0.4 * t), -0.008 * np.sin(0.4 * t)
        q, dq = 0.01 * np.sin(0.9 * t), 0.009 * np.cos(0.9 * t)
        return BodyMotion(np.stack([u, z, ww], -1), np.stack([du, z, dw], -1), q, dq)

    motion = FreeKinematics(base, controls, body)
    t = np.linspace(0.05, 1.9, 23) * tau
    h = 1e-5 * tau
    mid, lo, hi = motion.frame(t), motion.frame(t - h), motion.frame(t + h)
    np.testing.assert_allclose(mid.dV, (hi.V - lo.V) / (2 * h), atol=2e-6)
    np.testing.assert_allclose(mid.dOmega, (hi.Omega - lo.Omega) / (2 * h), atol=2e-6)
    # the orientation: dR/dt = R [Omega_rel]x, checked through R^T dR/dt antisymmetric part
    Rdot = (hi.R_bw - lo.R_bw) / (2 * h)
    W = np.einsum("...ji,...jk->...ik", mid.R_bw, Rdot)
    np.testing.assert_allclose(W + np.swapaxes(W, -1, -2), 0.0, atol=1e-7)


# --------------------------------------------------------------------------- the body


def _fly(body, loads, y0, n, h):
    c = Coupler(body, h, y0, loads(0.0, y0))
    for k in range(n):
        y_pred, _ = c.predict()
        c.correct(y_pred, loads((k + 1) * h, y_pred))
    return c.y


def test_without_aerodynamics_the_body_falls_with_g_exactly():
    body = RigidBody(m=64.24, Iy=11.65, g=0.0227)
    T, n = 3.0, 60
    y = _fly(body, lambda t, y: np.zeros(3), np.zeros(6), n, T / n)
    np.testing.assert_allclose(y, [0, body.g * T, 0, 0, 0, 0.5 * body.g * T**2], atol=1e-14)


def test_under_a_constant_force_the_body_follows_the_closed_form():
    body = RigidBody(m=64.24, Iy=11.65, g=0.0227)
    F = np.array([0.3, -1.2, 0.0])
    T, n = 2.5, 40
    y = _fly(body, lambda t, y: F, np.array([0.01, -0.02, 0, 0, 0, 0]), n, T / n)
    a = np.array([F[0] / body.m, F[1] / body.m + body.g])
    v0 = np.array([0.01, -0.02])
    np.testing.assert_allclose(y[:2], v0 + a * T, atol=1e-14)
    np.testing.assert_allclose(y[[4, 5]], v0 * T + 0.5 * a * T**2, atol=1e-13)


def test_a_constant_moment_turns_the_body_axes_not_the_flight_path():
    """No force, no gravity, a constant moment: θ = M t²/(2 I) exactly; the
    body-axis velocity turns so that the earth-frame velocity stays, to the
    scheme's second order."""
    body = RigidBody(m=64.24, Iy=11.65, g=0.0)
    M, T = 2.0, 2.0
    errs = []
    for n in (50, 100, 200):
        y = _fly(body, lambda t, y: np.array([0.0, 0.0, M]), np.array([0.02, 0, 0, 0, 0, 0]),
                 n, T / n)
        th = M * T**2 / (2 * body.Iy)
        assert y[3] == pytest.approx(th, abs=1e-13)
        assert y[2] == pytest.approx(M * T / body.Iy, abs=1e-13)
        earth = np.array([y[0] * math.cos(y[3]) + y[1] * math.sin(y[3]),
                          -y[0] * math.sin(y[3]) + y[1] * math.cos(y[3])])
        errs.append(np.abs(earth - [0.02, 0.0]).max())
    order = np.log2(np.array(errs[:-1]) / errs[1:])
    assert np.all(order > 1.8), (errs, order)


def test_the_periodic_oscillation_is_the_zero_mean_integral_of_the_loads():
    body = RigidBody(m=64.0, Iy=12.0, g=0.0)
    n = 96
    t = np.arange(1, n + 1) / n
    w = 2 * math.pi
    loads = np.column_stack([0.5 * np.cos(w * t), -1.46 + 0.8 * np.sin(2 * w * t),
                             0.3 * np.sin(w * t)])
    x = periodic_oscillation(loads, body)
    np.testing.assert_allclose(x[:, 0], 0.5 / (body.m * w) * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(x[:, 1], -0.8 / (body.m * 2 * w) * np.cos(2 * w * t), atol=1e-15)
    np.testing.assert_allclose(x[:, 2], -0.3 / (body.Iy * w) * np.cos(w * t), atol=1e-15)
    np.testing.assert_allclose(x[:, 3], -0.3 / (body.Iy * w**2) * np.sin(w * t), atol=1e-15)


# --------------------------------------------------------------------------- controls


def test_the_control_schedule_blends_smoothly_and_refuses_overlaps():
    s = ControlSchedule(0.25)
    v1, v2 = np.array([0.1, 0, -0.2, 0.05]), np.array([-0.1, 0.02, 0, 0])
    s.update(0.0, v1)
    s.update(1.0, v2)
    c, dc, ddc = s(np.array([0.0, 0.25, 0.5, 1.0, 1.125, 1.25, 3.0]))
    np.testing.assert_allclose(c[0], 0.0)
    np.testing.assert_allclose(c[1], v1)
    np.testing.assert_allclose(c[3], v1)
    np.testing.assert_allclose(c[4], 0.5 * (v1 + v2))
    np.testing.assert_allclose(c[6], v2)
    np.testing.assert_allclose(dc[[0, 1, 2, 3, 5, 6]], 0.0, atol=1e-15)
    tt = np.linspace(1.01, 1.24, 9)
    h = 1e-6
    np.testing.assert_allclose(s(tt)[1], (s(tt + h)[0] - s(tt - h)[0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(s(tt)[2], (s(tt + h)[1] - s(tt - h)[1]) / (2 * h), atol=1e-4)
    with pytest.raises(ValueError, match="overlaps"):
        s.update(1.1, v1)


def test_the_controller_clips_to_its_limit():
    K = np.zeros((4, 4))
    K[2, 0] = 50.0
    c = Controller("test", K, limit=math.radians(5.0))
    np.testing.assert_allclose(c(np.array([0.001, 0, 0, 0]))[2], 0.05)
    assert c(np.array([1.0, 0, 0, 0]))[2] == pytest.approx(math.radians(5.0))


# --------------------------------------------------------------------------- linear theory


def test_sampled_feedback_tends_to_the_continuous_design_for_slow_modes(published):
    """With the loop much faster than... the per-beat update of a design on
    the published model lands near eig(A + B K); the fit of the linear
    flight recovers the sampled eigenvalues."""
    d = published.designs["Phi+phi_bar"]
    lam = sampled_eigenvalues(published.model, d.K, 0.25)
    cont = np.sort(d.closed_loop_eigenvalues.real)[::-1]
    assert lam[0].real == pytest.approx(cont[0], rel=0.1)
    x, c = linear_flight(published.model, np.array([0.005, 0, 0, 0]), np.arange(0, 41.0),
                         Controller(d.name, d.K), 0.25)
    fit = fit_flight(x, skip=0, lags=2)
    assert fit.eigenvalues[0].real == pytest.approx(lam[0].real, rel=1e-4)


def test_the_fit_recovers_the_open_loop_mode_of_the_linear_flight(published):
    x, _ = linear_flight(published.model, np.array([0.005, 0, 0, 0]), np.arange(0, 31.0))
    fit = fit_flight(x, skip=2)
    lam1 = published.eigenvalues[np.argmax(published.eigenvalues.real)]
    assert fit.growth_rate == pytest.approx(lam1.real, rel=1e-6)
    assert fit.period == pytest.approx(2 * math.pi / abs(lam1.imag), rel=1e-6)


# --------------------------------------------------------------------------- flights


def test_the_analytic_flight_reproduces_the_linear_response(dcase, published):
    """The analytic stand-in (the published derivatives, no within-beat
    oscillation): the simulated beat starts equal the linear flight to
    within the body's second-order terms, which shrink with the disturbance."""
    src = Source("", "", None, published)
    errs = []
    for du in (2e-3, 1e-3):
        r = run_simulation(dcase, "analytic", FlightSettings(beats=20, initial={"u": du},
                                                              steps_per_beat=48), source=src)
        lin = r.linear_x[::48]
        errs.append(np.abs(r.beat_start - lin).max() / np.abs(lin).max())
    assert errs[1] < 1.5e-3
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.05)  # second order in the amplitude


def test_the_coupling_is_second_order_in_time(dcase, qs_source):
    """Quasi-steady flight, 3 beats after a release: the state's error
    against 384 steps per beat falls by ~4 per halving of the step."""
    def end(n):
        r = run_simulation(dcase, "quasi-steady", FlightSettings(
            beats=3, initial={"u": 0.005, "q": 0.01}, steps_per_beat=n), source=qs_source)
        return r.y[-1, :4]

    ref = end(384)
    e = [np.abs(end(n) - ref).max() for n in (24, 48, 96)]
    order = np.log2(np.array(e[:-1]) / e[1:])
    assert np.all((order > 1.7) & (order < 2.6)), (e, order)


def test_quasi_steady_open_loop_grows_like_the_quasi_steady_pipelines_mode(dcase, qs_source):
    r = run_simulation(dcase, "quasi-steady", FlightSettings(beats=40, initial={"u": 0.005},
                                                             steps_per_beat=48),
                       source=qs_source)
    lam = qs_source.analysis.eigenvalues
    lam1 = lam[np.argmax(lam.real)]
    assert r.fit.growth_rate == pytest.approx(lam1.real, rel=0.10)
    assert r.fit.period == pytest.approx(2 * math.pi / abs(lam1.imag), rel=0.10)
    # the body oscillates within the beat, which the averaged model ignores
    assert r.within_beat["q"] > np.abs(r.beat_start[:, 2]).max()


@pytest.fixture(scope="module")
def heavy(tmp_path_factory, repo_root):
    """The hoverfly ten times heavier (mass and inertia) under a tenth of the
    gravity: the same weight, trim and derivatives, a tenth of the
    within-beat oscillation of the body."""
    path = tmp_path_factory.mktemp("heavy") / "heavy.toml"
    path.write_text(f'[case]\nname = "heavy"\nextends = "{repo_root / "cases" / "hoverfly.toml"}"'
                    "\n[insect]\nmass_mg = 273.0\nIb_kg_m2 = 2.4e-9\n[fluid]\n"
                    "gravity_m_s2 = 0.981\n")
    dc = load_derivs_case(path)
    return dc, load_source(dc, None, "quasi-steady")


def test_quasi_steady_closed_loop_decays_like_the_design(heavy, dcase, qs_source):
    """The study's design flown with the quasi-steady model decays within
    15 % of the linear theory of the law flown (updated per beat, the
    sampled-data eigenvalues).  Where the body's within-beat oscillation is
    small (the heavy body) the loop decays at the design's rate; the real
    hoverfly's oscillation slows the decay, and needs a fine step to be
    resolved (−0.100, −0.110, −0.116 at 48, 96, 384 steps per beat;
    docs/free-flight.md)."""
    rates = {}
    flights = {"heavy": (heavy, 48), "hoverfly": ((dcase, qs_source), 384)}
    for name, ((dc, src), n) in flights.items():
        r = run_simulation(dc, "quasi-steady", FlightSettings(beats=30, initial={"u": 0.005},
                                                             steps_per_beat=n),
                           source=src, control="Phi+phi_bar")
        rates[name] = (r.fit.dominant, r.eigenvalues["design"].real.max(),
                       r.eigenvalues["sampled"].real.max())
        # stabilized: settling (on a free-flight equilibrium that may differ
        # from the held-body trim), the beat-to-beat changes die out
        step = np.abs(np.diff(r.beat_mean, axis=0))
        assert np.all(step[-1] < 0.25 * step.max(axis=0))
    fit, design, sampled = rates["heavy"]
    assert fit == pytest.approx(design, rel=0.15)
    assert fit == pytest.approx(sampled, rel=0.15)
    fit, design, sampled = rates["hoverfly"]
    assert fit == pytest.approx(sampled, rel=0.15)
    assert design < sampled < fit < 0.0


# --------------------------------------------------------------------------- the command


def _cli(*args):
    from derivs.cli import main

    return main([str(a) for a in args])


def test_simulate_json_file_and_resume(tmp_path, repo_root, capsys):
    case = repo_root / "cases" / "hoverfly.toml"
    out = tmp_path / "flight.h5"
    common = ["simulate", case, "--aero", "quasi-steady", "--initial", "u=0.005",
              "--control", "Phi+phi_bar", "--steps-per-beat", 24, "--out", out, "--json"]
    assert _cli(*common, "--beats", 3, "--figures") == 0
    figures = tmp_path / "flight_figures"
    assert {p.name for p in figures.iterdir()} == {"states.png", "controls.png", "path.png",
                                                    "report.md"}
    assert "states.png" in (figures / "report.md").read_text()
    first = json.loads(capsys.readouterr().out)
    for key in ("t", "u", "w", "q", "theta", "controls", "linear", "fit"):
        assert key in first
    assert set(first["controls"]) == {"Phi", "alpha1", "phi_bar", "alpha2"}
    assert first["t"][-1] == pytest.approx(3.0)
    assert {"growth_rate", "period"} <= set(first["fit"] or {"growth_rate": 0, "period": 0})
    assert _cli(*common, "--beats", 5) == 0  # continues from the checkpoint
    resumed = json.loads(capsys.readouterr().out)
    assert _cli(*common[:-3], "--out", tmp_path / "straight.h5", "--json", "--beats", 5) == 0
    straight = json.loads(capsys.readouterr().out)
    np.testing.assert_array_equal(resumed["u"], straight["u"])
    np.testing.assert_array_equal(resumed["controls"]["phi_bar"],
                                  straight["controls"]["phi_bar"])
    sim = read_simulation(out)
    assert sim["attrs"]["status"] == "finished"
    assert sim["beats"]["start"].shape == (6, 4)
    # another flight into the same file is refused
    assert _cli("simulate", case, "--initial", "u=0.01", "--beats", 2, "--out", out) == 2
    assert "another flight" in capsys.readouterr().err


def test_simulate_bad_options_name_what_is_wrong(repo_root, capsys):
    case = repo_root / "cases" / "hoverfly.toml"
    assert _cli("simulate", case, "--beats", 2, "--initial", "v=0.1") == 2
    assert "--initial" in capsys.readouterr().err
    assert _cli("simulate", case, "--beats", 2, "--control", "nonsense") == 2
    err = capsys.readouterr().err
    assert "nonsense" in err and "Phi+phi_bar" in err
    assert _cli("simulate", case, "--aero", "cfd", "--beats", 2) == 2
    assert "--from" in capsys.readouterr().err


# --------------------------------------------------------------------------- the CFD


@pytest.fixture(scope="module")
def cfd_source(tmp_path_factory, dcase, published):
    """A CFD 'results' source on smoke: one periodic-enough cycle of the
    hover at the case's kinematics in a run store, the published analysis."""
    from derivs.aero import CFDAero
    from derivs.problem import EvalPoint, kinematics_for
    from flapcfd.solver.run import run_case

    runs = tmp_path_factory.mktemp("runs")
    point = EvalPoint.from_case(dcase.case)
    cfd = CFDAero(dcase.case, "smoke", runs)
    run_case(cfd.case_for(point), level="smoke", cycles=1, out=cfd.run_file(point),
             progress=None, motion=kinematics_for(dcase.case, point))
    return Source("", "cfd", point, published, runs=runs, level="smoke")


def test_cfd_flight_moves_the_body_and_resumes_exactly(tmp_path, dcase, cfd_source):
    """Two beats of CFD free flight on smoke; the same flight interrupted
    after its first beat and run again continues from the checkpoint to the
    same numbers, bit for bit."""
    settings = FlightSettings(beats=2, initial={"u": 0.005})
    straight = run_simulation(dcase, "cfd", settings, source=cfd_source,
                              out=tmp_path / "a.h5")
    assert straight.settings.steps_per_beat == 48
    assert np.all(np.isfinite(straight.y))
    assert np.ptp(straight.y[:, 2]) > 1e-3  # the body pitches within the beat
    assert np.isfinite(straight.solver["n_sub"]).all()

    def stop_after_first_beat(line):
        if line.startswith("beat 1/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match="the same command continues it"):
        run_simulation(dcase, "cfd", settings, source=cfd_source, out=tmp_path / "b.h5",
                       progress=stop_after_first_beat)
    assert read_simulation(tmp_path / "b.h5")["attrs"]["status"] == "running"
    resumed = run_simulation(dcase, "cfd", settings, source=cfd_source, out=tmp_path / "b.h5")
    np.testing.assert_array_equal(resumed.y, straight.y)
    np.testing.assert_array_equal(resumed.loads, straight.loads)


def test_the_schema_documents_the_simulation_file(tmp_path, repo_root, dcase, qs_source):
    """Every dataset and root attribute of a simulation file is named in
    docs/hdf5-schema.md's section, and every dataset has its units."""
    import h5py

    out = tmp_path / "sim.h5"
    run_simulation(dcase, "quasi-steady", FlightSettings(beats=8, initial={"u": 0.005},
                                                         steps_per_beat=24),
                   source=qs_source, control="Phi+phi_bar", out=out)
    text = (repo_root / "docs" / "hdf5-schema.md").read_text()
    section = text[text.index("## Simulation files"):]
    names = {t.strip("/") for t in re.findall(r"`([^`\n]+)`", section)}
    missing = []
    with h5py.File(out, "r") as f:
        missing += [a for a in f.attrs if a not in names and a not in text[:3000]]

        def visit(name, obj):
            if name.startswith(("checkpoint", "input")):
                return
            leaf = name.split("/")[-1]
            if isinstance(obj, h5py.Dataset):
                assert "units" in obj.attrs, name
                if name not in names and leaf not in names:
                    missing.append(name)
        f.visititems(visit)
    assert not missing, missing


def test_a_held_body_is_released_on_the_hover_oscillation(dcase, qs_source):
    """--hold: the body stays at rest for the held beats and is released on
    the oscillation of the last held beat plus the disturbance; the
    released flight equals one released at once (the memoryless model has
    nothing to remember of the hold)."""
    held = run_simulation(dcase, "quasi-steady", FlightSettings(
        beats=3, initial={"u": 0.005}, hold_beats=2, steps_per_beat=24), source=qs_source)
    at_once = run_simulation(dcase, "quasi-steady", FlightSettings(
        beats=3, initial={"u": 0.005}, steps_per_beat=24), source=qs_source)
    during = held.t < -1e-12
    assert during.sum() == 2 * 24
    np.testing.assert_array_equal(held.y[during], 0.0)
    np.testing.assert_allclose(held.reference, at_once.reference, rtol=1e-12)
    rel = ~during
    np.testing.assert_allclose(held.y[rel], at_once.y, rtol=1e-10, atol=1e-13)
    assert held.t[rel][0] == pytest.approx(0.0)
