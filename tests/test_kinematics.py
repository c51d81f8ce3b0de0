"""Kinematics (docs/method.md §3, §4, §7): flapping and flip identities, controls,
angles of attack, and the composed rigid motion against finite differences
of explicitly built inertial trajectories."""

import math

import numpy as np
import pytest

from flapcfd.wing.kinematics import (
    FlappingKinematics,
    FrameState,
    RevolvingWing,
    TranslatingWing,
    flip_law,
    mirror_frame,
)

P = np.diag([1.0, -1.0, 1.0])
D = np.diag([1.0, 1.0, -1.0])


@pytest.fixture(scope="module")
def kin(hoverfly_case):
    return FlappingKinematics.from_case(hoverfly_case)


def _general(hoverfly_case, **body):
    """Hoverfly with alpha_d != alpha_u, a tilted stroke plane and body motion."""
    case = hoverfly_case.with_values(
        controls={"delta_alpha2_deg": 8.0, "delta_phi_bar_deg": 4.0},
        kinematics={"stroke_plane_deg": 20.0},
        body_motion=body,
    )
    return FlappingKinematics.from_case(case)


def _Ry(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _vee(A):
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def _direction_angle(chord, v):
    return math.acos(np.dot(chord, v) / np.linalg.norm(v))


# --------------------------------------------------------------- phi and psi


def test_flip_law_ends():
    F, dF, ddF = flip_law(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(F, [0.0, 0.5, 1.0], atol=1e-15)
    np.testing.assert_allclose(dF, [0.0, 2.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ddF, [0.0, 0.0, 0.0], atol=1e-14)


def test_phi_at_reversals(kin):
    assert kin.phi(0.0) == pytest.approx(kin.phi_bar + kin.Phi / 2)  # dorsal: aft-most
    assert kin.phi(0.5) == pytest.approx(kin.phi_bar - kin.Phi / 2)
    assert kin.dphi(0.0) == pytest.approx(0.0, abs=1e-15)
    assert kin.dphi(0.5) == pytest.approx(0.0, abs=1e-15)
    assert np.all(kin.dphi(np.linspace(0.01, 0.49, 20)) < 0)  # downstroke: forward
    assert np.all(kin.dphi(np.linspace(0.51, 0.99, 20)) > 0)
    s = (np.arange(1000) + 0.5) / 1000
    assert kin.phi(s).mean() == pytest.approx(kin.phi_bar, abs=1e-12)
    assert kin.period == kin.tau_c


def test_psi_at_reversals_and_in_translation(hoverfly_case):
    k = _general(hoverfly_case)
    f = k.flip_fraction
    span = math.pi - k.alpha_d - k.alpha_u
    mid = 0.5 * math.pi + 0.5 * (k.alpha_d - k.alpha_u)
    rate0 = 2 * span / (f * k.tau_c)
    assert k.psi(0.0) == pytest.approx(mid)
    assert k.psi(0.5) == pytest.approx(mid)
    assert k.dpsi(0.0) == pytest.approx(-rate0)  # falls at the dorsal reversal
    assert k.dpsi(0.5) == pytest.approx(rate0)  # rises at the ventral one
    down = np.linspace(f / 2, 0.5 - f / 2, 11)
    up = np.linspace(0.5 + f / 2, 1 - f / 2, 11)
    np.testing.assert_allclose(k.psi(down), k.alpha_d, atol=1e-14)
    np.testing.assert_allclose(k.psi(up), math.pi - k.alpha_u, atol=1e-14)
    np.testing.assert_allclose(k.dpsi(np.r_[down, up]), 0.0, atol=1e-14)
    # periodic in s, dorsal flip straddles the cycle boundary
    s = np.linspace(-0.2, 0.2, 41)
    np.testing.assert_allclose(k.psi(s + 3.0), k.psi(s), atol=1e-12)
    assert k.psi(-f / 4) > mid > k.psi(f / 4)


@pytest.mark.parametrize("boundary", ["dorsal start", "dorsal end", "ventral start",
                                      "ventral end", "reversal", "cycle"])
def test_psi_continuous_through_flips(hoverfly_case, boundary):
    k = _general(hoverfly_case)
    f = k.flip_fraction
    s_b = {"dorsal start": 1 - f / 2, "dorsal end": f / 2, "ventral start": 0.5 - f / 2,
           "ventral end": 0.5 + f / 2, "reversal": 0.5, "cycle": 1.0}[boundary]
    eps = 1e-9  # in cycles
    dt_r = f * k.tau_c
    span = math.pi - k.alpha_d - k.alpha_u
    ddpsi_max = 2 * math.pi * span / dt_r**2
    # one-sided limits differ by no more than the largest next derivative allows
    # (rate 2 span/dt_r, second rate ddpsi_max, third 4 pi^2 span/dt_r^3)
    bounds = (2 * span / dt_r, ddpsi_max, 4 * math.pi**2 * span / dt_r**3)
    for fun, bound in zip((k.psi, k.dpsi, k.ddpsi), bounds):
        left, right = fun(s_b - eps), fun(s_b + eps)
        assert abs(right - left) <= 2 * eps * k.tau_c * bound * 1.001, (fun.__name__, left, right)
    values = k.ddpsi(np.linspace(0, 1, 2001))
    assert np.all(np.isfinite(values)) and np.max(np.abs(values)) <= ddpsi_max * (1 + 1e-12)
    assert np.max(np.abs(values)) > 0.99 * ddpsi_max


def test_angle_rates_match_finite_differences(hoverfly_case):
    k = _general(hoverfly_case)
    # off the flip ends, where the third derivative of psi jumps
    s = np.linspace(0.0, 1.0, 97) + 0.003
    h = 1e-5  # CFD time
    ds = h / k.tau_c
    for f0, f1, f2 in ((k.phi, k.dphi, k.ddphi), (k.psi, k.dpsi, k.ddpsi)):
        fd1 = (f0(s + ds) - f0(s - ds)) / (2 * h)
        fd2 = (f1(s + ds) - f1(s - ds)) / (2 * h)
        np.testing.assert_allclose(f1(s), fd1, rtol=0, atol=1e-8)
        np.testing.assert_allclose(f2(s), fd2, rtol=0, atol=1e-7)


def test_controls_from_case(hoverfly_case):
    base = FlappingKinematics.from_case(hoverfly_case)
    d = math.radians

    def with_controls(**c):
        return FlappingKinematics.from_case(hoverfly_case.with_values(controls=c))

    k = with_controls(delta_Phi_deg=10.0, delta_phi_bar_deg=-3.0)
    assert k.Phi == pytest.approx(base.Phi + d(10.0))
    assert k.phi_bar == pytest.approx(base.phi_bar - d(3.0))
    assert (k.alpha_d, k.alpha_u) == (base.alpha_d, base.alpha_u)
    k = with_controls(delta_alpha1_deg=5.0)
    assert k.alpha_d == pytest.approx(base.alpha_d + d(5.0))
    assert k.alpha_u == pytest.approx(base.alpha_u + d(5.0))
    k = with_controls(delta_alpha2_deg=5.0)
    assert k.alpha_d == pytest.approx(base.alpha_d + d(5.0))
    assert k.alpha_u == pytest.approx(base.alpha_u - d(5.0))
    assert base.alpha_d == pytest.approx(d(33.0)) and base.phi_bar == pytest.approx(d(2.4))
    k = FlappingKinematics.from_case(hoverfly_case.with_values(body_motion={"q_plus": 0.5}))
    assert k.q == pytest.approx(0.5 / hoverfly_case.ref.tau_c)
    # the reference speed U stays that of the uncontrolled stroke (mean r2 speed scales)
    assert hoverfly_case.with_values(controls={"delta_Phi_deg": 10.0}).ref.U == pytest.approx(
        hoverfly_case.ref.U)


def test_invalid_parameters():
    with pytest.raises(ValueError, match="flip_fraction"):
        FlappingKinematics(Phi=1.0, phi_bar=0.0, alpha_d=0.5, alpha_u=0.5, tau_c=7.0,
                           flip_fraction=0.6)
    with pytest.raises(ValueError, match="tau_c"):
        FlappingKinematics(Phi=1.0, phi_bar=0.0, alpha_d=0.5, alpha_u=0.5, tau_c=0.0)


# ---------------------------------------------------------- wing orientation


def test_R_bw_is_a_rotation_with_the_documented_axes(hoverfly_case):
    k = _general(hoverfly_case)
    t = np.linspace(0, k.tau_c, 50)
    st = k.frame(t)
    R = st.R_bw
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    b = k.beta
    ex, ez = np.array([math.cos(b), 0, math.sin(b)]), np.array([-math.sin(b), 0, math.cos(b)])
    phi, psi = k.phi(t / k.tau_c)[:, None], k.psi(t / k.tau_c)[:, None]
    e_s = np.cos(phi) * [0, 1, 0] - np.sin(phi) * ex
    e_f = np.cos(phi) * ex + np.sin(phi) * np.array([0, 1, 0])
    np.testing.assert_allclose(R[..., 1], e_s, atol=1e-14)
    np.testing.assert_allclose(R[..., 0], np.cos(psi) * e_f - np.sin(psi) * ez, atol=1e-14)
    # at the dorsal reversal the span points aft of y (phi > 0 towards the tail)
    assert k.frame(0.0).R_bw[0, 1] < 0
    np.testing.assert_allclose(k.frame(0.0).origin_b, hoverfly_case.ref.r_hinge)


def test_batched_frame_equals_single_instants(hoverfly_case):
    k = _general(hoverfly_case, u_plus=0.2, q_plus=0.4)
    t = np.array([0.3, 2.0, 5.5])
    batch = k.frame(t)
    for i, ti in enumerate(t):
        one = k.frame(ti)
        assert one.t == ti and one.R_bw.shape == (3, 3) and one.V.shape == (3,)
        for name in ("R_bw", "origin_b", "V", "Omega", "dV", "dOmega"):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(one, name))
    x = np.array([[0.1, 2.0, 0.0], [-0.5, 4.0, 0.01]])
    assert batch.wall_velocity(x).shape == (3, 2, 3)
    np.testing.assert_allclose(batch.wall_velocity(x)[1], k.frame(t[1]).wall_velocity(x))
    np.testing.assert_allclose(batch.acceleration(x)[2], k.frame(t[2]).acceleration(x))


def test_flapping_rotation_matches_finite_differences_of_R_bw(hoverfly_case):
    """dR_bw/dt = [omega_rel]x R_bw, i.e. Omega_w = vee(R^T dR/dt) without body motion."""
    k = _general(hoverfly_case)
    h = 1e-5
    worst = 0.0
    for t in np.linspace(0, k.tau_c, 23):
        st = k.frame(t)
        dR = (k.frame(t + h).R_bw - k.frame(t - h).R_bw) / (2 * h)
        err = np.abs(_vee(st.R_bw.T @ dR) - st.Omega).max()
        worst = max(worst, err)
    assert worst < 1e-9


# --------------------------------------------- composed motion vs inertial

def _trajectory(motion, body_velocity, q):
    """Explicit inertial kinematics for body motion with CM velocity of
    constant body components (u, 0, w) and rotation q about body y: the body
    attitude is Ry(q t) (nose-up for q > 0), the CM at the integral of
    Ry(q tau) v dtau.  Returns R_iw(t) and X(t, x) for wing points x."""
    u, w = body_velocity

    def cm(t):
        if q == 0.0:
            return np.array([u, 0.0, w]) * t
        c, s = math.cos(q * t), math.sin(q * t)
        K = np.array([[s, 0, 1 - c], [0, q * t, 0], [c - 1, 0, s]]) / q
        return K @ np.array([u, 0.0, w])

    def R_iw(t):
        return _Ry(q * t) @ motion.frame(t).R_bw

    def X(t, x):
        st = motion.frame(t)
        return cm(t) + _Ry(q * t) @ (st.origin_b + st.R_bw @ x)

    return R_iw, X


def _fd_errors(motion, R_iw, X, times, points):
    """Largest differences between the FrameState and finite differences of
    the inertial trajectory (wing components)."""
    h1, h2 = 1e-5, 1e-4
    errs = dict.fromkeys(("Omega", "V", "velocity", "acceleration", "dV", "dOmega"), 0.0)
    for t in times:
        st = motion.frame(t)
        R = R_iw(t)
        dR = (R_iw(t + h1) - R_iw(t - h1)) / (2 * h1)
        errs["Omega"] = max(errs["Omega"], np.abs(_vee(R.T @ dR) - st.Omega).max())
        v0 = R.T @ (X(t + h1, np.zeros(3)) - X(t - h1, np.zeros(3))) / (2 * h1)
        errs["V"] = max(errs["V"], np.abs(v0 - st.V).max())
        for x in points:
            v = R.T @ (X(t + h1, x) - X(t - h1, x)) / (2 * h1)
            a = R.T @ (X(t + h2, x) - 2 * X(t, x) + X(t - h2, x)) / h2**2
            errs["velocity"] = max(errs["velocity"], np.abs(v - st.wall_velocity(x)).max())
            errs["acceleration"] = max(errs["acceleration"],
                                       np.abs(a - st.acceleration(x)).max())
        p, m = motion.frame(t + h1), motion.frame(t - h1)
        errs["dV"] = max(errs["dV"], np.abs((p.V - m.V) / (2 * h1) - st.dV).max())
        errs["dOmega"] = max(errs["dOmega"],
                             np.abs((p.Omega - m.Omega) / (2 * h1) - st.dOmega).max())
    return errs


TOL = {"Omega": 1e-8, "V": 1e-8, "velocity": 1e-8, "acceleration": 2e-6, "dV": 1e-8,
       "dOmega": 1e-8}


def _assert_small(errs):
    for key, err in errs.items():
        assert err < TOL[key], (key, err)


POINTS = [np.array([0.0, 2.44, 0.0]), np.array([0.7, 4.1, -0.02]), np.array([-0.8, 0.5, 0.3])]


@pytest.mark.parametrize(
    "body",
    [{}, {"u_plus": 0.3, "w_plus": -0.2}, {"q_plus": 1.5},
     {"u_plus": -0.25, "w_plus": 0.4, "q_plus": -0.8}],
    ids=["hover", "translation", "pitch-rate", "all"],
)
def test_frame_matches_inertial_trajectory(hoverfly_case, body):
    k = _general(hoverfly_case, **body)
    R_iw, X = _trajectory(k, (k.u_plus, k.w_plus), k.q)
    f = k.flip_fraction
    # a flip start (1 - f/2) has a jump in the third derivative, which would
    # make the second difference of X first-order: sample just after it
    times = k.tau_c * np.array([0.0, 0.05, 0.2, 0.45, 0.5, 0.6, 0.8, 0.97, 1.001 - f / 2, 2.3])
    _assert_small(_fd_errors(k, R_iw, X, times, POINTS))


@pytest.mark.parametrize("motion", [RevolvingWing(alpha=0.7, r2=3.0, ramp_time=2.0),
                                    TranslatingWing(alpha=0.4, ramp_time=1.5)],
                         ids=["revolving", "translating"])
def test_validation_motions_match_inertial_trajectory(motion):
    def X(t, x):
        st = motion.frame(t)
        carriage = np.array([motion.distance(t), 0.0, 0.0])
        cm = carriage if isinstance(motion, TranslatingWing) else np.zeros(3)
        return cm + st.origin_b + st.R_bw @ x

    def R_iw(t):
        return motion.frame(t).R_bw

    times = np.array([-0.5, 0.3, 1.0, 1.4, 1.9, 2.5, 6.0])
    _assert_small(_fd_errors(motion, R_iw, X, times, POINTS))


# ------------------------------------------------------ angles of attack etc.


@pytest.mark.parametrize("alpha1,alpha2,beta", [(0, 0, 0), (5, 10, 0), (-4, -7, 25)])
def test_angle_of_attack_in_translation(hoverfly_case, alpha1, alpha2, beta):
    case = hoverfly_case.with_values(
        controls={"delta_alpha1_deg": alpha1, "delta_alpha2_deg": alpha2},
        kinematics={"stroke_plane_deg": beta},
    )
    k = FlappingKinematics.from_case(case)
    r2 = np.array([0.0, case.ref.r2 / case.ref.c, 0.0])
    e_u = np.array([math.sin(k.beta), 0.0, -math.cos(k.beta)])
    f = k.flip_fraction
    expected = {"down": math.radians(33 + alpha1 + alpha2),
                "up": math.radians(33 + alpha1 - alpha2)}
    for stroke, s_range in (("down", (f / 2, 0.5 - f / 2)), ("up", (0.5 + f / 2, 1 - f / 2))):
        for s in np.linspace(*s_range, 7)[1:-1]:
            st = k.frame(s * k.tau_c)
            v = st.R_bw @ st.wall_velocity(r2)
            assert abs(np.dot(v, e_u)) < 1e-14  # the r2 point moves in the stroke plane
            chord = st.R_bw[:, 0]
            assert _direction_angle(chord, v) == pytest.approx(expected[stroke], abs=1e-12)
            assert np.dot(chord, e_u) > 0  # leading edge up
            forward = np.dot(v, [math.cos(k.beta), 0, math.sin(k.beta)]) > 0
            assert forward == (stroke == "down")


def test_mean_r2_speed_is_U(kin, hoverfly_case):
    """docs/method.md §3: the mean mid-span (r2) speed over a cycle is U (1 in CFD units)."""
    n = 4000
    st = kin.frame((np.arange(n) + 0.5) / n * kin.tau_c)
    r2 = np.array([0.0, hoverfly_case.ref.r2 / hoverfly_case.ref.c, 0.0])
    speed = np.linalg.norm(st.wall_velocity(r2), axis=-1)
    assert speed.mean() == pytest.approx(1.0, abs=1e-6)
    assert speed.max() == pytest.approx(math.pi / 2, rel=1e-6)  # sinusoidal: peak pi/2 x mean


def test_left_wing_is_the_mirror_image(hoverfly_case):
    """mirror_frame against the explicitly mirrored inertial trajectory P X(t)."""
    k = _general(hoverfly_case, u_plus=0.3, w_plus=0.1, q_plus=0.7)
    R_iw, X = _trajectory(k, (k.u_plus, k.w_plus), k.q)
    h = 1e-5
    for t in k.tau_c * np.array([0.1, 0.3, 0.5, 0.74]):
        right = k.frame(t)
        left = mirror_frame(right)
        RL = left.R_bw
        np.testing.assert_allclose(RL.T @ RL, np.eye(3), atol=1e-14)
        assert np.linalg.det(RL) == pytest.approx(1.0)
        np.testing.assert_allclose(RL, P @ right.R_bw @ D, atol=1e-15)
        assert RL[1, 1] < 0  # the left span points to -y
        np.testing.assert_allclose(left.origin_b, P @ right.origin_b)
        RL_i = _Ry(k.q * t) @ RL
        dRL_i = (P @ R_iw(t + h) @ D - P @ R_iw(t - h) @ D) / (2 * h)
        np.testing.assert_allclose(_vee(RL_i.T @ dRL_i), left.Omega, atol=1e-8)
        for x in POINTS:
            v = RL_i.T @ P @ (X(t + h, x) - X(t - h, x)) / (2 * h)
            np.testing.assert_allclose(left.wall_velocity(D @ x), v, atol=1e-8)
            np.testing.assert_allclose(left.acceleration(D @ x), D @ right.acceleration(x),
                                       atol=1e-13)
        # same angle of attack (leading edge, motion) on both wings
        xr = POINTS[0]
        a_r = _direction_angle(right.R_bw[:, 0], right.R_bw @ right.wall_velocity(xr))
        a_l = _direction_angle(left.R_bw[:, 0], left.R_bw @ left.wall_velocity(D @ xr))
        assert a_l == pytest.approx(a_r, abs=1e-12)


# ---------------------------------------------------------- validation motions


def test_revolving_wing_start_and_steady_state():
    T, r2, alpha = 2.0, 3.2, math.radians(40)
    m = RevolvingWing(alpha=alpha, r2=r2, ramp_time=T)
    assert m.period is None
    x2 = np.array([0.0, r2, 0.0])
    t = np.linspace(-1.0, 10.0, 221)
    st = m.frame(t)
    v = np.einsum("nij,nj->ni", st.R_bw, st.wall_velocity(x2))
    speed = np.linalg.norm(v, axis=-1)
    assert np.all(speed[t <= 0] == 0.0)
    assert np.all(np.diff(speed[(t > 0) & (t < T)]) > 0)
    np.testing.assert_allclose(speed[t >= T], 1.0, atol=1e-14)
    # steady: rotation about the vertical axis through the root at 1/r2, no acceleration
    later = m.frame(7.3)
    np.testing.assert_allclose(later.R_bw @ later.Omega, [0, 0, -1 / r2], atol=1e-15)
    np.testing.assert_allclose(later.dOmega, 0.0, atol=1e-15)
    np.testing.assert_allclose(later.origin_b, 0.0)
    assert m.distance(7.3) == pytest.approx(T / 2 + (7.3 - T))
    # constant angle of attack, leading edge up, at every section while moving
    for i in np.flatnonzero(t > 0):
        chord = st.R_bw[i][:, 0]
        assert _direction_angle(chord, v[i]) == pytest.approx(alpha, abs=1e-12)
        assert chord[2] < 0 and abs(v[i][2]) < 1e-15


def test_translating_wing_start_and_steady_state():
    T, alpha = 1.5, math.radians(25)
    m = TranslatingWing(alpha=alpha, ramp_time=T)
    assert m.period is None
    t = np.linspace(-1.0, 6.0, 141)
    st = m.frame(t)
    np.testing.assert_allclose(st.Omega, 0.0)
    v_b = np.einsum("nij,nj->ni", st.R_bw, st.V)
    np.testing.assert_allclose(v_b[:, 1:], 0.0, atol=1e-15)
    assert np.all(v_b[t <= 0, 0] == 0.0)
    assert np.all(np.diff(v_b[(t > 0) & (t < T), 0]) > 0)
    np.testing.assert_allclose(v_b[t >= T, 0], 1.0, atol=1e-15)
    np.testing.assert_allclose(st.dV[t >= T], 0.0, atol=1e-15)
    assert m.distance(5.0) == pytest.approx(T / 2 + 5.0 - T)
    chord = st.R_bw[0][:, 0]
    assert _direction_angle(chord, [1.0, 0, 0]) == pytest.approx(alpha, abs=1e-14)
    assert chord[2] < 0


def test_frame_state_point_methods():
    """wall_velocity and acceleration against hand-written rigid-body formulas."""
    st = FrameState(t=0.0, R_bw=np.eye(3), origin_b=np.zeros(3), V=np.array([1.0, 0, 0]),
                    Omega=np.array([0, 0, 2.0]), dV=np.array([0, 0.5, 0]),
                    dOmega=np.array([1.0, 0, 0]))
    x = np.array([0.0, 3.0, 0.0])
    # V + Omega x x = (1, 0, 0) + (0, 0, 2) x (0, 3, 0) = (1 - 6, 0, 0)
    np.testing.assert_allclose(st.wall_velocity(x), [-5.0, 0, 0])
    # dV + dOmega x x + Omega x u = (0, .5, 0) + (0, 0, 3) + (0, -10, 0)
    np.testing.assert_allclose(st.acceleration(x), [0.0, -9.5, 3.0])
