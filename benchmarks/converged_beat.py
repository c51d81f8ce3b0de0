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

Before and after a change, in one run (``--before REF``): every test runs
a second time with the solver of the git revision REF (its
``src/flapcfd`` and ``grids``, unpacked into a temporary directory as the
package ``flapcfd_before``; a test NAME is then ``NAME@REF``), from the
same flow.  With ``--interleave N`` the tests of a level run side by side,
each on its own solver, N steps of each in turn, so that the machine's
drift within the run falls on all of them alike (this VM's speed moves by
several per cent within a beat); the memory is then that of all the
solvers together.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import io
import os
import re
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import flapcfd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from criterion_study import parse_overrides  # noqa: E402

TESTS = {
    "default": "",
    "global-1e-3": "residual_drop=1e-3,max_subiterations=400",
    "loads-3e-5": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,"
                  "divergence_drop=1e-2,max_subiterations=400",
}


BEFORE = "flapcfd_before"


def before_package(ref: str, root: Path = ROOT) -> ModuleType:
    """The ``flapcfd`` package of git revision ``ref``, importable as
    :data:`BEFORE`: its ``src/flapcfd`` and ``grids`` unpacked into
    ``$TMPDIR/flapcfd-before-<commit>`` (reused by later runs, so that
    numba's cache, which keys the kernels by their file's path, keeps them),
    the package's own name replaced in its imports."""
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", ref + "^{commit}"],
                             check=True, capture_output=True, text=True).stdout.strip()
        blob = subprocess.run(["git", "-C", str(root), "archive", sha, "src/flapcfd", "grids"],
                              check=True, capture_output=True).stdout
    except subprocess.CalledProcessError as e:
        err = e.stderr if isinstance(e.stderr, str) else e.stderr.decode()
        raise SystemExit(f"--before {ref}: {err.strip()}") from None
    tmp = Path(tempfile.gettempdir()) / f"flapcfd-before-{sha[:12]}"
    pkg = tmp / "src" / BEFORE
    if not pkg.is_dir():
        work = Path(tempfile.mkdtemp(prefix=tmp.name + "-", dir=tmp.parent))
        with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
            tar.extractall(work, filter="tar")
        (work / "src" / "flapcfd").rename(work / "src" / BEFORE)
        name = re.compile(r"\bflapcfd(?=[.\s]|$)", re.M)
        for f in (work / "src" / BEFORE).rglob("*.py"):
            f.write_text(name.sub(BEFORE, f.read_text()))
        try:
            work.rename(tmp)  # whole, or not at all
        except OSError:  # another run made it meanwhile
            shutil.rmtree(work, ignore_errors=True)
    sys.path.insert(0, str(tmp / "src"))
    return importlib.import_module(BEFORE)


@dataclasses.dataclass
class Test:
    """One test on one level: its own solver (``setup``), started from the
    level's flow, run some steps at a time (:meth:`advance`)."""

    name: str
    setup: Any
    settings: Any
    steps: int
    state: dict
    n_sub: list = dataclasses.field(default_factory=list)
    coef: list = dataclasses.field(default_factory=list)
    conv: int = 0
    wall: float = 0.0
    load0: float = 0.0

    def start(self) -> None:
        """One undone warm-up step (compile or load the cache), then the
        level's flow."""
        s = self.setup.solver
        s.load_state(self.state)
        s.settings = dataclasses.replace(self.settings, max_subiterations=2)
        s.step()
        s.load_state(self.state)
        s.settings = self.settings
        self.load0 = os.getloadavg()[0]

    def advance(self, n: int) -> None:
        s = self.setup.solver
        for _ in range(min(n, self.steps - len(self.n_sub))):
            t0 = time.perf_counter()
            info = s.step()
            self.wall += time.perf_counter() - t0
            self.n_sub.append(info.n_sub)
            self.conv += bool(info.converged)
            self.coef.append(self.setup.coefficients(s.t, *s.loads()))  # outside the timing

    @property
    def done(self) -> bool:
        return len(self.n_sub) >= self.steps

    def row(self) -> dict:
        s = self.setup.solver
        cells = int(np.prod(s.shape))
        wall, steps = self.wall, self.steps
        return dict(test=self.name, cells=cells, steps=steps, spc=self.setup.steps_per_cycle,
                    sub_mean=float(np.mean(self.n_sub)), sub_max=int(np.max(self.n_sub)),
                    conv=self.conv, s_step=wall / steps, cell_its=cells * sum(self.n_sub) / wall,
                    beat=wall / steps * self.setup.steps_per_cycle,
                    peak_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                    load=f"{self.load0:.1f}–{os.getloadavg()[0]:.1f}", threads=s.threads,
                    coef=np.array(self.coef))


def level_setup(pkg: Any, case_path: str, level: str, start: str | None,
                threads: int) -> tuple[Any, dict, str]:
    """(setup, flow, where it came from) of ``level`` with package ``pkg``
    (``flapcfd`` or the :func:`before_package`)."""
    run = importlib.import_module(pkg.__name__ + ".solver.run")
    case = importlib.import_module(pkg.__name__ + ".case").load_case(case_path)
    setup = run.make_setup(case, level, threads=threads)
    where = "rest (impulsive start)"
    if start:
        rec, state, how = run.initial_flow(start, case, level, setup)
        setup.solver.load_state(state)
        where = f"{start} (step {rec.steps}{': ' + how if how else ''})"
    return setup, setup.solver.state(), where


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
    ap.add_argument("--before", metavar="REF",
                    help="run every test also with the solver of this git revision "
                    "(as NAME@REF), from the same flow")
    ap.add_argument("--interleave", type=int, default=0, metavar="N",
                    help="run a level's tests side by side, each on its own solver, N steps "
                    "of each in turn (0: one after the other)")
    a = ap.parse_args(argv)
    levels = [x for x in a.levels.split(",") if x] + ["medium"] * a.medium
    starts = dict(x.split("=", 1) for x in a.start)
    tests = dict(x.split(":", 1) for x in a.set) if a.set else TESTS
    steps_for = {k: int(v) for k, v in (x.split("=", 1) for x in a.steps_for)}
    unknown = set(steps_for) - set(tests)
    if unknown:
        ap.error(f"--steps-for names no test: {', '.join(sorted(unknown))}")
    packages = [("", flapcfd)] + ([(f"@{a.before}", before_package(a.before))] if a.before
                                  else [])
    rows = []
    for level in levels:
        runs: list[Test] = []
        shared: dict[str, tuple[Any, dict]] = {}
        for tag, pkg in packages:
            for name, text in tests.items():
                if a.interleave or tag not in shared:  # one solver per test, or per package
                    setup, state, where = level_setup(pkg, a.case, level, starts.get(level),
                                                      a.threads)
                    shared[tag] = (setup, state)
                    s = setup.solver
                    print(f"{level}{tag}: {int(np.prod(s.shape))} cells, from {where}, numba "
                          f"threads {s.threads}, load average "
                          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
                setup, state = shared[tag]
                st = dataclasses.replace(setup.solver.settings, **parse_overrides(text))
                n = steps_for.get(name, a.steps or setup.steps_per_cycle)
                runs.append(Test(name + tag, setup, st, n, state))
        if a.interleave:
            for t in runs:
                t.start()
            while not all(t.done for t in runs):
                for t in runs:
                    t.advance(a.interleave)
        else:
            for t in runs:
                t.start()
                t.advance(t.steps)
        for t in runs:
            r = t.row()
            r["level"] = level
            rows.append(r)
            print(f"  {r['test']}: {r['sub_mean']:.1f} sub-it./step (max {r['sub_max']}), "
                  f"converged {r['conv']}/{r['steps']}, {r['s_step']:.3g} s/step, "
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
