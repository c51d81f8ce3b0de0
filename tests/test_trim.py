"""Trim (docs/method.md §8) on the analytic stand-in, whose equilibrium is known."""

import json
import math
from dataclasses import replace

import h5py
import numpy as np
import pytest

from derivs.aero import AnalyticAero

from derivs.problem import EvalPoint
from derivs.case import TrimSettings
from derivs.resultsfile import write_equilibrium
from derivs.trim import trim, trim_request


class Counting:
    """Evaluates batches with a model and remembers every batch."""

    def __init__(self, model):
        self.model = model
        self.batches = []

    def __call__(self, points):
        self.batches.append(list(points))
        return [self.model.evaluate(p) for p in points]


def _unknowns(p: EvalPoint) -> np.ndarray:
    return np.array([p.alpha_d, p.alpha_u, p.phi_bar])


@pytest.fixture()
def model(hoverfly_case):
    return AnalyticAero(hoverfly_case)


@pytest.fixture()
def start(hoverfly_case):
    return EvalPoint.from_case(hoverfly_case)


@pytest.mark.parametrize("method", ["broyden", "newton"])
def test_trim_finds_the_known_equilibrium(model, start, hoverfly_case, method):
    ev = Counting(model)
    eq = trim(ev, start, hoverfly_case.ref.W_plus, TrimSettings(tolerance=1e-11, method=method))
    assert eq.converged and np.max(np.abs(eq.residual)) < 1e-11
    np.testing.assert_allclose(_unknowns(eq.point), _unknowns(model.equilibrium), atol=1e-10)
    assert 2 <= eq.iterations <= 6
    # the start, then its three finite-difference points in one batch
    assert ev.batches[0] == [start] and len(ev.batches[1]) == 3
    if method == "broyden":  # then one evaluation per step
        assert [len(b) for b in ev.batches[2:]] == [1] * eq.iterations
    else:  # a new Jacobian at every iterate that has not converged
        assert [len(b) for b in ev.batches[2:]] == [1, 3] * (eq.iterations - 1) + [1]
    assert eq.n_evaluations == sum(len(b) for b in ev.batches)
    assert eq.history[-1].point == eq.point and eq.history[-1].role == "iterate"


def test_default_tolerance_and_jacobian(model, start, hoverfly_case):
    settings = TrimSettings()
    eq = trim(Counting(model), start, hoverfly_case.ref.W_plus, settings)
    assert eq.converged and np.max(np.abs(eq.residual)) < 0.01
    assert eq.tolerance == 0.01
    # finite-difference steps of 2 degrees in alpha1, alpha2, phi_bar (offsets are
    # reported in the order alpha1, phi_bar, alpha2)
    fd = [e.point for e in eq.history if e.role == "jacobian"]
    steps = [np.degrees(p.variable_offsets(start)[4:]) for p in fd]
    np.testing.assert_allclose(steps, [[2, 0, 0], [0, 0, 2], [0, 2, 0]], atol=1e-12)
    # the initial Jacobian approximates the model's control derivatives
    # (columns alpha1, alpha2, phi_bar) to within the curvature over 2 degrees
    d = model.derivatives
    exact = np.array([[d["Xa1"], d["Xa2"], d["Xphibar"]], [d["Za1"], d["Za2"], d["Zphibar"]],
                      [d["Ma1"], d["Ma2"], d["Mphibar"]]])
    ev = Counting(model)
    first = trim(ev, start, hoverfly_case.ref.W_plus, replace(settings, max_iterations=1,
                                                              method="newton", tolerance=1e-12))
    assert not first.converged and first.iterations == 1
    np.testing.assert_allclose(first.jacobian, exact, atol=0.1)


def test_linear_model_trims_in_one_newton_step(hoverfly_case, start):
    linear = AnalyticAero(hoverfly_case, nonlinearity=0.0)
    eq = trim(Counting(linear), start, hoverfly_case.ref.W_plus,
              TrimSettings(tolerance=1e-12, method="newton"))
    assert eq.iterations == 1 and np.max(np.abs(eq.residual)) < 1e-12


def test_long_steps_are_shortened(hoverfly_case):
    far = AnalyticAero(hoverfly_case, equilibrium_offset_deg=(12.0, 0.0, 0.0), nonlinearity=0.0)
    start = EvalPoint.from_case(hoverfly_case)
    settings = TrimSettings(tolerance=1e-9, max_step=math.radians(5.0))
    eq = trim(Counting(far), start, hoverfly_case.ref.W_plus, settings)
    iterates = [e.point for e in eq.history if e.role == "iterate"]
    first_step = np.degrees(iterates[1].variable_offsets(iterates[0])[4:])
    assert np.max(np.abs(first_step)) == pytest.approx(5.0)
    assert eq.converged and eq.iterations >= 3
    np.testing.assert_allclose(_unknowns(eq.point), _unknowns(far.equilibrium), atol=1e-8)


def test_not_converged_is_reported(model, start, hoverfly_case):
    eq = trim(Counting(model), start, hoverfly_case.ref.W_plus,
              TrimSettings(tolerance=1e-14, max_iterations=1))
    assert not eq.converged and eq.iterations == 1


def test_trim_starts_from_hover(model, start, hoverfly_case):
    with pytest.raises(ValueError, match="body motion"):
        trim(Counting(model), start.perturbed("u", 0.1), hoverfly_case.ref.W_plus,
             TrimSettings())


def test_equilibrium_writes_itself(model, start, hoverfly_case, tmp_path):
    eq = trim(Counting(model), start, hoverfly_case.ref.W_plus, TrimSettings())
    with h5py.File(tmp_path / "e.h5", "w") as f:
        write_equilibrium(f, eq)
    with h5py.File(tmp_path / "e.h5", "r") as f:
        g = f["equilibrium"]
        assert g.attrs["key"] == eq.point.key()
        assert bool(g.attrs["converged"])
        np.testing.assert_array_equal(g["residual"][()], eq.residual)
        assert g["history/inputs"].shape == (eq.n_evaluations, 7)
        assert list(g["history/role"].asstr()[()][:4]) == ["iterate"] + ["jacobian"] * 3
        assert g.attrs["start_from"] == "given"
        assert json.loads(g.attrs["request"]) == trim_request(start, TrimSettings())
    s = eq.summary()
    assert s["alpha_d_deg"] == pytest.approx(math.degrees(eq.point.alpha_d))
    assert set(s["residuals"]) == {"X", "Z_plus_W", "M"}


def test_a_trimmed_start_costs_one_evaluation(model, hoverfly_case):
    ev = Counting(model)
    eq = trim(ev, model.equilibrium, hoverfly_case.ref.W_plus, TrimSettings())
    assert eq.converged and eq.iterations == 0 and ev.batches == [[model.equilibrium]]


def test_tolerance_and_iteration_limit_only_truncate_the_path(model, start, hoverfly_case):
    """What a pipeline's replay of a stored trim relies on (derivs.pipeline.trim_start):
    settings equal in trim_request give the same path, however far it goes."""
    loose, strict = TrimSettings(), TrimSettings(tolerance=1e-10, max_iterations=20)
    assert trim_request(start, loose) == trim_request(start, strict)
    short = trim(Counting(model), start, hoverfly_case.ref.W_plus, loose)
    long = trim(Counting(model), start, hoverfly_case.ref.W_plus, strict)
    assert long.iterations > short.iterations
    assert [e.point for e in long.history[:short.n_evaluations]] == [
        e.point for e in short.history]
    other = replace(loose, steps=(math.radians(1.0),) * 3)
    assert trim_request(start, other) != trim_request(start, loose)
    assert long.start == start and long.start_from == "given"
    assert long.request == trim_request(start, strict)
