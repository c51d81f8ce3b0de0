"""A memory roofline of the solver's kernels: the machine's bandwidth
(STREAM-like, numba), then per kernel the time per call on a real flow
state, its compulsory bytes and estimated flops per call, the bandwidth and
flop rate achieved, and a roofline figure.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/roofline.py \\
        --case cases/hoverfly-converged.toml --level paper \\
        --start results/studies/hover/hover-paper-spc384-fas-near.h5 --steps 2 \\
        --threads 2 [--figure docs/figures/roofline.png] [--set KEY=VALUE ...]

Machine: triad a = b + s·c, copy a = b and a read-only sum over float64
arrays of 2^25 elements each (``--stream-n``; 768 MiB for the triad's three,
well beyond any cache), ``@njit(parallel=True, cache=True)`` with
``prange``, best of ``--stream-repeat`` (≥ 10) repeats after a warm-up, at 1
and 2 numba threads; also the triad on arrays of 2^22 elements (3 × 32 MiB,
``--l3-n``), which fit this machine's last-level cache.  GB/s (10⁹ B/s) in
the STREAM convention: triad 24 B, copy 16 B, sum 8 B per element, the
write-allocate read of the stored array NOT counted (numba's stores are
ordinary ones, so the hardware moves 32 B and 24 B).  The sum is compiled
with ``fastmath`` (reassociation, so that it vectorises; without it one
serial add chain would measure the add latency, not the memory).

Kernels: the solver's kernels (flux.py ``add_jk_fluxes``, ``add_i_fluxes``;
sources.py ``add_sources``; gradients.py ``cell_gradients``; boundary.py
``fill_ghosts``, ``fill_ghost_gradients``, ``wall_pressure``; lusgs.py the
sweep ``lusgs_sweeps_kblocks`` (or ``lusgs_sweeps``) and ``apply_update``;
lines.py ``jline_sheet_relax``) are wrapped with timers, as in
``profile_cycle.py``, over ``--steps`` physical steps (after one warm-up
step) of the level, from a run file's checkpoint (``--start``) or the
impulsive start.  Every call is timed and its bytes and flops are taken
from its actual arguments (so the FAS coarse levels count with their own
sizes) by the tables :data:`ACCESS` (which part of which argument a kernel
reads and writes, read off its source) and :data:`FLOPS` (operations
counted per face or cell in its source).

Bytes, *compulsory*: every array (the part of it touched) a kernel reads
counted once, every array it writes counted once, an array read and
written twice; the unit is a cell's whole record (all components, e.g.
32 B of q, 72 B of grad) even where fewer components are used, since they
share the cache lines; values a kernel reads back after writing them
itself in the same call are not reads (their re-reading by a second pass
over the grid is shown separately, "streamed"); write-allocate not counted
(the write-only bytes, which it would add once more, are printed).  Flops:
+, −, ×, ÷ and sqrt 1 each (an FMA 2: the same as its parts), comparisons,
abs, max/min, sign flips and copies 0, counted as the source writes them
(no credit for the compiler's common subexpressions; both branches of a
data-dependent choice counted as the one taken where the table knows it).

Printed: the machine numbers (bandwidths at 1 and 2 threads, the peak
flop rate from ``lscpu``: cores × GHz × doubles per SIMD register × 2 for
FMA, the flags it was read from), the load average before and after and
the thread count; a Markdown table per kernel and level group (fine, FAS
coarse levels together): calls per cycle, ms per call, MB per call, GB/s,
% of the 2-thread triad bandwidth, flop per call, flop/byte, GFLOP/s; the
bytes' accounting per kernel (read, written, write-only, streamed); and per
level the bytes per cycle and per fine cell per cycle (a FAS cycle is one
sub-iteration here).  ``--figure`` draws the roofline (log-log: the triad
lines at 1 and 2 threads, the L3-resident triad, the peak) with one point
per kernel; ``--table`` prints the accounting tables and stops.  A timing,
never an assertion.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import inspect
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

import flapcfd.kernels as kn  # noqa: E402
from flapcfd.kernels.codes import CUT, DIRICHLET, FARFIELD, PERIODIC, WALL  # noqa: E402
from flapcfd.solver import flow  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from profile_cycle import solver_arguments, solver_from  # noqa: E402

P = kn.PAD
KERNELS = ("add_jk_fluxes", "add_i_fluxes", "add_sources", "cell_gradients", "fill_ghosts",
           "fill_ghost_gradients", "wall_pressure", "lusgs_sweeps_kblocks", "lusgs_sweeps",
           "apply_update", "jline_sheet_relax")


# --------------------------------------------------------------------------- STREAM
@njit(parallel=True, cache=True)
def _fill(a, v):
    for i in prange(a.size):
        a[i] = v


@njit(parallel=True, cache=True)
def _triad(a, b, c, s):
    for i in prange(a.size):
        a[i] = b[i] + s * c[i]


@njit(parallel=True, cache=True)
def _copy(a, b):
    for i in prange(a.size):
        a[i] = b[i]


@njit(parallel=True, cache=True, fastmath=True)
def _sum(a):
    t = 0.0
    for i in prange(a.size):
        t += a[i]
    return t


def stream(n: int, repeat: int, threads: int, which: tuple[str, ...] = ("triad", "copy", "sum")
           ) -> dict[str, float]:
    """GB/s (STREAM convention) of ``which`` on arrays of ``n`` doubles at
    ``threads`` numba threads: best of ``repeat`` after a warm-up."""
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        a, b, c = np.empty(n), np.empty(n), np.empty(n)
        for x, v in ((a, 0.0), (b, 1.0), (c, 2.0)):
            _fill(x, v)  # first touch by the threads that use it
        runs = {"triad": (lambda: _triad(a, b, c, 3.0), 24),
                "copy": (lambda: _copy(a, b), 16),
                "sum": (lambda: _sum(b), 8)}
        out = {}
        for name in which:
            f, per = runs[name]
            f()
            best = math.inf
            for _ in range(repeat):
                t0 = time.perf_counter()
                f()
                best = min(best, time.perf_counter() - t0)
            out[name] = per * n / best / 1e9
        return out
    finally:
        numba.set_num_threads(before)


def cpu_peak() -> dict[str, Any]:
    """Peak double-precision flop rate from ``lscpu``: cores × GHz × doubles
    per SIMD register × 2 (FMA), and what it was read from."""
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        text = ""
    field = dict(re.findall(r"^([^:\n]+):\s*(.*)$", text, re.M))
    flags = set(field.get("Flags", "").split())
    cores = int(field.get("Core(s) per socket", "1")) * int(field.get("Socket(s)", "1"))
    mhz, src = float(field.get("CPU max MHz", "0") or 0), "lscpu CPU max MHz"
    if not mhz:
        with open("/proc/cpuinfo") as fh:
            m = re.search(r"^cpu MHz\s*:\s*([\d.]+)", fh.read(), re.M)
        mhz, src = (float(m.group(1)), "/proc/cpuinfo cpu MHz (lscpu gives none)") if m \
            else (2000.0, "unknown, 2 GHz assumed")
    width, wflag = next(((w, f) for f, w in (("avx512f", 8), ("avx2", 4), ("avx", 4),
                                            ("sse2", 2)) if f in flags), (1, "none"))
    fma = 2 if "fma" in flags else 1
    seen = [f for f in ("avx512f", "avx512vl", "avx2", "avx", "fma", "sse2") if f in flags]
    return {"cores": cores, "ghz": mhz / 1e3, "ghz_from": src, "width": width,
            "width_flag": wflag, "fma": fma, "flags": seen, "model": field.get("Model name", "?"),
            "gflops": cores * mhz / 1e3 * width * fma}


# --------------------------------------------------------------------------- regions
# A region gives the bytes of the part of one argument ``a`` that a kernel
# touches, from the call's arguments ``c`` (by name, with ni, nj, nk, the
# interior cells of the call's level).  Padded cell arrays are
# (ni+4, nj+4, nk+4, m); a record is one cell's m components.

def _rec(a: np.ndarray) -> int:
    """Bytes of one cell's record (one face's, for face arrays)."""
    return a.itemsize * (a.shape[-1] if a.ndim >= 4 else 1)


def _ncell(c: dict[str, Any]) -> int:
    return c["ni"] * c["nj"] * c["nk"]


def _side_faces(c: dict[str, Any], kinds: tuple[int, ...]) -> int:
    return int(np.isin(c["codes"], kinds).sum())


def _per_face(a: np.ndarray, c: dict[str, Any]) -> int:
    return a.nbytes // c["codes"].size


def _pidx(axis: int, pos: Any, A: Any, B: Any) -> tuple[Any, Any, Any]:
    return ((pos, A, B), (A, pos, B), (A, B, pos))[axis]


def _layers(n: int, hi: int) -> tuple[int, int, int, int]:
    """Padded positions (ghost 1, ghost 2, cell 1, cell 2) along the axis."""
    return (n + P, n + P + 1, n + P - 1, n + P - 2) if hi else (P - 1, P - 2, P, P + 1)


def _count(shape: tuple[int, ...], idx: list[tuple[Any, Any, Any]]) -> int:
    """Distinct (i, j, k) among the index arrays ``idx``."""
    mask = np.zeros(shape[:3], dtype=bool)
    for i, j, k in idx:
        mask[i, j, k] = True
    return int(mask.sum())


def _wall_cells(c: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Padded wall cells (C1) of a wall_pressure side, and the axis' layers."""
    q, axis = c["q"], c["axis"]
    g1, g2, c1, c2 = _layers(q.shape[axis] - 2 * P, c["hi"])
    a, b = np.nonzero(c["codes"] == WALL)
    C = _pidx(axis, np.full(a.size, c1), a + P, b + P)
    return C[0], C[1], C[2], g1, g2


_UNIT = ((0, 0, 0), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def _wall_stencil(c: dict[str, Any], extra: bool,
                  viscous: bool | None = None) -> list[tuple[Any, Any, Any]]:
    """The records wall_pressure reads: the wall cell and its 6 face
    neighbours (``viscous``, default the call's: cell_laplacian) or the
    cells C1, C2 (not viscous); with ``extra`` (xcg) also the ghosts G1, G2."""
    i, j, k, g1, g2 = _wall_cells(c)
    axis = c["axis"]
    sgn = 1 if g1 < g2 else -1  # from the ghost side into the domain: -sgn
    viscous = c["viscous"] if viscous is None else viscous
    unit = _UNIT if viscous else ((0, 0, 0), tuple(-sgn if d == axis else 0
                                                   for d in range(3)))
    out = [(i + u[0], j + u[1], k + u[2]) for u in unit]
    if extra:
        for g in (g1, g2):
            G = [i, j, k]
            G[axis] = np.full(i.size, g)
            out.append(tuple(G))
    return out


def _wall_ghosts(c: dict[str, Any]) -> int:
    i, j, k, g1, g2 = _wall_cells(c)
    return 2 * i.size * _rec(c["q"])


def _wall_faces(c: dict[str, Any], name: str) -> int:
    """Face records of Gi, Gj or Gk that the wall cells' Laplacians read."""
    i, j, k, _, _ = _wall_cells(c)
    i, j, k = i - P, j - P, k - P
    ax = "ijk".index(name[-1])
    a = c[name]
    sl = [(i, j, k), tuple(x + (d == ax) for d, x in enumerate((i, j, k)))]
    return _count(a.shape, sl) * _rec(a)


def _sheet(c: dict[str, Any], what: str) -> int:
    """Records / faces that jline_sheet_relax touches on the cut rows i = 0
    of the sections sheet_k (see its source): ``what`` names the array."""
    ks = c["sheet_k"]
    q = c["q"]
    nj, nk, ni = c["nj"], c["nk"], c["ni"]
    j = np.arange(nj)
    idx: list[tuple[Any, Any, Any]] = []
    cutk = [(k, c["cut_implicit"] and bool((c["cut0"][:, k] == CUT).any())) for k in ks]
    for k, cut in cutk:
        K = np.full(nj, k + P)
        if what == "q":
            idx.append((np.full(nj + 2, P), np.arange(P - 1, nj + P + 1), np.full(nj + 2, k + P)))
            if ni > 1:
                idx.append((np.full(nj, P + 1), j + P, K))
            if cut:
                idx.append((np.full(nj, P - 1), j + P, K))
        if what in ("q", "dq"):
            for dk in (-1, 1):
                if 0 <= k + dk < nk:
                    idx.append((np.full(nj, P), j + P, K + dk))
        if what == "dq":
            if ni > 1:
                idx.append((np.full(nj, P + 1), j + P, K))
            idx.append((np.full(nj, P), j + P, K))  # mirrors and the break: old values
        if what == "Sk":  # face k (if k > 0) and face k + 1 (if k < nk - 1)
            for f in [k] * int(k > 0) + [k + 1] * int(k < nk - 1):
                idx.append((np.zeros(nj, int), j, np.full(nj, f)))
        if what == "Si":
            if ni > 1:
                idx.append((np.ones(nj, int), j, np.full(nj, k)))
            if cut:
                idx.append((np.zeros(nj, int), j, np.full(nj, k)))
    if what in ("q", "dq"):
        return _count(q.shape, idx) * _rec(q)
    shape = {"Sk": (ni, nj, nk + 1), "Si": (ni + 1, nj, nk)}[what]
    return _count(shape, idx)


def _sheet_faces(c: dict[str, Any], a: np.ndarray, axis: str) -> int:
    """Bytes of the faces of ``a`` (Si, Wi, lam_i, ...) that the sheet rows read."""
    per = _rec(a) if a.ndim == 4 else a.itemsize
    if axis == "j":
        return len(c["sheet_k"]) * (c["nj"] + 1) * per
    return _sheet(c, "S" + axis) * per


REGIONS: dict[str, Callable[[np.ndarray, dict[str, Any]], int]] = {
    # whole arrays
    "all": lambda a, c: a.nbytes,
    # padded cell arrays
    "interior": lambda a, c: _ncell(c) * _rec(a),
    "interior + ghost layer 1 of all 6 faces": lambda a, c: (
        _ncell(c) + 2 * (c["nj"] * c["nk"] + c["ni"] * c["nk"] + c["ni"] * c["nj"])) * _rec(a),
    "interior + ghost layer 1 of the i, j faces": lambda a, c: (
        _ncell(c) + 2 * (c["nj"] * c["nk"] + c["ni"] * c["nk"])) * _rec(a),
    "ghost layer 1 of all 6 faces": lambda a, c: (
        2 * (c["nj"] * c["nk"] + c["ni"] * c["nk"] + c["ni"] * c["nj"])) * _rec(a),
    "ghost layer 1 of the i, j faces": lambda a, c: (
        2 * (c["nj"] * c["nk"] + c["ni"] * c["nk"])) * _rec(a),
    "interior, i ±2 ghosts": lambda a, c: (c["ni"] + 4) * c["nj"] * c["nk"] * _rec(a),
    "interior, i ±1 ghost": lambda a, c: (c["ni"] + 2) * c["nj"] * c["nk"] * _rec(a),
    "interior, j and k ±2 ghosts": lambda a, c: c["ni"] * (
        (c["nj"] + 4) * c["nk"] + 4 * c["nj"]) * _rec(a),
    "interior, j and k ±1 ghost": lambda a, c: c["ni"] * (
        (c["nj"] + 2) * c["nk"] + 2 * c["nj"]) * _rec(a),
    # one boundary side (fill_ghosts, fill_ghost_gradients)
    "side: ghost layers 1, 2": lambda a, c: 2 * c["codes"].size * _rec(a),
    "side: ghost layer 1": lambda a, c: c["codes"].size * _rec(a),
    "side: sources of the ghosts (2 cells PERIODIC, CUT, WALL; 1 FARFIELD)": lambda a, c: (
        2 * _side_faces(c, (PERIODIC, CUT, WALL)) + _side_faces(c, (FARFIELD,))) * _rec(a),
    "side: sources of ghost layer 1 (1 cell PERIODIC, CUT; 2 others)": lambda a, c: (
        _side_faces(c, (PERIODIC, CUT))
        + (2 if a.shape[c["axis"]] - 2 * P > 1 else 1) * _side_faces(
            c, (WALL, FARFIELD, DIRICHLET))) * _rec(a),
    "side: WALL and FARFIELD faces": lambda a, c: _side_faces(c, (WALL, FARFIELD))
    * _per_face(a, c),
    "side: FARFIELD faces": lambda a, c: _side_faces(c, (FARFIELD,)) * _per_face(a, c),
    "side: DIRICHLET faces": lambda a, c: _side_faces(c, (DIRICHLET,)) * _per_face(a, c),
    "side: WALL faces": lambda a, c: _side_faces(c, (WALL,)) * _per_face(a, c),
    # wall_pressure
    "wall cells and their 6 neighbours (C1, C2 if not viscous)": lambda a, c: _count(
        a.shape, _wall_stencil(c, False)) * _rec(a),
    "wall cells C1, C2 and ghosts G1, G2": lambda a, c: _count(
        a.shape, _wall_stencil(c, True, viscous=False)) * _rec(a),
    "wall ghosts G1, G2": lambda a, c: _wall_ghosts(c),
    "wall cells' faces": lambda a, c: _wall_faces(
        c, next(n for n in ("Gi", "Gj", "Gk") if c[n] is a)),
    "wall cells": lambda a, c: _side_faces(c, (WALL,)) * a.itemsize,
    # jline_sheet_relax: the cut rows i = 0 of the sections sheet_k
    "sheet: rows i = -1, 0 (j = -1..nj), 1 and k ± 1": lambda a, c: _sheet(c, "q"),
    "sheet: rows i = 0, 1 and k ± 1": lambda a, c: _sheet(c, "dq"),
    "sheet: row i = 0": lambda a, c: len(c["sheet_k"]) * c["nj"] * _rec(a),
    "sheet: padded row i = 0": lambda a, c: len(c["sheet_k"]) * c["nj"] * _rec(a),
    "sheet: column k (nj codes)": lambda a, c: len(c["sheet_k"]) * c["nj"] * a.itemsize,
    "sheet: i faces 0, 1": lambda a, c: _sheet_faces(c, a, "i"),
    "sheet: j faces 0..nj": lambda a, c: _sheet_faces(c, a, "j"),
    "sheet: k faces k, k + 1": lambda a, c: _sheet_faces(c, a, "k"),
}


@dataclasses.dataclass(frozen=True)
class Access:
    """``arg``'s ``region`` is read ("r"), written ("w", none of its old
    values read) or both ("rw"), if the call's ``cond`` argument is true."""

    arg: str
    region: str
    mode: str
    cond: str = ""


def _A(arg: str, region: str, mode: str, cond: str = "") -> Access:
    return Access(arg, region, mode, cond)


_SWEEP = (  # lusgs_sweeps(_kblocks): forward sweep then backward sweep
    _A("res", "all", "r"), _A("diag", "all", "r"), _A("wslot", "all", "r"),
    _A("dblk", "all", "r"), _A("cut0", "all", "r"),
    *(_A(f"{x}{d}", "all", "r") for x in ("S", "W") for d in "ijk"),
    *(_A(f"lam_{d}", "all", "r") for d in "ijk"),
    _A("dq", "interior", "w"),
)
_SHEET_FACES = tuple(_A(f"{x}{d}", f"sheet: {d} faces {r}", "r")
                     for d, r in (("i", "0, 1"), ("j", "0..nj"), ("k", "k, k + 1"))
                     for x in ("S", "W", "lam_"))

#: The compulsory bytes: per kernel, each argument's part it touches (a
#: region of :data:`REGIONS`) and how (read off the kernels' source; every
#: small array and scalar argument not listed is a few bytes).
ACCESS: dict[str, tuple[Access, ...]] = {
    # flux.py: per i slab, the j faces then the k faces (face_flux: MUSCL
    # over cells L-1, L, R, R+1; face_visc: grad of L, R and the face's geometry)
    "add_jk_fluxes": (
        _A("q", "interior, j and k ±2 ghosts", "r"),
        _A("grad", "interior, j and k ±1 ghost", "r"),
        _A("Gj", "all", "r"), _A("Gk", "all", "r"),
        _A("Sj", "all", "r"), _A("Wj", "all", "r"), _A("Sk", "all", "r"), _A("Wk", "all", "r"),
        _A("cj0", "all", "r"), _A("cj1", "all", "r"), _A("ck0", "all", "r"),
        _A("ck1", "all", "r"),
        _A("res", "all", "w"),  # zeroed per slab, then accumulated in the cache
        _A("lam_j", "all", "w", "coeffs"), _A("lam_k", "all", "w", "coeffs"),
    ),
    "add_i_fluxes": (
        _A("q", "interior, i ±2 ghosts", "r"),
        _A("grad", "interior, i ±1 ghost", "r"),
        _A("Gi", "all", "r"),
        _A("Si", "all", "r"), _A("Wi", "all", "r"),
        _A("ci0", "all", "r"), _A("ci1", "all", "r"),
        _A("res", "all", "rw"),  # the j, k fluxes in, the total out
        _A("lam_i", "all", "w", "coeffs"),
    ),
    # sources.py
    "add_sources": (
        _A("q", "interior", "r"),  # u, v, w of the cell (its record)
        _A("qn", "all", "r", "rdt"), _A("qnm1", "all", "r", "rdt"),
        _A("vol", "all", "r"), _A("src", "all", "r", "has_src"),
        *(_A(f"lam_{d}", "all", "r", "coeffs") for d in "ijk"),
        _A("res", "all", "rw"), _A("diag", "all", "w", "coeffs"),
        _A("sq_partial", "all", "w"), _A("div_partial", "all", "w"),
        _A("divsq_partial", "all", "w"),
        _A("weight", "all", "r", "has_weight"),
        _A("wsq_partial", "all", "w", "has_weight"),
        _A("wdivsq_partial", "all", "w", "has_weight"),
    ),
    # gradients.py: the six face neighbours' u and the six faces
    "cell_gradients": (
        _A("q", "interior + ghost layer 1 of all 6 faces", "r"),
        _A("Si", "all", "r"), _A("Sj", "all", "r"), _A("Sk", "all", "r"),
        _A("vol", "all", "r"),
        _A("grad", "interior", "w"),
    ),
    # boundary.py: one side (axis, hi) per call
    "fill_ghosts": (
        _A("codes", "all", "r"),
        _A("q", "side: sources of the ghosts (2 cells PERIODIC, CUT, WALL; 1 FARFIELD)", "r"),
        _A("xf", "side: WALL and FARFIELD faces", "r"),
        _A("nrm", "side: FARFIELD faces", "r"),
        _A("dval", "side: DIRICHLET faces", "r"),
        _A("q", "side: ghost layers 1, 2", "w"),
    ),
    "fill_ghost_gradients": (
        _A("codes", "all", "r"),
        _A("grad", "side: sources of ghost layer 1 (1 cell PERIODIC, CUT; 2 others)", "r"),
        _A("grad", "side: ghost layer 1", "w"),
    ),
    "wall_pressure": (
        _A("codes", "all", "r"),
        _A("xf", "side: WALL faces", "r"), _A("nrm", "side: WALL faces", "r"),
        _A("q", "wall cells and their 6 neighbours (C1, C2 if not viscous)", "r"),
        _A("grad", "wall cells and their 6 neighbours (C1, C2 if not viscous)", "r",
           "viscous"),
        _A("xcg", "wall cells C1, C2 and ghosts G1, G2", "r"),
        _A("Gi", "wall cells' faces", "r", "viscous"),
        _A("Gj", "wall cells' faces", "r", "viscous"),
        _A("Gk", "wall cells' faces", "r", "viscous"),
        _A("vol", "wall cells", "r", "viscous"),
        _A("q", "wall ghosts G1, G2", "w"),  # their pressure
    ),
    # lusgs.py: kblocks never reads the k ghosts (the k-1 / k+1 coupling is
    # inside a block); the cell's own q is read as its neighbours' neighbour
    # (dq's ghosts are zeros, read; the exchanges across the cut and the
    # period write and re-zero a few of them, not counted)
    "lusgs_sweeps_kblocks": (
        _A("q", "interior + ghost layer 1 of the i, j faces", "r"), *_SWEEP,
        _A("dq", "ghost layer 1 of the i, j faces", "r")),
    "lusgs_sweeps": (
        _A("q", "interior + ghost layer 1 of all 6 faces", "r"), *_SWEEP,
        _A("dq", "ghost layer 1 of all 6 faces", "r")),
    "apply_update": (
        _A("q", "interior", "rw"), _A("dq", "interior", "r"),
    ),
    # lines.py: per section, the rhs, the blocks, the block Thomas solve in
    # the work arrays, Δq written after all sections
    "jline_sheet_relax": (
        _A("q", "sheet: rows i = -1, 0 (j = -1..nj), 1 and k ± 1", "r"),
        _A("dq", "sheet: rows i = 0, 1 and k ± 1", "r"),
        _A("res", "sheet: row i = 0", "r"), _A("diag", "sheet: row i = 0", "r"),
        _A("cut0", "sheet: column k (nj codes)", "r"), _A("sheet_k", "all", "r"),
        *_SHEET_FACES,
        *(_A(w, "all", "w") for w in ("Lw", "Dw", "Uw", "C", "r", "M", "B", "W8")),  # scratch
        _A("dq", "sheet: padded row i = 0", "w"),
    ),
}

#: What a second pass over the grid inside one call reads and writes again
#: (the "streamed" bytes, each pass bringing its arrays from memory): the
#: backward LU-SGS sweep re-reads what the forward one read, Δq included.
AGAIN: dict[str, tuple[Access, ...]] = {
    "lusgs_sweeps_kblocks": (
        _A("q", "interior + ghost layer 1 of the i, j faces", "r"),
        *(a for a in _SWEEP if a.arg not in ("res", "dq")),
        _A("dq", "interior", "rw"),
    ),
    "lusgs_sweeps": (
        _A("q", "interior + ghost layer 1 of all 6 faces", "r"),
        *(a for a in _SWEEP if a.arg not in ("res", "dq")),
        _A("dq", "interior", "rw"),
    ),
}

# --------------------------------------------------------------------------- flops
# Per face or cell, counted in the source (module doc: + - * / sqrt 1).
F_JAC = 27  # ac_jac_times: S·v 5, u·S − W 6, β S·v 1, three rows 5 each
F_EIG = 19  # ac_eigenvalues: U 5, h 2, sqrt(h² + β|S|²) 9, λ+, λ0, λ− 3
F_MATFUN = 90  # _matfun_times: two A·v 54, two shifts 16, the sum 20
F_ABS = F_EIG + 3 + 3 + F_MATFUN  # ac_abs_times: one divided difference, fabc: 115
F_OUT = F_EIG + 9 + F_MATFUN + 8  # ac_outgoing_times: 126
F_VISC = 36  # face_visc: 3 × (sum of the two ḡ 3, ·T 5, ½ 1, Δu 1, ·d·S/|d|² 1, + 1)
F_FACE = 2 + 48 + 10 + 3 + 30 + 10 + F_ABS + F_VISC + 18  # face_flux: 272
F_WALLF = 2 + 6 + F_EIG + F_VISC + 1 + 9 + 4  # wall_flux: 77
F_OD = F_JAC + 12  # _offdiag / _od: A·Δq 27, ½a − λd 3 per row: 39
F_ODBLOCK = 39 + 16  # _offdiag_block 39 (u·S − W 6, 15 entries 33) and out += B 16
F_INV4 = 4 * (1 + 8 + 3 * 16)  # _invert4 (Gauss-Jordan, 4 × 8): 228
F_GRAD = 6 * 3 * 8 + 1 + 9  # cell_gradients: 6 faces × 3 components × 8, 1/vol, 9 ×: 154


def _walls(*codes: np.ndarray) -> int:
    return int(sum((cc == WALL).sum() for cc in codes))


def _flops_jk(c: dict[str, Any]) -> float:
    ni, nj, nk = c["ni"], c["nj"], c["nk"]
    faces = ni * (nj + 1) * nk + ni * nj * (nk + 1)
    walls = _walls(c["cj0"], c["cj1"], c["ck0"], c["ck1"])
    return (faces - walls) * F_FACE + walls * F_WALLF + 16 * _ncell(c)  # ±F into res: 4 × 4


def _flops_i(c: dict[str, Any]) -> float:
    ni, nj, nk = c["ni"], c["nj"], c["nk"]
    walls = _walls(c["ci0"], c["ci1"])
    return ((ni + 1) * nj * nk - walls) * F_FACE + walls * F_WALLF + 8 * _ncell(c)


def _flops_sources(c: dict[str, Any]) -> float:
    # frame 15, Σλ 5, diagonal 5, 1/vol 1, ∇·u 2, norms 15; BDF2 22; source 4
    per = 43 + (22 if c["rdt"] != 0.0 else 0) + (4 if c["has_src"] else 0)
    w = int(np.count_nonzero(c["weight"])) if c["has_weight"] else 0
    return per * _ncell(c) + 17 * w


def _flops_ghosts(c: dict[str, Any]) -> float:
    return 24 * _side_faces(c, (WALL,)) + (17 + 4 + F_OUT + 8) * _side_faces(c, (FARFIELD,))


def _flops_ghost_grad(c: dict[str, Any]) -> float:
    n = c["grad"].shape[c["axis"]] - 2 * P
    return 18 * _side_faces(c, (WALL, FARFIELD, DIRICHLET)) if n > 1 else 0.0


def _flops_wall_pressure(c: dict[str, Any]) -> float:
    lap = 6 * F_VISC + 1 + 18 + 7  # cell_laplacian and ν ∇²u·n
    return (12 + 24 + 5 + 20 + (lap if c["viscous"] else 0)) * _side_faces(c, (WALL,))


def _flops_sweep(c: dict[str, Any], kblocks: bool) -> float:
    ni, nj, nk = c["ni"], c["nj"], c["nk"]
    n = _ncell(c)
    nk_cells = n - c["nblocks"] * ni * nj if kblocks else n  # with the k neighbour
    walls = int((c["wslot"] >= 0).sum())
    per = ni * nk * (F_OD + 4) if c["j_periodic"] else 0
    cut = int((c["cut0"][: (nj + 1) // 2] == CUT).sum()) if c["cut_implicit"] else 0
    fwd = n * (2 * F_OD + 4 + 4) + nk_cells * (F_OD + 4) + walls * 28 + (n - walls) * 5 + per
    bwd = n * (2 * F_OD + 4) + nk_cells * (F_OD + 4) + walls * 32 + (n - walls) * 9 + per \
        + cut * (F_OD + 4)
    return float(fwd + bwd)


def _flops_sheet(c: dict[str, Any]) -> float:
    nj, nk, ni = c["nj"], c["nk"], c["ni"]
    tot = 0
    for k in c["sheet_k"]:
        for t in range(nj):
            j = (nj // 4 + t) % nj
            mir, jm, jp = nj - 1 - j, (j - 1) % nj, (j + 1) % nj
            cut = c["cut_implicit"] and c["cut0"][j, k] == CUT
            in_m, in_p = t > 0 and mir == jm, t < nj - 1 and mir == jp
            nod = (ni > 1) + (k > 0) + (k < nk - 1) + (cut and not in_m and not in_p) \
                + (t == 0) + (t == nj - 1)
            tot += nod * (F_OD + 4) + 4  # the right-hand side
            tot += ((t > 0) * (1 + (cut and in_m)) + (t < nj - 1) * (1 + (cut and in_p))) \
                * F_ODBLOCK
            tot += (t > 0) * (128 + 32) + F_INV4 + 28 + (t < nj - 1) * (128 + 32)  # Thomas
    return float(tot)


#: flops per call from the call's arguments (see the F_* counts above)
FLOPS: dict[str, Callable[[dict[str, Any]], float]] = {
    "add_jk_fluxes": _flops_jk,
    "add_i_fluxes": _flops_i,
    "add_sources": _flops_sources,
    "cell_gradients": lambda c: F_GRAD * _ncell(c),
    "fill_ghosts": _flops_ghosts,
    "fill_ghost_gradients": _flops_ghost_grad,
    "wall_pressure": _flops_wall_pressure,
    "lusgs_sweeps_kblocks": lambda c: _flops_sweep(c, True),
    "lusgs_sweeps": lambda c: _flops_sweep(c, False),
    "apply_update": lambda c: 4.0 * _ncell(c),
    "jline_sheet_relax": _flops_sheet,
}


# --------------------------------------------------------------------------- accounting
@dataclasses.dataclass
class Cost:
    """One call's bytes and flops."""

    read: int = 0
    written: int = 0
    write_only: int = 0
    streamed: int = 0
    flops: float = 0.0

    @property
    def bytes(self) -> int:
        return self.read + self.written


def _bytes(accesses: tuple[Access, ...], c: dict[str, Any]) -> tuple[int, int, int]:
    r = w = wo = 0
    for acc in accesses:
        if acc.cond and not c[acc.cond]:
            continue
        b = int(REGIONS[acc.region](c[acc.arg], c))
        r += b if "r" in acc.mode else 0
        w += b if "w" in acc.mode else 0
        wo += b if acc.mode == "w" else 0
    return r, w, wo


def cost(name: str, c: dict[str, Any]) -> Cost:
    r, w, wo = _bytes(ACCESS[name], c)
    ar, aw, _ = _bytes(AGAIN.get(name, ()), c)
    return Cost(r, w, wo, r + w + ar + aw, FLOPS[name](c))


def _call_args(f: Any, name: str, args: tuple[Any, ...]) -> dict[str, Any]:
    bound = inspect.signature(f.py_func).bind(*args)
    bound.apply_defaults()  # e.g. the flux kernels' coeffs
    c = dict(bound.arguments)
    first = next(a for a in args if isinstance(a, np.ndarray))
    c["ni"], c["nj"], c["nk"] = (n - 2 * P for n in first.shape[:3])
    return c


class Recorder:
    """Per (kernel, level): calls, seconds, bytes, flops."""

    def __init__(self, levels: dict[tuple[int, ...], int]) -> None:
        self.levels = levels  # padded cell shape -> level index
        self.calls: collections.Counter[tuple[str, int]] = collections.Counter()
        self.time: dict[tuple[str, int], float] = collections.defaultdict(float)
        self.cost: dict[tuple[str, int], Cost] = collections.defaultdict(Cost)
        self._cache: dict[tuple[Any, ...], Cost] = {}
        self.on = False

    def wrap(self, f: Any, name: str) -> Callable[..., Any]:
        def timed(*args: Any) -> Any:
            if not self.on:
                return f(*args)
            t0 = time.perf_counter()
            out = f(*args)
            dt = time.perf_counter() - t0
            key = (name, *((id(a), a.shape) if isinstance(a, np.ndarray) else a for a in args))
            one = self._cache.get(key)
            if one is None:
                one = self._cache[key] = cost(name, _call_args(f, name, args))
            first = next(a for a in args if isinstance(a, np.ndarray))
            k = (name, self.levels.get(first.shape[:3], -1))
            self.calls[k] += 1
            self.time[k] += dt
            tot = self.cost[k]
            tot.read += one.read
            tot.written += one.written
            tot.write_only += one.write_only
            tot.streamed += one.streamed
            tot.flops += one.flops
            return out
        return timed

    def clear(self) -> None:
        self.calls.clear()
        self.time.clear()
        self.cost.clear()


def instrument(rec: Recorder) -> None:
    """Wrap the kernels in flapcfd.kernels (and the hyperplane sweep's
    entry in flow.SWEEPS, which holds the function itself), in place."""
    for name in KERNELS:
        f = getattr(kn, name)
        w = rec.wrap(f, name)
        setattr(kn, name, w)
        for key, g in list(flow.SWEEPS.items()):
            if g is f:
                flow.SWEEPS[key] = w


# --------------------------------------------------------------------------- output
def _table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _g(x: float, nd: int = 3) -> str:
    return f"{x:.{nd}g}" if abs(x) < 10 ** nd else f"{x:.0f}"


def _labels(fig: Any, ax: Any, points: list[dict[str, Any]], colours: list[Any]) -> None:
    """Name the fine level's points, each label at the first of a few
    offsets where it overlaps no marker and no label placed before (far
    ones with a line)."""
    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    r = fig.canvas.get_renderer()
    taken = []
    for p in points:
        x, y = ax.transData.transform((p["ai"], p["gf"]))
        taken.append(Bbox.from_extents(x - 7, y - 7, x + 7, y + 7))
    near = [(7, 3, "left", "bottom"), (7, -3, "left", "top"), (-7, 3, "right", "bottom"),
            (-7, -3, "right", "top"), (0, 8, "center", "bottom"), (0, -8, "center", "top")]
    far = [(f * dx, f * dy, ha, va) for f in (3, 5) for dx, dy, ha, va in near]
    for p in sorted((p for p in points if p["fine"]), key=lambda p: (p["ai"], p["gf"])):
        for dx, dy, ha, va in near + far:
            line = {"arrowstyle": "-", "lw": 0.5, "color": "0.5"} if (dx, dy, ha, va) in far \
                else None
            t = ax.annotate(p["name"], (p["ai"], p["gf"]), textcoords="offset points",
                            xytext=(dx, dy), ha=ha, va=va, fontsize=8, arrowprops=line,
                            color=colours[KERNELS.index(p["name"])],
                            bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 0.5})
            t.get_window_extent(r)  # places it
            bb = Text.get_window_extent(t, r)  # the text alone, not its line
            inside = ax.get_window_extent(r).contains(bb.x0, bb.y0) and \
                ax.get_window_extent(r).contains(bb.x1, bb.y1)
            if inside and not any(bb.overlaps(o) for o in taken):
                break
            t.remove()
        else:
            t = ax.annotate(p["name"], (p["ai"], p["gf"]), textcoords="offset points",
                            xytext=(7, 3), fontsize=8, color=colours[KERNELS.index(p["name"])])
            bb = t.get_window_extent(r)
        taken.append(bb)


def figure(path: str, points: list[dict[str, Any]], bw: dict[str, float], peak: float,
           title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6.2))
    x = np.logspace(-2, 2.5, 400)
    for label, b, style in ((f"triad, 1 thread ({bw['1']:.1f} GB/s)", bw["1"], "C7--"),
                            (f"triad, 2 threads ({bw['2']:.1f} GB/s)", bw["2"], "k-"),
                            (f"triad in L3, 2 threads ({bw['l3']:.1f} GB/s)", bw["l3"], "k:")):
        if b > 0:
            ax.plot(x, np.minimum(b * x, peak), style, lw=1.4, label=label)
    ax.axhline(peak, color="C3", lw=1.2, label=f"peak {peak:.0f} GFLOP/s (cores × GHz × SIMD "
               "× FMA)")
    colours = [f"C{m}" for m in range(10)] + ["k"]  # one per name in KERNELS
    for p in points:
        col = colours[KERNELS.index(p["name"])]
        ax.plot(p["ai"], p["gf"], "o", ms=8, color=col, mfc=col if p["fine"] else "white")
    ax.plot([], [], "ko", label="kernel, fine level")
    ax.plot([], [], "ko", mfc="white", label="same kernel, FAS coarse levels")
    ax.set(xscale="log", yscale="log", xlabel="arithmetic intensity (flop / compulsory byte)",
           ylabel="attainable GFLOP/s", title=title)
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(1e-2, peak * 3)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    _labels(fig, ax, points, colours)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    solver_arguments(ap, "cases/hoverfly-converged.toml", 2)
    ap.add_argument("--threads", type=int, default=0,
                    help="the solver's numba threads (0: the whole pool)")
    ap.add_argument("--stream-n", type=int, default=25, help="log2 of the STREAM array length")
    ap.add_argument("--stream-repeat", type=int, default=10)
    ap.add_argument("--l3-n", type=int, default=22,
                    help="log2 of the cache-resident triad's length (0: skip)")
    ap.add_argument("--figure", help="write the roofline figure (PNG) here")
    ap.add_argument("--table", action="store_true",
                    help="print the accounting tables ACCESS and AGAIN and stop")
    a = ap.parse_args(argv)
    if a.table:
        for title, tab in (("compulsory (ACCESS)", ACCESS), ("second pass (AGAIN)", AGAIN)):
            print(f"\n{title}:\n")
            print(_table(["kernel", "argument", "part", "mode", "if"],
                         [[k, x.arg, x.region, x.mode, x.cond] for k, v in tab.items()
                          for x in v]))
        return 0

    load0 = os.getloadavg()
    print(f"# Roofline, {time.strftime('%Y-%m-%d %H:%M:%S %Z')}: {a.case}, level {a.level}, "
          f"start {a.start or 'impulsive'}, {a.steps} steps")
    print(f"load average {', '.join(f'{x:.2f}' for x in load0)}; numba pool "
          f"{numba.config.NUMBA_NUM_THREADS} threads")
    cpu = cpu_peak()
    n = 2 ** a.stream_n
    bw: dict[str, dict[str, float]] = {}
    for t in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
        bw[str(t)] = stream(n, a.stream_repeat, t)
    if "2" not in bw:
        bw["2"] = bw["1"]
    l3 = stream(2 ** a.l3_n, a.stream_repeat, 2 if numba.config.NUMBA_NUM_THREADS > 1 else 1,
                ("triad",))["triad"] if a.l3_n else 0.0
    triad2 = bw["2"]["triad"]
    print(f"\n## Machine ({cpu['model']}, {cpu['cores']} cores)\n")
    print(f"STREAM-like (numba prange, float64, 2^{a.stream_n} = {n} elements per array, "
          f"{3 * n * 8 / 2 ** 20:.0f} MiB for the triad's three; best of {a.stream_repeat} after "
          f"a warm-up; GB/s = 1e9 B/s, STREAM bytes: triad 24, copy 16, sum 8 per element, "
          f"write-allocate not counted):\n")
    print(_table(["threads", "triad GB/s", "copy GB/s", "sum GB/s"],
                 [[t, f"{v['triad']:.2f}", f"{v['copy']:.2f}", f"{v['sum']:.2f}"]
                  for t, v in bw.items()]))
    if a.l3_n:
        print(f"\ntriad on 2^{a.l3_n} elements ({3 * 2 ** a.l3_n * 8 / 2 ** 20:.0f} MiB, within "
              f"the last-level cache), 2 threads: {l3:.2f} GB/s")
    print(f"\npeak {cpu['gflops']:.1f} GFLOP/s = {cpu['cores']} cores × {cpu['ghz']:.2f} GHz "
          f"({cpu['ghz_from']}) × {cpu['width']} doubles ({cpu['width_flag']}) × {cpu['fma']} "
          f"(fma): one FMA per core and cycle (a core with two FMA ports would double "
          f"it); flags seen: {' '.join(cpu['flags'])}")

    print()
    s = solver_from(a.case, a.level, a.start, a.set, a.threads)
    mg = s.multigrid()
    solvers = mg.levels if mg is not None else [s]
    levels = {tuple(x._q.shape[:3]): m for m, x in enumerate(solvers)}
    rec = Recorder(levels)
    instrument(rec)
    s.step()  # warm-up: compilation or numba's cache
    rec.on = True
    t0 = time.perf_counter()
    cycles = 0
    for _ in range(a.steps):
        info = s.step()
        cycles += info.n_sub
        print(f"step {info.step}: {info.n_sub} cycles, converged {info.converged}", flush=True)
    wall = time.perf_counter() - t0
    rec.on = False
    load1 = os.getloadavg()
    cyc = max(cycles, 1)
    fine_cells = int(np.prod(s.shape))
    st = s.settings
    print(f"\n## Kernels: level {a.level}, cells {s.shape} ({fine_cells}), FAS levels "
          f"{[x.shape for x in solvers]}, threads {[x.threads for x in solvers]}; sweep "
          f"{st.sweep}, relaxation {st.relaxation}, sheet_lines {st.sheet_lines}\n")
    print(f"{a.steps} steps, {cycles} FAS cycles (sub-iterations), {wall:.2f} s: "
          f"{1e3 * wall / cyc:.1f} ms per cycle; load average {load0[0]:.2f} before, "
          f"{load1[0]:.2f} after (1 min); solver threads {s.threads}\n")

    groups: dict[tuple[str, str], list[tuple[str, int]]] = collections.defaultdict(list)
    for key in rec.calls:
        groups[(key[0], "fine" if key[1] == 0 else "coarse")].append(key)
    order = sorted(groups, key=lambda g: (g[1] != "fine", -sum(rec.time[k] for k in groups[g])))
    rows, points, acct = [], [], []
    tot_time = tot_bytes = 0.0
    for g in order:
        keys = groups[g]
        calls = sum(rec.calls[k] for k in keys)
        sec = sum(rec.time[k] for k in keys)
        c = Cost()
        for k in keys:
            for f in dataclasses.fields(Cost):
                setattr(c, f.name, getattr(c, f.name) + getattr(rec.cost[k], f.name))
        tot_time += sec
        tot_bytes += c.bytes
        gbs = c.bytes / sec / 1e9
        ai = c.flops / max(c.bytes, 1)
        gf = c.flops / sec / 1e9
        rows.append([g[0], g[1], _g(calls / cyc), f"{1e3 * sec / calls:.3f}",
                     f"{c.bytes / calls / 1e6:.3f}", f"{gbs:.2f}", f"{100 * gbs / triad2:.0f}",
                     _g(c.flops / calls / 1e6), f"{ai:.2f}", f"{gf:.2f}"])
        acct.append([g[0], g[1], f"{c.read / calls / 1e6:.3f}", f"{c.written / calls / 1e6:.3f}",
                     f"{c.write_only / calls / 1e6:.3f}", f"{c.streamed / calls / 1e6:.3f}",
                     f"{c.streamed / sec / 1e9:.2f}", f"{c.bytes / cyc / fine_cells:.1f}"])
        points.append({"name": g[0], "fine": g[1] == "fine", "ai": ai, "gf": gf})
    print(_table(["kernel", "level", "calls/cycle", "ms/call", "MB/call", "GB/s",
                  "% triad (2 thr)", "Mflop/call", "flop/byte", "GFLOP/s"], rows))
    avg = tot_bytes / tot_time / 1e9
    print(f"\nAll kernels: {tot_time / cyc * 1e3:.1f} ms per cycle of {1e3 * wall / cyc:.1f} "
          f"(wall), {tot_bytes / cyc / 1e6:.1f} MB per cycle = "
          f"{tot_bytes / cyc / fine_cells:.0f} B per fine cell per cycle, {avg:.2f} GB/s on "
          f"average ({100 * avg / triad2:.0f}% of the 2-thread triad)")
    print("\nBytes per call (MB): read, written, of which write-only (a write-allocate would read "
          "these once more), streamed (every pass over the grid from memory: the backward "
          "LU-SGS sweep re-reads), its GB/s, and compulsory B per fine cell per cycle:\n")
    print(_table(["kernel", "level", "read", "written", "write-only", "streamed",
                  "streamed GB/s", "B/cell/cycle"], acct))
    per_level = collections.defaultdict(lambda: [0.0, 0.0])
    for k, c in rec.cost.items():
        per_level[k[1]][0] += c.bytes
        per_level[k[1]][1] += rec.time[k]
    print("\nPer FAS level: compulsory MB per cycle, B per fine cell per cycle, kernel ms per "
          "cycle, GB/s:\n")
    print(_table(["level", "cells", "threads", "MB/cycle", "B/fine cell/cycle", "ms/cycle",
                  "GB/s"],
                 [[str(m), str(solvers[m].shape), str(solvers[m].threads),
                   f"{b / cyc / 1e6:.2f}", f"{b / cyc / fine_cells:.0f}", f"{1e3 * t / cyc:.2f}",
                   f"{b / t / 1e9:.2f}"] for m, (b, t) in sorted(per_level.items())]))
    if a.figure:
        figure(a.figure, points, {"1": bw["1"]["triad"], "2": triad2, "l3": l3}, cpu["gflops"],
               f"{Path(a.case).stem}, level {a.level} {s.shape}: kernels' roofline "
               f"({time.strftime('%Y-%m-%d')})")
        print(f"\nfigure: {a.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
