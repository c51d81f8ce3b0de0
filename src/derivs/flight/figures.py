"""Figures of a free flight (``derivs simulate --figures``): the state
against wing beats beside the linear model's prediction, the controls, and
the flight path.  Drawn with matplotlib's object API on the Agg canvas
(:func:`derivs.linear_report.figure`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from derivs.flight.simulate import FlightResult
from derivs.linear_report import design_label, figure, time_panels
from derivs.problem import CONTROL_LABELS, CONTROLS, STATE_LABELS, STATES

__all__ = ["plot_states", "plot_controls", "plot_path", "write_flight_figures"]

_UNITS = {"u": "(U)", "w": "(U)", "q": "(1/t_w)", "theta": "(rad)"}
_AFTER = "t (wing beats after the release)"


def _title(r: FlightResult) -> str:
    s = r.settings
    x0 = ", ".join(f"{STATE_LABELS[k]} = {v:g}" for k, v in s.x0_items() if v) or "no disturbance"
    law = "open loop" if s.controller is None else design_label(s.controller.name)
    return f"free flight ({r.aero}), {law}, released with {x0}"


def plot_states(r: FlightResult, n_hz: float) -> Figure:
    """δu⁺, δw⁺, δq⁺, δθ: the simulation (thin, with its within-beat
    oscillation), its beat means (dots, at mid-beat) and the linear model
    (dashed)."""
    fig, axes = time_panels(n_hz, [f"{STATE_LABELS[s]} {_UNITS[s]}" for s in STATES], _AFTER)
    rel = r.t >= -1e-12
    kb = np.arange(r.beat_mean.shape[0]) + 0.5
    for j, ax in enumerate(axes):
        ax.plot(r.t[rel], r.y[rel, j], lw=0.7, color="C0", label="simulated")
        ax.plot(kb, r.beat_mean[:, j], "o", ms=3, color="C0", label="simulated, beat means")
        if r.linear_x is not None:
            ax.plot(r.t[rel], r.linear_x[:, j], "--", lw=1.6, color="C3", label="linear model")
    axes[0].legend(fontsize="small")
    fit = "" if r.fit is None else (
        f"\nfitted growth rate {r.fit.growth_rate:+.4f}/beat"
        + (f", period {r.fit.period:.1f} beats" if r.fit.period else ""))
    fig.suptitle(_title(r) + fit)
    return fig


def plot_controls(r: FlightResult, n_hz: float) -> Figure:
    """ΔΦ, Δα1, Δφ̄, Δα2 of the simulation and of the linear model."""
    fig, axes = time_panels(n_hz, [f"{CONTROL_LABELS[c]} (deg)" for c in CONTROLS], _AFTER)
    rel = r.t >= -1e-12
    for j, ax in enumerate(axes):
        ax.plot(r.t[rel], np.degrees(r.controls[rel, j]), color="C0", label="simulated")
        if r.linear_c is not None:
            ax.plot(r.t[rel], np.degrees(r.linear_c[:, j]), "--", color="C3",
                    label="linear model")
    axes[0].legend(fontsize="small")
    fig.suptitle(_title(r) + ": controls")
    return fig


def plot_path(r: FlightResult, length_mm: float) -> Figure:
    """The CM's path in the vertical plane (x_E forward, height −z_E), mm."""
    fig = figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    rel = r.t >= -1e-12
    x, z = r.y[rel, 4] * length_mm, r.y[rel, 5] * length_mm
    ax.plot(x, -z, color="C0")
    ax.plot(x[:1], -z[:1], "o", color="C2", label="release")
    ax.plot(x[-1:], -z[-1:], "s", color="C3", label=f"after {r.t[-1]:.0f} beats")
    ax.set_xlabel("x_E, forward (mm)")
    ax.set_ylabel("height, −z_E (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="small")
    ax.set_title(_title(r) + ": flight path")
    return fig


def write_flight_figures(r: FlightResult, folder: str | Path, n_hz: float,
                         length_mm: float, summary: str = "") -> list[Path]:
    """``states.png``, ``controls.png`` (closed loop only), ``path.png`` and
    ``report.md`` (``summary``, the text of ``derivs simulate``, with the
    figures) in ``folder``; ``n_hz`` the wing-beat frequency, ``length_mm``
    the length unit U t_w in mm."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figs = {"states": plot_states(r, n_hz), "path": plot_path(r, length_mm)}
    if r.settings.controller is not None:
        figs["controls"] = plot_controls(r, n_hz)
    paths = []
    for name, fig in figs.items():
        path = folder / f"{name}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    report = folder / "report.md"
    text = [f"# {_title(r)}", "", "```", summary.rstrip(), "```", ""]
    text += [f"![{p.stem}]({p.name})" for p in paths]
    report.write_text("\n".join(text) + "\n")
    return paths + [report]
