"""FAS multigrid in pseudo time (flapcfd.solver.multigrid, docs/solver.md
"Multigrid in pseudo time (FAS)"): coarse grids by node subsampling, metric
agglomeration, the transfers, the fixed point and the convergence of a
smoke step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flapcfd import kernels as kn
from flapcfd.mesh.metrics import closure_errors
from flapcfd.solver.flow import SWEEP_MARGIN, FlowSolver, SolverSettings
from flapcfd.solver.multigrid import (
    Multigrid, agglomerate_metrics, coarse_indices, level_indices, prolongation_table,
)
from flapcfd.solver.run import make_setup
from flapcfd.wing.kinematics import FlappingKinematics

from test_solver_verification import tiny_oh_grid

P = kn.PAD


@pytest.fixture(scope="module")
def smoke(hoverfly_case):
    return make_setup(hoverfly_case, "smoke")


@pytest.fixture(scope="module")
def tiny(hoverfly_case):
    nodes, k_wall = tiny_oh_grid()
    return FlowSolver(nodes, k_wall, FlappingKinematics.from_case(hoverfly_case), 400.0, 0.1,
                      SolverSettings(multigrid_levels=3))


def test_coarse_indices_keep_the_ends_the_span_ends_and_the_mirror():
    assert list(coarse_indices(13)) == [0, 2, 4, 6, 8, 10, 12]
    # odd segments: one coarse cell of 3 fine cells, a single cell stays
    k = coarse_indices(21, (5, 15))
    assert {0, 5, 15, 20} <= set(k) and np.diff(k).max() <= 3
    assert list(coarse_indices(5, (1, 4))) == [0, 1, 4]
    j = coarse_indices(25, mirror=True)
    assert 12 in j and list(j) == list(24 - j[::-1])
    j = coarse_indices(1 + 2 * 27, mirror=True)  # an odd half (the paper's 108 cells)
    assert 27 in j and list(j) == list(54 - j[::-1]) and (len(j) - 1) % 2 == 0
    with pytest.raises(ValueError, match="even number"):
        coarse_indices(24, mirror=True)


def test_levels_of_the_smoke_grid(smoke):
    mg = Multigrid(smoke.solver, 5)
    assert [lv.shape for lv in mg.levels] == [(12, 24, 20), (6, 12, 9), (3, 6, 4)]
    assert [lv._k_wall for lv in mg.levels] == [(5, 15), (2, 7), (1, 3)]


def test_agglomerated_metrics_are_the_sums_of_the_children(tiny):
    m = tiny.metrics
    idx = level_indices(tiny._nodes.shape[:3], tiny._k_wall)
    assert list(idx[2]) == [0, 3, 5, 7, 10]  # odd segments 3, 4, 3
    cm = agglomerate_metrics(m, idx)
    ii, jj, kk = idx
    for I, J, K in [(0, 0, 0), (1, 3, 2), (len(ii) - 2, len(jj) - 2, len(kk) - 2)]:
        ch = (slice(ii[I], ii[I + 1]), slice(jj[J], jj[J + 1]), slice(kk[K], kk[K + 1]))
        assert cm.vol[I, J, K] == pytest.approx(m.vol[ch].sum(), rel=1e-14)
        np.testing.assert_allclose(cm.xc[I, J, K],
                                   (m.vol[ch][..., None] * m.xc[ch]).sum((0, 1, 2))
                                   / m.vol[ch].sum(), rtol=1e-13)
        # the coarse faces cover the fine faces at their node planes
        np.testing.assert_allclose(cm.Si[I, J, K], m.Si[ii[I], ch[1], ch[2]].sum((0, 1)),
                                   rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(cm.Sj[I, J, K], m.Sj[ch[0], jj[J], ch[2]].sum((0, 1)),
                                   rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(cm.Mk[I, J, K], m.Mk[ch[0], ch[1], kk[K]].sum((0, 1)),
                                   rtol=1e-13, atol=1e-15)
    assert cm.vol.sum() == pytest.approx(m.vol.sum(), rel=1e-14)
    cs, cmom = closure_errors(cm)
    assert cs < 1e-12 and cmom < 1e-12


def test_transfers_of_constants_and_of_the_residual_sum(tiny):
    mg = tiny.multigrid()
    f, c, tr = mg.levels[0], mg.levels[1], mg.transfers[0]
    ii, jj, kk = tr.idx
    q0 = np.array([0.3, -1.2, 2.5, 0.7])
    f._q[...] = q0
    kn.restrict_mean(f._q, kn.PAD, f._vol, ii, jj, kk, c._vol, c._q, kn.PAD)
    np.testing.assert_allclose(c._q[P:-P, P:-P, P:-P], np.broadcast_to(q0, c._qn.shape),
                               rtol=1e-14)
    rng = np.random.default_rng(3)
    resf = rng.standard_normal(f._res.shape)
    resc = rng.standard_normal(c._res.shape)
    src = np.zeros_like(resc)
    r_before = resc.copy()
    kn.fas_forcing(resc, resf, ii, jj, kk, src)
    np.testing.assert_allclose(resc.sum((0, 1, 2)), resf.sum((0, 1, 2)), rtol=1e-12)
    np.testing.assert_allclose(src, r_before - resc, rtol=0, atol=1e-14)
    for kind in ("injection", "trilinear"):
        qc = np.zeros_like(c._q)
        qc[...] = 1.5
        qc[..., 2] = -0.25
        f._q[...] = 2.0
        kn.prolong_correction(qc, np.zeros_like(qc), *tr.tables[kind], 1.0, f._q)
        inner = f._q[P:-P, P:-P, P:-P]
        np.testing.assert_allclose(inner[..., [0, 1, 3]], 3.5, rtol=1e-14)
        np.testing.assert_allclose(inner[..., 2], 1.75, rtol=1e-14)


def test_trilinear_table_interpolates_linear_index_functions():
    idx = coarse_indices(13)
    lo, hi, w = prolongation_table(idx, "trilinear")
    cc = 0.5 * (idx[:-1] + idx[1:])
    fc = np.arange(12) + 0.5
    interp = (1 - w) * cc[lo] + w * cc[hi]
    inside = (fc >= cc[0]) & (fc <= cc[-1])
    np.testing.assert_allclose(interp[inside], fc[inside], atol=1e-14)
    lo, hi, w = prolongation_table(coarse_indices(25, mirror=True), "trilinear", periodic=True)
    assert lo[0] == 11 and hi[0] == 0 and w[0] == pytest.approx(0.75)


def test_settings_are_validated():
    for bad, msg in ((dict(multigrid_levels=-1), "multigrid_levels"),
                     (dict(multigrid_levels=3, relaxation="gmres"), "relaxation"),
                     (dict(mg_pre=0, mg_post=0), "mg_pre"),
                     (dict(mg_coarse=0), "mg_coarse"),
                     (dict(mg_cycle="F"), "mg_cycle"),
                     (dict(mg_prolong="cubic"), "mg_prolong"),
                     (dict(mg_damping=0.0), "mg_damping"),
                     (dict(mg_cycles=-1), "mg_cycles")):
        with pytest.raises(ValueError, match=msg):
            SolverSettings(**bad)
    assert SolverSettings().multigrid_levels == 0


def _converged_smoke(smoke, drop):
    s = smoke.solver
    s.load_state({"q": np.zeros(s._qn.shape), "q_prev": np.zeros(s._qn.shape), "t": 0.0,
                  "step": 0})
    s.settings = SolverSettings(residual_drop=drop, max_subiterations=3000)
    for _ in range(2):
        info = s.step()
        assert info.converged
    return s


def test_a_cycle_leaves_a_converged_state_unchanged(smoke):
    s = _converged_smoke(smoke, 1e-10)
    s.settings = dataclasses.replace(s.settings, multigrid_levels=3)
    mg = s.multigrid()
    assert len(mg.levels) == 3
    # the last step's time levels and frame are still in place
    mg.start_step(s.t)
    q = s._q[P:-P, P:-P, P:-P].copy()
    s.residual()
    mg.cycle()
    dq = np.abs(s._q[P:-P, P:-P, P:-P] - q).max(axis=(0, 1, 2))
    scale = np.abs(q).max(axis=(0, 1, 2))
    assert (dq <= 1e-7 * scale).all(), (dq, scale)


def test_fas_converges_a_smoke_step_like_lusgs_in_fewer_cycles(smoke):
    s = smoke.solver
    out = {}
    for name, mgl in (("lusgs", 0), ("fas", 3)):
        _converged_smoke(smoke, 1e-3)
        state = s.state()
        s.settings = SolverSettings(residual_drop=1e-8, max_subiterations=2000,
                                    multigrid_levels=mgl)
        s.load_state(state)
        info = s.step()
        assert info.converged, (name, info)
        out[name] = (info.n_sub, np.concatenate(s.loads()))
    np.testing.assert_allclose(out["fas"][1], out["lusgs"][1], rtol=0, atol=1e-6)
    assert out["fas"][0] < out["lusgs"][0], {k: v[0] for k, v in out.items()}


def test_mg_cycles_leaves_the_later_sub_iterations_to_fine_sweeps(smoke, monkeypatch):
    s = smoke.solver
    calls = {"cycles": 0, "fine sweeps": 0}
    cycle, sweep = Multigrid.cycle, FlowSolver._sweep

    def counted_cycle(mg, level=0, fresh=True):
        calls["cycles"] += level == 0
        return cycle(mg, level, fresh)

    def counted_sweep(solver, *a, **k):
        calls["fine sweeps"] += solver is s
        return sweep(solver, *a, **k)

    def counted_step(state, **settings):
        s.settings = SolverSettings(multigrid_levels=3, **settings)
        s.load_state(state)
        calls.update({"cycles": 0, "fine sweeps": 0})
        with monkeypatch.context() as m:
            m.setattr(Multigrid, "cycle", counted_cycle)
            m.setattr(FlowSolver, "_sweep", counted_sweep)
            return s.step()

    out = {}
    for n in (0, 2):
        _converged_smoke(smoke, 1e-3)
        info = counted_step(s.state(), residual_drop=1e-8, max_subiterations=2000, mg_cycles=n)
        assert info.converged, (n, info)
        st = s.settings
        if n == 0:  # every sub-iteration a cycle of mg_pre + mg_post fine sweeps
            assert calls == {"cycles": info.n_sub,
                             "fine sweeps": info.n_sub * (st.mg_pre + st.mg_post)}
        else:  # n cycles, then one fine sweep per sub-iteration
            assert info.n_sub > n
            assert calls == {"cycles": n,
                             "fine sweeps": n * (st.mg_pre + st.mg_post) + info.n_sub - n}
        out[n] = np.concatenate(s.loads())
    np.testing.assert_allclose(out[2], out[0], rtol=0, atol=1e-6)
    # from rest (the first REST_STEPS steps) every sub-iteration is a cycle
    rest = {"q": np.zeros(s._qn.shape), "q_prev": np.zeros(s._qn.shape), "t": 0.0, "step": 0}
    info = counted_step(rest, residual_drop=1e-3, max_subiterations=200, mg_cycles=1)
    assert info.converged and calls["cycles"] == info.n_sub > 1, info


def test_line_factor_steps_factors_the_lines_every_nth_step(smoke, monkeypatch):
    """line_factor_steps = n: the i lines are factored at the start of the
    steps whose count is a multiple of n, and after load_state (one sweep
    a step, so that no rise of the residual refactors)."""
    s = smoke.solver
    _converged_smoke(smoke, 1e-3)
    state = dict(s.state(), step=10)
    calls = []
    factor = kn.iline_factor

    def counted(q, *a):
        if q is s._q:
            calls.append(s.step_count)
        return factor(q, *a)

    monkeypatch.setattr(kn, "iline_factor", counted)
    for n, want in ((3, [10, 12, 15]), (1, [10, 11, 12, 13, 14, 15])):
        s.settings = SolverSettings(relaxation="iline", max_subiterations=1,
                                    line_factor_steps=n)
        s.load_state(state)
        calls.clear()
        for _ in range(6):
            s.step()
        assert calls == want, (n, calls)
    with pytest.raises(ValueError, match="line_factor_steps"):
        SolverSettings(line_factor_steps=0)


def test_coarse_levels_follow_a_changed_motion(tiny, hoverfly_case):
    mg = tiny.multigrid()
    mg.start_step(0.3)
    c = mg.levels[1]
    V = c._V.copy()
    tiny.motion_changed()
    assert c._frame_time is None
    other = FlappingKinematics.from_case(hoverfly_case)
    tiny.motion = other
    mg.start_step(0.3)
    assert c.motion is other and c._frame_time == 0.3
    np.testing.assert_allclose(c._V, V)


#: the smoother of cases/hoverfly-converged.toml on the smoke levels, with
#: V(2,2) cycles (the case's before its V(1,2))
_SMOOTHER = dict(relaxation="iline", sheet_lines=True, sheet_rows=3, multigrid_levels=3,
                 mg_pre=2, mg_post=2)


def _evaluate(s, state, **settings):
    """(norms, R*, face coefficients) of ``state`` with the smoother's
    settings and ``settings``."""
    s.settings = SolverSettings(**_SMOOTHER, **settings)
    s.load_state(state)
    s._set_frame(s.t)
    norms = s.residual()
    return norms, s._res.copy(), [a.copy() for a in s._lam]


def test_omega_span_lowers_the_span_coefficients_only_and_keeps_the_solution(smoke):
    """omega_span sets ω in the face coefficients of the span sections (the
    k faces between a span section and one beyond keep ``omega``) and
    nothing else: λ_f = ½ω·max|λ| + ν·c is affine in ω, so its span values
    follow from those at ω = 1 and 2.  A step converged deep gives the same
    loads, in fewer sub-iterations."""
    s = _converged_smoke(smoke, 1e-3)
    state = s.state()
    span = (s._sides[0].codes == kn.WALL).any(axis=0)
    assert span.any() and not span.all()
    one, two, low = (_evaluate(s, state, **kw)[2]
                     for kw in ({}, {"omega": 2.0}, {"omega_span": 0.8}))
    for d in range(3):
        want = one[d] + (0.8 - 1.0) * (two[d] - one[d])
        sel = np.zeros(one[d].shape, dtype=bool)
        if d < 2:
            sel[..., span] = True
        else:  # face f lies between sections f - 1 and f
            sel[..., 1:-1] = span[1:] & span[:-1]
        np.testing.assert_allclose(low[d][sel], want[sel], rtol=1e-12)
        np.testing.assert_array_equal(low[d][~sel], one[d][~sel])
        assert (low[d][sel] < one[d][sel]).all()

    out = {}
    for om in (0.0, 0.8):
        s.settings = SolverSettings(**_SMOOTHER, omega_span=om, residual_drop=1e-8,
                                    max_subiterations=2000)
        s.load_state(state)
        info = s.step()
        assert info.converged, (om, info)
        out[om] = (info.n_sub, np.concatenate(s.loads()))
    np.testing.assert_allclose(out[0.8][1], out[0.0][1], rtol=0, atol=1e-6)
    assert out[0.8][0] < out[0.0][0], (out[0.8][0], out[0.0][0])


@pytest.mark.parametrize("settings, match", [
    (dict(omega_span=0.8), "omega_span needs relaxation = 'iline'"),
    (dict(omega_span=-0.5, relaxation="iline"), "omega_span must be >= 0"),
])
def test_omega_span_is_refused_where_it_does_not_apply(settings, match):
    with pytest.raises(ValueError, match=match):
        SolverSettings(**settings)


#: the smoother of cases/hoverfly-converged.toml (V(2,2) cycles), with the sweeps
#: after one cycle and a near region that leaves rows out on smoke
_LOCAL = dict(_SMOOTHER, mg_cycles=1, divergence_region="near", divergence_distance=0.3)


def _region_arrays(s):
    return [a.copy() for a in (s._res, s._diag, *s._lam, s._grad, s._sq_partial,
                               s._div_partial, s._divsq_partial, s._wsq_partial,
                               s._wdivsq_partial)]


def test_sweep_region_near_evaluates_the_rows_it_changed_exactly(smoke):
    """After an update of the rows < n only, the residual on the rows
    < n + 2 leaves every array as the whole residual makes it, bit for bit:
    R*, the diagonal, the face coefficients, the gradients and the slab sums
    of every norm (the stencil reaches two cells)."""
    s = _converged_smoke(smoke, 1e-3)
    s.settings = SolverSettings(**_LOCAL)
    s._set_frame(s.t)
    s.residual()
    n = s.shape[0] // 2
    rng = np.random.default_rng(7)
    s._q[P:P + n, P:-P, P:-P] += 1e-3 * rng.standard_normal((n, *s.shape[1:], 4))
    part = s.residual(n + 2)
    got = _region_arrays(s)
    whole = s.residual()
    assert part == whole
    for a, b in zip(got, _region_arrays(s)):
        np.testing.assert_array_equal(a, b)


def test_a_residual_without_coefficients_leaves_them_and_gives_the_same_residual(smoke):
    """``residual(coefficients=False)`` gives R* and every norm as the
    whole residual does, bit for bit, and leaves the face coefficients and
    the diagonal of the earlier iterate in place (β_τ ≠ β and ω < 1, so
    both branches of the coefficient are skipped)."""
    s = _converged_smoke(smoke, 1e-3)
    s.settings = SolverSettings(**_LOCAL, omega=0.8, beta_pseudo=14.0)
    s._set_frame(s.t)
    s.residual()
    coeffs = [a.copy() for a in (s._diag, *s._lam)]
    rng = np.random.default_rng(11)
    s._q[P:-P, P:-P, P:-P] += 1e-3 * rng.standard_normal((*s.shape, 4))
    part = s.residual(coefficients=False)
    got = _region_arrays(s)
    for a, b in zip(coeffs, (s._diag, *s._lam)):
        np.testing.assert_array_equal(a, b)
    whole = s.residual()
    assert part == whole
    skip = {1, 2, 3, 4}  # the diagonal and the coefficients: now the new iterate's
    for n, (a, b) in enumerate(zip(got, _region_arrays(s))):
        if n not in skip:
            np.testing.assert_array_equal(a, b)
    assert not np.array_equal(coeffs[0], s._diag)


def test_fas_steps_need_no_coefficients_of_the_restricted_residual(smoke, monkeypatch):
    """The FAS cycle's restriction takes a residual without the sweeps'
    coefficients; two steps of the converged case's smoother end bit for
    bit where they end with every residual making its coefficients: no
    sweep reads the ones left out."""
    s = _converged_smoke(smoke, 1e-3)
    state = s.state()
    settings = SolverSettings(**_LOCAL, omega=0.8, beta_pseudo=14.0)
    calls = {"without": 0}
    residual = FlowSolver.residual

    def counted(self, rows=0, coefficients=True):
        calls["without"] += not coefficients
        return residual(self, rows, coefficients)

    def run(patched):
        s.load_state(state)
        s.settings = settings
        monkeypatch.setattr(FlowSolver, "residual", patched)
        out = [s.step() for _ in range(2)]
        monkeypatch.setattr(FlowSolver, "residual", residual)
        return out, s._q.copy()

    skipped, q_skipped = run(counted)
    assert calls["without"] > 0
    made, q_made = run(lambda self, rows=0, coefficients=True: residual(self, rows, True))
    assert [i.n_sub for i in skipped] == [i.n_sub for i in made]
    np.testing.assert_array_equal(q_skipped, q_made)


def test_sweep_region_near_sweeps_the_near_rows_and_reaches_the_same_step(smoke, monkeypatch):
    """With ``sweep_region = "near"`` the fine sweeps after the cycles
    update the rows of the near cells (and SWEEP_MARGIN more) only; a step
    whose near ∇·u decides (residual 10⁻³, ∇·u 10⁻⁵, as on the paper grid)
    ends as close to the loads of a deep step as with the whole-grid sweeps,
    and one converged to 10⁻⁹,
    below what the rows left alone hold, turns its sweeps global and gives
    the same loads to 10⁻⁶."""
    s = _converged_smoke(smoke, 1e-3)
    state = s.state()
    sweep = FlowSolver._sweep
    rows_seen = []

    def recorded(solver, *a, **k):
        if solver is s and "rows" in k:
            rows_seen.append(k["rows"])
        return sweep(solver, *a, **k)

    out = {}
    for drop, ddrop in ((1e-3, 1e-5), (1e-9, 0.0)):
        for region in ("all", "near"):
            s.settings = SolverSettings(**_LOCAL, sweep_region=region, residual_drop=drop,
                                        divergence_drop=ddrop, max_subiterations=3000)
            s.load_state(state)
            rows_seen.clear()
            with monkeypatch.context() as m:
                m.setattr(FlowSolver, "_sweep", recorded)
                info = s.step()
            assert info.converged, (drop, region, info)
            out[drop, region] = (np.concatenate(s.loads()), list(rows_seen))
    key = s._region_key()
    rows = int(np.nonzero(s._weight(key)[0].any(axis=(1, 2)))[0].max()) + 1 + SWEEP_MARGIN
    assert rows + 2 < s.shape[0]
    assert set(out[1e-3, "all"][1]) == set(out[1e-9, "all"][1]) == {0}
    seen = out[1e-3, "near"][1]
    assert seen[-1] == rows and set(seen) <= {0, rows}, seen
    # its loads as close to those of the step converged deep as the
    # whole-grid sweeps' (20 % further on this grid)
    deep = out[1e-9, "all"][0]
    err = {r: np.linalg.norm(out[1e-3, r][0] - deep) for r in ("all", "near")}
    assert err["near"] <= 1.5 * err["all"], err
    # the rows left alone hold more than the 10⁻⁹ target: no sweep leaves them
    assert set(out[1e-9, "near"][1]) == {0}
    np.testing.assert_allclose(out[1e-9, "near"][0], out[1e-9, "all"][0], rtol=0, atol=1e-6)


@pytest.mark.parametrize("settings, match", [
    (dict(sweep_region="far"), "sweep_region must be one of"),
    (dict(_LOCAL, sweep_region="near", relaxation="lusgs"), "needs relaxation = 'iline'"),
    (dict(_LOCAL, sweep_region="near", divergence_region="span"),
     "needs divergence_region = 'near'"),
    (dict(_LOCAL, sweep_region="near", convergence="span"), "needs convergence = 'global'"),
    (dict(_LOCAL, sweep_region="near", mg_cycles=0), "mg_cycles >= 1"),
])
def test_sweep_region_is_refused_where_it_does_not_apply(settings, match):
    with pytest.raises(ValueError, match=match):
        SolverSettings(**settings)


def test_a_step_diverging_with_omega_below_one_is_redone_with_omega_one(smoke):
    """ω = 0.5 everywhere diverges on the smoke grid: the step is stopped
    when its residual rises DIVERGED_ABOVE times above its smallest value
    and done again from its start with ω = 1, exactly as a step with ω = 1
    (the same sub-iterations, loads and drop reference); ω = 0.8 converges
    on its own, in fewer sub-iterations."""
    s = _converged_smoke(smoke, 1e-3)
    state = s.state()
    smoother = dict(_SMOOTHER, residual_drop=1e-6, max_subiterations=300,
                    drop_reference_steps=4)
    out = {}
    for om in (1.0, 0.8, 0.5):
        s.settings = SolverSettings(**smoother, omega=om)
        s.load_state(state)
        s._first_norms = [(1.0, 1.0, 1.0)]
        info = s.step()
        assert info.converged, (om, info)
        out[om] = (info, np.concatenate(s.loads()), s._first_norms)
    assert not out[1.0][0].redone and not out[0.8][0].redone and out[0.5][0].redone
    assert out[0.8][0].n_sub < out[1.0][0].n_sub
    assert dataclasses.replace(out[0.5][0], redone=False) == out[1.0][0]
    np.testing.assert_array_equal(out[0.5][1], out[1.0][1])
    assert out[0.5][2] == out[1.0][2] and len(out[1.0][2]) == 2
    assert s.settings.omega == 0.5  # the settings are left as they were


@pytest.mark.parametrize("settings, match", [
    (dict(omega=0.8), "omega must be >= 1 for the point sweeps"),
    (dict(omega=0.0, relaxation="iline"), "> 0 with relaxation = 'iline'"),
])
def test_omega_below_one_needs_the_lines(settings, match):
    with pytest.raises(ValueError, match=match):
        SolverSettings(**settings)
    assert SolverSettings(omega=0.8, relaxation="iline").omega == 0.8


def test_beta_pseudo_scales_the_continuity_row_and_keeps_the_solution(smoke):
    """``beta_pseudo`` (β_τ) changes the pseudo-time iteration alone: the
    continuity row of R* comes out times β_τ/β, the momentum rows as they
    were, and the face coefficients are those of A(β_τ) (λ_f grows with
    β_τ, ∇·u and the residual norm stay the physical ones).  A step
    converged deep gives the loads of β_τ = β, which ``beta`` itself set to
    the same value does not (it moves the dissipation, so the flow)."""
    s = _converged_smoke(smoke, 1e-3)
    state = s.state()
    n0, r0, l0 = _evaluate(s, state)
    n1, r1, l1 = _evaluate(s, state, beta_pseudo=10.0)  # = beta: the same, bit for bit
    assert n1 == n0
    np.testing.assert_array_equal(r1, r0)
    for a, b in zip(l1, l0):
        np.testing.assert_array_equal(a, b)
    n4, r4, l4 = _evaluate(s, state, beta_pseudo=40.0)
    np.testing.assert_allclose(r4[..., 0], 4.0 * r0[..., 0], rtol=1e-12,
                               atol=1e-13 * np.abs(r0[..., 0]).max())
    np.testing.assert_array_equal(r4[..., 1:], r0[..., 1:])
    np.testing.assert_allclose(n4, n0, rtol=1e-12)
    for a, b in zip(l4, l0):
        assert (a >= b).all() and (a > b).any()

    out = {}
    for name, extra in (("beta", {}), ("beta_pseudo", {"beta_pseudo": 5.0}),
                        ("beta 5", {"beta": 5.0})):
        s.settings = SolverSettings(**_SMOOTHER, **extra, residual_drop=1e-8,
                                    max_subiterations=2000)
        s.load_state(state)
        info = s.step()
        assert info.converged, (name, info)
        out[name] = np.concatenate(s.loads())
    np.testing.assert_allclose(out["beta_pseudo"], out["beta"], rtol=0, atol=1e-6)
    assert np.abs(out["beta 5"] - out["beta"]).max() > 1e-3


def test_beta_pseudo_is_validated():
    with pytest.raises(ValueError, match="beta_pseudo must be >= 0"):
        SolverSettings(beta_pseudo=-1.0)
    assert SolverSettings(beta=10.0).beta_tau == 10.0
    assert SolverSettings(beta=10.0, beta_pseudo=4.0).beta_tau == 4.0
