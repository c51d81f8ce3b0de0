"""The model choices the study leaves open, measured: tables for ``docs/model-choices.md``.

    python -m tools.model_choices qs  [--doc docs/model-choices.md] [--from-json] [--no-doc]
    python -m tools.model_choices cfd [FILE ...] [--study-dir DIR] [--doc docs/model-choices.md]
                                      [--from-json] [--no-doc]

``qs`` runs the whole pipeline (trim, series, derivatives, linear analysis)
with the quasi-steady model for every variant of :data:`VARIANTS` — the
pitch axis at 0.2 (the default), 0.3, 0.4, 0.5 of the chord; the planform's
r̂1 at the shape-law value ± 0.015; the flip duration at 20 % and 30 % of
the beat — each varied alone from ``cases/hoverfly.toml`` and each read
from its own case file (``cases/hoverfly-axis-0.4.toml`` …), plus the
combination :data:`RECOMMENDED` (a few seconds each).  ``cfd`` reads the
results files of the background CFD study (``tools.fidelity_study``: the
three-point pipelines per pitch axis on smoke and coarse, :func:`cfd_files`,
and its other ``pipeline3-*.h5``, in ``--study-dir``, default
``results/studies/pipelines``) that exist, and any other results files
given; it runs nothing and reports which of the expected files are missing.
Results stay out of git, so a new checkout holds only the files its own
study wrote: ``cfd`` keeps the variants of the last rendering (its kept
numbers) whose files it does not find, marked as kept (``--fresh``: only
the files read now), so that a study spread over several sessions adds up.

Both print the tables and write them into the section ``model-choices-qs``
or ``model-choices-cfd`` of the page, with the numbers they are rendered
from kept in ``docs/data/model-choices.<section>.json``
(:func:`tools.markdown.write_section`), so ``--from-json`` renders a section
again without rerunning or the results files.  The tables:

* trim angles αd, αu, φ̄ (deg), the trim's largest residual |C̄| and the
  oscillatory mode λ1 (real and imaginary part, period and time to double,
  wing beats) of every variant, beside the published values;
* all 21 derivatives of every variant beside the published ones;
* the criterion of ``docs/model-choices.md`` (:func:`calibration`): for the
  calibration derivatives :data:`CALIBRATION`, the pitch axis at which each
  crosses its published value (piecewise-linear between the axis variants),
  and how far the r̂1 and flip variants would move that axis; for each
  variant the validation measures (:func:`validation`) on the published
  numbers the calibration did not use.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from derivs.case import derivs_case
from derivs.problem import CONTROL_NAMES, STABILITY_NAMES
from derivs.report import md_table
from derivs.resultsfile import (
    load_derivative_set,
    open_results,
    read_derivatives,
    read_equilibrium,
    read_linear,
    read_root,
    read_runs_header,
    read_uncertainty,
)
from flapcfd.case import Case, case_from_text, load_case
from flapcfd.wing.geometry import shape_law_r1
from tools import markdown

__all__ = [
    "VARIANTS", "RECOMMENDED", "CALIBRATION", "VALIDATION", "Variant", "cfd_files",
    "read_results", "qs_data", "cfd_data", "merge_kept", "calibration", "sensitivity",
    "validation",
    "qs_markdown",
    "cfd_markdown", "main",
]

REPO = Path(__file__).resolve().parents[1]
BASE_CASE = REPO / "cases" / "hoverfly.toml"
PUBLISHED_SET = REPO / "cases" / "hoverfly-published-derivatives.toml"
STUDY_DIR = REPO / "results" / "studies" / "pipelines"
DOC = "docs/model-choices.md"

NAMES = (*STABILITY_NAMES, *CONTROL_NAMES)
#: Published equilibrium (Sun & Wang 2007; docs/method.md §8), degrees.
PUBLISHED_TRIM = {"alpha_d": 33.0, "alpha_u": 33.0, "phi_bar": 2.4}
#: Published oscillatory pair, per wing beat (docs/method.md §10).
PUBLISHED_LAMBDA1 = complex(0.074, 0.144)
#: Published eigenvalues (docs/method.md §10).
PUBLISHED_EIGENVALUES = (complex(0.074, 0.144), complex(0.074, -0.144), -0.171, -0.020)

#: The published derivatives the pitch axis is calibrated on: the two the
#: axis moves most relative to their size, in the quasi-steady model and in
#: the CFD (docs/model-choices.md, "The criterion").
CALIBRATION = ("Ma2", "Xphibar")
#: The published derivatives the choice is judged on: every other one of
#: size >= 0.1 (the smaller ones change the cycle means over a series by
#: about the periodicity tolerance, docs/method.md §9).
VALIDATION = ("Xu", "Mu", "Zw", "Xq", "ZPhi", "Za1", "Mphibar", "Xa2")
#: Derivatives of the short derivative table of the page (all 21 are kept).
MAIN = ("Xu", "Mu", "Zw", "Xq", "Mq", "ZPhi", "Za1", "Ma1", "Xphibar", "Mphibar", "Xa2", "Ma2")

_R1 = shape_law_r1(0.578)
_LABEL = {"Xu": "X_u", "Zu": "Z_u", "Mu": "M_u", "Xw": "X_w", "Zw": "Z_w", "Mw": "M_w",
          "Xq": "X_q", "Zq": "Z_q", "Mq": "M_q", "XPhi": "X_Φ", "ZPhi": "Z_Φ", "MPhi": "M_Φ",
          "Xa1": "X_α1", "Za1": "Z_α1", "Ma1": "M_α1", "Xphibar": "X_φ̄",
          "Zphibar": "Z_φ̄", "Mphibar": "M_φ̄", "Xa2": "X_α2", "Za2": "Z_α2", "Ma2": "M_α2"}


def _f(x: float | None, fmt: str = "+.3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return format(x, fmt).replace("-", "−")


@dataclass(frozen=True)
class Variant:
    """One model-choice variant: the keys it changes in ``cases/hoverfly.toml``
    and the case file that holds it (relative to the repository)."""

    name: str
    label: str
    group: str
    keys: dict[str, dict[str, Any]] = field(default_factory=dict)
    case_file: str = "cases/hoverfly.toml"

    def load(self, root: Path = REPO) -> Case:
        """The variant's case, from its case file."""
        return load_case(root / self.case_file)


def _axis(a: float) -> Variant:
    return Variant(f"axis-{a:g}", f"pitch axis {a:g}", "pitch axis",
                   {"wing": {"pitch_axis": a}}, f"cases/hoverfly-axis-{a:g}.toml")


def _r1(r1: float) -> Variant:
    return Variant(f"r1-{r1:.3f}", f"r̂1 {r1:.4f} ({_f(r1 - _R1, '+.3f')})", "r̂1",
                   {"wing": {"r1_over_R": r1}}, f"cases/hoverfly-r1-{r1:.3f}.toml")


def _flip(f: float) -> Variant:
    return Variant(f"flip-{f:.2f}", f"flip {100 * f:.0f} %", "flip duration",
                   {"kinematics": {"flip_fraction": f}}, f"cases/hoverfly-flip-{f:.2f}.toml")


#: Each choice varied alone from the default case (its first entry).
VARIANTS: tuple[Variant, ...] = (
    Variant("default", "default (axis 0.2, shape-law r̂1, flip 25 %)", "default"),
    *(_axis(a) for a in (0.3, 0.4, 0.5)),
    *(_r1(round(_R1 + d, 4)) for d in (-0.015, 0.015)),
    *(_flip(f) for f in (0.20, 0.30)),
)
#: The combination docs/model-choices.md recommends: the pitch axis at 0.4,
#: r̂1 from the shape law and the flip at 25 % (the case file
#: cases/hoverfly-axis-0.4.toml).  When its keys are a variant's, the
#: tables mark that variant instead of running it twice.
RECOMMENDED = Variant("recommended", "recommended (axis 0.4)", "recommended",
                      {"wing": {"pitch_axis": 0.4}}, "cases/hoverfly-axis-0.4.toml")


def _published() -> dict[str, float]:
    pub = load_derivative_set(PUBLISHED_SET)
    return {**pub.stability, **(pub.control or {})}


# ---------------------------------------------------------------------------
# reading results files


def _lambda1(eigs: list[complex]) -> complex:
    """The oscillatory mode (upper half plane), or the largest real root."""
    pairs = [z for z in eigs if z.imag > 1e-12]
    return max(pairs, key=lambda z: z.real) if pairs else max(eigs, key=lambda z: z.real)


def _mode(z: complex) -> dict[str, Any]:
    return {"real": z.real, "imag": z.imag,
            "period": 2 * math.pi / abs(z.imag) if z.imag else None,
            "doubling": math.log(2) / z.real if z.real > 0 else None,
            "halving": math.log(2) / -z.real if z.real < 0 else None}


def read_results(path: str | Path) -> dict[str, Any]:
    """What the tables need from one finished ``derivs run`` results file, as
    plain numbers: the model, level, case name, the three model choices of
    its case (pitch axis, r̂1 used, flip fraction), the series design, the
    equilibrium (degrees) and its residual, all 21 derivatives with their
    error bars when the file has ``uncertainty/``, the eigenvalues and λ1.

    Raises
    ------
    ValueError
        The file holds no finished pipeline (no equilibrium, derivatives or
        linear analysis).
    """
    path = Path(path)
    with open_results(path) as f:
        eq = read_equilibrium(f)
        if eq is None or "derivatives" not in f or "linear" not in f:
            raise ValueError(f"{path}: not a finished derivs run (no equilibrium, "
                             "derivatives or linear analysis yet)")
        root = read_root(f)
        header = read_runs_header(f)
        dset = read_derivatives(f, source=f"{path}:derivatives")
        eigs = [complex(z) for z in read_linear(f).eigenvalues]
        unc = read_uncertainty(f)
    case = case_from_text(root["input/case"], f"{path}:/input/case")
    dcase = derivs_case(case)
    wing = case["wing"]
    r1 = wing["r1_over_R"] or shape_law_r1(case["insect"]["r2_over_R"])
    values = {**dset.stability, **(dset.control or {})}
    errors = ({n: unc.total[n] for n in NAMES if math.isfinite(unc.total.get(n, math.nan))}
              if unc is not None else {})
    return {
        "file": path.name, "model": root.get("aero_model", "?"),
        "level": (header.settings.get("level") if header is not None else None),
        "case_name": case.name,
        "choices": {"pitch_axis": wing["pitch_axis"], "r1_over_R": r1,
                    "flip_fraction": case["kinematics"]["flip_fraction"]},
        "series": {"fit_order": dcase.series.fit_order,
                   "points": 1 + len(dcase.series.offsets["u"])},
        "trim": {n: math.degrees(float(eq.attrs[n])) for n in PUBLISHED_TRIM},
        "residual": [float(v) for v in eq.residual], "converged": bool(eq.converged),
        "derivatives": values, "errors": errors,
        "eigenvalues": [[z.real, z.imag] for z in eigs],
        "lambda1": _mode(_lambda1(eigs)),
    }


# ---------------------------------------------------------------------------
# the quasi-steady variants


def _run_qs(case: Case, out: Path) -> dict[str, Any]:
    from derivs.aero_qs import QuasiSteadyAero
    from derivs.pipeline import run_pipeline

    run_pipeline(derivs_case(case), QuasiSteadyAero(case), out, log=lambda _: None)
    return read_results(out)


def qs_data(variants: tuple[Variant, ...] | None = None, recommended: Variant | None = None,
            *, root: Path = REPO, workdir: str | Path | None = None) -> dict[str, Any]:
    """Run the quasi-steady pipeline for every variant (from its case file)
    and the recommended combination; the numbers of the ``qs`` tables
    (JSON-able).

    Parameters
    ----------
    variants
        The variants, the default case first; default :data:`VARIANTS`.
    recommended
        The recommended combination; default :data:`RECOMMENDED`.  Run only
        when its keys are no variant's (then that variant is marked).
    root
        The repository whose case files are read.
    workdir
        Where the results files go; default a temporary folder, removed.
    """
    variants = VARIANTS if variants is None else variants
    recommended = RECOMMENDED if recommended is None else recommended
    rows = list(variants)
    same = next((v.name for v in variants if recommended is not None
                 and v.keys == recommended.keys), None)
    if recommended is not None and same is None:
        rows.append(recommended)
    out: dict[str, Any] = {"model": "quasi-steady", "published": _published(),
                           "recommended": same or (recommended.name if recommended else None),
                           "variants": []}
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(workdir) if workdir is not None else Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        for v in rows:
            res = _run_qs(v.load(root), where / f"{v.name}.h5")
            out["variants"].append({"name": v.name, "label": v.label, "group": v.group,
                                    "keys": v.keys, "case_file": v.case_file, **res})
    return out


# ---------------------------------------------------------------------------
# the CFD study's files


def cfd_files(folder: str | Path = STUDY_DIR) -> list[Path]:
    """The three-point pipeline files the background study writes
    (``tools.fidelity_study``): per pitch axis 0.2 … 0.5, on smoke and coarse."""
    folder = Path(folder)
    return [folder / f"pipeline3-{level}-axis{a:g}.h5"
            for level in ("smoke", "coarse") for a in (0.2, 0.3, 0.4, 0.5)]


def cfd_data(paths: list[str | Path]) -> dict[str, Any]:
    """Read the results files that exist among ``paths``; the numbers of the
    ``cfd`` tables (JSON-able), with the files missing or not finished."""
    found, missing, unfinished = [], [], []
    for p in map(Path, paths):
        if not p.exists():
            missing.append(str(p))
            continue
        if p.with_name(p.name + ".lock").exists():  # never open a file a pipeline writes
            unfinished.append(f"{p.name}: being written (its pipeline's lock file is there)")
            continue
        try:
            res = read_results(p)
        except (OSError, ValueError, KeyError) as exc:
            why = str(exc).removeprefix(f"{p}: ")
            unfinished.append(f"{p.name}: {why}")
            continue
        c = res["choices"]
        res.update(name=p.stem, group=f"{res['model']} {res['level'] or ''}".strip(),
                   short=f"{res['level'] or res['model']} a {c['pitch_axis']:g}"
                   + (f" r̂1 {c['r1_over_R']:.3f}" if abs(c["r1_over_R"] - _R1) > 1e-4 else "")
                   + (f" flip {c['flip_fraction']:g}" if c["flip_fraction"] != 0.25 else ""),
                   label=f"{res['level'] or res['model']}, axis {c['pitch_axis']:g}"
                   + (f", r̂1 {c['r1_over_R']:.4f}" if abs(c["r1_over_R"] - _R1) > 1e-4 else "")
                   + (f", flip {c['flip_fraction']:g}" if c["flip_fraction"] != 0.25 else "")
                   + f" ({res['series']['points']}-point)")
        found.append(res)
    return {"model": "cfd", "published": _published(), "variants": found,
            "missing": missing, "unfinished": unfinished, "recommended": None}


def merge_kept(data: dict[str, Any], kept: dict[str, Any] | None) -> dict[str, Any]:
    """``data`` (from :func:`cfd_data`) with the variants of an earlier
    rendering (``kept``, the section's kept numbers) whose files are not
    read now: results stay out of git, so a new checkout has only the files
    its own study wrote.  A variant read now replaces its kept numbers; the
    order is the kept one, the new variants after it.  The kept variants are
    marked ``"kept": True`` and leave the missing list."""
    if not kept:
        return data
    now = {v["name"]: v for v in data["variants"]}
    merged = [now.pop(v["name"]) if v["name"] in now else {**v, "kept": True}
              for v in kept.get("variants", ())]
    merged += list(now.values())
    names = {v["name"] for v in merged}
    return {**data, "variants": merged,
            "missing": [p for p in data["missing"] if Path(p).stem not in names]}


# ---------------------------------------------------------------------------
# the criterion


def _crossings(xs: list[float], ys: list[float], target: float) -> list[float]:
    """Where the piecewise-linear curve through (xs, ys) takes ``target``."""
    pts = sorted(zip(xs, ys))
    out = []
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        if y0 == target:
            out.append(x0)
        elif (y0 - target) * (y1 - target) < 0:
            out.append(x0 + (target - y0) * (x1 - x0) / (y1 - y0))
    if pts and pts[-1][1] == target:
        out.append(pts[-1][0])
    return out


def _on_defaults(v: dict[str, Any]) -> bool:
    """Whether a variant keeps r̂1 and the flip at the defaults (an axis variant)."""
    c = v["choices"]
    return abs(c["r1_over_R"] - _R1) < 1e-4 and c["flip_fraction"] == 0.25


def calibration(data: dict[str, Any]) -> dict[str, Any]:
    """The criterion applied to a set of variants (``qs_data`` or
    ``cfd_data``), per grid level (or model).

    The axis variants are those with r̂1 and the flip at their defaults.  For
    every calibration derivative: its values by pitch axis, the slope per
    0.1 c (least squares), the axes where it crosses its published value
    (piecewise linear), and for every other variant its change from the
    axis variant at the same pitch axis with the axis shift that change is
    worth (−change / slope).  A level with one axis gives no slope or
    crossing.
    """
    pub = data["published"]
    groups: dict[str, list[dict[str, Any]]] = {}
    for v in data["variants"]:
        groups.setdefault(v.get("level") or v["model"], []).append(v)
    out = {}
    for g, vs in groups.items():
        axis: dict[float, dict[str, Any]] = {}
        for v in vs:  # the first file of each axis
            if _on_defaults(v):
                axis.setdefault(v["choices"]["pitch_axis"], v)
        a = sorted(axis)
        others = [v for v in vs if not _on_defaults(v)]
        per = {}
        for n in CALIBRATION:
            d = [axis[x]["derivatives"][n] for x in a]
            entry: dict[str, Any] = {"published": pub[n], "axes": a, "values": d,
                                     "crossings": _crossings(a, d, pub[n]) if len(a) > 1 else [],
                                     "slope_per_0.1": None, "shifts": {}}
            slope = None
            if len(a) > 1:
                ma, md = sum(a) / len(a), sum(d) / len(d)
                slope = (sum((x - ma) * (y - md) for x, y in zip(a, d))
                         / sum((x - ma) ** 2 for x in a))
                entry["slope_per_0.1"] = 0.1 * slope
            for v in others:
                ref = axis.get(v["choices"]["pitch_axis"])
                if ref is None:
                    continue
                delta = v["derivatives"][n] - ref["derivatives"][n]
                entry["shifts"][v["name"]] = {
                    "label": v["label"], "change": delta,
                    "axis_shift": -delta / slope if slope else None}
            per[n] = entry
        out[g] = per
    return out


_CHOICES = (("pitch_axis", "pitch axis"), ("r1_over_R", "r̂1"), ("flip_fraction", "flip"))


def sensitivity(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """How much each choice moves each derivative: for each choice, over the
    variants that differ from the default variant (the first) in that choice
    alone, the derivative at the largest value minus that at the smallest,
    divided by max(|published|, 0.1) (the published size, floored where the
    published value is too small to say much, docs/method.md §9).  Keys:
    choice -> ``{"range": (lo, hi), "by": {name: relative change}}``."""
    vs = data["variants"]
    if not vs:
        return {}
    base = vs[0]["choices"]
    pub = data["published"]
    out = {}
    for key, label in _CHOICES:
        fam = [v for v in vs if all(abs(v["choices"][k] - base[k]) < 1e-9
                                    for k, _ in _CHOICES if k != key)]
        fam = sorted(fam, key=lambda v: v["choices"][key])
        if len(fam) < 2 or fam[0]["choices"][key] == fam[-1]["choices"][key]:
            continue
        lo, hi = fam[0], fam[-1]
        out[label] = {"range": (lo["choices"][key], hi["choices"][key]),
                      "by": {n: (hi["derivatives"][n] - lo["derivatives"][n])
                             / max(abs(pub[n]), 0.1) for n in NAMES}}
    return out


def _sensitivity_table(data: dict[str, Any]) -> str:
    sens = sensitivity(data)
    if not sens:
        return ""
    first = next(iter(sens.values()))["by"]
    order = sorted(NAMES, key=lambda n: -abs(first[n]))
    head = ["derivative", "published",
            *(f"{c} {lo:.4g} → {hi:.4g}" for c, e in sens.items() for lo, hi in [e["range"]])]
    rows = [[f"{_LABEL[n]}⁺", _f(data["published"][n], "+.2f"),
             *(_f(e["by"][n], "+.2f") for e in sens.values())] for n in order]
    return ("Sensitivity: the change of each derivative over each choice's range (the others "
            "at the default), over max(\\|published\\|, 0.1); sorted by the first choice's:\n\n"
            + md_table(head, rows))


def validation(v: dict[str, Any], pub: dict[str, float]) -> dict[str, Any]:
    """How one variant does on the published numbers the calibration did not
    use: the signs and the median and largest relative error of the
    :data:`VALIDATION` derivatives, the trim angles' errors (deg) and the
    distance of λ1 from the published pair."""
    rel = {n: abs(v["derivatives"][n] / pub[n] - 1.0) for n in VALIDATION}
    signs = sum(1 for n in VALIDATION if v["derivatives"][n] * pub[n] > 0)
    errs = sorted(rel.values())
    mid = len(errs) // 2
    median = errs[mid] if len(errs) % 2 else 0.5 * (errs[mid - 1] + errs[mid])
    lam = complex(v["lambda1"]["real"], v["lambda1"]["imag"])
    t = v["trim"]
    return {"signs": signs, "of": len(VALIDATION), "median_rel": median,
            "worst": max(rel, key=rel.get), "worst_rel": max(errs),
            "alpha_error": max(abs(t["alpha_d"] - 33.0), abs(t["alpha_u"] - 33.0)),
            "phi_bar_error": abs(t["phi_bar"] - 2.4),
            "lambda1_distance": abs(lam - PUBLISHED_LAMBDA1)}


# ---------------------------------------------------------------------------
# rendering


def _name(v: dict[str, Any], recommended: str | None) -> str:
    return v["label"] + (" ★" if v["name"] == recommended else "")


def _trim_table(data: dict[str, Any]) -> str:
    rows = []
    for v in data["variants"]:
        t, lam = v["trim"], v["lambda1"]
        rows.append([_name(v, data["recommended"]), f"{t['alpha_d']:.2f}", f"{t['alpha_u']:.2f}",
                     f"{t['phi_bar']:.2f}", f"{max(abs(r) for r in v['residual']):.0e}",
                     _f(lam["real"], "+.4f"), _f(lam["imag"], ".4f"), _f(lam["period"], ".1f"),
                     _f(lam["doubling"], ".1f")])
    lp = _mode(PUBLISHED_LAMBDA1)
    rows.append(["**published**", "33", "33", "2.4", "< 0.01", f"+{lp['real']:.3f}",
                 f"{lp['imag']:.3f}", f"{lp['period']:.1f}", f"{lp['doubling']:.1f}"])
    return md_table(["variant", "αd", "αu", "φ̄", "max \\|C̄\\| residual", "Re λ1", "Im λ1",
                     "period (beats)", "doubling (beats)"], rows)


def _short(v: dict[str, Any]) -> str:
    if "short" in v:
        return v["short"]
    return v["name"].replace("axis-", "a ").replace("flip-", "flip ").replace("r1-", "r̂1 ")


def _derivative_table(data: dict[str, Any], names: tuple[str, ...], errors: bool) -> str:
    vs = data["variants"]
    pub = data["published"]
    head = ["", "published", *(_short(v) + (" ★" if v["name"] == data["recommended"] else "")
                               for v in vs)]
    rows = []
    for n in names:
        cells = []
        for v in vs:
            e = v.get("errors", {}).get(n) if errors else None
            cells.append(_f(v["derivatives"][n], "+.3f")
                         + (f" ± {e:.3f}" if e is not None else ""))
        mark = " (cal.)" if n in CALIBRATION else (" (val.)" if n in VALIDATION else "")
        rows.append([f"{_LABEL[n]}⁺{mark}", _f(pub[n], "+.2f"), *cells])
    return md_table(head, rows)


def _calibration_text(data: dict[str, Any]) -> str:
    parts = []
    for g, per in calibration(data).items():
        rows = []
        for n, e in per.items():
            if len(e["axes"]) < 2:
                cross = "— (needs two axes)"
            else:
                cross = ", ".join(f"{x:.3f}" for x in e["crossings"]) or (
                    f"none in {min(e['axes']):g}–{max(e['axes']):g}")
            shifts = "; ".join(
                f"{s['label']}: {_f(s['change'], '+.3f')} (axis {_f(s['axis_shift'], '+.3f')})"
                for s in e["shifts"].values()) or "—"
            rows.append([f"{_LABEL[n]}⁺", _f(e["published"], "+.2f"),
                         ", ".join(f"{a:g}: {_f(d, '+.3f')}" for a, d in zip(e["axes"],
                                                                           e["values"])),
                         _f(e["slope_per_0.1"], "+.3f"), cross, shifts])
        parts.append(f"Calibration, {g}: where each calibration derivative meets its "
                     "published value (piecewise linear between the axis variants), and the "
                     "change each other choice makes to it at the same axis, with the shift "
                     "of the calibrated axis that change is worth (−change / slope).")
        parts.append(md_table(["derivative", "published", "by pitch axis", "slope per 0.1 c",
                               "crosses the published value at axis",
                               "other choices: change (axis shift)"], rows))
    return "\n\n".join(parts)


def _validation_table(data: dict[str, Any]) -> str:
    rows = []
    for v in data["variants"]:
        m = validation(v, data["published"])
        rows.append([_name(v, data["recommended"]), f"{m['signs']}/{m['of']}",
                     f"{100 * m['median_rel']:.0f} %",
                     f"{_LABEL[m['worst']]} {100 * m['worst_rel']:.0f} %",
                     f"{m['alpha_error']:.1f}", f"{m['phi_bar_error']:.2f}",
                     f"{m['lambda1_distance']:.3f}"])
    return md_table(["variant", "signs right", "median \\|D/D_pub − 1\\|", "largest",
                     "max \\|α − 33°\\|", "\\|φ̄ − 2.4°\\|", "\\|λ1 − λ1,pub\\|"], rows)


def _tables(data: dict[str, Any], errors: bool) -> list[str]:
    return [
        "Trim and the oscillatory mode (angles in degrees; λ1 per wing beat):",
        _trim_table(data),
        "All 21 derivatives (control derivatives per rad; *cal.*: used for the choice, "
        "*val.*: judged on; " + ("★: the recommended combination; " if data["recommended"]
                                  else "")
        + ("± the file's error bar where it has one):" if errors else
           "the model's fits are exact to the digits shown):"),
        _derivative_table(data, NAMES, errors),
        *([t] if (t := _sensitivity_table(data)) else []),
        _calibration_text(data),
        "Validation: the " + ", ".join(f"{_LABEL[n]}⁺" for n in VALIDATION)
        + " (every published derivative of size ≥ 0.1 not used for the choice), the trim "
        "angles and λ1:",
        _validation_table(data),
    ]


def qs_markdown(data: dict[str, Any]) -> str:
    """The ``qs`` section from the numbers of :func:`qs_data` (or their JSON)."""
    parts = ["### Quasi-steady model, every variant",
             ("Each variant's case file through `derivs run --aero quasi-steady` (28-point "
              "series, quadratic fits), each at its own quasi-steady equilibrium."),
             *_tables(data, errors=False),
             "Written by `python -m tools.model_choices qs` (case files "
             + ", ".join(f"`{v['case_file']}`" for v in data["variants"]) + ")."]
    return "\n\n".join(parts)


def cfd_markdown(data: dict[str, Any]) -> str:
    """The ``cfd`` section from the numbers of :func:`cfd_data` (or their JSON)."""
    parts = ["### CFD, the background study's pipelines"]
    if data["variants"]:
        parts.append("Each file as its pipeline left it (each at its own CFD equilibrium; "
                     "the number of series points and the grid level in the label).")
        parts += _tables(data, errors=True)
    else:
        parts.append("No finished CFD pipeline file was found.")
    if data["missing"]:
        parts.append("Not there yet: " + ", ".join(f"`{Path(p).name}`"
                                                   for p in data["missing"]) + ".")
    if data["unfinished"]:
        parts.append("Not finished: " + "; ".join(data["unfinished"]) + ".")
    kept = [v["name"] for v in data["variants"] if v.get("kept")]
    if kept:
        parts.append("From the numbers kept at an earlier rendering (their results files "
                     "were not read this time): " + ", ".join(f"`{n}`" for n in kept) + ".")
    parts.append("Written by `python -m tools.model_choices cfd` (reads the files of "
                 "`python -m tools.fidelity_study run`; runs nothing).")
    return "\n\n".join(parts)


# ---------------------------------------------------------------------------
# command line


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module doc); returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m tools.model_choices",
                                description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    for name, helptext in (("qs", "run the quasi-steady pipeline for every variant"),
                           ("cfd", "read the CFD study's results files that exist")):
        s = sub.add_parser(name, help=helptext)
        s.add_argument("--doc", default=DOC, help="page to write the section into")
        s.add_argument("--section", default=f"model-choices-{name}",
                       help="marker name of the section")
        s.add_argument("--from-json", action="store_true",
                       help="render the section from the numbers kept in "
                       "<doc folder>/data/<doc>.<section>.json")
        s.add_argument("--no-doc", action="store_true", help="print only, write nothing")
        if name == "cfd":
            s.add_argument("files", nargs="*", help="more results files to read besides "
                           "the study's")
            s.add_argument("--study-dir", default=str(STUDY_DIR),
                           help="folder of the study's pipeline files")
            s.add_argument("--fresh", action="store_true",
                           help="only the files read now (default: also the variants kept "
                           "at the last rendering whose files are not here)")
    args = p.parse_args(argv)
    if args.from_json and args.no_doc:
        p.error("--from-json rewrites the section from its kept numbers; --no-doc writes nothing")
    if args.from_json and args.what == "cfd" and args.files:
        p.error("--from-json renders from the kept numbers; drop the files")
    render = qs_markdown if args.what == "qs" else cfd_markdown
    try:
        if args.from_json:
            data = markdown.section_data(args.doc, args.section)
        elif args.what == "qs":
            data = qs_data()
        else:
            files = [*cfd_files(args.study_dir), *_other_files(args.study_dir), *args.files]
            data = cfd_data(files)
            if not args.fresh and markdown.data_path(args.doc, args.section).exists():
                data = merge_kept(data, markdown.section_data(args.doc, args.section))
        text = render(data)
    except (OSError, ValueError, KeyError) as e:
        print(f"python -m tools.model_choices: error: {e}", file=sys.stderr)
        return 2
    print(text)
    if not args.no_doc:
        kept = markdown.write_section(args.doc, args.section, text, data)
        print(f"\nwrote section {args.section} of {args.doc} (numbers kept in {kept})")
    return 0


def _other_files(folder: str | Path) -> list[Path]:
    """Other three-point pipeline files of the study (e.g. r̂1 or flip
    variants), beyond :func:`cfd_files`."""
    folder = Path(folder)
    known = set(cfd_files(folder))
    return sorted(p for p in folder.glob("pipeline3-*.h5") if p not in known) if folder.is_dir() \
        else []


if __name__ == "__main__":
    sys.exit(main())
