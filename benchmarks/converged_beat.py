"""The cost of a converged wing beat per grid level, for today's default
convergence test and the loads-based one, in the same process.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/converged_beat.py \\
        [--levels smoke,coarse] [--medium] [--steps N] [--start LEVEL=RUN.h5 ...]
        [--threads N] [--set NAME:KEY=VALUE,...] [--steps-for NAME=N ...]

Per level, from the same flow (a run file's checkpoint with ``--start``,
else the impulsive start), one beat (or ``--steps`` steps; ``--steps-for``
per test, e.g. a quarter beat of a slow baseline) with each test (``--set``
replaces the list):

* ``default``: the case's [cfd] settings as they are (global test, drop
  10⁻², at most 30 sub-iterations: not a converged beat);
* ``global-1e-3``: the global test to a drop of 10⁻³ (at most 400), the
  issue's definition of a converged step;
* ``loads-3e-5``: the loads test (``convergence = "loads"``, tolerance
  3·10⁻⁵, ∇·u dropped by 10⁻², at most 400; docs/solver.md, "A convergence
  test for the loads").

Printed per level and test: steps per beat, sub-iterations per step (mean,
max), the fraction of steps that met the test, s/step, cell
pseudo-iterations/s, wall per beat (s/step × steps per beat), and the
process's peak resident memory so far (``resource.getrusage``; levels run
smallest first), with the load average and the numba thread count: a
timing, never an assertion.  Each test is preceded by one warm-up step
(undone).  The loads (C_V, C_H, C_M) of every step are kept, outside the
timing: their means over the steps run are printed per test, and with
``--reference NAME`` their differences from that test's (the accuracy a
looser test gives up), with the largest difference of the instantaneous C_V.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

from flapcfd.case import load_case
from flapcfd.solver.run import initial_flow, make_setup

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from criterion_study import parse_overrides  # noqa: E402

TESTS = {
    "default": "",
    "global-1e-3": "residual_drop=1e-3,max_subiterations=400",
    "loads-3e-5": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,"
                  "divergence_drop=1e-2,max_subiterations=400",
}


def bench(setup, state, name: str, settings, steps: int) -> dict:
    """One test on one level: ``steps`` steps from ``state`` (after one
    undone warm-up step)."""
    s = setup.solver
    cells = int(np.prod(s.shape))
    s.load_state(state)
    s.settings = dataclasses.replace(settings, max_subiterations=2)
    s.step()  # compile or load the cache, warm up
    s.load_state(state)
    s.settings = settings
    n_sub, conv, coef = [], 0, []
    load0 = os.getloadavg()[0]
    wall = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        info = s.step()
        wall += time.perf_counter() - t0
        n_sub.append(info.n_sub)
        conv += bool(info.converged)
        coef.append(setup.coefficients(s.t, *s.loads()))  # outside the timing
    return dict(test=name, cells=cells, steps=steps, spc=setup.steps_per_cycle,
                sub_mean=float(np.mean(n_sub)), sub_max=int(np.max(n_sub)), conv=conv,
                s_step=wall / steps, cell_its=cells * sum(n_sub) / wall,
                beat=wall / steps * setup.steps_per_cycle,
                peak_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                load=f"{load0:.1f}–{os.getloadavg()[0]:.1f}", threads=s.threads,
                coef=np.array(coef))


def table(rows: list[dict]) -> str:
    out = ["| level | test | steps/beat | sub-it./step mean (max) | converged | s/step | "
           "cell pseudo-it./s | wall per beat | peak RSS | threads | load |",
           "|---|" * 1 + "---|" * 10]
    for r in rows:
        beat = r["beat"]
        btxt = f"{beat:.0f} s" if beat < 600 else f"{beat / 60:.1f} min"
        out.append(f"| {r['level']} | {r['test']} | {r['spc']} | {r['sub_mean']:.1f} "
                   f"({r['sub_max']}) | {r['conv']}/{r['steps']} | {r['s_step']:.3g} | "
                   f"{r['cell_its']:.3g} | {btxt} | {r['peak_mib']:.0f} MiB | "
                   f"{r['threads']} | {r['load']} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "hoverfly.toml"))
    ap.add_argument("--levels", default="smoke,coarse")
    ap.add_argument("--medium", action="store_true", help="add the medium level")
    ap.add_argument("--steps", type=int, default=0, help="steps per test (default: one beat)")
    ap.add_argument("--start", action="append", default=[], metavar="LEVEL=RUN.h5",
                    help="start that level from this run file's flow at the end of a cycle "
                    "(another level's or time step's is carried over)")
    ap.add_argument("--steps-for", action="append", default=[], metavar="NAME=N",
                    help="steps of that test (overrides --steps; repeatable)")
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME:KEY=VALUE,...",
                    help="the tests to compare (replaces the built-in list; repeatable)")
    ap.add_argument("--reference", metavar="NAME",
                    help="a test whose loads the others are compared with: the differences "
                    "of the means of C_V, C_H, C_M over the steps run, and the largest "
                    "difference of the instantaneous C_V")
    a = ap.parse_args(argv)
    levels = [x for x in a.levels.split(",") if x] + ["medium"] * a.medium
    starts = dict(x.split("=", 1) for x in a.start)
    tests = dict(x.split(":", 1) for x in a.set) if a.set else TESTS
    steps_for = {k: int(v) for k, v in (x.split("=", 1) for x in a.steps_for)}
    unknown = set(steps_for) - set(tests)
    if unknown:
        ap.error(f"--steps-for names no test: {', '.join(sorted(unknown))}")
    case = load_case(a.case)
    rows = []
    for level in levels:
        setup = make_setup(case, level, threads=a.threads)
        s = setup.solver
        if level in starts:
            rec, state, how = initial_flow(starts[level], case, level, setup)
            s.load_state(state)
            where = f"{starts[level]} (step {rec.steps}{': ' + how if how else ''})"
        else:
            where = "rest (impulsive start)"
        state = s.state()
        steps = a.steps or setup.steps_per_cycle
        print(f"{level}: {int(np.prod(s.shape))} cells, {steps} steps from {where}, numba "
              f"threads {s.threads}, load average "
              f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
        base = s.settings
        for name, text in tests.items():
            st = dataclasses.replace(base, **parse_overrides(text))
            n = steps_for.get(name, steps)
            r = bench(setup, state, name, st, n)
            r["level"] = level
            rows.append(r)
            print(f"  {name}: {r['sub_mean']:.1f} sub-it./step (max {r['sub_max']}), "
                  f"converged {r['conv']}/{n}, {r['s_step']:.3g} s/step, "
                  f"{r['cell_its']:.3g} cell pseudo-it./s, {r['beat']:.0f} s per beat, "
                  f"load {r['load']}", flush=True)
    print()
    print(table(rows))
    for r in rows:
        c = r["coef"]
        line = (f"{r['level']} {r['test']}: means over the {len(c)} steps C_V {c[:, 0].mean():.5f} "
                f"C_H {c[:, 1].mean():+.5f} C_M {c[:, 2].mean():+.5f}")
        ref = next((q for q in rows if q["level"] == r["level"] and q["test"] == a.reference),
                   None)
        if ref is not None and ref is not r:
            n = min(len(c), len(ref["coef"]))  # the steps both ran
            d = c[:n].mean(axis=0) - ref["coef"][:n].mean(axis=0)
            line += (f"; against {a.reference} over {n} steps: means {d[0]:+.5f} {d[1]:+.5f} "
                     f"{d[2]:+.5f}, largest |C_V - ref| "
                     f"{np.max(np.abs(c[:n, 0] - ref['coef'][:n, 0])):.5f}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
