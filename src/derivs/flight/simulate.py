"""The free-flight simulation loop (docs/free-flight.md): the body released
from the equilibrium with a disturbance, its equations of motion stepped
with the aerodynamics (:mod:`derivs.flight.body`), the controls set per
wing beat by a feedback law (:mod:`derivs.flight.control`), progress once
per beat, a checkpoint at every beat's end, and at the end the linear
model's prediction of the same flight and the fit of its growth rate and
period (:mod:`derivs.flight.linear`).

Time t⁺ in wing beats from the start; with ``hold_beats`` the body is held
at rest (the flow develops around the flapping wings) and released at
t⁺ = hold_beats, where the disturbance is applied.  States are the
deviations from hover: δu⁺, δw⁺, δq⁺, δθ and the position (x_E, z_E), in
U, 1/t_w, rad and U t_w.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from derivs.flight.body import STATE_NAMES, Coupler, RigidBody, periodic_oscillation
from derivs.flight.control import ControlSchedule, Controller
from derivs.flight.linear import (
    FlightFit,
    fit_flight,
    linear_flight,
    sampled_eigenvalues,
    within_beat_amplitude,
)
from derivs.flight.models import BodyTrack, FlightAero
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, LINEAR_RANGE, STATES

__all__ = ["FlightSettings", "FlightHistory", "FlightResult", "Flight", "fly"]

ProgressFn = Callable[[str], Any]


@dataclass(frozen=True)
class FlightSettings:
    """What a simulation flies.

    Attributes
    ----------
    beats : int
        Wing beats after the release.
    initial : dict
        The disturbance at the release, by state name (``u``, ``w``, ``q``,
        ``theta``; flight-dynamics units, θ in rad); missing ones are zero.
    hold_beats : int
        Beats with the body held at rest before the release.
    steps_per_beat : int
        Time steps per wing beat (the CFD's own for ``--aero cfd``).
    controller : Controller or None
        The feedback law; ``None`` flies open loop.
    blend : float
        Wing beats over which each control update is blended in.
    fit_skip : int
        Beats after the release left out of the fit (the start transient).
    """

    beats: int
    initial: dict[str, float] = field(default_factory=dict)
    hold_beats: int = 0
    steps_per_beat: int = 96
    controller: Controller | None = None
    blend: float = 0.25
    fit_skip: int = 2

    def __post_init__(self) -> None:
        if self.beats < 1:
            raise ValueError(f"beats = {self.beats}: fly at least one wing beat")
        if self.hold_beats < 0:
            raise ValueError(f"hold_beats = {self.hold_beats} must not be negative")
        if self.steps_per_beat < 4:
            raise ValueError(f"steps_per_beat = {self.steps_per_beat}: at least 4")
        bad = set(self.initial) - set(STATES)
        if bad:
            raise ValueError(f"initial disturbance of unknown state(s) {sorted(bad)}; known: "
                             + ", ".join(STATES))
        if not 0.0 < self.blend <= 1.0:
            raise ValueError(f"blend = {self.blend}: must lie in (0, 1] wing beats")

    @property
    def x0(self) -> np.ndarray:
        """The disturbance as the state vector (δu⁺, δw⁺, δq⁺, δθ)."""
        return np.array([float(self.initial.get(s, 0.0)) for s in STATES])

    def summary(self) -> dict[str, Any]:
        """JSON-ready form (the simulation file's and ``--json``'s)."""
        c = self.controller
        return {"beats": self.beats, "initial": {s: float(v) for s, v in self.x0_items()},
                "hold_beats": self.hold_beats, "steps_per_beat": self.steps_per_beat,
                "control": None if c is None else c.name,
                "gains": None if c is None else c.K.tolist(),
                "control_limit_deg": None if c is None else math.degrees(c.limit),
                "blend": self.blend, "fit_skip": self.fit_skip}

    def x0_items(self) -> list[tuple[str, float]]:
        """(state, disturbance) pairs in state order."""
        return list(zip(STATES, self.x0.tolist()))


class FlightHistory:
    """Per-step records: time, state, loads, controls and the solver's
    figures, from the start (step 0) on."""

    COLUMNS = ("t", *STATE_NAMES, "X", "Z", "M", *(f"c_{c}" for c in CONTROLS), "n_sub",
               "residual", "converged", "wall_s")
    #: The columns of the state and of the loads.
    STATE = slice(1, 1 + len(STATE_NAMES))
    LOADS = slice(STATE.stop, STATE.stop + 3)

    def __init__(self) -> None:
        self.rows: list[list[float]] = []

    def append(self, **row: float) -> None:
        """One step's record by column name (missing ones NaN)."""
        self.rows.append([float(row.get(k, np.nan)) for k in self.COLUMNS])

    def __len__(self) -> int:
        return len(self.rows)

    def as_array(self) -> np.ndarray:
        """Shape (steps + 1, len(COLUMNS))."""
        return np.array(self.rows, dtype=float).reshape(-1, len(self.COLUMNS))

    def column(self, name: str) -> np.ndarray:
        """One column over the steps."""
        return self.as_array()[:, self.COLUMNS.index(name)]

    @classmethod
    def from_array(cls, a: np.ndarray) -> FlightHistory:
        """The history of :meth:`as_array`'s array (a checkpoint's)."""
        h = cls()
        h.rows = [list(map(float, r)) for r in np.asarray(a, dtype=float)]
        return h


@dataclass(frozen=True)
class FlightResult:
    """A finished (or interrupted) simulation and its comparison with the
    linear theory.

    Attributes
    ----------
    settings : FlightSettings
    aero : str
        The aerodynamic model's name.
    t : ndarray
        Wing beats from the release (negative while held).
    y : ndarray, shape (nt, 6)
        The state (:data:`~derivs.flight.body.STATE_NAMES`).
    loads : ndarray, shape (nt, 3)
        X⁺, Z⁺, M⁺.
    controls : ndarray, shape (nt, 4)
        ΔΦ, Δα1, Δφ̄, Δα2 (rad).
    reference : ndarray, shape (4,)
        The hover's periodic oscillation at the beat starts, the body's
        state at the release before the disturbance.
    beat_start : ndarray, shape (n_beats + 1, 4)
        The state (δu⁺, δw⁺, δq⁺, δθ) at each beat start from the release,
        less ``reference``: what the linear model predicts.
    beat_mean : ndarray, shape (n_beats, 4)
        Its mean over each beat.
    linear_x, linear_c : ndarray or None
        The linear model's flight at the times ``t ≥ 0`` (same rows as the
        released part), ``None`` without a linear model.
    fit : FlightFit or None
        The fit of the simulated beat means (``None`` with too few beats):
        the cycle-averaged state the linear model describes.
    linear_fit : FlightFit or None
        The same fit applied to the linear model's flight (what the fit
        gives where the linear theory holds exactly).
    eigenvalues : dict
        The linear theory's: ``open_loop`` (eig A), and with a controller
        ``design`` (eig(A + B K), continuous feedback) and ``sampled`` (the
        per-beat update, :func:`~derivs.flight.linear.sampled_eigenvalues`).
    within_beat : dict
        Median within-beat peak-to-peak excursion of u, w, q, θ.
    status : str
        ``"finished"`` or ``"running"`` (interrupted).
    wall_s : float
        Wall seconds of the steps.
    notes : tuple of str
    """

    settings: FlightSettings
    aero: str
    t: np.ndarray
    y: np.ndarray
    loads: np.ndarray
    controls: np.ndarray
    reference: np.ndarray
    beat_start: np.ndarray
    beat_mean: np.ndarray
    linear_x: np.ndarray | None
    linear_c: np.ndarray | None
    fit: FlightFit | None
    linear_fit: FlightFit | None
    eigenvalues: dict[str, np.ndarray]
    within_beat: dict[str, float]
    status: str
    wall_s: float
    solver: dict[str, np.ndarray] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        """The ``derivs simulate --json`` summary (times in wing beats from
        the release, states nondimensional as in the analysis, θ and
        controls in rad)."""
        rel = self.t >= -1e-12
        out: dict[str, Any] = {
            "format": "derivs-simulation-summary",
            "format_version": "1.0",
            "aero": self.aero,
            "status": self.status,
            "settings": self.settings.summary(),
            "t": self.t[rel].tolist(),
            **{s: self.y[rel, i].tolist() for i, s in enumerate(STATES)},
            "x_E": self.y[rel, 4].tolist(),
            "z_E": self.y[rel, 5].tolist(),
            "controls": {c: self.controls[rel, i].tolist() for i, c in enumerate(CONTROLS)},
            "linear": None,
            "fit": None if self.fit is None else self.fit.summary(),
            "linear_fit": None if self.linear_fit is None else self.linear_fit.summary(),
            "eigenvalues": {k: [[float(z.real), float(z.imag)] for z in v]
                            for k, v in self.eigenvalues.items()},
            "within_beat_peak_to_peak": self.within_beat,
            "reference": dict(zip(STATES, self.reference.tolist())),
            "wall_s": self.wall_s,
            "units": {"t": "wing beats from the release", "u": "U", "w": "U", "q": "1/t_w",
                      "theta": "rad", "x_E": "U t_w", "z_E": "U t_w", "controls": "rad",
                      "eigenvalues": "per wing beat"},
            "notes": list(self.notes),
        }
        if self.linear_x is not None:
            out["linear"] = {"t": self.t[rel].tolist(),
                             **{s: self.linear_x[:, i].tolist() for i, s in enumerate(STATES)},
                             "controls": {c: self.linear_c[:, i].tolist()
                                          for i, c in enumerate(CONTROLS)}}
        return out


class Flight:
    """A simulation in progress: the body, the aerodynamics, the controls.

    Build it with the aerodynamics already bound to the free-flight motion
    (whose body signal is ``track`` and control signal reads ``schedule``),
    optionally :meth:`load_checkpoint`, then :meth:`run`.

    Parameters
    ----------
    settings : FlightSettings
    body : RigidBody
    aero : FlightAero
    track : BodyTrack
        The motion's body signal.
    schedule : ControlSchedule
        The schedule the motion's control signal reads.
    checkpoint : callable, optional
        Called with the flight after every completed beat (write the file).
    progress : callable, optional
        Receives a line per beat.
    """

    def __init__(self, settings: FlightSettings, body: RigidBody, aero: FlightAero,
                 track: BodyTrack, schedule: ControlSchedule,
                 checkpoint: Callable[[Flight], None] | None = None,
                 progress: ProgressFn | None = None) -> None:
        self.settings, self.body, self.aero = settings, body, aero
        self.track, self.schedule = track, schedule
        self._checkpoint, self._progress = checkpoint, progress
        self.h = 1.0 / settings.steps_per_beat
        self.step = 0
        self.history = FlightHistory()
        #: the hover's periodic oscillation at the beat starts (δu⁺, δw⁺, δq⁺,
        #: δθ): the body is released on it, the controller measures from it
        self.reference = np.zeros(4)
        y0 = np.zeros(len(STATE_NAMES))
        if settings.hold_beats == 0:
            held = aero.held_beat_loads()
            if held is None:
                raise ValueError("a flight from rest needs hold_beats > 0 (the body held while "
                                 "the flow develops)")
            self._set_reference(held)
            y0[:4] = self.reference + settings.x0
        self.track.set(0.0, y0, np.zeros_like(y0))
        loads0 = aero.loads()
        self.coupler = Coupler(body, self.h, y0, loads0)
        if settings.hold_beats:
            self.coupler.hold(y0)
        self.track.set(0.0, self.coupler.y, self.coupler.rate)
        self._record(loads0, {}, 0.0)

    def _set_reference(self, held_loads: np.ndarray) -> None:
        n = held_loads.shape[0]
        if n != self.settings.steps_per_beat:
            raise ValueError(f"one hover beat of {n} load samples for "
                             f"{self.settings.steps_per_beat} steps per beat")
        self.reference = periodic_oscillation(held_loads, self.body)[-1]

    @property
    def t(self) -> float:
        """Wing beats from the start."""
        return self.step * self.h

    @property
    def total_steps(self) -> int:
        """Steps of the whole flight, held beats included."""
        s = self.settings
        return (s.hold_beats + s.beats) * s.steps_per_beat

    def _held(self, step: int) -> bool:
        return step < self.settings.hold_beats * self.settings.steps_per_beat

    def _record(self, loads: np.ndarray, info: dict[str, Any], wall: float) -> None:
        y = self.coupler.y
        c = self.schedule(np.array(self.t))[0]
        self.history.append(t=self.t, **dict(zip(STATE_NAMES, y)), X=loads[0], Z=loads[1],
                            M=loads[2], **{f"c_{k}": c[i] for i, k in enumerate(CONTROLS)},
                            n_sub=info.get("n_sub", np.nan),
                            residual=info.get("residual", np.nan),
                            converged=info.get("converged", np.nan), wall_s=wall)

    def _beat_start(self) -> None:
        """Release the body and/or update the controls at a beat start."""
        s = self.settings
        spb = s.steps_per_beat
        if self.step == s.hold_beats * spb and s.hold_beats:
            a = self.history.as_array()
            self._set_reference(a[-spb:, FlightHistory.LOADS])
            y = np.zeros(len(STATE_NAMES))
            y[:4] = self.reference + s.x0
            # the loads at the release see the released body's velocity
            self.track.set(self.t, y, np.zeros_like(y))
            loads = self.aero.loads(fresh=True)
            self.coupler.release(y, loads)
            self.history.rows[-1][FlightHistory.STATE.start:FlightHistory.LOADS.stop] = \
                list(y) + list(loads)
            self.track.set(self.t, self.coupler.y, self.coupler.rate)
        if s.controller is not None and not self._held(self.step):
            self.schedule.update(self.t, s.controller(self.coupler.y[:4] - self.reference))

    def advance(self) -> None:
        """One time step of body and aerodynamics."""
        if self.step % self.settings.steps_per_beat == 0:
            self._beat_start()
        start = time.perf_counter()
        held = self._held(self.step)
        t_new = (self.step + 1) * self.h
        if held:
            y_pred, a_pred = self.coupler.y.copy(), np.zeros_like(self.coupler.y)
        else:
            y_pred, a_pred = self.coupler.predict()
        self.track.set(t_new, y_pred, a_pred)
        loads = self.aero.advance()
        if held:
            self.coupler.hold(self.coupler.y)
        else:
            self.coupler.correct(y_pred, loads)
        self.step += 1
        # the corrected motion is the new level's (the next loads() and the
        # next step's frame at t_new see it)
        self.track.set(t_new, self.coupler.y, self.coupler.rate)
        self._record(loads, self.aero.step_info, time.perf_counter() - start)

    def run(self) -> None:
        """Step to the end, with progress and a checkpoint per beat."""
        spb = self.settings.steps_per_beat
        while self.step < self.total_steps:
            self.advance()
            if self.step % spb == 0:
                if self._checkpoint is not None:
                    self._checkpoint(self)
                self._say_beat()

    def _say_beat(self) -> None:
        if self._progress is None:
            return
        s = self.settings
        spb = s.steps_per_beat
        beat = self.step // spb - s.hold_beats
        a = self.history.as_array()[-spb:]
        col = FlightHistory.COLUMNS.index
        y = self.coupler.y
        where = (f"held beat {beat + s.hold_beats}/{s.hold_beats}" if beat <= 0 and s.hold_beats
                 and self._held(self.step - 1) else f"beat {beat}/{s.beats}")
        line = (f"{where}: u+ {y[0]:+.5f}, w+ {y[1]:+.5f}, q+ {y[2]:+.5f}, theta "
                f"{math.degrees(y[3]):+.3f} deg")
        c = self.schedule.held()
        if s.controller is not None:
            line += ", controls " + ", ".join(f"{k} {math.degrees(v):+.2f}"
                                              for k, v in zip(CONTROLS, c)) + " deg"
        n_sub = a[:, col("n_sub")]
        if np.isfinite(n_sub).any():
            conv = a[:, col("converged")]
            line += (f"; sub-its {np.nanmean(n_sub):.1f}/step, {int(np.nansum(conv))}/{spb} "
                     "converged")
        line += (f"; mean X+ {a[:, col('X')].mean():+.4f}, Z+ {a[:, col('Z')].mean():+.4f}, "
                 f"M+ {a[:, col('M')].mean():+.4f}; {a[:, col('wall_s')].sum():.1f} s")
        self._progress(line)

    # -- checkpoints -------------------------------------------------------------------

    def checkpoint_state(self) -> dict[str, Any]:
        """Everything for an exact restart at this step."""
        return {"step": self.step, "coupler": self.coupler.state(), "reference": self.reference,
                "schedule": self.schedule.state(), "aero": self.aero.state()}

    def load_checkpoint(self, state: dict[str, Any], history: np.ndarray) -> None:
        """Continue from :meth:`checkpoint_state` and the history up to it."""
        self.step = int(state["step"])
        self.reference = np.asarray(state["reference"], dtype=float)
        self.coupler.load_state(state["coupler"])
        self.schedule.load_state(state["schedule"])
        self.aero.load_state(state["aero"])
        self.history = FlightHistory.from_array(history)
        if len(self.history) != self.step + 1:
            raise ValueError(f"checkpoint at step {self.step} with {len(self.history)} "
                             "history rows")
        # the previous level's motion is needed only through the coupler's
        # rates; the current level's is the corrected one
        self.track.set(self.t, self.coupler.y, self.coupler.rate)

    # -- the result --------------------------------------------------------------------

    def result(self, linear: LinearModel | None, status: str, notes: tuple[str, ...] = ()
               ) -> FlightResult:
        """The records and their comparison with the linear theory."""
        s = self.settings
        a = self.history.as_array()
        col = FlightHistory.COLUMNS.index
        spb = s.steps_per_beat
        t = a[:, 0] - s.hold_beats
        y = a[:, FlightHistory.STATE]
        loads = a[:, FlightHistory.LOADS]
        ctl = a[:, [col(f"c_{c}") for c in CONTROLS]]
        rel = np.flatnonzero(t >= -1e-12)
        starts = rel[::spb]
        beat_start = y[starts, :4] - self.reference
        n_beats = max(len(starts) - 1, 0)
        beat_mean = np.array([y[rel[0] + k * spb + 1: rel[0] + (k + 1) * spb + 1, :4].mean(axis=0)
                              for k in range(n_beats)]).reshape(-1, 4)
        notes = list(notes)
        fit = lin_fit = None
        lin_x = lin_c = None
        lags = 1 if s.controller is None else 2
        # the fit stops where a beat mean leaves the range of a linear model
        limits = np.array([LINEAR_RANGE[k] for k in STATES])
        out = np.flatnonzero((np.abs(beat_mean) > limits).any(axis=1))
        n_fit = int(out[0]) if out.size else n_beats
        if n_fit < n_beats:
            notes.append(f"the fit uses beats 1-{n_fit}: after them the state leaves the range "
                         f"of a linear model (|δθ| > {LINEAR_RANGE['theta']} rad, |δu⁺|, |δw⁺| "
                         f"> {LINEAR_RANGE['u']} or |δq⁺| > {LINEAR_RANGE['q']})")
        try:
            fit = fit_flight(beat_mean[:n_fit], skip=s.fit_skip, lags=lags)
        except ValueError as exc:
            notes.append(f"no fit: {exc}")
        eig: dict[str, np.ndarray] = {}
        if linear is not None:
            t_rel = t[rel]
            lin_x, lin_c = linear_flight(linear, s.x0, t_rel, s.controller, s.blend)
            eig["open_loop"] = np.sort_complex(np.linalg.eigvals(linear.A))[::-1]
            if s.controller is not None and linear.B is not None:
                K = s.controller.K
                ev = np.linalg.eigvals(linear.A + linear.B @ K)
                eig["design"] = ev[np.argsort(-ev.real, kind="stable")]
                eig["sampled"] = sampled_eigenvalues(linear, K, s.blend)
            if fit is not None:
                lin_mean = np.array([lin_x[k * spb + 1:(k + 1) * spb + 1].mean(axis=0)
                                     for k in range(n_beats)])
                lin_fit = fit_flight(lin_mean[:n_fit], skip=s.fit_skip, lags=lags)
        wb = within_beat_amplitude(y[rel, :4], spb)
        solver = {}
        if np.isfinite(a[:, col("n_sub")]).any():
            solver = {k: a[1:, col(k)] for k in ("n_sub", "residual", "converged")}
        return FlightResult(
            settings=s, aero=self.aero.name, t=t, y=y, loads=loads, controls=ctl,
            reference=self.reference.copy(), beat_start=beat_start, beat_mean=beat_mean,
            linear_x=lin_x, linear_c=lin_c,
            fit=fit, linear_fit=lin_fit, eigenvalues=eig,
            within_beat={k: float(v) for k, v in zip(STATES, wb)}, status=status,
            wall_s=float(np.nansum(a[:, col("wall_s")])), solver=solver, notes=tuple(notes))


def fly(settings: FlightSettings, body: RigidBody, aero: FlightAero, track: BodyTrack,
             schedule: ControlSchedule, linear: LinearModel | None = None,
             progress: ProgressFn | None = None) -> FlightResult:
    """Fly ``settings`` in memory (no file) and compare with ``linear``; the
    command line's :func:`derivs.flight.simfile.run_simulation` adds the
    file, checkpoints and resume."""
    flight = Flight(settings, body, aero, track, schedule, progress=progress)
    flight.run()
    return flight.result(linear, "finished")
