"""Sub-iteration convergence of the flow solver on a hoverfly grid level.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/subiter_convergence.py \
        --level smoke [--steps N] [--restart RUN.h5]
        [--set implicit_wall=false --set divergence_norm=max ...]
        [--variant relaxation=iline,cfl=1e6 ...] [--skip N] [--history H.npz]

Runs the first ``--steps`` physical steps of cases/hoverfly.toml from the
impulsive start (or, with ``--restart``, the steps after a run file's
checkpoint, e.g. a periodic hover) with the case's [cfd] settings
(overridden by ``--set``) and
prints per step the sub-iterations and the drops reached by the residual, by
max|∇·u| and by the L2 norm of ∇·u, and at the end their geometric means and
worst values, the wall time and the means of C_V, C_H, C_M over the steps
run (the cycle means for a whole cycle).  Each ``--variant`` repeats the
same steps from the same state with further overrides, in the same process
(timings comparable on a noisy machine; with ``--interleave`` the variants
advance step by step in turn, which spreads a changing load over all); per variant one warm-up step
(compilation, undone) precedes the timed steps.  With FAS multigrid
(``multigrid_levels``) a sub-iteration is one cycle, and the summary adds
the levels and the nominal cost of a cycle in fine-grid residual
evaluations and sweeps (a LU-SGS sub-iteration: one of each).  The per-step "rate" is
(res/res0)^(1/n_sub), the mean residual reduction per sub-iteration.
``--reference K`` adds per variant the mean and largest |ΔC_V|, |ΔC_H|,
|ΔC_M| per step against variant K (0: the --set run, 1: the first --variant).
``--regions`` prints per step, after every sub-iteration (cycle), where the
residual and the test's ∇·u sit: their norms over the cut sections beyond
root and tip and over the span, each split into the wall layer i = 0, the
layers i = 1–3, 4–15 and the rest, relative to the step's first norms
(regions holding at least 3 % of either square; not with ``--interleave``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from flapcfd.case import load_case
from flapcfd.solver.run import initial_flow, make_setup


def setting_value(text: str):
    """A command-line setting as bool, int, float or str."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _row(info):
    """A step's row: sub-iterations, drops of the residual, max and L2 ∇·u,
    converged, rate per sub-iteration."""
    rate = (info.res / info.res0) ** (1.0 / max(info.n_sub, 1))
    return (info.n_sub, info.res / info.res0, info.div / info.div0,
            info.div_l2 / info.div_l2_0, info.converged, rate)


I_BANDS = (0, 1, 4, 16)


def region_masks(s) -> dict[str, np.ndarray]:
    """Cell masks of the regions of ``--regions``: (root cut, span, tip cut)
    × the i bands starting at :data:`I_BANDS`."""
    ni = s.shape[0]
    k0, k1 = s._k_wall
    out = {}
    for kname, ks in (("root", slice(0, k0)), ("span", slice(k0, k1)), ("tip", slice(k1, None))):
        for a, b in zip(I_BANDS, (*I_BANDS[1:], ni)):
            m = np.zeros(s.shape, bool)
            m[a:b, :, ks] = True
            out[f"{kname} i{a}-{b - 1}"] = m
    return out


class RegionMonitor:
    """The ``sub_monitor`` of ``--regions``: after each residual evaluation,
    the squares of the residual per unit volume and of the test's ∇·u (its
    region's weight) summed over each region."""

    def __init__(self, s) -> None:
        self.masks = region_masks(s)
        self.weight = (np.ones(s.shape) if s.settings.divergence_region == "global"
                       else s._weight(s._region_key())[0])  # the solver's own, cached
        self.rows: list[tuple[float, float, dict[str, tuple[float, float]]]] = []

    def __call__(self, s) -> None:
        vol, beta = s._vol, s.settings.beta
        r = s._res / vol[..., None]
        r[..., 0] /= beta
        w = vol * (r * r).sum(-1)
        d = s._res[..., 0] / (beta * vol)
        dw = self.weight * vol * d * d
        self.rows.append((float(w.sum()), float(dw.sum()),
                          {k: (float(w[m].sum()), float(dw[m].sum()))
                           for k, m in self.masks.items()}))

    def report(self) -> str:
        """One line per sub-iteration: the norms relative to the first."""
        w0, d0, _ = self.rows[0]
        lines = []
        for m, (w, d, reg) in enumerate(self.rows):
            parts = [f"{k} {np.sqrt(a / w0):.1e}/{np.sqrt(b / d0):.1e}" for k, (a, b) in reg.items()
                     if a > 0.03 * w or b > 0.03 * d]
            lines.append(f"    {m:3d} res {np.sqrt(w / w0):.2e} div {np.sqrt(d / d0):.2e} | "
                         + ", ".join(parts))
        return "\n".join(lines)


def _run(setup, s, state, settings, n, quiet, history, regions=False):
    """Run ``n`` steps from ``state`` with ``settings``; per-step rows,
    coefficients, the sub-iteration count and the wall time."""
    if state is not None:
        s.load_state(state)
    s.settings = settings
    s.sub_history = [] if history else None
    mon = RegionMonitor(s) if regions else None
    s.sub_monitor = mon
    rows, coef, hist = [], [], []
    t0 = time.perf_counter()
    for _ in range(n):
        if history:
            s.sub_history.clear()
        if mon is not None:
            mon.rows.clear()
        info = s.step()
        F, M = s.loads()
        cv, ch, cm = setup.coefficients(s.t, F, M)
        coef.append((cv, ch, cm))
        rows.append(_row(info))
        if history:
            h = np.array(s.sub_history)
            hist.append(h / h[0])
        if not quiet:
            print(f"step {info.step:4d} n_sub {info.n_sub:3d} res {info.res / info.res0:.2e} "
                  f"max-div {info.div / info.div0:.2e} L2-div {info.div_l2 / info.div_l2_0:.2e} "
                  f"conv {int(info.converged)} rate {rows[-1][5]:.4f} "
                  f"CV {cv:+.4f} CH {ch:+.4f} CM {cm:+.4f}", flush=True)
        if mon is not None:
            print("    after sub-it. k: residual / test's ∇·u relative to the step's first; "
                  "per region (3 % of either square or more) the same\n" + mon.report(),
                  flush=True)
    wall = time.perf_counter() - t0
    s.sub_monitor = None
    return np.array(rows, dtype=float), np.array(coef), wall, hist


def _run_interleaved(setup, s, state, variants, n, quiet, no_warmup):
    """The variants' ``n`` steps in turn, step by step, each continuing its
    own state; per variant as :func:`_run` (no histories)."""
    if not no_warmup:
        for _, st in variants:
            s.load_state(state)
            s.settings = dataclasses.replace(st, max_subiterations=2)
            s.step()
    states = [state] * len(variants)
    rows = [[] for _ in variants]
    coef = [[] for _ in variants]
    wall = [0.0] * len(variants)
    for _ in range(n):
        for v, (name, st) in enumerate(variants):
            s.load_state(states[v])
            s.settings = st
            t0 = time.perf_counter()
            info = s.step()
            F, M = s.loads()
            wall[v] += time.perf_counter() - t0
            states[v] = s.state()
            cv, ch, cm = setup.coefficients(s.t, F, M)
            coef[v].append((cv, ch, cm))
            rows[v].append(_row(info))
            if not quiet:
                print(f"{name}: step {info.step:4d} n_sub {info.n_sub:3d} "
                      f"res {info.res / info.res0:.2e} conv {int(info.converged)} "
                      f"CV {cv:+.4f} CH {ch:+.4f} CM {cm:+.4f}", flush=True)
    return [(np.array(r, dtype=float), np.array(c), w, []) for r, c, w in zip(rows, coef, wall)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="cases/hoverfly.toml")
    ap.add_argument("--level", default="smoke")
    ap.add_argument("--steps", type=int, default=0, help="0: one cycle")
    ap.add_argument("--skip", type=int, default=0,
                    help="first run this many steps with the --set settings (not measured), "
                    "so that the measured steps start from a converged step")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="SolverSettings override")
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]",
                    help="also run the same steps from the same state with these overrides "
                    "on top of --set (repeatable); all runs in this process")
    ap.add_argument("--history", help="write the per-sub-iteration residual and L2 div "
                    "histories (relative to each step's first) of every run to this .npz")
    ap.add_argument("--no-warmup", action="store_true",
                    help="do not run (and undo) one step per variant before timing")
    ap.add_argument("--restart", help="start from this run file's flow at the end of a cycle "
                    "(another level's or time step's is carried over)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--regions", action="store_true",
                    help="print per step and sub-iteration where the residual and the test's "
                    "del.u sit (root cut, span, tip cut x i bands); not with --interleave")
    ap.add_argument("--reference", type=int, metavar="K",
                    help="compare every variant's loads step by step with variant K (0: the "
                    "--set run)")
    ap.add_argument("--interleave", action="store_true",
                    help="run the variants step by step in turn (each from its own state), so "
                    "that a changing machine load spreads over all of them; timings then "
                    "compare better")
    a = ap.parse_args()
    if a.regions and a.interleave:
        ap.error("--regions works on the sequential runs; leave out --interleave")
    case = load_case(a.case)
    setup = make_setup(case, a.level)
    s = setup.solver
    if a.restart:
        _, state, how = initial_flow(a.restart, case, a.level, setup)
        s.load_state(state)
        if how:
            print(f"initial flow {a.restart}: {how}")
    over = dict(kv.split("=", 1) for kv in a.set)
    base = dataclasses.replace(s.settings, **{k: setting_value(v) for k, v in over.items()})
    if a.skip:
        s.settings = base
        for _ in range(a.skip):
            s.step()
    state = s.state()
    variants = [("base", base)]
    for v in a.variant:
        kv = dict(x.split("=", 1) for x in v.split(","))
        over_v = {k: setting_value(x) for k, x in kv.items()}
        variants.append((v, dataclasses.replace(base, **over_v)))
    n = a.steps or setup.steps_per_cycle
    print(f"level {a.level} cells {s.shape} dt {s.dt:.4g} from step {s.step_count} "
          f"settings {base}")
    summary, hists = [], {}
    if a.interleave:
        results = _run_interleaved(setup, s, state, variants, n, a.quiet, a.no_warmup)
    else:
        results = []
        for name, st in variants:
            if not a.no_warmup:
                s.load_state(state)
                s.settings = dataclasses.replace(st, max_subiterations=2)
                s.step()
            print(f"--- {name}: {st}", flush=True)
            results.append(_run(setup, s, state, st, n, a.quiet, bool(a.history), a.regions))
    for (name, st), (r, c, wall, hist) in zip(variants, results):
        s.settings = st
        for m, h in enumerate(hist):
            hists[f"{name}|step{m}"] = h
        nsub = r[:, 0].sum()
        mg = s.multigrid()
        wr, ws = mg.work_per_cycle() if mg is not None else (0.0, 1.0)
        mgtxt = (f"FAS levels {[l.shape for l in mg.levels]}, per cycle {wr + 1:.2f} fine "
                 f"residuals (with the test's) + {ws:.2f} fine sweeps, " if mg is not None else "")

        def drop(col: int, r: np.ndarray = r) -> str:
            return f"{np.exp(np.log(r[:, col]).mean()):.2e} (worst {r[:, col].max():.2e})"

        line = (f"{name}: steps {n}: n_sub mean {r[:, 0].mean():.1f} (max {r[:, 0].max():.0f}), "
                f"rate/sub-it geo-mean {np.exp(np.log(r[:, 5]).mean()):.4f} "
                f"(worst {r[:, 5].max():.4f}), drops geo-mean: res {drop(1)}, "
                f"max-div {drop(2)}, L2-div {drop(3)}; converged {int(r[:, 4].sum())}/{n}, "
                f"wall {wall:.1f} s, {wall / n:.3f} s/step, "
                f"{1e3 * wall / max(nsub, 1):.2f} ms/sub-it, {mgtxt}"
                f"{ws * r[:, 0].mean():.1f} fine sweeps/step "
                f"({wall / n * setup.steps_per_cycle:.1f} s per cycle); "
                f"means CV {c[:, 0].mean():.4f} CH {c[:, 1].mean():.4f} CM {c[:, 2].mean():.4f}")
        if a.reference is not None:
            dc = c - results[a.reference][1]
            line += (f"; vs variant {a.reference}: |d mean C| "
                     f"{np.abs(dc.mean(0)).round(5).tolist()}, |dC| per step mean "
                     f"{np.abs(dc).mean(0).round(5).tolist()} max "
                     f"{np.abs(dc).max(0).round(5).tolist()}")
        print(line, flush=True)
        summary.append(line)
    print("=== summary")
    for line in summary:
        print(line)
    if a.history:
        np.savez(a.history, **hists)


if __name__ == "__main__":
    main()
