"""Which sub-iteration convergence test gives the converged loads at the
least cost: one periodic wing beat per test, every test from the same flow.

    NUMBA_CACHE_DIR=.numba_cache .venv/bin/python benchmarks/criterion_study.py \\
        --level coarse [--start RUN.h5 | --spinup 3] [--out DIR] [--only NAME,...]
        [--ref-drop 1e-5] [--ref-max 1000] [--max-sub 400] [--drops 1e-3,1e-2]
        [--variant NAME:KEY=VALUE,KEY=VALUE ...] [--history ref] [--steps N] [--quick]

Starts from a run file's checkpoint at the end of a cycle (``--start``;
or a test file NAME.npz of an earlier study: its final state, e.g. the
reference's, whose time levels are converged), or first runs ``--spinup``
beats with the case's [cfd] settings into DIR/start.h5 (reused when it is
there), then runs one beat per test from that flow:

* ``ref``: today's test (residual and L2 ∇·u over the whole grid) to
  ``--ref-drop`` (default 10⁻⁵, at most ``--ref-max`` sub-iterations),
* ``global-<drop>``: today's test to each of ``--drops``,
* the tests of the new criterion (``SolverSettings.convergence = "span"``
  or ``"loads"``; names ending ``-divspan``: with ``divergence_region =
  "span"``, the L2 ∇·u over the span cells only), the built-in list or
  ``--variant``,

all with at most ``--max-sub`` sub-iterations per step (the reference
``--ref-max``).  Each test's per-step rows go to DIR/NAME.npz, with the
solver state every ``--checkpoint-every`` steps: an interrupted study
resumes where it stopped, a finished test is read back, not rerun (delete
its file to rerun it).  ``--only`` runs some tests (e.g. the slow reference
in a process of its own); the table is printed from whatever files are
complete.

Printed per test: the cycle means of C_V, C_H, C_M, their differences from
the reference, max |C_V − C_V,ref| (and C_H, C_M) over the steps (and over
the steps after the first two, where every test still carries the start
flow's convergence error: the spin-up ran at the [cfd] defaults), the
sub-iterations per step (mean, max), the fraction of steps that met the
test, the wall time (summed over the sessions of a resumed test) and the
load average it ran under.

``--history NAME`` also records, for those tests, every sub-iteration of
every step (the global and span residual, the L2 ∇·u, the share of the
squared residual and of the squared ∇·u in the regions "span" (the wing's
span sections, nearer than 2 c̄ to the cut/wall along the i line), "ends"
(the cut sections beyond root and tip, as near; "sheet" its first two
layers i ≤ 1), "far" (farther), and C_V, C_H, C_M of the iterate) and
prints where the residual sits and after how many sub-iterations the loads
are within 10⁻³ and 10⁻⁴ of the step's final values, against the
sub-iterations the residual and ∇·u need for drops of 10⁻² and 10⁻³.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flapcfd.case import load_case
from flapcfd.io.runfile import read_record
from flapcfd.solver.run import CfdRun, make_setup

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark scripts
from subiter_convergence import setting_value  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

#: the new criterion's tests of the study (NAME: overrides)
DEFAULT_VARIANTS = {
    "global-1e-3-div-1e-2": "residual_drop=1e-3,divergence_drop=1e-2",
    "span-1e-3": "convergence=span,residual_drop=1e-3",
    "span-1e-2": "convergence=span,residual_drop=1e-2",
    "span-1e-3-div-1e-2": "convergence=span,residual_drop=1e-3,divergence_drop=1e-2",
    "loads-1e-4": "convergence=loads,loads_tolerance=1e-4,residual_drop=1e-3,divergence_drop=1e-2",
    "loads-3e-5": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,divergence_drop=1e-2",
    "loads-1e-5": "convergence=loads,loads_tolerance=1e-5,residual_drop=1e-3,divergence_drop=1e-2",
    "loads-3e-5-div-1e-3": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3",
    # ∇·u over the span cells only (divergence_region = "span")
    "span-1e-3-divspan": "convergence=span,residual_drop=1e-3,divergence_region=span",
    "global-1e-3-divspan": "residual_drop=1e-3,divergence_region=span",
    "loads-3e-5-divspan": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,"
                          "divergence_region=span",
    "global-1e-3-divspan-3e-3": "residual_drop=1e-3,divergence_drop=3e-3,divergence_region=span",
    "loads-3e-5-divspan-3e-3": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,"
                               "divergence_drop=3e-3,divergence_region=span",
    "loads-3e-5-divspan-1e-2": "convergence=loads,loads_tolerance=3e-5,residual_drop=1e-3,"
                               "divergence_drop=1e-2,divergence_region=span",
}
QUICK_VARIANTS = {k: DEFAULT_VARIANTS[k] for k in ("span-1e-3", "loads-1e-4", "loads-3e-5",
                                                   "span-1e-3-divspan", "loads-3e-5-divspan")}
REGIONS = ("span", "ends", "sheet", "far")
#: distance (c̄) along the i line from its first cell beyond which a cell is "far"
FAR_DISTANCE = 2.0
#: the first steps after the start, where every test inherits the start
#: flow's own convergence error (a run at the [cfd] defaults) and the
#: reference corrects it: the table also gives max|ΔC_V| without them
SETTLE = 2


def parse_overrides(text: str) -> dict:
    """``"key=value,key=value"`` as SolverSettings overrides."""
    out = {}
    for kv in filter(None, text.split(",")):
        key, _, val = kv.partition("=")
        out[key.strip()] = setting_value(val.strip())
    return out


def regions(solver) -> dict[str, np.ndarray]:
    """Boolean cell masks of the study's regions (see the module doc)."""
    xc = solver.metrics.xc
    dist = np.linalg.norm(xc - xc[:1], axis=-1)
    near = dist < FAR_DISTANCE
    span = solver.span_weight() > 0
    ni = solver.shape[0]
    first = (np.arange(ni) <= 1)[:, None, None]
    return {"span": span & near, "ends": ~span & near, "sheet": ~span & near & first,
            "far": ~near}


class Recorder:
    """``FlowSolver.sub_monitor`` recording every sub-iteration: residual,
    span residual, L2 ∇·u, the regions' shares of the squared residual and
    ∇·u, and the iterate's C_V, C_H, C_M."""

    def __init__(self, setup) -> None:
        self.setup = setup
        s = setup.solver
        self.masks = regions(s)
        self.vol = s.metrics.vol
        self.rows: list[list[float]] = []

    def __call__(self, s) -> None:
        r = s._res
        rv = r / self.vol[..., None]
        rv[..., 0] /= s.settings.beta
        sq = (rv * rv).sum(axis=-1) * self.vol
        dsq = rv[..., 0] ** 2 * self.vol
        tot, dtot = sq.sum(), dsq.sum()
        vt = self.vol.sum()
        shares = [sq[m].sum() / tot for m in self.masks.values()]
        dshares = [dsq[m].sum() / dtot for m in self.masks.values()]
        F = s.iterate_loads()
        cv, ch, cm = self.setup.coefficients(s.t + s.dt, F[:3], F[3:])
        self.rows.append([np.sqrt(tot / vt), s.span_residual(), np.sqrt(dtot / vt),
                          *shares, *dshares, cv, ch, cm])


HIST_COLS = ["res", "res_span", "div_l2", *[f"share_{r}" for r in REGIONS],
             *[f"dshare_{r}" for r in REGIONS], "CV", "CH", "CM"]
ROW_COLS = ["n_sub", "converged", "CV", "CH", "CM", "res_drop", "div_drop", "wall_s"]


def run_variant(setup, start_state, name: str, settings, steps: int, path: Path,
                every: int, history: bool, say) -> dict:
    """Run (or resume, or read back) one test of the study; its arrays."""
    s = setup.solver
    done: dict = {}
    if path.exists():
        with np.load(path) as z:
            done = {k: z[k] for k in z.files}
    rows = [list(r) for r in done.get("rows", np.zeros((0, len(ROW_COLS))))]
    hist = [list(h) for h in done.get("hist", np.zeros((0, len(HIST_COLS))))]
    hstep = list(done.get("hist_step", np.zeros(0, dtype=int)))
    loads = [float(x) for x in done.get("load", [])]
    if len(rows) >= steps:
        return done
    if rows:
        s.load_state({"q": done["q"], "q_prev": done["q_prev"], "t": float(done["t"]),
                      "step": int(done["step"])})
        say(f"{name}: resuming at step {len(rows)} of {steps}")
    else:
        s.load_state(start_state)
    s.settings = settings
    rec = Recorder(setup) if history else None
    s.sub_monitor = rec

    def save() -> None:
        st = s.state()
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, rows=np.array(rows, dtype=float).reshape(-1, len(ROW_COLS)),
                 hist=np.array(hist, dtype=float).reshape(-1, len(HIST_COLS)),
                 hist_step=np.array(hstep, dtype=int), q=st["q"], q_prev=st["q_prev"],
                 t=st["t"], step=st["step"], settings=repr(settings),
                 load=np.array(loads, dtype=float))
        tmp.replace(path)

    try:
        while len(rows) < steps:
            if rec is not None:
                rec.rows.clear()
            t0 = time.perf_counter()
            info = s.step()
            wall = time.perf_counter() - t0
            F, M = s.loads()
            cv, ch, cm = setup.coefficients(s.t, F, M)
            rows.append([info.n_sub, float(info.converged), cv, ch, cm, info.res / info.res0,
                         info.div_l2 / info.div_l2_0, wall])
            loads.append(os.getloadavg()[0])
            if rec is not None:
                hist.extend(rec.rows)
                hstep.extend([len(rows) - 1] * len(rec.rows))
            dspan = (f" span div {info.div_span / info.div_span_0:.1e}"
                     if np.isfinite(info.div_span) else "")
            say(f"{name} step {len(rows):3d}/{steps} n_sub {info.n_sub:4d} conv "
                f"{int(info.converged)} res {info.res / info.res0:.1e} div "
                f"{info.div_l2 / info.div_l2_0:.1e}{dspan} CV {cv:+.4f} CH {ch:+.4f} "
                f"CM {cm:+.4f} {wall:.2f} s")
            if len(rows) % every == 0 or len(rows) == steps:
                save()
    finally:
        s.sub_monitor = None
        if rows and len(rows) % every:
            save()
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def summary_table(results: dict[str, dict], ref: str, spc: int) -> str:
    """The study's table (Markdown), one row per complete test."""
    head = ("| test | C̄_V | C̄_H | C̄_M | ΔC̄_V | ΔC̄_H | ΔC̄_M | max|ΔC_V| | max|ΔC_H| | "
            f"max|ΔC_M| | max|ΔC_V| from step {SETTLE + 1} | sub-it. mean (max) | converged | "
            "wall | load |")
    out = [head, "|" + "---|" * 15]
    r0 = results.get(ref)
    for name, z in results.items():
        rows = z["rows"]
        c = rows[:, 2:5]
        m = c.mean(axis=0)
        if r0 is not None:
            c0 = r0["rows"][:, 2:5]
            d = m - c0.mean(axis=0)
            mx = np.abs(c - c0).max(axis=0)
            late = np.abs(c[SETTLE:, 0] - c0[SETTLE:, 0]).max()
            dtxt = [f"{x:+.4f}" for x in d] + [f"{x:.4f}" for x in mx] + [f"{late:.4f}"]
        else:
            dtxt = [""] * 7
        wall = rows[:, 7].sum()
        load = z["load"]
        ltxt = f"{load.min():.1f}–{load.max():.1f}" if len(load) else ""
        out.append(f"| {name} | {m[0]:.4f} | {m[1]:.4f} | {m[2]:.4f} | " + " | ".join(dtxt)
                   + f" | {rows[:, 0].mean():.1f} ({rows[:, 0].max():.0f}) | "
                   f"{int(rows[:, 1].sum())}/{len(rows)} | {wall:.0f} s | {ltxt} |")
    return "\n".join(out)


def _first_below(x: np.ndarray, tol: float) -> int:
    """The first index from which x stays below tol (len(x) if never)."""
    above = np.nonzero(x >= tol)[0]
    return 0 if not len(above) else int(above[-1]) + 1


def history_report(z: dict, name: str) -> str:
    """Where the residual sits and how fast the loads converge, from a test
    recorded with ``--history``."""
    h, hs = z["hist"], z["hist_step"]
    col = {c: i for i, c in enumerate(HIST_COLS)}
    lines = [f"### {name}: per sub-iteration (means over {len(np.unique(hs))} steps)", ""]
    need = {k: [] for k in ("res 1e-2", "res 1e-3", "span 1e-2", "span 1e-3", "div 1e-2",
                            "div 1e-3", "CV 1e-3", "CV 1e-4", "CH 1e-3", "CH 1e-4",
                            "CM 1e-3", "CM 1e-4", "loads 1e-3", "loads 1e-4")}
    share_at = {n: [] for n in (0, 10, 30, 60, -1)}
    for step in np.unique(hs):
        a = h[hs == step]
        for key, c in (("res", "res"), ("span", "res_span"), ("div", "div_l2")):
            rel = a[:, col[c]] / a[0, col[c]]
            for tol in (1e-2, 1e-3):
                hit = np.nonzero(rel <= tol)[0]
                need[f"{key} {tol:.0e}".replace("e-0", "e-")].append(
                    hit[0] if len(hit) else np.nan)
        errs = []
        for c in ("CV", "CH", "CM"):
            e = np.abs(a[:, col[c]] - a[-1, col[c]])
            errs.append(e)
            for tol in (1e-3, 1e-4):
                need[f"{c} {tol:.0e}".replace("e-0", "e-")].append(_first_below(e, tol))
        emax = np.max(errs, axis=0)
        for tol in (1e-3, 1e-4):
            need[f"loads {tol:.0e}".replace("e-0", "e-")].append(_first_below(emax, tol))
        for n in share_at:
            if n < len(a):
                share_at[n].append(a[n, col["share_span"]:col["share_far"] + 1].tolist()
                                   + a[n, col["dshare_span"]:col["dshare_far"] + 1].tolist())
    lines.append("Sub-iterations to reach (mean, max over the steps; nan: never):")
    lines.append("")
    lines.append("| quantity | mean | max |")
    lines.append("|---|---|---|")
    for k, v in need.items():
        v = np.array(v, dtype=float)
        ok = v[np.isfinite(v)]
        lines.append(f"| {k} | {ok.mean():.1f} | {ok.max():.0f} |" + (
            f" ({np.isnan(v).sum()} never)" if np.isnan(v).any() else ""))
    lines.append("")
    lines.append("Share of the squared residual / squared L2 ∇·u per region (mean over the "
                 "steps), at sub-iteration:")
    lines.append("")
    lines.append("| sub-it. | " + " | ".join(f"res {r}" for r in REGIONS) + " | "
                 + " | ".join(f"∇·u {r}" for r in REGIONS) + " |")
    lines.append("|---|" + "---|" * (2 * len(REGIONS)))
    for n, v in share_at.items():
        if v:
            m = np.mean(v, axis=0)
            lines.append(f"| {'last' if n < 0 else n} | " + " | ".join(f"{x:.3f}" for x in m)
                         + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "hoverfly.toml"))
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--start", help="run file whose checkpoint (end of a cycle) starts every test")
    ap.add_argument("--spinup", type=int, default=3,
                    help="without --start: beats run first into DIR/start.h5 (default 3)")
    ap.add_argument("--out", help="directory of the per-test files (default "
                    "results/criterion-study-LEVEL)")
    ap.add_argument("--only", default="", help="run only these tests (comma-separated names)")
    ap.add_argument("--ref-drop", type=float, default=1e-5)
    ap.add_argument("--ref-max", type=int, default=1000)
    ap.add_argument("--max-sub", type=int, default=400)
    ap.add_argument("--drops", default="1e-3,1e-2", help="today's test at these drops")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE,...",
                    help="a test of the new criterion (replaces the built-in list; repeatable)")
    ap.add_argument("--history", default="ref", help="tests whose sub-iterations are recorded "
                    "(comma-separated; '' for none)")
    ap.add_argument("--steps", type=int, default=0, help="steps per test (default one beat)")
    ap.add_argument("--checkpoint-every", type=int, default=8)
    ap.add_argument("--quick", action="store_true",
                    help="the smoke level with the short list of tests")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.level = "smoke"
    say = (lambda line: None) if a.quiet else (lambda line: print(line, flush=True))
    out = Path(a.out or ROOT / "results" / f"criterion-study-{a.level}")
    out.mkdir(parents=True, exist_ok=True)
    case = load_case(a.case)
    start = a.start
    if start is None:
        start = out / "start.h5"
        if not start.exists():
            print(f"spin-up: {a.spinup} beats on {a.level} into {start}", flush=True)
            CfdRun(case, a.level, out=start, progress=None).run(cycles=a.spinup)
    setup = make_setup(case, a.level)
    s = setup.solver
    base = s.settings
    if str(start).endswith(".npz"):
        # another study's test file: its final state (e.g. the reference's,
        # to measure from a flow whose time levels are converged)
        with np.load(start) as z:
            start_state = {"q": z["q"], "q_prev": z["q_prev"], "t": float(z["t"]),
                           "step": int(z["step"])}
        if start_state["q"].shape != s.state()["q"].shape:
            raise SystemExit(f"{start}: a state of another grid level")
        start_step = start_state["step"]
    else:
        rec = read_record(start)
        if rec.state is None or rec.level != a.level or rec.steps % rec.steps_per_cycle:
            raise SystemExit(f"{start}: needs a checkpoint at the end of a cycle on level "
                             f"{a.level}")
        start_state, start_step = rec.state, rec.steps
    steps = a.steps or setup.steps_per_cycle

    tests: dict[str, object] = {
        "ref": dataclasses.replace(base, residual_drop=a.ref_drop,
                                   max_subiterations=a.ref_max)}
    for d in filter(None, a.drops.split(",")):
        tests[f"global-{d}"] = dataclasses.replace(base, residual_drop=float(d),
                                                   max_subiterations=a.max_sub)
    variants = (dict(v.split(":", 1) for v in a.variant) if a.variant
                else QUICK_VARIANTS if a.quick else DEFAULT_VARIANTS)
    for name, text in variants.items():
        tests[name] = dataclasses.replace(base, max_subiterations=a.max_sub,
                                          **parse_overrides(text))
    only = set(filter(None, a.only.split(",")))
    unknown = only - set(tests)
    if unknown:
        raise SystemExit(f"--only: no tests {sorted(unknown)}; the tests are {list(tests)}")
    hist = set(filter(None, a.history.split(",")))
    print(f"level {a.level} cells {s.shape} steps {steps} from {start} (step {start_step}); "
          f"numba threads {s.threads} of {numba.get_num_threads()}; load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    results = {}
    for name, st in tests.items():
        path = out / f"{name}.npz"
        if only and name not in only:
            if path.exists():
                with np.load(path) as z:
                    if len(z["rows"]) >= steps:
                        results[name] = {k: z[k] for k in z.files}
            continue
        say(f"--- {name}: {st}")
        results[name] = run_variant(setup, start_state, name, st, steps, path,
                                    a.checkpoint_every, name in hist, say)
    results = {k: v for k, v in results.items() if len(v["rows"]) >= steps}
    print()
    print(f"level {a.level}, {steps} steps from step {start_step} of {start}; at most "
          f"{a.max_sub} sub-iterations (ref: drop {a.ref_drop:g}, at most {a.ref_max}); "
          f"numba threads {s.threads}; load average now "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    print(summary_table(results, "ref", setup.steps_per_cycle))
    for name in hist:
        if name in results and len(results[name]["hist"]):  # not a test read back without one
            print()
            print(history_report(results[name], name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
