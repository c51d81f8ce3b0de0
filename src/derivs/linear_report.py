"""Human-readable report and figures of a linear analysis.

:func:`format_report` lays the results out like the paper's tables
(derivatives, A and B, eigenvalues and modes, eigenvectors, modal matrices,
controllability, designs); :func:`write_figures` writes PNG figures
(eigenvalues in the complex plane, open- and closed-loop responses).  Each
section has its own function so that a larger report can reuse them.
Figures use matplotlib's object API with the Agg canvas, so no global
backend is changed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from derivs.derivset import DerivativeSet

from derivs.problem import CONTROL_LABELS, CONTROL_SUFFIX, STATE_LABELS
from derivs.linear import LinearAnalysis
from derivs.problem import CONTROLS, LINEAR_RANGE, STATES

__all__ = [
    "design_label",
    "time_panels",
    "LINEAR_RANGE",
    "STATE_LABELS",
    "CONTROL_LABELS",
    "format_report",
    "derivatives_section",
    "matrices_section",
    "modes_section",
    "eigenvectors_section",
    "modal_section",
    "controllability_section",
    "designs_section",
    "figure",
    "plot_eigenvalues",
    "plot_responses",
    "write_figures",
]

_MATH_STATES = {"u": r"$\delta u^+$", "w": r"$\delta w^+$", "q": r"$\delta q^+$",
                "theta": r"$\delta\theta$ (rad)"}
_MATH_CONTROLS = {"Phi": r"$\Delta\Phi$", "alpha1": r"$\Delta\alpha_1$",
                  "phi_bar": r"$\Delta\bar\phi$", "alpha2": r"$\Delta\alpha_2$"}


def _pad(s: str, width: int) -> str:
    # Combining marks (the bar of φ̄) take no column.
    return s + " " * max(0, width - _width(s))


def _width(s: str) -> int:
    return sum(1 for ch in s if not 0x300 <= ord(ch) <= 0x36F)


def _table(header: list[str], rows: list[list[str]], title: str = "") -> str:
    widths = [max(_width(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join("-" * w for w in widths)
    out = [title] if title else []
    out.append("  ".join(_pad(h, w) for h, w in zip(header, widths)).rstrip())
    out.append(line)
    out += ["  ".join(_pad(c, w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join(out)


def _z(z: complex, digits: int = 4) -> str:
    if z.imag == 0:
        return f"{z.real:.{digits}f}"
    sign = "+" if z.imag > 0 else "-"
    return f"{z.real:.{digits}f} {sign} {abs(z.imag):.{digits}f}i"


def _opt(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else seconds * 1e3


def _matrix(name: str, M: np.ndarray, rows: list[str], cols: list[str], fmt: str) -> str:
    body = [[r, *(format(v, fmt) for v in row)] for r, row in zip(rows, M)]
    return _table(["", *cols], body, name)


def derivatives_section(dset: DerivativeSet) -> str:
    """Stability and control derivative tables and the scaling quantities."""
    s = dset.stability
    out = [
        f"m⁺ = {dset.m_plus:g}   Iy⁺ = {dset.Iy_plus:g}   g⁺ = {dset.g_plus:g}   "
        f"n = {dset.wingbeat_frequency_hz:g} Hz",
        "",
        _table(
            ["", "u⁺", "w⁺", "q⁺"],
            [[f + "⁺", *(f"{s[f + v]:.4g}" for v in ("u", "w", "q"))] for f in "XZM"],
            "Stability derivatives (non-dimensional)",
        ),
    ]
    if dset.control is not None:
        c = dset.control
        out += [
            "",
            _table(
                ["", *CONTROL_LABELS.values()],
                [[f + "⁺", *(f"{c[f + CONTROL_SUFFIX[k]]:.4g}" for k in CONTROL_LABELS)]
                 for f in "XZM"],
                "Control derivatives (per rad)",
            ),
        ]
    else:
        out += ["", "No control derivatives."]
    return "\n".join(out)


def matrices_section(analysis: LinearAnalysis) -> str:
    """A and B (the paper's system and control matrices), time in wing beats."""
    m = analysis.model
    rows = [STATE_LABELS[s] for s in STATES]
    out = [_matrix("System matrix A (per wing beat)", m.A, rows, rows, "+.5f")]
    if m.B is not None:
        out += ["", _matrix("Control matrix B (per rad and wing beat)", m.B, rows,
                            [CONTROL_LABELS[c] for c in CONTROLS], "+.5f")]
    return "\n".join(out)


def modes_section(analysis: LinearAnalysis) -> str:
    """Eigenvalues with kind, stability, period and time to double or half."""
    n = analysis.model.wingbeat_frequency_hz
    rows = []
    for mode in analysis.modes:
        t_s = mode.time_to_double_s if mode.time_to_double_s is not None else mode.time_to_half_s
        rows.append([
            f"λ{mode.index}", _z(mode.eigenvalue), mode.kind,
            "stable" if mode.stable else "unstable",
            _opt(mode.period), _opt(_ms(mode.period_s), ".1f"),
            _opt(mode.time_to_double), _opt(mode.time_to_half), _opt(_ms(t_s), ".1f"),
            f"{mode.damping_ratio:+.3f}", f"{mode.natural_frequency:.4f}",
            f"{mode.natural_frequency_hz:.2f}",
        ])
    header = ["mode", "eigenvalue (1/wing beat)", "kind", "stability", "period (beats)",
              "period (ms)", "t_double (beats)", "t_half (beats)", "t_double/half (ms)",
              "damping ratio ζ", "ω_n (rad/beat)", "ω_n/2π (Hz)"]
    verdict = "stable" if all(m.stable for m in analysis.modes) else "UNSTABLE"
    return (_table(header, rows, f"Eigenvalues and modes (n = {n:g} Hz)")
            + f"\nThe open-loop hover is {verdict}.")


def eigenvectors_section(analysis: LinearAnalysis) -> str:
    """Eigenvectors as magnitude and phase (deg) relative to δθ."""
    header = [""]
    for m in analysis.modes:
        header += [f"λ{m.index} |·|", f"λ{m.index} phase"]
    rows = []
    for i, s in enumerate(STATES):
        row = [STATE_LABELS[s]]
        for m in analysis.modes:
            row += [f"{m.magnitude[i]:.4g}", f"{m.phase_deg[i]:+.1f}°"]
        rows.append(row)
    notes = [f"λ{m.index} is relative to {STATE_LABELS[STATES[m.reference]]} "
             "(δθ takes no part in it)" for m in analysis.modes if STATES[m.reference] != "theta"]
    return "\n".join([_table(header, rows, "Eigenvectors relative to δθ"), *notes])


def modal_section(analysis: LinearAnalysis) -> str:
    """M, A_nn = M⁻¹AM, B_n = M⁻¹B and which control moves which mode."""
    md = analysis.modal
    if md is None:
        return "No modal decomposition (A is defective)."
    xi = [f"ξ{i + 1}" for i in range(len(STATES))]
    out = [
        "x = M ξ; column i of M belongs to mode i (a complex pair gives 2 Re η, 2 Im η)",
        "",
        _matrix("Modal matrix M", md.M, [STATE_LABELS[s] for s in STATES], xi, "+.4f"),
        "",
        _matrix("A_nn = M⁻¹ A M", md.A_nn, xi, xi, "+.4f"),
    ]
    if md.B_n is not None:
        ctl = [CONTROL_LABELS[c] for c in CONTROLS]
        thr = analysis.settings.authority_threshold
        out += [
            "",
            _matrix("B_n = M⁻¹ B", md.B_n, xi, ctl, "+.4f"),
            "",
            _table(
                ["mode", *ctl],
                [[f"λ{m.index}", *(f"{a:.3f}{' *' if mv else ''}" for a, mv in
                                   zip(md.authority[i], md.moves[i]))]
                 for i, m in enumerate(analysis.modes)],
                f"Which control moves which mode: |wᵢᴴ bⱼ| relative to the strongest control "
                f"(* : at least {thr:g})",
            ),
        ]
    return "\n".join(out)


def controllability_section(analysis: LinearAnalysis) -> str:
    """Kalman rank and per-mode PBH for every control subset, then the
    combinations that make the flight controllable."""
    c = analysis.controllability
    if c is None:
        return "Controllability: needs control derivatives."
    modes = [f"λ{m.index}" for m in analysis.modes]
    rows = []
    for i, s in enumerate(c.subsets):
        rows.append([
            " ".join(CONTROL_LABELS[x] for x in s), str(c.kalman_rank[i]),
            f"{c.kalman_sigma_ratio[i]:.1e}",
            *(f"{a:.3f}{'' if ok else ' ✗'}" for a, ok in
              zip(c.authority[i], c.mode_controllable[i])),
            "yes" if c.controllable[i] else "no",
        ])
    out = [
        _table(
            ["controls", "Kalman rank", "σmin/σmax", *modes, "controllable"], rows,
            "Controllability (mode columns: strongest modal input of the subset, relative; "
            f"✗ : below {c.authority_threshold:g} or PBH rank < 4)",
        ),
        "",
        "Subsets that make the flight controllable:",
    ]
    for k in range(1, len(CONTROLS) + 1):
        sub = [s for s in c.controllable_subsets if len(s) == k]
        words = "; ".join(" + ".join(CONTROL_LABELS[x] for x in s) for s in sub) or "none"
        out.append(f"  {k} control{'s' if k > 1 else ''}: {words}")
    weak = [s for s in c.kalman_controllable_subsets if s not in c.controllable_subsets]
    if weak:
        out.append(
            "Full Kalman rank but some mode only weakly reached: "
            + "; ".join(" + ".join(CONTROL_LABELS[x] for x in s) for s in weak)
        )
    return "\n".join(out)


def designs_section(analysis: LinearAnalysis) -> str:
    """Gains and closed-loop eigenvalues of every design."""
    if not analysis.designs:
        return "Stabilization: no designs (no control derivatives)."
    out = ["Stabilization, c = +K x (python-control and MATLAB's place/lqr: u = −K x, so "
           "K there = −K here); closed loop ẋ = (A + BK) x of the full 4-state system"]
    for d in analysis.designs.values():
        used = " + ".join(CONTROL_LABELS[c] for c in d.controls)
        out += ["", f"{d.name} ({d.kind}; {used})"]
        if d.kind == "decoupled":
            out.append("  " + "   ".join(f"{k} = {v:.4f} ({d.gain_meaning[k]})"
                                         for k, v in d.gains.items()))
        else:
            rows = [[CONTROL_LABELS[c], *(f"{d.K[CONTROLS.index(c), j]:+.4f}"
                                          for j in range(len(STATES)))] for c in d.controls]
            out.append(_table(["  K", *(STATE_LABELS[s] for s in STATES)], rows))
        if d.target_poles.size:
            out.append("  target poles:            " + ", ".join(_z(p) for p in d.target_poles))
        if d.subsystem_eigenvalues.size:
            out.append("  decoupled subsystems:    "
                       + ", ".join(_z(p) for p in d.subsystem_eigenvalues))
        out.append("  closed loop (coupled):   "
                   + ", ".join(_z(p) for p in d.closed_loop_eigenvalues)
                   + ("   stable" if d.stable else "   UNSTABLE"))
    return "\n".join(out)


def format_report(dset: DerivativeSet, analysis: LinearAnalysis) -> str:
    """The whole text report of a linear analysis."""
    title = f"Linear flight-dynamics analysis: {analysis.name}"
    head = [title, "=" * len(title), f"source: {dset.source}"]
    if dset.description:
        head.append(dset.description)
    parts = [
        "\n".join(head),
        derivatives_section(dset),
        matrices_section(analysis),
        modes_section(analysis),
        eigenvectors_section(analysis),
        modal_section(analysis),
        controllability_section(analysis),
        designs_section(analysis),
    ]
    if analysis.notes:
        parts.append("Notes:\n" + "\n".join(f"  - {n}" for n in analysis.notes))
    return "\n\n".join(parts) + "\n"


def figure(**kw) -> Figure:
    """A matplotlib Figure with an Agg canvas, independent of pyplot's global state."""
    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig




def design_label(name: str) -> str:
    """A design's or response's name as the figures write it: ``Phi+phi_bar``
    → "ΔΦ and Δφ̄ feedback", ``placement`` → "full-state pole placement"."""
    special = {"open_loop": "open loop", "placement": "full-state pole placement",
               "lqr": "full-state LQR"}
    if name in special:
        return special[name]
    parts = name.split("+")
    if all(p in CONTROL_LABELS for p in parts):
        return " and ".join(CONTROL_LABELS[p] for p in parts) + " feedback"
    return name


def _leaves_linear_range(t: np.ndarray, x: np.ndarray) -> float | None:
    """The first time at which a state leaves :data:`LINEAR_RANGE`, or None."""
    limits = np.array([LINEAR_RANGE[s] for s in STATES])
    out = np.nonzero((np.abs(x) > limits).any(axis=1))[0]
    return float(t[out[0]]) if out.size else None


def plot_eigenvalues(analysis: LinearAnalysis) -> Figure:
    """Open-loop eigenvalues and the closed-loop ones of every design."""
    fig = figure(figsize=(8.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axhline(0.0, color="0.6", lw=0.8)
    lam = analysis.eigenvalues
    ax.plot(lam.real, lam.imag, "kx", ms=10, mew=2, label="open loop")
    markers = "os^vDP*h"
    for i, d in enumerate(analysis.designs.values()):
        z = d.closed_loop_eigenvalues
        # designs placing the same poles coincide: growing open markers keep each visible
        ax.plot(z.real, z.imag, markers[i % len(markers)], mfc="none", ms=6 + 3 * i,
                mew=1.2, label=design_label(d.name))
    ax.set_xlabel(r"Re $\lambda$ (1/wing beat)")
    ax.set_ylabel(r"Im $\lambda$ (1/wing beat)")
    ax.set_title(f"Eigenvalues: {analysis.name}")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig


def time_panels(n_hz: float, ylabels: list[str],
                xlabel: str = "t (wing beats)") -> tuple[Figure, list]:
    """A 2 × 2 figure of time histories: one panel per label, a zero line,
    time in wing beats below (``xlabel``) and in ms above (``n_hz`` the
    wing-beat frequency)."""
    fig = figure(figsize=(8.0, 6.0), layout="constrained")
    axes = list(fig.subplots(2, 2, sharex=True).ravel())
    for ax, label in zip(axes, ylabels):
        ax.set_ylabel(label)
        ax.axhline(0.0, color="0.6", lw=0.8)
    for ax in axes[:2]:
        top = ax.secondary_xaxis("top", functions=(lambda b: 1e3 * b / n_hz,
                                                   lambda ms: ms * n_hz / 1e3))
        top.set_xlabel("t (ms)")
    for ax in axes[2:]:
        ax.set_xlabel(xlabel)
    return fig, axes


def _linear_range_note(axes: list, leaves: list[tuple[str, float, float]]) -> str:
    """Shade, in every panel, the times after a response (label, first time
    out, last time) leaves :data:`LINEAR_RANGE`; the title's note on it."""
    for ax in axes:
        for _, t_out, t_end in leaves:
            ax.axvspan(t_out, t_end, color="0.9", zorder=0)
    if not leaves:
        return ""
    label, t_out, _ = min(leaves, key=lambda x: x[1])
    return (f"\nshaded: beyond {t_out:.0f} wing beats the {label} response leaves the range "
            f"of a linear model\n(|δθ| > {LINEAR_RANGE['theta']} rad, |δu⁺|, |δw⁺| > "
            f"{LINEAR_RANGE['u']} or |δq⁺| > {LINEAR_RANGE['q']})")


def _leaving(label: str, t: np.ndarray, x: np.ndarray) -> list[tuple[str, float, float]]:
    t_out = _leaves_linear_range(t, x)
    return [] if t_out is None else [(label, t_out, float(t[-1]))]


def plot_responses(analysis: LinearAnalysis, names: list[str], controls: bool = False) -> Figure:
    """States (or, with ``controls``, the control inputs) against time for
    the responses ``names`` (keys of ``analysis.responses``)."""
    keys = CONTROLS if controls else STATES
    labels = _MATH_CONTROLS if controls else _MATH_STATES
    fig, axes = time_panels(analysis.model.wingbeat_frequency_hz,
                            [labels[k] + (" (rad)" if controls else "")
                                        for k in keys])
    styles = ("-", "--", "-.", ":")  # designs sharing a control overlap: tell them apart
    widths = (2.6, 1.8, 1.4, 1.0)
    leaves = []
    for i, name in enumerate(names):
        r = analysis.responses[name]
        data = r.c if controls else r.x
        for j, ax in enumerate(axes):
            ax.plot(r.t, data[:, j], styles[i % len(styles)], lw=widths[i % len(widths)],
                    label=design_label(name))
        leaves += _leaving(design_label(name), r.t, r.x)
    axes[0].legend(fontsize="small")
    x0 = ", ".join(f"{STATE_LABELS[s]}={v:g}" for s, v in
                   zip(STATES, analysis.settings.disturbance) if v)
    fig.suptitle(f"{analysis.name}: {'controls' if controls else 'response'} from {x0}"
                 + _linear_range_note(axes, leaves))
    return fig


def plot_step_responses(analysis: LinearAnalysis, amplitude: float = 0.01,
                        duration: float = 30.0) -> Figure:
    """The open-loop states after a step of ``amplitude`` rad in each control,
    one curve per control (:func:`derivs.linear.response.step_response`)."""
    from derivs.linear.response import step_response

    fig, axes = time_panels(analysis.model.wingbeat_frequency_hz,
                            [_MATH_STATES[s] for s in STATES])
    leaves = []
    for c in CONTROLS:
        r = step_response(analysis.model, c, amplitude, duration)
        label = f"step of {CONTROL_LABELS[c]}"
        for j, ax in enumerate(axes):
            ax.plot(r.t, r.x[:, j], label=label)
        leaves += _leaving(label, r.t, r.x)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"{analysis.name}: open loop after a {amplitude:g} rad step of each control"
                 + _linear_range_note(axes, leaves))
    return fig


def write_figures(analysis: LinearAnalysis, folder: str | Path, prefix: str = "") -> list[Path]:
    """Write the PNG figures into ``folder`` (created); returns their paths.

    ``eigenvalues.png``, ``response_open_loop.png``, with control
    derivatives ``step_responses.png`` and, with designs,
    ``response_closed_loop.png`` and ``controls_closed_loop.png``, each
    name preceded by ``prefix``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figs = {
        "eigenvalues": plot_eigenvalues(analysis),
        "response_open_loop": plot_responses(analysis, ["open_loop"]),
    }
    if analysis.model.B is not None:
        figs["step_responses"] = plot_step_responses(analysis)
    if analysis.designs:
        names = list(analysis.designs)
        figs["response_closed_loop"] = plot_responses(analysis, names)
        figs["controls_closed_loop"] = plot_responses(analysis, names, controls=True)
    paths = []
    for key, fig in figs.items():
        path = folder / f"{prefix}{key}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
