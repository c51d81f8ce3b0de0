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
The numbers the section and its figure are drawn from (:func:`comparison_data`)
are kept beside the page in ``docs/data/<page>.<section>.json``
(:func:`tools.markdown.write_section`), so

    python -m tools.qs_compare --from-json [--doc docs/quasi-steady.md] [--figure ...]

renders the section and the figure again (:func:`comparison_markdown`) without
the two results files, which are large and not committed.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from flapcfd.case import case_from_text
from tools import markdown

from derivs.problem import CONTROL_NAMES, EvalPoint, STABILITY_NAMES
from derivs.aero_qs import QuasiSteadyAero
from derivs.report import md_table, reference_label, published_set_for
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

__all__ = ["comparison_section", "comparison_data", "comparison_markdown", "main"]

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


def _cycle_data(run) -> dict[str, Any]:
    """The last cycle of a run (:func:`_last_cycle`) and its cycle means, as
    plain numbers."""
    t, CV, CH, CM = _last_cycle(run)
    return {"t": t, "CV": CV, "CH": CH, "CM": CM, "cycles": len(run.cycle_CV),
            "periodic": bool(run.periodic),
            "mean": {c: float(getattr(run, "cycle_" + c)[-1]) for c in ("CV", "CH", "CM")}}


def _plot(cfd: dict[str, Any], qs: dict[str, Any], label: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.0), sharex=True)
    for run, style, name in ((cfd, "-", label), (qs, "--", "quasi-steady")):
        for ax, c in zip(axes, ("CV", "CH", "CM")):
            ax.plot(np.asarray(run["t"], dtype=float), np.asarray(run[c], dtype=float),
                    style, label=name)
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


def _values(dset) -> dict[str, Any]:
    return {"stability": dict(dset.stability),
            "control": None if dset.control is None else dict(dset.control)}


def comparison_data(qs_path: str | Path, cfd_path: str | Path, *,
                    published: str | Path | None = None) -> dict[str, Any]:
    """Everything the comparison section and its figure show, as plain
    numbers and strings (JSON-able), for :func:`comparison_markdown` and
    :func:`tools.markdown.write_section`: the last cycle (phase, C_V, C_H,
    C_M) and cycle means of the CFD run at the case's point and of the
    quasi-steady model there, the case's kinematics and weight, the two
    equilibria (degrees), the two derivative sets and the published values,
    the two analyses' eigenvalues, and the files' names and models.

    Parameters
    ----------
    qs_path
        Results file of ``derivs run --aero quasi-steady``.
    cfd_path
        Results file of the same case with another model (the CFD).
    published
        Published derivative set; default the case's by
        :func:`derivs.report.published_set_for` (none found: no published
        column values).

    Raises
    ------
    ValueError
        A file is not a finished run, the first is not the quasi-steady
        model, the second is, or the CFD file holds no run at the case's
        point.
    """
    qs_path, cfd_path = Path(qs_path), Path(cfd_path)
    qs, cfd = _read(qs_path), _read(cfd_path)
    if qs["model"] != "quasi-steady":
        raise ValueError(f"{qs_path}: aerodynamic model {qs['model']!r}, expected "
                         "'quasi-steady'")
    if cfd["model"] == "quasi-steady":
        raise ValueError(f"{cfd_path}: also the quasi-steady model; give a CFD results file")
    case = cfd["case"]
    if published is None:
        published = published_set_for(cfd["case_source"], case.name)
    pub = load_derivative_set(published) if published is not None else None

    point = EvalPoint.from_case(case)
    run = _cfd_run_at(cfd_path, point)
    qrun = QuasiSteadyAero(case).evaluate(point)
    kin = case["kinematics"]
    return {
        "qs_path": str(qs_path), "cfd_path": str(cfd_path), "cfd_name": cfd_path.name,
        "label": reference_label(cfd_path), "case_name": case.name,
        "cfd_model": cfd["model"], "level": cfd["settings"].get("level"),
        "kinematics_deg": {n + "_deg": kin[n + "_deg"] for _, n in _ANGLES},
        "W_plus": case.ref.W_plus,
        "cfd_run": _cycle_data(run), "qs_run": _cycle_data(qrun),
        "equilibrium": {"cfd": cfd["equilibrium"], "qs": qs["equilibrium"]},
        "derivatives": {"cfd": _values(cfd["derivatives"]), "qs": _values(qs["derivatives"])},
        "published": ({**pub.stability, **(pub.control or {})} if pub is not None else {}),
        "eigenvalues": {k: [[float(z.real), float(z.imag)] for z in d["eigenvalues"]]
                        for k, d in (("cfd", cfd), ("qs", qs))},
    }


def comparison_markdown(data: dict[str, Any], *, figure: str | Path | None = None,
                        figure_link: str | None = None) -> str:
    """The Markdown section from the numbers of :func:`comparison_data` (or
    the JSON kept of them); opens no results file.  Draws ``figure`` (the
    time courses) when given, linked as ``figure_link``.

    Parameters
    ----------
    data
        What :func:`comparison_data` returned, or the same read back from JSON.
    figure
        Where to draw the PNG of the time courses; ``None``: no figure.
    figure_link
        The link to it in the section; default ``figure``.
    """
    label = data["label"]
    run, qrun = data["cfd_run"], data["qs_run"]
    level = data["level"]
    if figure is not None:
        _plot(run, qrun, label, Path(figure))

    kin = data["kinematics_deg"]
    means = []
    for name, c in (("C̄_V", "CV"), ("C̄_H", "CH"), ("C̄_M", "CM")):
        a, b = run["mean"][c], qrun["mean"][c]
        means.append([name, f"{a:+.4f}", f"{b:+.4f}", f"{b - a:+.4f}"])
    W = data["W_plus"]
    parts = [
        f"### Hover at the case's kinematics (αd {kin['alpha_d_deg']:g}°, "
        f"αu {kin['alpha_u_deg']:g}°, φ̄ {kin['phi_bar_deg']:g}°)",
        f"The {label} run is the trim's first evaluation in `{data['cfd_name']}` "
        f"({run['cycles']} cycles, periodic: {'yes' if run['periodic'] else 'no'}); "
        f"its last cycle against the quasi-steady cycle at the same point "
        f"(difference: quasi-steady − {label}).  Weight W⁺ = {W:.4f}.",
        md_table(["", label, "quasi-steady", "difference"], means),
    ]
    if figure is not None:
        parts.append(f"![C_V, C_H, C_M: CFD and quasi-steady]({figure_link or figure})")

    eq_cfd, eq_qs = data["equilibrium"]["cfd"], data["equilibrium"]["qs"]
    eq_rows = [[lab, f"{eq_cfd[n]:.3f}", f"{eq_qs[n]:.3f}",
                f"{kin[n + '_deg']:g}"] for lab, n in _ANGLES]
    parts += ["### Equilibria",
              md_table(["", label, "quasi-steady", "case file (published)"], eq_rows)]

    cv, qv = data["derivatives"]["cfd"], data["derivatives"]["qs"]
    pvals = data["published"]
    cvals = {**cv["stability"], **(cv["control"] or {})}
    qvals = {**qv["stability"], **(qv["control"] or {})}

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
              "Stability derivatives (non-dimensional):", md_table(head, rows(STABILITY_NAMES))]
    if cv["control"] is not None and qv["control"] is not None:
        parts += ["Control derivatives (per rad):", md_table(head, rows(CONTROL_NAMES))]

    def eig(lams):
        return ", ".join(f"{z.real:+.4f}" + (f" {z.imag:+.4f}i" if z.imag else "")
                         for z in sorted((complex(*z) for z in lams),
                                         key=lambda z: (-z.real, -z.imag)))

    parts += ["### Eigenvalues (per wing beat)",
              f"- {label}: {eig(data['eigenvalues']['cfd'])}\n"
              f"- quasi-steady: {eig(data['eigenvalues']['qs'])}"]
    parts.append(f"Written by `python -m tools.qs_compare {data['qs_path']} {data['cfd_path']}` "
                 f"(files of `derivs run` on the {data['case_name']} case with "
                 f"`--aero quasi-steady` and `--aero {data['cfd_model']}"
                 + (f" --level {level}`)." if level else "`)."))
    return "\n\n".join(parts)


def comparison_section(qs_path: str | Path, cfd_path: str | Path, *,
                       figure: str | Path | None = None, figure_link: str | None = None,
                       published: str | Path | None = None) -> str:
    """The Markdown section comparing the two results files (see module doc):
    :func:`comparison_markdown` of :func:`comparison_data`.  Draws ``figure``
    when given, linked as ``figure_link``.  'difference' is quasi-steady
    minus the other model, 'ratio' quasi-steady over it."""
    return comparison_markdown(comparison_data(qs_path, cfd_path, published=published),
                               figure=figure, figure_link=figure_link)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module doc); returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m tools.qs_compare",
                                description=__doc__.splitlines()[0])
    p.add_argument("qs", nargs="?", default=None,
                   help="results file of derivs run --aero quasi-steady (not with --from-json)")
    p.add_argument("cfd", nargs="?", default=None,
                   help="results file of derivs run --aero cfd, same case (not with --from-json)")
    p.add_argument("--doc", default="docs/quasi-steady.md", help="document to write into")
    p.add_argument("--section", default="qs-vs-cfd", help="marker name of the section")
    p.add_argument("--figure", default="docs/figures/qs-vs-cfd-hover.png",
                   help="PNG of the time courses ('' for none)")
    p.add_argument("--published", default=None, help="published derivative set "
                   "(not with --from-json)")
    p.add_argument("--from-json", action="store_true",
                   help="render the section and the figure again from the numbers kept in "
                   "<doc folder>/data/<doc>.<section>.json (no results files)")
    args = p.parse_args(argv)
    given = [name for name, v in (("QS", args.qs), ("CFD", args.cfd),
                                  ("--published", args.published)) if v is not None]
    if args.from_json and given:
        p.error(f"--from-json renders from the numbers kept in "
                f"{markdown.data_path(args.doc, args.section)}; drop {', '.join(given)}")
    if not args.from_json and (args.qs is None or args.cfd is None):
        p.error("give the two results files QS and CFD, or --from-json to render the "
                "section from its kept numbers")
    try:
        if args.from_json:
            data = markdown.section_data(args.doc, args.section)
        else:
            data = comparison_data(args.qs, args.cfd, published=args.published)
        link = (str(Path(args.figure).resolve().relative_to(Path(args.doc).resolve().parent))
                if args.figure else None)
        text = comparison_markdown(data, figure=args.figure or None, figure_link=link)
    except (OSError, ValueError, KeyError) as e:
        print(f"python -m tools.qs_compare: error: {e}", file=sys.stderr)
        return 2
    kept = markdown.write_section(args.doc, args.section, text, data)
    print(f"wrote section {args.section} of {args.doc} (numbers kept in {kept})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
