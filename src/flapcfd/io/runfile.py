"""Run files (HDF5).

A run file describes itself (docs/method.md §11): provenance and the resolved case
text (:func:`flapcfd.io.provenance.stamp`), the coefficient and convergence
histories, one mean per completed cycle, and a checkpoint with the solver's
exact state, so that the file alone lets the run be repeated or resumed.
The schema is documented in ``docs/hdf5-schema.md`` ("Run files").

Run files are always written whole and atomically (:func:`flapcfd.io.h5.atomic_h5`): the
new content goes to ``<name>.tmp``, is flushed to disk and then renamed over
the old file, so an interrupted write leaves the previous file intact.

Flow fields are written by :mod:`flapcfd.io.fields`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from flapcfd.io.provenance import h5_text, stamp
from flapcfd.io.h5 import atomic_h5, checked, open_h5, read_data, seal, verify
from flapcfd.results import RunResult, cycle_means, periodic_change

__all__ = [
    "RUN_FORMAT",
    "HISTORY_KEYS",
    "RunRecord",
    "write_run",
    "read_record",
    "read_run",
    "record_result",
    "write_state",
    "read_state",
]

RUN_FORMAT = "flapcfd-run"

#: Per-step histories of a run file, with their meaning and unit (the
#: datasets' ``doc`` and ``unit`` attributes).
HISTORY_KEYS: dict[str, tuple[str, str]] = {
    "t": ("time at the end of the step, from the start of the run", "wing beats"),
    "CV": ("vertical force coefficient C_V = -Z+, both wings, body axes", "1/2 rho U^2 St"),
    "CH": ("horizontal force coefficient C_H = X+, both wings, body axes", "1/2 rho U^2 St"),
    "CM": ("pitching moment coefficient C_M = M+ about the CM, both wings", "1/2 rho U^2 St c"),
    "n_sub": ("pseudo-time sub-iterations of the step", "1"),
    "residual0": ("residual at the first sub-iteration of the step", "CFD units"),
    "residual": ("residual at the last sub-iteration of the step", "CFD units"),
    "div": ("max |div u| at the last sub-iteration of the step", "U/c"),
    "converged": ("the sub-iterations met the residual drop", "bool"),
    "wall_s": ("wall-clock time of the step", "s"),
    "F_w": ("force on the right wing, wing-frame components", "rho U^2 c^2"),
    "M_w": ("moment on the right wing about the hinge, wing-frame components", "rho U^2 c^3"),
}

_HISTORY_DTYPES = {"n_sub": np.int64, "converged": np.bool_}


@dataclass
class RunRecord:
    """The content of a run file.

    Attributes
    ----------
    case_text : str
        Resolved case (every default written out; ``cfd.level`` and
        ``cfd.steps_per_cycle`` the values actually used).
    level : str
        Grid level.
    steps_per_cycle : int
        Physical time steps per wing-beat cycle.
    tau_c, Re, dt : float
        Cycle length and time step in CFD time units (c/U), Reynolds number.
    periodic_tolerance : float
        Tolerance of the periodicity test on successive cycle means.
    history : dict of str to ndarray
        Per-step histories, keys :data:`HISTORY_KEYS` (``F_w``, ``M_w``
        of shape (steps, 3), the others (steps,)).
    periodic : bool
        Whether the last two cycle means agree within the tolerance.
    status : str
        ``"running"`` (a checkpoint during the run), ``"finished"`` or
        ``"interrupted"``.
    state : dict or None
        Solver state after the last step in ``history`` (exact restart).
    initial_flow : str
        Run file whose flow started this run (empty: started from rest).
    motion : str
        The wing motion (its ``repr``: the flapping kinematics of the case or
        a validation motion).
    grid_shape : tuple of int
        Grid nodes (NI, NJ, NK).
    """

    case_text: str
    level: str
    steps_per_cycle: int
    tau_c: float
    Re: float
    dt: float
    periodic_tolerance: float
    history: dict[str, np.ndarray]
    periodic: bool = False
    status: str = "running"
    state: dict[str, Any] | None = None
    initial_flow: str = ""
    motion: str = ""
    grid_shape: tuple[int, int, int] = (0, 0, 0)

    @property
    def steps(self) -> int:
        """Time steps in the history."""
        return int(len(self.history["t"]))

    def cycle_means(self) -> dict[str, np.ndarray]:
        """One mean of C_V, C_H, C_M per completed cycle."""
        return {k: cycle_means(self.history[k], self.steps_per_cycle) for k in ("CV", "CH", "CM")}


def write_state(group: h5py.Group, state: Mapping[str, Any]) -> None:
    """Store a solver state: arrays as datasets, scalars (int, float, bool,
    str) as attributes, nested mappings as sub-groups.  Read back exactly by
    :func:`read_state`."""
    for key, val in state.items():
        if isinstance(val, Mapping):
            write_state(group.create_group(key), val)
        elif isinstance(val, np.ndarray):
            group.create_dataset(key, data=val)
        elif isinstance(val, (bool, int, float, str, np.generic)):
            group.attrs[key] = val
        else:
            raise TypeError(f"solver state entry {key!r}: cannot store {type(val).__name__}")


def read_state(group: h5py.Group) -> dict[str, Any]:
    """The state written by :func:`write_state` (scalars as Python scalars)."""
    out: dict[str, Any] = {}
    for key, val in group.attrs.items():
        if isinstance(val, bytes):
            out[key] = val.decode()
        elif isinstance(val, np.generic):
            out[key] = val.item()
        else:
            out[key] = val
    for key, obj in group.items():
        out[key] = read_state(obj) if isinstance(obj, h5py.Group) else read_data(obj)
    return out


def write_run(path: str | Path, rec: RunRecord) -> None:
    """Write a run file atomically (see the module doc and the schema)."""
    means = rec.cycle_means()
    n_cycles = len(means["CV"])
    with atomic_h5(path) as f:
        stamp(f, RUN_FORMAT, {"case": rec.case_text})
        attrs = {
            "level": rec.level,
            "steps_per_cycle": int(rec.steps_per_cycle),
            "tau_c": float(rec.tau_c),
            "Re": float(rec.Re),
            "dt": float(rec.dt),
            "periodic_tolerance": float(rec.periodic_tolerance),
            "periodic": bool(rec.periodic),
            "status": rec.status,
            "steps": rec.steps,
            "cycles": n_cycles,
            "initial_flow": rec.initial_flow,
            "motion": rec.motion,
            "grid_shape": np.asarray(rec.grid_shape, dtype=np.int64),
        }
        f.attrs.update(attrs)
        f = checked(f)
        h = f.create_group("history")
        for key, (doc, unit) in HISTORY_KEYS.items():
            data = np.asarray(rec.history[key], dtype=_HISTORY_DTYPES.get(key, np.float64))
            ds = h.create_dataset(key, data=data)
            ds.attrs["doc"], ds.attrs["units"] = doc, unit
        h["t"].make_scale("t")
        for key in HISTORY_KEYS:
            if key != "t":
                h[key].dims[0].attach_scale(h["t"])
        c = f.create_group("cycles")
        c.create_dataset("index", data=np.arange(1, n_cycles + 1, dtype=np.int64))
        c["index"].attrs["doc"] = "cycle number, from the start of the run"
        c["index"].attrs["units"] = "1"
        c["index"].make_scale("cycle")
        for key in ("CV", "CH", "CM"):
            ds = c.create_dataset(key, data=means[key])
            ds.attrs["doc"] = f"mean of history/{key} over each completed cycle"
            ds.attrs["units"] = HISTORY_KEYS[key][1]
            ds.dims[0].attach_scale(c["index"])
        if rec.state is not None:
            cp = f.create_group("checkpoint")
            cp.attrs["step"] = rec.steps
            cp.attrs["doc"] = "solver state after the last step of the history"
            write_state(cp.create_group("solver"), rec.state)
            seal(cp)
        for name in ("input", "history", "cycles"):
            seal(f[name])


def _open_run(path: str | Path) -> h5py.File:
    return open_h5(path, RUN_FORMAT, what="flapcfd run file")


def read_record(path: str | Path, with_state: bool = True) -> RunRecord:
    """Read a run file back (the solver state too unless ``with_state`` is
    false).  A file that is not a run file is a
    :class:`~flapcfd.config.ConfigError`; one whose histories, input or
    checkpoint do not match their recorded checksums a
    :class:`~flapcfd.io.h5.DamagedError` naming the damaged item (a file
    written before checksums were recorded is read unverified)."""
    with _open_run(path) as f:
        a = f.attrs
        for name in ("input", "history", "cycles"):
            if name in f:
                verify(f[name])
        state = None
        if with_state and "checkpoint" in f:
            verify(f["checkpoint"])
            state = read_state(f["checkpoint/solver"])
        return RunRecord(
            case_text=h5_text(f["input/case"][()]),
            level=h5_text(a["level"]),
            steps_per_cycle=int(a["steps_per_cycle"]),
            tau_c=float(a["tau_c"]),
            Re=float(a["Re"]),
            dt=float(a["dt"]),
            periodic_tolerance=float(a["periodic_tolerance"]),
            history={k: f["history"][k][()] for k in HISTORY_KEYS},
            periodic=bool(a["periodic"]),
            status=h5_text(a["status"]),
            state=state,
            initial_flow=h5_text(a["initial_flow"]),
            motion=h5_text(a["motion"]),
            grid_shape=tuple(int(n) for n in a["grid_shape"]),
        )


def record_result(rec: RunRecord, **meta: Any) -> RunResult:
    """A :class:`RunResult` from a run record (``meta`` adds entries)."""
    means = rec.cycle_means()
    h = rec.history
    return RunResult(
        t=h["t"], CV=h["CV"], CH=h["CH"], CM=h["CM"],
        cycle_CV=means["CV"], cycle_CH=means["CH"], cycle_CM=means["CM"],
        periodic=rec.periodic,
        meta={
            "model": "cfd",
            "level": rec.level,
            "steps_per_cycle": rec.steps_per_cycle,
            "tau_c": rec.tau_c,
            "Re": rec.Re,
            "dt": rec.dt,
            "periodic_tolerance": rec.periodic_tolerance,
            "status": rec.status,
            "initial_flow": rec.initial_flow,
            "motion": rec.motion,
            "grid_shape": rec.grid_shape,
            "case": rec.case_text,
            "change": periodic_change(means["CV"], means["CH"], means["CM"]),
            "cycles": len(means["CV"]),
            **{k: h[k] for k in ("n_sub", "residual0", "residual", "div", "converged",
                                 "wall_s", "F_w", "M_w")},
            **meta,
        },
    )


def read_run(path: str | Path) -> RunResult:
    """Read a run file into a :class:`RunResult` (``meta["path"]`` names it)."""
    return record_result(read_record(path, with_state=False), path=str(path))


