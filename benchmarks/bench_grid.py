"""Grid generation time per level (the issue's target: ``paper`` in under a
minute on 2 cores), with the cell count and the time of the metrics.

    python benchmarks/bench_grid.py [--levels smoke,coarse,medium,fine,paper] [--repeat 3]

For the hoverfly case, each level is built once to load (or compile) the
numba kernel, then ``--repeat`` times; the best and the median time of
``flapcfd.mesh.grid.build_grid`` are printed, and the time of one
``flapcfd.mesh.metrics.compute_metrics`` call on the grid.  A timing, never an
assertion: nothing here is a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

from flapcfd.case import load_case
from flapcfd.mesh.grid import build_grid
from flapcfd.mesh.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", default="smoke,coarse,medium,fine,paper")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    case = load_case(ROOT / "cases" / "hoverfly.toml")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    print(f"{'level':8s} {'nodes':>14s} {'cells':>9s} {'build best':>11s} {'median':>8s} "
          f"{'metrics':>8s}")
    for name in args.levels.split(","):
        build_grid(case, name)  # numba kernel: load from cache or compile
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            grid = build_grid(case, name)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        compute_metrics(grid.nodes)
        t_metrics = time.perf_counter() - t0
        ni, nj, nk = grid.shape
        print(f"{name:8s} {f'{ni}x{nj}x{nk}':>14s} {grid.cells:9,d} {min(times):10.2f}s "
              f"{statistics.median(times):7.2f}s {t_metrics:7.2f}s")


if __name__ == "__main__":
    main()
