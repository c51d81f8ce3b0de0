"""The linear model where other tools take it (python-control, MATLAB), the
control responses, and damping ratio and natural frequency."""

import math

import numpy as np
import pytest
import scipy.io
import scipy.linalg

from derivs import analyze, load_derivative_set
from derivs.linear.export import to_statespace, write_mat
from derivs.linear.response import forced_response, step_response
from derivs.problem import CONTROLS, STATES


@pytest.fixture(scope="module")
def published(repo_root):
    return analyze(load_derivative_set(repo_root / "cases" / "hoverfly-published-derivatives.toml"))


def test_statespace_has_our_modes_and_the_gain_sign_flips(published):
    control = pytest.importorskip("control")
    sys = to_statespace(published.model)
    assert sys.state_labels == list(STATES) and sys.input_labels == list(CONTROLS)
    ours = np.sort_complex(np.array([m.eigenvalue for m in published.modes]))
    np.testing.assert_allclose(np.sort_complex(control.poles(sys)), ours, atol=1e-12)
    # python-control feeds back u = -K x: the same closed loop with K_pc = -K_ours
    for design in published.designs.values():
        closed = control.ss(sys.A - sys.B @ (-design.K), sys.B, sys.C, sys.D)
        want = np.sort_complex(np.linalg.eigvals(published.model.A + published.model.B @ design.K))
        np.testing.assert_allclose(np.sort_complex(control.poles(closed)), want, atol=1e-9)


def test_mat_file_round_trip(published, tmp_path):
    K = {name: d.K for name, d in published.designs.items()}
    path = write_mat(tmp_path / "m.mat", published.model, m_plus=64.24, Iy_plus=11.65,
                     g_plus=0.0227, wingbeat_frequency_hz=160.0, gains=K)
    back = scipy.io.loadmat(path)
    np.testing.assert_array_equal(back["A"], published.model.A)
    np.testing.assert_array_equal(back["B"], published.model.B)
    def cellstr(a):  # MATLAB cell array of strings
        return [str(np.squeeze(s)) for s in a.ravel()]

    assert cellstr(back["state_names"]) == list(STATES)
    assert cellstr(back["input_units"]) == ["rad"] * 4
    assert "c = +K x" in str(back["gain_convention"])
    first = next(iter(published.designs))
    key = "K_" + first.replace("+", "_").replace("-", "_")
    np.testing.assert_array_equal(back[key], published.designs[first].K)


def test_step_response_is_the_closed_form(published):
    A, B = published.model.A, published.model.B
    r = step_response(published.model, "alpha2", amplitude=0.02, duration=12.0, samples=121)
    b = B[:, CONTROLS.index("alpha2")] * 0.02
    for t, x in zip(r.t[::20], r.x[::20]):
        exact = np.linalg.solve(A, (scipy.linalg.expm(A * t) - np.eye(4)) @ b)
        np.testing.assert_allclose(x, exact, atol=1e-10)
    with pytest.raises(ValueError, match="unknown control"):
        step_response(published.model, "rudder")
    with pytest.raises(ValueError, match="shape"):
        forced_response(published.model, r.t, r.c[:, :2])


def test_damping_ratio_and_natural_frequency(published):
    osc = published.modes[0]
    lam = osc.eigenvalue
    assert osc.natural_frequency == pytest.approx(abs(lam))
    assert osc.damping_ratio == pytest.approx(-lam.real / abs(lam))
    assert osc.damping_ratio < 0  # the unstable oscillation
    assert osc.natural_frequency_hz == pytest.approx(abs(lam) * 160.0 / (2 * math.pi))
    assert [m.damping_ratio for m in published.modes[2:]] == pytest.approx([1.0, 1.0])


def test_figure_labels_are_typeset_and_the_linear_range_is_marked(published):
    from derivs.linear_report import design_label, plot_responses

    assert design_label("Phi+phi_bar") == "ΔΦ and Δφ̄ feedback"
    assert design_label("open_loop") == "open loop"
    assert design_label("placement") == "full-state pole placement"
    fig = plot_responses(published, ["open_loop"])  # the unstable hover grows past the range
    assert "leaves the range of a linear model" in fig._suptitle.get_text()
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["open loop"]
    closed = plot_responses(published, list(published.designs))
    assert "leaves the range" not in closed._suptitle.get_text()
