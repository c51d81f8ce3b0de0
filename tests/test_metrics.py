"""Metrics: exactness for bilinear faces, closure to round-off, GCL."""

import numpy as np
import pytest

from flapcfd.mesh.metrics import closure_errors, compute_metrics


def box(n=(5, 6, 7)):
    i, j, k = np.meshgrid(*[np.linspace(0, 1, m) for m in n], indexing="ij")
    return np.stack([i, j, k], axis=-1)


def distorted(n=(6, 7, 8), amp=0.08, seed=1):
    rng = np.random.default_rng(seed)
    x = box(n) * np.array([2.0, 1.0, 1.5])
    x[1:-1, 1:-1, 1:-1] += amp * rng.standard_normal(x[1:-1, 1:-1, 1:-1].shape)
    return x + np.array([3.0, -2.0, 5.0])  # away from the origin: tests M


def test_affine_box_volumes_and_centroids():
    A = np.array([[1.0, 0.3, 0.1], [0.2, 1.5, -0.2], [0.0, 0.4, 0.7]])
    x0 = box()
    x = x0 @ A.T + np.array([1.0, 2.0, 3.0])
    m = compute_metrics(x)
    h = np.array([1 / 4, 1 / 5, 1 / 6])
    assert np.allclose(m.vol, np.prod(h) * np.linalg.det(A), rtol=1e-13)
    centre = 0.125 * sum(x[a : a + x.shape[0] - 1, b : b + x.shape[1] - 1, c : c + x.shape[2] - 1]
                         for a in (0, 1) for b in (0, 1) for c in (0, 1))
    assert np.allclose(m.xc, centre, atol=1e-13)
    assert np.isclose(m.vol.sum(), np.linalg.det(A), rtol=1e-13)
    assert m.right_handed


def test_closure_to_round_off_on_a_distorted_grid():
    m = compute_metrics(distorted())
    rs, rm = closure_errors(m)
    assert rs < 1e-14 and rm < 1e-14
    assert (m.vol > 0).all()


def test_left_handed_grid_gives_positive_volumes_and_consistent_faces():
    x = distorted()
    m = compute_metrics(x)
    ml = compute_metrics(x[:, ::-1].copy())  # reverse j: left-handed index triple
    assert not ml.right_handed and (ml.vol > 0).all()
    assert np.allclose(ml.vol, m.vol[:, ::-1], rtol=1e-13)
    assert np.allclose(ml.Si, m.Si[:, ::-1], atol=1e-15)  # +i faces unchanged
    assert np.allclose(ml.Sj, -m.Sj[:, ::-1], atol=1e-15)  # +j now the old -j


def test_rigid_motion_grid_flux_closes_gcl():
    m = compute_metrics(distorted())
    V, Om = np.array([0.3, -1.2, 0.7]), np.array([2.0, 0.5, -1.3])
    fi, fj, fk = (S @ V + Mo @ Om for S, Mo in ((m.Si, m.Mi), (m.Sj, m.Mj), (m.Sk, m.Mk)))
    net = (fi[1:] - fi[:-1]) + (fj[:, 1:] - fj[:, :-1]) + (fk[:, :, 1:] - fk[:, :, :-1])
    assert np.abs(net).max() < 1e-13 * np.abs(fi).max()


def test_face_moment_is_exact_for_a_curved_patch():
    # one cell with a twisted (non-planar) face: compare with a fine quadrature
    x = box((2, 2, 2)).copy()
    x[1, 1, 1] += [0.3, -0.2, 0.4]
    m = compute_metrics(x)
    a, b, c, d = x[1, 0, 0], x[1, 1, 0], x[1, 1, 1], x[1, 0, 1]
    s, t = np.meshgrid((np.arange(400) + 0.5) / 400, (np.arange(400) + 0.5) / 400)
    s, t = s[..., None], t[..., None]
    xx = (1 - s) * (1 - t) * a + s * (1 - t) * b + s * t * c + (1 - s) * t * d
    dS = np.cross((1 - t) * (b - a) + t * (c - d), (1 - s) * (d - a) + s * (c - b)) / 400**2
    assert np.allclose(m.Mi[1, 0, 0], np.cross(xx, dS).sum(axis=(0, 1)), atol=1e-5)
    assert np.allclose(m.Si[1, 0, 0], dS.sum(axis=(0, 1)), atol=1e-12)


def test_annulus_volume_converges_second_order():
    errs = []
    for n in (9, 17, 33):
        r, th, z = np.meshgrid(np.linspace(1, 2, 5), np.linspace(0, np.pi / 2, n),
                               np.linspace(0, 1, 3), indexing="ij")
        x = np.stack([r * np.cos(th), r * np.sin(th), z], axis=-1)
        errs.append(abs(compute_metrics(x).vol.sum() - 0.75 * np.pi))  # quarter annulus, unit height
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert (order > 1.9).all()


def test_bad_shape():
    with pytest.raises(ValueError, match="shape"):
        compute_metrics(np.zeros((3, 3, 3)))
