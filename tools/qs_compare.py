"""The quasi-steady model against the CFD, term by term, for ``docs/quasi-steady.md``.

    python -m tools.qs_compare QS_RESULTS CFD_RESULTS [--doc docs/quasi-steady.md]
        [--section qs-vs-cfd] [--figure docs/figures/qs-vs-cfd-hover.png]

Both files are finished ``derivs run`` results of the same case, one with
``--aero quasi-steady``, one with ``--aero cfd``.  The section holds:

* the C_V, C_H, C_M time courses at the case's own kinematics (for the
  hoverfly the published equilibrium), the CFD's last computed cycle
  beside the quasi-steady cycle at exactly the same point (the CFD run is
  the trim's first evaluation, read from the CFD file's run store), with
  their cycle means;
* the equilibria of the two models beside the case's;
* the stability and control derivatives of the two (each at its own
  equilibrium) beside the published ones;
* the eigenvalues of the two analyses.

Nothing is run except the quasi-steady model at the one point (milliseconds).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from flapcfd.case import Case, case_from_text
from tools.markdown import update_section

from derivs.problem import CONTROL_NAMES, EvalPoint, STABILITY_NAMES
from derivs.aero_qs import QuasiSteadyAero
from derivs.report import _md_table, _reference_label, published_set_for
from derivs.resultsfile import (
    holds,
    load_derivative_set,
    open_results,
    read_derivatives,
    read_equilibrium,
    read_linear,
    read_root,
    read_run,
    read_runs_header,
    run_keys,
)

__all__ = ["comparison_section", "main"]

_ANGLES = (("αd (deg)", "alpha_d"), ("αu (deg)", "alpha_u"), ("φ̄ (deg)", "phi_bar"))


def _read(path: Path) -> dict:
    """What the comparison needs from one results file."""
    with open_results(path) as f:
        eq = read_equilibrium(f)
        if eq is None or not holds(f, "derivatives"):
            raise ValueError(f"{path}: not a finished derivs run (no derivatives/equilibrium)")
        root = read_root(f)
        return {
            "case": case_from_text(root["input/case"], f"{path}:/input/case"),
            "model": root.get("aero_model", "?"),
            "case_source": root.get("case_source", ""),
            "settings": read_runs_header(f).settings,
            "derivatives": read_derivatives(f, source=f"{path}:derivatives"),
            "eigenvalues": read_linear(f).eigenvalues,
            "equilibrium": {n: math.degrees(float(eq.attrs[n])) for _, n in _ANGLES},
        }


def _cfd_run_at(path: Path, point: EvalPoint):
    with open_results(path) as f:
        key = point.key()
        if key not in run_keys(f):
            raise ValueError(f"{path}: no stored CFD run at {point.describe()} (key {key})")
        return read_run(f, key)


def _last_cycle(run):
    """Phase in [0, 1) and C_V, C_H, C_M of the last cycle of a run."""
    t = np.asarray(run.t, dtype=float)
    n = run.meta.get("steps_per_cycle") or len(t)
    t = t[-n:]
    return (t - np.floor(t[-1] - 1e-9), np.asarray(run.CV)[-n:], np.asarray(run.CH)[-n:],
            np.asarray(run.CM)[-n:])


def _plot(cfd, qs, label: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.0), sharex=True)
    for (t, *c), style, name in ((_last_cycle(cfd), "-", label),
                                 (_last_cycle(qs), "--", "quasi-steady")):
        for ax, y in zip(axes, c):
            ax.plot(t, y, style, label=name)
    for ax, name in zip(axes, ("$C_V$", "$C_H$", "$C_M$")):
        ax.set_ylabel(name)
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[-1].set_xlabel("t / T (cycle phase)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def comparison_section(qs_path: str | Path, cfd_path: str | Path, *,
                       figure: str | Path | None = None, figure_link: str | None = None,
                       published: str | Path | None = None) -> str:
    """The Markdown section comparing the two results files (see module doc);
    draws ``figure`` when given, linked as ``figure_link``.  'difference' is
    quasi-steady minus the other model, 'ratio' quasi-steady over it."""
    qs_path, cfd_path = Path(qs_path), Path(cfd_path)
    qs, cfd = _read(qs_path), _read(cfd_path)
    if qs["model"] != "quasi-steady":
        raise ValueError(f"{qs_path}: aerodynamic model {qs['model']!r}, expected "
                         "'quasi-steady'")
    if cfd["model"] == "quasi-steady":
        raise ValueError(f"{cfd_path}: also the quasi-steady model; give a CFD results file")
    case: Case = cfd["case"]
    level = cfd["settings"].get("level")
    label = _reference_label(cfd_path)
    if published is None:
        published = published_set_for(cfd["case_source"], case.name)
    pub = load_derivative_set(published) if published is not None else None

    point = EvalPoint.from_case(case)
    run = _cfd_run_at(cfd_path, point)
    qrun = QuasiSteadyAero(case).evaluate(point)
    if figure is not None:
        _plot(run, qrun, label, Path(figure))

    kin = case["kinematics"]
    means = []
    for name, c in (("C̄_V", "CV"), ("C̄_H", "CH"), ("C̄_M", "CM")):
        a, b = getattr(run, "cycle_" + c)[-1], getattr(qrun, "cycle_" + c)[-1]
        means.append([name, f"{a:+.4f}", f"{b:+.4f}", f"{b - a:+.4f}"])
    W = case.ref.W_plus
    parts = [
        f"### Hover at the case's kinematics (αd {kin['alpha_d_deg']:g}°, "
        f"αu {kin['alpha_u_deg']:g}°, φ̄ {kin['phi_bar_deg']:g}°)",
        f"The {label} run is the trim's first evaluation in `{cfd_path.name}` "
        f"({len(run.cycle_CV)} cycles, periodic: {'yes' if run.periodic else 'no'}); "
        f"its last cycle against the quasi-steady cycle at the same point "
        f"(difference: quasi-steady − {label}).  Weight W⁺ = {W:.4f}.",
        _md_table(["", label, "quasi-steady", "difference"], means),
    ]
    if figure is not None:
        parts.append(f"![C_V, C_H, C_M: CFD and quasi-steady]({figure_link or figure})")

    eq_rows = [[lab, f"{cfd['equilibrium'][n]:.3f}", f"{qs['equilibrium'][n]:.3f}",
                f"{kin[n + '_deg']:g}"] for lab, n in _ANGLES]
    parts += ["### Equilibria",
              _md_table(["", label, "quasi-steady", "case file (published)"], eq_rows)]

    cv, qv = cfd["derivatives"], qs["derivatives"]
    pvals = {**pub.stability, **(pub.control or {})} if pub is not None else {}
    cvals = {**cv.stability, **(cv.control or {})}
    qvals = {**qv.stability, **(qv.control or {})}

    def rows(names):
        out = []
        for n in names:
            p = pvals.get(n)
            out.append([f"{n}⁺", f"{cvals[n]:+.4f}", f"{qvals[n]:+.4f}",
                        f"{p:+.2f}" if p is not None else "—",
                        f"{qvals[n] / cvals[n]:.2f}" if cvals[n] != 0 else "—"])
        return out

    head = ["derivative", label, "quasi-steady", "published", "ratio"]
    parts += ["### Derivatives (each model at its own equilibrium)",
              f"Ratio: quasi-steady / {label}.",
              "Stability derivatives (non-dimensional):", _md_table(head, rows(STABILITY_NAMES))]
    if cv.control is not None and qv.control is not None:
        parts += ["Control derivatives (per rad):", _md_table(head, rows(CONTROL_NAMES))]

    def eig(lams):
        return ", ".join(f"{z.real:+.4f}" + (f" {z.imag:+.4f}i" if z.imag else "")
                         for z in sorted(lams, key=lambda z: (-z.real, -z.imag)))

    parts += ["### Eigenvalues (per wing beat)",
              f"- {label}: {eig(cfd['eigenvalues'])}\n"
              f"- quasi-steady: {eig(qs['eigenvalues'])}"]
    parts.append(f"Written by `python -m tools.qs_compare {qs_path} {cfd_path}` "
                 f"(files of `derivs run` on the {case.name} case with `--aero quasi-steady` "
                 f"and `--aero {cfd['model']}" + (f" --level {level}`)." if level else "`)."))
    return "\n\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module doc); returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m tools.qs_compare",
                                description=__doc__.splitlines()[0])
    p.add_argument("qs", help="results file of derivs run --aero quasi-steady")
    p.add_argument("cfd", help="results file of derivs run --aero cfd (same case)")
    p.add_argument("--doc", default="docs/quasi-steady.md", help="document to write into")
    p.add_argument("--section", default="qs-vs-cfd", help="marker name of the section")
    p.add_argument("--figure", default="docs/figures/qs-vs-cfd-hover.png",
                   help="PNG of the time courses ('' for none)")
    p.add_argument("--published", default=None, help="published derivative set")
    args = p.parse_args(argv)
    try:
        link = (str(Path(args.figure).resolve().relative_to(Path(args.doc).resolve().parent))
                if args.figure else None)
        text = comparison_section(args.qs, args.cfd, figure=args.figure or None,
                                  figure_link=link, published=args.published)
    except (OSError, ValueError, KeyError) as e:
        print(f"python -m tools.qs_compare: error: {e}", file=sys.stderr)
        return 2
    update_section(args.doc, args.section, text)
    print(f"wrote section {args.section} of {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
