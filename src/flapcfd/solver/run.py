"""A CFD run as a user drives it: time steps grouped into wing-beat cycles,
coefficient histories and cycle means, the periodicity test, progress on
the terminal, atomic checkpoints, exact restarts, divergence and interrupt
handling, and flow-field output.

The run only orchestrates (SPEC §7 outputs): the flow solver
(:class:`flapcfd.solver.flow.FlowSolver`) advances the flow, :mod:`flapcfd.wing.loads`
turns the right wing's loads into C_V, C_H, C_M of both wings about the CM,
:func:`flapcfd.results.cycle_means` averages them and :mod:`flapcfd.io.runfile`
writes the files.  What a run drives is a :class:`Setup`, built from the
case by :func:`make_setup`; a test or a validation study can pass its own
``setup_factory``.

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
from typing import Any

import numpy as np

from flapcfd.case import Case, case_from_text, physics_signature, signature_differences
from flapcfd.config import ConfigError
from flapcfd.io.fields import FieldWriter
from flapcfd.io.runfile import HISTORY_KEYS, RunRecord, read_record, record_result, write_run
from flapcfd.results import RunResult, cycle_means, periodic_change

__all__ = [
    "Setup",
    "make_setup",
    "CfdRun",
    "run_case",
    "RunDiverged",
    "RunInterrupted",
    "RestartMismatch",
]

ProgressFn = Callable[[str], Any]

#: Case keys that fix the grid: an initial flow must agree on them.
GRID_KEYS = (
    ("insect", "wing_length_mm"),
    ("insect", "mean_chord_mm"),
    ("insect", "wing_area_mm2"),
    ("insect", "r2_over_R"),
    ("wing", "planform"),
    ("wing", "planform_table"),
    ("wing", "thickness_over_chord"),
    ("wing", "pitch_axis"),
    ("cfd", "level"),
)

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


class CfdRun:
    """One CFD run of a case at a grid level.

    Build it, optionally :meth:`restart` it from a checkpoint or
    :meth:`start_from` another run's flow, then :meth:`run` it.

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
        cycle, so that the files end up holding the last cycle; phase 0 is
        the end of a cycle, like phase 1.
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
        Numba threads of the solver (0: all of numba's pool).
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
        if progress_every < 1 or checkpoint_every < 0:
            raise ValueError("progress_every must be >= 1 and checkpoint_every >= 0")
        self.level = level or case["cfd"]["level"]
        self.setup = (setup_factory or make_setup)(case, self.level, motion, threads)
        self.spc = self.setup.steps_per_cycle
        # the stored case shows the level and steps per cycle actually used
        self.case = case.with_values(cfd={"level": self.level, "steps_per_cycle": self.spc})
        self.tau_c = case.ref.tau_c
        self.out = Path(out) if out is not None else None
        self._progress = progress
        self.progress_every = progress_every
        self.checkpoint_every = checkpoint_every
        self.initial_flow = ""
        self.saved_step: int | None = None
        self._rows: list[tuple] = []
        self._in_step = False
        self._field_steps = self._phase_steps(fields_at)
        self._fields: FieldWriter | None = None
        if self._field_steps:
            if fields_out is None:
                if self.out is None:
                    raise ValueError("fields_at needs fields_out or out")
                fields_out = self.out.with_name(self.out.stem + "_fields")
            self._fields = FieldWriter(fields_out, self.setup.nodes, body=fields_body)

    # -- set-up --------------------------------------------------------------

    def _phase_steps(self, phases: Sequence[float]) -> dict[int, float]:
        steps = {}
        for ph in phases:
            if not 0.0 <= ph <= 1.0:
                raise ValueError(f"field output phase {ph} is outside [0, 1] (cycles)")
            s = round(ph * self.spc) % self.spc
            steps[s] = (s or self.spc) / self.spc
        return steps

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
        h = rec.history
        self._rows = [tuple(h[k][n] for k in HISTORY_KEYS) for n in range(rec.steps)]
        self.initial_flow = rec.initial_flow
        same = self.out is not None and Path(path).resolve() == self.out.resolve()
        self.saved_step = rec.steps if same else None
        self._say(f"restarted from {path} at step {rec.steps} "
                  f"({rec.steps / self.spc:.4g} cycles)")

    def start_from(self, path: str | Path) -> None:
        """Start from the flow of another run (other kinematics, controls or
        body motion; same grid and time step), at the end of one of its
        cycles.  Its histories are not taken: this run's time starts at 0."""
        rec = read_record(path)
        there = case_from_text(rec.case_text, f"{path} (stored case)").tables
        diff = _differences(self.case.tables, there, GRID_KEYS)
        if not math.isclose(rec.dt, self.setup.dt, rel_tol=1e-12):
            diff.append(f"time step dt = {rec.dt!r} there, {self.setup.dt!r} here "
                        "(cfd.steps_per_cycle or the stroke amplitude differ)")
        if diff:
            raise RestartMismatch(f"{path}: cannot start from the flow of a run on another "
                                  "grid or time step: " + "; ".join(diff))
        if rec.state is None or rec.steps == 0 or rec.steps % rec.steps_per_cycle:
            raise RestartMismatch(f"{path}: an initial flow must be a checkpoint at the end of "
                                  f"a cycle (this one is at step {rec.steps})")
        self.setup.solver.load_state(rec.state)
        self.initial_flow = str(path)
        self._say(f"starting from the flow of {path} (cycle {rec.steps // rec.steps_per_cycle})")

    # -- state ---------------------------------------------------------------

    @property
    def steps(self) -> int:
        """Completed steps of the run."""
        return len(self._rows)

    def history(self) -> dict[str, np.ndarray]:
        """Per-step histories, keys :data:`flapcfd.io.runfile.HISTORY_KEYS`."""
        cols = list(zip(*self._rows)) if self._rows else [()] * len(HISTORY_KEYS)
        out = {}
        for key, col in zip(HISTORY_KEYS, cols):
            shape = (0, 3) if key in ("F_w", "M_w") else (0,)
            out[key] = np.array(col) if col else np.zeros(shape)
        return out

    def cycle_means(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Means of C_V, C_H, C_M over each completed cycle."""
        cols = [np.array([r[i] for r in self._rows]) for i in (1, 2, 3)]
        return tuple(cycle_means(c, self.spc) for c in cols)  # type: ignore[return-value]

    def change(self) -> float:
        """Change of the cycle means over the last cycle (:func:`periodic_change`)."""
        return periodic_change(*self.cycle_means())

    @property
    def periodic(self) -> bool:
        """Whether the last two cycle means agree within ``cfd.periodic_tolerance``."""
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
            history=self.history(),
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
        meta = {} if self.out is None else {"path": str(self.out), "checkpoint": str(self.out)}
        return record_result(self.record(status, with_state=False), **meta)

    # -- stepping ------------------------------------------------------------

    def _say(self, line: str) -> None:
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

    def _advance(self) -> None:
        """One time step: solve, check, compute coefficients, record."""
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
        wall = time.perf_counter() - start
        # one append: the history and the solver state change together
        self._rows.append((n / self.spc, CV, CH, CM, int(info.n_sub), float(info.res0),
                           float(info.res), float(info.div), bool(info.converged), wall,
                           F_w, M_w))
        self._in_step = False
        s = (n - 1) % self.spc + 1
        if n % self.progress_every == 0:
            mark = "" if info.converged else " (not converged)"
            drop = info.res / info.res0 if info.res0 > 0 else 0.0
            self._say(f"cycle {(n - 1) // self.spc + 1:3d} step {s:4d}/{self.spc} | sub "
                      f"{info.n_sub:3d} res {info.res:.2e} drop {drop:.1e} div "
                      f"{info.div:.1e}{mark} | CV {CV:+.4f} CH {CH:+.4f} CM {CM:+.4f} | "
                      f"{wall:.3g} s/step")
        if self._fields is not None and s % self.spc in self._field_steps:
            self._write_fields(n, self._field_steps[s % self.spc], info.t)

    def _write_fields(self, n: int, phase: float, t: float) -> None:
        assert self._fields is not None
        fr = self.setup.motion.frame(t) if self._fields.body else None
        cycle = (n - 1) // self.spc + 1
        self._fields.write(f"phase_{phase:.4f}", n / self.spc, self.setup.solver.fields(),
                           R_bw=None if fr is None else fr.R_bw,
                           origin_b=None if fr is None else fr.origin_b,
                           cycle=cycle, phase=phase, step=n)

    def _cycle_summary(self) -> None:
        c = self.steps // self.spc
        rows = self._rows[-self.spc:]
        CV, CH, CM = (m[-1] for m in self.cycle_means())
        change = self.change()
        tol = self.case["cfd"]["periodic_tolerance"]
        flag = "periodic" if change < tol else "not periodic"
        unconv = sum(not r[8] for r in rows)
        note = f", not converged in {unconv} of {self.spc} steps" if unconv else ""
        self._say(f"cycle {c} done: mean CV {CV:+.5f} CH {CH:+.5f} CM {CM:+.5f} | change "
                  f"{change:.2e} (tolerance {tol:g}) {flag} | {sum(r[9] for r in rows):.1f} s, "
                  f"{np.mean([r[4] for r in rows]):.1f} sub-iterations/step{note}")

    def _done(self, cycles: int | None) -> bool:
        if self.steps == 0 or self.steps % self.spc:
            return False
        done = self.steps // self.spc
        if cycles is not None:
            return done >= cycles
        cfd = self.case["cfd"]
        return done >= cfd["max_cycles"] or (done >= cfd["min_cycles"] and self.periodic)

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

    def run(self, cycles: int | None = None) -> RunResult:
        """Step until ``cycles`` cycles are complete (counted from the start
        of the run), or else until periodic after ``cfd.min_cycles`` or at
        ``cfd.max_cycles``.

        Raises
        ------
        RunDiverged
            Non-finite flow or loads, or a residual blow-up; the run file
            keeps the last good checkpoint.
        RunInterrupted
            On SIGINT (Ctrl-C) or KeyboardInterrupt, after saving the last
            completed step when that is possible.
        """
        if cycles is not None and cycles < 1:
            raise ValueError(f"cycles = {cycles}: must be at least 1")

        def note(line: str) -> None:
            print(line, file=sys.stderr, flush=True)

        threads = getattr(self.setup.solver, "threads", None)
        ni, nj, nk = self.setup.nodes.shape[:3]
        self._say(f"level {self.level}: {ni}x{nj}x{nk} nodes, {self.spc} steps per cycle"
                  + (f", {threads} numba thread(s)" if threads is not None else ""))
        with _deferred_sigint(note) as sigint:
            try:
                while not self._done(cycles):
                    if sigint.pending:
                        raise KeyboardInterrupt
                    self._advance()
                    if self.steps % self.spc == 0:
                        self._cycle_summary()
                        if not self._done(cycles):
                            self.checkpoint()
                    elif self.checkpoint_every and self.steps % self.checkpoint_every == 0:
                        self.checkpoint()
            except KeyboardInterrupt:
                raise self._interrupted(self._in_step) from None
        self.checkpoint("finished")
        state = "periodic" if self.periodic else "not periodic"
        self._say(f"finished after {self.steps // self.spc} cycles ({state})"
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
) -> RunResult:
    """Run a case through its kinematics until periodic (or for ``cycles``).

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

    Returns
    -------
    RunResult
        ``meta`` holds the level, steps per cycle, tau_c, Re, dt, the
        convergence histories, the raw loads, and ``checkpoint`` (the run
        file) when one was written.
    """
    if restart is not None and initial_flow is not None:
        raise ValueError("give restart or initial_flow, not both")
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
    return r.run(cycles)
