"""Flow-solver throughput per grid level: cell pseudo-iterations per second
and wall time per wing-beat cycle, with the numba thread count.

    python benchmarks/bench_run.py [--levels smoke,coarse,medium] [--fine] [--paper]
                                   [--steps 6] [--threads 1,2] [--doc docs/solver-performance.md]

Each level builds the hoverfly case's grid and solver (flapcfd.solver.run.make_setup),
takes one step to compile and warm up, then times ``--steps`` steps of the
flapping wing from rest.  A "cell pseudo-iteration" is one LU-SGS
sub-iteration on one cell; the wall time per cycle is the measured time
per step times the level's steps per cycle (the sub-iteration count per step
varies over a cycle, so this is an estimate unless ``--steps`` covers a
cycle).  A timing, never an assertion: nothing here is a test.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flapcfd.case import load_case
from flapcfd.solver.run import make_setup

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tools/ (the page writers' Markdown helper)
from tools.markdown import update_section  # noqa: E402


def bench_level(case, level: str, steps: int, threads: int) -> dict:
    """Time ``steps`` steps on one level (after one warm-up step) with at
    most ``threads`` numba threads."""
    setup = make_setup(case, level, threads=threads)
    solver = setup.solver
    cells = int(np.prod([n - 1 for n in setup.nodes.shape[:3]]))
    solver.step()  # compile (or load the numba cache) and warm up
    n_sub = 0
    start = time.perf_counter()
    for _ in range(steps):
        n_sub += solver.step().n_sub
    wall = time.perf_counter() - start
    return {
        "level": level,
        "nodes": "×".join(str(n) for n in setup.nodes.shape[:3]),
        "cells": cells,
        "spc": setup.steps_per_cycle,
        "threads": solver.threads,
        "sub_per_step": n_sub / steps,
        "s_per_step": wall / steps,
        "cell_its_per_s": cells * n_sub / wall,
        "s_per_cycle": wall / steps * setup.steps_per_cycle,
        # peak resident memory of the process so far (levels run smallest first)
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def table(rows: list[dict]) -> str:
    out = ["| level | nodes | cells | threads | steps/cycle | sub-it./step | s/step | "
           "cell pseudo-it./s | wall per cycle | peak RSS |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cyc = r["s_per_cycle"]
        cyc_txt = f"{cyc:.0f} s" if cyc < 600 else f"{cyc / 60:.1f} min"
        out.append(f"| {r['level']} | {r['nodes']} | {r['cells']} | {r['threads']} | "
                   f"{r['spc']} | {r['sub_per_step']:.1f} | {r['s_per_step']:.3g} | "
                   f"{r['cell_its_per_s']:.3g} | {cyc_txt} | {r['peak_mib']:.0f} MiB |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--case", default=str(ROOT / "cases" / "hoverfly.toml"))
    p.add_argument("--levels", default="smoke,coarse,medium")
    p.add_argument("--fine", action="store_true", help="add the fine level")
    p.add_argument("--paper", action="store_true", help="add the paper level")
    p.add_argument("--steps", type=int, default=6, help="timed steps per level")
    p.add_argument("--threads", default=str(numba.get_num_threads()),
                   help="numba thread counts to try, e.g. 1,2")
    p.add_argument("--doc", help="also write the table into this Markdown file's "
                   "'bench_run' section")
    args = p.parse_args(argv)
    levels = [x for x in args.levels.split(",") if x]
    levels += ["fine"] * args.fine + ["paper"] * args.paper
    case = load_case(args.case)
    rows = []
    for threads in (int(x) for x in args.threads.split(",")):
        for level in levels:
            rows.append(bench_level(case, level, args.steps, threads))
            r = rows[-1]
            print(f"{level:>7s} {r['cells']:>8d} cells, {r['threads']} threads: "
                  f"{r['sub_per_step']:.1f} sub-it./step, {r['s_per_step']:.3g} s/step, "
                  f"{r['cell_its_per_s']:.3g} cell pseudo-it./s, "
                  f"{r['s_per_cycle']:.0f} s/cycle", flush=True)
    text = table(rows)
    print()
    print(text)
    if args.doc:
        machine = (f"{platform.machine()} {platform.processor() or platform.system()}, "
                   f"{os.cpu_count()} CPUs, numba {numba.__version__}, Python "
                   f"{platform.python_version()}")
        command = "python benchmarks/bench_run.py " + " ".join(argv if argv is not None
                                                               else sys.argv[1:])
        update_section(Path(args.doc), "bench_run", "\n".join([
            "## Run throughput per level (`benchmarks/bench_run.py`)",
            "",
            f"Hoverfly case, flapping from rest, {args.steps} timed steps per level after one "
            "warm-up step; wall per cycle = s/step × steps/cycle; peak RSS: the "
            "benchmark process's peak resident memory up to that row (levels run "
            "smallest first).",
            "",
            text,
            "",
            f"Measured with `{command}` on {_dt.date.today().isoformat()} ({machine}).",
        ]), header="# Solver performance\n\nTimings, not tests: each section names the "
                   "command and the machine that produced it.\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
