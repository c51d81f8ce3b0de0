"""Loads assembly (docs/method.md §3, §4, §12): moment transfer to the CM, the mirrored
left wing, and the coefficients against hand calculations."""

import math

import numpy as np
import pytest

from flapcfd.wing.kinematics import FlappingKinematics, FrameState, mirror_frame
from flapcfd.wing.loads import body_loads, both_wings, coefficients, mirror_loads, st_c2

D = np.diag([1.0, 1.0, -1.0])


def _state(R, origin):
    z = np.zeros(3)
    return FrameState(t=0.0, R_bw=np.asarray(R, float), origin_b=np.asarray(origin, float),
                      V=z, Omega=z, dV=z, dOmega=z)


@pytest.fixture(scope="module")
def flapping(hoverfly_case):
    case = hoverfly_case.with_values(controls={"delta_alpha2_deg": 6.0},
                                     kinematics={"stroke_plane_deg": 15.0})
    return FlappingKinematics.from_case(case)


@pytest.fixture(scope="module")
def point_forces():
    """Point forces f_i at wing-frame points x_i of the right wing."""
    rng = np.random.default_rng(3)
    x = rng.uniform([-0.8, 0.1, -0.02], [0.2, 4.2, 0.02], size=(12, 3))
    f = rng.normal(size=(12, 3))
    return x, f


def test_hand_calculation():
    # R = I, r_H = (0.1, 0, -0.6), F = (0.3, 0.5, -1.2), M_hinge = (0.2, -0.4, 0.7):
    # r_H x F = (0.3, -0.06, 0.05) -> M_cm = (0.5, -0.46, 0.75);
    # both wings X = 0.6, Z = -2.4, M = -0.92; on St/c^2 = 8: factor 2/8
    st = _state(np.eye(3), [0.1, 0.0, -0.6])
    F_w, M_w = [0.3, 0.5, -1.2], [0.2, -0.4, 0.7]
    F_b, M_cm = body_loads(st, F_w, M_w)
    np.testing.assert_allclose(F_b, F_w)
    np.testing.assert_allclose(M_cm, [0.5, -0.46, 0.75])
    F, M = both_wings(st, F_w, M_w)
    np.testing.assert_allclose(F, [0.6, 0.0, -2.4])
    np.testing.assert_allclose(M, [0.0, -0.92, 0.0])
    CV, CH, CM = coefficients(st, F_w, M_w, 8.0)
    assert (CV, CH, CM) == (pytest.approx(0.6), pytest.approx(0.15), pytest.approx(-0.23))


def test_hand_calculation_rotated():
    # wing x -> body -z, wing z -> body x (a quarter turn about body y):
    # a wing-frame force (1, 0, 0) is an upward body force (0, 0, -1); acting at
    # a hinge 1 c ahead of the CM it pitches the nose up: M = (1,0,0) x (0,0,-1) = (0, 1, 0)
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    st = _state(R, [1.0, 0.0, 0.0])
    F_b, M_cm = body_loads(st, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(F_b, [0.0, 0.0, -1.0])
    np.testing.assert_allclose(M_cm, [0.0, 1.0, 0.0])
    CV, CH, CM = coefficients(st, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], 4.0)
    assert CV == pytest.approx(1.0) and CH == pytest.approx(0.0) and CM == pytest.approx(1.0)


def test_moment_transfer_matches_point_forces(flapping, point_forces):
    """M_cm = R_bw M_hinge + r_H x F_b equals the sum of the point forces'
    moments about the CM, with the points placed in body axes."""
    x, f = point_forces
    F_w, M_w = f.sum(axis=0), np.cross(x, f).sum(axis=0)
    for t in np.linspace(0, flapping.tau_c, 7):
        st = flapping.frame(t)
        pos_b = st.origin_b + x @ st.R_bw.T
        f_b = f @ st.R_bw.T
        F_b, M_cm = body_loads(st, F_w, M_w)
        np.testing.assert_allclose(F_b, f_b.sum(axis=0), atol=1e-13)
        np.testing.assert_allclose(M_cm, np.cross(pos_b, f_b).sum(axis=0), atol=1e-13)
        # a pure force at the hinge: M_cm = r_H x F_b
        F_b, M_cm = body_loads(st, F_w, np.zeros(3))
        np.testing.assert_allclose(M_cm, np.cross(st.origin_b, F_b), atol=1e-14)


def test_left_wing_is_the_explicit_mirror_image(flapping, point_forces):
    """The left wing built explicitly (mirrored frame, mirrored points and
    forces) gives P F and -P M; both wings double X, Z, M and cancel Y, roll, yaw."""
    x, f = point_forces
    F_w, M_w = f.sum(axis=0), np.cross(x, f).sum(axis=0)
    for t in np.linspace(0.1, flapping.tau_c, 5):
        right = flapping.frame(t)
        left = mirror_frame(right)
        xl, fl = x @ D, f @ D  # left-wing points and forces in its own frame
        pos_b = left.origin_b + xl @ left.R_bw.T
        f_b = fl @ left.R_bw.T
        F_left, M_left = mirror_loads(*body_loads(right, F_w, M_w))
        np.testing.assert_allclose(F_left, f_b.sum(axis=0), atol=1e-13)
        np.testing.assert_allclose(M_left, np.cross(pos_b, f_b).sum(axis=0), atol=1e-13)
        # the same from the left frame's own hinge loads, D F and -D M
        np.testing.assert_allclose(body_loads(left, D @ F_w, -D @ M_w), (F_left, M_left),
                                   atol=1e-13)
        F_r, M_r = body_loads(right, F_w, M_w)
        F, M = both_wings(right, F_w, M_w)
        np.testing.assert_allclose(F, [2 * F_r[0], 0.0, 2 * F_r[2]], atol=1e-14)
        np.testing.assert_allclose(M, [0.0, 2 * M_r[1], 0.0], atol=1e-14)
        assert F[1] == 0.0 and M[0] == 0.0 and M[2] == 0.0


def test_reference_area(hoverfly_case):
    ref = hoverfly_case.ref
    assert st_c2(ref) == pytest.approx(2 * 9.3 / 2.2, rel=1e-3)  # 2 R / c
    assert st_c2(ref) == pytest.approx(2 * ref.S / ref.c**2)
    # SI check: a force of 1/2 rho U^2 St (in CFD units F / (rho U^2 c^2)) is C = 1
    F_cfd = 0.5 * ref.St / ref.c**2 / 2  # per wing, vertical in body axes
    st = _state(np.eye(3), ref.r_hinge)
    CV, _, _ = coefficients(st, [0.0, 0.0, -F_cfd], [0.0, 0.0, 0.0], st_c2(ref))
    assert CV == pytest.approx(1.0)


def test_vectorized_over_time_samples(flapping, point_forces):
    x, f = point_forces
    t = np.linspace(0, flapping.tau_c, 9)
    rng = np.random.default_rng(5)
    F_w, M_w = rng.normal(size=(9, 3)), rng.normal(size=(9, 3))
    st = flapping.frame(t)
    CV, CH, CM = coefficients(st, F_w, M_w, 8.45)
    assert CV.shape == CH.shape == CM.shape == (9,)
    for i, ti in enumerate(t):
        one = coefficients(flapping.frame(ti), F_w[i], M_w[i], 8.45)
        np.testing.assert_allclose((CV[i], CH[i], CM[i]), one, rtol=1e-14, atol=1e-15)
    # one instant, many load samples
    one = flapping.frame(t[3])
    CV, _, _ = coefficients(one, F_w, M_w, 8.45)
    assert CV.shape == (9,)
    assert CV[4] == pytest.approx(coefficients(one, F_w[4], M_w[4], 8.45)[0])


def test_pitching_moment_sign():
    """An upward force ahead of the CM is nose-up (C_M > 0); behind it nose-down."""
    for x_hinge, sign in ((0.5, 1.0), (-0.5, -1.0)):
        st = _state(np.eye(3), [x_hinge, 0.3, -0.6])
        CV, CH, CM = coefficients(st, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0], 8.0)
        assert CV > 0 and CH == 0.0
        assert math.copysign(1.0, CM) == sign
