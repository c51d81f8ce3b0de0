"""Every benchmark of ``benchmarks/`` in one go (``make bench``), printing
their figures one after another.

    .venv/bin/python benchmarks/run_all.py [--quick] [--levels smoke,coarse]

Each benchmark runs in its own process (so each measures its own peak
memory and numba threads), with the machine's load printed before it: a
timing is a measurement, not a test, and means something only beside the
load it was taken under.  ``--quick`` (the default of ``make bench``) keeps
the whole set to a few minutes on 2 cores: the grid benchmark on all levels,
the run throughput, the sub-iteration convergence and the cost of a
converged beat (8 steps of it) on the levels given (default smoke and
coarse), the kernel throughput on its two smallest box grids, and the cost
of a coupled free-flight beat against a held one on smoke.  Without
``--quick`` each benchmark runs with its own defaults (minutes to an hour).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _jobs(quick: bool, levels: str) -> list[list[str]]:
    if not quick:
        return [["bench_grid.py"], ["bench_run.py"], ["bench_solver_kernels.py"],
                ["subiter_convergence.py", "--level", "coarse", "--quiet"],
                ["converged_beat.py"], ["profile_cycle.py", "--level", "coarse"],
                ["roofline.py", "--level", "coarse"],
                ["bench_flight.py", "--levels", "smoke,coarse"]]
    jobs = [["bench_grid.py", "--repeat", "1"],
            ["bench_run.py", "--levels", levels, "--steps", "3"],
            ["bench_solver_kernels.py", "--sizes", "24x32x24,48x64x48", "--repeat", "2"]]
    jobs += [["subiter_convergence.py", "--level", lv, "--steps", "8", "--quiet"]
             for lv in levels.split(",")]
    jobs.append(["converged_beat.py", "--levels", levels, "--steps", "8"])
    jobs.append(["profile_cycle.py", "--level", levels.split(",")[0], "--steps", "2"])
    jobs.append(["roofline.py", "--level", "coarse", "--steps", "1"])
    jobs += [["bench_flight.py", "--levels", "smoke"]]
    return jobs


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks; the exit status is the number that failed."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short settings (minutes in all)")
    ap.add_argument("--levels", default="smoke,coarse",
                    help="grid levels of the run and convergence benchmarks with --quick")
    args = ap.parse_args(argv)
    failed = 0
    for job in _jobs(args.quick, args.levels):
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        print(f"\n=== {' '.join(job)}  (load average {load}; "
              f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'all cores')})",
              flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run([sys.executable, str(HERE / job[0]), *job[1:]], cwd=HERE.parent).returncode
        print(f"=== {job[0]}: exit {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
        failed += rc != 0
    return failed


if __name__ == "__main__":
    sys.exit(main())
