"""Interpolation of a cell-centred flow from one O-H grid to another
(:mod:`flapcfd.solver.transfer`; docs/solver.md, "Starting from another
level's flow").

The source values sit at the cell centroids ``xs`` (I, J, K, 3) of a grid
whose j direction is periodic (the O around the section).  The centroids
span *dual cells*: dual cell (i, j, k), 0 <= i < I - 1, 0 <= j < J,
0 <= k < K - 1, is the hexahedron of the eight centroids (i + a,
(j + b) mod J, k + c), a, b, c in {0, 1}.  A target point is located in a
dual cell by a stencil walk (Newton on the cell's trilinear map, then a step
to the neighbour the local coordinates point to) and its value is the
trilinear interpolation there: exact for fields linear in space, second
order for smooth ones.  Points outside the centroids' hull in i (between
the wall and the first centroids, beyond the outer ones) or in k (beyond
the span-end centroids) take the clamped local coordinate: the value on the
hull's face, first order over half a cell.
"""

from __future__ import annotations

from numba import prange

from ._jit import kernel

#: Point statuses of :func:`locate`.
INSIDE, CLAMPED, NOT_FOUND = 0, 1, 2

#: Half-width (cells per direction) of the search round the start where the
#: stencil walk cycles.
SEARCH = 3


@kernel(inline="always")
def _corner(xs, i, j, k, a, b, c, J):
    return xs[i + a, (j + b) % J, k + c]


@kernel
def _solve3(a00, a01, a02, a10, a11, a12, a20, a21, a22, f0, f1, f2):
    """(ok, d) with A d = f by Cramer's rule."""
    c00 = a11 * a22 - a12 * a21
    c01 = a10 * a22 - a12 * a20
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 - a01 * c01 + a02 * c02
    if not abs(det) > 1e-300:
        return False, 0.0, 0.0, 0.0
    d0 = (f0 * c00 - a01 * (f1 * a22 - a12 * f2) + a02 * (f1 * a21 - a11 * f2)) / det
    d1 = (a00 * (f1 * a22 - a12 * f2) - f0 * c01 + a02 * (a10 * f2 - f1 * a20)) / det
    d2 = (a00 * (a11 * f2 - f1 * a21) - a01 * (a10 * f2 - f1 * a20) + f0 * c02) / det
    return True, d0, d1, d2


@kernel
def _newton(xs, i, j, k, J, x, y, z, fs, fr):
    """Local coordinates (ok, s, t, r) of (x, y, z) in dual cell (i, j, k)
    by Newton on the trilinear map from the cell's centre; ok is False
    where the map is singular.  ``fs`` (``fr``) in [0, 1] holds s (r) at
    that value, on a face of the cell, and the other coordinates are the
    point's projection onto the face (Gauss–Newton); negative: free."""
    s = fs if fs >= 0.0 else 0.5
    t = 0.5
    r = fr if fr >= 0.0 else 0.5
    for _ in range(30):
        fx = -x
        fy = -y
        fz = -z
        a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
        for a in range(2):
            ws = s if a else 1.0 - s
            ds = 1.0 if a else -1.0
            for b in range(2):
                wt = t if b else 1.0 - t
                dt = 1.0 if b else -1.0
                for c in range(2):
                    wr = r if c else 1.0 - r
                    dr = 1.0 if c else -1.0
                    p = _corner(xs, i, j, k, a, b, c, J)
                    w = ws * wt * wr
                    fx += w * p[0]
                    fy += w * p[1]
                    fz += w * p[2]
                    gs = ds * wt * wr
                    gt = ws * dt * wr
                    gr = ws * wt * dr
                    a00 += gs * p[0]
                    a01 += gt * p[0]
                    a02 += gr * p[0]
                    a10 += gs * p[1]
                    a11 += gt * p[1]
                    a12 += gr * p[1]
                    a20 += gs * p[2]
                    a21 += gt * p[2]
                    a22 += gr * p[2]
        if fs < 0.0 and fr < 0.0:  # Newton: the Jacobian's columns are (a.0, a.1, a.2)
            ok, d0, d1, d2 = _solve3(a00, a01, a02, a10, a11, a12, a20, a21, a22, fx, fy, fz)
        else:  # Gauss–Newton on the free columns, the fixed ones held
            n00 = a00 * a00 + a10 * a10 + a20 * a20
            n01 = a00 * a01 + a10 * a11 + a20 * a21
            n02 = a00 * a02 + a10 * a12 + a20 * a22
            n11 = a01 * a01 + a11 * a11 + a21 * a21
            n12 = a01 * a02 + a11 * a12 + a21 * a22
            n22 = a02 * a02 + a12 * a12 + a22 * a22
            g0 = a00 * fx + a10 * fy + a20 * fz
            g1 = a01 * fx + a11 * fy + a21 * fz
            g2 = a02 * fx + a12 * fy + a22 * fz
            if fs >= 0.0:  # the row and column of s: the identity, no step
                n00, n01, n02, g0 = 1.0, 0.0, 0.0, 0.0
            if fr >= 0.0:
                n22, n02, n12, g2 = 1.0, 0.0, 0.0, 0.0
            ok, d0, d1, d2 = _solve3(n00, n01, n02, n01, n11, n12, n02, n12, n22, g0, g1, g2)
        if not ok:
            return False, s, t, r
        # keep the iterate near the cell: far outside, only the direction counts
        s = min(max(s - d0, -2.0), 3.0)
        t = min(max(t - d1, -2.0), 3.0)
        r = min(max(r - d2, -2.0), 3.0)
        if abs(d0) + abs(d1) + abs(d2) < 1e-13:
            break
    return True, s, t, r


@kernel(inline="always")
def _excess(s, t, r):
    """How far local coordinates lie outside the unit cube (0 inside)."""
    return (max(-s, 0.0, s - 1.0) + max(-t, 0.0, t - 1.0) + max(-r, 0.0, r - 1.0))


@kernel(inline="always")
def _local(xs, i, j, k, I, J, K, x, y, z, tol):
    """(ok, on_hull, s, t, r): the local coordinates of (x, y, z) in dual
    cell (i, j, k) (:func:`_newton`), or, where the point lies beyond the
    hull in i or k, its projection onto that face of the cell."""
    ok, s, t, r = _newton(xs, i, j, k, J, x, y, z, -1.0, -1.0)
    if not ok:
        return False, False, s, t, r
    fs = 0.0 if (s < -tol and i == 0) else (1.0 if (s > 1.0 + tol and i == I - 2) else -1.0)
    fr = 0.0 if (r < -tol and k == 0) else (1.0 if (r > 1.0 + tol and k == K - 2) else -1.0)
    if fs < 0.0 and fr < 0.0:
        return True, False, s, t, r
    ok, s, t, r = _newton(xs, i, j, k, J, x, y, z, fs, fr)
    return ok, True, s, t, r


@kernel(parallel=True)
def locate(xs, xt, start, cell, frac, status, max_walk):
    """Dual cell ``cell`` (n, 3) and local coordinates ``frac`` (n, 3) in
    [0, 1] of the target points ``xt`` (n, 3) among the centroids ``xs``,
    walking from the dual cells ``start`` (n, 3); ``status`` (n,) is
    INSIDE, CLAMPED (outside the hull in i or k: the coordinate clamped to
    the face) or NOT_FOUND (the walk found no cell holding the point within
    ``max_walk`` steps, as at a fold of the centroids round a sharp edge:
    the visited cell it lay nearest to, its coordinates clamped)."""
    I, J, K = xs.shape[0], xs.shape[1], xs.shape[2]
    tol = 1e-9
    for n in prange(xt.shape[0]):
        i = min(max(start[n, 0], 0), I - 2)
        j = start[n, 1] % J
        k = min(max(start[n, 2], 0), K - 2)
        best = 1e300
        bi, bj, bk = i, j, k
        bs = bt = br = 0.5
        pi, pj, pk = -1, -1, -1
        found = False
        clamped = False
        x, y, z = xt[n, 0], xt[n, 1], xt[n, 2]
        for _ in range(max_walk):
            ok, clamped, s, t, r = _local(xs, i, j, k, I, J, K, x, y, z, tol)
            if not ok:
                break
            # one step, along the direction the point lies farthest out
            # (diagonal steps can cycle between two cells)
            es, et, er = max(-s, s - 1.0), max(-t, t - 1.0), max(-r, r - 1.0)
            di = dj = dk = 0
            if max(es, et, er) > tol:
                if es >= et and es >= er:
                    di = -1 if s < 0.0 else 1
                elif et >= er:
                    dj = -1 if t < 0.0 else 1
                else:
                    dk = -1 if r < 0.0 else 1
            e = _excess(s, t, r)
            if e < best:
                best = e
                bi, bj, bk = i, j, k
                bs, bt, br = s, t, r
            if di == 0 and dj == 0 and dk == 0:
                found = True
                break
            ni, nj, nk = i + di, (j + dj) % J, k + dk
            if clamped and ni == pi and nj == pj and nk == pk:
                # projected onto the hull at a convex corner: outside both
                # faces' edges; the nearer face (the best cell) holds it
                found = True
                break
            pi, pj, pk = i, j, k
            i, j, k = ni, nj, nk
        if not found:
            # the walk cycled (Newton's coordinates far outside a cell are
            # only a guess of the direction): search the cells round the
            # start, keeping the one the point lies in or nearest to
            i0 = min(max(start[n, 0], 0), I - 2)
            k0 = min(max(start[n, 2], 0), K - 2)
            for i in range(max(i0 - SEARCH, 0), min(i0 + SEARCH, I - 2) + 1):
                for jj in range(start[n, 1] - SEARCH, start[n, 1] + SEARCH + 1):
                    j = jj % J
                    for k in range(max(k0 - SEARCH, 0), min(k0 + SEARCH, K - 2) + 1):
                        ok, hull, s, t, r = _local(xs, i, j, k, I, J, K, x, y, z, tol)
                        if not ok:
                            continue
                        e = _excess(s, t, r)
                        if e < best:
                            best = e
                            bi, bj, bk = i, j, k
                            bs, bt, br = s, t, r
                            clamped = hull
            found = best <= tol
        cell[n, 0] = bi
        cell[n, 1] = bj
        cell[n, 2] = bk
        frac[n, 0] = min(max(bs, 0.0), 1.0)
        frac[n, 1] = min(max(bt, 0.0), 1.0)
        frac[n, 2] = min(max(br, 0.0), 1.0)
        status[n] = (CLAMPED if clamped else INSIDE) if found else NOT_FOUND


@kernel(parallel=True)
def interpolate(values, cell, frac, out):
    """out (n, m) = the trilinear interpolation of ``values`` (I, J, K, m),
    j periodic, in the dual cells ``cell`` at ``frac`` (from :func:`locate`)."""
    J = values.shape[1]
    m = values.shape[3]
    for n in prange(cell.shape[0]):
        i, j, k = cell[n, 0], cell[n, 1], cell[n, 2]
        s, t, r = frac[n, 0], frac[n, 1], frac[n, 2]
        for q in range(m):
            out[n, q] = 0.0
        for a in range(2):
            ws = s if a else 1.0 - s
            for b in range(2):
                wt = t if b else 1.0 - t
                jj = (j + b) % J
                for c in range(2):
                    w = ws * wt * (r if c else 1.0 - r)
                    for q in range(m):
                        out[n, q] += w * values[i + a, jj, k + c, q]
