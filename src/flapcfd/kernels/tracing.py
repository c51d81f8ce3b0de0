"""The grid generator's kernel: orthogonal trajectories of the nested
i-line stadia of one span plane, traced from the wall nodes
(:func:`trace_orthogonal`, used by :func:`flapcfd.mesh.grid.build_grid`)."""

import math

import numpy as np

from ._jit import kernel


@kernel
def stadium_segment(phi: float, ell: float, shift: float, h: float, lam: float):
    """Centre c, half-length L of the i-line stadium at ``phi`` and their phi-derivatives.

    With u = (phi − h)/lam and g = exp(−u²): L = ell g shrinks the wall's
    segment to a point and c = shift (1 − g) moves its centre from the
    wall's mid-chord to the common far-field centre, both within a few
    ``lam`` of the wall.
    """
    u = (phi - h) / lam
    g = math.exp(-u * u)
    dg = -2.0 * u * g / lam
    return shift * (1.0 - g), ell * g, -shift * dg, ell * dg


@kernel
def _velocity(x: float, z: float, phi: float, ell: float, shift: float, h: float, lam: float):
    """dx/dphi of the orthogonal trajectory through (x, z) on level ``phi``."""
    c, seg, dc, dseg = stadium_segment(phi, ell, shift, h, lam)
    dx = max(abs(x - c) - seg, 0.0)
    dist = math.hypot(dx, z)
    nx = math.copysign(dx, x - c) / dist
    nz = z / dist
    speed = 1.0 + nx * dc + abs(nx) * dseg  # the level set's normal speed
    return speed * nx, speed * nz


@kernel
def trace_orthogonal(x0, z0, ell, shift, h, lam, levels, substeps):
    """Trace the orthogonal trajectories of the level-set stadia from the wall.

    Level ``levels[i]`` of plane k is the stadium of radius ``levels[i]``
    around the segment of :func:`stadium_segment` (``ell[k]``, ``shift[k]``, ``h``,
    ``lam``), in coordinates centred at the plane's mid-chord;
    ``levels[0] = h`` is the wall.  The wall nodes ``x0``, ``z0`` (NJS, NK)
    move along the normals of the level sets (classical RK4 in phi,
    ``substeps`` per level) and are put back exactly onto each level.
    Returns x, z of shape (NI, NJS, NK).
    """
    ni = levels.shape[0]
    nj, nk = x0.shape
    xs = np.empty((ni, nj, nk))
    zs = np.empty((ni, nj, nk))
    for k in range(nk):
        e, sh, lm = ell[k], shift[k], lam[k]
        for j in range(nj):
            x, z = x0[j, k], z0[j, k]
            xs[0, j, k], zs[0, j, k] = x, z
            for i in range(ni - 1):
                dp = (levels[i + 1] - levels[i]) / substeps
                for s in range(substeps):
                    p = levels[i] + s * dp
                    ax, az = _velocity(x, z, p, e, sh, h, lm)
                    bx, bz = _velocity(x + 0.5 * dp * ax, z + 0.5 * dp * az, p + 0.5 * dp,
                                       e, sh, h, lm)
                    cx, cz = _velocity(x + 0.5 * dp * bx, z + 0.5 * dp * bz, p + 0.5 * dp,
                                       e, sh, h, lm)
                    qx, qz = _velocity(x + dp * cx, z + dp * cz, p + dp, e, sh, h, lm)
                    x += dp / 6.0 * (ax + 2.0 * bx + 2.0 * cx + qx)
                    z += dp / 6.0 * (az + 2.0 * bz + 2.0 * cz + qz)
                radius = levels[i + 1]
                c, seg, _, _ = stadium_segment(radius, e, sh, h, lm)
                foot = min(max(x, c - seg), c + seg)
                dist = math.hypot(x - foot, z)
                x = foot + radius * (x - foot) / dist
                z = radius * z / dist
                xs[i + 1, j, k], zs[i + 1, j, k] = x, z
    return xs, zs
