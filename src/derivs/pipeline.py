"""The end-to-end pipeline: trim, series, fits, derivatives, linear analysis.

:func:`run_pipeline` orchestrates; the work is done by :mod:`derivs.trim`,
:mod:`derivs.series`, :mod:`derivs.fit` and :mod:`derivs.linear`, and every
aerodynamic evaluation goes through an :class:`~derivs.aero.AeroModel`.

- Every finished evaluation is saved at once in the results file's run store
  (:mod:`derivs.store`); a pipeline started again on the same file takes
  finished runs from there, so a killed pipeline resumes where it stopped.
- The trim starts where ``[trim] start`` says, unless the file holds a
  finished trim asked for another path: then from that trim's best stored
  run (:func:`trim_start`).
- Independent evaluations (the finite-difference points of the trim and all
  points of the series) are spread over MPI ranks when the command runs under
  ``mpiexec`` with more than one process (:func:`mpi_world`).  Rank 0 owns the
  store, evaluates too and hands out the points one at a time; the other
  ranks only evaluate.  Without MPI the same points run one after another.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from flapcfd.case import Case
from flapcfd.results import RunResult
from flapcfd.settling import ResponseTarget, settled

from derivs._version import summary_header
from derivs.aero import AeroModel
from derivs.parallel import MPIExecutor, SerialExecutor, Task
from derivs.problem import VARIABLES, EvalPoint
from derivs.resultsfile import open_results, read_equilibrium, write_equilibrium, write_pipeline
from derivs.case import DerivsCase
from derivs.derivset import DerivativeSet
from derivs.linear import LinearAnalysis, analyze
from derivs.series import Series, build_series, derivative_set, run_limits, series_points
from derivs.uncertainty import Uncertainty, derivative_uncertainty
from derivs.store import RunStore
from derivs.trim import Equilibrium, TrimError, trim, trim_request

__all__ = [
    "PipelineResult",
    "run_pipeline",
    "default_output",
    "Progress",
    "trim_start",
    "requested_start",
    "TRIM_STARTS",
    "series_order",
]

Log = Callable[[str], None]


def log_stderr(line: str) -> None:
    """Default progress sink: one line on standard error."""
    print(line, file=sys.stderr, flush=True)


def default_output(case_name: str, model_name: str, level: str | None = None) -> Path:
    """``results/<case>-<model>.h5``, or ``results/<case>-<model>-<level>.h5``
    when a level is chosen on the command line."""
    tail = f"-{level}" if level else ""
    return Path("results") / f"{case_name}-{model_name}{tail}.h5"


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Progress of the whole job: evaluations done and left, elapsed time and
    the time left (mean wall time of the evaluations so far, shared over the
    ranks).  While the trim runs the total is an estimate (``~``): its number
    of steps is not known in advance."""

    def __init__(self, log: Log, ranks: int, trim_guess: int, n_series: int) -> None:
        self.log = log
        self.ranks = ranks
        self.n_series = n_series
        self.planned = trim_guess + n_series
        self.exact = False
        self.done = 0
        self.walls: list[float] = []
        self.t0 = time.monotonic()

    def trim_done(self) -> None:
        """The trim has finished: what is left are the series."""
        self.planned = self.done + self.n_series
        self.exact = True

    def _count(self, n: int) -> None:
        self.done += n
        if not self.exact:  # the trim needs at least one more evaluation
            self.planned = max(self.planned, self.done + 1 + self.n_series)

    def _tail(self) -> str:
        left = self.planned - self.done
        about = "" if self.exact else "~"
        text = f"{about}{left} left, elapsed {_hms(time.monotonic() - self.t0)}"
        if self.walls and left:
            mean = sum(self.walls) / len(self.walls)
            text += f", {about or '~'}{_hms(left * mean / self.ranks)} to go"
        return text

    def reused(self, n: int, path: Path) -> None:
        """``n`` evaluations were found finished in the store."""
        self._count(n)
        self.log(f"[derivs] reused {n} finished run(s) from {path}; {self._tail()}")

    def finished(self, label: str, wall: float, rank: int) -> None:
        """One evaluation finished after ``wall`` seconds on ``rank``."""
        self._count(1)
        self.walls.append(wall)
        total = f"{self.planned}" if self.exact else f"~{self.planned}"
        self.log(f"[derivs] evaluation {self.done}/{total} done: {label} ({wall:.1f} s, rank "
                 f"{rank}); {self._tail()}")


# ---------------------------------------------------------------------------
# evaluations through the store


class Evaluator:
    """Evaluates batches of points, taking finished ones from the store and
    saving every new one there as soon as it finishes.

    A stored series run whose response has not settled to the batch's
    ``target`` is continued instead of reused where ``can_continue`` (the
    model's :meth:`derivs.aero.CFDAero.can_continue`) says it may run more
    beats: so raising ``[cfd] max_cycles`` or tightening the ``[series]``
    response tolerances and running the pipeline again continues exactly
    the runs that need it, from their own checkpoints."""

    def __init__(self, store: RunStore, executor: SerialExecutor | MPIExecutor,
                 progress: Progress,
                 can_continue: Callable[[RunResult], bool] | None = None) -> None:
        self.store = store
        self.executor = executor
        self.progress = progress
        self.can_continue = can_continue
        self.results: dict[str, RunResult] = {}
        self.n_evaluated = 0
        self.n_reused = 0
        self.n_continued = 0

    def _wants_more(self, result: RunResult, target: ResponseTarget | None) -> bool:
        if target is None or self.can_continue is None or not self.can_continue(result):
            return False
        limits = run_limits(result)
        return not settled([limits[f] for f in ("X", "Z", "M")], target.reference, target.rtol,
                           target.atol)

    def __call__(self, points: Sequence[EvalPoint], labels: Sequence[str] | None = None,
                 target: ResponseTarget | None = None) -> list[RunResult]:
        """Results of ``points`` (in order), evaluating those not finished yet
        (with ``target``, what their responses are judged against)."""
        labels = labels or [f"trim at {p.describe()}" for p in points]
        pending: list[Task] = []
        reused = 0
        for point, label in zip(points, labels):
            key = point.key()
            if key in self.results or any(p.key() == key for p, _ in pending):
                continue
            stored = self.store.get(point)
            if stored is not None and self._wants_more(stored, target):
                self.n_continued += 1
                pending.append((point, f"{label} (continued: not settled after "
                                       f"{len(stored.cycle_CV)} beats)"))
            elif stored is not None:
                self.results[key] = stored
                reused += 1
            else:
                pending.append((point, label))
        if reused:
            self.n_reused += reused
            self.progress.reused(reused, self.store.path)
        if pending:
            self.executor.run(pending, self.store.nearest_restart, self._done, target=target)
        return [self.results[p.key()] for p in points]

    def _done(self, point: EvalPoint, label: str, result: RunResult, wall: float,
              rank: int) -> None:
        self.store.save(point, result, wall, replace=True)
        self.results[point.key()] = result
        self.n_evaluated += 1
        self.progress.finished(label, wall, rank)


# ---------------------------------------------------------------------------
# the result


@dataclass
class PipelineResult:
    """Everything one pipeline produced.

    Attributes
    ----------
    case_name, case_source, model_name : str
        The case, the file it came from and the aerodynamic model.
    out : Path
        The results file.
    equilibrium : Equilibrium
    series : dict of str to Series
        By variable, in :data:`derivs.problem.VARIABLES` order.
    derivatives : DerivativeSet
    analysis : LinearAnalysis
    n_evaluated, n_reused : int
        Evaluations made by this pipeline and taken from the store.
    n_continued : int
        Of the evaluations made, stored series runs continued for more beats
        because their response had not settled (:class:`Evaluator`).
    uncertainty : Uncertainty or None
        The derivatives' and the modes' error bars (:mod:`derivs.uncertainty`).
    """

    case_name: str
    case_source: str
    model_name: str
    out: Path
    equilibrium: Equilibrium
    series: dict[str, Series]
    derivatives: DerivativeSet
    analysis: LinearAnalysis
    n_evaluated: int
    n_reused: int
    uncertainty: Uncertainty | None = None
    n_continued: int = 0

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the linear analysis's summary plus ``equilibrium``,
        ``derivatives`` (``stability``, ``control`` by name, ``uncertainty``
        by name in the derivatives' units, ``uncertainty_parts``, ``by_beat``,
        ``uncertainty_combination``, ``compare``), ``fits`` (residual,
        standard error and beat-convergence error of each derivative), each
        mode's ``uncertainty`` and the evaluation counts."""
        out = {**summary_header("derivs-run-summary"), **self.analysis.summary()}
        fits: dict[str, Any] = {}
        for s in self.series.values():
            fits.update(s.summary()["fits"])
        out.update({
            "case": self.case_name,
            "aero_model": self.model_name,
            "results_file": str(self.out),
            "equilibrium": self.equilibrium.summary(),
            "derivatives": self.derivatives.summary(),
            "fits": fits,
            "evaluations": {"evaluated": self.n_evaluated, "reused": self.n_reused,
                            "continued": self.n_continued},
        })
        if self.uncertainty is not None:
            u = self.uncertainty.summary(self.derivatives.wingbeat_frequency_hz)
            out["derivatives"].update({
                "uncertainty": u["total"], "uncertainty_parts": u["parts"],
                "uncertainty_combination": u["combination"], "by_beat": u["by_beat"],
                "compare": u["compare"]})
            for mode, mu in zip(out["modes"], u["modes"]):
                mode["uncertainty"] = mu
        return out

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`summary` as strict JSON."""
        return json.dumps(self.summary(), indent=indent, allow_nan=False)

    def text_summary(self) -> str:
        """Equilibrium, derivative tables and modes as text."""
        from derivs import linear_report  # matplotlib comes with it: only when asked for

        e = self.equilibrium.summary()
        r = e["residuals"]
        head = (f"{self.case_name} ({self.model_name}): equilibrium alpha_d "
                f"{e['alpha_d_deg']:.3f}, alpha_u {e['alpha_u_deg']:.3f}, phi_bar "
                f"{e['phi_bar_deg']:.3f} deg; residuals X+ "
                f"{r['X']:+.1e}, Z+ + W+ {r['Z_plus_W']:+.1e}, M+ {r['M']:+.1e} after "
                f"{e['iterations']} step(s)")
        parts = [head, linear_report.derivatives_section(self.derivatives),
                 linear_report.modes_section(self.analysis),
                 f"results: {self.out}  ({self.n_evaluated} evaluated, {self.n_reused} reused)"]
        return "\n\n".join(parts) + "\n"


# ---------------------------------------------------------------------------
# orchestration


def _quasi_steady_start(case: Case) -> EvalPoint:
    """The case's point in hover with the quasi-steady equilibrium's αd, αu, φ̄."""
    from derivs.aero_qs import quasi_steady_initial_guess

    alpha_d, alpha_u, phi_bar = quasi_steady_initial_guess(case)
    return replace(EvalPoint.from_case(case), alpha_d=alpha_d, alpha_u=alpha_u, phi_bar=phi_bar)


#: ``[trim] start`` (:data:`derivs.trim.TRIM_START_NAMES`): the point each
#: rule asks the trim to start from.  Both keep the case's stroke amplitude Φ
#: (with its ``[controls]``) and body motion (zero: the pipeline refuses any
#: other).
TRIM_STARTS: dict[str, Callable[[Case], EvalPoint]] = {
    "case": EvalPoint.from_case,
    "quasi-steady": _quasi_steady_start,
}


def requested_start(dcase: DerivsCase) -> EvalPoint:
    """The point the case's ``[trim] start`` rule asks the trim to start from.

    Raises
    ------
    derivs.trim.TrimError
        ``start = "quasi-steady"`` and the quasi-steady trim did not converge.
    """
    return TRIM_STARTS[dcase.trim.start](dcase.case)


def trim_start(store: RunStore, requested: EvalPoint, request: dict[str, Any], rule: str,
               W_plus: float) -> tuple[EvalPoint, str]:
    """Where the trim of a pipeline on ``store`` starts, and why.

    Decided by the file's last finished trim (``equilibrium/``, written when
    a trim ends, converged or not), which stays as it is until the next trim
    ends, so a trim cut short by a kill resumes from the same start and
    replays its stored path:

    - no finished trim (a new file, or its first trim was cut short):
      ``requested``;
    - one asked for the same path (equal :func:`derivs.trim.trim_request`:
      a re-run, a resume of the series, another tolerance or iteration
      limit): its start again, so the trim replays it from the store;
    - one asked for another path: its stored periodic evaluation with the
      smallest max(|X̄⁺|, |Z̄⁺ + W⁺|, |M̄⁺|) among those at the requested Φ
      and body motion (``"stored"``), or ``requested`` when there is none.

    Parameters
    ----------
    store
        The open run store of the results file.
    requested
        The start the ``[trim] start`` rule gives.
    request
        :func:`derivs.trim.trim_request` of ``requested`` and the settings.
    rule
        The ``[trim] start`` rule.
    W_plus
        Non-dimensional weight, for the residuals.

    Returns
    -------
    point : EvalPoint
        The start.
    start_from : str
        ``rule``, ``"stored"``, or the earlier trim's when replaying it.
    """
    with open_results(store.path) as f:
        eq = read_equilibrium(f)
    if eq is None:
        return requested, rule
    # an equilibrium written before trims recorded their request counts
    # as one asked for another path
    if eq.request is not None and eq.request == request:
        return eq.start(), str(eq.start_from)
    keys = eq.keys
    records = {r.key: r for r in store.records()}
    best, best_r = None, math.inf
    for key in keys:
        rec = records.get(key)
        if rec is None or not rec.periodic:
            continue
        p = rec.point
        if replace(p, alpha_d=requested.alpha_d, alpha_u=requested.alpha_u,
                   phi_bar=requested.phi_bar).key() != requested.key():
            continue  # another stroke amplitude or body motion: not a start of this trim
        r = max(abs(rec.X), abs(rec.Z + W_plus), abs(rec.M))
        if r < best_r:
            best, best_r = p, r
    return (requested, rule) if best is None else (best, "stored")


#: How the log and the pages name where a trim started (``equilibrium`` attribute
#: ``start_from``).
START_TEXT = {"case": "the case's kinematics", "quasi-steady": "the quasi-steady equilibrium",
               "stored": "the best stored run of the file's earlier trim"}


def _make_executor(comm: Any | None, model: AeroModel, log: Log) -> SerialExecutor | MPIExecutor:
    return SerialExecutor(model, log) if comm is None else MPIExecutor(comm, model, log)


def run_pipeline(dcase: DerivsCase, model: AeroModel, out: str | Path, *,
                 comm: Any | None = None, log: Log = log_stderr,
                 compare: str | Path | None = None) -> PipelineResult | None:
    """Trim, series, fits, derivatives and linear analysis of a case.

    Parameters
    ----------
    dcase
        The case with its validated ``derivs`` tables.
    model
        The aerodynamic model of every evaluation.
    out
        Results file (created, or resumed when it holds finished runs of the
        same model and settings).
    comm
        An MPI communicator to spread evaluations over (see
        :func:`mpi_world`), or ``None`` to run serially.  Every rank calls
        this function; only rank 0 gets the result.
    log
        Receives the progress lines.
    compare
        Another grid level's results file (or a derivative set): the change
        of each derivative from it is the ``level`` part of its error bar.

    Returns
    -------
    PipelineResult or None
        ``None`` on MPI ranks other than 0.

    Raises
    ------
    derivs.store.StoreLockedError
        Another pipeline is writing ``out``.
    derivs.store.StoreMismatchError
        ``out`` holds runs of another model or other settings.
    PipelineError
        An evaluation failed on another rank.
    derivs.trim.TrimError
        The trim did not converge (its history is written to ``out`` first).
    """
    out = Path(out)
    executor = _make_executor(comm, model, log)
    if executor.rank != 0:
        executor.serve()
        return None
    try:
        return _run(dcase, model, out, executor, log, compare)
    finally:
        executor.close()


def _run(dcase: DerivsCase, model: AeroModel, out: Path,
         executor: SerialExecutor | MPIExecutor, log: Log,
         compare: str | Path | None = None) -> PipelineResult:
    case = dcase.case
    ref = case.ref
    n_series = dcase.series.n_points
    trim_guess = 4 + (1 if dcase.trim.method == "broyden" else 4)
    requested = requested_start(dcase)
    request = trim_request(requested, dcase.trim)
    with RunStore(out, model.name, model.settings(), {"case": case.resolved_text()},
                  model.description) as store:
        progress = Progress(log, executor.size, trim_guess, n_series)
        log(f"[derivs] {case.name}: aerodynamic model {model.name}, results {out}, "
            f"{executor.size} process(es); {len(store)} finished run(s) stored")
        for line in store.damaged:
            log(f"[derivs] {line}")
        if store.unverified:
            log(f"[derivs] {store.unverified} stored run(s) carry no checksum (written before "
                "checksums were recorded): reused unverified")
        evaluate = Evaluator(store, executor, progress,
                             can_continue=getattr(model, "can_continue", None))
        start, start_from = trim_start(store, requested, request, dcase.trim.start, ref.W_plus)
        log(f"[derivs] trim starts from {START_TEXT[start_from]}: {start.describe()}")
        eq = trim(evaluate, start, ref.W_plus, dcase.trim, log=lambda s: log(f"[derivs] {s}"),
                  start_from=start_from, requested=requested)
        progress.trim_done()
        with store.transaction() as f:
            write_equilibrium(f, eq)
        if not eq.converged:
            raise TrimError(
                f"{case.source}: trim did not converge in {eq.iterations} iterations: "
                f"residuals X+ {eq.residual[0]:+.3g}, Z+ + W+ {eq.residual[1]:+.3g}, M+ "
                f"{eq.residual[2]:+.3g} (tolerance {eq.tolerance}); the history is in "
                f"{out}:equilibrium", eq)
        pts = series_points(eq.point, dcase.series)
        tasks = series_order(pts, eq.point)
        flat = [p for _, p in tasks]
        labels = [f"series {var} {_offset_text(var, p, eq.point)}" for var, p in tasks]
        eq_limits = run_limits(eq.result)
        target = ResponseTarget(reference=tuple(eq_limits[f].value for f in ("X", "Z", "M")),
                                rtol=dcase.series.response_rtol,
                                atol=dcase.series.response_atol)
        results = evaluate(flat, labels, target=target)
        by_key = dict(zip((p.key() for p in flat), results))
        series = {var: build_series(var, eq.point, eq.result, pts[var],
                                    [by_key[p.key()] for p in pts[var]], dcase.series.fit_order)
                  for var in VARIABLES}
        dset = derivative_set(series, ref, name=f"{case.name}-{model.name}",
                              description=f"derivatives of {case.name} from the {model.name} "
                                          "model by the derivs pipeline",
                              source=f"{out}:derivatives")
        other = None
        if compare is not None:
            from derivs.resultsfile import load_derivative_set

            other = load_derivative_set(compare)
        result = PipelineResult(
            case_name=case.name, case_source=case.source, model_name=model.name,
            out=out, equilibrium=eq, series=series, derivatives=dset,
            analysis=analyze(dset, dcase.analysis), n_evaluated=evaluate.n_evaluated,
            n_reused=evaluate.n_reused, n_continued=evaluate.n_continued,
            uncertainty=derivative_uncertainty(series, dset, other,
                                               "" if compare is None else str(compare)),
        )
        with store.transaction() as f:
            write_pipeline(f, result)
        log(f"[derivs] done: {evaluate.n_evaluated} evaluated ({evaluate.n_continued} of them "
            f"continued), {evaluate.n_reused} reused; "
            f"results in {out}")
    return result


def series_order(points: dict[str, list[EvalPoint]],
                 origin: EvalPoint) -> list[tuple[str, EvalPoint]]:
    """The series points in the order they are handed out: the smallest
    offset of every series first (in :data:`~derivs.problem.VARIABLES` order),
    then the next smallest of every series, and so on.

    Each CFD run starts from the flow of the nearest finished periodic run
    (:meth:`derivs.store.RunStore.nearest_restart`), so the points of the
    next round start from their series neighbours of the round before
    (u⁺ = 0.1 from u⁺ = 0.05, already finished by then) instead of from the
    equilibrium: a smaller change, fewer cycles to periodic.  Within a round
    the offsets of a series go by magnitude, the negative one first at equal
    magnitude.
    """
    ranked: dict[str, list[EvalPoint]] = {}
    for var in VARIABLES:
        i = VARIABLES.index(var)

        def size(p: EvalPoint) -> tuple[float, float]:
            v = float(p.variable_offsets(origin)[i])
            return round(abs(v), 12), v

        ranked[var] = sorted(points.get(var, []), key=size)
    rounds = max((len(v) for v in ranked.values()), default=0)
    return [(var, ranked[var][k]) for k in range(rounds) for var in VARIABLES
            if k < len(ranked[var])]


def _offset_text(var: str, point: EvalPoint, origin: EvalPoint) -> str:
    v = float(point.variable_offsets(origin)[VARIABLES.index(var)])
    if var in ("u", "w", "q"):
        return f"{v:+.3f}"
    return f"{math.degrees(v):+.2f} deg"


def with_level(dcase: DerivsCase, level: str | None) -> DerivsCase:
    """The case with ``[cfd] level`` replaced (``None`` keeps the case's)."""
    if level is None:
        return dcase
    return replace(dcase, case=dcase.case.with_values(cfd={"level": level}))
