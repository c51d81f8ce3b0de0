"""The long CFD studies behind the fidelity work (docs/validation.md): a
queue of runs worked through one after another, resumable.

    python -m tools.fidelity_study run [--only NAME,...] [--list]
    python -m tools.fidelity_study table
    python -m tools.fidelity_study space-time [--figure docs/figures/space-time.png]
    python -m tools.fidelity_study time-courses \
        [--figure docs/figures/hover-time-courses-converged.png]

``run`` works through :data:`JOBS` in order, each in its own process: a
*hover* job is one ``flapcfd run`` of a case variant at the published
equilibrium angles for a fixed number of wing beats (so every beat's mean
is kept), a *pipeline* job one ``derivs run --aero cfd`` of a variant.  A
finished job is skipped, an unfinished one resumed from its checkpoint or
run store, so the same command continues after an interruption or in the
next session.  Everything is written under ``--workdir`` (default
``results/studies``): the variant case files (``cases/``, each extending a
case file of this repository by the keys of its job), the run files
(``hover/``), the results files (``pipelines/``) and one log per job.

``table`` prints, for every hover run found, the cycle means of C_V, C_H,
C_M of its last beat and their change over the last beat: the numbers the
docs quote, with this command.  ``space-time`` prints the space/time study
of the converged hover runs (every step to a drop of 1e-3) as the Markdown
of docs/validation.md: the periodic limits with their errors, the cost, and
the Richardson estimates where the changes decrease.  ``time-courses``
prints and draws the last beat's C_V, C_H, C_M of the converged hover runs
above smoke (the study's Fig. 3) against the finest level's.

Start it in the background at low priority and go on working::

    nice -n 19 .venv/bin/python -m tools.fidelity_study run > results/studies.log 2>&1 &
"""

from __future__ import annotations

import argparse
import os
import dataclasses
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


@dataclass(frozen=True)
class Job:
    """One study run: ``kind`` "hover" or "pipeline", the base case file
    (relative to the repository), the grid level, the keys that differ from
    the base (table -> key -> value), for hover the beats to run and the run
    file (relative to the work directory) whose flow it starts from (empty:
    from rest; another level's flow is carried over)."""

    name: str
    kind: str
    base: str
    level: str
    keys: dict[str, dict[str, Any]] = field(default_factory=dict)
    cycles: int = 10
    initial_flow: str = ""
    #: a hover job whose run this one continues: its run file is the initial
    #: flow, its beats come first in the tables and figures
    continues: str = ""


def _axis(a: float) -> dict[str, dict[str, Any]]:
    return {"wing": {"pitch_axis": a}}


#: What the coarse pipelines add to their case: series runs may take 60
#: beats (the q series approach their limit as a slow damped oscillation,
#: and did not settle in 30), and a response's absolute floor of 5e-4, so
#: that a control derivative from offsets of +-4 deg has a beat-convergence
#: error below 0.01 (2 x 5e-4 / 0.14 rad = 0.007), and a relative tolerance
#: of 1 %: a derivative near zero made of two large responses (Z_u: two of
#: -0.066 that cancel) needs each to 0.001, which 2 % (0.0013) did not give.
SETTLED = {"cfd": {"max_cycles": 60}, "series": {"response_atol": 5e-4, "response_rtol": 0.01}}


def _settled(keys: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {t: dict(v) for t, v in keys.items()}
    for t, v in SETTLED.items():
        out.setdefault(t, {}).update(v)
    return out


def _sensitivity(level: str) -> tuple[Job, ...]:
    """The r̂1 and flip-duration variants at the pitch axis 0.4 on ``level``."""
    variants = (
        ("r1-0.508", {"wing": {"pitch_axis": 0.4, "r1_over_R": 0.5079}}),
        ("r1-0.538", {"wing": {"pitch_axis": 0.4, "r1_over_R": 0.5379}}),
        ("flip-0.20", {"wing": {"pitch_axis": 0.4}, "kinematics": {"flip_fraction": 0.2}}),
        ("flip-0.30", {"wing": {"pitch_axis": 0.4}, "kinematics": {"flip_fraction": 0.3}}),
    )
    return tuple(Job(f"pipeline3-{level}-axis0.4-{tag}", "pipeline", "cases/hoverfly-3point.toml",
                     level, _settled(keys) if level == "coarse" else keys)
                 for tag, keys in variants)


#: The pseudo-time solver of the space/time study: FAS multigrid with the
#: sheet lines, every step converged to a residual and L2 div(u) drop of
#: 1e-3 (docs/solver.md), so that the iteration error stays far below the
#: grid's and the time step's.
CONVERGED = {"multigrid_levels": 4, "mg_pre": 2, "mg_post": 2, "sheet_lines": True,
             "residual_drop": 1e-3, "max_subiterations": 80}


def _converged_hover(level: str, spc: int, cycles: int, initial_flow: str = "",
                     **solver: Any) -> Job:
    return Job(f"hover-{level}-spc{spc}-fas", "hover", "cases/hoverfly.toml", level,
               {"cfd": {"steps_per_cycle": spc, **CONVERGED, **solver}}, cycles, initial_flow)


def _pipeline3_coarse(a: float) -> Job:
    return Job(f"pipeline3-coarse-axis{a}", "pipeline", "cases/hoverfly-3point.toml", "coarse",
               _settled(_axis(a)))


#: The space/time study with converged steps: grid alone at 96 steps per
#: beat (smoke, coarse, medium), time alone on smoke (48, 96, 192) and
#: coarse (96, 192).
CONVERGED_HOVER: tuple[Job, ...] = (
    *(_converged_hover("smoke", n, 16) for n in (48, 96, 192)),
    _converged_hover("coarse", 96, 16),
    _converged_hover("medium", 96, 12),
    _converged_hover("coarse", 192, 16),
)

#: The paper level's hover and its time courses (Fig. 3 of the study),
#: started from the medium level's periodic flow (carried over to the paper
#: grid and step; from rest its first steps cost 5-20 times more), with the
#: five FAS levels the paper grid has and the drops measured from the
#: largest first norms of the last quarter beat (96 steps: mid-stroke steps
#: took up to 93 cycles with their own; docs/solver.md, "A drop reference
#: over the last steps"), checkpointed every 8 steps.
PAPER_HOVER = _converged_hover("paper", 384, 3, "hover/hover-medium-spc96-fas.h5",
                               multigrid_levels=5, max_subiterations=200,
                               drop_reference_steps=96)

#: The paper hover continued (beats 4 to 8) from PAPER_HOVER's checkpoint,
#: its ∇·u measured within 2 c̄ of the wing (``divergence_region = "near"``:
#: the far field held 83 % of the volume-weighted ∇·u; 7 cycles instead of
#: 13 at the beat's start, 8.0 against 8.7 over a beat; docs/solver.md,
#: "∇·u near the wing"): the periodic limit, and the converged paper beat's
#: wall time.
PAPER_HOVER_NEAR = Job("hover-paper-spc384-fas-near", "hover", "cases/hoverfly.toml", "paper",
                       {"cfd": {**PAPER_HOVER.keys["cfd"], "divergence_region": "near"}}, 5,
                       continues=PAPER_HOVER.name)

#: The whole pipeline on coarse with every step converged, as
#: ``make run CASE=cases/hoverfly-converged.toml LEVEL=coarse`` runs it (the
#: same ``derivs run`` command; its wall time beside the shipped solver's).
PIPELINE_COARSE_CONVERGED = Job("pipeline-coarse-converged", "pipeline",
                                "cases/hoverfly-converged.toml", "coarse")

#: The queue, in the order it is worked through: the three-point pipeline
#: per pitch axis on smoke and the sensitivity to the planform's r̂1 (shape
#: law ± 0.015) and the flip duration (20 %, 30 %) at the pitch axis 0.4
#: (docs/model-choices.md), the time-step series on smoke, the pitch-axis
#: hover on coarse, the time step on coarse (shipped sub-iterations); then
#: the converged space/time series interleaved with the coarse three-point
#: pipelines at 0.4 and 0.2 c, the paper level's hover,
#: the coarse pipelines at 0.3 and 0.5 c, the paper hover's continuation
#: (beats 4-8), the coarse sensitivity (which the model choices of
#: docs/model-choices.md wait for), and the whole coarse pipeline with every
#: step converged.
JOBS: tuple[Job, ...] = (
    *(Job(f"pipeline3-smoke-axis{a}", "pipeline", "cases/hoverfly-3point.toml", "smoke",
          _axis(a)) for a in (0.2, 0.4, 0.3, 0.5)),
    *_sensitivity("smoke"),
    *(Job(f"hover-smoke-spc{n}", "hover", "cases/hoverfly.toml", "smoke",
          {"cfd": {"steps_per_cycle": n}}) for n in (48, 96, 192)),
    *(Job(f"hover-coarse-axis{a}", "hover", "cases/hoverfly.toml", "coarse", _axis(a))
      for a in (0.2, 0.3, 0.4, 0.5)),
    Job("hover-coarse-spc192", "hover", "cases/hoverfly.toml", "coarse",
        {"cfd": {"steps_per_cycle": 192}}),
    *CONVERGED_HOVER[:3],
    _pipeline3_coarse(0.4),
    *CONVERGED_HOVER[3:5],
    _pipeline3_coarse(0.2),
    *CONVERGED_HOVER[5:],
    PAPER_HOVER,
    *(_pipeline3_coarse(a) for a in (0.3, 0.5)),
    PAPER_HOVER_NEAR,
    *_sensitivity("coarse"),
    PIPELINE_COARSE_CONVERGED,
)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def case_file(job: Job, workdir: Path) -> Path:
    """Write (or rewrite) the job's case file: the base extended by its keys."""
    path = workdir / "cases" / f"{job.name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = {t: dict(v) for t, v in job.keys.items()}
    case = keys.setdefault("case", {})
    case.update(name=job.name, extends=str(REPO / job.base))
    lines = [f"# {job.name}: written by python -m tools.fidelity_study"]
    for table in ["case", *sorted(t for t in keys if t != "case")]:
        lines.append(f"\n[{table}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in keys[table].items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _done_marker(job: Job, workdir: Path) -> Path:
    return workdir / "done" / job.name


def command(job: Job, workdir: Path) -> list[str]:
    """The command that runs (or resumes) the job."""
    case = str(case_file(job, workdir))
    if job.kind == "hover":
        out = workdir / "hover" / f"{job.name}.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = [str(BIN / "flapcfd"), "run", case, "--level", job.level,
               "--cycles", str(job.cycles), "--progress-every", "24"]
        if job.level in ("fine", "paper"):  # seconds a step: checkpoint within the beat
            cmd += ["--checkpoint-every", "8"]
        if out.exists():
            return cmd + ["--restart", str(out)]
        flow = job.initial_flow or (f"hover/{job.continues}.h5" if job.continues else "")
        if flow:
            cmd += ["--initial-flow", str(workdir / flow)]
        return cmd + ["--out", str(out)]
    out = workdir / "pipelines" / f"{job.name}.h5"
    out.parent.mkdir(parents=True, exist_ok=True)
    return [str(BIN / "mpiexec"), "-n", "2", str(BIN / "derivs"), "run", case, "--aero", "cfd",
            "--level", job.level, "--out", str(out)]


def run(jobs: list[Job], workdir: Path) -> int:
    """Work through ``jobs``; returns the number that failed."""
    failed = 0
    for job in jobs:
        marker = _done_marker(job, workdir)
        if marker.exists():
            print(f"{job.name}: done (delete {marker} to run it again)", flush=True)
            continue
        cmd = command(job, workdir)
        log = workdir / "logs" / f"{job.name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        print(f"{job.name}: {' '.join(cmd)} (log {log})", flush=True)
        with open(log, "a") as fh:
            rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=REPO)
        if rc == 0:
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.write_text("done\n")
            print(f"{job.name}: finished", flush=True)
        else:
            failed += 1
            print(f"{job.name}: exit status {rc}, see {log}", flush=True)
            if rc == 130:
                break
    return failed


def _hover_run(workdir: Path, job: Job) -> tuple[Any, list[Any], list[Any]] | None:
    """A hover job's run record, its beat means of C_V, C_H, C_M and their
    periodic limits (from beat 2 on: the first beat from rest is the
    impulsive start), or ``None`` before its first beat."""
    import numpy as np

    from flapcfd.io.runfile import read_record
    from flapcfd.results import cycle_means
    from flapcfd.settling import estimate_limit

    path = workdir / "hover" / f"{job.name}.h5"
    if job.kind != "hover" or not path.exists():
        return None
    rec = read_record(path)
    if job.continues:  # the beats of the run it continues come first
        before = read_record(workdir / "hover" / f"{job.continues}.h5")
        rec = dataclasses.replace(rec, history={
            k: np.concatenate([before.history[k], v]) for k, v in rec.history.items()})
    means = [cycle_means(rec.history[k], rec.steps_per_cycle) for k in ("CV", "CH", "CM")]
    n = len(means[0])
    if n == 0:
        return None
    return rec, means, [estimate_limit(m[1:] if n > 2 else m) for m in means]


def _converged_hovers(workdir: Path) -> tuple[Job, ...]:
    """The converged hover jobs of the space/time study and the paper
    level's (its continuation, which reads as the whole run, once it
    exists)."""
    near = (workdir / "hover" / f"{PAPER_HOVER_NEAR.name}.h5").exists()
    return (*CONVERGED_HOVER, PAPER_HOVER_NEAR if near else PAPER_HOVER)


def table(workdir: Path) -> None:
    """Print the hover runs' last-beat means, their last change, and the
    periodic limit of each with its error (:func:`flapcfd.settling.estimate_limit`)."""
    print(f"{'run':28s} {'beats':>5s} {'C_V':>9s} {'C_H':>9s} {'C_M':>9s} {'change':>9s}   "
          "limits (method): C_V, C_H, C_M")
    for job in JOBS:
        found = _hover_run(workdir, job)
        if found is None:
            continue
        _, means, lim = found
        n = len(means[0])
        last = [m[-1] for m in means]
        change = max(abs(m[-1] - m[-2]) for m in means) if n > 1 else float("nan")
        limits = ", ".join(f"{e.value:+.4f} ± {e.error:.1e} ({e.method})" for e in lim)
        print(f"{job.name:28s} {n:5d} {last[0]:9.4f} {last[1]:+9.4f} {last[2]:+9.4f} "
              f"{change:9.2e}   {limits}")


#: Observed orders a Richardson extrapolation is believed for: the scheme is
#: second order in space and time; far outside, the levels are not in the
#: asymptotic range and an extrapolation would mean nothing.
ORDERS = (0.5, 4.0)


def _level_cells(level: str) -> int:
    """Cells of a grid level (grids/levels.toml)."""
    from flapcfd.mesh.grid import get_level

    ni, nj, nk = get_level(level).shape
    return (ni - 1) * (nj - 1) * (nk - 1)


def _hover_rows(workdir: Path) -> list[dict[str, Any]]:
    """The converged hover runs found with three beats or more: level,
    cells, steps per beat, beats, limits (C_V, C_H, C_M from beat 2 on)
    and the solver's cost in the last beat."""
    import numpy as np

    rows = []
    for job in _converged_hovers(workdir):
        found = _hover_run(workdir, job)
        if found is None or len(found[1][0]) < 3:
            continue
        rec, means, limits = found
        spc, n, h = rec.steps_per_cycle, len(means[0]), rec.history
        last = slice((n - 1) * spc, n * spc)  # the last complete beat
        rows.append({
            "job": job.name, "level": job.level, "cells": _level_cells(job.level), "spc": spc,
            "beats": n, "limits": limits,
            "n_sub": float(np.mean(h["n_sub"][last])), "n_sub_max": int(np.max(h["n_sub"][last])),
            "converged": float(np.mean(h["converged"][last])),
            "s_per_step": float(np.mean(h["wall_s"][last])),
        })
    return rows


def space_time(workdir: Path, figure: Path | None) -> None:
    """Print the space/time study of the converged hover runs as Markdown
    (table, Richardson estimates) and draw ``figure``."""
    from flapcfd.case import load_case
    from flapcfd.convergence import richardson

    w_plus = load_case(REPO / "cases" / "hoverfly.toml").ref.W_plus
    rows = _hover_rows(workdir)
    by = {(r["level"], r["spc"]): r for r in rows}
    print("| level | cells | steps/beat | beats | C̄_V (limit ± error) | C̄_V / W⁺ | C̄_H | C̄_M "
          "| cycles/step (max) | steps converged | s/step |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cv, ch, cm = r["limits"]
        print(f"| {r['level']} | {r['cells']} | {r['spc']} | {r['beats']} | "
              f"{cv.value:.4f} ± {cv.error:.1e} | {cv.value / w_plus:.3f} | {ch.value:+.4f} | "
              f"{cm.value:+.4f} | {r['n_sub']:.1f} ({r['n_sub_max']}) | "
              f"{100 * r['converged']:.0f} % | {r['s_per_step']:.2f} |")
    print()

    def rich(label: str, keys: list[tuple[str, int]], ratio: Any) -> None:
        if not all(k in by for k in keys):
            print(f"- {label}: not all runs yet ({', '.join(f'{lv} {n}' for lv, n in keys)})")
            return
        for f, name in enumerate(("C̄_V", "C̄_H", "C̄_M")):
            vals = [by[k]["limits"][f].value for k in keys]
            errs = [by[k]["limits"][f].error for k in keys]
            est = richardson(vals, ratio)
            changes = f"{vals[1] - vals[0]:+.4f}, {vals[2] - vals[1]:+.4f}"
            beats = max(errs)
            if est is None:
                print(f"- {label}, {name}: {', '.join(f'{v:+.4f}' for v in vals)}; changes "
                      f"{changes} do not decrease monotonically: no extrapolation "
                      f"(beat errors up to {beats:.1e})")
            elif not ORDERS[0] <= est[0] <= ORDERS[1]:
                print(f"- {label}, {name}: {', '.join(f'{v:+.4f}' for v in vals)}; changes "
                      f"{changes}; observed order {est[0]:.2f}, outside {ORDERS[0]}–"
                      f"{ORDERS[1]}: not in the asymptotic range, no extrapolation (beat "
                      f"errors up to {beats:.1e})")
            else:
                p, f0 = est
                print(f"- {label}, {name}: {', '.join(f'{v:+.4f}' for v in vals)}; changes "
                      f"{changes}; observed order {p:.2f}, Richardson limit {f0:+.4f}, so the "
                      f"finest run is off by {vals[2] - f0:+.4f} (beat errors up to {beats:.1e})")

    rich("time alone, smoke (48, 96, 192 steps per beat)",
         [("smoke", 48), ("smoke", 96), ("smoke", 192)], 2.0)
    if ("coarse", 96) in by and ("coarse", 192) in by:
        a, b = by[("coarse", 96)]["limits"][0].value, by[("coarse", 192)]["limits"][0].value
        print(f"- time alone, coarse (96, 192): C̄_V {a:.4f}, {b:.4f}, change {b - a:+.4f}")
    cells = {lv: _level_cells(lv) for lv in ("smoke", "coarse", "medium")}
    r1 = (cells["coarse"] / cells["smoke"]) ** (1 / 3)
    r2 = (cells["medium"] / cells["coarse"]) ** (1 / 3)
    rich(f"grid alone at 96 steps per beat (smoke, coarse, medium; ratios {r1:.2f}, {r2:.2f})",
         [("smoke", 96), ("coarse", 96), ("medium", 96)], (r1, r2))
    if figure is not None and rows:
        _space_time_figure(rows, figure, w_plus)
        print(f"\nfigure: {figure}")


def _space_time_figure(rows: list[dict[str, Any]], path: Path, w_plus: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for level, mark in (("smoke", "o"), ("coarse", "s"), ("medium", "^")):
        pts = sorted((r["spc"], r["limits"][0]) for r in rows if r["level"] == level)
        if pts:
            ax1.errorbar([1 / n for n, _ in pts], [e.value for _, e in pts],
                         yerr=[e.error for _, e in pts], marker=mark, label=level, capsize=3)
    ax1.set_xlabel("time step (beats): 1 / steps per beat")
    ax1.set_ylabel("C̄_V (periodic limit)")
    ax1.set_xlim(left=0)
    ax1.set_title("time alone")
    pts = sorted((r["cells"] ** (-1 / 3), r["limits"][0], r["level"])
                 for r in rows if r["spc"] == 96)
    if pts:
        ax2.errorbar([h for h, _, _ in pts], [e.value for _, e, _ in pts],
                     yerr=[e.error for _, e, _ in pts], marker="o", capsize=3)
        for h, e, lv in pts:
            ax2.annotate(lv, (h, e.value), textcoords="offset points", xytext=(5, 5))
    ax2.axhline(w_plus, color="0.5", ls="--", label="W⁺ (the published balance)")
    ax2.set_xlabel("grid spacing: cells^(-1/3)")
    ax2.set_xlim(left=0)
    ax2.set_title("grid alone, 96 steps per beat")
    ax2.legend()
    ax1.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def time_courses(workdir: Path, figure: Path | None) -> None:
    """Print, for the converged hover runs of every level, the last beat's
    C_V, C_H, C_M time courses (the study's Fig. 3) summarized — extremes
    and the rms difference from the finest level's, on common phases — as
    Markdown, and draw them in ``figure``."""
    import numpy as np

    runs = []
    for job in _converged_hovers(workdir):
        found = _hover_run(workdir, job)
        if found is None:
            continue
        rec, means, _ = found
        n, spc = len(means[0]), rec.steps_per_cycle
        if job.level == "smoke" or n < 2:
            continue
        last = slice((n - 1) * spc, n * spc)
        phase = np.arange(1, spc + 1) / spc
        runs.append((job, n, phase, [np.asarray(rec.history[k][last]) for k in ("CV", "CH", "CM")]))
    if not runs:
        print("no converged hover run with two beats yet")
        return
    ref_job, _, ref_phase, ref = max(runs, key=lambda r: (_level_cells(r[0].level), len(r[2])))
    grid = np.arange(1, 97) / 96  # the phases every run has
    print(f"| level | steps/beat | beat | C_V min, max | C_H min, max | C_M min, max | "
          f"rms difference from {ref_job.level} {len(ref_phase)} (C_V, C_H, C_M) |")
    print("|---|---|---|---|---|---|---|")
    for job, n, phase, c in runs:
        diffs = [np.sqrt(np.mean((np.interp(grid, phase, x) - np.interp(grid, ref_phase, y)) ** 2))
                 for x, y in zip(c, ref)]
        ext = " | ".join(f"{x.min():+.3f}, {x.max():+.3f}" for x in c)
        print(f"| {job.level} | {len(phase)} | {n} | {ext} | "
              + ", ".join(f"{d:.3f}" for d in diffs) + " |")
    if figure is not None:
        from flapcfd.case import load_case
        from tools.validation import plot_time_courses

        plot_time_courses(
            [(f"{job.level}, {len(phase)} steps/beat (beat {n})", phase, c)
             for job, n, phase, c in runs], figure,
            load_case(REPO / "cases" / "hoverfly.toml").ref.W_plus,
            "Hover at the published angles, every step converged: last beat")
        print(f"\nfigure: {figure}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.fidelity_study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=("run", "table", "space-time", "time-courses"))
    ap.add_argument("--figure", type=Path, help="space-time, time-courses: the figure to "
                    "write (PNG)")
    ap.add_argument("--workdir", type=Path, default=REPO / "results" / "studies")
    ap.add_argument("--only", default="", help="comma-separated job names")
    ap.add_argument("--list", action="store_true", help="list the jobs and exit")
    args = ap.parse_args(argv)
    jobs = list(JOBS)
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - {j.name for j in jobs}
        if unknown:
            ap.error(f"unknown job(s): {', '.join(sorted(unknown))}")
        jobs = [j for j in jobs if j.name in wanted]
    if args.list:
        for j in jobs:
            print(f"{j.name:28s} {j.kind:8s} {j.level:7s} {j.base} {j.keys}")
        return 0
    if args.action == "table":
        table(args.workdir)
        return 0
    if args.action == "space-time":
        space_time(args.workdir, args.figure)
        return 0
    if args.action == "time-courses":
        time_courses(args.workdir, args.figure)
        return 0
    os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    return 1 if run(jobs, args.workdir) else 0


if __name__ == "__main__":
    sys.exit(main())
