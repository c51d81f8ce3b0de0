"""The predictor of the next time level (``SolverSettings.predictor``,
docs/solver.md "A predictor of the next time level"): the sub-iterations of
step n+1 start from 2 q^n − q^{n−1} where that is not worse than q^n, and
stop at the same absolute targets, so the loads are those of the
unpredicted run to its convergence error, in fewer sub-iterations; the
first step from rest is unchanged, a worse extrapolation falls back to q^n
bit for bit, and it works inside the FAS cycle.  On the tiny O-H grid of
tests/test_solver_verification.py (960 cells, seconds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flapcfd import kernels as kn
from flapcfd.case import physics_signature
from flapcfd.solver.flow import PREDICTORS, FlowSolver, SolverSettings
from flapcfd.wing.kinematics import FlappingKinematics

from test_solver_verification import tiny_oh_grid

P = kn.PAD
DT = 0.05
#: the drop of the compared runs, and of their reference
DROP, REF_DROP = 1e-6, 1e-10
STEPS = 4


@pytest.fixture(scope="module")
def tiny(hoverfly_case):
    """A solver on the tiny grid and its state after 4 steps from rest, each
    converged to 1e-6 (past the impulsive start, whose first steps have no
    smooth trend to extrapolate)."""
    nodes, k_wall = tiny_oh_grid()
    s = FlowSolver(nodes, k_wall, FlappingKinematics.from_case(hoverfly_case), 400.0, DT,
                   SolverSettings(residual_drop=DROP, max_subiterations=2000))
    for _ in range(4):
        s.step()
    return s, s.state()


def run(s, state, steps, **settings):
    """``steps`` steps from ``state``: the StepInfos and the loads (F, M) per
    step (steps, 6)."""
    s.load_state(state)
    s.settings = SolverSettings(max_subiterations=2000, **settings)
    infos, loads = [], []
    for _ in range(steps):
        infos.append(s.step())
        loads.append(np.concatenate(s.loads()))
    return infos, np.array(loads)


@pytest.mark.parametrize("levels", [0, 3])
def test_same_loads_in_fewer_subiterations(tiny, levels):
    """Converged to the same drop δ = 1e-6, the predicted run's loads are the
    unpredicted run's to their convergence error: both within 5 δ (relative
    to the largest |F_i|, |M_i|) of a run converged to 1e-10, and of each
    other.  A stop at a residual drop δ leaves a loads error of order δ
    (the iterate's error is the residual over the slowest mode's rate);
    measured here: the unpredicted run 0.1–0.6 δ, the predicted one up to
    2 δ, since it stops earlier in the slow modes (docs/solver.md).  With
    fewer sub-iterations (FAS cycles with multigrid) in every step after
    the first (whose q^{n−1} is the fixture's; there no more) and 10 %
    fewer in all (measured 22 % and 17 %)."""
    s, state = tiny
    ref = run(s, state, STEPS, residual_drop=REF_DROP, multigrid_levels=levels)[1]
    none_i, none = run(s, state, STEPS, residual_drop=DROP, multigrid_levels=levels)
    lin_i, lin = run(s, state, STEPS, residual_drop=DROP, multigrid_levels=levels,
                     predictor="linear")
    assert all(i.converged for i in none_i + lin_i)
    assert all(i.predicted and i.res_pred < i.res0 for i in lin_i)
    scale = np.abs(ref).max(0)
    for a, b in ((none, ref), (lin, ref), (lin, none)):
        assert (np.abs(a - b) / scale).max() <= 5 * DROP
    n_none, n_lin = [i.n_sub for i in none_i], [i.n_sub for i in lin_i]
    assert n_lin[0] <= n_none[0], (n_lin, n_none)
    assert all(a < b for a, b in zip(n_lin[1:], n_none[1:])), (n_lin, n_none)
    assert sum(n_lin) < 0.9 * sum(n_none), (n_lin, n_none)
    # the references of the relative tests stay those of q^n
    assert lin_i[0].res0 == none_i[0].res0 and lin_i[0].div_l2_0 == none_i[0].div_l2_0


@pytest.mark.parametrize("dt", [DT, np.inf])
def test_first_step_and_steady_problems_are_unchanged_bit_for_bit(hoverfly_case, dt):
    """From rest q^{n−1} = q^n: nothing to extrapolate, no extra residual,
    the step is the unpredicted one bit for bit; so is every step of a
    steady problem."""
    nodes, k_wall = tiny_oh_grid()
    motion = FlappingKinematics.from_case(hoverfly_case)
    out = {}
    for pred in PREDICTORS:
        s = FlowSolver(nodes, k_wall, motion, 400.0, dt,
                       SolverSettings(residual_drop=1e-3, max_subiterations=40, predictor=pred))
        infos = [s.step() for _ in range(1 if np.isfinite(dt) else 3)]
        out[pred] = ([repr(i) for i in infos], s.state(), np.concatenate(s.loads()))
    (ia, sa, la), (ib, sb, lb) = out["none"], out["linear"]
    assert ia == ib and "res_pred=nan" in ib[0] and "predicted=False" in ib[0]
    assert np.array_equal(sa["q"], sb["q"]) and np.array_equal(sa["q_prev"], sb["q_prev"])
    assert np.array_equal(la, lb)


@pytest.mark.parametrize("levels", [0, 3])
def test_a_worse_extrapolation_falls_back_to_q_n_bit_for_bit(tiny, levels):
    """q^{n−1} made far off (a uniform 0.3 in u, in both runs: the BDF2
    history is the same wrong one): the extrapolation's time term is twice
    q^n's, it is refused, and the step is the unpredicted one bit for bit
    (q^n's residual recomputed, so the sweep or the FAS cycle starts from
    a consistent work array)."""
    s, state = tiny
    off = dict(state, q_prev=state["q_prev"].copy())
    off["q_prev"][..., 1] -= 0.3
    out = {}
    for pred in PREDICTORS:
        infos, loads = run(s, off, 1, residual_drop=1e-3, multigrid_levels=levels,
                           predictor=pred)
        out[pred] = (infos[0], s.state(), loads)
    (a, sa, la), (b, sb, lb) = out["none"], out["linear"]
    assert not b.predicted and b.res_pred > b.res0
    assert repr(dataclasses.replace(b, res_pred=np.nan)) == repr(a)
    assert np.array_equal(sa["q"], sb["q"]) and np.array_equal(la, lb)


@pytest.mark.parametrize("res_pred, div_pred, kept", [
    (0.5, 0.5, True), (0.5, 1.0, True), (0.5, 2.0, False), (1.0, 0.5, False),
    (1.5, 0.5, False), (np.nan, 0.5, False),
])
def test_the_rule_and_the_residual_evaluations(tiny, res_pred, div_pred, kept):
    """Kept iff the test's residual norm is below q^n's and its ∇·u (the L2
    norm here) not above; one residual evaluation more than without the
    predictor when kept, two when refused (the sweeps scripted: the residual
    drops to 1e-9 after the first)."""
    s, state = tiny
    s.load_state(state)
    s.settings = SolverSettings(residual_drop=1e-3, max_subiterations=10, predictor="linear")
    qn = state["q"]
    calls: list[np.ndarray] = []
    sweeps: list[int] = []

    def residual():
        calls.append(s._q[P:-P, P:-P, P:-P].copy())
        if sweeps:
            return 1e-9, 1e-9, 1e-9
        if len(calls) == 2:  # the extrapolation
            return res_pred, 1.0, div_pred
        return 1.0, 1.0, 1.0

    vars(s).update(residual=residual, _sweep=lambda: sweeps.append(1))
    try:
        info = s.step()
    finally:
        del vars(s)["residual"], vars(s)["_sweep"]
    assert info.predicted is kept and info.n_sub == 1 and info.converged
    assert info.res0 == 1.0 and (info.res_pred == res_pred or np.isnan(res_pred))
    assert len(calls) == info.n_sub + (2 if kept else 3)
    assert np.array_equal(calls[0], qn)
    assert np.array_equal(calls[1], qn + (qn - state["q_prev"]))
    assert np.array_equal(calls[-1], calls[1] if kept else qn)


def test_restart_with_the_predictor_is_bit_for_bit(tiny):
    """The extrapolation uses only the two stored time levels: a restart
    reproduces the run."""
    s, state = tiny
    first = run(s, state, 2, residual_drop=1e-3, predictor="linear")
    mid = s.state()
    a = run(s, mid, 2, residual_drop=1e-3, predictor="linear")
    end = s.state()
    b = run(s, state, 4, residual_drop=1e-3, predictor="linear")
    assert [repr(i) for i in first[0] + a[0]] == [repr(i) for i in b[0]]
    assert np.array_equal(end["q"], s.state()["q"])


def test_settings_and_case_key(hoverfly_case):
    """[cfd] predictor reaches the solver, is checked, and at its default
    stays out of the physics signature (older run stores and checkpoints
    stay valid)."""
    assert SolverSettings().predictor == "none"
    with pytest.raises(ValueError, match="predictor must be one of"):
        SolverSettings(predictor="quadratic")
    assert SolverSettings.from_case(hoverfly_case).predictor == "none"
    assert "predictor" not in physics_signature(hoverfly_case)["cfd"]
    on = hoverfly_case.with_values(cfd={"predictor": "linear"})
    assert SolverSettings.from_case(on).predictor == "linear"
    assert physics_signature(on)["cfd"]["predictor"] == "linear"
