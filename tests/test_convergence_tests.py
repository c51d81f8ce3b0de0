"""The sub-iteration convergence tests of the flow solver
(``SolverSettings.convergence``: "global", "span", "loads", and where their
∇·u is measured, ``divergence_region``: "global", "span", "near"; docs/solver.md,
"A convergence test for the loads") on the smoke grid of the hoverfly.

The stopping logic is tested with scripted norms (the solver's residual,
span residual, loads and sweep replaced by sequences, so the sub-iteration
at which each test stops is known exactly); the real numerics in one step
from a perturbed flow, and the case-file keys with their errors.
"""

import dataclasses
import math

import numpy as np
import pytest

from flapcfd.case import case_from_text
from flapcfd.config import ConfigError
from flapcfd.solver.flow import (
    CONVERGENCE_TESTS, DIVERGENCE_REGIONS, FlowSolver, SolverSettings,
)
from flapcfd.solver.run import make_setup


#: steps from rest after which, on smoke, the residual of the cut cells
#: beyond the span lags in the next step (global test 48 sub-iterations to
#: a 1e-3 drop, span test 44; the steps before differ by at most 1)
LAG_STEP = 23


@pytest.fixture(scope="module")
def smoke(hoverfly_case):
    """The smoke setup after LAG_STEP steps from rest, each converged by
    the global test to 1e-3, and its state."""
    setup = make_setup(hoverfly_case, "smoke", threads=1)
    setup.solver.settings = SolverSettings(residual_drop=1e-3, max_subiterations=300)
    for _ in range(LAG_STEP):
        setup.solver.step()
    return setup, setup.solver.state()


def scripted_step(setup, state, settings, res, span, div, loads=None, span_div=None):
    """One step of the smoke solver from ``state`` with its norms replaced
    by functions of the sub-iteration count m (the sweeps done): ``res(m)``,
    ``span(m)``, ``div(m)`` (L2 and max ∇·u), ``loads(m)`` (6,),
    ``span_div(m)`` (the span cells' L2 ∇·u); the sweep does nothing.  The
    patches are undone after the step."""
    s = setup.solver
    count = [0]
    patches = {
        "_sweep": lambda rows=0: count.__setitem__(0, count[0] + 1),
        "residual": lambda rows=0: (res(count[0]), div(count[0]), div(count[0])),
        "span_residual": lambda: span(count[0]),
    }
    if loads is not None:
        patches["iterate_loads"] = lambda: np.asarray(loads(count[0]), dtype=float)
    if span_div is not None:
        patches["region_divergence"] = lambda: span_div(count[0])
    s.load_state(state)
    s.settings = settings
    vars(s).update(patches)
    try:
        return s.step()
    finally:
        for name in patches:
            del vars(s)[name]


SLOW = lambda m: 0.9**m  # noqa: E731  the whole grid's residual (the far span lags)
FAST = lambda m: 0.7**m  # noqa: E731  the span's residual and ∇·u
FLAT = lambda m: 1.0  # noqa: E731  a ∇·u that does not drop
CONST_LOADS = lambda m: [1.0, 2.0, 0.5, 0.3, -0.2, 0.1]  # noqa: E731


def first(rate, drop):
    """The first m with rate**m <= drop."""
    return int(np.ceil(np.log(drop) / np.log(rate) - 1e-12))


def test_span_stops_earlier_when_the_far_span_lags(smoke):
    setup, state = smoke
    base = SolverSettings(residual_drop=1e-3, max_subiterations=200)
    g = scripted_step(setup, state, base, res=SLOW, span=FAST, div=FAST)
    sp = scripted_step(setup, state, dataclasses.replace(base, convergence="span"),
                       res=SLOW, span=FAST, div=FAST)
    assert g.converged and sp.converged
    assert g.n_sub == first(0.9, 1e-3) == 66
    assert sp.n_sub == first(0.7, 1e-3) == 20


def test_span_and_loads_refuse_to_stop_while_div_u_has_not_dropped(smoke):
    setup, state = smoke
    for test in ("span", "loads"):
        st = SolverSettings(convergence=test, residual_drop=1e-3, max_subiterations=40)
        info = scripted_step(setup, state, st, res=FAST, span=FAST, div=FLAT, loads=CONST_LOADS)
        assert (info.n_sub, info.converged) == (40, False), test


def test_loads_stop_after_the_window_and_the_divergence_drop(smoke):
    setup, state = smoke
    st = SolverSettings(convergence="loads", residual_drop=1e-3, divergence_drop=1e-2,
                        loads_tolerance=1e-4, loads_window=3, max_subiterations=200)
    # loads constant from the start: the window is full after 3 changes, but
    # ∇·u needs first(0.7, 1e-2) = 13 sub-iterations
    info = scripted_step(setup, state, st, res=SLOW, span=SLOW, div=FAST, loads=CONST_LOADS)
    assert (info.n_sub, info.converged) == (first(0.7, 1e-2), True)
    # ∇·u converged at once: the window decides (3 changes after the first value)
    info = scripted_step(setup, state, st, res=SLOW, span=SLOW, div=lambda m: 0.0 if m else 1.0,
                         loads=CONST_LOADS)
    assert (info.n_sub, info.converged) == (3, True)

    # loads converging geometrically: relative change 0.5**m * 0.5 / |L| <= 1e-4 ...
    def loads(m):
        return np.array(CONST_LOADS(m)) * (1 + 0.5**m)

    info = scripted_step(setup, state, st, res=SLOW, span=SLOW, div=lambda m: 0.0, loads=loads)
    calm = [m for m in range(1, 60)
            if np.linalg.norm(loads(m)[:3] - loads(m - 1)[:3])
            <= 1e-4 * np.linalg.norm(loads(m)[:3])]
    assert info.n_sub == calm[0] + 2  # three consecutive calm sub-iterations
    # a single calm change (a turning point) is not enough
    wobble = lambda m: np.array(CONST_LOADS(m)) * (1.0 if m in (5, 6) else 1 + 0.1 * (m % 2))  # noqa: E731
    info = scripted_step(setup, state, dataclasses.replace(st, max_subiterations=30),
                         res=SLOW, span=SLOW, div=lambda m: 0.0, loads=wobble)
    assert (info.n_sub, info.converged) == (30, False)


def test_loads_stop_no_later_than_the_global_test(smoke):
    setup, state = smoke
    st = SolverSettings(convergence="loads", residual_drop=1e-3, max_subiterations=200)
    # loads never calm: the global test (residual and ∇·u 1e-3) stops it
    info = scripted_step(setup, state, st, res=FAST, span=FAST, div=FAST,
                         loads=lambda m: [1.0 + (m % 2), 0, 0, 1.0 + (m % 2), 0, 0])
    assert (info.n_sub, info.converged) == (first(0.7, 1e-3), True)


def test_real_step_span_test_stops_before_the_cut_cells_converge(smoke):
    """A real step where the residual of the cut cells beyond root and tip
    lags: the span test stops earlier, with the span residual and ∇·u
    dropped as required and the global residual not yet, and loads within
    1e-3 of the global test's."""
    setup, state = smoke
    s = setup.solver
    drop = 1e-3
    got = {}
    for test in ("global", "span"):
        s.load_state(state)
        s.settings = SolverSettings(residual_drop=drop, max_subiterations=300, convergence=test)
        spans = []
        s.sub_history = []
        s.sub_monitor = lambda sv: spans.append(sv.span_residual())
        try:
            info = s.step()
        finally:
            s.sub_monitor = None
        hist = np.column_stack([np.array(s.sub_history)[:, 0], spans])
        s.sub_history = None
        got[test] = (info, hist, setup.coefficients(s.t, *s.loads()))
    (g, hg, cg), (sp, hs, cs) = got["global"], got["span"]
    assert g.converged and sp.converged
    assert (g.n_sub, sp.n_sub) == (48, 44)
    # the same iterates up to the span test's stop
    np.testing.assert_array_equal(hg[:len(hs)], hs)
    # at the span test's stop the global residual had not dropped yet, the
    # span residual and ∇·u had; one sub-iteration earlier the span residual not
    assert hs[-1, 0] > drop * hs[0, 0]
    assert hs[-1, 1] <= drop * hs[0, 1] < hs[-2, 1]
    assert sp.div_l2 <= drop * sp.div_l2_0
    assert np.abs(np.subtract(cg, cs)).max() < 1e-3


def test_default_is_the_global_test(hoverfly_case):
    st = SolverSettings.from_case(hoverfly_case)
    assert st.convergence == "global" and st.divergence_drop == 0.0
    assert st.div_drop == st.residual_drop
    assert CONVERGENCE_TESTS == ("global", "span", "loads")


@pytest.mark.parametrize("kw, match", [
    (dict(convergence="residual"), r"convergence must be one of \('global', 'span', 'loads'\)"),
    (dict(loads_tolerance=0.0), r"loads_tolerance must lie in \(0, 1\), got 0.0"),
    (dict(loads_tolerance=2.0), r"loads_tolerance must lie in \(0, 1\), got 2.0"),
    (dict(loads_window=0), r"loads_window must be >= 1, got 0"),
    (dict(divergence_drop=1.0), r"divergence_drop must lie in \(0, 1\), or be 0"),
    (dict(divergence_drop=-1e-3), r"divergence_drop must lie in \(0, 1\), or be 0"),
])
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        SolverSettings(**kw)


def _case_text(repo_root, extra):
    text = (repo_root / "cases" / "hoverfly.toml").read_text()
    return text.replace('level = "coarse"', 'level = "smoke"\n' + extra)


def test_case_keys_reach_the_settings(repo_root):
    case = case_from_text(_case_text(repo_root, 'convergence = "loads"\nloads_tolerance = 3e-5\n'
                                     'loads_window = 4\ndivergence_drop = 1e-2'), "c.toml")
    st = SolverSettings.from_case(case)
    assert (st.convergence, st.loads_tolerance, st.loads_window, st.divergence_drop) == (
        "loads", 3e-5, 4, 1e-2)


@pytest.mark.parametrize("line, match", [
    ('convergence = "residual"', r"cfd\.convergence.*global.*span.*loads"),
    ("loads_tolerance = 0.0", r"cfd\.loads_tolerance"),
    ("loads_tolerance = 1.5", r"cfd\.loads_tolerance"),
    ("loads_window = 0", r"cfd\.loads_window"),
    ("divergence_drop = 1.0", r"cfd\.divergence_drop"),
    ('convergence = 3', r"cfd\.convergence"),
])
def test_bad_case_keys_are_refused(repo_root, line, match):
    with pytest.raises(ConfigError, match=match):
        case_from_text(_case_text(repo_root, line), "c.toml")


def test_span_loads_and_span_divergence_need_a_wall():
    s = np.linspace(0.0, 1.0, 5)
    nodes = np.stack(np.meshgrid(s, s, s, indexing="ij"), axis=-1)
    periodic = {k: "periodic" for k in ("imin", "imax", "jmin", "jmax", "kmin", "kmax")}

    class Still:
        def frame(self, t):
            z = np.zeros(3)
            return type("F", (), dict(V=z, Omega=z, dV=z, dOmega=z))()

    FlowSolver(nodes, None, Still(), 100.0, 0.1, SolverSettings(), boundaries=periodic)
    for key, value in (("convergence", "span"), ("convergence", "loads"),
                       ("divergence_region", "span")):
        with pytest.raises(ValueError, match=f"{key} = '{value}' needs wall faces"):
            FlowSolver(nodes, None, Still(), 100.0, 0.1, SolverSettings(**{key: value}),
                       boundaries=periodic)


def test_divergence_drop_sets_the_div_u_factor_apart(smoke):
    setup, state = smoke
    st = SolverSettings(residual_drop=1e-3, divergence_drop=1e-2, max_subiterations=200)
    slow_div = lambda m: 0.95**m  # noqa: E731
    info = scripted_step(setup, state, st, res=FAST, span=FAST, div=slow_div)
    assert (info.n_sub, info.converged) == (first(0.95, 1e-2), True)
    info = scripted_step(setup, state, dataclasses.replace(st, divergence_drop=0.0),
                         res=FAST, span=FAST, div=slow_div)
    assert info.n_sub == first(0.95, 1e-3)


# ---------------------------------------------------------------- divergence_region


def test_span_divergence_region_ignores_the_cut_cells_div_u(smoke):
    """The ∇·u of the whole grid does not drop (it sits in the cut cells
    beyond the span), the span's does: with divergence_region = "span" every
    test stops on its residual (or loads), with "global" none stops."""
    setup, state = smoke
    base = SolverSettings(residual_drop=1e-3, max_subiterations=120)
    for test in CONVERGENCE_TESTS:
        st = dataclasses.replace(base, convergence=test)
        g = scripted_step(setup, state, st, res=FAST, span=FAST, div=FLAT, span_div=FAST,
                          loads=lambda m: [1.0 + (m % 2), 0, 0, 1.0 + (m % 2), 0, 0])
        sp = scripted_step(setup, state, dataclasses.replace(st, divergence_region="span"),
                           res=FAST, span=FAST, div=FLAT, span_div=FAST,
                           loads=lambda m: [1.0 + (m % 2), 0, 0, 1.0 + (m % 2), 0, 0])
        assert (g.n_sub, g.converged) == (120, False), test
        assert (sp.n_sub, sp.converged) == (first(0.7, 1e-3), True), test
        assert sp.div_region == pytest.approx(0.7**sp.n_sub) and sp.div_region_0 == 1.0
        assert np.isnan(g.div_region) and np.isnan(g.div_region_0)


def test_span_divergence_region_still_needs_the_span_div_u_drop(smoke):
    """The whole grid's ∇·u dropped, the span's not: no test stops."""
    setup, state = smoke
    for test in CONVERGENCE_TESTS:
        st = SolverSettings(convergence=test, divergence_region="span", residual_drop=1e-3,
                            max_subiterations=40)
        info = scripted_step(setup, state, st, res=FAST, span=FAST, div=FAST, span_div=FLAT,
                             loads=CONST_LOADS)
        assert (info.n_sub, info.converged) == (40, False), test


def test_span_divergence_region_with_the_loads_test_and_its_own_drop(smoke):
    """Loads calm from the start, residual slow, global ∇·u flat: the loads
    test with the span ∇·u at divergence_drop 1e-2 stops when the span ∇·u
    has dropped 1e-2; with the span ∇·u at once converged, after the
    window; and the span ∇·u's drop is divergence_drop, not residual_drop."""
    setup, state = smoke
    st = SolverSettings(convergence="loads", divergence_region="span", residual_drop=1e-3,
                        divergence_drop=1e-2, loads_tolerance=1e-4, loads_window=3,
                        max_subiterations=200)
    info = scripted_step(setup, state, st, res=SLOW, span=SLOW, div=FLAT, span_div=FAST,
                         loads=CONST_LOADS)
    assert (info.n_sub, info.converged) == (first(0.7, 1e-2), True)
    info = scripted_step(setup, state, st, res=SLOW, span=SLOW, div=FLAT,
                         span_div=lambda m: 0.0 if m else 1.0, loads=CONST_LOADS)
    assert (info.n_sub, info.converged) == (3, True)
    slow_div = lambda m: 0.95**m  # noqa: E731
    info = scripted_step(setup, state, dataclasses.replace(st, convergence="global"),
                         res=FAST, span=FAST, div=FLAT, span_div=slow_div)
    assert (info.n_sub, info.converged) == (first(0.95, 1e-2), True)


def test_span_norms_from_the_residual_pass(smoke):
    """The span norms add_sources accumulates in the residual's pass are
    those of the separate pass (weighted_residual_norm) bit for bit and
    those of numpy; the default settings do not compute them; a real step
    with divergence_region = "span" stops with the span ∇·u dropped."""
    setup, state = smoke
    s = setup.solver
    s.load_state(state)
    s.settings = SolverSettings()
    s._set_frame(s.t + s.dt)
    s._qn[...] = state["q"]
    s._qnm1[...] = state["q_prev"]
    s.residual()
    assert s._fresh_weight is None
    s.settings = SolverSettings(divergence_region="span", convergence="loads")
    pass_res, pass_div = s.span_residual(), s.region_divergence()
    s.settings = SolverSettings(divergence_region="span")
    s.residual()
    assert s._fresh_weight == "span"
    assert (s.span_residual(), s.region_divergence()) == (pass_res, pass_div)
    w = s.span_weight()
    vol = s.metrics.vol
    dv = s._res[..., 0] / vol / s.settings.beta
    ref = np.sqrt((w * vol * dv**2).sum() / (w * vol).sum())
    assert pass_div == pytest.approx(ref, rel=1e-12)
    _, _, dl = s.residual()
    assert pass_div != dl and 0 < pass_div

    s.load_state(state)
    s.settings = SolverSettings(residual_drop=1e-3, max_subiterations=300,
                                divergence_region="span")
    info = s.step()
    assert info.converged and info.n_sub < 300
    assert info.div_region <= 1e-3 * info.div_region_0
    assert info.res <= 1e-3 * info.res0


def test_divergence_region_default_and_bad_values(hoverfly_case):
    assert SolverSettings.from_case(hoverfly_case).divergence_region == "global"
    assert DIVERGENCE_REGIONS == ("global", "span", "near")
    with pytest.raises(ValueError, match=r"divergence_region must be one of \('global', "
                       r"'span', 'near'\), got 'tip'"):
        SolverSettings(divergence_region="tip")
    for region in ("span", "near"):
        with pytest.raises(ValueError, match=f"divergence_region = '{region}' needs "
                           "divergence_norm = 'l2', got 'max'"):
            SolverSettings(divergence_region=region, divergence_norm="max")
    with pytest.raises(ValueError, match="divergence_distance must be positive, got 0"):
        SolverSettings(divergence_distance=0)


def test_divergence_region_case_key(repo_root):
    case = case_from_text(_case_text(repo_root, 'divergence_region = "span"\n'
                                     'convergence = "loads"'), "c.toml")
    st = SolverSettings.from_case(case)
    assert (st.divergence_region, st.convergence) == ("span", "loads")
    for line in ('divergence_region = "tip"', "divergence_region = 1"):
        with pytest.raises(ConfigError, match=r"cfd\.divergence_region"):
            case_from_text(_case_text(repo_root, line), "c.toml")
    case = case_from_text(_case_text(repo_root, 'divergence_region = "near"\n'
                                     'divergence_distance = 1.5'), "c.toml")
    st = SolverSettings.from_case(case)
    assert (st.divergence_region, st.divergence_distance) == ("near", 1.5)
    for line in ("divergence_distance = 0.0", 'divergence_distance = "far"'):
        with pytest.raises(ConfigError, match=r"cfd\.divergence_distance"):
            case_from_text(_case_text(repo_root, line), "c.toml")


def test_near_region_weights_the_cells_within_the_distance_of_the_wall(smoke):
    """The near weight is 1 exactly where a centroid's distance to the
    nearest wall face centre is within the distance (brute force), holds
    the wall cells of the span and not the far field; its ∇·u comes from
    the residual's pass, and equals numpy's over those cells."""
    setup, state = smoke
    s = setup.solver
    m = s.metrics
    wall = m.xi[0][s._sides[0].codes == 1]
    assert len(wall) > 0
    xc = m.xc.reshape(-1, 3)
    d = np.sqrt(((xc[:, None, :] - wall[None, :, :]) ** 2).sum(-1)).min(axis=1)
    for dist in (0.5, 2.0):
        w = s.near_weight(dist)
        np.testing.assert_array_equal(w.reshape(-1), (d <= dist).astype(float))
    w = s.near_weight(0.5)
    span = s.span_weight()
    assert w[0][span[0] > 0].all()  # every wall cell of the span is near
    assert not w[-1].any()  # the outer cells are not
    s.load_state(state)
    s.settings = SolverSettings(divergence_region="near", divergence_distance=0.5)
    s._set_frame(s.t + s.dt)
    s._qn[...] = state["q"]
    s._qnm1[...] = state["q_prev"]
    s.residual()
    assert s._fresh_weight == "near:0.5"
    dv = s._res[..., 0] / m.vol / s.settings.beta
    ref = np.sqrt((w * m.vol * dv**2).sum() / (w * m.vol).sum())
    assert s.region_divergence() == pytest.approx(ref, rel=1e-12)
    # the same by a separate pass, from a residual that did not fill it
    s.settings = SolverSettings()
    s.residual()
    s.settings = SolverSettings(divergence_region="near", divergence_distance=0.5)
    assert s._fresh_weight is None
    assert s.region_divergence() == pytest.approx(ref, rel=1e-12)


def test_near_divergence_region_stops_on_the_near_cells_div_u(smoke):
    """The ∇·u of the whole grid does not drop (the far field), the near
    cells' does: the "near" region stops on the residual, "global" not;
    with the span test, the span residual and the near ∇·u; a real step
    stops with the near ∇·u dropped."""
    setup, state = smoke
    st = SolverSettings(residual_drop=1e-3, max_subiterations=120, divergence_region="near")
    info = scripted_step(setup, state, st, res=FAST, span=FAST, div=FLAT, span_div=FAST)
    assert (info.n_sub, info.converged) == (first(0.7, 1e-3), True)
    info = scripted_step(setup, state, dataclasses.replace(st, divergence_region="global"),
                         res=FAST, span=FAST, div=FLAT, span_div=FAST)
    assert (info.n_sub, info.converged) == (120, False)
    # with the span test: the span residual and the near ∇·u decide
    span = dataclasses.replace(st, convergence="span")
    info = scripted_step(setup, state, span, res=SLOW, span=FAST, div=FLAT, span_div=FAST)
    assert (info.n_sub, info.converged) == (first(0.7, 1e-3), True)
    s = setup.solver
    s.load_state(state)
    s.settings = SolverSettings(residual_drop=1e-3, max_subiterations=300,
                                divergence_region="near", divergence_distance=1.0)
    info = s.step()
    assert info.converged and info.n_sub < 300
    assert info.div_region <= 1e-3 * info.div_region_0 and info.res <= 1e-3 * info.res0


# -- drop_reference_steps: the drops measured from the last steps' first norms


def _scripted_steps(setup, state, settings, scales):
    """Steps from ``state`` whose norms start at ``scales`` (one per step)
    and fall by 0.7 a sweep; the sub-iterations of each."""
    s = setup.solver
    s.load_state(state)
    subs = []
    for a in scales:
        st = s.state()
        info = scripted_step(setup, st, settings, res=lambda m, a=a: a * FAST(m),
                             span=FAST, div=lambda m, a=a: a * FAST(m))
        subs.append(info.n_sub)
    return subs


def test_drop_reference_over_the_last_steps(smoke):
    setup, state = smoke
    base = SolverSettings(residual_drop=1e-3, max_subiterations=200)
    scales = [1.0, 1.0, 0.01, 0.01, 0.01, 0.01]  # a step whose flow hardly changes
    own = _scripted_steps(setup, state, base, scales)
    ref = _scripted_steps(setup, state, dataclasses.replace(base, drop_reference_steps=3),
                          scales)
    assert own == [first(0.7, 1e-3)] * 6 == [20] * 6
    # steps 3-5 stop at steps 1-2's absolute level, 1e-3 x 1.0 = 0.01 x 0.7^m;
    # step 6's window (steps 3-5 and itself) holds only the small ones
    assert ref == [20, 20, first(0.7, 1e-1), first(0.7, 1e-1), first(0.7, 1e-1), 20]


def test_drop_reference_is_part_of_an_exact_restart(smoke):
    setup, state = smoke
    s = setup.solver
    st = SolverSettings(residual_drop=1e-3, max_subiterations=200, drop_reference_steps=3)
    _scripted_steps(setup, state, st, [1.0, 0.5])
    saved = s.state()
    np.testing.assert_array_equal(saved["drop_reference"][:, 0], [1.0, 0.5])
    after = _scripted_steps(setup, saved, st, [0.01])
    # a fresh solver loses the window ...
    s.load_state({k: v for k, v in saved.items() if k != "drop_reference"})
    assert s.state()["drop_reference"].shape == (0, 3)
    # ... the state restores it
    assert _scripted_steps(setup, saved, st, [0.01]) == after == [first(0.7, 1e-1)]


def test_drop_reference_key(repo_root):
    case = case_from_text(_case_text(repo_root, "drop_reference_steps = 12"), "c.toml")
    assert SolverSettings.from_case(case).drop_reference_steps == 12
    with pytest.raises(ValueError, match="drop_reference_steps must be >= 0"):
        SolverSettings(drop_reference_steps=-1)


def test_the_converged_case_changes_only_the_iteration(repo_root):
    """cases/hoverfly-converged.toml: the FAS and i-line settings measured
    in docs/solver.md on top of cases/hoverfly.toml, nothing else."""
    from flapcfd.case import load_case

    base = load_case(repo_root / "cases" / "hoverfly.toml")
    conv = load_case(repo_root / "cases" / "hoverfly-converged.toml")
    st = SolverSettings.from_case(conv)
    assert (st.multigrid_levels, st.mg_pre, st.mg_post, st.sheet_lines) == (5, 1, 2, True)
    assert (st.mg_cycles, st.omega, st.omega_span, st.sweep_region) == (3, 0.8, 0.0, "near")
    assert (st.beta, st.beta_pseudo, st.beta_tau) == (10.0, 14.0, 14.0)
    assert (st.relaxation, st.sheet_rows, st.line_refactor) == ("iline", 3, 0)
    assert st.line_factor_steps == 4
    assert (st.residual_drop, st.drop_reference_steps, st.divergence_region) == (1e-3, 96, "near")
    for table in set(base.tables) | set(conv.tables):
        if table in ("case", "cfd"):
            continue
        assert conv.tables.get(table) == base.tables.get(table), table
    changed = {k for k in set(base["cfd"]) | set(conv["cfd"])
               if base["cfd"].get(k) != conv["cfd"].get(k)}
    # mg_pre = 1 is the default, written out in the case for the reader
    assert changed == {"multigrid_levels", "mg_post", "sheet_lines", "residual_drop",
                       "max_subiterations", "drop_reference_steps", "divergence_region",
                       "sheet_rows", "relaxation", "mg_cycles", "omega", "beta_pseudo",
                       "sweep_region", "line_factor_steps"}


def test_the_converged_case_starts_from_rest(repo_root, monkeypatch):
    """From rest the first steps' flow moves far from the iterate the line
    operators were factored at: factored once per step (and again only after
    a residual rise) the FAS cycles diverged in the first step on medium
    (and paper).  In the first steps from rest the lines are factored at
    every sweep while the residual is above a tenth of the step's first,
    later once a cycle while it is (docs/solver.md): the step converges.
    (With the case's beta_pseudo = 14, or its V(1,2) cycles, that first
    step converges without these as well; with β_τ = β and V(2,2) it
    diverges, which is what is shown.)"""
    from flapcfd.case import load_case
    from flapcfd.solver import flow
    from flapcfd.solver.run import make_setup

    setup = make_setup(load_case(repo_root / "cases" / "hoverfly-converged.toml"), "medium")
    s = setup.solver
    rest = s.state()
    info = s.step()
    assert info.converged and info.n_sub <= 8 and not info.redone, info  # cycles only
    s.load_state(rest)
    monkeypatch.setattr(flow, "REST_STEPS", 0)
    monkeypatch.setattr(flow, "REFACTOR_ABOVE", math.inf)
    s.settings = dataclasses.replace(s.settings, beta_pseudo=0.0, mg_pre=2)
    with pytest.raises(flow.SolverDivergence):
        s.step()
