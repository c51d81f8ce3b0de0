"""Who evaluates the points of a batch: in this process one after another
(:class:`SerialExecutor`) or spread over MPI ranks (:class:`MPIExecutor`),
and how many numba threads each evaluation gets (:func:`evaluation_threads`,
handed to the model's ``evaluate`` explicitly).

MPI is only initialised when an MPI launcher started the command with more
than one process (:func:`mpi_world`).
"""

from __future__ import annotations

import os
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from flapcfd.results import RunResult
from flapcfd.settling import ResponseTarget
from flapcfd.threads import pool_size

from derivs.aero import AeroModel, EvaluationFailed
from derivs.problem import EvalPoint

__all__ = ["PipelineError", "mpi_world", "evaluation_threads", "SerialExecutor", "MPIExecutor",
           "Task"]

Log = Callable[[str], None]

#: Environment variables by which MPI launchers (MPICH/Hydra, Open MPI, PMIx)
#: announce a parallel start; without one of them MPI is never initialised.
_LAUNCHER_VARS = ("PMI_SIZE", "PMI_RANK", "OMPI_COMM_WORLD_SIZE", "PMIX_RANK")


_TAG_TASK, _TAG_RESULT = 1, 2


class PipelineError(RuntimeError):
    """An evaluation failed on another MPI rank."""


def mpi_world() -> Any | None:
    """``MPI.COMM_WORLD`` when started by an MPI launcher with more than one
    process, else ``None`` (and MPI is not initialised at all).

    MPI is initialised here, not at import (``mpi4py.rc.initialize =
    False``), so that only the commands that run in parallel start it.
    """
    if not any(v in os.environ for v in _LAUNCHER_VARS):
        return None
    import mpi4py

    mpi4py.rc.initialize = False
    mpi4py.rc.finalize = True
    from mpi4py import MPI

    if not MPI.Is_initialized():
        MPI.Init()
    comm = MPI.COMM_WORLD
    return comm if comm.Get_size() > 1 else None


Task = tuple[EvalPoint, str]  # point, label


OnDone = Callable[[EvalPoint, str, RunResult, float, int], None]


RestartFor = Callable[[EvalPoint], "str | None"]


def _target(target: ResponseTarget | None) -> dict[str, Any]:
    """``evaluate``'s ``target`` keyword, left out when there is none (so a
    model written before targets existed still serves the trim)."""
    return {} if target is None else {"target": target}


class SerialExecutor:
    """Evaluates the points of a batch one after another in this process."""

    rank, size = 0, 1

    def __init__(self, model: AeroModel, log: Log) -> None:
        self.model = model
        self.log = log

    def run(self, tasks: Sequence[Task], restart_for: RestartFor, on_done: OnDone,
            target: ResponseTarget | None = None) -> None:
        """Evaluate every task on the whole thread pool, calling ``on_done``
        as each finishes; ``target`` goes to every evaluation."""
        for point, label in tasks:
            t0 = time.monotonic()
            result = self.model.evaluate(point, restart_for(point),
                                         progress=lambda line: self.log(f"    {label}: {line}"),
                                         threads=pool_size(), **_target(target))
            on_done(point, label, result, time.monotonic() - t0, 0)

    def close(self) -> None:
        """Nothing to release."""


def evaluation_threads(pool: int, running: int, queued: int, ranks: int) -> int:
    """Numba threads for an evaluation about to start.

    ``running`` evaluations are under way, this one starts and ``queued``
    wait; ``ranks`` processes share ``pool`` threads
    (:func:`flapcfd.threads.pool_size`, the same on every rank).  The evaluations that will run at once split the
    pool: a lone evaluation (a trim step, the last point of a batch) gets all
    of it, a full batch one thread per rank.  The count is fixed when the
    evaluation starts.  Ranks on several machines count as sharing one, which
    never oversubscribes a machine and may leave threads idle.
    """
    at_once = min(ranks, running + 1 + queued)
    return max(1, pool // at_once)


class MPIExecutor:
    """Spreads the points of a batch over the ranks of ``comm``.

    Rank 0 (the caller of :meth:`run`) hands out one point at a time to the
    other ranks, which run :meth:`serve`, and evaluates points itself in
    between; while its own evaluation runs it collects the others' results
    whenever the model reports progress.  Results come back to rank 0, which
    passes them to ``on_done`` (the store) as they arrive.  Each evaluation
    runs on :func:`evaluation_threads` numba threads.
    """

    def __init__(self, comm: Any, model: AeroModel, log: Log) -> None:
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self.model = model
        self.log = log
        self._closed = False

    # -- workers (rank > 0) ----------------------------------------------------
    def serve(self) -> None:
        """Evaluate the points rank 0 sends until it says stop."""
        comm = self.comm
        while True:
            while not comm.Iprobe(source=0, tag=_TAG_TASK):
                time.sleep(0.01)  # a blocking receive would spin a core
            task = comm.recv(source=0, tag=_TAG_TASK)
            if task is None:
                return
            point, label, restart, threads, target = task
            t0 = time.monotonic()
            try:
                result = self.model.evaluate(
                    point, restart, progress=lambda line: self.log(f"    [rank {self.rank}] "
                                                                   f"{label}: {line}"),
                    threads=threads, **_target(target))
                msg = ("ok", point, label, result, time.monotonic() - t0)
            except EvaluationFailed as exc:  # its message says all
                msg = ("error", point, label, str(exc), 0.0)
            except Exception:
                msg = ("error", point, label, traceback.format_exc(), 0.0)
            comm.send(msg, dest=0, tag=_TAG_RESULT)

    # -- rank 0 ----------------------------------------------------------------
    def run(self, tasks: Sequence[Task], restart_for: RestartFor, on_done: OnDone,
            target: ResponseTarget | None = None) -> None:
        """Evaluate every task over all ranks, calling ``on_done`` as each
        finishes; ``target`` goes to every evaluation."""
        from mpi4py import MPI

        queue: deque[Task] = deque(tasks)
        idle = list(range(self.size - 1, 0, -1))
        busy: dict[int, str] = {}
        errors: list[str] = []
        status = MPI.Status()
        pool = pool_size()

        def threads(running: int) -> int:
            return evaluation_threads(pool, running, len(queue), self.size)

        def dispatch() -> None:
            while idle and queue and not errors:
                rank = idle.pop()
                point, label = queue.popleft()
                n = threads(len(busy))
                self.comm.send((point, label, restart_for(point), n, target), dest=rank,
                               tag=_TAG_TASK)
                busy[rank] = label
                self.log(f"[derivs] {label}: rank {rank}, {n} thread(s)")

        def collect() -> None:
            while self.comm.Iprobe(source=MPI.ANY_SOURCE, tag=_TAG_RESULT, status=status):
                src = status.Get_source()
                kind, point, label, payload, wall = self.comm.recv(source=src, tag=_TAG_RESULT)
                del busy[src]
                idle.append(src)
                if kind == "ok":
                    on_done(point, label, payload, wall, src)
                else:
                    errors.append(f"evaluation {label} failed on rank {src}:\n{payload}")
                dispatch()

        def own_progress(label: str) -> Callable[[str], None]:
            def report(line: str) -> None:
                self.log(f"    [rank 0] {label}: {line}")
                collect()
            return report

        try:
            dispatch()
            while (queue and not errors) or busy:
                collect()
                if queue and not errors:
                    point, label = queue.popleft()
                    n = threads(len(busy))
                    self.log(f"[derivs] {label}: rank 0, {n} thread(s)")
                    t0 = time.monotonic()
                    result = self.model.evaluate(point, restart_for(point),
                                                 progress=own_progress(label), threads=n,
                                                 **_target(target))
                    on_done(point, label, result, time.monotonic() - t0, 0)
                elif busy:
                    time.sleep(0.01)
        except Exception:
            # let the ranks at work finish and keep their results; an
            # interrupt (Ctrl-C reaches every rank) is not waited on
            queue.clear()
            while busy:
                collect()
                time.sleep(0.01)
            raise
        if errors:
            raise PipelineError("\n".join(errors))

    def close(self) -> None:
        """Tell every worker rank to stop."""
        if not self._closed and self.rank == 0:
            for rank in range(1, self.size):
                self.comm.send(None, dest=rank, tag=_TAG_TASK)
        self._closed = True
