"""The run store: every finished evaluation, kept in the results HDF5 file.

Each finished evaluation is saved at once as ``runs/<NNNN>`` (the run's
number in the order runs were saved: ``runs/0000``, ``runs/0001``, ...;
inputs and the point's :meth:`derivs.problem.EvalPoint.key` as attributes,
C_V, C_H, C_M histories and cycle means as datasets) and found again by its
key, so that a pipeline killed at any moment resumes without redoing
finished runs.  A file of format version 1.0 (runs named by their key) is
upgraded by the store's first write (:func:`derivs.resultsfile.upgrade_runs`).

Crash safety: the file on disk is only ever replaced whole.  A
:meth:`RunStore.transaction` builds the new file in memory from the results
file, writes its image to ``<file>.tmp``, syncs and renames it over the
results file (``os.replace`` is atomic; :func:`flapcfd.io.h5.atomic_h5`), so
a kill at any instant leaves either the file before or the file after the
write, never a half-written run, and a write that fails (a full disk) leaves
the file as it was.

One writer at a time: the store holds ``<file>.lock`` (pid, host, start time
of the process) while open.  A second writer is refused with
:class:`StoreLockedError`; a lock left by a process that no longer runs is
taken over with a warning.

Runs are only reused intact: each ``runs/<NNNN>`` carries a SHA-256 content
hash (and its datasets HDF5's Fletcher32 checksum, :mod:`flapcfd.io.h5`);
a stored run that does not match is left out of the index
(:attr:`RunStore.damaged` names it), so the pipeline evaluates it again and
the new result replaces it.  Runs written before hashes were recorded are
reused unverified (:attr:`RunStore.unverified` counts them).

A results file the store created is removed again when the ``with`` block
of the store ends in an error before a single run was saved (a command that failed before its first
result leaves nothing that blocks the corrected command).

Runs are only reused under the settings that made them: the model's
:meth:`~derivs.aero.AeroModel.settings` are stored in ``runs/`` and a store
opened with other settings is refused (:class:`StoreMismatchError`).

The layout of ``runs/`` (and of the rest of the file) is
:mod:`derivs.resultsfile`'s; the store decides what to write and when.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Mapping
import os
import socket
import time
import uuid
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from flapcfd.case import normalized_signature
from flapcfd.config import ConfigError
from flapcfd.io.h5 import DamagedError, atomic_h5
from flapcfd.results import RunResult

from derivs.problem import EvalPoint
from derivs.resultsfile import (
    FORMAT,
    open_results,
    read_run,
    read_run_attrs,
    read_runs_header,
    OUTCOME_GROUPS,
    copy_intact,
    run_name,
    run_names,
    verify_group,
    verify_run,
    write_run,
    write_runs_header,
)

__all__ = ["RunStore", "StoredRun", "StoreLockedError", "StoreMismatchError", "FORMAT"]



class StoreLockedError(RuntimeError):
    """Another live process is writing the results file."""


class StoreMismatchError(RuntimeError):
    """The results file holds runs made with other model settings."""


@dataclass(frozen=True)
class StoredRun:
    """What the store knows of a finished run without reading its histories."""

    key: str
    name: str  # the group below runs/
    point: EvalPoint
    X: float
    Z: float
    M: float
    periodic: bool
    index: int
    session: str
    wall_s: float
    checkpoint: str | None  # absolute path of the restartable output, if any


def _normalized(settings: dict[str, Any]) -> dict[str, Any]:
    """Model settings with their CFD flow signature (``"flow"``, if any)
    normalized (:func:`flapcfd.case.normalized_signature`): a key spelled
    out at its signature default in an older file does not count."""
    flow = settings.get("flow")
    if isinstance(flow, dict) and all(isinstance(v, dict) for v in flow.values()):
        return {**settings, "flow": normalized_signature(flow)}
    return settings


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _proc_start(pid: int) -> str | None:
    """Start time of a process (Linux /proc), to tell a reused pid from the locker."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Lock:
    """Exclusive writer lock: a file created with O_EXCL holding who holds it."""

    def __init__(self, target: Path) -> None:
        self.target = target
        self.path = target.with_name(target.name + ".lock")
        self.held = False

    def _holder(self) -> dict[str, Any] | None:
        """Who holds the lock: ``None`` if nobody, ``{}`` if the file is unreadable."""
        for attempt in range(2):
            try:
                return json.loads(self.path.read_text())
            except FileNotFoundError:
                return None
            except (OSError, ValueError):
                if attempt == 0:
                    time.sleep(0.5)  # its creator may be writing it just now
        return {}

    def _stale(self, holder: dict[str, Any]) -> bool:
        if holder.get("host") != socket.gethostname():
            return False  # cannot check a process on another machine
        pid = holder.get("pid")
        if not isinstance(pid, int) or not _alive(pid):
            return True
        start = _proc_start(pid)
        return start is not None and holder.get("proc_start") not in (None, start)

    def acquire(self) -> None:
        """Take the lock, or raise StoreLockedError naming its live holder."""
        me = {"pid": os.getpid(), "host": socket.gethostname(), "since": _now(),
              "proc_start": _proc_start(os.getpid())}
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # released meanwhile
                if holder and not self._stale(holder):
                    raise StoreLockedError(
                        f"{self.target}: another derivs pipeline is writing this results file "
                        f"(pid {holder.get('pid')} on {holder.get('host')}, since "
                        f"{holder.get('since')}; lock {self.path}). Wait for it to finish or "
                        "choose another --out; delete the lock file only if that process is "
                        "gone.") from None
                warnings.warn(
                    f"{self.target}: taking over the lock {self.path} left by pid "
                    f"{holder.get('pid', '?')}, which is no longer running", stacklevel=3)
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as fh:
                json.dump(me, fh)
            self.held = True
            return
        raise StoreLockedError(f"{self.target}: could not take the lock {self.path}")

    def release(self) -> None:
        """Give the lock back (if held)."""
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


class RunStore:
    """The runs of one results file, opened for writing by one process.

    Parameters
    ----------
    path
        The results HDF5 file (created when missing).
    model_name, settings
        The aerodynamic model and its settings; a file holding runs of other
        settings is refused.
    description
        One sentence on the model, for reports.
    inputs
        Input texts for the file's provenance (``{"case": text}``).

    Raises
    ------
    StoreLockedError
        Another live process holds the file's lock.
    StoreMismatchError
        The file's runs were made with other settings.

    Use as a context manager (or call :meth:`close`) to release the lock.
    """

    def __init__(self, path: str | Path, model_name: str, settings: dict[str, Any],
                 inputs: dict[str, str], description: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._lock = _Lock(self.path)
        self._lock.acquire()
        #: Messages naming the stored runs that failed their checksum (left
        #: out: evaluated again).
        self.damaged: list[str] = []
        #: Stored runs without a checksum (written before they were recorded).
        self.unverified = 0
        self._created = not self.path.exists()
        try:
            self._tmp.unlink(missing_ok=True)  # a write cut short by a kill
            self.session = f"{_now()} pid {os.getpid()} {uuid.uuid4().hex[:8]}"
            self.model_name = model_name
            self._settings_json = json.dumps(settings, sort_keys=True)
            self._records: dict[str, StoredRun] = {}
            self._dropped: list[str] = []  # damaged groups besides runs/
            if self.path.exists():
                self._load_index(settings)
            if self.damaged:
                # never delete inside a damaged file: write a new one from
                # what is intact
                with open_results(self.path) as old, atomic_h5(self.path) as new:
                    copy_intact(old, new, {r.name for r in self._records.values()},
                                self._dropped)
            with self.transaction() as f:
                if write_runs_header(f, inputs, model_name, description, self._settings_json):
                    # a file of version 1.0: its runs were renamed
                    self._records = {key: self._record(name, read_run_attrs(f, name))
                                     for key, name in ((k, run_name(f, k))
                                                       for k in self._records)}
        except BaseException:
            self._lock.release()
            raise

    # -- opening -----------------------------------------------------------
    def _load_index(self, settings: dict[str, Any]) -> None:
        try:
            f = open_results(self.path)
        except ConfigError as exc:
            raise StoreMismatchError(f"{exc}; choose another --out") from None
        with f:
            header = read_runs_header(f)
            if header is None:
                return
            old_model, old = header.model, _normalized(header.settings)
            new = _normalized(json.loads(self._settings_json))
            if old_model != self.model_name or old != new:
                diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
                raise StoreMismatchError(
                    f"{self.path}: holds runs of aerodynamic model {old_model!r} made with "
                    f"other settings (differing: {', '.join(diff) or 'model'}); they cannot be "
                    "reused. Choose another --out or remove the file.")
            for name in run_names(f):
                try:
                    if not verify_run(f, name):
                        self.unverified += 1
                    record = self._record(name, read_run_attrs(f, name))
                    self._records[record.key] = record
                except (DamagedError, OSError, RuntimeError, KeyError, ValueError, TypeError,
                        AttributeError) as exc:
                    self.damaged.append(f"{self.path}: stored run runs/{name} is damaged "
                                        f"({exc}); it is not reused but evaluated again")
            for name in OUTCOME_GROUPS:
                try:
                    if name in f:
                        verify_group(f, name)
                except (DamagedError, OSError, RuntimeError, KeyError, ValueError, TypeError,
                        AttributeError) as exc:
                    self._dropped.append(name)
                    self.damaged.append(f"{self.path}: {name}/ is damaged ({exc}); it is "
                                        "left out and computed again")

    def _record(self, name: str, a: Mapping[str, Any]) -> StoredRun:
        ckpt = a.get("checkpoint")
        return StoredRun(
            key=str(a["key"]), name=name, point=EvalPoint.from_dict(a), X=float(a["X"]),
            Z=float(a["Z"]), M=float(a["M"]), periodic=bool(a["periodic"]), index=int(a["index"]),
            session=str(a["session"]), wall_s=float(a["wall_s"]),
            checkpoint=None if ckpt is None else str((self.path.parent / ckpt).resolve()),
        )

    # -- writing -----------------------------------------------------------
    @contextmanager
    def transaction(self) -> Iterator[h5py.File]:
        """A writable copy of the results file that replaces it on success.

        Whatever the block writes appears in the results file all at once
        when the block ends without error; an error (or a kill) leaves the
        file as it was.
        """
        with atomic_h5(self.path, update=True) as f:
            yield f

    def save(self, point: EvalPoint, result: RunResult, wall_s: float,
             replace: bool = False) -> StoredRun:
        """Store a finished evaluation (immediately, crash-safe) and return its
        record; with ``replace`` a stored run of the same point (one that
        was continued) gives way to it."""
        key = point.key()
        if key in self._records and not replace:
            raise ValueError(f"{self.path}: run {key} is stored already")
        ckpt = result.meta.get("checkpoint")
        with self.transaction() as f:
            try:  # a damaged copy, left out of the index
                del f["runs"][run_name(f, key)]
            except KeyError:
                pass
            name = write_run(f, key, point, result, model=self.model_name,
                             session=self.session, finished=_now(), wall_s=wall_s,
                             checkpoint=None if ckpt is None else os.path.relpath(
                                 Path(ckpt).resolve(), self.path.parent.resolve()))
            record = self._record(name, read_run_attrs(f, name))
        self._records[key] = record
        return record

    # -- reading -----------------------------------------------------------
    def __contains__(self, point: EvalPoint) -> bool:
        return point.key() in self._records

    def __len__(self) -> int:
        return len(self._records)

    def records(self) -> list[StoredRun]:
        """Every stored run, in the order they finished."""
        return sorted(self._records.values(), key=lambda r: r.index)

    def get(self, point: EvalPoint) -> RunResult | None:
        """The stored result of ``point``, or ``None`` if it never finished."""
        key = point.key()
        if key not in self._records:
            return None
        with open_results(self.path) as f:
            return read_run(f, self._records[key].name)

    def nearest_restart(self, point: EvalPoint) -> str | None:
        """Checkpoint of the finished periodic run nearest to ``point``, if any.

        Distance is Euclidean in the inputs (radians, U, q t_w), all of
        comparable size over the range of a trim and its series.
        """
        target = point.as_array()
        best, best_d = None, math.inf
        for r in self._records.values():
            if r.periodic and r.checkpoint is not None and Path(r.checkpoint).exists():
                d = float(np.linalg.norm(r.point.as_array() - target))
                if d < best_d:
                    best, best_d = r.checkpoint, d
        return best

    def close(self, failed: bool = False) -> None:
        """Release the lock.  With ``failed`` (the block of a ``with`` ended
        in an error) a results file this store created is removed when no
        run was saved in it."""
        if failed and self._lock.held and self._created and not self._records:
            self.path.unlink(missing_ok=True)
        self._lock.release()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, kind: object, *exc: object) -> None:
        self.close(failed=kind is not None)
