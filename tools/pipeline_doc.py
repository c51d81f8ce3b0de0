"""A section of ``docs/validation.md`` from a finished ``derivs run``.

Everything in the section is read back from the results file (equilibrium,
derivatives with their fits, the linear analysis, the stored runs) or given
on the command line as measured outside it (the wall time of the whole job,
samples of the machine's load): nothing is typed in by hand.  The published
numbers it sets beside the results come from the published derivative set
(``cases/hoverfly-published-derivatives.toml``) and docs/method.md §8.

    python -m tools.pipeline_doc results/hoverfly-cfd-smoke.h5 \\
        --doc docs/validation.md --section pipeline-smoke \\
        --command "make run" --wall-s 812 --load-samples load.txt --commit 30a6e4f

The section replaces the text between ``<!-- BEGIN <section> -->`` and
``<!-- END <section> -->`` in the document (appended when the markers are
missing), the convention of :mod:`tools.validation`.  The numbers it is
rendered from (:func:`pipeline_data`) are kept beside the page in
``docs/data/<page>.<section>.json`` (:func:`tools.markdown.write_section`), so

    python -m tools.pipeline_doc --from-json --doc docs/validation.md --section pipeline-smoke

renders the section again (:func:`pipeline_markdown`) without the results
file, which is large and not committed.

**Error bars** (:mod:`derivs.uncertainty`, read back by
:func:`derivs.resultsfile.read_uncertainty`; docs/pipeline.md, "Error
bars").  The derivative tables have the columns

- *derivative*; *this run ± error*: the value and its error bar, the root
  sum of squares of the parts present;
- *published* and *ratio* (this run / published, — where published is 0);
- *beats*: the beat-convergence part (how well the runs' periodic limits
  are known); *fit*: the fit's standard error of the slope (— for a
  3-point central difference, which leaves it out; it is the former
  *std. error* column, not shown twice); *level*: |D − D_other| against
  another grid level, only where there is one;
- *beats < 3 %*: yes where the beat part is below 3 % of |D|, or below
  0.01 where |D| < 0.3 (:func:`beats_converged`; docs/pipeline.md, "The
  response tolerances"), **no** where not, — without a beat part;
- *fit residual (RMS)*, then a column per compared file (``--compare FILE
  LABEL``) and, with one, the *difference* this run minus it.

One line under the tables counts the derivatives that meet the criterion
and lists those that do not with their value, beat part and limit.  The
mode table gives this run's eigenvalue as *Re λ* and *Im λ* with their
error bars and, in *kind*, the period and the time to double or halve with
theirs (marked *stability uncertain* where the error of Re λ reaches
across zero).

The ``level`` part is the one stored in the results file (``derivs run
--compare OTHER``); for a file run without it, ``--level-compare OTHER``
(another level's results file or a derivative set) gives it here, and the
error bars and the modes' are combined again with it
(:func:`derivs.uncertainty.level_part`, :func:`~derivs.uncertainty.totals`,
:func:`~derivs.uncertainty.mode_uncertainty`).  The section names the file
the level part came from.  A results file without error bars (no
``uncertainty/`` group) renders the tables without them (value, published,
ratio, fit residual, std. error) and says that it carries none.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flapcfd.case import case_from_text
from tools import markdown

from derivs.problem import CONTROL_NAMES, CONTROLS, STABILITY_NAMES, VARIABLES
from derivs.linear import analyze
from derivs.resultsfile import (
    load_derivative_set,
    open_results,
    read_derivatives,
    read_equilibrium,
    read_fits,
    read_linear,
    read_root,
    read_run,
    read_run_index,
    read_runs_header,
    read_series,
    read_uncertainty,
    StoredFit,
    StoredUncertainty,
)
from derivs.pipeline import START_TEXT
from derivs.report import derivative_rows, md_table, published_set_for
from derivs.uncertainty import DERIVATIVE_NAMES, PARTS, level_part, mode_uncertainty, totals

__all__ = ["PUBLISHED_EQUILIBRIUM_DEG", "BEATS_RELATIVE", "BEATS_ABSOLUTE", "BEATS_SMALL",
           "beats_limit", "beats_converged", "pipeline_section", "pipeline_data",
           "pipeline_markdown", "load_summary", "pipeline_elapsed", "main"]

#: The published hoverfly equilibrium (docs/method.md §8): αd, αu, φ̄ in degrees.
PUBLISHED_EQUILIBRIUM_DEG = {"alpha_d": 33.0, "alpha_u": 33.0, "phi_bar": 2.4}

#: The beat-convergence criterion (docs/pipeline.md, "The response
#: tolerances"): a derivative's ``beats`` part below ``BEATS_RELATIVE`` of
#: |D|, or below ``BEATS_ABSOLUTE`` where |D| < ``BEATS_SMALL``.
BEATS_RELATIVE = 0.03
BEATS_ABSOLUTE = 0.01
BEATS_SMALL = 0.3


def beats_limit(value: float) -> float:
    """The largest ``beats`` part the criterion accepts for a derivative of
    ``value`` (the criterion is ``beats`` below it)."""
    return BEATS_ABSOLUTE if abs(value) < BEATS_SMALL else BEATS_RELATIVE * abs(value)


def beats_converged(value: float, beats: float | None) -> bool | None:
    """Whether a derivative's beat-convergence part ``beats`` meets the
    criterion (:data:`BEATS_RELATIVE`): ``None`` where it has none (``nan``
    or ``None``), ``False`` for an infinite one."""
    if beats is None or math.isnan(beats):
        return None
    return bool(beats < beats_limit(value))


def load_summary(path: str | Path) -> str:
    """The 1-minute load averages in a file of ``uptime`` lines, as
    ``min–max (mean m, n samples)``."""
    values = [float(m.group(1)) for line in Path(path).read_text().splitlines()
              if (m := re.search(r"load average:\s*([0-9.]+)", line))]
    if not values:
        raise ValueError(f"{path}: no 'load average:' lines")
    return (f"{min(values):.2f}–{max(values):.2f} (mean {np.mean(values):.2f}, "
            f"{len(values)} samples)")


def _relative(path: str) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def pipeline_elapsed(log: str | Path) -> float:
    """The pipeline's own elapsed time in seconds: the last ``elapsed
    H:MM:SS`` of the ``[derivs]`` progress lines in a log of ``derivs run``."""
    found = None
    for line in Path(log).read_text(errors="replace").splitlines():
        m = re.match(r"\[derivs\] .*elapsed (\d+):(\d\d):(\d\d)", line)
        if m:
            h, mi, se = (int(x) for x in m.groups())
            found = 3600 * h + 60 * mi + se
    if found is None:
        raise ValueError(f"{log}: no '[derivs] ... elapsed H:MM:SS' line")
    return float(found)


def _z(z: complex) -> str:
    return f"{z.real:+.4f}" if z.imag == 0 else f"{z.real:+.4f} {z.imag:+.4f}i"


def _opt(v: float | None) -> str:
    return "—" if v is None else f"{v:.1f}"


def _mode_data(modes) -> list[dict[str, Any]]:
    """What the mode table shows of each mode (in the analysis's order), as
    plain numbers; :func:`_modes` turns it back."""
    def opt(v: float | None) -> float | None:
        return None if v is None else float(v)

    return [{"index": int(m.index),
             "eigenvalue": [float(m.eigenvalue.real), float(m.eigenvalue.imag)],
             "kind": str(m.kind), "stable": bool(m.stable), "period": opt(m.period),
             "time_to_double": opt(m.time_to_double), "time_to_half": opt(m.time_to_half)}
            for m in modes]


@dataclass(frozen=True)
class _Mode:
    """A mode as far as the mode table uses it (the fields of
    :class:`derivs.linear.modes.Mode` of the same names)."""

    index: int
    eigenvalue: complex
    kind: str
    stable: bool
    period: float | None
    time_to_double: float | None
    time_to_half: float | None


def _modes(data: list[dict[str, Any]]) -> list[_Mode]:
    return [_Mode(**{**m, "eigenvalue": complex(*m["eigenvalue"])}) for m in data]


def _pm(value: float, error: float | None, fmt: str) -> str:
    """``value ± error`` (``± —`` where the error is not known, ``± ∞``
    where it is not bounded)."""
    e = _number(error)
    if math.isnan(e) or math.isinf(e):
        shown = "—" if math.isnan(e) else "∞"
    else:
        shown = format(e, fmt.lstrip("+"))
        if e > 0 and float(shown) == 0:  # below the value's last digit: one figure
            shown = f"{e:.1g}"
    return f"{format(value, fmt)} ± {shown}"


def _mode_rows(modes: list[_Mode], published: list[_Mode],
               others: tuple[list[_Mode], ...] = (),
               errors: dict[int, dict[str, Any]] | None = None) -> list[list[str]]:
    """Each mode of ``modes`` beside the nearest one of ``published``
    (eigenvalue and kind) and the nearest eigenvalue of each of ``others``;
    with ``errors`` (the modes' error bars by mode number) this run's
    eigenvalue as real and imaginary parts with their error bars, and its
    period and time to double or halve with theirs."""
    def kind(m, e: dict[str, Any] | None = None) -> str:
        def t(v: float, key: str) -> str:
            return _opt(v) if e is None else _pm(v, e[key], ".2f")

        when = (f"doubles in {t(m.time_to_double, 'time_to_double_error')}"
                if m.time_to_double is not None
                else f"halves in {t(m.time_to_half, 'time_to_half_error')}")
        period = f", period {t(m.period, 'period_error')}" if m.period is not None else ""
        unsure = "; **stability uncertain**" if e is not None and e["stability_uncertain"] else ""
        return f"{m.kind}, {'stable' if m.stable else 'unstable'}; {when}{period}{unsure}"

    refs = [list(a) for a in (*others, published)]
    rows = []
    for mode in modes:  # pair each mode with the nearest one of each
        *near, pub = [ref.pop(int(np.argmin([abs(mode.eigenvalue - p.eigenvalue) for p in ref])))
                      for ref in refs]
        if errors is None:
            this = [_z(mode.eigenvalue)]
        else:
            e = errors[mode.index]
            real = mode.eigenvalue.imag == 0 and e["error_imag"] == 0  # stays on the axis
            this = [_pm(mode.eigenvalue.real, e["error_real"], "+.4f"),
                    "0" if real else _pm(mode.eigenvalue.imag, e["error_imag"], "+.4f")]
        rows.append([f"λ{mode.index}", *this,
                     kind(mode, None if errors is None else errors[mode.index]),
                     *(_z(m.eigenvalue) for m in near), _z(pub.eigenvalue), kind(pub)])
    return rows


def _finite(v: float) -> float | None:
    """A number for the JSON: ``None`` for ``nan`` (a part that does not
    apply), ``inf`` kept (an error that is not bounded)."""
    return None if math.isnan(v) else float(v)


def _number(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _uncertainty_data(u: StoredUncertainty | None, dset, level_compare: str | Path | None,
                      results: Path) -> dict[str, Any] | None:
    """The error bars the section shows, as plain numbers (``None`` for a
    part that does not apply), or ``None`` for a file without them.

    With ``level_compare`` (another level's results or derivative-set file)
    the ``level`` part is |D − D_other| against it
    (:func:`derivs.uncertainty.level_part`), the error bars are combined
    again (:func:`derivs.uncertainty.totals`) and the modes' error bars
    computed again from them (:func:`derivs.uncertainty.mode_uncertainty`).
    """
    if u is None:
        if level_compare is not None:
            raise ValueError(f"{results}: no error bars stored (no uncertainty/ group) to "
                             f"add the level part of {level_compare} to")
        return None
    parts = {p: {n: u.parts[p][n] for n in DERIVATIVE_NAMES} for p in PARTS}
    total = {n: u.total[n] for n in DERIVATIVE_NAMES}
    modes = [{k: m[k] for k in ("index", "error_real", "error_imag", "period_error",
                                "time_to_double_error", "time_to_half_error",
                                "stability_uncertain")} for m in u.modes]
    compare, compare_name, level_from = u.compare, u.compare_name, "file"
    if level_compare is not None:
        if u.compare:
            raise ValueError(f"{results}: its level part already comes from {u.compare} "
                             f"(derivs run --compare); drop the level file {level_compare}")
        other = load_derivative_set(level_compare)
        parts["level"] = level_part(dset, other)
        total = totals(parts)
        modes = [{"index": m.index, "error_real": m.error_real, "error_imag": m.error_imag,
                  "period_error": m.period_error,
                  "time_to_double_error": m.time_to_double_error,
                  "time_to_half_error": m.time_to_half_error,
                  "stability_uncertain": m.stability_uncertain}
                 for m in mode_uncertainty(dset, total)]
        compare, compare_name, level_from = str(level_compare), other.name, "tool"
    return {"total": {n: _finite(v) for n, v in total.items()},
            "parts": {p: {n: _finite(v) for n, v in d.items()} for p, d in parts.items()},
            "modes": [{k: (v if isinstance(v, (bool, int)) else _finite(v))
                       for k, v in m.items()} for m in modes],
            "combination": u.combination,
            "compare": _relative(compare) if compare else "",
            "compare_name": compare_name, "level_from": level_from}


def _equilibrium_angles(eq) -> dict[str, float]:
    return {k: float(eq.attrs[k]) for k in PUBLISHED_EQUILIBRIUM_DEG}


def pipeline_data(results: str | Path, *, title: str, command: str,
                  wall_s: float | None = None, load: str | None = None,
                  commit: str | None = None, published: str | Path | None = None,
                  note: str = "", compare: tuple[tuple[str | Path, str], ...] = (),
                  figures: tuple[str, ...] = (), pipeline_s: float | None = None,
                  level_compare: str | Path | None = None) -> dict[str, Any]:
    """Everything the section of a finished results file shows, as plain
    numbers and strings (JSON-able), for :func:`pipeline_markdown` and
    :func:`tools.markdown.write_section`.

    It holds the equilibrium (angles in radians, residuals, trim settings),
    the derivatives with their fits and error bars (``uncertainty``, ``None``
    for a file without them), the published values, the modes of this
    run (with their error bars under ``uncertainty``), of the compared files
    and of the published derivatives (analysed here with this run's
    analysis settings), the stored runs (counts, cycles,
    wall times), and the provenance: the file's creation time and numba
    version, and this machine's CPU, architecture, system and CPU count.
    Paths are kept as the section shows them (relative to the working
    folder where inside it).

    Parameters
    ----------
    results
        A results file written to the end by ``derivs run``.
    title
        The section heading.
    command
        The command that produced the file, as run.
    wall_s
        Measured wall time of the whole job, seconds.
    load
        The machine's load during the job, as text (:func:`load_summary`).
    commit
        The commit the job ran at.
    published
        Published derivative set; default the case's by
        :func:`derivs.report.published_set_for`.
    note
        A paragraph placed under the heading.
    compare
        Other results files, each with a column heading: their equilibrium,
        derivatives and eigenvalues are added to the tables (with one, also
        the difference of the derivatives, this run minus it).
    figures
        Image links (relative to the document) shown after the derivatives.
    pipeline_s
        The pipeline's own part of ``wall_s`` (:func:`pipeline_elapsed`).
    level_compare
        Another grid level's results file (or derivative set) for the
        ``level`` part of the error bars, where the results file carries
        none (it was run without ``derivs run --compare``); the error bars
        and the modes' are then combined again with it.  An error for a
        file that carries a level part already, or no error bars at all.
    """
    results = Path(results)
    with open_results(results) as f:
        root = read_root(f)
        case = case_from_text(root["input/case"], f"{results}:/input/case")
        if published is None:
            published = published_set_for(root.get("case_source", ""), case.name)
        if published is None:
            raise ValueError(f"{results}: no published derivative set found; give one")
        pub = load_derivative_set(published)
        dset = read_derivatives(f, source=f"{results}:derivatives")
        analysis = read_linear(f)
        settings = read_runs_header(f).settings
        eq = read_equilibrium(f)
        a = eq.attrs
        series = read_series(f)
        where = {}  # run key -> what it was: 'trim' or 'series u +0.05'
        for key in eq.keys:
            where[key] = "trim"
        for var, sg in series.items():
            for key, off in zip(sg.keys, sg.offset):
                shown = f"{math.degrees(off):+g} deg" if var in CONTROLS else f"{off:+g}"
                where.setdefault(key, f"series {var} {shown}")
        runs = []
        cycle_walls: list[float] = []
        unused = 0  # stored runs this pipeline did not use (another case's)
        for key, attrs in read_run_index(f).items():
            if key not in where:
                unused += 1
                continue
            run = read_run(f, key)
            meta = run.meta
            if isinstance(meta.get("wall_s"), np.ndarray) and "steps_per_cycle" in meta:
                w, n = meta["wall_s"], int(meta["steps_per_cycle"])
                cycle_walls += [float(w[i:i + n].sum()) for i in range(0, len(w) - n + 1, n)]
            runs.append({"key": key, "where": where[key], "cycles": len(run.cycle_CV),
                         "periodic": bool(attrs["periodic"]), "wall_s": float(attrs["wall_s"]),
                         "change": float(meta["change"]) if "change" in meta else math.nan})
        fits = read_fits(f)
        uncertainty = _uncertainty_data(read_uncertainty(f), dset, level_compare, results)
        others = []
        for path, label in compare:
            with open_results(path) as g:
                oset = read_derivatives(g, source=str(path))
                others.append({"label": label,
                               "equilibrium": _equilibrium_angles(read_equilibrium(g)),
                               "derivatives": {**oset.stability, **(oset.control or {})},
                               "modes": _mode_data(read_linear(g).modes)})
        data = {
            "title": title, "note": note, "command": command, "wall_s": wall_s,
            "pipeline_s": pipeline_s, "load": load, "commit": commit,
            "figures": list(figures),
            "case_source": _relative(root.get("case_source", "?")),
            "aero_model": root.get("aero_model", "?"),
            "created": root.get("created", "?"),
            "numba_version": root.get("numba_version", "?"),
            "level": settings.get("level", "?"),
            # a list of pairs, not a mapping: the keys are shown in the file's order
            "cfd": [[k, v] for k, v in settings.get("case", {}).get("cfd", {}).items()],
            "equilibrium": {
                **_equilibrium_angles(eq),
                "start_from": None if a.get("start_from") is None else str(a["start_from"]),
                "iterations": int(a["iterations"]), "method": str(a["method"]),
                "evaluations": len(eq.role), "residual": [float(r) for r in eq.residual],
                "tolerance": float(a["tolerance"]), "W_plus": float(a["W_plus"]),
                "converged": bool(a["converged"])},
            "published_equilibrium_deg": dict(PUBLISHED_EQUILIBRIUM_DEG),
            "series_sizes": [[v, len(series[v].offset) - 1] for v in VARIABLES if v in series],
            "fit_order": series["u"].fit_order,
            "stability": dict(dset.stability), "control": dset.control,
            "fits": {n: asdict(fit) for n, fit in fits.items()},
            "uncertainty": uncertainty,
            "published": {"source": _relative(str(pub.source)),
                          "description": pub.description,
                          "values": {**pub.stability, **(pub.control or {})},
                          "modes": _mode_data(analyze(pub, analysis.settings).modes)},
            "modes": _mode_data(analysis.modes),
            "compare": others,
            "runs": runs, "unused_runs": unused, "cycle_walls": cycle_walls,
            "machine": {"cpu": _cpu(), "machine": platform.machine(),
                        "system": platform.system(), "cpu_count": os.cpu_count()},
        }
    return data


def pipeline_markdown(data: dict[str, Any]) -> str:
    """The Markdown section (without its markers) from the numbers of
    :func:`pipeline_data` (or the JSON kept of them); opens no file.

    Parameters
    ----------
    data
        What :func:`pipeline_data` returned, or the same read back from JSON.
    """
    fits = {n: StoredFit(**{**d, "coefficients": np.asarray(d["coefficients"])})
            for n, d in data["fits"].items()}
    pvals = data["published"]["values"]
    compare = data["compare"]
    others = [o["derivatives"] for o in compare]
    other_eq = [o["equilibrium"] for o in compare]
    labels = [o["label"] for o in compare]
    unc = data.get("uncertainty")  # absent in numbers kept before the error bars
    stored = None if unc is None else StoredUncertainty(
        names=list(DERIVATIVE_NAMES),
        total={n: _number(v) for n, v in unc["total"].items()},
        parts={p: {n: _number(v) for n, v in d.items()} for p, d in unc["parts"].items()},
        by_beat={}, modes=[], combination=unc["combination"], compare=unc["compare"],
        compare_name=unc["compare_name"])
    if stored is None:
        head = ["derivative", "this run", "published", "ratio", "fit residual (RMS)",
                "std. error", *labels]
    else:
        head = ["derivative", "this run ± error", "published", "ratio", "beats", "fit",
                *(["level"] if stored.compare else []), "beats < 3 %",
                "fit residual (RMS)", *labels]
    if len(compare) == 1:
        head.append("difference")
    values_all = {**data["stability"], **(data["control"] or {})}
    verdicts = {} if stored is None else {
        n: beats_converged(values_all[n], stored.parts["beats"][n]) for n in DERIVATIVE_NAMES}

    def rows(names: tuple[str, ...], values: dict[str, float]) -> list[list[str]]:
        out = []
        for n, r in zip(names, derivative_rows(names, values, fits, pvals, stored)):
            if stored is None:
                name, value, rms, se, p, ratio = r
                row = [name, value, p, ratio, rms, se]
            else:  # name, value ± error, the parts, RMS, published, ratio
                name, value, *parts, rms, p, ratio = r
                ok = verdicts[n]
                row = [name, value, p, ratio, *parts,
                       "—" if ok is None else "yes" if ok else "**no**", rms]
            row += [f"{o[n]:+.4f}" for o in others]
            if len(others) == 1:
                row.append(f"{values[n] - others[0][n]:+.4f}")
            out.append(row)
        return out

    stab = md_table(head, rows(STABILITY_NAMES, data["stability"]))
    ctrl = md_table(head, rows(CONTROL_NAMES, data["control"] or {}))
    if stored is None:
        columns = ("The results file carries no error bars (no `uncertainty/` group), so "
                   "neither do the derivatives and modes here. Fit residual and standard "
                   "error of the slope from the least-squares fit through each series.")
        beats_line = []
    else:
        if stored.compare:
            how = ("stored in the results file by `derivs run --compare`"
                   if unc["level_from"] == "file" else "given to this section's command")
            level = (f"level, |D − D_other| against `{stored.compare}` "
                     f"({stored.compare_name}; {how})")
        else:
            level = ("no level part: no other grid level was compared (`derivs run "
                     "--compare`, or `--level-compare` of this section's command)")
        columns = (
            "This run ± error: the value with its error bar, the root sum of squares of "
            "the parts present (docs/pipeline.md, *Error bars*): beats, the beat "
            "convergence of the runs' periodic limits; fit, the fit's standard error of the "
            "slope (— for a 3-point central difference, which leaves it out); " + level
            + ". Beats < 3 %: whether the beat part is below 3 % of |D|, or below 0.01 where "
            "|D| < 0.3 (docs/pipeline.md, *The response tolerances*). Fit residual: RMS of "
            "the least-squares fit through each series.")
        judged = [n for n in DERIVATIVE_NAMES if verdicts[n] is not None]
        failed = [n for n in judged if not verdicts[n]]
        line = (f"Beat convergence: {len(judged) - len(failed)} of {len(judged)} derivatives"
                + (f" ({len(DERIVATIVE_NAMES) - len(judged)} without a beat part)"
                   if len(judged) < len(DERIVATIVE_NAMES) else "")
                + " meet the criterion")
        def why(n: str) -> str:
            v, b = values_all[n], stored.parts["beats"][n]
            if abs(v) < BEATS_SMALL:
                return f"{n}⁺ {v:+.4f}: beats {b:.4f} (limit {BEATS_ABSOLUTE:g}, |D| < 0.3)"
            return (f"{n}⁺ {v:+.4f}: beats {b:.4f} = {100 * b / abs(v):.1f} % of |D| "
                    f"(limit {beats_limit(v):.4f})")

        if failed:
            line += "; not: " + "; ".join(why(n) for n in failed)
        beats_line = [line + "."]

    a = data["equilibrium"]
    res = a["residual"]
    published_deg = data["published_equilibrium_deg"]
    level = data["level"]
    cfd = dict(data["cfd"])
    eq_rows = [[label, f"{math.degrees(float(a[name])):.3f}",
                f"{published_deg[name]:g}",
                *(f"{math.degrees(o[name]):.3f}" for o in other_eq)]
               for label, name in (("αd (deg)", "alpha_d"), ("αu (deg)", "alpha_u"),
                                   ("φ̄ (deg)", "phi_bar"))]
    runs = data["runs"]
    cycle_walls = data["cycle_walls"]
    unused = data["unused_runs"]
    n_runs = len(runs)
    n_periodic = sum(r["periodic"] for r in runs)
    cycles = [r["cycles"] for r in runs]
    walls = [r["wall_s"] for r in runs]
    not_periodic = [f"{r['where']} ({r['cycles']} cycles, change {r['change']:.1e})"
                    for r in runs if not r["periodic"]]
    modes = _modes(data["modes"])
    verdict = ("stable" if all(m.stable for m in modes) else "unstable")
    mode_errors = None if unc is None else {m["index"]: m for m in unc["modes"]}
    unsure = [] if unc is None else [m["index"] for m in unc["modes"]
                                     if m["stability_uncertain"]]

    parts = [f"## {data['title']}"]
    if data["note"]:
        parts.append(data["note"])
    parts += [
        f"`{data['case_source']}` with `--aero {data['aero_model']}`"
        + (f" on grid level `{level}` (`[cfd]`: "
           + ", ".join(f"{k} = {v}" for k, v in cfd.items()) + ")" if cfd else "")
        + f". Trim from {START_TEXT.get(str(a['start_from']), '?')}, "
        f"{a['iterations']} {a['method']} step(s), "
        f"{a['evaluations']} evaluation(s); series of "
        + ", ".join(f"{v} {n}" for v, n in data["series_sizes"])
        + f" points about it, fit order {data['fit_order']}.",
        "### Equilibrium",
        md_table(["", "this run", "published", *labels], eq_rows),
        f"Residuals X̄⁺ = {res[0]:+.2e}, Z̄⁺ + W⁺ = {res[1]:+.2e}, M̄⁺ = {res[2]:+.2e} "
        f"(tolerance {a['tolerance']:g}, W⁺ = {a['W_plus']:.4f}); "
        + ("converged." if a["converged"] else "**not converged**."),
        "### Derivatives",
        f"Published: `{data['published']['source']}` ({data['published']['description']}). "
        "Ratio = this run / published "
        "(— where the published value is 0). " + columns,
        "Stability derivatives (non-dimensional):",
        stab,
        "Control derivatives (per rad):",
        ctrl,
        *beats_line,
        *(f"![{Path(fig).stem}]({fig})" for fig in data["figures"]),
        "### Eigenvalues and modes",
        "Per wing beat; times in wing beats. 'Published' is the analysis of the published "
        "derivatives (docs/method.md §10: 0.074 ± 0.144i, −0.171, −0.020); each mode is set beside "
        "the nearest published one.",
        *([] if unc is None else [
            ("This run's eigenvalue as Re λ and Im λ, and its period and time to double "
             "or halve, with their error bars: each stability derivative moved by ± its error "
             "bar (docs/pipeline.md, *Error bars*).")]),
        md_table(["mode", *(["this run"] if unc is None else ["Re λ", "Im λ"]), "kind",
                  *labels, "published", "kind"],
                 _mode_rows(modes, _modes(data["published"]["modes"]),
                            tuple(_modes(o["modes"]) for o in compare), mode_errors)),
        f"The open-loop hover of this run is {verdict}"
        + ("" if unc is None else
           "; the growth or decay of " + ", ".join(f"λ{i}" for i in unsure)
           + " is not known within its error bar" if unsure else
           ", within the modes' error bars") + ".",
        "### Runs and time",
        f"{n_runs} evaluations, {n_periodic} periodic"
        + (f" (change of the cycle means over the last cycle below "
           f"{cfd['periodic_tolerance']})" if "periodic_tolerance" in cfd else "")
        + (f"; the file holds {unused} more stored runs (another case's), not used"
           if unused else "")
        + f"; cycles per evaluation {min(cycles)}–"
        f"{max(cycles)} (total {sum(cycles)}); wall time per evaluation "
        f"{min(walls):.0f}–{max(walls):.0f} s (total {sum(walls):.0f} s over the ranks)"
        + (f"; wall time per CFD cycle (one rank) {min(cycle_walls):.1f} s at least, median "
           f"{float(np.median(cycle_walls)):.1f} s, at most {max(cycle_walls):.1f} s"
           if cycle_walls else "") + "."
        + (" Not periodic at max_cycles: " + "; ".join(not_periodic) + "."
           if not_periodic else ""),
    ]
    wall_s, pipeline_s, m = data["wall_s"], data["pipeline_s"], data["machine"]
    run_line = f"Command: `{data['command']}`"
    if wall_s is not None:
        run_line += f"; wall time of the whole job {wall_s:.0f} s ({wall_s / 60:.1f} min)"
    if pipeline_s is not None:
        run_line += (f"; of it the pipeline (trim to analysis, as `derivs run` reports it) "
                     f"{pipeline_s:.0f} s ({pipeline_s / 60:.1f} min)")
    run_line += (f"; results file created {data['created']}; {m['cpu']}, {m['machine']} "
                 f"{m['system']}, {m['cpu_count']} CPUs, numba {data['numba_version']}")
    if data["load"] is not None:
        run_line += f"; 1-minute load average during the job {data['load']}"
    if data["commit"]:
        run_line += f"; commit {data['commit']}"
    parts.append(run_line + ".")
    return "\n\n".join(parts) + "\n"


def pipeline_section(results: str | Path, *, title: str, command: str,
                     wall_s: float | None = None, load: str | None = None,
                     commit: str | None = None, published: str | Path | None = None,
                     note: str = "", compare: tuple[tuple[str | Path, str], ...] = (),
                     figures: tuple[str, ...] = (), pipeline_s: float | None = None,
                     level_compare: str | Path | None = None) -> str:
    """The Markdown section (without its markers) for a finished results file:
    :func:`pipeline_markdown` of :func:`pipeline_data`, whose parameters
    these are.
    """
    return pipeline_markdown(pipeline_data(
        results, title=title, command=command, wall_s=wall_s, load=load, commit=commit,
        published=published, note=note, compare=compare, figures=figures,
        pipeline_s=pipeline_s, level_compare=level_compare))


#: The options that feed :func:`pipeline_data` (dest, option), which
#: ``--from-json`` takes from the kept numbers instead.
_STUDY_OPTIONS = (("results", "RESULTS"), ("title", "--title"), ("command", "--command"),
                  ("wall_s", "--wall-s"), ("pipeline_log", "--pipeline-log"),
                  ("load_samples", "--load-samples"), ("commit", "--commit"),
                  ("published", "--published"), ("compare", "--compare"),
                  ("figure", "--figure"), ("note_file", "--note-file"),
                  ("level_compare", "--level-compare"))


def main(argv: list[str] | None = None) -> int:
    """Command line: write the section of a results file into a document
    (and keep its numbers beside it), or with ``--from-json`` render the
    section again from the kept numbers."""
    p = argparse.ArgumentParser(prog="python -m tools.pipeline_doc",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="?", default=None,
                   help="results file of a finished derivs run (not with --from-json)")
    p.add_argument("--doc", default="docs/validation.md", help="document to write into")
    p.add_argument("--section", required=True, help="marker name, e.g. pipeline-smoke")
    p.add_argument("--from-json", action="store_true",
                   help="render the section again from the numbers kept in "
                   "<doc folder>/data/<doc>.<section>.json (no results file; the options "
                   "below then come from there)")
    p.add_argument("--title", default=None, help="section heading")
    p.add_argument("--command", default=None,
                   help="the command that produced the file (required with a results file)")
    p.add_argument("--wall-s", type=float, default=None, help="measured wall time, seconds")
    p.add_argument("--pipeline-log", default=None, help="log of the job: the pipeline's own "
                   "elapsed time is taken from its last [derivs] progress line")
    p.add_argument("--load-samples", default=None, help="file of `uptime` lines taken "
                   "during the job")
    p.add_argument("--commit", default=None, help="commit the job ran at")
    p.add_argument("--published", default=None, help="published derivative set")
    p.add_argument("--compare", nargs=2, metavar=("FILE", "LABEL"), action="append",
                   default=[], help="another results file whose equilibrium, derivatives and "
                   "eigenvalues are set beside, under LABEL; repeatable")
    p.add_argument("--level-compare", metavar="OTHER", default=None,
                   help="another grid level's results file (or derivative set) whose "
                   "derivatives give the level part of the error bars, |D - D_other|, where "
                   "the results file carries none (run without derivs run --compare)")
    p.add_argument("--figure", action="append", default=[], help="image link (relative to "
                   "the document) shown after the derivatives; repeatable")
    p.add_argument("--note-file", default=None, help="paragraph(s) to put under the heading")
    args = p.parse_args(argv)
    if args.from_json:
        given = [opt for dest, opt in _STUDY_OPTIONS if getattr(args, dest) not in (None, [])]
        if given:
            p.error(f"--from-json renders from the numbers kept in "
                    f"{markdown.data_path(args.doc, args.section)}; drop {', '.join(given)}")
        try:
            data = markdown.section_data(args.doc, args.section)
        except FileNotFoundError as e:
            p.error(str(e))
    else:
        if args.results is None:
            p.error("give the results file of a finished derivs run, or --from-json to "
                    "render the section from its kept numbers")
        if args.command is None:
            p.error("--command is required with a results file")
        with open_results(args.results) as f:
            level = read_runs_header(f).settings.get("level", "?")
        title = args.title or f"The whole pipeline with the CFD, level {level}"
        try:
            data = pipeline_data(
                args.results, title=title, command=args.command, wall_s=args.wall_s,
                load=load_summary(args.load_samples) if args.load_samples else None,
                commit=args.commit, published=args.published,
                note=Path(args.note_file).read_text().strip() if args.note_file else "",
                compare=tuple((f, label) for f, label in args.compare),
                figures=tuple(args.figure),
                pipeline_s=pipeline_elapsed(args.pipeline_log) if args.pipeline_log else None,
                level_compare=args.level_compare)
        except ValueError as e:  # e.g. a level part for a file without error bars
            p.error(str(e))
    text = pipeline_markdown(data)
    kept = markdown.write_section(args.doc, args.section, text, data)
    print(f"wrote section {args.section} of {args.doc} (numbers kept in {kept})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
