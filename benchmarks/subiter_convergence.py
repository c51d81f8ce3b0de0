"""Sub-iteration convergence of the flow solver on a hoverfly grid level.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/subiter_convergence.py \
        --level smoke [--steps N] [--restart RUN.h5]
        [--set implicit_wall=false --set divergence_norm=max ...]

Runs the first ``--steps`` physical steps of cases/hoverfly.toml from the
impulsive start (or, with ``--restart``, the steps after a run file's
checkpoint, e.g. a periodic hover) with the case's [cfd] settings
(overridden by ``--set``) and
prints per step the sub-iterations and the drops reached by the residual, by
max|∇·u| and by the L2 norm of ∇·u, and at the end their geometric means and
worst values, the wall time and the means of C_V, C_H, C_M over the steps
run (the cycle means for a whole cycle).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from flapcfd.case import load_case
from flapcfd.io.runfile import read_record
from flapcfd.solver.run import make_setup


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="cases/hoverfly.toml")
    ap.add_argument("--level", default="smoke")
    ap.add_argument("--steps", type=int, default=0, help="0: one cycle")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="SolverSettings override")
    ap.add_argument("--restart", help="start from this run file's checkpoint (same case "
                    "and level)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()
    case = load_case(a.case)
    setup = make_setup(case, a.level)
    s = setup.solver
    if a.restart:
        rec = read_record(a.restart)
        if rec.state is None or rec.level != a.level:
            raise SystemExit(f"{a.restart}: no checkpoint on level {a.level}")
        s.load_state(rec.state)
    over = dict(kv.split("=", 1) for kv in a.set)
    s.settings = dataclasses.replace(s.settings, **{k: _value(v) for k, v in over.items()})
    n = a.steps or setup.steps_per_cycle
    print(f"level {a.level} cells {s.shape} dt {s.dt:.4g} settings {s.settings}")
    rows = []
    coef = []
    t0 = time.perf_counter()
    for _ in range(n):
        info = s.step()
        F, M = s.loads()
        cv, ch, cm = setup.coefficients(s.t, F, M)
        coef.append((cv, ch, cm))
        rows.append((info.n_sub, info.res / info.res0, info.div / info.div0,
                     info.div_l2 / info.div_l2_0, info.converged))
        if not a.quiet:
            print(f"step {info.step:4d} n_sub {info.n_sub:3d} res {info.res / info.res0:.2e} "
                  f"max-div {info.div / info.div0:.2e} L2-div {info.div_l2 / info.div_l2_0:.2e} "
                  f"conv {int(info.converged)} "
                  f"CV {cv:+.4f} CH {ch:+.4f} CM {cm:+.4f}", flush=True)
    wall = time.perf_counter() - t0
    r = np.array(rows, dtype=float)
    c = np.array(coef)
    def drop(c: int) -> str:
        return f"{np.exp(np.log(r[:, c]).mean()):.2e} (worst {r[:, c].max():.2e})"

    print(f"steps {n}: n_sub mean {r[:, 0].mean():.1f} (max {r[:, 0].max():.0f}), "
          f"drops geo-mean: res {drop(1)}, max-div {drop(2)}, L2-div {drop(3)}; "
          f"converged {int(r[:, 4].sum())}/{n}, wall {wall:.1f} s "
          f"({wall / n * setup.steps_per_cycle:.1f} s per cycle)")
    print(f"means over the steps run: CV {c[:, 0].mean():.4f} CH {c[:, 1].mean():.4f} "
          f"CM {c[:, 2].mean():.4f}")


if __name__ == "__main__":
    main()
