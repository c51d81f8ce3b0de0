"""Verification of the flow solver (flapcfd.solver.flow) on tiny grids: discrete
geometric conservation with the hoverfly's motion, manufactured solutions
(order of accuracy in space, BDF2 in time), the cut and wall boundary
conditions, loads on a closed wing, restart, divergence detection.

Some tests look at the solver's work arrays (``_q``, ``_grad``, ``_xcg``):
they check what the kernels were given, which the public API does not show.
"""

from dataclasses import dataclass, replace

import numpy as np
import pytest

from flapcfd import kernels as kn
from flapcfd.wing.kinematics import FlappingKinematics
from flapcfd.solver.flow import FlowSolver, SolverDivergence, SolverSettings

pytestmark = pytest.mark.verification

P = kn.PAD
ALL_DIRICHLET = {s: "dirichlet" for s in ("imin", "imax", "jmin", "jmax", "kmin", "kmax")}


@dataclass
class Frame:
    V: np.ndarray
    Omega: np.ndarray
    dV: np.ndarray
    dOmega: np.ndarray


class SteadyMotion:
    """Constant translation and rotation of the frame."""

    def frame(self, t):
        return Frame(np.array([0.3, -0.2, 0.1]), np.array([0.2, 0.3, -0.4]), np.zeros(3),
                     np.zeros(3))


class UnsteadyMotion:
    """Time-varying V and Ω with their exact rates."""

    def frame(self, t):
        return Frame(np.array([0.3 * np.cos(t), -0.2, 0.1 * t]),
                     np.array([0.2 * np.sin(t), 0.3, -0.4 * np.cos(t)]),
                     np.array([-0.3 * np.sin(t), 0.0, 0.1]),
                     np.array([0.2 * np.cos(t), 0.0, 0.4 * np.sin(t)]))


# --------------------------------------------------------------------------- grids
def warped_box(n, eps=0.06):
    """The unit cube mapped smoothly: sinusoidal warp plus shear (curvilinear,
    non-orthogonal, non-planar faces)."""
    s = np.linspace(0.0, 1.0, n + 1)
    X, Y, Z = np.meshgrid(s, s, s, indexing="ij")
    w = eps * np.sin(np.pi * X) * np.sin(np.pi * Y) * np.sin(np.pi * Z)
    return np.stack([X + w + 0.05 * np.sin(np.pi * Y), Y + 0.8 * w,
                     Z - 0.6 * w + 0.04 * np.sin(np.pi * X)], axis=-1)


def tiny_oh_grid(ni=6, nj=16, nk=10, k_wall=(3, 7), thickness=0.06, outer=5.0):
    """A small O-H grid with the conventions of docs/architecture.md: j
    periodic (node NJ-1 = node 0, j = 0 at the trailing edge, lower surface
    first), i = 0 on an elliptic section of chord 1 between the span stations
    of k_wall, a zero-thickness sheet beyond root and tip."""
    NI, NJ, NK = ni + 1, nj + 1, nk + 1
    half = np.linspace(0.0, np.pi, nj // 2 + 1)
    theta = np.concatenate([half, 2 * np.pi - half[-2::-1]])  # mirror-exact
    y = np.concatenate([np.linspace(-1.5, 0.2, k_wall[0] + 1)[:-1],
                        np.linspace(0.2, 4.2, k_wall[1] - k_wall[0] + 1),
                        np.linspace(4.2, 6.0, nk - k_wall[1] + 1)[1:]])
    inside = (y > 0.2) & (y < 4.2)
    t = np.where(inside, thickness * np.sqrt(np.clip(np.sin(np.pi * (y - 0.2) / 4.0), 0, 1)),
                 0.0)
    s = (np.geomspace(1.0, 1.0 + outer, NI) - 1.0) / outer
    xc = -0.3  # chord from -0.8 (trailing edge) to 0.2 (leading edge): hinge at 0.2 c
    nodes = np.zeros((NI, NJ, NK, 3))
    for k in range(NK):
        x_in, z_in = xc - 0.5 * np.cos(theta), -t[k] * np.sin(theta)
        x_out, z_out = xc - (0.5 + outer) * np.cos(theta), -(0.5 + outer) * np.sin(theta)
        nodes[:, :, k, 0] = x_in + s[:, None] * (x_out - x_in)
        nodes[:, :, k, 2] = z_in + s[:, None] * (z_out - z_in)
        nodes[:, :, k, 1] = y[k]
    nodes[:, -1] = nodes[:, 0]
    return nodes, k_wall


@pytest.fixture(scope="module")
def oh_grid():
    return tiny_oh_grid()


@pytest.fixture(scope="module")
def hoverfly_motion(hoverfly_case):
    return FlappingKinematics.from_case(hoverfly_case)


def _random_wing_solver(oh_grid, motion, seed):
    """A solver on the tiny O-H grid (Re 400, Δt 0.05) with a random flow,
    its frame at t = 0.2 and R* evaluated."""
    nodes, k_wall = oh_grid
    s = FlowSolver(nodes, k_wall, motion, 400.0, 0.05)
    rng = np.random.default_rng(seed)
    s.set_flow(0.2 * rng.standard_normal(s.shape), 0.5 * rng.standard_normal(s.shape + (3,)))
    s._set_frame(0.2)
    s.residual()
    return s


def _line_pivots(s, wslot, dblk):
    """The i-line pivots and back-substitution blocks of ``s``'s current
    iterate (kernels.iline_factor)."""
    ni, nj, nk = s.shape
    minv, c = np.zeros((nj, ni, nk, 4, 4)), np.zeros((nj, ni, nk, 4, 4))
    kn.iline_factor(s._q, s._diag, wslot, dblk, s._S[0], s._W[0], s._lam[0], s.settings.beta,
                    minv, c, np.zeros((nj, 4, 4)), np.zeros((nj, 4, 4)), np.zeros((nj, 4, 8)))
    return minv, c


def _model_offdiag(qc, S, w, lam, beta):
    """½A(q_c; S, W) − λI, the sweeps' neighbour block, in numpy."""
    u = qc[1:]
    m = np.zeros((4, 4))
    m[0, 1:] = beta * S
    m[1:, 0] = S
    m[1:, 1:] = (u @ S - w) * np.eye(3) + np.outer(u, S)
    return 0.5 * m - lam * np.eye(4)


# --------------------------------------------------------------------------- manufactured solution
def _trig(x, amp, k, ph, cos_mask):
    a = [k[d] * x[..., d] + ph[d] for d in range(3)]
    f = [np.cos(a[d]) if cos_mask[d] else np.sin(a[d]) for d in range(3)]
    df = [-k[d] * np.sin(a[d]) if cos_mask[d] else k[d] * np.cos(a[d]) for d in range(3)]
    val = amp * f[0] * f[1] * f[2]
    grad = np.stack([amp * df[0] * f[1] * f[2], amp * f[0] * df[1] * f[2],
                     amp * f[0] * f[1] * df[2]], axis=-1)
    return val, grad, -(k @ k) * val


class Manufactured:
    """u = g(t) U(x), p = g(t) P(x), U divergence-free (a Taylor–Green-type
    field plus a uniform stream); the source of the wing-frame momentum
    equation is s_u = ∂u/∂t + ((u − u_g)·∇)u + Ω×u + ∇p − ν∇²u."""

    def __init__(self, motion, nu, unsteady=False):
        self.motion, self.nu, self.unsteady = motion, nu, unsteady
        self.k = np.array([1.1, 0.9, 1.3]) * np.pi
        self.ph = np.array([0.3, 0.5, 0.7])
        a, b = 1.0, -0.6
        self.amps = (a, b, -(a * self.k[0] + b * self.k[1]) / self.k[2])
        self.u0 = np.array([0.4, -0.3, 0.2])
        self.kp = np.array([0.8, 1.2, 1.0]) * np.pi
        self.php = np.array([0.2, 0.4, 0.1])

    def g(self, t):
        return (1.0 + 0.5 * np.sin(2 * t), np.cos(2 * t)) if self.unsteady else (1.0, 0.0)

    def fields(self, x):
        masks = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
        parts = [_trig(x, self.amps[m], self.k, self.ph, masks[m]) for m in range(3)]
        U = np.stack([parts[m][0] + self.u0[m] for m in range(3)], axis=-1)
        G = np.stack([parts[m][1] for m in range(3)], axis=-2)  # G[..., m, d] = ∂U_m/∂x_d
        L = np.stack([parts[m][2] for m in range(3)], axis=-1)
        Pv, GP, _ = _trig(x, 0.5, self.kp, self.php, (1, 0, 1))
        return U, G, L, Pv, GP

    def exact(self, t, x):
        g, _ = self.g(t)
        U, _, _, Pv, _ = self.fields(x)
        return np.concatenate([g * Pv[..., None], g * U], axis=-1)

    def source(self, t, x):
        g, dg = self.g(t)
        fs = self.motion.frame(t)
        U, G, L, _, GP = self.fields(x)
        ug = fs.V + np.cross(fs.Omega, x)
        conv = g * np.einsum("...md,...d->...m", G, g * U - ug)
        su = dg * U + conv + g * np.cross(fs.Omega, U) + g * GP - self.nu * g * L
        return np.concatenate([np.zeros(x.shape[:-1] + (1,)), su], axis=-1)


def _errors(solver, exact):
    """Volume-weighted L2 and max errors of u and of p (p less its mean
    error: the pressure level is free up to the boundary data)."""
    f = solver.fields()
    vol = solver.metrics.vol
    ex = exact(solver.t, f["xc"])
    eu = np.linalg.norm(f["u"] - ex[..., 1:], axis=-1)
    ep = f["p"] - ex[..., 0]
    ep = ep - (ep * vol).sum() / vol.sum()
    l2 = lambda e: float(np.sqrt((e**2 * vol).sum() / vol.sum()))  # noqa: E731
    return l2(eu), float(np.abs(eu).max()), l2(ep), float(np.abs(ep).max())


def steady_mms_errors(n, Re=20.0, beta=5.0):
    motion = SteadyMotion()
    ms = Manufactured(motion, 1.0 / Re)
    st = SolverSettings(beta=beta, max_subiterations=2000, residual_drop=1e-9, cfl=1e6)
    s = FlowSolver(warped_box(n), None, motion, Re, np.inf, st, boundaries=ALL_DIRICHLET,
                   dirichlet=ms.exact, source=ms.source)
    info = s.step()
    assert info.converged
    return _errors(s, ms.exact)


def _orders(errs):
    e = np.array(errs)
    return np.log2(e[:-1] / e[1:])


# --------------------------------------------------------------------------- GCL
def test_gcl_uniform_flow_hoverfly_motion(oh_grid, hoverfly_motion):
    """With the whole hoverfly motion (flapping, flip: V, Ω, dV, dΩ time
    varying) a uniform absolute flow gives zero flux divergence to round-off
    and the frame term vol Ω×u exactly, in every cell, boundary cells
    included (cut beyond/along the span, periodic j, far field = the same
    uniform stream)."""
    nodes, _ = oh_grid
    u0 = np.array([0.6, -0.3, 0.8])
    bnd = {"imin": "cut", "imax": "farfield", "jmin": "periodic", "jmax": "periodic",
           "kmin": "farfield", "kmax": "farfield"}
    s = FlowSolver(nodes, None, hoverfly_motion, 400.0, 0.02, boundaries=bnd,
                   freestream=np.concatenate([[0.0], u0]))
    s.set_flow(np.zeros(s.shape), np.broadcast_to(u0, s.shape + (3,)))
    vol = s.metrics.vol
    tau = hoverfly_motion.period
    worst = 0.0
    for t in np.linspace(0.0, tau, 7)[:-1] + 0.013 * tau:
        fs = hoverfly_motion.frame(t)
        assert np.linalg.norm(fs.Omega) > 0.1 and np.linalg.norm(fs.dOmega) > 0.1
        R = s.spatial_residual(t)
        frame_term = np.cross(fs.Omega, u0) * vol[..., None]
        scale = np.abs(s._W[0]).max() * np.abs(u0).max()
        err = max(np.abs(R[..., 0]).max(), np.abs(R[..., 1:] - frame_term).max()) / scale
        worst = max(worst, err)
    assert worst < 1e-13


def test_gcl_fails_with_midpoint_grid_flux(oh_grid, hoverfly_motion):
    """The same uniform flow with the grid flux from the face centroid's
    velocity, (V + Ω×x_f)·S, leaves a spurious source: the test above
    can tell the exact face integrals from the usual approximation."""
    nodes, _ = oh_grid
    u0 = np.array([0.6, -0.3, 0.8])
    bnd = {"imin": "cut", "imax": "farfield", "jmin": "periodic", "jmax": "periodic",
           "kmin": "farfield", "kmax": "farfield"}
    # steady (dt = inf): residual() below then has no time-derivative term
    s = FlowSolver(nodes, None, hoverfly_motion, 400.0, np.inf, boundaries=bnd,
                   freestream=np.concatenate([[0.0], u0]))
    s.set_flow(np.zeros(s.shape), np.broadcast_to(u0, s.shape + (3,)))
    t = 0.3 * hoverfly_motion.period
    s.spatial_residual(t)
    m = s.metrics
    fs = hoverfly_motion.frame(t)
    for W, S, X in zip(s._W, (m.Si, m.Sj, m.Sk), (m.xi, m.xj, m.xk)):
        W[...] = np.einsum("...i,...i->...", fs.V + np.cross(fs.Omega, X), S)
    s.residual()  # same frame time: keeps the midpoint fluxes just set
    R = s._res
    frame_term = np.cross(fs.Omega, u0) * m.vol[..., None]
    scale = np.abs(s._W[0]).max() * np.abs(u0).max()
    err = np.abs(R[..., 1:] - frame_term).max() / scale
    assert 1e-6 < err < 1e-2  # a spurious source of the size of the face-moment error


def test_still_air_moving_grid_has_no_spurious_source(oh_grid, hoverfly_motion):
    """Still air (u = 0, p = 0) with the wing flapping: every cell not reached
    by the wall's ghost cells (i >= 2) has a zero residual, whatever the
    grid's motion; the far field and the cut add nothing."""
    nodes, k_wall = oh_grid
    s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.02)
    for t in (0.1, 1.7, 4.2):
        R = s.spatial_residual(t)
        assert np.abs(R[2:]).max() == 0.0
        outside = np.r_[0:k_wall[0] - 1, k_wall[1] + 1:s.shape[2]]
        assert np.abs(R[:, :, outside]).max() == 0.0
        assert np.abs(R[:2, :, k_wall[0]:k_wall[1]]).max() > 0.0  # the moving wall acts


# --------------------------------------------------------------------------- boundary conditions
def test_cut_ghosts_on_the_grid_are_mirrored_cells_and_wall_ghosts_are_no_slip(
        oh_grid, hoverfly_motion):
    """docs/method.md §12 pitfall on an O-H grid: beyond root and tip the i = 0 ghosts
    hold the cell across the sheet (j -> NJ-2-j in node terms), on the wing
    they hold 2 u_g - u (face value u_g); the ghost centroids match."""
    nodes, k_wall = oh_grid
    s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.02)
    rng = np.random.default_rng(7)
    s.set_flow(rng.normal(size=s.shape), rng.normal(size=s.shape + (3,)))
    t = 1.234
    s.spatial_residual(t)
    q = s._q
    inner = q[P:-P, P:-P, P:-P]
    ni, nj, nk = s.shape
    fs = hoverfly_motion.frame(t)
    for k in range(nk):
        for j in range(nj):
            ghost = q[P - 1, j + P, k + P]
            if k_wall[0] <= k < k_wall[1]:
                uw = fs.V + np.cross(fs.Omega, s.metrics.xi[0, j, k])
                assert np.allclose(ghost[1:], 2 * uw - inner[0, j, k, 1:], atol=1e-12)
            else:
                jm = nj - 1 - j
                assert np.array_equal(ghost, inner[0, jm, k])
                assert np.array_equal(q[P - 2, j + P, k + P], inner[1, jm, k])
                assert np.allclose(s._xcg[P - 1, j + P, k + P], s.metrics.xc[0, jm, k])


def test_flux_through_the_cut_is_conservative(oh_grid, hoverfly_motion):
    """The flux leaving cell j through the sheet enters its mirror cell: the
    two evaluations of the shared face agree to round-off."""
    nodes, k_wall = oh_grid
    s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.02)
    rng = np.random.default_rng(8)
    s.set_flow(rng.normal(size=s.shape), rng.normal(size=s.shape + (3,)))
    s.spatial_residual(0.77)
    m = s.metrics
    nj = s.shape[1]
    for k in list(range(k_wall[0])) + list(range(k_wall[1], s.shape[2])):
        for j in range(nj // 2):
            jm = nj - 1 - j
            f = [np.array(kn.face_flux(s._q, s._grad, s._G[0], P, jj + P, k + P, 1, 0, 0,
                                       *m.Si[0, jj, k], s._W[0][0, jj, k], 10.0, 10.0, 0.01,
                                       1.0, 1.0)[:4]) for jj in (j, jm)]
            assert np.allclose(f[0], -f[1], rtol=1e-12, atol=1e-12 * np.abs(f[0]).max())


def _plate_solver(a, dt, n=8):
    """Walls at z = 0 and z = 2 (i = 0 and i = n) accelerating along their
    normal, periodic in x and y: a layer of fluid between two plates."""
    x = np.linspace(0.0, 1.0, 4)
    z = np.linspace(0.0, 2.0, n + 1)  # uniform: MUSCL is exact for the linear p
    Z, X, Y = np.meshgrid(z, x, x, indexing="ij")
    nodes = np.stack([X, Y, Z], axis=-1)

    class Accelerating:
        def frame(self, t):
            return Frame(np.array([0.0, 0.0, a * t]), np.zeros(3), np.array([0.0, 0.0, a]),
                         np.zeros(3))

    bnd = {"imin": "wall", "imax": "wall", "jmin": "periodic", "jmax": "periodic",
           "kmin": "periodic", "kmax": "periodic"}
    st = SolverSettings(beta=10.0, max_subiterations=400, residual_drop=1e-11)
    return FlowSolver(nodes, None, Accelerating(), 100.0, dt, st, boundaries=bnd)


def test_wall_pressure_condition_carries_the_acceleration():
    """Plates accelerating normal to themselves, u_w = a t, the fluid layer
    between them moving with them (history consistent with BDF2): the
    solution stays u = a t with ∂p/∂n = −a·n at the walls and throughout;
    without the acceleration term in the wall condition the pressure would
    be uniform."""
    a, dt = 0.7, 0.5
    s = _plate_solver(a, dt)
    zc = s.metrics.xc[:, 0, 0, 2]
    u = np.zeros(s.shape + (3,))
    u_prev = u.copy()
    u_prev[..., 2] = -a * dt
    s.set_flow(np.zeros(s.shape), u, u_prev, t=0.0)  # p deliberately wrong at the start
    for _ in range(3):
        info = s.step()
        assert info.converged
    f = s.fields()
    assert np.allclose(f["u"][..., 2], a * s.t, rtol=1e-8)
    assert np.abs(f["u"][..., :2]).max() < 1e-10
    dpdz = np.diff(f["p"][:, 0, 0]) / np.diff(zc)
    assert np.allclose(dpdz, -a, rtol=1e-7)
    s.loads()  # refresh the ghosts of the current state
    for g, c in ((P - 1, 0), (s.shape[0] + P, -1)):  # both walls, normals +z and -z
        pg, zg = s._q[g, P, P, 0], s._xcg[g, P, P, 2]
        assert (f["p"][c, 0, 0] - pg) / (zc[c] - zg) == pytest.approx(-a, rel=1e-10)


def test_wall_pressure_uses_the_full_rigid_body_acceleration():
    """Ghost pressure of a wall for a general motion (V, Ω, dV, dΩ): with the
    rigid-body flow u = u_g in the cells (∇²u = 0), p_ghost − p_cell equals
    −a_wall(x_f)·n times the normal distance, a_wall from FrameState."""
    from flapcfd.wing.kinematics import FrameState

    class General:
        def frame(self, t):
            return FrameState(t=t, R_bw=np.eye(3), origin_b=np.zeros(3),
                              V=np.array([0.4, -0.7, 0.2]), Omega=np.array([0.9, 0.3, -1.1]),
                              dV=np.array([0.5, 0.1, -0.8]), dOmega=np.array([-0.6, 1.2, 0.4]))

    motion = General()
    bnd = dict(ALL_DIRICHLET, imin="wall")
    fs = motion.frame(0.0)
    rigid = lambda t, x: np.concatenate(  # noqa: E731
        [np.zeros(x.shape[:-1] + (1,)), fs.wall_velocity(x)], axis=-1)
    st = SolverSettings(wall_viscous_pressure=False)  # Green–Gauss is not exact on warped cells
    s = FlowSolver(warped_box(4), None, motion, 50.0, 0.1, st, boundaries=bnd, dirichlet=rigid)
    xc = s.metrics.xc
    s.set_flow(np.zeros(s.shape), fs.wall_velocity(xc))
    s.spatial_residual(0.0)
    xf = s.metrics.xi[0]
    n = -s.metrics.Si[0] / np.linalg.norm(s.metrics.Si[0], axis=-1)[..., None]
    dn = np.einsum("...i,...i->...", s._xcg[P - 1, P:-P, P:-P] - xc[0], n)
    expect = -np.einsum("...i,...i->...", fs.acceleration(xf), n) * dn
    assert np.allclose(s._q[P - 1, P:-P, P:-P, 0], expect, rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- loads
def test_loads_vanish_for_uniform_pressure_on_the_closed_wing(oh_grid):
    """The wing surface (i = 0 faces on k_wall) is closed: uniform pressure
    and rigid-body flow give zero force and moment."""
    nodes, k_wall = oh_grid

    class Translating:
        def frame(self, t):
            return Frame(np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3), np.zeros(3))

    s = FlowSolver(nodes, k_wall, Translating(), 400.0, 0.02)
    s.set_flow(np.full(s.shape, 2.5), np.broadcast_to([0.0, 0.0, -1.0], s.shape + (3,)))
    F, M = s.loads()
    area = np.abs(s.metrics.Si[0, :, k_wall[0]:k_wall[1]]).sum()
    assert np.abs(F).max() < 1e-13 * 2.5 * area
    assert np.abs(M).max() < 1e-13 * 2.5 * area * 5.0


def test_loads_pressure_force_direction(oh_grid):
    """Pressure higher below the wing (z_w < 0) than above lifts it along +z_w."""
    nodes, k_wall = oh_grid

    class Still:
        def frame(self, t):
            return Frame(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))

    s = FlowSolver(nodes, k_wall, Still(), 400.0, 0.02, settings=SolverSettings(
        wall_viscous_pressure=False))
    p = np.where(s.metrics.xc[..., 2] < 0, 1.0, 0.0)
    s.set_flow(p, np.zeros(s.shape + (3,)))
    F, M = s.loads()
    planform = 4.0  # chord 1, span 4
    assert F[2] > 0.8 * planform and abs(F[0]) < 0.1 * F[2] and abs(F[1]) < 0.1 * F[2]
    assert M[0] > 0  # lift outboard (y > 0) rolls about +x_w: M_x = y F_z > 0


# --------------------------------------------------------------------------- manufactured solutions
def test_mms_steady_second_order_in_space():
    """Steady manufactured solution on a warped curvilinear box with a moving
    frame (V, Ω ≠ 0): observed order ≥ 1.8 in u and p, L2 and max."""
    errs = [steady_mms_errors(n) for n in (8, 16)]
    orders = _orders(errs)
    assert np.all(orders >= 1.8), (errs, orders)


@pytest.mark.slow
def test_mms_steady_order_fine():
    """8³, 16³, 32³: order ≥ 1.8 in L2 of u and p and in max u; the max
    pressure error, in the Dirichlet boundary cells, converges at 1.80 from
    16³ to 32³ (docs/solver.md), so it is held to 1.7."""
    errs = [steady_mms_errors(n) for n in (8, 16, 32)]
    orders = _orders(errs)
    assert np.all(orders[:, :3] >= 1.8) and np.all(orders[:, 3] >= 1.7), (errs, orders)


def unsteady_mms_solutions(steps, n=8, T=0.8, Re=20.0, beta=20.0):
    motion = UnsteadyMotion()
    ms = Manufactured(motion, 1.0 / Re, unsteady=True)
    out = []
    for m in steps:
        dt = T / m
        st = SolverSettings(beta=beta, max_subiterations=400, residual_drop=1e-9, cfl=1e6)
        s = FlowSolver(warped_box(n), None, motion, Re, dt, st, boundaries=ALL_DIRICHLET,
                       dirichlet=ms.exact, source=ms.source)
        xc = s.metrics.xc
        q0, qm = ms.exact(0.0, xc), ms.exact(-dt, xc)
        s.set_flow(q0[..., 0], q0[..., 1:], qm[..., 1:], t=0.0)
        for _ in range(m):
            assert s.step().converged
        assert s.t == pytest.approx(T)
        f = s.fields()
        out.append(np.concatenate([f["p"][..., None], f["u"]], axis=-1))
    return out


def test_bdf2_second_order_in_time():
    """Grid fixed, Δt halved: the differences between successive solutions
    of an unsteady manufactured flow (moving frame, time-varying V, Ω)
    shrink as Δt² in u and p."""
    sols = unsteady_mms_solutions((4, 8, 16))
    d = [np.abs(a - b).max(axis=(0, 1, 2)) for a, b in zip(sols, sols[1:])]
    orders = np.log2(d[0] / d[1])
    assert np.all(orders >= 1.8), orders


# --------------------------------------------------------------------------- restart, divergence
def test_restart_is_bit_for_bit(oh_grid, hoverfly_motion):
    nodes, k_wall = oh_grid
    st = SolverSettings(max_subiterations=8)

    def make():
        return FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.05, st)

    a = make()
    for _ in range(3):
        a.step()
    saved = a.state()
    for _ in range(2):
        a.step()
    b = make()
    b.load_state(saved)
    for _ in range(2):
        b.step()
    assert a.t == b.t and a.step_count == b.step_count == 5
    assert np.array_equal(a.fields()["u"], b.fields()["u"])
    assert np.array_equal(a.fields()["p"], b.fields()["p"])
    assert np.array_equal(a.state()["q_prev"], b.state()["q_prev"])
    Fa, Ma = a.loads()
    Fb, Mb = b.loads()
    assert np.array_equal(Fa, Fb) and np.array_equal(Ma, Mb)
    assert np.abs(Fa).max() > 0


def test_divergence_names_step_cell_and_variable(oh_grid, hoverfly_motion):
    nodes, k_wall = oh_grid
    s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.05)
    u = np.zeros(s.shape + (3,))
    u[2, 5, 4, 1] = np.nan
    s.set_flow(np.zeros(s.shape), u)
    with pytest.raises(SolverDivergence, match=r"step 0.*v is not finite in cell \(i, j, k\) = "
                                               r"\(2, 5, 4\)"):
        s.check_finite()


def test_settings_from_case(hoverfly_case):
    st = SolverSettings.from_case(hoverfly_case)
    cfd = hoverfly_case["cfd"]
    assert (st.beta, st.max_subiterations, st.residual_drop) == (
        cfd["beta"], cfd["max_subiterations"], cfd["residual_drop"])
    with pytest.raises(ValueError, match="omega"):
        SolverSettings(omega=0.5)


def test_wall_block_is_the_model_diagonal_with_the_exact_wall_jacobian(oh_grid, hoverfly_motion):
    """The LU-SGS block of a wall cell (first order, inviscid) is the model
    Jacobian of its other faces, Σ_f (½A(q_c; S_f, W_f) + λ_f I), plus the
    pseudo-time term, plus the exact dependence of the wall flux on the cell
    through the wall ghosts (finite differences of fill_ghosts, wall_pressure
    and wall_flux)."""
    nodes, k_wall = oh_grid
    st = SolverSettings(muscl=False, cfl=10.0)
    s = FlowSolver(nodes, k_wall, hoverfly_motion, np.inf, 0.05, st)
    rng = np.random.default_rng(3)
    s.set_flow(0.2 * rng.standard_normal(s.shape), 0.5 * rng.standard_normal(s.shape + (3,)))
    t = 0.3
    s._set_frame(t)
    s.residual()
    kn.wall_block_diagonal(s._q, s._diag, *s._lam, *s._S, *s._W, s._slot_cell, s._wf_slot,
                           s._wf_face, s._wf_ds, st.beta, s.nu, s._dblk, s._dblk_work)
    m = s.metrics
    beta = st.beta

    def A(u, S, W):
        ur = u @ S - W
        out = np.zeros((4, 4))
        out[0, 1:] = beta * S
        out[1:, 0] = S
        out[1:, 1:] = ur * np.eye(3) + np.outer(u, S)
        return out

    for j, k in ((2, k_wall[0]), (9, k_wall[1] - 1), (13, 4)):
        slot = s._wslot[0, j, k]
        assert slot >= 0
        block = np.linalg.inv(s._dblk[slot])
        u = s._q[P, P + j, P + k, 1:]
        faces = [(m.Si[1, j, k], s._W[0][1, j, k], s._lam[0][1, j, k]),
                 (m.Sj[0, j + 1, k], s._W[1][0, j + 1, k], s._lam[1][0, j + 1, k]),
                 (-m.Sj[0, j, k], -s._W[1][0, j, k], s._lam[1][0, j, k]),
                 (m.Sk[0, j, k + 1], s._W[2][0, j, k + 1], s._lam[2][0, j, k + 1]),
                 (-m.Sk[0, j, k], -s._W[2][0, j, k], s._lam[2][0, j, k])]
        model = sum(0.5 * A(u, S, W) + lam * np.eye(4) for S, W, lam in faces)
        lam_all = sum(f[2] for f in faces) + s._lam[0][0, j, k]
        model += lam_all / st.cfl * np.eye(4)  # pseudo-time term
        model[1:, 1:] += 1.5 * m.vol[0, j, k] / s.dt * np.eye(3)  # BDF2 term

        def wall_term(q):
            s._q[P, P + j, P + k] = q
            s._boundaries_and_gradients()
            F = kn.wall_flux(s._q, s._grad, s._G[0], P, P + j, P + k, 1, 0, 0, *m.Si[0, j, k],
                             s._W[0][0, j, k], beta, s.nu, st.omega)
            return -np.array(F[:4])  # the face flux leaves the cell through −S_i

        q0 = s._q[P, P + j, P + k].copy()
        jac = np.zeros((4, 4))
        for c in range(4):
            dq = np.zeros(4)
            dq[c] = 1e-6
            jac[:, c] = (wall_term(q0 + dq) - wall_term(q0 - dq)) / 2e-6
        wall_term(q0)
        assert np.allclose(block, model + jac, rtol=1e-9, atol=1e-9 * np.abs(block).max())


def test_the_line_wall_block_takes_the_normal_distance_viscous_coefficient(oh_grid,
                                                                          hoverfly_motion):
    """The i lines' wall block (FlowSolver._blocks(invert=False)) is the
    LU-SGS one with 2ν|S_w|²/(d·S_w) in place of the compact difference's
    2ν(d·S_w)/|d|² on the momentum diagonal (d from the cell centroid to
    its ghost's): larger wherever d is not normal to the wall."""
    s = _random_wing_solver(oh_grid, hoverfly_motion, 6)
    lusgs = np.linalg.inv(s._blocks(invert=True)[1])
    line = s._blocks(invert=False)[1].copy()
    extra = np.zeros(len(lusgs))
    for slot, (ax, a, b, c, sg) in zip(s._wf_slot, s._wf_face):
        i, j, k = s._slot_cell[slot]
        ghost = [i + P, j + P, k + P]
        ghost[ax] += sg
        d = s._xcg[tuple(ghost)] - s.metrics.xc[i, j, k]
        S = sg * s._S[ax][a, b, c]
        extra[slot] += 2.0 * s.nu * (S @ S / (d @ S) - (d @ S) / (d @ d))
    assert extra.min() >= 0 and extra.max() > 0
    want = lusgs.copy()
    for m in range(1, 4):
        want[:, m, m] += extra
    scale = np.abs(lusgs).max()
    np.testing.assert_allclose(line, want, rtol=0, atol=1e-9 * scale)


def test_implicit_wall_converges_faster_on_the_flapping_wing(oh_grid, hoverfly_motion):
    """The block diagonal of the wall cells (SolverSettings.implicit_wall)
    lowers the residual reached in a fixed number of sub-iterations."""
    nodes, k_wall = oh_grid
    out = {}
    for implicit in (False, True):
        st = SolverSettings(max_subiterations=15, residual_drop=1e-12, implicit_wall=implicit)
        s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.1, st)
        infos = [s.step() for _ in range(4)]
        out[implicit] = [i.res / i.res0 for i in infos]
    assert all(a < b for a, b in zip(out[True], out[False])), out


def test_cut_and_periodic_coupling_is_one_lusgs_in_both_orderings(oh_grid, hoverfly_motion):
    """With the mirror cells across the cut and the periodic j neighbours in
    the sweeps (implicit_cut), the lexicographic order (one k block) and
    the hyperplane order factor the same (D + L) D⁻¹ (D + U): identical Δq,
    which differs from the sweeps with those ghosts frozen."""
    s = _random_wing_solver(oh_grid, hoverfly_motion, 5)
    kn.wall_block_diagonal(s._q, s._diag, *s._lam, *s._S, *s._W, s._slot_cell, s._wf_slot,
                           s._wf_face, s._wf_ds, 10.0, s.nu, s._dblk, s._dblk_work)
    out = {}
    for name, implicit in (("hyperplane", 1), ("kblocks", 1), ("kblocks", 0)):
        dq = np.zeros_like(s._dq)
        args = (s._q, s._res, s._diag, s._wslot, s._dblk, s._sides[0].codes, implicit,
                s._j_periodic, *s._S, *s._W, *s._lam, 10.0, dq)
        if name == "hyperplane":
            kn.lusgs_sweeps(*args)
        else:
            kn.lusgs_sweeps_kblocks(*args, 1)
        assert np.abs(dq[:P]).max() == np.abs(dq[:, :P]).max() == np.abs(dq[:, -P:]).max() == 0
        out[name, implicit] = dq
    scale = np.abs(out["hyperplane", 1]).max()
    assert s._j_periodic == 1
    assert np.abs(out["hyperplane", 1] - out["kblocks", 1]).max() <= 1e-12 * scale
    assert np.abs(out["kblocks", 1] - out["kblocks", 0]).max() > 1e-3 * scale


# --------------------------------------------------------------------------- line relaxation
def test_block_tridiagonal_solve_matches_dense_solve():
    """The block Thomas elimination of kernels.lines (4×4 blocks, pivots
    inverted by Gauss–Jordan) solves a random block-tridiagonal system."""
    rng = np.random.default_rng(3)
    n = 9
    L, D, U = (rng.standard_normal((n, 4, 4)) for _ in range(3))
    D += 5.0 * np.eye(4)
    b = rng.standard_normal((n, 4))
    A = np.zeros((4 * n, 4 * n))
    for i in range(n):
        A[4 * i:4 * i + 4, 4 * i:4 * i + 4] = D[i]
        if i > 0:
            A[4 * i:4 * i + 4, 4 * i - 4:4 * i] = L[i]
        if i < n - 1:
            A[4 * i:4 * i + 4, 4 * i + 4:4 * i + 8] = U[i]
    x = np.zeros((n, 4))
    kn.block_tridiag_solve(L, D, U, b, x, np.zeros((n, 4, 4)), np.zeros((n, 4)),
                           np.zeros((4, 4)), np.zeros((4, 8)))
    np.testing.assert_allclose(x.ravel(), np.linalg.solve(A, b.ravel()), rtol=0, atol=1e-12)


def test_iline_pivots_solve_the_line_systems_exactly(oh_grid, hoverfly_motion):
    """With the j and k couplings switched off (zero S, W, λ on the j and k
    faces passed to the sweeps) one i-line pass is the exact solve of every
    line's block-tridiagonal system [L_i, D_i, U_i], L_i = ½A(q_{i−1};
    −S_i, −W_i) − λ_i I, U_i = ½A(q_{i+1}; S_{i+1}, W_{i+1}) − λ_{i+1} I,
    built here in numpy (the wall block at i = 0 of the wall lines).  Cut
    after row ``rows`` − 1 (``sweep_region = "near"``), the pass solves
    the lines' first ``rows`` rows with Δq = 0 beyond, from the pivots of
    the whole lines, and leaves Δq beyond untouched."""
    s = _random_wing_solver(oh_grid, hoverfly_motion, 2)
    beta = s.settings.beta
    kn.wall_block_matrix(s._q, s._diag, *s._lam, *s._S, *s._W, s._slot_cell, s._wf_slot,
                         s._wf_face, s._wf_dn, beta, s.nu, s._dblk)
    ni, nj, nk = s.shape
    minv, c = _line_pivots(s, s._wslot, s._dblk)
    for rows in (ni, ni - 3):
        _check_line_solves(s, minv, c, rows)


def _check_line_solves(s, minv, c, rows):
    beta = s.settings.beta
    ni, nj, nk = s.shape
    P = kn.PAD
    dq = np.zeros_like(s._dq)
    dq[P + rows:-P, P:-P, P:-P] = 7.0  # rows beyond the cut: to be left as they are
    Sj, Sk = np.zeros_like(s._S[1]), np.zeros_like(s._S[2])
    Wj, Wk = np.zeros_like(s._W[1]), np.zeros_like(s._W[2])
    lj, lk = np.zeros_like(s._lam[1]), np.zeros_like(s._lam[2])
    kn.iline_sweeps(s._q, s._res, minv, c, s._sides[0].codes, 0, 0, s._S[0], Sj, Sk, s._W[0],
                    Wj, Wk, s._lam[0], lj, lk, beta, dq, np.zeros((nj, ni, nk, 4)),
                    np.zeros((nj, ni, nk, 4)), 3, rows)
    assert (dq[P + rows:-P, P:-P, P:-P] == 7.0).all()
    q = s._q[P:-P, P:-P, P:-P]
    Si, Wi, li = s._S[0], s._W[0], s._lam[0]

    def blk(qc, S, w, lam):
        return _model_offdiag(qc, S, w, lam, beta)

    checked_wall = False
    for j, k in ((0, 0), (5, 4), (nj - 1, nk - 1), (nj // 2, s._k_wall[0])):
        A = np.zeros((4 * ni, 4 * ni))
        for i in range(ni):
            d = s._diag[i, j, k]
            A[4 * i:4 * i + 4, 4 * i:4 * i + 4] = np.diag([d[0], d[1], d[1], d[1]])
            if s._wslot[i, j, k] >= 0:
                A[4 * i:4 * i + 4, 4 * i:4 * i + 4] = s._dblk[s._wslot[i, j, k]]
                checked_wall = True
            if i > 0:
                A[4 * i:4 * i + 4, 4 * i - 4:4 * i] = blk(q[i - 1, j, k], -Si[i, j, k],
                                                          -Wi[i, j, k], li[i, j, k])
            if i < ni - 1:
                A[4 * i:4 * i + 4, 4 * i + 4:4 * i + 8] = blk(q[i + 1, j, k], Si[i + 1, j, k],
                                                              Wi[i + 1, j, k], li[i + 1, j, k])
        n = 4 * rows
        ref = np.linalg.solve(A[:n, :n], -s._res[:rows, j, k].ravel())
        got = dq[P:-P, P:-P, P:-P][:rows, j, k].ravel()
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    assert checked_wall


def _iline_sweep(s, minv, c, cut, chunks, rows=None):
    """Δq of one kernels.iline_sweeps pass from Δq = 0 (the cut and
    periodic couplings on if ``cut``)."""
    ni, nj, nk = s.shape
    dq = np.zeros_like(s._dq)
    kn.iline_sweeps(s._q, s._res, minv, c, s._sides[0].codes, int(cut),
                    s._j_periodic * int(cut), *s._S, *s._W, *s._lam, s.settings.beta, dq,
                    np.zeros((nj, ni, nk, 4)), np.zeros((nj, ni, nk, 4)), chunks, rows or ni)
    return dq


def test_iline_sweep_is_the_plane_gauss_seidel_with_jacobi_k_coupling(oh_grid, hoverfly_motion):
    """One i-line sweep against sparse matrices built in numpy: with the
    linearised operator split into the line blocks D̃ (diagonal, wall
    blocks, i couplings), the couplings to the planes the forward pass has
    swept before plane j (L: j − 1; with the cut and periodic couplings on,
    also the periodic plane 0 at j = nj − 1 and the mirror plane nj − 1 − j
    across the cut when 2j ≥ nj), those the backward pass has swept before
    it (U: j + 1, the periodic plane nj − 1 at j = 0, the mirror when 2j <
    nj) and the lines k ± 1 (K), the forward pass is Δq* = (D̃ + L)⁻¹(−R*)
    and the backward one solves (D̃ + U) Δq = D̃ Δq* − K Δq*; the result is
    the same bit for bit for any number of chunks of a plane's lines."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    s = _random_wing_solver(oh_grid, hoverfly_motion, 4)
    beta = s.settings.beta
    wslot, dblk = s._blocks(invert=False)
    ni, nj, nk = s.shape
    minv, c = _line_pivots(s, wslot, dblk)
    plain = [_iline_sweep(s, minv, c, False, chunks) for chunks in (1, 3)]
    assert np.array_equal(plain[0], plain[1])
    # with the cut mirror and the periodic neighbour the chunks still sweep
    # on their own (both couple lines of the same k)
    cut = [_iline_sweep(s, minv, c, True, chunks) for chunks in (1, 2, 5)]
    codes = s._sides[0].codes
    assert s._j_periodic and (codes == kn.CUT).any()
    assert not np.array_equal(cut[0], plain[0])
    assert np.array_equal(cut[0], cut[1]) and np.array_equal(cut[0], cut[2])
    P = kn.PAD
    q = s._q[P:-P, P:-P, P:-P]

    def blk(qc, S, w, lam):
        return _model_offdiag(qc, S, w, lam, beta)

    n = ni * nj * nk
    idx = np.arange(n).reshape(ni, nj, nk)
    S, W, lam = s._S, s._W, s._lam
    for with_cut, dq in ((False, plain[0]), (True, cut[0])):
        parts = {name: sp.lil_matrix((4 * n, 4 * n)) for name in ("D", "L", "U", "K")}
        for i in range(ni):
            for j in range(nj):
                for k in range(nk):
                    r = 4 * idx[i, j, k]
                    d = s._diag[i, j, k]
                    diag = (dblk[wslot[i, j, k]] if wslot[i, j, k] >= 0
                            else np.diag([d[0], d[1], d[1], d[1]]))
                    parts["D"][r:r + 4, r:r + 4] = diag
                    for ax, name_lo, name_hi in ((0, "D", "D"), (1, "L", "U"), (2, "K", "K")):
                        lo = [i, j, k]
                        lo[ax] -= 1
                        hi = [i, j, k]
                        hi[ax] += 1
                        face = (i, j, k)
                        face_hi = tuple(hi)
                        if lo[ax] >= 0:
                            col = 4 * idx[tuple(lo)]
                            parts[name_lo][r:r + 4, col:col + 4] = blk(
                                q[tuple(lo)], -S[ax][face], -W[ax][face], lam[ax][face])
                        if hi[ax] < s.shape[ax]:
                            col = 4 * idx[face_hi]
                            parts[name_hi][r:r + 4, col:col + 4] = blk(
                                q[face_hi], S[ax][face_hi], W[ax][face_hi], lam[ax][face_hi])
                    if not with_cut:
                        continue
                    # the ghosts hold the periodic and mirror neighbours' q
                    if j == nj - 1:
                        col = 4 * idx[i, 0, k]
                        parts["L"][r:r + 4, col:col + 4] += blk(
                            s._q[P + i, P + nj, P + k], S[1][i, nj, k], W[1][i, nj, k],
                            lam[1][i, nj, k])
                    if j == 0:
                        col = 4 * idx[i, nj - 1, k]
                        parts["U"][r:r + 4, col:col + 4] += blk(
                            s._q[P + i, P - 1, P + k], -S[1][i, 0, k], -W[1][i, 0, k],
                            lam[1][i, 0, k])
                    if i == 0 and codes[j, k] == kn.CUT:
                        col = 4 * idx[0, nj - 1 - j, k]
                        parts["L" if 2 * j >= nj else "U"][r:r + 4, col:col + 4] += blk(
                            s._q[P - 1, P + j, P + k], -S[0][0, j, k], -W[0][0, j, k],
                            lam[0][0, j, k])
        D, L, U, K = (parts[m].tocsc() for m in ("D", "L", "U", "K"))
        star = spla.spsolve(D + L, -s._res.reshape(-1))
        ref = spla.spsolve(D + U, D @ star - K @ star)
        got = dq[P:-P, P:-P, P:-P].reshape(-1)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("relaxation", ["iline", "gmres"])
def test_iline_and_newton_krylov_converge_the_steady_mms_like_lusgs(relaxation):
    """The i-line scheme and the Newton–Krylov iteration converge the
    steady manufactured problem to the LU-SGS solution (10⁻⁹ drop)."""
    motion = SteadyMotion()
    ms = Manufactured(motion, 1.0 / 20.0)
    out = {}
    for relax in ("lusgs", relaxation):
        st = SolverSettings(beta=5.0, max_subiterations=2000, residual_drop=1e-9, cfl=1e6,
                            relaxation=relax)
        s = FlowSolver(warped_box(8), None, motion, 20.0, np.inf, st, boundaries=ALL_DIRICHLET,
                       dirichlet=ms.exact, source=ms.source)
        info = s.step()
        assert info.converged, (relax, info)
        out[relax] = (info.n_sub, s.fields())
    a, b = out["lusgs"][1], out[relaxation][1]
    np.testing.assert_allclose(b["p"], a["p"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(b["u"], a["u"], rtol=0, atol=1e-7)
    assert out[relaxation][0] < out["lusgs"][0], {k: v[0] for k, v in out.items()}


def test_iline_lowers_the_residual_on_the_flapping_wing(oh_grid, hoverfly_motion):
    """In a fixed number of sub-iterations the i-line scheme reaches a lower
    residual than LU-SGS on the O-H wing grid (wall block, cut, periodic j)."""
    nodes, k_wall = oh_grid
    out = {}
    for relax in ("lusgs", "iline"):
        st = SolverSettings(max_subiterations=15, residual_drop=1e-12, relaxation=relax)
        s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.1, st)
        infos = [s.step() for _ in range(4)]
        out[relax] = [i.res / i.res0 for i in infos]
    assert all(a < b for a, b in zip(out["iline"], out["lusgs"])), out


def test_sheet_lines_lower_the_residual_on_the_flapping_wing(oh_grid, hoverfly_motion):
    """The j-line pass on the cut rows beyond the span (sheet_lines) lowers
    the residual reached in a fixed number of LU-SGS sub-iterations."""
    nodes, k_wall = oh_grid
    out = {}
    for sheet in (False, True):
        st = SolverSettings(max_subiterations=15, residual_drop=1e-12, sheet_lines=sheet)
        s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.1, st)
        infos = [s.step() for _ in range(4)]
        out[sheet] = [i.res / i.res0 for i in infos]
    assert all(a < b for a, b in zip(out[True], out[False])), out


def test_sheet_rows_change_only_the_rows_they_relax(oh_grid, hoverfly_motion):
    """sheet_rows = 3 relaxes the rows i = 1, 2 of the cut sections beyond
    the span as well: from the same flow, one sub-iteration leaves every
    other cell (the cut row i = 0 included, solved first with the same
    neighbours) exactly as sheet_rows = 1 does, and changes those rows."""
    nodes, k_wall = oh_grid
    st = SolverSettings(max_subiterations=2, residual_drop=1e-12, sheet_lines=True)
    s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.1, st)
    for _ in range(3):
        s.step()
    state = s.state()
    q = {}
    for rows in (1, 3):
        s.load_state(state)
        s.settings = replace(st, max_subiterations=1, sheet_rows=rows)
        s.step()
        q[rows] = s.state()["q"]
    k0, k1 = k_wall
    sheet = np.zeros(s.shape, bool)
    sheet[1:3, :, :k0] = True
    sheet[1:3, :, k1:] = True
    diff = np.abs(q[3] - q[1]).max(axis=-1)
    assert diff[~sheet].max() == 0.0
    assert diff[sheet].max() > 1e-8 * np.abs(q[1]).max()


def test_sheet_rows_lower_the_residual_on_the_flapping_wing(oh_grid, hoverfly_motion):
    """Relaxing the rows beside the sheet too (sheet_rows = 3) lowers the
    residual reached in a fixed number of LU-SGS sub-iterations below that
    of the cut row alone."""
    nodes, k_wall = oh_grid
    out = {}
    for rows in (1, 3):
        st = SolverSettings(max_subiterations=15, residual_drop=1e-12, sheet_lines=True,
                            sheet_rows=rows)
        s = FlowSolver(nodes, k_wall, hoverfly_motion, 400.0, 0.1, st)
        infos = [s.step() for _ in range(4)]
        out[rows] = [i.res / i.res0 for i in infos]
    assert all(a < b for a, b in zip(out[3], out[1])), out
