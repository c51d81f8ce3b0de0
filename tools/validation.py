"""Validation studies of the flow solver, with the figures and tables of
``docs/validation.md``.

    python -m tools.validation hover --levels smoke,coarse,medium
    python -m tools.validation revolving --alphas 10,20,30,40,50,60 --level coarse

``hover`` runs the model hoverfly at the published equilibrium (case file
kinematics: αd = αu = 33°, φ̄ = 2.4°) until periodic on each level and
compares the cycle means with the published balance, C̄_V = W⁺ (1.46) and
C̄_H = C̄_M = 0, with the grid-convergence trend; it also plots the time
courses of C_V, C_H, C_M over the last cycle (like Fig. 3 of Sun & Wang
2007).  ``revolving`` runs the case's wing revolving at constant angle of
attack (:class:`flapcfd.wing.kinematics.RevolvingWing`) on one level (a section
and figures per level) and reports the lift and drag coefficients after the
start-up transient, beside the revolving-wing fit of Dickinson, Lehmann &
Sane (1999) that the quasi-steady model uses.

Runs are kept in ``--workdir`` (default ``results/validation``): a finished
run file is reused, an unfinished one resumed.  Each study rewrites its own
section of the Markdown file (between ``<!-- BEGIN name -->`` and
``<!-- END name -->``) and its figures under ``docs/figures/``; the rest of
the file is left alone.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from tools import markdown
from flapcfd.case import Case, load_case
from flapcfd.io.runfile import read_record, read_run
from flapcfd.results import RunResult
from flapcfd.solver.run import ProgressFn, run_case
from flapcfd.convergence import richardson
from flapcfd.wing.loads import revolving_lift_drag
from flapcfd.wing.quasisteady import CoefficientCurves

__all__ = [
    "HoverLevel",
    "RevolvingPoint",
    "hover_study",
    "revolving_study",
    "dickinson_fit",
    "produced",
    "hover_data",
    "hover_runs",
    "revolving_data",
    "revolving_points",
    "main",
]

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class HoverLevel:
    """The hover run on one grid level."""

    level: str
    result: RunResult

    @property
    def cells(self) -> int:
        """Number of grid cells, (NI−1)(NJ−1)(NK−1) for the run's NI × NJ × NK nodes."""
        return int(np.prod([n - 1 for n in self.result.meta["grid_shape"]]))

    @property
    def cycles(self) -> int:
        """Wing-beat cycles the run completed."""
        return len(self.result.cycle_CV)

    @property
    def wall_per_cycle(self) -> float:
        """Mean wall-clock seconds per cycle (the steps' wall times over the cycles)."""
        return float(np.sum(self.result.meta["wall_s"])) / self.cycles


def _run_or_reuse(case: Case, level: str, path: Path, progress: ProgressFn | None, fresh: bool,
                  **kw) -> RunResult:
    """A finished run file is read back, an unfinished one resumed (runs
    checkpoint every 24 steps, so little is lost when one is stopped)."""
    kw.setdefault("checkpoint_every", 24)
    if fresh:
        path.unlink(missing_ok=True)
    if path.exists():
        if read_record(path, with_state=False).status == "finished":
            if progress is not None:
                progress(f"reusing {path}")
            return read_run(path)
        return run_case(case, level=level, restart=path, progress=progress, **kw)
    return run_case(case, level=level, out=path, progress=progress, **kw)


def hover_study(case: Case, levels: Sequence[str], workdir: Path, cycles: int | None = None,
                progress: ProgressFn | None = print, fresh: bool = False) -> list[HoverLevel]:
    """Run the case until periodic (or for ``cycles``) on each level."""
    out = []
    for level in levels:
        spc = case["cfd"]["steps_per_cycle"]
        res = _run_or_reuse(case, level, workdir / f"hover-{level}.h5", progress, fresh,
                            cycles=cycles, progress_every=max(1, spc // 8 if spc else 12))
        out.append(HoverLevel(level, res))
    return out


def plot_time_courses(curves: Sequence[tuple[str, np.ndarray, Sequence[np.ndarray]]],
                      path: Path, W_plus: float, title: str) -> None:
    """C_V, C_H, C_M over a cycle, one line per ``(label, phase, (CV, CH,
    CM))`` of ``curves``, with W⁺ on the C_V panel; written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ("$C_V$", "$C_H$", "$C_M$")
    fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.5), sharex=True)
    for name, phase, values in curves:
        for ax, v in zip(axes, values):
            ax.plot(phase, v, label=name)
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.axvline(0.5, color="0.6", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
    axes[0].axhline(W_plus, color="k", ls="--", lw=0.8, label=f"$W^+$ = {W_plus:.2f}")
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t / T (0: dorsal reversal; downstroke 0-0.5, upstroke 0.5-1)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_hover(runs: list[HoverLevel], W_plus: float, figdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figdir.mkdir(parents=True, exist_ok=True)
    paths = [figdir / "hover-time-courses.png", figdir / "hover-grid-convergence.png"]
    names = (("CV", "$C_V$"), ("CH", "$C_H$"), ("CM", "$C_M$"))
    curves = []
    for r in runs:
        res, spc = r.result, r.result.meta["steps_per_cycle"]
        n = spc + 1 if len(res.t) > spc else spc  # with phase 0: the previous cycle's end
        phase = np.arange(spc + 1 - n, spc + 1) / spc
        curves.append((f"{r.level} (cycle {r.cycles})", phase,
                       [getattr(res, key)[-n:] for key, _ in names]))
    plot_time_courses(curves, paths[0], W_plus,
                      "Model hoverfly at equilibrium: last computed cycle")

    fig, axes = plt.subplots(1, 3, figsize=(10, 3.4))
    h = np.array([r.cells ** (-1 / 3) for r in runs])
    for ax, (key, label), ref in zip(axes, names, (W_plus, 0.0, 0.0)):
        vals = [getattr(r.result, f"cycle_{key}")[-1] for r in runs]
        ax.plot(h, vals, "o-")
        for x, v, r in zip(h, vals, runs):
            ax.annotate(r.level, (x, v), textcoords="offset points", xytext=(4, 4), fontsize=8)
        ax.axhline(ref, color="k", ls="--", lw=0.8, label="published balance")
        ax.set_xlabel("$N_{cells}^{-1/3}$")
        ax.set_ylabel(rf"cycle mean {label}")
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Grid convergence of the cycle means (hover at the published equilibrium)")
    fig.tight_layout()
    fig.savefig(paths[1], dpi=90)
    plt.close(fig)
    return paths


def produced(command: str) -> dict[str, str]:
    """The command, date and machine of a study, kept with its numbers."""
    return {"command": command, "date": _dt.date.today().isoformat(), "machine": _machine()}


def _written_by(prod: dict[str, str]) -> str:
    return (f"Written by `{prod['command']}` on {prod['date']} ({prod['machine']}); "
            "finished run files in the work folder are reused, so the runs themselves may be "
            "older.")


#: The entries of a run's ``meta`` that the hover section and figures use
#: (and so are kept with the page's numbers).
_HOVER_META = ("grid_shape", "steps_per_cycle", "change", "n_sub", "wall_s")


def hover_data(runs: list[HoverLevel], W_plus: float, prod: dict[str, str]) -> dict[str, Any]:
    """The numbers of the hover section, for :func:`tools.markdown.write_section`."""
    return {"W_plus": W_plus, "produced": prod, "runs": [
        {"level": r.level, "t": r.result.t, "CV": r.result.CV, "CH": r.result.CH,
         "CM": r.result.CM, "cycle_CV": r.result.cycle_CV, "cycle_CH": r.result.cycle_CH,
         "cycle_CM": r.result.cycle_CM, "periodic": r.result.periodic,
         "meta": {k: r.result.meta[k] for k in _HOVER_META}} for r in runs]}


def hover_runs(data: dict[str, Any]) -> list[HoverLevel]:
    """The runs of :func:`hover_data` back, as far as the page uses them."""
    out = []
    for r in data["runs"]:
        arrays = {k: np.asarray(r[k], dtype=float) for k in
                  ("t", "CV", "CH", "CM", "cycle_CV", "cycle_CH", "cycle_CM")}
        meta = {k: (np.asarray(v) if isinstance(v, list) and k != "grid_shape" else v)
                for k, v in r["meta"].items()}
        out.append(HoverLevel(r["level"], RunResult(**arrays, periodic=r["periodic"], meta=meta)))
    return out


def _machine() -> str:
    """The machine, thread count and code revision, for the 'produced by' lines."""
    import subprocess

    import numba

    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "src"],
                               capture_output=True, text=True, check=True).stdout.strip()
        rev = f"commit {rev}" + (" with uncommitted changes in src/" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        rev = "not a git checkout"
    return (f"{platform.machine()} {platform.processor() or platform.system()}, "
            f"{os.cpu_count()} CPUs, numba {numba.__version__} with "
            f"{numba.get_num_threads()} threads, Python {platform.python_version()}; {rev}")


def hover_markdown(runs: list[HoverLevel], W_plus: float, figures: list[Path],
                   prod: dict[str, str], docdir: Path) -> str:
    """The ``hover`` section of docs/validation.md."""
    rows = []
    for r in runs:
        res, shape = r.result, r.result.meta["grid_shape"]
        rows.append(
            f"| {r.level} | {shape[0]}×{shape[1]}×{shape[2]} | {r.cells} | "
            f"{res.meta['steps_per_cycle']} | {r.cycles} | "
            f"{'yes' if res.periodic else 'no'} ({res.meta['change']:.1e}) | "
            f"{res.cycle_CV[-1]:.4f} | {res.cycle_CV[-1] / W_plus:.3f} | "
            f"{res.cycle_CH[-1]:+.4f} | {res.cycle_CM[-1]:+.4f} | "
            f"{np.mean(res.meta['n_sub']):.1f} | {r.wall_per_cycle:.0f} |")
    trend = []
    if len(runs) >= 3:
        for key, name in (("CV", "C̄_V"), ("CH", "C̄_H"), ("CM", "C̄_M")):
            est = richardson([getattr(r.result, f"cycle_{key}")[-1] for r in runs], 1.5)
            trend.append(
                f"- {name}: " + ("changes do not decrease monotonically over the last three "
                                 "levels, no extrapolation" if est is None else
                                 f"observed order {est[0]:.2f}, Richardson extrapolation "
                                 f"{est[1]:+.4f}"))
    figs = "\n\n".join(f"![{p.stem}]({os.path.relpath(p, docdir)})" for p in figures)
    lines = [
        "## Hover at the published equilibrium",
        "",
        "Model hoverfly, αd = αu = 33°, φ̄ = 2.4° (`cases/hoverfly.toml`); the published",
        f"balance is C̄_V = W⁺ = {W_plus:.3f}, C̄_H = 0, C̄_M = 0 (docs/method.md §2, §8). Cycle",
        "means of the last computed cycle; 'periodic' with the change of the cycle means over",
        "that cycle; sub-iterations per step averaged over the run.",
        "",
        "| level | nodes | cells | steps/cycle | cycles | periodic (change) | C̄_V | "
        "C̄_V / W⁺ | C̄_H | C̄_M | sub-it./step | wall s/cycle |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        *(["Grid-convergence trend (levels refined by 1.5):", "", *trend, ""] if trend else []),
        figs,
        "",
        _written_by(prod),
    ]
    return "\n".join(lines)


# -- revolving wing -----------------------------------------------------------


def dickinson_fit(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Revolving-wing lift and drag fit of Dickinson, Lehmann & Sane (1999),
    alpha in radians (the quasi-steady model's default curves)."""
    return CoefficientCurves()(alpha)


@dataclass
class RevolvingPoint:
    """One revolving-wing run and its coefficients after the transient."""

    alpha: float  # radians
    distance: np.ndarray  # chords travelled by the r2 section, per step
    CL: np.ndarray
    CD: np.ndarray
    window: float  # averaging starts after this many chords

    def _mean(self, c: np.ndarray) -> float:
        return float(np.mean(c[self.distance >= self.window]))

    @property
    def CL_mean(self) -> float:
        """Mean lift coefficient over the steps after ``window`` chords of travel."""
        return self._mean(self.CL)

    @property
    def CD_mean(self) -> float:
        """Mean drag coefficient over the steps after ``window`` chords of travel."""
        return self._mean(self.CD)


def revolving_study(case: Case, alphas: Sequence[float], level: str, workdir: Path,
                    cycles: int = 1, ramp_time: float = 1.0, window: float = 4.0,
                    progress: ProgressFn | None = print,
                    fresh: bool = False) -> list[RevolvingPoint]:
    """Revolve the case's wing at each angle of attack (radians) for
    ``cycles`` × tau_c CFD time units (τ_c = 7.68: about a half revolution
    of the hoverfly wing), averaging after ``window`` chords of travel."""
    from flapcfd.wing.kinematics import RevolvingWing

    ref = case.ref
    r2 = ref.r2 / ref.c
    out = []
    for alpha in alphas:
        motion = RevolvingWing(alpha=alpha, r2=r2, ramp_time=ramp_time)
        res = _run_or_reuse(
            case, level, workdir / f"revolving-{level}-{math.degrees(alpha):g}.h5", progress,
            fresh, cycles=cycles, motion=motion,
            progress_every=24)
        t = res.t * res.meta["tau_c"]
        CL, CD = revolving_lift_drag(motion, t, res.meta["F_w"], ref.S / ref.c**2, r2)
        out.append(RevolvingPoint(alpha, motion.distance(t), CL, CD, window))
    return out


def _plot_revolving(points: list[RevolvingPoint], level: str, figdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figdir.mkdir(parents=True, exist_ok=True)
    paths = [figdir / f"revolving-coefficients-{level}.png",
             figdir / f"revolving-histories-{level}.png"]
    a = np.radians(np.linspace(0, 90, 91))
    CLf, CDf = dickinson_fit(a)
    fig, ax = plt.subplots(figsize=(6, 4))
    deg = [math.degrees(p.alpha) for p in points]
    ax.plot(deg, [p.CL_mean for p in points], "o", color="C0", label="$C_L$, flapcfd")
    ax.plot(deg, [p.CD_mean for p in points], "s", color="C3", label="$C_D$, flapcfd")
    ax.plot(np.degrees(a), CLf, "-", color="C0", lw=0.8,
            label="$C_L$, Dickinson et al. 1999 fit")
    ax.plot(np.degrees(a), CDf, "-", color="C3", lw=0.8,
            label="$C_D$, Dickinson et al. 1999 fit")
    ax.set_xlabel("angle of attack α (deg)")
    ax.set_ylabel("coefficient on ½ρU²S (U at r2)")
    ax.set_title(f"Revolving wing, level {level}: means after {points[0].window:g} chords")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(paths[0], dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(6.5, 6), sharex=True)
    for p in points:
        lab = f"α = {math.degrees(p.alpha):g}°"
        axes[0].plot(p.distance, p.CL, label=lab)
        axes[1].plot(p.distance, p.CD, label=lab)
    for ax, name in zip(axes, ("$C_L$", "$C_D$")):
        ax.axvline(points[0].window, color="0.5", ls=":", lw=0.8)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[1].set_xlabel("chords travelled by the r2 section")
    fig.suptitle(f"Revolving wing from rest, level {level}")
    fig.tight_layout()
    fig.savefig(paths[1], dpi=90)
    plt.close(fig)
    return paths


def revolving_data(points: list[RevolvingPoint], Re: float, level: str,
                   prod: dict[str, str]) -> dict[str, Any]:
    """The numbers of a revolving-wing section, for :func:`tools.markdown.write_section`."""
    return {"Re": Re, "level": level, "produced": prod,
            "points": [{"alpha": p.alpha, "distance": p.distance, "CL": p.CL, "CD": p.CD,
                        "window": p.window} for p in points]}


def revolving_points(data: dict[str, Any]) -> list[RevolvingPoint]:
    """The points of :func:`revolving_data` back."""
    return [RevolvingPoint(p["alpha"], np.asarray(p["distance"]), np.asarray(p["CL"]),
                           np.asarray(p["CD"]), p["window"]) for p in data["points"]]


def revolving_markdown(points: list[RevolvingPoint], Re: float, level: str,
                       figures: list[Path], prod: dict[str, str], docdir: Path) -> str:
    """The ``revolving`` section of docs/validation.md."""
    CLf, CDf = dickinson_fit(np.array([p.alpha for p in points]))
    rows = [f"| {math.degrees(p.alpha):g} | {p.CL_mean:.3f} | {p.CD_mean:.3f} | "
            f"{p.CL_mean / p.CD_mean:.2f} | {cl:.3f} | {cd:.3f} |"
            for p, cl, cd in zip(points, CLf, CDf)]
    figs = "\n\n".join(f"![{p.stem}]({os.path.relpath(p, docdir)})" for p in figures)
    return "\n".join([
        f"## Revolving wing at constant angle of attack, level {level}",
        "",
        f"The hoverfly wing (`cases/hoverfly.toml` geometry, Re = {Re:.0f}) revolving about",
        "the vertical axis through its root, started from rest, the r2 section reaching unit",
        f"speed (`flapcfd.wing.kinematics.RevolvingWing`); grid level {level}. Coefficients of one",
        "wing on ½ρU²S with U the speed at r2, averaged over the steps after "
        f"{points[0].window:g} chords",
        f"of travel up to {points[0].distance[-1]:.1f} chords. The reference columns are the",
        "revolving-wing fit of Dickinson, Lehmann & Sane (1999; Drosophila model wing,",
        "Re ≈ 100–200), a comparison of trend, not a like-for-like case.",
        "",
        "| α (deg) | C_L | C_D | C_L/C_D | C_L fit | C_D fit |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        figs,
        "",
        _written_by(prod),
    ])


# -- docs/validation.md ---------------------------------------------------------

_HEADER = """# Validation

Produced by `python -m tools.validation` (see `tools/validation.py`; the
numbers of each section are kept in `docs/data/`, and `--from-json`
renders a section again from them without rerunning its study);
each study below rewrites only its own section, between its BEGIN and END
markers.  Numbers are what the solver gave on the machine named in each
section; nothing here is estimated or copied from the papers except the
reference values, which are labelled.
"""


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers separated by commas") \
            from None


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def main(argv: list[str] | None = None) -> int:
    """``python -m tools.validation {hover,revolving} ...``."""
    p = argparse.ArgumentParser(prog="python -m tools.validation",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--case", default=str(ROOT / "cases" / "hoverfly.toml"), help="case file")
    p.add_argument("--workdir", default="results/validation", help="folder of the run files")
    p.add_argument("--doc", default=str(ROOT / "docs" / "validation.md"),
                   help="Markdown file to update")
    p.add_argument("--figures", default=str(ROOT / "docs" / "figures"), help="PNG folder")
    p.add_argument("--fresh", action="store_true", help="rerun even if a run file exists")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--from-json", action="store_true",
                   help="render the section and its figures again from the numbers kept in "
                   "docs/data/ (no runs)")
    sub = p.add_subparsers(dest="study", required=True)
    h = sub.add_parser("hover", help="hoverfly at the published equilibrium on several levels")
    h.add_argument("--levels", type=_names, default=["smoke", "coarse", "medium"])
    h.add_argument("--cycles", type=int, help="exactly this many cycles (default: until "
                   "periodic within the case's min/max_cycles)")
    h.add_argument("--max-cycles", type=int, help="override cfd.max_cycles")
    r = sub.add_parser("revolving", help="revolving wing at constant angle of attack")
    r.add_argument("--alphas", type=_floats, default=[10, 20, 30, 40, 50, 60],
                   help="angles of attack, degrees")
    r.add_argument("--level", default="coarse")
    r.add_argument("--cycles", type=int, default=1, help="run length in units of tau_c")
    r.add_argument("--ramp-time", type=float, default=1.0, help="start-up time, c/U")
    r.add_argument("--window", type=float, default=4.0,
                   help="average after this many chords of travel")
    args = p.parse_args(argv)

    case = load_case(args.case)
    progress = None if args.quiet else partial(print, flush=True)
    workdir, figdir, doc = Path(args.workdir), Path(args.figures), Path(args.doc)
    command = "python -m tools.validation " + " ".join(argv if argv is not None
                                                         else sys.argv[1:])
    section = "hover" if args.study == "hover" else f"revolving-{args.level}"
    if args.from_json:
        data = markdown.section_data(doc, section)
    elif args.study == "hover":
        workdir.mkdir(parents=True, exist_ok=True)
        if args.max_cycles:
            case = case.with_values(cfd={"max_cycles": args.max_cycles})
        runs = hover_study(case, args.levels, workdir, args.cycles, progress, args.fresh)
        data = hover_data(runs, case.ref.W_plus, produced(command))
    else:
        workdir.mkdir(parents=True, exist_ok=True)
        alphas = [math.radians(a) for a in args.alphas]
        points = revolving_study(case, alphas, args.level, workdir, args.cycles,
                                 args.ramp_time, args.window, progress, args.fresh)
        data = revolving_data(points, case.ref.Re, args.level, produced(command))
    if args.study == "hover":
        runs = hover_runs(data)
        figs = _plot_hover(runs, data["W_plus"], figdir)
        text = hover_markdown(runs, data["W_plus"], figs, data["produced"], doc.parent)
    else:
        points = revolving_points(data)
        figs = _plot_revolving(points, data["level"], figdir)
        text = revolving_markdown(points, data["Re"], data["level"], figs, data["produced"],
                                  doc.parent)
    markdown.write_section(doc, section, text, data, _HEADER)
    print(f"updated {doc} and " + ", ".join(str(f) for f in figs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
