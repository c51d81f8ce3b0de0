"""A flow carried to another grid level or time step
(flapcfd.solver.transfer, flapcfd.kernels.interpolation): linear fields
exactly, smooth fields at second order, the previous time level moved to the
new step, and a real run started on one level from another's flow."""

import dataclasses

import numpy as np
import pytest

from flapcfd.io.runfile import read_record
from flapcfd.kernels import interpolation as ki
from flapcfd.mesh.grid import build_grid, get_level
from flapcfd.mesh.metrics import compute_metrics
from flapcfd.solver.run import CfdRun, initial_flow, make_setup, run_case
from flapcfd.solver.transfer import initial_state, interpolate_cells, locate_points


def _refined(factor, ni, nj, nk, root, wing, tip):
    lv = get_level("smoke")
    return dataclasses.replace(
        lv, name=f"smoke x{factor}", ni=ni, nj=nj, nk=nk, root_cells=root, wing_cells=wing,
        tip_cells=tip, wall_spacing=lv.wall_spacing / factor,
        edge_spacing=lv.edge_spacing / factor, span_end_spacing=lv.span_end_spacing / factor)


@pytest.fixture(scope="module")
def centroids(hoverfly_case):
    def xc(level):
        return compute_metrics(build_grid(hoverfly_case, level).nodes).xc
    return {"smoke": xc("smoke"), "x1.5": xc(_refined(1.5, 19, 37, 31, 8, 15, 7)),
            "x2": xc(_refined(2.0, 25, 49, 41, 10, 20, 10)),
            "target": xc(_refined(2.5, 31, 61, 51, 13, 25, 12))}


def _linear(x):
    A = np.array([[0.3, -1.2, 0.7], [2.0, 0.1, -0.4], [0.5, 0.5, 1.5], [-1.0, 0.2, 0.9]])
    return x @ A.T + np.array([1.0, 2.0, 3.0, 4.0])


def _smooth(x):
    X, Y, Z = x[..., 0], x[..., 1], x[..., 2]
    return (np.sin(0.6 * X + 0.3 * Y + 0.3) * np.cos(0.5 * Z) + 0.1 * Y**2)[..., None]


def test_linear_fields_are_interpolated_exactly_inside(centroids):
    xs, xt = centroids["smoke"], centroids["target"]
    (out,), info = interpolate_cells(xs, [_linear(xs)], xt)
    _, _, status = locate_points(xs, xt)
    err = np.abs(out - _linear(xt)).max(axis=-1).reshape(-1)
    inside = status == ki.INSIDE
    assert info.inside == inside.sum() and info.inside + info.clamped + info.not_found == err.size
    assert inside.mean() > 0.85 and info.not_found <= 1e-3 * err.size
    assert err[inside].max() < 1e-11
    # on the hull's faces the value is the face's: near the wing's wall that
    # is within the gradient (|A| < 2.5) times half the source's first cell
    ni, nj, nk = xt.shape[:3]
    idx = np.array(np.unravel_index(np.arange(err.size), (ni, nj, nk))).T
    wall = (status == ki.CLAMPED) & (idx[:, 0] == 0) & (idx[:, 2] > 15) & (idx[:, 2] < 35)
    assert wall.sum() > 500 and np.median(err[wall]) < 2.5 * 0.012


def test_smooth_fields_converge_at_second_order(centroids):
    xt = centroids["target"]
    # the rms error over the cells round the wing (within 2 c of its middle)
    near = np.linalg.norm(xt - np.array([0.0, 2.0, 0.0]), axis=-1).reshape(-1) < 2.0
    errors = []
    for name in ("smoke", "x1.5", "x2"):
        xs = centroids[name]
        (out,), _ = interpolate_cells(xs, [_smooth(xs)], xt)
        _, _, status = locate_points(xs, xt)
        err = np.abs(out - _smooth(xt)).reshape(-1)
        errors.append(np.sqrt(np.mean(err[near & (status == ki.INSIDE)] ** 2)))
    orders = [np.log(errors[0] / errors[1]) / np.log(1.5),
              np.log(errors[1] / errors[2]) / np.log(2.0 / 1.5)]
    assert errors[2] < errors[1] < errors[0]
    assert min(orders) > 1.8, (errors, orders)  # measured 2.15 and 2.35


def test_periodic_j_and_the_same_grid(centroids):
    xs = centroids["smoke"]
    f = _linear(xs)
    (out,), info = interpolate_cells(xs, [f], xs)
    # every centroid is a corner of a dual cell: its own value back
    np.testing.assert_allclose(out, f, atol=1e-11)
    assert info.not_found == 0


class _Rec:
    """A run record's fields that initial_state reads."""

    def __init__(self, state, dt, level="smoke", case_text="", grid_shape=(0, 0, 0)):
        self.state, self.dt, self.level = state, dt, level
        self.case_text, self.grid_shape = case_text, grid_shape


def test_the_same_grid_and_step_take_the_state_as_it_is():
    q = np.random.default_rng(1).normal(size=(3, 4, 5, 4))
    state = {"q": q, "q_prev": q + 1.0, "t": 2.0, "step": 96}
    new, how = initial_state(_Rec(state, 0.05), "a.h5", np.zeros((3, 4, 5, 3)), 0.05, True)
    assert how is None and new["q"] is q and new["t"] == 2.0
    # (a solver of another kind keeps its own state: it is passed through)
    other = {"flow": object(), "t": 1.0}
    assert initial_state(_Rec(other, 0.05), "a.h5", np.zeros((1, 1, 1, 3)), 0.05, True)[0] == other


def test_another_step_moves_the_previous_time_level():
    # a state linear in time, q(t) = a + b t: the previous level at the new
    # step is exactly a + b (t - dt')
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2, 3, 4, 5, 4))
    t, dt, dt_new = 3.0, 0.05, 0.0125
    state = {"q": a + b * t, "q_prev": a + b * (t - dt), "t": t, "step": 60}
    new, how = initial_state(_Rec(state, dt), "a.h5", np.zeros((3, 4, 5, 3)), dt_new, True)
    np.testing.assert_allclose(new["q_prev"], a + b * (t - dt_new), atol=1e-12)
    np.testing.assert_array_equal(new["q"], state["q"])
    assert "previous time level" in how and new["t"] == t


def test_a_run_starts_on_another_level_from_a_smoke_flow(hoverfly_case, tmp_path):
    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 48})
    res = run_case(case, level="smoke", cycles=2, out=tmp_path / "smoke.h5", progress=None)
    rec = read_record(tmp_path / "smoke.h5")
    # the coarse level's own time step (96 per cycle) and grid
    lines = []
    run = CfdRun(hoverfly_case, "coarse", progress=lines.append)
    run.start_from(tmp_path / "smoke.h5")
    said = " ".join(lines)
    assert "interpolated from its smoke grid" in said and "previous time level" in said
    assert run.initial_flow == str(tmp_path / "smoke.h5")
    # the coarse state is the smoke flow, interpolated
    xs = compute_metrics(build_grid(case, "smoke").nodes).xc
    xt = run.setup.solver.fields()["xc"]
    (q,), info = interpolate_cells(xs, [rec.state["q"]], xt)
    np.testing.assert_array_equal(run.setup.solver.state()["q"], q)
    assert info.not_found < 1e-3 * q[..., 0].size

    # two coarse steps (to 1/48 of the cycle): their lift is the smoke
    # flow's at that phase (within the levels' difference), far from the
    # impulsive start's
    def cv_after_two_steps(setup):
        for _ in range(2):
            setup.solver.step()
        return setup.coefficients(setup.solver.t, *setup.solver.loads())[0]

    cv = cv_after_two_steps(run.setup)
    cv_rest = cv_after_two_steps(make_setup(hoverfly_case, "coarse"))
    cv_smoke = res.CV[48]  # step 1 of the second smoke cycle
    assert abs(cv - cv_smoke) < 0.3 * abs(cv_rest - cv_smoke), (cv, cv_rest, cv_smoke)


def test_the_same_level_and_step_restart_exactly_whatever_the_cases_default_level(
        hoverfly_case, tmp_path):
    # the case's own [cfd] level is coarse, the run was on smoke (a run
    # stores its case with its level): a smoke start from it on the same
    # step, given the case as it is (as the benchmarks do), is the
    # checkpoint as it is
    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 48})
    assert case.tables["cfd"]["level"] != "smoke"
    run_case(case, level="smoke", cycles=1, out=tmp_path / "smoke.h5", progress=None)
    rec, state, how = initial_flow(tmp_path / "smoke.h5", case, "smoke",
                                   make_setup(case, "smoke"))
    assert how is None
    np.testing.assert_array_equal(state["q"], rec.state["q"])
    np.testing.assert_array_equal(state["q_prev"], rec.state["q_prev"])
