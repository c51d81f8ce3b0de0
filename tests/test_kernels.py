"""Unit tests of the flow-solver kernels (flapcfd.kernels): the eigen-structure
behind the flux-difference splitting, the ghost-cell kinds and the discrete
geometric conservation law of the face fluxes."""

import numpy as np
import pytest

from flapcfd import kernels as kn
from flapcfd.mesh.metrics import compute_metrics
from flapcfd.solver.flow import face_geometries

pytestmark = pytest.mark.verification


def _jacobian(q, S, W, beta):
    u = q[1:]
    U = u @ S
    A = np.zeros((4, 4))
    A[0, 1:] = beta * S
    A[1:, 0] = S
    A[1:, 1:] = (U - W) * np.eye(3) + np.outer(u, S)
    return A


def _flux(q, S, W, beta):
    U = q[1:] @ S
    return np.concatenate([[beta * U], q[1:] * (U - W) + q[0] * S])


def _states(rng, n=40):
    """Random states, face vectors and grid fluxes, including grid fluxes
    that put λ₀ = U − W next to λ₊ or λ₋ (the far field of a flapping wing)."""
    out = []
    for m in range(n):
        q = rng.normal(size=4)
        S = rng.normal(size=3) * rng.uniform(0.1, 3.0)
        W = rng.normal() * 10.0
        beta = rng.uniform(0.5, 50.0)
        if m % 4 == 0:  # λ₀ close to λ₊: θ(θ − w) = −β|S|²
            U = q[1:] @ S
            W = U + beta * (S @ S) / U * (1.0 + 1e-7 * rng.normal())
        out.append((q, S, W, beta))
    return out


def test_eigenvalues_and_abs_matrix_match_eigendecomposition():
    rng = np.random.default_rng(1)
    for q, S, W, beta in _states(rng):
        A = _jacobian(q, S, W, beta)
        lp, l0, lm = kn.ac_eigenvalues(q[1], q[2], q[3], *S, W, beta)
        ev = np.sort(np.linalg.eigvals(A).real)
        assert np.allclose(ev, np.sort([lp, l0, l0, lm]), rtol=1e-6, atol=1e-6 * abs(lp))
        assert lp > 0 > lm
        v = rng.normal(size=4)
        *absv, rad = kn.ac_abs_times(q[1], q[2], q[3], *S, W, beta, *v)
        lam, R = np.linalg.eig(A)
        cond = np.linalg.cond(R)
        if cond < 1e6:  # where the eigenvector basis is usable as a reference
            ref = (R @ np.diag(np.abs(lam)) @ np.linalg.inv(R)).real @ v
            assert np.allclose(absv, ref, rtol=1e-8, atol=1e-9 * np.abs(ref).max() * cond)
        assert np.isfinite(absv).all()
        assert rad == pytest.approx(np.abs(lam).max(), rel=1e-6)


def test_abs_matrix_is_continuous_through_the_degenerate_speed():
    """|A| stays bounded and continuous where λ₀ crosses λ₊ (A defective)."""
    q = np.array([0.1, 0.8, 0.0, 0.0])
    S = np.array([1.0, 0.0, 0.0])
    beta = 10.0
    v = np.array([0.3, -0.2, 0.5, 0.1])
    W_star = 0.8 + beta / 0.8  # θ(θ − w) = −β
    vals = [np.array(kn.ac_abs_times(*q[1:], *S, W_star * (1 + e), beta, *v)[:4])
            for e in (-1e-6, 0.0, 1e-6)]
    assert np.all(np.isfinite(vals))
    assert np.allclose(vals[0], vals[1], atol=1e-4) and np.allclose(vals[2], vals[1], atol=1e-4)


def test_arithmetic_mean_is_an_exact_roe_average():
    """F(q_R) − F(q_L) = A(q̄)(q_R − q_L) with q̄ the arithmetic mean."""
    rng = np.random.default_rng(2)
    for q, S, W, beta in _states(rng, 10):
        qR = q + rng.normal(size=4)
        dq = qR - q
        Adq = kn.ac_jac_times(*(0.5 * (q + qR)), *S, W, beta, *dq)
        assert np.allclose(_flux(qR, S, W, beta) - _flux(q, S, W, beta), Adq, rtol=1e-12,
                           atol=1e-12)


def test_outgoing_projector():
    """P₊ = ½(I + sign A) keeps the outgoing eigenvectors and removes the
    incoming ones; P₊² = P₊."""
    rng = np.random.default_rng(3)
    for q, S, W, beta in _states(rng):
        A = _jacobian(q, S, W, beta)
        lam, R = np.linalg.eig(A)
        if np.linalg.cond(R) > 1e6:
            continue
        lam, R = lam.real, R.real
        for m in range(4):
            out = np.array(kn.ac_outgoing_times(*q[1:], *S, W, beta, *R[:, m]))
            expect = R[:, m] if lam[m] > 0 else 0.0 * R[:, m]
            assert np.allclose(out, expect, atol=1e-8 * np.abs(R[:, m]).max())
        v = rng.normal(size=4)
        p1 = np.array(kn.ac_outgoing_times(*q[1:], *S, W, beta, *v))
        p2 = np.array(kn.ac_outgoing_times(*q[1:], *S, W, beta, *p1))
        assert np.allclose(p1, p2, atol=1e-9 * np.abs(v).max() * np.linalg.cond(R))


def _side_arrays(na, nb, code):
    codes = np.full((na, nb), code, dtype=np.int8)
    return codes, np.zeros((na, nb, 3)), np.zeros((na, nb, 3)), np.zeros((2, na, nb, 4))


def test_cut_ghosts_take_the_mirrored_cells_never_a_wall_value():
    """docs/method.md §12: beyond root and tip the i = 0 ghosts are the cells across the
    sheet, j -> nj-1-j (node index NJ-2-j), for both ghost layers."""
    rng = np.random.default_rng(4)
    ni, nj, nk = 4, 10, 3
    P = kn.PAD
    q = rng.normal(size=(ni + 2 * P, nj + 2 * P, nk + 2 * P, 4))
    codes, nrm, xf, dval = _side_arrays(nj, nk, kn.CUT)
    V = np.array([1.0, 2.0, 3.0])  # a wall value would show this motion
    kn.fill_ghosts(q, 0, 0, codes, nrm, xf, dval, V, np.zeros(3), np.zeros(4), 10.0)
    inner = q[P:-P, P:-P, P:-P]
    for j in range(nj):
        jm = nj - 1 - j
        assert np.array_equal(q[P - 1, j + P, P:-P], inner[0, jm])
        assert np.array_equal(q[P - 2, j + P, P:-P], inner[1, jm])


def test_wall_and_periodic_ghosts():
    rng = np.random.default_rng(5)
    ni, nj, nk = 4, 6, 5
    P = kn.PAD
    q = rng.normal(size=(ni + 2 * P, nj + 2 * P, nk + 2 * P, 4))
    codes, nrm, xf, dval = _side_arrays(ni, nk, kn.WALL)
    xf[...] = rng.normal(size=xf.shape)
    V, Om = rng.normal(size=3), rng.normal(size=3)
    kn.fill_ghosts(q, 1, 1, codes, nrm, xf, dval, V, Om, np.zeros(4), 10.0)
    uw = V + np.cross(Om, xf)
    inner = q[P:-P, P:-P, P:-P]
    assert np.allclose(q[P:-P, nj + P, P:-P, 1:], 2 * uw - inner[:, -1, :, 1:], atol=1e-14)
    assert np.allclose(q[P:-P, nj + P + 1, P:-P, 1:], 2 * uw - inner[:, -2, :, 1:], atol=1e-14)
    codes, nrm, xf, dval = _side_arrays(ni, nj, kn.PERIODIC)
    kn.fill_ghosts(q, 2, 0, codes, nrm, xf, dval, V, Om, np.zeros(4), 10.0)
    kn.fill_ghosts(q, 2, 1, codes, nrm, xf, dval, V, Om, np.zeros(4), 10.0)
    assert np.array_equal(q[P:-P, P:-P, P - 1], inner[:, :, -1])
    assert np.array_equal(q[P:-P, P:-P, P - 2], inner[:, :, -2])
    assert np.array_equal(q[P:-P, P:-P, nk + P], inner[:, :, 0])
    assert np.array_equal(q[P:-P, P:-P, nk + P + 1], inner[:, :, 1])


def test_farfield_ghost_keeps_a_uniform_freestream_and_upwinds():
    """Ghost = q∞ when the interior is q∞; with the boundary moving fast
    through the air (inflow relative to the boundary) the tangential velocity
    comes from outside, with outflow from inside."""
    P = kn.PAD
    q = np.zeros((1 + 2 * P, 1 + 2 * P, 1 + 2 * P, 4))
    codes, nrm, xf, dval = _side_arrays(1, 1, kn.FARFIELD)
    nrm[0, 0] = (1.0, 0.0, 0.0)  # outward normal of the imax side
    qinf = np.array([0.2, 0.3, -0.1, 0.4])
    q[P, P, P] = qinf
    kn.fill_ghosts(q, 0, 1, codes, nrm, xf, dval, np.array([5.0, 1, 1]), np.zeros(3), qinf, 10.0)
    assert np.allclose(q[P + 1, P, P], qinf, atol=1e-15)
    for Vx, expect_v in ((20.0, 0.0), (-20.0, 1.0)):  # boundary moving out (inflow) / in
        q[P, P, P] = (0.0, 0.0, 1.0, 0.0)
        kn.fill_ghosts(q, 0, 1, codes, nrm, xf, dval, np.array([Vx, 0, 0]), np.zeros(3),
                       np.zeros(4), 10.0)
        assert q[P + 1, P, P, 2] == pytest.approx(expect_v, abs=1e-12)


def _warped_periodic_box(n, eps=0.06):
    """A periodic box (period 1 in x, y, z) with warped, non-planar faces."""
    s = np.linspace(0.0, 1.0, n + 1)
    X, Y, Z = np.meshgrid(s, s, s, indexing="ij")
    tp = 2 * np.pi
    return np.stack([X + eps * np.sin(tp * (Y + X) + 0.3) * np.sin(tp * Z + 0.5),
                     Y + eps * np.sin(tp * (X - Z) + 1.1) * np.cos(tp * Y + 0.2),
                     Z + eps * np.cos(tp * (X + 2 * Y) + 0.7) * np.sin(tp * Z + 0.9)], axis=-1)


def _periodic_pad(a, shift=None):
    P = kn.PAD
    out = np.pad(a, [(P, P)] * 3 + [(0, 0)], mode="wrap")
    if shift is not None:  # periodic images of positions are translated
        n = a.shape[:3]
        for ax in range(3):
            lo = [slice(None)] * 4
            hi = [slice(None)] * 4
            lo[ax], hi[ax] = slice(0, P), slice(n[ax] + P, None)
            out[tuple(lo)] -= shift[ax]
            out[tuple(hi)] += shift[ax]
    return out


def _flux_residual(q, xcg, m, W, beta=10.0, nu=0.01):
    ni, nj, nk = m.vol.shape
    Gi, Gj, Gk = face_geometries(xcg, m.Si, m.Sj, m.Sk)
    grad = np.zeros(q.shape[:3] + (9,))
    kn.cell_gradients(q, m.Si, m.Sj, m.Sk, m.vol, grad, ni)
    grad[...] = _periodic_pad(grad[kn.PAD:-kn.PAD, kn.PAD:-kn.PAD, kn.PAD:-kn.PAD])
    res = np.zeros((ni, nj, nk, 4))
    lam = [np.zeros(a.shape[:-1]) for a in (m.Si, m.Sj, m.Sk)]
    per = lambda a, b: np.full((a, b), kn.PERIODIC, dtype=np.int8)  # noqa: E731
    om = np.ones(nk)
    kn.add_jk_fluxes(q, grad, Gj, Gk, m.Sj, W[1], m.Sk, W[2], res, lam[1], lam[2], beta, beta, nu,
                     om, 1.0, per(ni, nk), per(ni, nk), per(ni, nj), per(ni, nj), ni)
    kn.add_i_fluxes(q, grad, Gi, m.Si, W[0], res, lam[0], beta, beta, nu, om, 1.0,
                    per(nj, nk), per(nj, nk), ni)
    return res


def test_discrete_gcl_exact_face_integrals_vs_midpoint_grid_flux():
    """A uniform flow on a warped periodic grid moving rigidly: the face
    fluxes cancel to round-off with W = V·S + Ω·M (exact face integrals), but
    not with a midpoint grid flux (V + Ω×x_f)·S on the non-planar faces,
    whether x_f is the face centroid or the mean of the corners."""
    nodes = _warped_periodic_box(6)
    m = compute_metrics(nodes)
    ni, nj, nk = m.vol.shape
    u0 = np.array([0.7, -0.4, 0.9])
    V, Om = np.array([0.3, -1.2, 0.5]), np.array([2.0, -0.7, 1.1])
    q = np.zeros((ni, nj, nk, 4))
    q[..., 1:] = u0
    q = _periodic_pad(q)
    xcg = _periodic_pad(m.xc, shift=np.eye(3))
    exact = [S @ V + M @ Om for S, M in ((m.Si, m.Mi), (m.Sj, m.Mj), (m.Sk, m.Mk))]
    corners = [0.25 * (nodes[:, :-1, :-1] + nodes[:, 1:, :-1] + nodes[:, :-1, 1:]
                       + nodes[:, 1:, 1:]),
               0.25 * (nodes[:-1, :, :-1] + nodes[1:, :, :-1] + nodes[:-1, :, 1:]
                       + nodes[1:, :, 1:]),
               0.25 * (nodes[:-1, :-1] + nodes[1:, :-1] + nodes[:-1, 1:] + nodes[1:, 1:])]
    scale = np.abs(exact[0]).max() * np.abs(u0).max()
    r_exact = _flux_residual(q, xcg, m, exact)
    assert np.abs(r_exact).max() < 1e-14 * scale
    for xf in ((m.xi, m.xj, m.xk), corners):
        mid = [np.einsum("...i,...i->...", V + np.cross(Om, X), S)
               for S, X in zip((m.Si, m.Sj, m.Sk), xf)]
        r_mid = _flux_residual(q, xcg, m, mid)
        assert np.abs(r_mid[..., 1:]).max() > 1e-5 * scale


def test_face_viscous_gradient_from_the_stored_face_geometry():
    """face_visc with the stored geometry (T, d·S/|d|², |S|²/|d·S|) gives
    the face gradient's flux ḡ·S + [(u_R − u_L) − ḡ·d] d·S/|d|² and the
    sweeps' coefficient |S|²/|d·S| of the centroids and face vectors, on
    every face of a warped periodic grid with random gradients."""
    rng = np.random.default_rng(3)
    m = compute_metrics(_warped_periodic_box(5))
    ni, nj, nk = m.vol.shape
    q = _periodic_pad(rng.normal(size=(ni, nj, nk, 4)))
    grad = _periodic_pad(rng.normal(size=(ni, nj, nk, 9)))
    xcg = _periodic_pad(m.xc, shift=np.eye(3))
    P = kn.PAD
    for axis, (S, G) in enumerate(zip((m.Si, m.Sj, m.Sk), face_geometries(xcg, m.Si, m.Sj, m.Sk))):
        step = np.eye(3, dtype=int)[axis]
        for f in np.ndindex(S.shape[:3]):
            R = np.array(f) + P
            L = R - step
            d = xcg[tuple(R)] - xcg[tuple(L)]
            s = S[f]
            gbar = 0.5 * (grad[tuple(R)] + grad[tuple(L)]).reshape(3, 3)
            du = q[tuple(R)][1:] - q[tuple(L)][1:]
            want = gbar @ s + (du - gbar @ d) * (d @ s) / (d @ d)
            got = kn.face_visc(q, grad, G, *(int(v) for v in R), *(int(v) for v in step))
            assert np.allclose(got[:3], want, rtol=1e-13, atol=1e-13 * np.abs(want).max())
            assert got[3] == pytest.approx((s @ s) / abs(d @ s), rel=1e-13)
