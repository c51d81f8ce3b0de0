"""Where a step's time goes: the solver's kernels and methods timed per
call over a few steps of a grid level, from a run file's checkpoint.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/profile_cycle.py \\
        --case CASE.toml --level paper --start RUN.h5 [--steps 6] [--set KEY=VALUE ...]

The flow solver's residual, sweep, sheet-line, ghost/gradient and block
methods (split into the fine level and the FAS coarse levels), the kernels
they call (face fluxes, gradients, sources, ghosts, wall pressure, LU-SGS
sweep, update, sheet lines) and the FAS transfers are wrapped with timers;
one warm-up step (compilation or the cache) precedes the timed steps.
Printed: per step the cycles (sub-iterations) and whether it converged,
then wall per step and per cycle, and per timer the total, its share of
the wall time, the calls and the time per call (methods include the
kernels they call).  A timing, never an assertion: note the machine's load
and the thread count (printed).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numba

import flapcfd.kernels as kn
from flapcfd.case import load_case
from flapcfd.solver import flow, multigrid
from flapcfd.solver.run import initial_flow, make_setup, read_record

sys.path.insert(0, str(Path(__file__).resolve().parent))
from subiter_convergence import setting_value  # noqa: E402

METHODS = ("residual", "_sweep", "_sheet_relax", "_boundaries_and_gradients", "_blocks")
KERNELS = ("add_jk_fluxes", "add_i_fluxes", "add_sources", "cell_gradients", "fill_ghosts",
           "fill_ghost_gradients", "wall_pressure", "apply_update", "jline_sheet_relax",
           "iline_factor", "iline_sweeps", "wall_block_diagonal")
TRANSFERS = ("restrict_mean", "fas_forcing", "prolong_correction")


class Timers:
    """Totals and call counts by name."""

    def __init__(self) -> None:
        self.total: dict[str, float] = collections.defaultdict(float)
        self.calls: collections.Counter[str] = collections.Counter()

    def wrap(self, f: Callable[..., Any], name: str | Callable[..., str]) -> Callable[..., Any]:
        def timed(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            out = f(*a, **k)
            key = name if isinstance(name, str) else name(*a)
            self.total[key] += time.perf_counter() - t0
            self.calls[key] += 1
            return out
        return timed

    def clear(self) -> None:
        self.total.clear()
        self.calls.clear()


def instrument(timers: Timers, fine_shape: tuple[int, ...]) -> None:
    """Wrap the solver's methods, kernels and transfers (in place)."""
    def level(self: Any, *_: Any) -> str:
        return "fine" if self.shape == fine_shape else "coarse"

    for m in METHODS:
        setattr(flow.FlowSolver, m,
                timers.wrap(getattr(flow.FlowSolver, m),
                            lambda self, *a, m=m: f"{m}[{level(self)}]"))
    for k in KERNELS:
        setattr(kn, k, timers.wrap(getattr(kn, k), f"kernel {k}"))
    for name in list(flow.SWEEPS):
        flow.SWEEPS[name] = timers.wrap(flow.SWEEPS[name], f"kernel sweep {name}")
    for t in TRANSFERS:
        setattr(multigrid, t, timers.wrap(getattr(multigrid, t), f"transfer {t}"))


def solver_from(case_path: str, level: str, start: str | None, sets: list[str],
                threads: int = 0) -> Any:
    """The case's solver on ``level`` (``threads`` numba threads, 0: all),
    from ``start``'s checkpoint if given (a checkpoint within a cycle only
    on its own level, taken as it is), its settings with the KEY=VALUE
    overrides ``sets``."""
    case = load_case(case_path)
    setup = make_setup(case, level, threads=threads)
    s = setup.solver
    if start:
        rec = read_record(start)
        if rec.state is not None and rec.steps % rec.steps_per_cycle and rec.level == level:
            s.load_state(rec.state)  # a checkpoint within a cycle, on this level: as it is
            print(f"initial flow {start}: the checkpoint of step {rec.steps} as it is")
        else:
            _, state, how = initial_flow(start, case, level, setup)
            s.load_state(state)
            print(f"initial flow {start}: {how or 'the checkpoint as it is'}")
    over = dict(kv.split("=", 1) for kv in sets)
    s.settings = dataclasses.replace(s.settings, **{k: setting_value(v) for k, v in over.items()})
    return s


def solver_arguments(ap: argparse.ArgumentParser, case: str, steps: int) -> None:
    """The options :func:`solver_from` takes (--case, --level, --start,
    --set) and --steps, with these defaults."""
    ap.add_argument("--case", default=case)
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--start", help="a run file whose checkpoint (end of a cycle) the steps "
                    "start from (default: the impulsive start)")
    ap.add_argument("--steps", type=int, default=steps)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="SolverSettings override (repeatable)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    solver_arguments(ap, "cases/hoverfly.toml", 6)
    a = ap.parse_args(argv)
    s = solver_from(a.case, a.level, a.start, a.set)
    timers = Timers()
    instrument(timers, s.shape)
    s.step()  # warm-up: compilation or numba's cache
    timers.clear()
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    cycles = 0
    for _ in range(a.steps):
        info = s.step()
        cycles += info.n_sub
        print(f"step {info.step}: {info.n_sub} cycles/sub-iterations, converged "
              f"{info.converged}", flush=True)
    wall = time.perf_counter() - t0
    print(f"level {a.level}, cells {s.shape}, {numba.get_num_threads()} numba threads, load "
          f"{load0:.1f}-{os.getloadavg()[0]:.1f}: {wall:.2f} s for {a.steps} steps, "
          f"{wall / a.steps:.3f} s/step, {cycles} cycles, {1e3 * wall / max(cycles, 1):.1f} "
          f"ms per cycle")
    print(f"{'timer':40s} {'total s':>9s} {'share':>7s} {'calls':>7s} {'ms/call':>9s}")
    for key, v in sorted(timers.total.items(), key=lambda kv: -kv[1]):
        n = timers.calls[key]
        print(f"{key:40s} {v:9.3f} {100 * v / wall:6.1f}% {n:7d} {1e3 * v / n:9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
