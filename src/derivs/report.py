"""``derivs report``: a Markdown report with PNG figures from a results file.

Everything is read back from the HDF5 file (``docs/hdf5-schema.md``): the
equilibrium and its C_V, C_H, C_M time courses over the last cycle (like
Fig. 3 of the study), each series with its fits (like Figs 4–5), the
derivative tables (value ± error bar, with its parts) beside a published
set with the ratio, each derivative against the wing beats its runs took,
and the linear analysis (tables of :mod:`derivs.linear_report`, its
figures, the eigenvalues beside those of the published set and their error
bars).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from flapcfd.case import case_from_text, load_case
from flapcfd.config import ConfigError

from derivs import linear_report
from derivs.problem import CONTROL_NAMES, CONTROLS, STABILITY_NAMES, VARIABLE_INFO, VARIABLES
from derivs.derivset import DerivativeSet
from derivs.linear import LinearAnalysis, analyze
from derivs.resultsfile import (
    StoredEquilibrium,
    StoredFit,
    StoredUncertainty,
    finished,
    is_hdf5,
    load_derivative_set,
    open_results,
    read_derivatives,
    read_equilibrium,
    read_fits,
    read_linear,
    read_root,
    read_run,
    read_runs_header,
    read_series,
    read_uncertainty,
)

__all__ = ["write_report", "default_report_dir", "published_set_for", "md_table",
           "derivative_rows", "reference_label"]

_FORCE_LABELS = {"X": r"$X^+$", "Z": r"$Z^+$", "M": r"$M^+$"}


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of ``rows`` (lists of cell texts) under ``header``."""
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def default_report_dir(results: str | Path) -> Path:
    """``<results without .h5>-report/`` beside the results file."""
    results = Path(results)
    return results.with_name(results.stem + "-report")


def published_set_for(case_source: str, case_name: str) -> Path | None:
    """``<case folder>/<case name>-published-derivatives.toml`` if it exists:
    the convention by which a case's published derivatives are found.  A case
    without one that extends another (``[case] extends``) takes its base's."""
    source = Path(case_source)
    path = source.parent / f"{case_name}-published-derivatives.toml"
    if path.is_file():
        return path
    try:
        ext = load_case(source)["case"]["extends"] if source.is_file() else ""
        if not ext:
            return None
        base = source.parent / ext
        return published_set_for(str(base), load_case(base).name)
    except ConfigError:
        return None


# ---------------------------------------------------------------------------
# figures


def plot_equilibrium(t: np.ndarray, CV: np.ndarray, CH: np.ndarray, CM: np.ndarray,
                     title: str) -> Figure:
    """C_V, C_H, C_M over the last cycle of the equilibrium run (Fig. 3)."""
    last = math.ceil(float(t[-1]) - 1e-9) - 1
    sel = t > last + 1e-9
    tau = np.concatenate([[0.0], t[sel] - last])
    fig = linear_report.figure(figsize=(6.4, 7.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, y, label in zip(axes, (CV, CH, CM), (r"$C_V$", r"$C_H$", r"$C_M$")):
        ys = np.concatenate([[y[sel][-1]], y[sel]])  # periodic: the cycle's end value at 0
        ax.plot(tau, ys, "k-")
        ax.axhline(float(np.mean(y[sel])), color="0.5", ls="--", lw=0.8, label="cycle mean")
        ax.axvspan(0.0, 0.5, color="0.93", zorder=0)
        ax.set_ylabel(label)
    axes[0].legend(fontsize="small")
    axes[0].text(0.25, 1.02, "downstroke", transform=axes[0].get_xaxis_transform(),
                 ha="center", fontsize="small")
    axes[0].text(0.75, 1.02, "upstroke", transform=axes[0].get_xaxis_transform(),
                 ha="center", fontsize="small")
    axes[-1].set_xlabel(r"$t/t_w$ (last cycle)")
    axes[-1].set_xlim(0.0, 1.0)
    fig.suptitle(title)
    return fig


def plot_series(variables: list[str], series: dict[str, dict[str, np.ndarray]],
                coefficients: dict[str, dict[str, np.ndarray]], title: str) -> Figure:
    """X⁺, Z⁺, M⁺ of each series (one row per variable) against the varied
    quantity: the runs, the equilibrium and the fitted polynomials (Figs 4–5)."""
    fig = linear_report.figure(figsize=(9.6, 2.6 * len(variables) + 0.4), layout="constrained")
    axes = fig.subplots(len(variables), 3, squeeze=False)
    for row, var in zip(axes, variables):
        label, unit = VARIABLE_INFO[var]
        scale = 180.0 / math.pi if var in CONTROLS else 1.0
        xunit = "deg" if var in CONTROLS else unit
        offsets = series[var]["offset"]
        xs = np.linspace(offsets.min(), offsets.max(), 101)
        i0 = int(np.argmin(np.abs(offsets)))
        for ax, f in zip(row, ("X", "Z", "M")):
            c = coefficients[var][f]
            ax.plot(xs * scale, np.polynomial.polynomial.polyval(xs, c), "k-", lw=1,
                    label=f"fit, order {len(c) - 1}")
            ax.plot(offsets * scale, series[var][f], "o", mfc="none", mec="C0", label="runs")
            ax.plot([0.0], [series[var][f][i0]], "s", color="C3", ms=5, label="equilibrium")
            ax.set_xlabel(f"{label} ({xunit})")
            ax.set_ylabel(_FORCE_LABELS[f])
    axes[0, 0].legend(fontsize="x-small")
    fig.suptitle(title)
    return fig


def plot_beats(names: tuple[str, ...], u: StoredUncertainty, values: dict[str, float],
               published: dict[str, float] | None, title: str,
               label: str = "published") -> Figure:
    """Each derivative recomputed from each beat's means against the beat
    (one panel per derivative, rows X⁺, Z⁺, M⁺): the final value with its
    error bar as a band, and the published value where known."""
    wrt = list(dict.fromkeys(n[1:] for n in names))
    cols = len(wrt)
    fig = linear_report.figure(figsize=(2.5 * cols + 0.6, 7.2), layout="constrained")
    axes = fig.subplots(3, cols, squeeze=False, sharex=True)
    for name in names:
        row = "XZM".index(name[0])
        ax = axes[row, wrt.index(name[1:])]
        hist = u.by_beat[name]
        beats = np.arange(1, hist.size + 1)
        ax.plot(beats, hist, "o-", color="C0", ms=3, lw=1, label="from each beat's means")
        v, e = values[name], u.total[name]
        ax.axhline(v, color="k", lw=0.8, label="derivative")
        if math.isfinite(e):
            ax.axhspan(v - e, v + e, color="0.85", zorder=0, label="± error bar")
        p = None if published is None else published.get(name)
        if p is not None:
            ax.axhline(p, color="C3", ls="--", lw=1, label=label)
        ax.set_title(f"${name[0]}_{{{name[1:]}}}^+$", fontsize="medium")
        if row == 2:
            ax.set_xlabel("wing beat")
    axes[0, 0].legend(fontsize="xx-small")
    fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------------
# sections


def _ratio(value: float, published: float) -> str:
    return "—" if published == 0.0 else f"{value / published:.3f}"


def _err(v: float) -> str:
    return "—" if math.isnan(v) else ("∞" if math.isinf(v) else f"{v:.2e}")


def derivative_rows(names: tuple[str, ...], values: dict[str, float],
                     fits: dict[str, StoredFit],
                     published: dict[str, float] | None,
                     uncertainty: StoredUncertainty | None = None) -> list[list[str]]:
    """Table rows (name, value, fit RMS, standard error, published, ratio) of
    the derivatives ``names``; with ``uncertainty``: name, value ± error
    bar, its parts (beat convergence, fit, and the level change when one was
    compared), fit RMS, published, ratio."""
    rows = []
    for n in names:
        se = fits[n].stderr
        if uncertainty is None:
            row = [f"{n}⁺", f"{values[n]:+.4f}", f"{fits[n].residual_rms:.2e}", _err(se)]
        else:
            tot = uncertainty.total[n]
            value = f"{values[n]:+.4f}" + ("" if math.isnan(tot) else
                                           " ± ∞" if math.isinf(tot) else f" ± {tot:.4f}")
            parts = [_err(uncertainty.parts["beats"][n]), _err(uncertainty.parts["fit"][n])]
            if uncertainty.compare:
                parts.append(_err(uncertainty.parts["level"][n]))
            row = [f"{n}⁺", value, *parts, f"{fits[n].residual_rms:.2e}"]
        if published is not None:
            p = published.get(n)
            row += ["—", "—"] if p is None else [f"{p:+.2f}", _ratio(values[n], p)]
        rows.append(row)
    return rows


def _equilibrium_section(eq: StoredEquilibrium, case_kin: dict, fig_name: str | None) -> str:
    a = eq.attrs
    res = eq.residual
    tol = eq.tolerance
    inputs, hres = eq.inputs, eq.history_residual
    rows = [[label, f"{math.degrees(a[name]):.3f}", f"{case_kin[name + '_deg']:g}",
             f"{math.degrees(start):.3f}"]
            for label, name, start in zip(("αd (deg)", "αu (deg)", "φ̄ (deg)"),
                                          ("alpha_d", "alpha_u", "phi_bar"), inputs[0])]
    # equilibria written before trims recorded their start began at the case
    start_from = eq.start_from or "case"
    hist = [[str(int(it)), role, f"{math.degrees(p[0]):.4f}", f"{math.degrees(p[1]):.4f}",
             f"{math.degrees(p[2]):.4f}", *(f"{r:+.2e}" for r in rr)]
            for it, role, p, rr in zip(eq.iteration, eq.role, inputs, hres)]
    state = "converged" if eq.converged else "**not converged**"
    figure = ([f"![C_V, C_H, C_M over the last cycle at equilibrium]({fig_name})"]
              if fig_name else [])
    return "\n\n".join([
        "## Equilibrium",
        md_table(["", "this run", "case file", f"start of the trim ({start_from})"], rows),
        f"Residuals X̄⁺ = {res[0]:+.2e}, Z̄⁺ + W⁺ = {res[1]:+.2e}, M̄⁺ = {res[2]:+.2e} "
        f"(tolerance {tol:g}, W⁺ = {eq.W_plus:.4f}); {state} after "
        f"{eq.iterations} {eq.method} step(s), {len(hist)} evaluation(s).",
        "Trim history:",
        md_table(["iteration", "role", "αd (deg)", "αu (deg)", "φ̄ (deg)", "X̄⁺", "Z̄⁺ + W⁺",
                   "M̄⁺"], hist),
        *figure,
    ])


def reference_label(published: str | Path | None) -> str:
    """How the tables name the set compared with: "published" for a
    derivative-set file, the aerodynamic model's name (e.g. "cfd (level
    smoke)") for another results file."""
    if published is None or not is_hdf5(published):
        return "published"
    with open_results(published, strict=False) as f:
        model = read_root(f).get("aero_model", "other run")
        header = read_runs_header(f)
    settings = header.settings if header is not None else {}
    return f"{model} (level {settings['level']})" if settings.get("level") else model


def _mode_errors_section(analysis: LinearAnalysis, u: StoredUncertainty) -> str:
    """The modes with their error bars (from the derivatives' error bars)."""
    rows = []
    for mode, m in zip(analysis.modes, u.modes):
        z = mode.eigenvalue

        def pm(v: float | None, e: float) -> str:
            return "—" if v is None else f"{v:.2f} ± {_err(e)}"

        rows.append([str(mode.index), mode.kind,
                     f"{z.real:+.4f} ± {_err(m['error_real'])}",
                     f"{z.imag:+.4f} ± {_err(m['error_imag'])}",
                     pm(mode.period, m["period_error"]),
                     pm(mode.time_to_double, m["time_to_double_error"]),
                     pm(mode.time_to_half, m["time_to_half_error"]),
                     "**yes**" if m["stability_uncertain"] else "no"])
    return md_table(["mode", "kind", "Re λ (1/wing beat)", "Im λ (1/wing beat)",
                     "period (wing beats)", "time to double", "time to half",
                     "stability uncertain"], rows)


def _eigen_section(analysis: LinearAnalysis, published: LinearAnalysis | None,
                   label: str = "published") -> str:
    lam = analysis.eigenvalues
    if published is None:
        rows = [[f"{z.real:+.4f} {z.imag:+.4f}i"] for z in lam]
        return md_table(["eigenvalue (1/wing beat)"], rows)
    ref = list(published.eigenvalues)
    rows = []
    for z in lam:  # pair each eigenvalue with the nearest published one
        j = int(np.argmin([abs(z - p) for p in ref]))
        p = ref.pop(j)
        rows.append([f"{z.real:+.4f} {z.imag:+.4f}i", f"{p.real:+.4f} {p.imag:+.4f}i"])
    return md_table(["this run (1/wing beat)", f"from the {label} derivatives"], rows)


# ---------------------------------------------------------------------------
# the report


def write_report(results: str | Path, out: str | Path | None = None,
                 published: str | Path | None = None, figures: bool = True) -> Path:
    """Write ``report.md`` and its PNG figures for a results file.

    Parameters
    ----------
    results
        A results file written by ``derivs run``.
    out
        Folder for the report (created); default :func:`default_report_dir`.
    published
        A derivative set (TOML or results file) to compare with; default
        the case's by the :func:`published_set_for` convention, if any.
    figures
        Write the PNG figures (False: tables only, much faster).

    Returns
    -------
    Path
        The Markdown file.
    """
    results = Path(results)
    folder = Path(out) if out is not None else default_report_dir(results)
    with open_results(results) as f:
        if not finished(f):
            raise ConfigError(f"{results}: not a finished derivs results file "
                              "(no linear/ group; run derivs run to the end first)")
        root = read_root(f)
        case = case_from_text(root["input/case"], f"{results}:/input/case")
        case_source = root.get("case_source", "")
        if published is None and case_source:
            published = published_set_for(case_source, case.name)
        pub: DerivativeSet | None = load_derivative_set(published) if published else None
        ref_label = reference_label(published)
        folder.mkdir(parents=True, exist_ok=True)
        dset = read_derivatives(f, source=f"{results}:derivatives")
        analysis = read_linear(f)
        model = root.get("aero_model", "?")
        runs = read_runs_header(f)
        settings = runs.settings
        n_runs = runs.count
        eq = read_equilibrium(f)
        series = read_series(f)
        fits = read_fits(f)
        unc = read_uncertainty(f)
        run = read_run(f, eq.key) if figures else None

    if run is not None:
        plot_equilibrium(run.t, run.CV, run.CH, run.CM,
                         f"{case.name} at equilibrium ({model})").savefig(
            folder / "equilibrium.png", dpi=110)
    parts = [
        f"# Stability and control derivatives: {case.name}",
        f"Results file `{results}`, written by derivs {root.get('derivs_version')} "
        f"(flapcfd {root.get('creator_version')}) on "
        f"{root.get('created')}. Aerodynamic model **{model}**"
        + (f", grid level `{settings['level']}`" if "level" in settings else "")
        + f"; {n_runs} stored evaluation(s).",
    ]
    if runs.description:
        parts.append(f"*Aerodynamic model: {runs.description}.*")
    parts.append(_equilibrium_section(eq, case["kinematics"],
                                      "equilibrium.png" if figures else None))

    parts.append("## Series and fits")
    data: dict[str, dict[str, np.ndarray]] = {}
    coeffs: dict[str, dict[str, np.ndarray]] = {}
    for var in (v for v in VARIABLES if v in series):
        g = series[var]
        data[var] = {"offset": g.offset, "X": g.X, "Z": g.Z, "M": g.M}
        coeffs[var] = {fits[n].force: fits[n].coefficients
                       for n in (*STABILITY_NAMES, *CONTROL_NAMES)
                       if fits[n].series == var}
        label, unit = VARIABLE_INFO[var]
        scale, shown = (180.0 / math.pi, "deg") if var in CONTROLS else (1.0, unit)
        parts.append(f"{label} ({shown}) at " + ", ".join(
            f"{v * scale:+g}" for v in data[var]["offset"]) + ".")
    if figures:
        for kind, group in (("stability", VARIABLES[:3]), ("control", VARIABLES[3:])):
            png = f"series_{kind}.png"
            plot_series(list(group), data, coeffs,
                        f"{case.name}: {kind} series ({model})").savefig(folder / png,
                                                                         dpi=110)
            parts.append(f"![{kind} series and fits]({png})")

    pvals = None
    if pub is not None:
        pvals = {**pub.stability, **(pub.control or {})}
        parts.append(f"## Derivatives\n\nCompared with the {ref_label} values: "
                     f"`{pub.source}` ({pub.description}). Ratio = this run / {ref_label} "
                     "(— where that value is 0).")
    else:
        parts.append("## Derivatives\n\nNo published set to compare with (give one with "
                     "`derivs report RESULTS --published FILE`, a derivative set such as "
                     "cases/hoverfly-published-derivatives.toml).")
    if unc is None:
        head = ["derivative", "this run", "fit residual (RMS)", "std. error"]
    else:
        head = ["derivative", "this run ± error", "beat convergence", "fit std. error",
                *(["level change"] if unc.compare else []), "fit residual (RMS)"]
        cmp_text = (f" and the change from `{unc.compare}` ({unc.compare_name})"
                    if unc.compare else "")
        parts.append("Each error bar combines (" + unc.combination + ") the beat "
                     "convergence (how well the runs' periodic limits are known), the fit's "
                     "standard error of the slope (— for a 3-point central difference)"
                     + cmp_text + "; docs/pipeline.md, 'Error bars'.")
    if pvals is not None:
        head += [ref_label, "ratio"]
    parts.append("Stability derivatives (non-dimensional):\n\n"
                 + md_table(head, derivative_rows(STABILITY_NAMES, dset.stability, fits,
                                                    pvals, unc)))
    parts.append("Control derivatives (per rad):\n\n"
                 + md_table(head, derivative_rows(CONTROL_NAMES, dset.control or {}, fits,
                                                    pvals, unc)))
    if unc is not None and figures:
        values = {**dset.stability, **(dset.control or {})}
        for kind, names in (("stability", STABILITY_NAMES), ("control", CONTROL_NAMES)):
            png = f"beats_{kind}.png"
            plot_beats(names, unc, values, pvals,
                       f"{case.name}: {kind} derivatives by wing beat ({model})",
                       ref_label).savefig(folder / png, dpi=110)
            parts.append(f"![{kind} derivatives against the wing beats of their runs]({png})")

    pub_analysis = analyze(pub, analysis.settings) if pub is not None else None
    figs = linear_report.write_figures(analysis, folder) if figures else []
    parts += [
        "## Linear analysis",
        "Eigenvalues:\n\n" + _eigen_section(analysis, pub_analysis, ref_label),
        *([] if unc is None or not unc.modes else [
            "Modes with error bars (each stability derivative moved by ± its error bar, the "
            "changes summed in squares):\n\n" + _mode_errors_section(analysis, unc)]),
        *(f"```\n{s}\n```" for s in (
            linear_report.matrices_section(analysis),
            linear_report.modes_section(analysis),
            linear_report.eigenvectors_section(analysis),
            linear_report.modal_section(analysis),
            linear_report.controllability_section(analysis),
            linear_report.designs_section(analysis),
        )),
        *(f"![{p.stem}]({p.name})" for p in figs),
    ]
    if analysis.notes:
        parts.append("Notes:\n\n" + "\n".join(f"- {n}" for n in analysis.notes))
    path = folder / "report.md"
    path.write_text("\n\n".join(parts) + "\n")
    return path
