"""Throughput of the flow solver's kernels: cell pseudo-iterations per second.

For a few box grids (the paper level's cell count included, 92 × 108 × 77
cells) with the O-H boundary kinds (wall at i = 0, far field, j periodic)
and a moving frame, this times

* the residual alone (ghost cells, gradients, wall pressure, face fluxes,
  sources: ``FlowSolver.residual``), and
* a full sub-iteration (residual + LU-SGS sweeps + update), for each LU-SGS
  ordering of ``flapcfd.solver.flow.SWEEPS``,

with 1 and 2 numba threads, and reports the memory of the solver's arrays
and the process's peak resident size.  A timing is a measurement, not a
test; note the machine's load (printed) when comparing.

Usage::

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_solver_kernels.py [--sizes 24x32x24,...]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from flapcfd.solver.flow import SWEEPS, FlowSolver, SolverSettings  # noqa: E402

DEFAULT_SIZES = "24x32x24,48x64x48,92x108x77"
BOUNDARIES = {"imin": "wall", "imax": "farfield", "jmin": "periodic", "jmax": "periodic",
              "kmin": "farfield", "kmax": "farfield"}


class _Motion:
    """A rigid motion with every term non-zero (constant in time)."""

    def frame(self, t: float) -> SimpleNamespace:
        return SimpleNamespace(V=np.array([0.3, -0.5, 0.2]), Omega=np.array([0.4, 0.1, -0.6]),
                               dV=np.array([0.1, 0.2, -0.1]), dOmega=np.array([0.05, -0.1, 0.2]))


def _box(ni: int, nj: int, nk: int) -> np.ndarray:
    """A stretched, slightly sheared box of ni × nj × nk cells."""
    s = [np.linspace(0.0, 1.0, n + 1) for n in (ni, nj, nk)]
    X, Y, Z = np.meshgrid(s[0] ** 1.5 * 20.0, s[1] * 6.0, s[2] * 10.0, indexing="ij")
    return np.stack([X + 0.1 * np.sin(Y), Y, Z + 0.05 * X], axis=-1)


def _timed(f, repeat: int) -> float:
    f()  # warm-up (compilation from the cache, first touch)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def solver_bytes(s: FlowSolver) -> int:
    """Bytes held in the solver's numpy arrays (metrics included)."""
    seen: set[int] = set()
    total = 0

    def add(a: object) -> None:
        nonlocal total
        if isinstance(a, np.ndarray) and id(a) not in seen:
            seen.add(id(a))
            total += a.nbytes
        elif isinstance(a, (list, tuple)):
            for b in a:
                add(b)

    for v in list(vars(s).values()) + list(vars(s.metrics).values()):
        add(v)
    for side in s._sides:
        for v in vars(side).values():
            add(v)
    return total


def bench(size: tuple[int, int, int], threads: list[int], repeat: int) -> list[str]:
    ni, nj, nk = size
    n = ni * nj * nk
    s = FlowSolver(_box(ni, nj, nk), None, _Motion(), 400.0, 0.02,
                   SolverSettings(threads=max(threads)), boundaries=BOUNDARIES)
    rng = np.random.default_rng(0)
    s.set_flow(0.01 * rng.standard_normal(s.shape), 0.01 * rng.standard_normal(s.shape + (3,)))
    s._set_frame(0.0)
    lines = []
    for nt in threads:
        s.settings = SolverSettings(threads=nt)
        numba.set_num_threads(nt)
        t_res = _timed(s.residual, repeat)
        parts = [f"{ni}x{nj}x{nk} ({n / 1e6:.3f} M cells), {nt} thread(s): "
                 f"residual {n / t_res / 1e6:6.2f} M cell-it/s"]
        for name, sweep in SWEEPS.items():
            s.settings = SolverSettings(threads=nt, sweep=name)

            def sub_iteration() -> None:
                s.residual()
                s._sweep()

            t_sub = _timed(sub_iteration, repeat)
            parts.append(f"sub-iteration ({name}) {n / t_sub / 1e6:6.2f} M cell-it/s")
        lines.append(" | ".join(parts))
    mem = solver_bytes(s) / 2**20
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    lines.append(f"    solver arrays {mem:.0f} MiB ({solver_bytes(s) / n:.0f} B/cell), "
                 f"peak RSS so far {rss:.0f} MiB")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=DEFAULT_SIZES, help="cells per grid, e.g. 48x64x48,...")
    ap.add_argument("--threads", default="1,2", help="thread counts, e.g. 1,2")
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions (best is kept)")
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    if max(threads) > numba.config.NUMBA_NUM_THREADS:
        raise SystemExit(f"NUMBA_NUM_THREADS={numba.config.NUMBA_NUM_THREADS} < {max(threads)}")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"numba {numba.__version__}, load average before: {os.getloadavg()[0]:.2f}")
    for size in args.sizes.split(","):
        for line in bench(tuple(int(v) for v in size.split("x")), threads, args.repeat):
            print(line, flush=True)
    print(f"threading layer {numba.threading_layer()}, "
          f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
