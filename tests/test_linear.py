"""Linear analysis (docs/method.md §10): the published A, B, eigenvalues and gains,
and the invariants every derivative set must satisfy."""

import itertools
import json
import math
from dataclasses import replace

import h5py
import numpy as np
import pytest
import scipy.linalg

from derivs.linear import (
    DECOUPLED_PAIRS,
    AnalysisSettings,
    DesignError,
    LinearModel,
    analyze,
    controllability,
    decoupled_design,
    eigen_modes,
    modal_decomposition,
    place,
    response,
    system_matrices,
)
from derivs.problem import CONTROLS
from derivs.resultsfile import load_derivative_set, read_linear, write_linear

# docs/method.md §10, as printed.
A_PUBLISHED = np.array([
    [-0.0199, 0.0002, -0.0044, -0.0227],
    [-0.0006, -0.0196, 0, 0],
    [0.1991, 0.0043, -0.0026, 0],
    [0, 0, 1, 0],
])  # fmt: skip
B_PUBLISHED = np.array([
    [0, 0.0006, -0.0030, -0.0479],
    [-0.0321, -0.0453, 0, 0.0002],
    [0.0026, 0.0026, -0.3073, 0.0455],
    [0, 0, 0, 0],
])  # fmt: skip
EIG_PUBLISHED = [0.074 + 0.144j, 0.074 - 0.144j, -0.171, -0.020]
GAINS_PUBLISHED = {"k1": 3.751, "k2": 0.058, "k3": 1.293, "k4": 0.228}
POLES = np.array([-0.14 + 0.144j, -0.14 - 0.144j, -0.14, -0.14])


@pytest.fixture(scope="module")
def dset(repo_root):
    return load_derivative_set(repo_root / "cases" / "hoverfly-published-derivatives.toml")


@pytest.fixture(scope="module")
def other(repo_root):
    return load_derivative_set(repo_root / "cases" / "example-other-insect-derivatives.toml")


@pytest.fixture(scope="module")
def analysis(dset):
    return analyze(dset)


def _distance(a, b):
    """Largest |a_i - b_p(i)| under the best one-to-one pairing p."""
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    assert a.shape == b.shape
    return min(np.abs(a - b[list(p)]).max() for p in itertools.permutations(range(b.size)))


def _block_diagonal_error(A_nn, modes):
    """Largest entry outside the 2x2 / 1x1 blocks of the modes."""
    mask = np.ones_like(A_nn, dtype=bool)
    i = 0
    while i < len(modes):
        size = 2 if modes[i].eigenvalue.imag != 0 else 1
        mask[i : i + size, i : i + size] = False
        i += size
    return np.abs(A_nn[mask]).max(initial=0.0)


# ---------------------------------------------------------------- published numbers


def test_A_B_reproduce_spec_to_printed_digits(dset):
    A, B = system_matrices(dset)
    # Printed to 4 decimals: rounding leaves at most half a unit of the last digit.
    assert np.abs(A - A_PUBLISHED).max() <= 0.5e-4
    assert np.abs(B - B_PUBLISHED).max() <= 0.5e-4
    assert np.all(B[3] == 0.0)
    assert A[0, 3] == -dset.g_plus and A[3, 2] == 1.0


def test_published_eigenvalues_and_modes(analysis):
    lam = analysis.eigenvalues
    # printed to 3 decimals: real and imaginary parts each within half a unit
    assert np.abs(lam.real - np.real(EIG_PUBLISHED)).max() <= 0.5e-3
    assert np.abs(lam.imag - np.imag(EIG_PUBLISHED)).max() <= 0.5e-3
    kinds = [m.kind for m in analysis.modes]
    assert kinds == ["oscillatory", "oscillatory", "subsidence", "subsidence"]
    assert [m.stable for m in analysis.modes] == [False, False, True, True]
    m1, m3 = analysis.modes[0], analysis.modes[2]
    assert m1.period == pytest.approx(2 * math.pi / lam[0].imag, rel=1e-12)
    assert m1.time_to_double == pytest.approx(math.log(2) / lam[0].real, rel=1e-12)
    assert m1.time_to_half is None and m3.time_to_double is None and m3.period is None
    assert m3.time_to_half == pytest.approx(math.log(2) / -lam[2].real, rel=1e-12)
    assert m1.period_s == pytest.approx(m1.period / 160.0)
    assert m3.time_to_half_s == pytest.approx(m3.time_to_half / 160.0)
    # unstable oscillation doubles in about 9.3 wing beats, period about 43.5
    assert m1.time_to_double == pytest.approx(9.32, abs=0.01)
    assert m1.period == pytest.approx(43.5, abs=0.05)


def test_eigenvectors_relative_to_theta(analysis):
    A = analysis.model.A
    for m in analysis.modes:
        assert np.allclose(A @ m.eigenvector, m.eigenvalue * m.eigenvector, atol=1e-14)
        assert np.linalg.norm(m.eigenvector) == pytest.approx(1.0)
        assert m.reference == 3
        assert m.magnitude[3] == pytest.approx(1.0) and m.phase_deg[3] == 0.0
        # δq = λ δθ: the kinematic row of A
        assert m.relative[2] == pytest.approx(m.eigenvalue, abs=1e-14)
    m1, m2 = analysis.modes[:2]
    assert np.allclose(m1.magnitude, m2.magnitude)
    assert np.allclose(m1.phase_deg, -m2.phase_deg)
    assert m1.phase_deg[2] == pytest.approx(math.degrees(np.angle(m1.eigenvalue)))


def test_paper_gains_from_the_printed_matrices(dset):
    """The paper computed its gains from the matrices as printed (4 decimals):
    with them every gain comes out to the printed digits."""
    model = LinearModel(A=A_PUBLISHED, B=B_PUBLISHED, wingbeat_frequency_hz=160.0)
    d = decoupled_design(model, "Phi", "phi_bar", AnalysisSettings())
    for k, v in GAINS_PUBLISHED.items():
        assert d.gains[k] == pytest.approx(v, abs=0.5e-3), k


def test_paper_gains_from_the_derivatives(analysis, dset):
    d = analysis.designs["Phi+phi_bar"]
    for k in ("k2", "k3", "k4"):
        assert d.gains[k] == pytest.approx(GAINS_PUBLISHED[k], abs=0.5e-3), k
    # k1 = (-0.14 - Zw/m) / (ZPhi/m) from the unrounded derivatives is 3.7542;
    # the paper's 3.751 is the same formula on the rounded A, B
    # (-0.14 + 0.0196) / -0.0321.  The derivatives are printed to 0.005, which
    # alone moves k1 by (|dk1/dZw| + |dk1/dZPhi|) * 0.005:
    m, zphi = dset.m_plus, dset.control["ZPhi"]
    k1 = d.gains["k1"]
    spread = (1 / abs(zphi) + abs(k1 / zphi)) * 0.005
    assert spread == pytest.approx(0.0115, abs=1e-4)
    assert abs(k1 - GAINS_PUBLISHED["k1"]) <= spread
    assert k1 == pytest.approx((-0.14 * m - dset.stability["Zw"]) / zphi, rel=1e-12)
    # sign convention c = +K x: λ4 = Zw/m + (ZPhi/m) k1 is the desired pole
    A, B = analysis.model.A, analysis.model.B
    assert A[1, 1] + B[1, 0] * k1 == pytest.approx(-0.14, abs=1e-15)


# ---------------------------------------------------------------- modal decomposition


def test_modal_matrix_is_the_spec_recipe(analysis):
    w, V = np.linalg.eig(analysis.model.A)
    i1 = int(np.argmax(w.imag))
    real = sorted(np.flatnonzero(w.imag == 0), key=lambda i: -abs(w[i]))
    M = np.column_stack([2 * V[:, i1].real, 2 * V[:, i1].imag, V[:, real[0]].real,
                         V[:, real[1]].real])
    assert np.array_equal(analysis.modal.M, M)


def test_modal_form_is_block_diagonal(analysis):
    md, modes = analysis.modal, analysis.modes
    A = analysis.model.A
    assert _block_diagonal_error(md.A_nn, modes) <= 1e-13 * np.abs(A).max()
    s, w = modes[0].eigenvalue.real, modes[0].eigenvalue.imag
    assert np.allclose(md.A_nn[:2, :2], [[s, w], [-w, s]], atol=1e-14)
    assert md.A_nn[2, 2] == pytest.approx(modes[2].eigenvalue.real, abs=1e-15)
    assert md.A_nn[3, 3] == pytest.approx(modes[3].eigenvalue.real, abs=1e-15)
    assert np.allclose(md.M @ md.B_n, analysis.model.B, atol=1e-15)


def test_which_control_moves_which_mode(analysis):
    # ΔΦ and Δα1 move the vertical mode λ4, Δφ̄ and Δα2 the u-q-θ modes.
    assert analysis.modal.moves.tolist() == [
        [False, False, True, True],
        [False, False, True, True],
        [False, False, True, True],
        [True, True, False, False],
    ]
    assert np.allclose(analysis.modal.authority.max(axis=1), 1.0)


def _similar(blocks, seed):
    """A real matrix similar to a block-diagonal one (known spectrum)."""
    D = scipy.linalg.block_diag(*blocks)
    T = np.random.default_rng(seed).normal(size=D.shape) + 3 * np.eye(len(D))
    return np.linalg.solve(T, D @ T)


@pytest.mark.parametrize(
    "blocks,kinds",
    [
        ([[[-0.1]], [[0.05]], [[-0.3]], [[-0.02]]],
         ["subsidence", "divergence", "subsidence", "subsidence"]),
        ([[[0.05, 0.2], [-0.2, 0.05]], [[-0.1, 0.1], [-0.1, -0.1]]], ["oscillatory"] * 4),
    ],
    ids=["all-real", "two-pairs"],
)
def test_modal_form_general_case(blocks, kinds):
    A = _similar(blocks, seed=1)
    modes = eigen_modes(A, 100.0)
    assert sorted(m.kind for m in modes) == sorted(kinds)
    md = modal_decomposition(LinearModel(A=A, B=None, wingbeat_frequency_hz=100.0), modes)
    assert _block_diagonal_error(md.A_nn, modes) <= 1e-12
    assert md.B_n is None and md.moves is None
    # pairs first (decreasing real part), then real ones by decreasing |λ|
    lam = [m.eigenvalue for m in modes]
    if kinds[0] == "oscillatory":
        assert lam[0].real > lam[2].real and lam[0].imag > 0 and lam[2].imag > 0
        assert np.allclose(md.A_nn[2:, 2:], [[-0.1, 0.1], [-0.1, -0.1]], atol=1e-12)
    else:
        assert [abs(z) for z in lam] == sorted((abs(z) for z in lam), reverse=True)


# ---------------------------------------------------------------- controllability


def test_controllability_of_all_subsets(analysis):
    c = analysis.controllability
    assert len(c.subsets) == 15 and c.subsets[0] == ("Phi",) and c.subsets[-1] == CONTROLS
    # Mathematically every subset reaches every mode: the couplings are small, not zero.
    assert c.kalman_rank.tolist() == [4] * 15
    # Effectively a vertical control (ΔΦ or Δα1) and a longitudinal one
    # (Δφ̄ or Δα2) are both needed, as the study concludes.
    expected = [s for s in c.subsets
                if set(s) & {"Phi", "alpha1"} and set(s) & {"phi_bar", "alpha2"}]
    assert c.controllable_subsets == expected
    assert len([s for s in expected if len(s) == 2]) == 4
    assert set(map(tuple, (sorted(p) for p in DECOUPLED_PAIRS))) == {
        tuple(sorted(s)) for s in expected if len(s) == 2
    }
    # the strict test is recovered with a zero threshold
    strict = controllability(analysis.model, analysis.modes, authority_threshold=0.0)
    assert strict.controllable.all()


def test_uncontrollable_system_is_detected():
    # w decoupled from u, q, θ; ΔΦ acts on w only, Δφ̄ on q only.
    A = np.array([[-0.02, 0, -0.004, -0.02], [0, -0.02, 0, 0], [0.2, 0, -0.003, 0], [0, 0, 1, 0]])
    B = np.zeros((4, 4))
    B[1, 0] = -0.03
    B[2, 2] = -0.3
    model = LinearModel(A=A, B=B, wingbeat_frequency_hz=100.0)
    modes = eigen_modes(A, 100.0)
    c = controllability(model, modes)
    rank = dict(zip(c.subsets, c.kalman_rank))
    assert rank[("Phi",)] == 1 and rank[("phi_bar",)] == 3 and rank[("Phi", "phi_bar")] == 4
    assert rank[("alpha1",)] == 0
    pbh = dict(zip(c.subsets, c.mode_controllable))
    vertical = [i for i, m in enumerate(modes) if abs(m.eigenvector[1]) > 0.99]
    assert pbh[("phi_bar",)].tolist() == [i not in vertical for i in range(4)]
    assert c.controllable_subsets == [s for s in c.subsets if {"Phi", "phi_bar"} <= set(s)]


# ---------------------------------------------------------------- designs


def test_every_design_stabilizes_the_coupled_system(analysis):
    assert set(analysis.designs) == {f"{v}+{lg}" for v, lg in DECOUPLED_PAIRS} | {
        "placement", "lqr"}
    A, B = analysis.model.A, analysis.model.B
    for name, d in analysis.designs.items():
        assert d.stable, name
        assert _distance(np.linalg.eigvals(A + B @ d.K), d.closed_loop_eigenvalues) < 1e-12
        unused = [CONTROLS.index(c) for c in CONTROLS if c not in d.controls]
        assert np.all(d.K[unused] == 0.0), name


def test_decoupled_designs_place_the_desired_poles(analysis):
    A = analysis.model.A
    idx = [0, 2, 3]
    for v, lg in DECOUPLED_PAIRS:
        d = analysis.designs[f"{v}+{lg}"]
        # repeated poles: eigenvalues good to ~sqrt(eps), the polynomial to round-off
        assert _distance(d.subsystem_eigenvalues, POLES) < 1e-6
        F3 = A[np.ix_(idx, idx)] + np.outer(analysis.model.B[idx, CONTROLS.index(lg)],
                                            d.K[CONTROLS.index(lg), idx])
        assert np.allclose(np.poly(F3), np.real(np.poly(POLES[:3])), atol=1e-12)
        # the neglected coupling moves the full system's poles only a little
        assert _distance(d.closed_loop_eigenvalues, POLES) < 0.01


def test_full_state_placement_and_lqr(analysis):
    A, B = analysis.model.A, analysis.model.B
    d = analysis.designs["placement"]
    assert _distance(d.closed_loop_eigenvalues, POLES) < 1e-6
    assert np.allclose(np.poly(A + B @ d.K), np.real(np.poly(POLES)), atol=1e-12)
    lqr = analysis.designs["lqr"]
    Q, R = analysis.settings.lqr_weights
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    assert np.allclose(lqr.K, -np.linalg.solve(R, B.T @ P))
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
    assert np.abs(residual).max() < 1e-10 * np.abs(P).max()


def test_place_handles_repeated_poles_and_rank_deficient_B():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.1, -0.2, 0.3]])
    b = np.array([[0.0], [0.0], [1.0]])
    triple = (-0.5, -0.5, -0.5)
    K = place(A, b, triple)  # single input: Ackermann
    assert np.allclose(np.poly(A + b @ K), np.poly(triple), atol=1e-12)
    B2 = np.hstack([b, 2 * b])  # two columns, rank one
    K2 = place(A, B2, triple)
    assert np.allclose(np.poly(A + B2 @ K2), np.poly(triple), atol=1e-12)
    with pytest.raises(DesignError, match="not controllable"):
        place(np.diag([1.0, 2.0, 3.0]), np.array([[1.0], [1.0], [0.0]]), triple)


def test_infeasible_designs_are_left_out_with_a_note(dset):
    ctl = dict(dset.control, ZPhi=0.0)
    a = analyze(replace(dset, control=ctl))
    assert "Phi+phi_bar" not in a.designs and "Phi+alpha2" not in a.designs
    assert "alpha1+phi_bar" in a.designs
    assert any("Phi+phi_bar" in n and "vertical equation" in n for n in a.notes)


def test_other_poles(dset):
    s = AnalysisSettings(vertical_pole=-0.2, longitudinal_poles=([-0.1, 0.05], [-0.1, -0.05],
                                                                 [-0.3, 0]))
    a = analyze(dset, s)
    d = a.designs["Phi+phi_bar"]
    poles = [-0.1 + 0.05j, -0.1 - 0.05j, -0.3, -0.2]
    assert _distance(d.subsystem_eigenvalues, poles) < 1e-9
    assert _distance(a.designs["placement"].closed_loop_eigenvalues, poles) < 1e-9


# ---------------------------------------------------------------- responses


def test_responses(analysis):
    s = analysis.settings
    x0 = np.array(s.disturbance)
    A, B = analysis.model.A, analysis.model.B
    ol = analysis.responses["open_loop"]
    assert ol.t[-1] == s.duration and ol.t.size == s.samples and ol.c is None
    exact = scipy.linalg.expm(A * s.duration) @ x0
    assert np.allclose(ol.x[-1], exact, rtol=1e-9, atol=1e-15)
    assert np.abs(ol.x[-1]).max() > 10 * np.abs(x0).max()  # the unstable mode grows
    for name, d in analysis.designs.items():
        r = analysis.responses[name]
        assert np.allclose(r.x[-1], scipy.linalg.expm((A + B @ d.K) * s.duration) @ x0,
                           rtol=1e-9, atol=1e-15)
        assert np.abs(r.x[-1]).max() < 0.05 * np.abs(x0).max(), name
        assert np.allclose(r.c, r.x @ d.K.T)
    one = response(analysis.model, replace(s, disturbance=(0, 0, 0, 0.01)))
    assert one.x[0].tolist() == [0, 0, 0, 0.01]


# ---------------------------------------------------------------- settings


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"longitudinal_poles": (-0.1 + 0.1j, -0.1, -0.2)}, "conjugate pairs"),
        ({"longitudinal_poles": (-0.1, -0.2)}, "need 3 poles"),
        ({"full_state_poles": (-0.1, -0.2, -0.3)}, "need 4 poles"),
        ({"full_state_controls": ("Phi", "beta")}, "full_state_controls"),
        ({"lqr_Q": (1, 1, 1)}, "lqr_Q"),
        ({"lqr_R": (1, 1)}, "lqr_R: need 4"),
        ({"disturbance": (0.01, 0, 0, math.nan)}, "disturbance"),
        ({"duration": 0.0}, "duration"),
        ({"samples": 1}, "samples"),
        ({"authority_threshold": 1.5}, "authority_threshold"),
    ],
)
def test_bad_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        AnalysisSettings(**kw)


def test_settings_dict_round_trip():
    s = AnalysisSettings(full_state_controls=("Phi", "phi_bar"), lqr_R=(2.0, 3.0))
    assert AnalysisSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert AnalysisSettings().placement_poles == tuple(complex(p) for p in POLES)
    with pytest.raises(ValueError, match="unknown analysis setting"):
        AnalysisSettings.from_dict({"pole": -1})


# ---------------------------------------------------------------- output


def test_json_summary(analysis):
    doc = json.loads(analysis.to_json())
    for key in ("eigenvalues", "modes", "A", "B", "modal_A", "modal_B", "controllable_subsets",
                "designs"):
        assert key in doc, key
    assert np.allclose(np.array(doc["eigenvalues"]) @ [1, 1j], analysis.eigenvalues)
    assert doc["A"] == analysis.model.A.tolist()
    m = doc["modes"][0]
    assert m["kind"] == "oscillatory" and m["time_to_half"] is None
    assert m["time_to_double"] == pytest.approx(9.32, abs=0.01)
    assert set(m["eigenvector"]) == {"u", "w", "q", "theta"}
    assert m["eigenvector"]["theta"] == {"magnitude": 1.0, "phase_deg": 0.0}
    d = doc["designs"]["Phi+phi_bar"]
    assert d["gains"]["k3"] == pytest.approx(1.293, abs=5e-4) and d["stable"] is True
    assert len(d["closed_loop_eigenvalues"]) == 4
    assert ["Phi", "phi_bar"] in doc["controllable_subsets"]
    assert ["Phi"] not in doc["controllable_subsets"]


def _assert_same(a, b):
    assert a.summary() == b.summary()
    for name in a.responses:
        ra, rb = a.responses[name], b.responses[name]
        assert np.array_equal(ra.x, rb.x) and np.array_equal(ra.t, rb.t)
        assert (ra.c is None and rb.c is None) or np.array_equal(ra.c, rb.c)
    assert np.array_equal(a.eigenvectors, b.eigenvectors)


@pytest.mark.parametrize("which", ["hoverfly", "other"])
def test_h5_round_trip(tmp_path, analysis, other, which):
    a = analysis if which == "hoverfly" else analyze(other)
    with h5py.File(tmp_path / "a.h5", "w") as f:
        write_linear(f, a)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        g = f["linear"]
        assert np.array_equal(g["A"][()], a.model.A)
        assert ("B" in g) == (which == "hoverfly")
        assert np.array_equal(g["eigenvalues"][()], a.eigenvalues)
        back = read_linear(f)
    _assert_same(a, back)


def test_other_insect_stops_after_the_modes(other):
    a = analyze(other)
    assert a.model.B is None and a.controllability is None and a.designs == {}
    assert list(a.responses) == ["open_loop"]
    assert len(a.modes) == 4 and a.modal is not None
    assert _block_diagonal_error(a.modal.A_nn, a.modes) <= 1e-13
    assert not np.allclose(a.model.A, A_PUBLISHED, atol=1e-3)
    doc = json.loads(a.to_json())
    assert doc["B"] is None and doc["modal_B"] is None and doc["designs"] == {}
    assert doc["controllable_subsets"] is None
    assert any("no control derivatives" in n for n in a.notes)
