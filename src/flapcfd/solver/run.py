"""A CFD run as a user drives it: time steps grouped into wing-beat cycles,
coefficient histories and cycle means, the periodicity test, progress on
the terminal, atomic checkpoints, exact restarts, divergence and interrupt
handling, and flow-field output.

The run only orchestrates (docs/method.md §7 outputs): the flow solver
(:class:`flapcfd.solver.flow.FlowSolver`) advances the flow, :mod:`flapcfd.wing.loads`
turns the right wing's loads into C_V, C_H, C_M of both wings about the CM,
:func:`flapcfd.results.cycle_means` averages them and :mod:`flapcfd.io.runfile`
writes the files.  What a run drives is a :class:`Setup`, built from the
case by :func:`make_setup`; a test or a validation study can pass its own
``setup_factory``.

The loop of :class:`CfdRun` only steps the solver and appends to the run's
:class:`History` (named columns, :data:`flapcfd.io.runfile.HISTORY_KEYS`);
progress lines, checkpoints and flow-field output are :class:`Observer`
objects it calls after each step and cycle, and a :class:`StopCriterion`
says when it is complete, so a new output or a new stop rule is a new
class, not a change of the loop.

Counting: a run's steps are numbered n = 1, 2, ... from its start, restarts
included; the history time is t_n = n / steps_per_cycle in cycles, and
cycle c holds steps (c−1)·N+1 ... c·N.  ``cycles`` and ``max_cycles`` count
completed cycles of the whole run, so an interrupted run resumed with the
same command ends where the uninterrupted one would have.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flapcfd.case import Case, case_from_text, physics_signature, signature_differences
from flapcfd.config import ConfigError
from flapcfd.io.fields import FieldWriter
from flapcfd.io.runfile import HISTORY_KEYS, RunRecord, read_record, record_result, write_run
from flapcfd.results import RunResult, cycle_means, periodic_change
from flapcfd.settling import LimitEstimate, ResponseTarget, estimate_limit, settled, tolerance

__all__ = [
    "Setup",
    "make_setup",
    "CfdRun",
    "History",
    "Observer",
    "StepProgress",
    "Checkpoints",
    "FieldOutput",
    "StopCriterion",
    "FixedCycles",
    "PeriodicOrMaxCycles",
    "SettledResponse",
    "run_case",
    "RunDiverged",
    "RunInterrupted",
    "RestartMismatch",
]

ProgressFn = Callable[[str], Any]

#: Case keys that fix the grid (with the level, compared as the runs' own
#: levels, not the cases' default ``cfd.level``): the same grid needs them equal.
GRID_KEYS = (
    ("insect", "wing_length_mm"),
    ("insect", "mean_chord_mm"),
    ("insect", "wing_area_mm2"),
    ("insect", "r2_over_R"),
    ("wing", "planform"),
    ("wing", "planform_table"),
    ("wing", "thickness_over_chord"),
    ("wing", "pitch_axis"),
    ("wing", "r1_over_R"),
)

#: Whether this process has run a solver step (its numba kernels are loaded).
_KERNELS_READY = False

#: A step whose final residual exceeds its first by this factor has blown up.
BLOWUP_FACTOR = 1e6


class RunDiverged(RuntimeError):
    """The flow diverged (non-finite values or a residual blow-up).

    Attributes
    ----------
    step : int
        Step of the run at which it was detected.
    cell : tuple of int or None
        Grid cell (i, j, k) where the flow failed, when known.
    checkpoint : str or None
        Run file holding the last good checkpoint (left untouched).
    """

    def __init__(self, message: str, step: int, cell: tuple[int, ...] | None,
                 checkpoint: str | None) -> None:
        super().__init__(message)
        self.step, self.cell, self.checkpoint = step, cell, checkpoint


class RunInterrupted(KeyboardInterrupt):
    """The run was interrupted (SIGINT, Ctrl-C); the message says what was
    saved and how to resume.  ``step`` is the last step in the saved file
    (``None`` if nothing was saved)."""

    def __init__(self, message: str, step: int | None) -> None:
        super().__init__(message)
        self.step = step


class RestartMismatch(ConfigError):
    """A restart or initial-flow file that does not fit the run."""


@dataclass
class Setup:
    """What a run drives.

    Attributes
    ----------
    solver : object
        The flow solver: ``step() -> StepInfo``, ``loads() -> (F_w, M_w)``,
        ``state()``, ``load_state(state)``, ``fields()`` (cell-centred ``p``,
        ``u``, centroids ``xc``), ``check_finite()`` (see
        :class:`flapcfd.solver.flow.FlowSolver`).
    motion : object
        The wing's motion (``frame(t) -> FrameState``).
    steps_per_cycle : int
        Time steps per cycle.
    dt : float
        Time step (CFD units): the cycle length over ``steps_per_cycle``.
    Re : float
        Reynolds number.
    nodes : ndarray, shape (NI, NJ, NK, 3)
        Grid nodes, wing frame (for flow-field output).
    coefficients : callable
        ``(t, F_w, M_w) -> (CV, CH, CM)`` at CFD time t.
    divergence_error : exception type
        What ``solver.step`` or ``solver.check_finite`` raise when the flow
        is not finite.
    """

    solver: Any
    motion: Any
    steps_per_cycle: int
    dt: float
    Re: float
    nodes: np.ndarray
    coefficients: Callable[[float, np.ndarray, np.ndarray], tuple[float, float, float]]
    divergence_error: type[BaseException]


#: ``(case, level, motion, threads) -> Setup``, like :func:`make_setup`.
SetupFactory = Callable[[Case, str, Any, int], Setup]


def make_setup(case: Case, level: str, motion: Any = None, threads: int = 0) -> Setup:
    """Grid, motion and flow solver of a case at a grid level.

    Parameters
    ----------
    case : Case
        The case (kinematics, controls, body motion, fluid, ``[cfd]``).
    level : str
        Grid level (``grids/levels.toml``).
    motion : object, optional
        The wing's motion, if not the case's flapping kinematics
        (``FlappingKinematics.from_case``): the kinematics of a pipeline's
        evaluation point, or a validation motion of
        :mod:`flapcfd.wing.kinematics`; the cycle length stays the case's
        tau_c.
    threads : int
        Numba threads of the solver (:mod:`flapcfd.threads`; 0: all).

    Returns
    -------
    Setup
        With dt = tau_c / steps_per_cycle (``cfd.steps_per_cycle``, or the
        level's default when that is 0) and Re = ``case.ref.Re``.
    """
    from flapcfd.mesh.grid import build_grid
    from flapcfd.wing.kinematics import FlappingKinematics
    from flapcfd.wing.loads import coefficients, st_c2
    from flapcfd.solver.flow import FlowSolver, SolverDivergence, SolverSettings

    ref = case.ref
    grid = build_grid(case, level)
    spc = case["cfd"]["steps_per_cycle"] or grid.level.steps_per_cycle
    dt = ref.tau_c / spc
    motion = FlappingKinematics.from_case(case) if motion is None else motion
    solver = FlowSolver(grid, grid.k_wall, motion, ref.Re, dt,
                        SolverSettings.from_case(case, threads=threads))
    area = st_c2(ref)

    def coeffs(t: float, F_w: np.ndarray, M_w: np.ndarray) -> tuple[float, float, float]:
        CV, CH, CM = coefficients(motion.frame(t), F_w, M_w, area)
        return float(CV), float(CH), float(CM)

    return Setup(solver=solver, motion=motion, steps_per_cycle=spc, dt=dt, Re=ref.Re,
                 nodes=grid.nodes, coefficients=coeffs, divergence_error=SolverDivergence)


def _differences(here: dict, there: dict, keys: Sequence[tuple[str, str]]) -> list[str]:
    out = []
    for t, k in keys:
        a, b = here.get(t, {}).get(k), there.get(t, {}).get(k)
        if a != b:
            out.append(f"{t}.{k} = {b!r} there, {a!r} here")
    return out


def initial_flow(path: str | Path, case: Case, level: str, setup: Setup
                 ) -> tuple[RunRecord, dict[str, Any], str | None]:
    """The run file at ``path``, the solver state a run of ``case`` on
    ``level`` (its ``setup``) starts from, and a sentence saying how it was
    carried over (:func:`flapcfd.solver.transfer.initial_state`: ``None``
    for the checkpoint as it is, on the same grid and step; else
    interpolated to this grid and moved to this step).  :class:`RestartMismatch`
    when the file holds no checkpoint at the end of a cycle or its grid cannot
    be rebuilt."""
    from flapcfd.solver.transfer import initial_state

    rec = read_record(path)
    if rec.state is None or rec.steps == 0 or rec.steps % rec.steps_per_cycle:
        raise RestartMismatch(f"{path}: an initial flow must be a checkpoint at the end of "
                              f"a cycle (this one is at step {rec.steps})")
    there = case_from_text(rec.case_text, f"{path} (stored case)").tables
    same_grid = (rec.level == level and not _differences(case.tables, there, GRID_KEYS)
                 and tuple(rec.grid_shape) == tuple(setup.nodes.shape[:3]))
    try:
        state, how = initial_state(rec, str(path), setup.solver.fields()["xc"], setup.dt,
                                   same_grid)
    except ValueError as exc:
        raise RestartMismatch(str(exc)) from None
    return rec, state, how


class _Sigint:
    """SIGINT deferred to the end of the current step: the first Ctrl-C
    sets ``pending``, a second one raises KeyboardInterrupt at once."""

    def __init__(self, note: Callable[[str], Any]) -> None:
        self.pending = False
        self._note = note

    def __call__(self, signum: int, frame: Any) -> None:
        if self.pending:
            raise KeyboardInterrupt
        self.pending = True
        self._note("interrupt: finishing the current step, then writing a checkpoint "
                   "(Ctrl-C again to stop at once)")


@contextlib.contextmanager
def _deferred_sigint(note: Callable[[str], Any]) -> Iterator[_Sigint]:
    handler = _Sigint(note)
    if threading.current_thread() is not threading.main_thread():
        yield handler  # signals reach only the main thread: KeyboardInterrupt as usual
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield handler
    finally:
        signal.signal(signal.SIGINT, previous)


class History:
    """The per-step history of a run, by column (:data:`flapcfd.io.runfile.HISTORY_KEYS`).

    One :meth:`append` adds a whole row, so the columns always have the same
    length; :meth:`column` and :meth:`last` read them by name.
    """

    def __init__(self) -> None:
        self._cols: dict[str, list[Any]] = {k: [] for k in HISTORY_KEYS}

    def __len__(self) -> int:
        return len(self._cols["t"])

    def append(self, **row: Any) -> None:
        """Add one step; ``row`` holds every column of :data:`HISTORY_KEYS`."""
        if row.keys() != self._cols.keys():
            missing = sorted(set(self._cols) ^ set(row))
            raise KeyError(f"a history row needs exactly the columns {list(self._cols)}; "
                           f"differs in {missing}")
        for k, v in row.items():
            self._cols[k].append(v)

    def column(self, name: str) -> np.ndarray:
        """One column as an array ((steps, 3) for ``F_w``, ``M_w``)."""
        col = self._cols[name]
        if not col:
            return np.zeros((0, 3) if name in ("F_w", "M_w") else (0,))
        return np.array(col)

    def last(self, name: str, n: int) -> np.ndarray:
        """The last ``n`` entries of a column."""
        return self.column(name)[-n:] if n else self.column(name)[:0]

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Every column as an array, keys :data:`HISTORY_KEYS`."""
        return {k: self.column(k) for k in self._cols}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> History:
        """A history holding the rows of stored arrays (a run file's)."""
        h = cls()
        n = len(arrays["t"])
        for k in h._cols:
            h._cols[k] = [arrays[k][i] for i in range(n)]
        return h


class Observer:
    """Something a run calls as it goes: progress lines, checkpoints, field
    output (the way output writers and callbacks hang on a simulation).

    Every hook does nothing here; subclasses override the ones they need.
    ``run`` is the :class:`CfdRun`; ``info`` the solver's step information
    and ``row`` the step's history entries by name.
    """

    def step(self, run: CfdRun, info: Any, row: dict[str, Any]) -> None:
        """After each completed step."""

    def cycle(self, run: CfdRun, done: bool) -> None:
        """After each completed cycle (``done``: the run stops after it)."""

    def finish(self, run: CfdRun) -> None:
        """After the last step, once the run is complete."""


class StepProgress(Observer):
    """One progress line every ``every`` steps and a summary per cycle."""

    def __init__(self, every: int = 1) -> None:
        if every < 1:
            raise ValueError("progress_every must be >= 1")
        self.every = every

    def step(self, run: CfdRun, info: Any, row: dict[str, Any]) -> None:
        """The step's sub-iterations, residual, loads and wall time."""
        n = run.steps
        if n % self.every:
            return
        s = (n - 1) % run.spc + 1
        mark = "" if info.converged else " (not converged)"
        if info.redone:
            mark += " (diverged with omega < 1: redone with omega 1)"
        drop = info.res / info.res0 if info.res0 > 0 else 0.0
        run.say(f"cycle {(n - 1) // run.spc + 1:3d} step {s:4d}/{run.spc} | sub "
                f"{info.n_sub:3d} res {info.res:.2e} drop {drop:.1e} div "
                f"{info.div:.1e}{mark} | CV {row['CV']:+.4f} CH {row['CH']:+.4f} "
                f"CM {row['CM']:+.4f} | {row['wall_s']:.3g} s/step")

    def cycle(self, run: CfdRun, done: bool) -> None:
        """The cycle's means, their change, the time and sub-iterations it took."""
        c = run.steps // run.spc
        CV, CH, CM = (m[-1] for m in run.cycle_means())
        change = run.change()
        tol = run.case["cfd"]["periodic_tolerance"]
        describe = getattr(run.stop_rule, "describe", None)
        if describe is not None:
            flag = describe(run)
        elif c < 2:
            flag = "periodicity is judged from cycle 2 on"
        else:
            flag = f"change {change:.2e} (tolerance {tol:g}) " + (
                "periodic" if change < tol else "not periodic")
        h = run.history
        unconv = int((~h.last("converged", run.spc).astype(bool)).sum())
        note = (f", not converged in {unconv} of {run.spc} steps (raise [cfd] "
                f"max_subiterations, or see docs/solver.md on the criterion)" if unconv else "")
        run.say(f"cycle {c} done: mean CV {CV:+.5f} CH {CH:+.5f} CM {CM:+.5f} | {flag} | "
                f"{h.last('wall_s', run.spc).sum():.1f} s, "
                f"{h.last('n_sub', run.spc).mean():.1f} sub-iterations/step{note}")


class Checkpoints(Observer):
    """Checkpoints: at the end of every cycle but the last, every ``every``
    steps in between (0: none), and the finished run."""

    def __init__(self, every: int = 0) -> None:
        if every < 0:
            raise ValueError("checkpoint_every must be >= 0")
        self.every = every

    def step(self, run: CfdRun, info: Any, row: dict[str, Any]) -> None:
        """Every ``every`` steps within a cycle."""
        if self.every and run.steps % run.spc and run.steps % self.every == 0:
            run.checkpoint()

    def cycle(self, run: CfdRun, done: bool) -> None:
        """At a cycle's end, unless the run stops there (then :meth:`finish`)."""
        if not done:
            run.checkpoint()

    def finish(self, run: CfdRun) -> None:
        """The finished run."""
        run.checkpoint("finished")


class FieldOutput(Observer):
    """The flow field at given cycle phases of every cycle
    (:class:`flapcfd.io.fields.FieldWriter`), so that the files end up
    holding the last cycle; phase 0 is the end of a cycle, like phase 1."""

    def __init__(self, writer: FieldWriter, phases: Sequence[float], spc: int) -> None:
        self.writer = writer
        self.steps: dict[int, float] = {}
        for ph in phases:
            if not 0.0 <= ph <= 1.0:
                raise ValueError(f"field output phase {ph} is outside [0, 1] (cycles)")
            s = round(ph * spc) % spc
            self.steps[s] = (s or spc) / spc

    def step(self, run: CfdRun, info: Any, row: dict[str, Any]) -> None:
        """Write the field when the step ends at one of the phases."""
        n = run.steps
        s = n % run.spc
        if s not in self.steps:
            return
        phase = self.steps[s]
        fr = run.setup.motion.frame(info.t) if self.writer.body else None
        self.writer.write(f"phase_{phase:.4f}", n / run.spc, run.setup.solver.fields(),
                          R_bw=None if fr is None else fr.R_bw,
                          origin_b=None if fr is None else fr.origin_b,
                          cycle=(n - 1) // run.spc + 1, phase=phase, step=n)


class StopCriterion(Protocol):
    """When a run is complete; called at the end of every cycle.

    A criterion that judges convergence in its own way may also define
    ``settled(run) -> bool`` (the run's :attr:`CfdRun.periodic` flag then
    means that), ``describe(run) -> str`` (the cycle line's verdict) and
    ``meta(run) -> dict`` (added to the result's ``meta`` as ``stop``);
    :class:`SettledResponse` does.
    """

    def __call__(self, run: CfdRun) -> bool:
        """Whether ``run`` is complete."""
        ...


class FixedCycles(StopCriterion):
    """Exactly ``cycles`` completed cycles of the whole run (restarts included)."""

    def __init__(self, cycles: int) -> None:
        if cycles < 1:
            raise ValueError(f"cycles = {cycles}: must be at least 1")
        self.cycles = cycles

    def __call__(self, run: CfdRun) -> bool:
        return run.steps // run.spc >= self.cycles


class PeriodicOrMaxCycles(StopCriterion):
    """Periodic after ``cfd.min_cycles`` cycles (:attr:`CfdRun.periodic`), or
    ``cfd.max_cycles`` cycles."""

    def __call__(self, run: CfdRun) -> bool:
        done = run.steps // run.spc
        cfd = run.case["cfd"]
        return done >= cfd["max_cycles"] or (done >= cfd["min_cycles"] and run.periodic)


class SettledResponse(StopCriterion):
    """Complete when the run's *response* has settled, or at ``cfd.max_cycles``.

    The response is the limit of the run's per-beat means of X⁺ = C_H,
    Z⁺ = −C_V, M⁺ = C_M (:func:`flapcfd.settling.estimate_limit`) minus
    ``reference`` (e.g. the equilibrium's means, when the run is a point
    of a series about it).  It has settled when each one's error estimate
    is at most ``max(rtol |response|, atol)``
    (:func:`flapcfd.settling.settled`), after at least ``cfd.min_cycles``
    cycles.  The run's ``periodic`` flag then means settled.

    Parameters
    ----------
    reference
        (X⁺, Z⁺, M⁺) the response is measured from.
    rtol, atol
        Relative tolerance and absolute floor of each response.
    """

    def __init__(self, reference: Sequence[float], rtol: float, atol: float) -> None:
        if len(reference) != 3:
            raise ValueError("reference holds X+, Z+, M+")
        if rtol < 0 or atol < 0 or (rtol == 0 and atol == 0):
            raise ValueError(f"rtol = {rtol}, atol = {atol}: both >= 0, not both 0")
        self.reference = tuple(float(v) for v in reference)
        self.rtol, self.atol = float(rtol), float(atol)

    @classmethod
    def from_target(cls, target: ResponseTarget) -> SettledResponse:
        """The criterion of a :class:`flapcfd.settling.ResponseTarget`."""
        return cls(target.reference, target.rtol, target.atol)

    def estimates(self, run: CfdRun) -> tuple[LimitEstimate, ...]:
        """Limit estimates of X⁺, Z⁺, M⁺ from the run's cycle means."""
        CV, CH, CM = run.cycle_means()
        return tuple(estimate_limit(v) for v in (CH, -CV, CM))

    def settled(self, run: CfdRun) -> bool:
        """Whether every response is known to its tolerance (two cycles at least)."""
        if run.steps // run.spc < 2:
            return False
        return settled(self.estimates(run), self.reference, self.rtol, self.atol)

    def __call__(self, run: CfdRun) -> bool:
        done = run.steps // run.spc
        cfd = run.case["cfd"]
        return done >= cfd["max_cycles"] or (done >= cfd["min_cycles"] and self.settled(run))

    def describe(self, run: CfdRun) -> str:
        """Each response with its error and tolerance, and the verdict."""
        if run.steps // run.spc < 2:
            return "the response is judged from cycle 2 on"
        parts = []
        for name, e, r in zip(("X+", "Z+", "M+"), self.estimates(run), self.reference):
            resp = e.value - r
            parts.append(f"{name} {resp:+.4f} +- {e.error:.1e} (tol "
                         f"{tolerance(resp, self.rtol, self.atol):.1e}, {e.method})")
        return ("response " + ", ".join(parts) + " "
                + ("settled" if self.settled(run) else "not settled"))

    def meta(self, run: CfdRun) -> dict[str, Any]:
        """The rule, its tolerances and the final estimates (JSON-ready)."""
        est = self.estimates(run) if run.steps >= run.spc else ()
        return {"rule": "response", "reference": list(self.reference), "rtol": self.rtol,
                "atol": self.atol, "settled": self.settled(run),
                "limit": [e.value for e in est], "error": [e.error for e in est],
                "method": [e.method for e in est]}


class CfdRun:
    """One CFD run of a case at a grid level.

    Build it, optionally :meth:`restart` it from a checkpoint or
    :meth:`start_from` another run's flow, then :meth:`run` it.  The loop
    only steps the solver and records the :class:`History`; what happens
    around it is its :attr:`observers` (progress, checkpoints, field
    output: :class:`Observer`, more may be appended before :meth:`run`) and
    a :class:`StopCriterion`.

    Parameters
    ----------
    case : Case
        The case.
    level : str, optional
        Grid level; default ``cfd.level`` of the case.
    out : path, optional
        Run file (results and checkpoint), rewritten atomically at each
        checkpoint; ``None`` keeps everything in memory.
    progress : callable, optional
        Receives one line of text per reported step and per cycle
        (``print`` by default, ``None`` for silence).
    progress_every : int
        Report every this many steps (cycle summaries always).
    checkpoint_every : int
        Also checkpoint every this many steps (0: at the end of each cycle
        only).
    fields_at : sequence of float
        Cycle phases (0 to 1) at which to write the flow field in every
        cycle (:class:`FieldOutput`).
    fields_out : path, optional
        Prefix of the flow-field files (default: ``out`` without its suffix
        plus ``_fields``).
    fields_body : bool
        Also write the flow field in body axes.
    setup_factory : callable, optional
        ``(case, level, motion, threads) -> Setup``; default :func:`make_setup`.
    motion : object, optional
        The wing's motion, if not the case's kinematics (see :func:`make_setup`).
    threads : int
        The most numba threads the solver may use (0: all of numba's pool;
        :mod:`flapcfd.threads`).
    """

    def __init__(
        self,
        case: Case,
        level: str | None = None,
        *,
        out: str | Path | None = None,
        progress: ProgressFn | None = print,
        progress_every: int = 1,
        checkpoint_every: int = 0,
        fields_at: Sequence[float] = (),
        fields_out: str | Path | None = None,
        fields_body: bool = False,
        setup_factory: SetupFactory | None = None,
        motion: Any = None,
        threads: int = 0,
    ) -> None:
        self.level = level or case["cfd"]["level"]
        self.setup = (setup_factory or make_setup)(case, self.level, motion, threads)
        self.spc = self.setup.steps_per_cycle
        # the stored case shows the level and steps per cycle actually used
        self.case = case.with_values(cfd={"level": self.level, "steps_per_cycle": self.spc})
        self.tau_c = case.ref.tau_c
        self.out = Path(out) if out is not None else None
        self._progress = progress
        self.initial_flow = ""
        self.saved_step: int | None = None
        self.history = History()
        self._in_step = False
        #: The stop criterion of the current (or last) :meth:`run`.
        self.stop_rule: StopCriterion | None = None
        self.observers: list[Observer] = [StepProgress(progress_every),
                                          Checkpoints(checkpoint_every)]
        if fields_at:
            if fields_out is None:
                if self.out is None:
                    raise ValueError("fields_at needs fields_out or out")
                fields_out = self.out.with_name(self.out.stem + "_fields")
            writer = FieldWriter(fields_out, self.setup.nodes, body=fields_body,
                                 case_text=self.case.resolved_text())
            self.observers.append(FieldOutput(writer, fields_at, self.spc))

    # -- set-up --------------------------------------------------------------

    def restart(self, path: str | Path) -> None:
        """Resume from a run file's checkpoint: its histories and the exact
        solver state.  Refused (:class:`RestartMismatch`, naming the keys)
        if the file was written for another case, level or time step."""
        rec = read_record(path)
        there = case_from_text(rec.case_text, f"{path} (stored case)")
        diff = signature_differences(physics_signature(self.case), physics_signature(there))
        if rec.motion != repr(self.setup.motion):
            diff.append(f"motion {rec.motion} there, {self.setup.motion!r} here")
        if diff:
            raise RestartMismatch(
                f"{path}: cannot restart from a run of a different case or level: "
                + "; ".join(diff) + " (to start from its flow only, use it as an initial flow)"
            )
        if rec.state is None:
            raise RestartMismatch(f"{path}: the run file holds no checkpoint")
        self.setup.solver.load_state(rec.state)
        self.history = History.from_arrays(rec.history)
        self.initial_flow = rec.initial_flow
        same = self.out is not None and Path(path).resolve() == self.out.resolve()
        self.saved_step = rec.steps if same else None
        self.say(f"restarted from {path} at step {rec.steps} "
                 f"({rec.steps / self.spc:.4g} cycles)")

    def start_from(self, path: str | Path) -> None:
        """Start from the flow of another run (:func:`initial_flow`: other
        kinematics, controls, body motion, planform, grid level or time
        step), at the end of one of its cycles.  Its histories are not
        taken: this run's time starts at the cycle's end."""
        rec, state, how = initial_flow(path, self.case, self.level, self.setup)
        self.setup.solver.load_state(state)
        self.initial_flow = str(path)
        self.say(f"starting from the flow of {path} (cycle {rec.steps // rec.steps_per_cycle}, "
                 f"level {rec.level}, {rec.steps_per_cycle} steps per cycle)"
                 + (f": {how}" if how else ""))

    # -- state ---------------------------------------------------------------

    @property
    def steps(self) -> int:
        """Completed steps of the run."""
        return len(self.history)

    def cycle_means(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Means of C_V, C_H, C_M over each completed cycle."""
        return tuple(cycle_means(self.history.column(k), self.spc)  # type: ignore[return-value]
                     for k in ("CV", "CH", "CM"))

    def change(self) -> float:
        """Change of the cycle means over the last cycle (:func:`periodic_change`)."""
        return periodic_change(*self.cycle_means())

    @property
    def periodic(self) -> bool:
        """Whether the last two cycle means agree within
        ``cfd.periodic_tolerance``, or, under a stop criterion with a
        ``settled`` test (:class:`SettledResponse`), whether that holds."""
        test = getattr(self.stop_rule, "settled", None)
        if test is not None:
            return bool(test(self))
        return self.change() < self.case["cfd"]["periodic_tolerance"]

    def record(self, status: str, with_state: bool = True) -> RunRecord:
        """The run as a :class:`flapcfd.io.runfile.RunRecord` (with the solver state)."""
        return RunRecord(
            case_text=self.case.resolved_text(),
            level=self.level,
            steps_per_cycle=self.spc,
            tau_c=self.tau_c,
            Re=self.setup.Re,
            dt=self.setup.dt,
            periodic_tolerance=self.case["cfd"]["periodic_tolerance"],
            history=self.history.as_arrays(),
            periodic=self.periodic,
            status=status,
            state=self.setup.solver.state() if with_state else None,
            initial_flow=self.initial_flow,
            motion=repr(self.setup.motion),
            grid_shape=tuple(int(n) for n in self.setup.nodes.shape[:3]),
        )

    def checkpoint(self, status: str = "running") -> None:
        """Write the run file (atomically) with the state after the last step."""
        if self.out is None:
            return
        self.out.parent.mkdir(parents=True, exist_ok=True)
        write_run(self.out, self.record(status))
        self.saved_step = self.steps

    def result(self, status: str = "finished") -> RunResult:
        """Histories and cycle means as a :class:`RunResult`."""
        meta: dict[str, Any] = ({} if self.out is None else
                                {"path": str(self.out), "checkpoint": str(self.out)})
        describe = getattr(self.stop_rule, "meta", None)
        if describe is not None:
            meta["stop"] = describe(self)
        return record_result(self.record(status, with_state=False), **meta)

    # -- stepping ------------------------------------------------------------

    def say(self, line: str) -> None:
        """One line of progress (nothing when the run is silent)."""
        if self._progress is not None:
            self._progress(line)

    def _where(self, n: int) -> str:
        c, s = divmod(n - 1, self.spc)
        return f"step {n} (cycle {c + 1}, step {s + 1} of {self.spc})"

    def _diverged(self, n: int, reason: str, cell: tuple[int, ...] | None) -> RunDiverged:
        if self.saved_step is not None:
            kept = f"the last good checkpoint (step {self.saved_step}) is kept in {self.out}"
        elif self.out is not None:
            kept = f"no checkpoint had been written to {self.out} yet"
        else:
            kept = "no run file was requested, nothing was saved"
        return RunDiverged(f"run diverged at {self._where(n)}: {reason}; {kept}", n, cell,
                           str(self.out) if self.saved_step is not None else None)

    def _worst_cell(self) -> tuple[tuple[int, ...], str]:
        f = self.setup.solver.fields()
        speed = np.linalg.norm(np.asarray(f["u"]), axis=-1)
        bad = ~np.isfinite(speed) | ~np.isfinite(np.asarray(f["p"]))
        flat = int(np.argmax(bad)) if bad.any() else int(np.nanargmax(speed))
        cell = tuple(int(i) for i in np.unravel_index(flat, speed.shape))
        x = np.asarray(f["xc"])[cell]
        what = "first non-finite value" if bad.any() else f"largest |u| = {speed[cell]:.3g}"
        return cell, f"{what} in cell (i, j, k) = {cell} at x = ({x[0]:.3g}, {x[1]:.3g}, " \
                     f"{x[2]:.3g}) c"

    def _advance(self) -> tuple[Any, dict[str, Any]]:
        """One time step: solve, check, compute coefficients, record; returns
        the solver's step information and the history row."""
        solver = self.setup.solver
        n = self.steps + 1
        start = time.perf_counter()
        self._in_step = True
        try:
            info = solver.step()
            solver.check_finite()
        except self.setup.divergence_error as exc:
            cell = getattr(exc, "cell", None) or self._worst_cell()[0]
            raise self._diverged(n, str(exc), cell) from exc
        if not math.isfinite(info.res) or info.res > BLOWUP_FACTOR * info.res0:
            cell, where = self._worst_cell()
            raise self._diverged(
                n, f"residual blow-up, {info.res:.3g} after {info.n_sub} sub-iterations from "
                f"{info.res0:.3g}; {where}", cell)
        F_w, M_w = (np.array(v, dtype=np.float64) for v in solver.loads())
        CV, CH, CM = self.setup.coefficients(info.t, F_w, M_w)
        if not all(map(math.isfinite, (CV, CH, CM))):
            cell, where = self._worst_cell()
            raise self._diverged(n, f"non-finite loads (C_V, C_H, C_M = {CV}, {CH}, {CM}); "
                                 f"{where}", cell)
        row = dict(t=n / self.spc, CV=CV, CH=CH, CM=CM, n_sub=int(info.n_sub),
                   residual0=float(info.res0), residual=float(info.res), div=float(info.div),
                   converged=bool(info.converged), wall_s=time.perf_counter() - start,
                   F_w=F_w, M_w=M_w)
        # one append: the history and the solver state change together
        self.history.append(**row)
        self._in_step = False
        return info, row

    def _resume_hint(self) -> str:
        level = f" --level {self.level}"
        return f"resume with: flapcfd run {self.case.source}{level} --restart {self.out}"

    def _interrupted(self, mid_step: bool) -> RunInterrupted:
        if self.out is None:
            return RunInterrupted(f"interrupted after step {self.steps}; no run file was "
                                  "requested, nothing was saved", None)
        if not mid_step:
            self.checkpoint("interrupted")
            return RunInterrupted(f"interrupted: checkpoint of step {self.steps} "
                                  f"({self.steps / self.spc:.4g} cycles) written to {self.out}; "
                                  + self._resume_hint(), self.steps)
        if self.saved_step is None:
            return RunInterrupted(f"interrupted during step {self.steps + 1}; no checkpoint "
                                  "had been written yet", None)
        return RunInterrupted(f"interrupted during step {self.steps + 1}, whose flow is "
                              f"incomplete: the last checkpoint (step {self.saved_step}) is "
                              f"kept in {self.out}; " + self._resume_hint(), self.saved_step)

    def run(self, cycles: int | None = None, stop: StopCriterion | None = None) -> RunResult:
        """Step until the stop criterion holds at the end of a cycle:
        ``stop``, or :class:`FixedCycles` of ``cycles`` (counted from the
        start of the run), or else :class:`PeriodicOrMaxCycles`.

        Raises
        ------
        RunDiverged
            Non-finite flow or loads, or a residual blow-up; the run file
            keeps the last good checkpoint.
        RunInterrupted
            On SIGINT (Ctrl-C) or KeyboardInterrupt, after saving the last
            completed step when that is possible.
        """
        if stop is None:
            stop = FixedCycles(cycles) if cycles is not None else PeriodicOrMaxCycles()
        self.stop_rule = stop

        def note(line: str) -> None:
            print(line, file=sys.stderr, flush=True)

        def complete() -> bool:
            return self.steps > 0 and self.steps % self.spc == 0 and stop(self)

        global _KERNELS_READY
        compiles = getattr(self.setup.solver, "jit", False) and not _KERNELS_READY
        if compiles:
            self.say("preparing the solver kernels: loaded from numba's cache, or compiled on "
                     "the first run on this machine (about 2-4 min on 2 cores, once; "
                     "`flapcfd compile CASE` does it ahead)")
        threads = getattr(self.setup.solver, "threads", None)
        ni, nj, nk = self.setup.nodes.shape[:3]
        self.say(f"level {self.level}: {ni}x{nj}x{nk} nodes, {self.spc} steps per cycle"
                 + (f", {threads} numba thread(s)" if threads is not None else ""))
        with _deferred_sigint(note) as sigint:
            try:
                while not complete():
                    if sigint.pending:
                        raise KeyboardInterrupt
                    info, row = self._advance()
                    if compiles:
                        compiles, _KERNELS_READY = False, True
                        if row["wall_s"] > 10.0:
                            self.say(f"solver kernels ready after {row['wall_s']:.0f} s "
                                     "(compiled and cached; later runs start at once)")
                    for obs in self.observers:
                        obs.step(self, info, row)
                    if self.steps % self.spc == 0:
                        done = stop(self)
                        for obs in self.observers:
                            obs.cycle(self, done)
            except KeyboardInterrupt:
                raise self._interrupted(self._in_step) from None
        for obs in self.observers:
            obs.finish(self)
        state = ("periodic" if self.periodic else "not periodic") if getattr(
            stop, "settled", None) is None else ("settled" if self.periodic else "not settled")
        self.say(f"finished after {self.steps // self.spc} cycles ({state})"
                 + (f"; results in {self.out}" if self.out is not None else ""))
        return self.result()


def run_case(
    case: Case,
    level: str | None = None,
    cycles: int | None = None,
    out: str | Path | None = None,
    restart: str | Path | None = None,
    progress: ProgressFn | None = print,
    checkpoint_every: int = 0,
    *,
    initial_flow: str | Path | None = None,
    progress_every: int = 1,
    fields_at: Sequence[float] = (),
    fields_out: str | Path | None = None,
    fields_body: bool = False,
    setup_factory: SetupFactory | None = None,
    motion: Any = None,
    threads: int = 0,
    stop: StopCriterion | None = None,
) -> RunResult:
    """Run a case through its kinematics until periodic (or for ``cycles``,
    or until ``stop`` says it is complete).

    Parameters
    ----------
    case : Case
        The case.
    level : str, optional
        Grid level; default the case's ``cfd.level``.
    cycles : int, optional
        Run until exactly this many cycles are complete (restarts included);
        default: until periodic after ``cfd.min_cycles``, at most
        ``cfd.max_cycles``.
    out : path, optional
        Run file; default ``restart`` when restarting, else none.
    restart : path, optional
        Resume this run file's checkpoint (same case, level and time step).
    progress : callable, optional
        Receives each progress line; ``None`` for silence.
    checkpoint_every : int
        Extra checkpoints every this many steps (0: only at cycle ends).
    initial_flow : path, optional
        Start from the flow of this run file (a periodic flow of another
        case on the same grid); its histories are not taken.
    progress_every : int
        Report every this many steps.
    fields_at, fields_out, fields_body
        Flow-field output, see :class:`CfdRun`.
    setup_factory : callable, optional
        ``(case, level, motion, threads) -> Setup``; default :func:`make_setup`.
    motion : object, optional
        The wing's motion, if not the case's kinematics (see :func:`make_setup`).
    threads : int
        Numba threads of the solver (0: all of numba's pool).
    stop : StopCriterion, optional
        When the run is complete (e.g. :class:`SettledResponse`); instead
        of ``cycles`` and the periodicity test.

    Returns
    -------
    RunResult
        ``meta`` holds the level, steps per cycle, tau_c, Re, dt, the
        convergence histories, the raw loads, and ``checkpoint`` (the run
        file) when one was written.
    """
    if restart is not None and initial_flow is not None:
        raise ConfigError("give restart or initial_flow, not both")
    if stop is not None and cycles is not None:
        raise ConfigError("give cycles or stop, not both")
    if out is None and restart is not None:
        out = restart
    r = CfdRun(case, level, out=out, progress=progress, progress_every=progress_every,
               checkpoint_every=checkpoint_every, fields_at=fields_at, fields_out=fields_out,
               fields_body=fields_body, setup_factory=setup_factory, motion=motion,
               threads=threads)
    if restart is not None:
        r.restart(restart)
    elif initial_flow is not None:
        r.start_from(initial_flow)
    return r.run(cycles, stop=stop)
