"""Green–Gauss cell gradients of the velocity and the discrete ∇·u.

grad[I, J, K, 3m + d] = ∂u_m/∂x_d of the padded cell (I, J, K), from the
face values ½(u_c + u_nb): exact for linear fields on any grid whose cell
centroids are face-symmetric, second order on smooth grids.
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel
from .flux import PAD


@kernel(inline="always")
def _add_face(grad, q, I, J, K, In, Jn, Kn, sgn, sx, sy, sz):
    for m in range(3):
        uf = 0.5 * sgn * (q[I, J, K, m + 1] + q[In, Jn, Kn, m + 1])
        grad[I, J, K, 3 * m] += uf * sx
        grad[I, J, K, 3 * m + 1] += uf * sy
        grad[I, J, K, 3 * m + 2] += uf * sz


@kernel(parallel=True)
def cell_gradients(q, Si, Sj, Sk, vol, grad, rows):
    """Fill ``grad`` on the interior cells of the i rows < ``rows`` (the
    others keep their values)."""
    nj, nk = vol.shape[1], vol.shape[2]
    for i in prange(rows):
        I = i + PAD
        for j in range(nj):
            J = j + PAD
            for k in range(nk):
                K = k + PAD
                for c in range(9):
                    grad[I, J, K, c] = 0.0
                _add_face(grad, q, I, J, K, I - 1, J, K, -1.0,
                          Si[i, j, k, 0], Si[i, j, k, 1], Si[i, j, k, 2])
                _add_face(grad, q, I, J, K, I + 1, J, K, 1.0,
                          Si[i + 1, j, k, 0], Si[i + 1, j, k, 1], Si[i + 1, j, k, 2])
                _add_face(grad, q, I, J, K, I, J - 1, K, -1.0,
                          Sj[i, j, k, 0], Sj[i, j, k, 1], Sj[i, j, k, 2])
                _add_face(grad, q, I, J, K, I, J + 1, K, 1.0,
                          Sj[i, j + 1, k, 0], Sj[i, j + 1, k, 1], Sj[i, j + 1, k, 2])
                _add_face(grad, q, I, J, K, I, J, K - 1, -1.0,
                          Sk[i, j, k, 0], Sk[i, j, k, 1], Sk[i, j, k, 2])
                _add_face(grad, q, I, J, K, I, J, K + 1, 1.0,
                          Sk[i, j, k + 1, 0], Sk[i, j, k + 1, 1], Sk[i, j, k + 1, 2])
                rv = 1.0 / vol[i, j, k]
                for c in range(9):
                    grad[I, J, K, c] *= rv
