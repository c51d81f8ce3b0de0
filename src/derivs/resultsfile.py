"""The derivs results file (HDF5, ``format = "derivs-results"``): its one owner.

Every group of the file is written and read here, and nowhere else
(``docs/hdf5-schema.md``, "Derivs results files"):

- the root: provenance (:func:`flapcfd.io.provenance.stamp`) and the
  pipeline's attributes (:func:`read_root`);
- ``runs/``: the run store's evaluations (:func:`write_runs_header`,
  :func:`write_run`, :func:`read_runs_header`, :func:`read_run_index`,
  :func:`read_run_attrs`, :func:`read_run`, :func:`run_keys`,
  :func:`run_names`, :func:`run_name`, :func:`upgrade_runs`), one group per
  run named by its number (``runs/0007``), its point's key an attribute; the
  locking and the atomic transactions stay :class:`derivs.store.RunStore`'s;
- ``equilibrium/`` (:func:`write_equilibrium`, :func:`read_equilibrium`);
- ``series/`` and ``fits/`` (:func:`write_series`, :func:`read_series`,
  :func:`read_fits`);
- ``derivatives/`` (:func:`write_derivatives`, :func:`read_derivatives`,
  :func:`read_derivative_set_h5`, :func:`load_derivative_set`);
- ``linear/`` (:func:`write_linear`, :func:`read_linear`,
  :func:`stored_settings`);
- ``uncertainty/`` (:func:`write_uncertainty`, :func:`read_uncertainty`);
- whole files: :func:`open_results`, :func:`write_results` (``derivs
  analyze``), :func:`write_pipeline` (the pipeline's last write).

Format versions (root attribute ``format_version``, :data:`VERSION`): 1.0
named the runs by their point's key; 2.0 names them by number.  Files of
version 1.0 are read as they are (a run group without a ``key`` attribute
is keyed by its name) and upgraded by the next write of the run store
(:func:`upgrade_runs`); a file of a newer version than :data:`VERSION` is
refused by :func:`open_results`, naming the file and both versions.

Writers take an open, writable file (inside
:meth:`derivs.store.RunStore.transaction` for the pipeline); readers take an
open file from :func:`open_results` and return the project's objects or
small records, never HDF5 objects.  The domain modules (:mod:`derivs.trim`,
:mod:`derivs.series`, :mod:`derivs.derivset`, :mod:`derivs.linear`) know
nothing of HDF5.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from flapcfd.config import ConfigError, read_toml, validate
from flapcfd.io.h5 import atomic_h5, checked, open_h5, seal, verify
from flapcfd.io.provenance import h5_text, read_stamp, stamp
from flapcfd.results import RunResult

from derivs._version import __version__
from derivs.derivset import (
    CONTROL_NAMES,
    CONTROL_SCHEMA,
    SCHEMA,
    INSECT_NAMES,
    STABILITY_NAMES,
    DerivativeSet,
    derivative_set_from_text,
)
from derivs.linear.analysis import LinearAnalysis
from derivs.linear.controllability import Controllability
from derivs.linear.design import Design
from derivs.linear.modal import ModalDecomposition
from derivs.linear.model import LinearModel
from derivs.linear.modes import Mode
from derivs.linear.response import Response
from derivs.linear.settings import AnalysisSettings
from derivs.problem import CONTROLS, FORCES, STATES, VARIABLE_INFO, EvalPoint, derivative_name
from derivs.trim import CONDITIONS, UNKNOWNS, Equilibrium
from derivs.uncertainty import DERIVATIVE_NAMES, PARTS, derivative_units

if TYPE_CHECKING:  # the pipeline and the series write through this module
    from derivs.pipeline import PipelineResult
    from derivs.series import Series
    from derivs.uncertainty import Uncertainty  # noqa: F401

__all__ = [
    "FORMAT",
    "VERSION",
    "open_results",
    "is_hdf5",
    "read_root",
    "GROUPS",
    "holds",
    "finished",
    "RunsHeader",
    "write_runs_header",
    "read_runs_header",
    "write_run",
    "read_run",
    "read_run_attrs",
    "read_run_index",
    "verify_run",
    "verify_group",
    "copy_intact",
    "OUTCOME_GROUPS",
    "run_keys",
    "run_names",
    "run_name",
    "upgrade_runs",
    "StoredEquilibrium",
    "write_equilibrium",
    "read_equilibrium",
    "StoredSeries",
    "StoredFit",
    "write_series",
    "read_series",
    "read_fits",
    "write_derivatives",
    "read_derivatives",
    "read_derivative_set_h5",
    "load_derivative_set",
    "write_linear",
    "read_linear",
    "stored_settings",
    "write_results",
    "write_pipeline",
    "StoredUncertainty",
    "write_uncertainty",
    "read_uncertainty",
]

FORMAT = "derivs-results"
#: The results file's format version: 2.0 names the runs by number
#: (``runs/0000``, ``runs/0001``, ...), 1.0 named them by their point's key.
VERSION = "2.0"
_WHAT = "derivs results file"
#: Datasets of ``runs/<name>/``.
_HISTORIES = ("t", "CV", "CH", "CM", "cycle_CV", "cycle_CH", "cycle_CM")
#: The groups the pipeline's last write replaces.
_OUTCOME = ("equilibrium", "series", "fits", "derivatives", "linear", "uncertainty")


# ---------------------------------------------------------------------------
# the file


def open_results(path: str | Path, mode: str = "r", *, strict: bool = True) -> h5py.File:
    """Open a results file (a context manager, like ``h5py.File``).

    With ``strict`` (the default) an existing file must have ``format =
    "derivs-results"``; ``strict=False`` opens any HDF5 file (a derivative
    set written by other means).  Errors are
    :class:`~flapcfd.config.ConfigError` naming the file.
    """
    f = open_h5(path, FORMAT if strict else None, mode, what=_WHAT)
    if strict and mode in ("r", "r+", "a") and "format_version" in f.attrs:
        try:
            _check_version(f, path)
        except ConfigError:
            f.close()
            raise
    return f


def _version(f: h5py.File) -> tuple[int, ...]:
    """The file's format version as numbers (1.0 when it has none)."""
    text = h5_text(f.attrs.get("format_version", "1.0"))
    try:
        return tuple(int(p) for p in text.split("."))
    except ValueError:
        raise ConfigError(f"{f.filename}: format_version {text!r} is not a version "
                          "number") from None


def _check_version(f: h5py.File, path: str | Path) -> None:
    have, known = _version(f), tuple(int(p) for p in VERSION.split("."))
    if have[0] > known[0]:
        raise ConfigError(
            f"{path}: results file format version {h5_text(f.attrs['format_version'])} is "
            f"newer than this derivs ({__version__}) reads (up to {VERSION}); update derivs "
            "to read it")


def is_hdf5(path: str | Path) -> bool:
    """Whether ``path`` is an existing HDF5 file (by its signature, not its name)."""
    return Path(path).is_file() and h5py.is_hdf5(path)


def read_root(f: h5py.File) -> dict[str, str]:
    """The root's attributes as text (provenance, ``derivs_version``,
    ``case_name``, ``case_source``, ``aero_model``) and the input texts as
    ``input/<name>`` (:func:`flapcfd.io.provenance.read_stamp`), the latter
    verified against their checksum (:func:`flapcfd.io.h5.verify`)."""
    if "input" in f:
        verify(f["input"])
    return read_stamp(f)


#: The groups of a results file, in the order the schema documents them.
GROUPS = ("derivatives", "linear", "runs", "equilibrium", "series", "fits", "uncertainty")


def holds(f: h5py.File, group: str) -> bool:
    """Whether the file holds ``group`` (one of :data:`GROUPS`)."""
    if group not in GROUPS:
        raise ValueError(f"{group!r} is not a group of a results file ({', '.join(GROUPS)})")
    return group in f


def finished(f: h5py.File) -> bool:
    """Whether the file holds a linear analysis (``derivs analyze`` or a
    pipeline that ran to the end wrote it)."""
    return "linear" in f


def _value(v: Any) -> Any:
    """An attribute value as a Python value (text decoded, numpy scalars
    unwrapped, string arrays as lists)."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray) and v.dtype.kind in "OSU":
        return [h5_text(s) for s in v]
    return v


def _attrs(obj: h5py.HLObject) -> dict[str, Any]:
    return {k: _value(v) for k, v in obj.attrs.items()}


def _strs(items: Iterable[str]) -> np.ndarray:
    """A string array for an HDF5 attribute or dataset (also when empty)."""
    return np.array(list(items), dtype=h5py.string_dtype())


def _replace_group(f: h5py.File, name: str) -> h5py.Group:
    if name in f:
        del f[name]
    return checked(f.create_group(name))


# ---------------------------------------------------------------------------
# runs/


@dataclass(frozen=True)
class RunsHeader:
    """The attributes of ``runs/`` and how many runs it holds."""

    model: str
    settings: dict[str, Any]
    description: str
    count: int


def write_runs_header(f: h5py.File, inputs: Mapping[str, str], model: str, description: str,
                      settings_json: str) -> int:
    """Stamp the file as a results file of :data:`VERSION` (provenance,
    ``inputs`` under ``/input``) and set the attributes of ``runs/`` (created
    when missing); the runs of an older file are first renamed
    (:func:`upgrade_runs`), and how many is returned."""
    renamed = upgrade_runs(f)
    stamp(f, FORMAT, dict(inputs), version=VERSION)
    seal(f["input"])
    runs = f.require_group("runs")
    runs.attrs["model"] = model
    runs.attrs["description"] = description
    runs.attrs["settings"] = settings_json
    return renamed


def read_runs_header(f: h5py.File) -> RunsHeader | None:
    """``runs/``'s model, settings and description, ``None`` without ``runs/``."""
    if "runs" not in f:
        return None
    runs = f["runs"]
    return RunsHeader(
        model=h5_text(runs.attrs.get("model", "")),
        settings=json.loads(h5_text(runs.attrs.get("settings", "{}"))),
        description=h5_text(runs.attrs.get("description", "")),
        count=len(runs),
    )


def _json_default(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"cannot store {type(v).__name__} in a run's meta data")


def _write_meta(group: h5py.Group, meta: Mapping[str, Any]) -> None:
    """Arrays as datasets, dicts as subgroups, everything else as JSON attributes."""
    for k, v in meta.items():
        if isinstance(v, dict):
            _write_meta(group.create_group(k), v)
        elif isinstance(v, np.ndarray) and v.dtype.kind in "biufc":
            group.create_dataset(k, data=v)
        else:
            group.attrs[k] = json.dumps(v, default=_json_default)


def _read_meta(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {k: json.loads(v) for k, v in group.attrs.items()}
    for k, item in group.items():
        out[k] = _read_meta(item) if isinstance(item, h5py.Group) else item[()]
    return out


def _number(name: str) -> int | None:
    return int(name) if name.isdigit() else None


def _next_number(f: h5py.File) -> int:
    numbers = [n for n in map(_number, f["runs"]) if n is not None]
    return max(numbers) + 1 if numbers else 0


def _name(number: int) -> str:
    """A run's group name: its number, four digits at least."""
    return f"{number:04d}"


def write_run(f: h5py.File, key: str, point: EvalPoint, result: RunResult, *, model: str,
              session: str, finished: str, wall_s: float, checkpoint: str | None) -> str:
    """Write a finished run as ``runs/<NNNN>/``, the next free number (also
    its attribute ``index``), and return that name: ``key`` and the inputs
    and the store's bookkeeping as attributes, the histories and cycle
    means as datasets, ``result.meta`` in ``meta/`` (``checkpoint``: the
    relative path, or ``None``)."""
    number = _next_number(f)
    name = _name(number)
    g = checked(f["runs"].create_group(name))
    g.attrs["key"] = key
    for attr, v in point.as_dict().items():
        g.attrs[attr] = v
    g.attrs["X"], g.attrs["Z"], g.attrs["M"] = result.X, result.Z, result.M
    g.attrs["periodic"] = bool(result.periodic)
    g.attrs["model"] = model
    g.attrs["index"] = number
    g.attrs["session"] = session
    g.attrs["finished"] = finished
    g.attrs["wall_s"] = float(wall_s)
    if checkpoint is not None:
        g.attrs["checkpoint"] = checkpoint
    for hist in _HISTORIES:
        g.create_dataset(hist, data=np.asarray(getattr(result, hist), dtype=float))
    for hist in _HISTORIES:
        g[hist].attrs["units"] = ("wing beats" if hist == "t" else
                                  "1/2 rho U^2 St c" if hist.endswith("CM") else "1/2 rho U^2 St")
    _write_meta(g.create_group("meta"), result.meta)
    seal(g)
    return name


def _key_of(group: h5py.Group, name: str) -> str:
    """The point key of a run group: its ``key`` attribute, or its name in
    a file of version 1.0."""
    return h5_text(group.attrs["key"]) if "key" in group.attrs else name


def run_names(f: h5py.File) -> list[str]:
    """The group names of the stored runs, in the file's order (none without
    ``runs/``)."""
    return list(f["runs"]) if "runs" in f else []


def run_name(f: h5py.File, ref: str) -> str:
    """The group name (below ``runs/``) of the run ``ref``: a point key or a
    group name (KeyError if no such run)."""
    runs = f["runs"]
    if ref in runs:
        return ref
    for name, g in runs.items():
        try:
            if _key_of(g, name) == ref:
                return name
        except (OSError, RuntimeError, KeyError, ValueError, TypeError):
            continue  # a damaged run: not the one looked for
    raise KeyError(f"{f.filename}: no stored run {ref}")


def _run(f: h5py.File, ref: str) -> h5py.Group:
    return f["runs"][run_name(f, ref)]


def upgrade_runs(f: h5py.File) -> int:
    """Rename the runs of a version-1.0 file (groups named by their key) to
    numbers in the order they finished (attribute ``index``), recording the
    key as the attribute ``key`` and the number as ``index``; a run whose
    checksum matched is sealed again, one without a checksum stays
    unverified.  Returns how many runs were renamed (0 for a file of
    version 2.0 or without runs).  Call it on an intact file (the run store
    drops damaged runs first)."""
    if "runs" not in f or _version(f) >= (2,):
        return 0
    runs = f["runs"]
    old = [name for name in runs if "key" not in runs[name].attrs]
    old.sort(key=lambda name: (int(runs[name].attrs.get("index", 0)), name))
    number = _next_number(f)
    for name in old:
        sealed = verify(runs[name])
        new = _name(number)
        runs.move(name, new)
        g = runs[new]
        g.attrs["key"] = name
        g.attrs["index"] = number
        if sealed:
            seal(g)
        number += 1
    return len(old)


def run_keys(f: h5py.File) -> list[str]:
    """The point keys of the stored runs, in the file's order (none without
    ``runs/``)."""
    return [_key_of(g, name) for name, g in f["runs"].items()] if "runs" in f else []


def read_run_attrs(f: h5py.File, ref: str) -> dict[str, Any]:
    """The attributes of the run ``ref`` (a point key or a group name):
    key, inputs, X, Z, M, periodic, model, index, session, finished, wall_s,
    checkpoint when present; ``key`` is filled in for a version-1.0 run."""
    name = run_name(f, ref)
    g = f["runs"][name]
    return {**_attrs(g), "key": _key_of(g, name)}


def read_run_index(f: h5py.File) -> dict[str, dict[str, Any]]:
    """:func:`read_run_attrs` of every stored run, by point key, in the
    file's order."""
    if "runs" not in f:
        return {}
    out = {}
    for name, g in f["runs"].items():
        key = _key_of(g, name)
        out[key] = {**_attrs(g), "key": key}
    return out


def verify_run(f: h5py.File, ref: str) -> bool:
    """Check the run ``ref`` (a point key or a group name) against its
    recorded checksum: ``True`` when it matches, ``False`` when it has none
    (written before checksums were recorded); a
    :class:`~flapcfd.io.h5.DamagedError` naming the run when it does not
    match or cannot be read."""
    return verify(_run(f, ref))


#: The groups the pipeline computes from the stored runs (a damaged one is
#: dropped on a resume and computed again).
OUTCOME_GROUPS = _OUTCOME


def verify_group(f: h5py.File, name: str) -> bool:
    """:func:`flapcfd.io.h5.verify` of the group ``name`` (one of
    :data:`GROUPS` or ``input``)."""
    return verify(f[name])


def copy_intact(old: h5py.File, new: h5py.File, runs: set[str], drop: Iterable[str]) -> None:
    """Copy a results file into an empty, writable one, keeping only the
    stored runs whose group names are in ``runs`` and leaving out the groups
    in ``drop`` (damaged ones): the root attributes, ``input/``, ``runs/``
    with its attributes, and every other group as it is."""
    new.attrs.update({k: v for k, v in old.attrs.items()})
    drop = set(drop)
    for name in old:
        if name in drop:
            continue
        if name != "runs":
            old.copy(old[name], new, name=name)
            continue
        g = new.create_group("runs")
        g.attrs.update({k: v for k, v in old["runs"].attrs.items()})
        for key in old["runs"]:
            if key in runs:
                old.copy(old["runs"][key], g, name=key)


def read_run(f: h5py.File, ref: str) -> RunResult:
    """The :class:`RunResult` of the run ``ref``, a point key or a group name
    (KeyError if none), verified against its checksum (:func:`verify_run`)."""
    g = _run(f, ref)
    verify(g)
    return RunResult(
        **{name: g[name][()] for name in _HISTORIES},
        periodic=bool(g.attrs["periodic"]),
        meta=_read_meta(g["meta"]),
    )


# ---------------------------------------------------------------------------
# equilibrium/


@dataclass(frozen=True)
class StoredEquilibrium:
    """What ``equilibrium/`` holds.

    ``attrs`` has every attribute of the group as Python values; the fields
    name the ones readers use.  ``start_from`` and ``request`` are ``None``
    in files written before trims recorded them.  ``iteration`` ... ``history_residual``
    are the columns of ``equilibrium/history/``.
    """

    attrs: dict[str, Any]
    point: EvalPoint
    key: str
    converged: bool
    iterations: int
    tolerance: float
    W_plus: float
    method: str
    start_from: str | None
    request: dict[str, Any] | None
    residual: np.ndarray
    jacobian: np.ndarray
    iteration: np.ndarray
    role: list[str]
    keys: list[str]
    inputs: np.ndarray
    input_columns: list[str]
    history_residual: np.ndarray

    def start(self) -> EvalPoint:
        """The first evaluation of the trim (its start)."""
        return EvalPoint.from_dict(dict(zip(self.input_columns, self.inputs[0])))


def write_equilibrium(f: h5py.File, eq: Equilibrium) -> None:
    """Write (or replace) ``equilibrium/`` from a finished trim."""
    group = _replace_group(f, "equilibrium")
    for name, v in eq.point.as_dict().items():
        group.attrs[name] = v
    group.attrs["key"] = eq.point.key()
    group.attrs["converged"] = eq.converged
    group.attrs["iterations"] = eq.iterations
    group.attrs["tolerance"] = eq.tolerance
    group.attrs["W_plus"] = eq.W_plus
    group.attrs["method"] = eq.method
    group.attrs["start_from"] = eq.start_from
    group.attrs["request"] = json.dumps(eq.request)
    r = group.create_dataset("residual", data=eq.residual)
    r.attrs["names"] = list(CONDITIONS)
    r.attrs["units"] = "1 (X+, Z+ + W+, M+)"
    j = group.create_dataset("jacobian", data=eq.jacobian)
    j.attrs["rows"] = list(CONDITIONS)
    j.attrs["columns"] = list(UNKNOWNS)
    j.attrs["units"] = "1/rad"
    h = group.create_group("history")
    h.create_dataset("iteration", data=[e.iteration for e in eq.history])
    h.create_dataset("role", data=[e.role for e in eq.history], dtype=h5py.string_dtype())
    h.create_dataset("key", data=[e.point.key() for e in eq.history],
                     dtype=h5py.string_dtype())
    inputs = h.create_dataset("inputs", data=np.array([e.point.as_array()
                                                      for e in eq.history]))
    inputs.attrs["columns"] = list(eq.point.as_dict())
    inputs.attrs["units"] = "rad (angles), U (u_plus, w_plus), 1/t_w (q_plus)"
    res = h.create_dataset("residual", data=np.array([e.residual for e in eq.history]))
    res.attrs["columns"] = list(CONDITIONS)
    res.attrs["units"] = "1 (X+, Z+ + W+, M+)"
    h["iteration"].attrs["units"] = "1 (0: the start)"
    h["role"].attrs["units"] = "text"
    h["key"].attrs["units"] = "text (the run's key in runs/)"
    seal(group)


def read_equilibrium(f: h5py.File) -> StoredEquilibrium | None:
    """``equilibrium/``, or ``None`` when the file holds no finished trim."""
    if "equilibrium" not in f:
        return None
    g = f["equilibrium"]
    verify(g)
    a = _attrs(g)
    h = g["history"]
    return StoredEquilibrium(
        attrs=a, point=EvalPoint.from_dict(a), key=str(a["key"]),
        converged=bool(a["converged"]), iterations=int(a["iterations"]),
        tolerance=float(a["tolerance"]), W_plus=float(a["W_plus"]), method=str(a["method"]),
        start_from=str(a["start_from"]) if "start_from" in a else None,
        request=json.loads(a["request"]) if "request" in a else None,
        residual=g["residual"][()], jacobian=g["jacobian"][()],
        iteration=h["iteration"][()], role=list(h["role"].asstr()[()]),
        keys=list(h["key"].asstr()[()]), inputs=h["inputs"][()],
        input_columns=[h5_text(c) for c in h["inputs"].attrs["columns"]],
        history_residual=h["residual"][()],
    )


# ---------------------------------------------------------------------------
# series/ and fits/


@dataclass(frozen=True)
class StoredSeries:
    """One ``series/<variable>/`` group (``errors``, ``beats`` and
    ``n_beats`` are ``None`` in files written before they were kept)."""

    variable: str
    label: str
    units: str
    fit_order: int
    offset: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    M: np.ndarray
    keys: list[str]
    errors: dict[str, np.ndarray] | None = None
    beats: dict[str, np.ndarray] | None = None
    n_beats: np.ndarray | None = None


@dataclass(frozen=True)
class StoredFit:
    """One ``fits/<derivative>/`` group."""

    name: str
    series: str
    force: str
    order: int
    derivative: float
    residual_rms: float
    stderr: float
    units: str
    coefficients: np.ndarray


def write_series(f: h5py.File, series: Mapping[str, Series]) -> None:
    """Write (or replace) ``series/<variable>/`` and ``fits/<derivative>/``
    for every series."""
    sg, fg = _replace_group(f, "series"), _replace_group(f, "fits")
    for var, s in series.items():
        label, unit = VARIABLE_INFO[s.variable]
        group = sg.create_group(var)
        group.attrs["variable"] = s.variable
        group.attrs["label"] = label
        group.attrs["units"] = unit
        group.attrs["fit_order"] = s.fits["X"].order
        group.create_dataset("offset", data=s.offsets).attrs["units"] = unit
        for force in FORCES:
            ds = group.create_dataset(force, data=s.forces[force])
            ds.attrs["units"] = "1 (" + {"X": "X+", "Z": "Z+", "M": "M+"}[force] + ")"
        group.create_dataset("key", data=list(s.keys), dtype=h5py.string_dtype())
        group["key"].attrs["units"] = "text (the run's key in runs/)"
        for force in FORCES:
            unit = "1 (" + {"X": "X+", "Z": "Z+", "M": "M+"}[force] + ")"
            e = group.create_dataset(f"{force}_error", data=s.errors[force])
            e.attrs["units"] = unit
            e.attrs["doc"] = "error bound of each point's limit estimate (flapcfd.settling)"
            b = group.create_dataset(f"{force}_beats", data=s.beats[force])
            b.attrs["units"] = unit
            b.attrs["doc"] = ("per-beat means (rows: offsets, columns: beats 1, 2, ...); a run "
                              "that ended earlier keeps its last beat, the equilibrium its limit")
        nb = group.create_dataset("n_beats", data=s.n_beats)
        nb.attrs["units"] = "wing beats (completed cycles of each run)"
        for force in FORCES:
            fit = s.fits[force]
            g = fg.create_group(derivative_name(force, s.variable))
            g.attrs["series"] = s.variable
            g.attrs["force"] = force
            g.attrs["order"] = fit.order
            g.attrs["derivative"] = fit.derivative
            g.attrs["residual_rms"] = fit.residual_rms
            g.attrs["stderr"] = fit.stderr
            g.attrs["slope_error"] = fit.slope_error
            g.attrs["units"] = "1/rad" if unit == "rad" else "1"  # u+, w+, q+ are ratios
            c = g.create_dataset("coefficients", data=fit.coefficients)
            c.attrs["doc"] = "a_0 .. a_order of sum a_k x^k, x the offset from equilibrium"
            c.attrs["units"] = f"a_k in 1/({unit})^k" if unit != "1" else "1"
    seal(sg)
    seal(fg)


def read_series(f: h5py.File) -> dict[str, StoredSeries]:
    """Every ``series/<variable>/``, by variable, in the file's order."""
    out = {}
    if "series" in f:
        verify(f["series"])
    for var, g in (f["series"].items() if "series" in f else ()):
        out[var] = StoredSeries(
            variable=h5_text(g.attrs["variable"]), label=h5_text(g.attrs["label"]),
            units=h5_text(g.attrs["units"]), fit_order=int(g.attrs["fit_order"]),
            offset=g["offset"][()], X=g["X"][()], Z=g["Z"][()], M=g["M"][()],
            keys=list(g["key"].asstr()[()]),
            errors={f: g[f"{f}_error"][()] for f in FORCES} if "X_error" in g else None,
            beats={f: g[f"{f}_beats"][()] for f in FORCES} if "X_beats" in g else None,
            n_beats=g["n_beats"][()] if "n_beats" in g else None,
        )
    return out


def read_fits(f: h5py.File) -> dict[str, StoredFit]:
    """Every ``fits/<derivative>/``, by derivative name."""
    out = {}
    if "fits" in f:
        verify(f["fits"])
    for name, g in (f["fits"].items() if "fits" in f else ()):
        a = g.attrs
        out[name] = StoredFit(
            name=name, series=h5_text(a["series"]), force=h5_text(a["force"]),
            order=int(a["order"]), derivative=float(a["derivative"]),
            residual_rms=float(a["residual_rms"]), stderr=float(a["stderr"]),
            units=h5_text(a["units"]), coefficients=g["coefficients"][()],
        )
    return out


# ---------------------------------------------------------------------------
# derivatives/


def write_derivatives(f: h5py.File, dset: DerivativeSet, group: str = "derivatives") -> None:
    """Write the set into ``derivatives/`` (created when missing).

    Datasets ``stability`` (9,) and, when present, ``control`` (12,), float64,
    with attributes ``names``, ``units`` and ``doc``; the scaling quantities,
    ``name``, ``description``, ``source`` (and ``case``) as attributes of the
    group.
    """
    g = checked(f.require_group(group))
    for key in ("stability", "control"):
        if key in g:
            del g[key]
    ds = g.create_dataset("stability", data=dset.stability_array())
    ds.attrs["names"] = list(STABILITY_NAMES)
    ds.attrs["units"] = ["1"] * len(STABILITY_NAMES)
    ds.attrs["doc"] = "non-dimensional derivatives of X+, Z+, M+ by u+, w+, q+ (docs/method.md §4)"
    if dset.control is not None:
        dc = g.create_dataset("control", data=dset.control_array())
        dc.attrs["names"] = list(CONTROL_NAMES)
        dc.attrs["units"] = ["1/rad"] * len(CONTROL_NAMES)
        dc.attrs["doc"] = "derivatives of X+, Z+, M+ by Phi, alpha1, phi_bar, alpha2 per rad"
    for k in INSECT_NAMES:
        g.attrs[k] = float(getattr(dset, k))
    g.attrs["name"] = dset.name
    g.attrs["description"] = dset.description
    g.attrs["source"] = dset.source
    if dset.case_path:
        g.attrs["case"] = dset.case_path
    elif "case" in g.attrs:
        del g.attrs["case"]
    seal(g)


def read_derivatives(f: h5py.File, group: str = "derivatives",
                     source: str | None = None) -> DerivativeSet:
    """The set in ``derivatives/`` (without the input texts); errors, a
    :class:`~flapcfd.config.ConfigError`, name ``source`` (default
    ``<file>:/derivatives``)."""
    g = f[group]
    where = source or f"{f.filename}:{g.name}"
    verify(g)

    def table(key: str, names: tuple[str, ...]) -> dict[str, float] | None:
        if key not in g:
            return None
        ds = g[key]
        stored = [h5_text(n) for n in ds.attrs.get("names", [])]
        values = np.asarray(ds[()], dtype=float)
        if stored != list(names) or values.shape != (len(names),):
            raise ConfigError(
                f"{where}/{key}: expected {len(names)} values named {', '.join(names)}"
            )
        bad = [n for n, v in zip(names, values) if not np.isfinite(v)]
        if bad:
            raise ConfigError(f"{where}/{key}: {', '.join(bad)} not finite")
        return {n: float(v) for n, v in zip(names, values)}

    stability = table("stability", STABILITY_NAMES)
    if stability is None:
        raise ConfigError(f"{where}: no 'stability' dataset")
    missing = [k for k in INSECT_NAMES if k not in g.attrs]
    if missing:
        raise ConfigError(f"{where}: missing attribute(s) {', '.join(missing)}")
    control = table("control", CONTROL_NAMES)
    # the ranges of a derivative-set file apply to a stored set too
    validate({"insect": {k: float(g.attrs[k]) for k in INSECT_NAMES}, "stability": stability},
             SCHEMA, where)
    if control is not None:
        validate({"control": control}, CONTROL_SCHEMA, where)
    return DerivativeSet(
        stability=stability,
        control=control,
        **{k: float(g.attrs[k]) for k in INSECT_NAMES},
        name=h5_text(g.attrs.get("name", "")),
        description=h5_text(g.attrs.get("description", "")),
        source=where,
        case_path=h5_text(g.attrs.get("case", "")),
    )


def read_derivative_set_h5(path: str | Path, group: str = "derivatives") -> DerivativeSet:
    """Read the derivative set stored in a results HDF5 file.

    The input text is taken from the file's provenance (``/input/derivatives``)
    when present.  The ``format`` attribute is not checked: any HDF5 file
    with a ``derivatives/`` group written in this layout is read.
    """
    path = Path(path)
    with open_results(path, strict=False) as f:
        if group not in f:
            raise ConfigError(f"{path}: no '{group}/' group: not a results file with derivatives")
        dset = read_derivatives(f, group, source=f"{path}:{group}")
        root = read_root(f)
    return replace(dset, text=root.get("input/derivatives", ""),
                   case_text=root.get("input/case", ""))


def load_derivative_set(path: str | Path) -> DerivativeSet:
    """Read a derivative set from a TOML file or a results HDF5 file.

    The kind is recognised from the content (the HDF5 signature), not the
    file name.  Errors are :class:`~flapcfd.config.ConfigError` naming the
    file and the key.
    """
    path = Path(path)
    if is_hdf5(path):
        return read_derivative_set_h5(path)
    _, text = read_toml(path)
    return derivative_set_from_text(text, str(path))


# ---------------------------------------------------------------------------
# linear/


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def _none(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _ds(group: h5py.Group, name: str, data: np.ndarray, rows, cols, units: str) -> None:
    ds = group.create_dataset(name, data=data)
    if rows is not None:
        ds.attrs["rows"] = list(rows)
    if cols is not None:
        ds.attrs["columns"] = list(cols)
    ds.attrs["units"] = units


def write_linear(f: h5py.File, analysis: LinearAnalysis) -> None:
    """Write ``analysis`` as ``linear/`` (replacing what the group held)."""
    group = checked(f.require_group("linear"))
    for key in list(group):
        del group[key]
    m = analysis.model
    group.attrs["name"] = analysis.name
    group.attrs["states"] = list(STATES)
    group.attrs["controls"] = list(CONTROLS)
    group.attrs["time_unit"] = "wing beat"
    group.attrs["wingbeat_frequency_hz"] = m.wingbeat_frequency_hz
    group.attrs["settings"] = json.dumps(analysis.settings.to_dict())
    group.attrs["notes"] = _strs(analysis.notes)
    _ds(group, "A", m.A, rows=STATES, cols=STATES, units="1/wing beat")
    if m.B is not None:
        _ds(group, "B", m.B, rows=STATES, cols=CONTROLS, units="1/(rad wing beat)")
    group["eigenvalues"] = analysis.eigenvalues
    group["eigenvalues"].attrs["units"] = "1/wing beat"
    _ds(group, "eigenvectors", analysis.eigenvectors, rows=STATES, cols=None, units="1")
    g = group.create_group("modes")
    g["index"] = np.array([mode.index for mode in analysis.modes])
    g["kind"] = np.array([mode.kind for mode in analysis.modes], dtype=h5py.string_dtype())
    g["stable"] = np.array([mode.stable for mode in analysis.modes])
    for key, units in (("index", "1 (1-based mode number)"), ("kind", "text"),
                       ("stable", "bool")):
        g[key].attrs["units"] = units
    for key in ("period", "time_to_double", "time_to_half"):
        g[key] = np.array([_nan(getattr(mode, key)) for mode in analysis.modes])
        g[key].attrs["units"] = "wing beats"
        g[key + "_s"] = np.array([_nan(getattr(mode, key + "_s")) for mode in analysis.modes])
        g[key + "_s"].attrs["units"] = "s"
    g["reference"] = np.array([mode.reference for mode in analysis.modes])
    g["reference"].attrs["units"] = "state index (0-based, into linear.attrs['states'])"
    _ds(g, "eigenvector_magnitude", np.column_stack([mode.magnitude for mode in analysis.modes]),
        rows=STATES, cols=None, units="1 (relative to the reference state)")
    _ds(g, "eigenvector_phase_deg", np.column_stack([mode.phase_deg for mode in analysis.modes]),
        rows=STATES, cols=None, units="deg (relative to the reference state)")
    if analysis.modal is not None:
        _ds(group, "modal_M", analysis.modal.M, rows=STATES, cols=None, units="1")
        _ds(group, "modal_A", analysis.modal.A_nn, rows=None, cols=None, units="1/wing beat")
        if analysis.modal.B_n is not None:
            _ds(group, "modal_B", analysis.modal.B_n, rows=None, cols=CONTROLS,
                units="1/(rad wing beat)")
            _ds(group, "mode_control_authority", analysis.modal.authority, rows=None,
                cols=CONTROLS, units="1")
            group["mode_control_authority"].attrs["threshold"] = (
                analysis.settings.authority_threshold
            )
    c = analysis.controllability
    if c is not None:
        g = group.create_group("controllability")
        g["subsets"] = np.array(["+".join(s) for s in c.subsets], dtype=h5py.string_dtype())
        g["kalman_rank"] = c.kalman_rank
        g["kalman_sigma_ratio"] = c.kalman_sigma_ratio
        g["pbh_margin"] = c.pbh_margin
        g["authority"] = c.authority
        g["controllable"] = c.controllable
        for key, units in (("subsets", "text (controls joined by +)"), ("kalman_rank", "1"),
                           ("kalman_sigma_ratio", "1 (sigma_min / sigma_max)"),
                           ("pbh_margin", "1"), ("authority", "1"), ("controllable", "bool")):
            g[key].attrs["units"] = units
        g.attrs["rank_rtol"] = c.rank_rtol
        g.attrs["authority_threshold"] = c.authority_threshold
    g = group.create_group("designs")
    g.attrs["order"] = _strs(analysis.designs)
    for name, d in analysis.designs.items():
        dg = g.create_group(name)
        dg.attrs["kind"] = d.kind
        dg.attrs["controls"] = list(d.controls)
        dg.attrs["gain_names"] = list(d.gains)
        dg.attrs["gain_meaning"] = [d.gain_meaning[k] for k in d.gains]
        dg["gains"] = np.array(list(d.gains.values()), dtype=float)
        _ds(dg, "K", d.K, rows=CONTROLS, cols=STATES, units="rad per state unit")
        dg["K"].attrs["convention"] = "c = +K x (python-control: u = -K x)"
        dg["gains"].attrs["units"] = "rad per state unit (gain_meaning names each)"
        dg["gains"].attrs["convention"] = "c = +K x (python-control: u = -K x)"
        dg["target_poles"] = d.target_poles.astype(complex)
        dg["closed_loop_eigenvalues"] = d.closed_loop_eigenvalues
        dg["subsystem_eigenvalues"] = d.subsystem_eigenvalues.astype(complex)
        for key in ("target_poles", "closed_loop_eigenvalues", "subsystem_eigenvalues"):
            dg[key].attrs["units"] = "1/wing beat"
    g = group.create_group("responses")
    g.attrs["order"] = _strs(analysis.responses)
    for name, r in analysis.responses.items():
        rg = g.create_group(name)
        rg["t"] = r.t
        rg["t"].attrs["units"] = "wing beats"
        _ds(rg, "x", r.x, rows=None, cols=STATES, units="u+, w+, q+, rad")
        if r.c is not None:
            _ds(rg, "c", r.c, rows=None, cols=CONTROLS, units="rad")
    seal(group)


def read_linear(f: h5py.File) -> LinearAnalysis:
    """The :class:`~derivs.linear.analysis.LinearAnalysis` that
    :func:`write_linear` wrote (round-trip exact)."""
    group = f["linear"]
    verify(group)
    n_hz = float(group.attrs["wingbeat_frequency_hz"])
    settings = AnalysisSettings.from_dict(json.loads(h5_text(group.attrs["settings"])))
    model = LinearModel(
        A=group["A"][()], B=group["B"][()] if "B" in group else None,
        wingbeat_frequency_hz=n_hz,
    )
    g = group["modes"]
    lam, vec = group["eigenvalues"][()], group["eigenvectors"][()]
    modes = tuple(
        Mode(
            index=int(g["index"][i]), eigenvalue=complex(lam[i]), kind=h5_text(g["kind"][i]),
            stable=bool(g["stable"][i]), period=_none(g["period"][i]),
            time_to_double=_none(g["time_to_double"][i]),
            time_to_half=_none(g["time_to_half"][i]), wingbeat_frequency_hz=n_hz,
            eigenvector=vec[:, i], reference=int(g["reference"][i]),
        )
        for i in range(lam.size)
    )
    modal = None
    if "modal_M" in group:
        has_b = "modal_B" in group
        authority = group["mode_control_authority"][()] if has_b else None
        modal = ModalDecomposition(
            M=group["modal_M"][()], A_nn=group["modal_A"][()],
            B_n=group["modal_B"][()] if has_b else None, authority=authority,
            moves=None if authority is None else authority >= settings.authority_threshold,
        )
    ctrl = None
    if "controllability" in group:
        g = group["controllability"]
        ctrl = Controllability(
            subsets=tuple(tuple(h5_text(s).split("+")) for s in g["subsets"][()]),
            kalman_rank=g["kalman_rank"][()], kalman_sigma_ratio=g["kalman_sigma_ratio"][()],
            pbh_margin=g["pbh_margin"][()], authority=g["authority"][()],
            rank_rtol=float(g.attrs["rank_rtol"]),
            authority_threshold=float(g.attrs["authority_threshold"]),
        )
    designs = {}
    g = group["designs"]
    for name in (h5_text(s) for s in g.attrs["order"]):
        dg = g[name]
        names = [h5_text(s) for s in dg.attrs["gain_names"]]
        designs[name] = Design(
            name=name, kind=h5_text(dg.attrs["kind"]),
            controls=tuple(h5_text(s) for s in dg.attrs["controls"]), K=dg["K"][()],
            gains={k: float(v) for k, v in zip(names, dg["gains"][()])},
            gain_meaning=dict(zip(names, (h5_text(s) for s in dg.attrs["gain_meaning"]))),
            target_poles=dg["target_poles"][()],
            closed_loop_eigenvalues=dg["closed_loop_eigenvalues"][()],
            subsystem_eigenvalues=dg["subsystem_eigenvalues"][()],
        )
    responses = {}
    g = group["responses"]
    for name in (h5_text(s) for s in g.attrs["order"]):
        rg = g[name]
        responses[name] = Response(
            name=name, t=rg["t"][()], x=rg["x"][()], c=rg["c"][()] if "c" in rg else None
        )
    return LinearAnalysis(
        name=h5_text(group.attrs["name"]), settings=settings, model=model,
        modes=modes, modal=modal, controllability=ctrl, designs=designs,
        responses=responses, notes=tuple(h5_text(s) for s in group.attrs["notes"]),
    )


def stored_settings(path: str | Path) -> AnalysisSettings | None:
    """The settings an earlier analysis stored in a results file
    (``linear/`` attribute ``settings``), so that re-analysing the file
    repeats it; ``None`` for a file that is not HDF5 or holds none."""
    if not is_hdf5(path):
        return None
    with open_results(path, strict=False) as f:
        if "linear" not in f or "settings" not in f["linear"].attrs:
            return None
        verify(f["linear"])
        return AnalysisSettings.from_dict(json.loads(h5_text(f["linear"].attrs["settings"])))


# ---------------------------------------------------------------------------
# uncertainty/


@dataclass(frozen=True)
class StoredUncertainty:
    """What ``uncertainty/`` holds (see :class:`derivs.uncertainty.Uncertainty`).

    ``parts`` and ``total`` by derivative name; ``by_beat`` by name (beats
    1 … ``n_beats``); ``modes`` one dict per mode with ``error_real``,
    ``error_imag``, ``period_error``, ``time_to_double_error``,
    ``time_to_half_error`` (wing beats, ``nan`` where none) and
    ``stability_uncertain``.
    """

    names: list[str]
    total: dict[str, float]
    parts: dict[str, dict[str, float]]
    by_beat: dict[str, np.ndarray]
    modes: list[dict[str, Any]]
    combination: str
    compare: str
    compare_name: str


_MODE_ERRORS = ("error_real", "error_imag", "period_error", "time_to_double_error",
                "time_to_half_error")


def write_uncertainty(f: h5py.File, u: Uncertainty) -> None:
    """Write (or replace) ``uncertainty/``: the error bar of every
    derivative, its parts, each derivative by beat and the modes' error bars."""
    g = _replace_group(f, "uncertainty")
    names = list(DERIVATIVE_NAMES)
    units = [derivative_units(n) for n in names]
    g.attrs["combination"] = u.combination
    g.attrs["parts"] = list(PARTS)
    g.attrs["compare"] = u.compare
    g.attrs["compare_name"] = u.compare_name
    ds = g.create_dataset("names", data=names, dtype=h5py.string_dtype())
    ds.attrs["units"] = "text (the derivatives, in the order of every array here)"
    ds = g.create_dataset("total", data=np.array([u.total[n] for n in names]))
    ds.attrs["units"] = units
    ds.attrs["doc"] = "error bar of each derivative: " + u.combination
    docs = {"beats": "beat convergence: sum |w_i| e_i of the fit's slope weights and the "
                     "points' limit errors",
            "fit": "the fit's standard error of the slope (nan: a 3-point central difference)",
            "level": "|D - D_other| from the compared grid level (nan: none compared)"}
    for part in PARTS:
        ds = g.create_dataset(part, data=np.array([u.parts[part][n] for n in names]))
        ds.attrs["units"] = units
        ds.attrs["doc"] = docs[part]
    bb = g.create_dataset("by_beat", data=u.by_beat_array())
    bb.attrs["rows"] = names
    bb.attrs["units"] = units
    bb.attrs["doc"] = ("each derivative recomputed from each beat's means (columns: beats "
                       "1, 2, ...)")
    beat = g.create_dataset("beat", data=np.arange(1, u.n_beats + 1, dtype=np.int64))
    beat.attrs["units"] = "wing beats (from the start of each run)"
    mg = g.create_group("modes")
    mg["index"] = np.array([m.index for m in u.modes], dtype=np.int64)
    mg["index"].attrs["units"] = "1 (1-based mode number, as in linear/modes)"
    mg["eigenvalue"] = np.array([m.eigenvalue for m in u.modes], dtype=complex)
    mg["eigenvalue"].attrs["units"] = "1/wing beat"
    for key in _MODE_ERRORS:
        mg[key] = np.array([getattr(m, key) for m in u.modes], dtype=float)
        mg[key].attrs["units"] = "1/wing beat" if key.startswith("error") else "wing beats"
    mg["stability_uncertain"] = np.array([m.stability_uncertain for m in u.modes])
    mg["stability_uncertain"].attrs["units"] = "bool"
    seal(g)


def read_uncertainty(f: h5py.File) -> StoredUncertainty | None:
    """``uncertainty/``, or ``None`` in a file without it."""
    if "uncertainty" not in f:
        return None
    g = f["uncertainty"]
    verify(g)
    names = list(g["names"].asstr()[()])
    parts = [h5_text(p) for p in g.attrs["parts"]]
    bb = g["by_beat"][()]
    mg = g["modes"]
    modes = [{"index": int(mg["index"][i]), "eigenvalue": complex(mg["eigenvalue"][i]),
              **{k: float(mg[k][i]) for k in _MODE_ERRORS},
              "stability_uncertain": bool(mg["stability_uncertain"][i])}
             for i in range(mg["index"].shape[0])]
    return StoredUncertainty(
        names=names, total=dict(zip(names, map(float, g["total"][()]))),
        parts={p: dict(zip(names, map(float, g[p][()]))) for p in parts},
        by_beat={n: bb[i] for i, n in enumerate(names)}, modes=modes,
        combination=h5_text(g.attrs["combination"]), compare=h5_text(g.attrs["compare"]),
        compare_name=h5_text(g.attrs["compare_name"]),
    )


# ---------------------------------------------------------------------------
# whole files


def write_results(path: str | Path, dset: DerivativeSet, analysis: LinearAnalysis) -> None:
    """A results HDF5 file with provenance, ``derivatives/`` and ``linear/``
    (``derivs analyze --out``).

    The file is created (or replaced).  Its root attributes are those of
    :func:`flapcfd.io.provenance.stamp` with ``format = "derivs-results"``
    and ``derivs_version``; the derivative set's input text (and that of a
    referenced case) is in ``/input``.
    """
    with atomic_h5(path) as f:
        stamp(f, FORMAT, dset.inputs(), version=VERSION)
        seal(f["input"])
        f.attrs["derivs_version"] = __version__
        write_derivatives(f, dset)
        write_linear(f, analysis)


def write_pipeline(f: h5py.File, result: PipelineResult) -> None:
    """The pipeline's last write: the root attributes ``derivs_version``,
    ``case_name``, ``case_source``, ``aero_model`` and ``equilibrium/``,
    ``series/``, ``fits/``, ``derivatives/``, ``linear/``, ``uncertainty/``
    (replacing earlier ones) into an open, writable results file."""
    for name in _OUTCOME:
        if name in f:
            del f[name]
    f.attrs["derivs_version"] = __version__
    f.attrs["case_name"] = result.case_name
    f.attrs["case_source"] = result.case_source
    f.attrs["aero_model"] = result.model_name
    write_equilibrium(f, result.equilibrium)
    write_series(f, result.series)
    write_derivatives(f, result.derivatives)
    write_linear(f, result.analysis)
    if result.uncertainty is not None:
        write_uncertainty(f, result.uncertainty)
