"""The simulation file of ``derivs simulate`` (format ``derivs-simulation``,
docs/hdf5-schema.md) and the command's orchestration: where the equilibrium,
the derivatives and the gains come from, the checkpoint at every beat's
end, and the resume of an interrupted or extended simulation
(:func:`run_simulation`).

Layout (every dataset with ``units``):

* root attributes: provenance, ``aero``, ``level``, ``status``
  (``running`` while checkpointed, ``finished``), ``identity`` (JSON of what
  fixes the flight: settings without ``beats``, model, level, equilibrium,
  source), ``settings`` (JSON), ``source`` (the ``--from`` file);
* ``input/case``: the case text;
* ``history/``: one dataset per column of
  :class:`~derivs.flight.simulate.FlightHistory` (t in wing beats from the
  start, the state, the loads, the controls, the CFD's sub-iterations,
  residual, converged flag and wall time per step);
* ``beats/start`` (n + 1, 4) and ``beats/mean`` (n, 4): the state at each
  beat start after the release and its mean over each beat;
* ``linear/``: ``x``, ``controls`` (the linear model's flight at the
  released times ``t``), ``A``, ``B``, ``K``, and ``eigenvalues_*``
  (real, imaginary) per wing beat;
* ``fit``: attributes ``summary`` (JSON of the fit of the simulated and of
  the linear flight);
* ``checkpoint/``: the coupler, control schedule and aerodynamic state
  (:func:`flapcfd.io.runfile.write_state`) after the last complete beat.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flapcfd.config import ConfigError
from flapcfd.io.h5 import atomic_h5, check_output, checked, open_h5, seal, verify
from flapcfd.io.provenance import h5_text, stamp
from flapcfd.io.runfile import read_state, write_state
from flapcfd.wing.kinematics import FreeKinematics

from derivs.case import DerivsCase
from derivs.flight.body import STATE_UNITS, RigidBody
from derivs.flight.control import ControlSchedule, Controller
from derivs.flight.models import (
    AnalyticFlight,
    BodyTrack,
    CFDFlight,
    ControlTrack,
    QuasiSteadyFlight,
    base_kinematics,
)
from derivs.flight.simulate import Flight, FlightHistory, FlightResult, FlightSettings
from derivs.linear.analysis import LinearAnalysis, analyze
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, EvalPoint, kinematics_for

__all__ = ["FORMAT", "Source", "load_source", "run_simulation", "read_simulation"]

FORMAT = "derivs-simulation"
ProgressFn = Callable[[str], Any]

_COLUMN_UNITS = {"t": "wing beats (from the start)", **STATE_UNITS, "X": "1 (X+, ½ρU²S_t)",
                 "Z": "1 (Z+, ½ρU²S_t)", "M": "1 (M+, ½ρU²S_t c̄)",
                 **{f"c_{c}": "rad" for c in CONTROLS}, "n_sub": "1 (sub-iterations)",
                 "residual": "1 (final residual of the step)",
                 "converged": "1 (1: converged, 0: not, NaN: no solver)", "wall_s": "s"}


@dataclass(frozen=True)
class Source:
    """Where a simulation's equilibrium, derivatives and designs come from.

    Attributes
    ----------
    path : str
        The file (``""``: the quasi-steady pipeline run for the occasion).
    model_name : str
        The aerodynamic model that made it (``""`` for a derivative set).
    point : EvalPoint or None
        The trimmed equilibrium (``None`` for a derivative set file).
    analysis : LinearAnalysis
        The linear analysis of its derivatives (designs included).
    runs : Path or None
        The CFD run store of a results file (``<results>.runs``).
    level : str or None
        The CFD level of a results file's runs.
    """

    path: str
    model_name: str
    point: EvalPoint | None
    analysis: LinearAnalysis
    runs: Path | None = None
    level: str | None = None


def _pipeline_level(path: Path) -> str | None:
    from derivs.resultsfile import open_results

    with open_results(path) as f:
        text = h5_text(f["input"]["case"][()]) if "input" in f and "case" in f["input"] else ""
    if not text:
        return None
    from flapcfd.case import case_from_text

    return case_from_text(text, f"{path} (stored case)")["cfd"]["level"]


def load_source(dcase: DerivsCase, path: str | Path | None, aero: str,
                progress: ProgressFn | None = None) -> Source:
    """The equilibrium and analysis a simulation starts from: a results
    file of ``derivs run``, a derivative set (TOML, only for ``analytic``),
    or, with neither, the quasi-steady pipeline of the case run now (in a
    temporary folder; seconds)."""
    from derivs.resultsfile import (
        is_hdf5,
        load_derivative_set,
        open_results,
        read_equilibrium,
        read_root,
        stored_settings,
    )

    if path is None:
        if aero == "cfd":
            raise ConfigError(
                "derivs simulate --aero cfd needs --from RESULTS.h5: the results file of "
                f"`derivs run {dcase.case.source} --aero cfd --level LEVEL` (its equilibrium's "
                "periodic flow is the start, its derivatives the linear model)")
        from derivs.api import run_study

        if progress is not None:
            progress("no --from: running the quasi-steady pipeline of the case for the "
                     "equilibrium, the derivatives and the designs")
        with tempfile.TemporaryDirectory(prefix="derivs-simulate-") as tmp:
            res = run_study(dcase, "quasi-steady", out=Path(tmp) / "qs.h5")
        return Source("", "quasi-steady", res.equilibrium.point, res.analysis)
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--from {path}: file not found")
    dset = load_derivative_set(path)
    settings = (stored_settings(path) if is_hdf5(path) else None) or dcase.analysis
    analysis = analyze(dset, settings)
    if not is_hdf5(path):
        if aero != "analytic":
            raise ConfigError(f"--from {path}: a derivative set has no equilibrium to fly from; "
                              "give a results file of `derivs run`, or use --aero analytic")
        return Source(str(path), "", None, analysis)
    with open_results(path) as f:
        eq = read_equilibrium(f)
        model_name = read_root(f).get("aero_model", "")
    if eq is None:
        if aero != "analytic":
            raise ConfigError(f"--from {path}: holds no equilibrium (not a finished "
                              "`derivs run`); use --aero analytic or another file")
        return Source(str(path), model_name, None, analysis)
    return Source(str(path), model_name, eq.point, analysis, runs=path.with_suffix(".runs"),
                  level=_pipeline_level(path) if model_name == "cfd" else None)


def _controller(analysis: LinearAnalysis, name: str | None, limit_deg: float
                ) -> Controller | None:
    if name is None or name == "none":
        return None
    if name not in analysis.designs:
        known = ", ".join(analysis.designs) or "none (no control derivatives or no feasible design)"
        raise ConfigError(f"--control {name}: no such design in the analysis; designs: {known}, "
                          "or none")
    return Controller(name=name, K=analysis.designs[name].K, limit=math.radians(limit_deg))


def _identity(settings: FlightSettings, aero: str, level: str | None, source: Source,
              dcase: DerivsCase) -> str:
    from flapcfd.case import physics_signature

    s = settings.summary()
    s.pop("beats")
    return json.dumps({"settings": s, "aero": aero, "level": level, "source": source.path,
                       "equilibrium": None if source.point is None else source.point.key(),
                       "case": physics_signature(dcase.case)}, sort_keys=True, default=str)


def _same_identity(stored: str | None, identity: str) -> bool:
    """Whether a file's stored identity is ``identity``, its case signature
    compared normalized (:func:`flapcfd.case.normalized_signature`)."""
    from flapcfd.case import normalized_signature

    if stored is None:
        return False
    try:
        a, b = json.loads(stored), json.loads(identity)
    except (TypeError, ValueError):
        return False
    for d in (a, b):
        if isinstance(d.get("case"), dict):
            d["case"] = normalized_signature(d["case"])
    return a == b


def _write(path: Path, flight: Flight, result: FlightResult | None, *, status: str,
           identity: str, aero: str, level: str | None, source: Source, case_text: str,
           linear: LinearModel) -> None:
    with atomic_h5(path) as raw:
        stamp(raw, FORMAT, {"case": case_text})
        raw.attrs.update({"aero": aero, "level": level or "", "status": status,
                          "identity": identity, "source": source.path,
                          "source_model": source.model_name,
                          "settings": json.dumps(flight.settings.summary())})
        f = checked(raw)
        h = f.create_group("history")
        a = flight.history.as_array()
        for i, name in enumerate(FlightHistory.COLUMNS):
            ds = h.create_dataset(name, data=a[:, i])
            ds.attrs["units"] = _COLUMN_UNITS[name]
        seal(raw["history"])
        lin = f.create_group("linear")
        for name, m, unit in (("A", linear.A, "1/wing beat"),
                              ("B", linear.B, "1/(rad wing beat)")):
            if m is not None:
                lin.create_dataset(name, data=m).attrs["units"] = unit
        if flight.settings.controller is not None:
            lin.create_dataset("K", data=flight.settings.controller.K).attrs["units"] = \
                "rad per unit state (c = +K x)"
        if result is not None:
            b = f.create_group("beats")
            b.create_dataset("start", data=result.beat_start).attrs["units"] = \
                "U, U, 1/t_w, rad (δu+, δw+, δq+, δθ)"
            b.create_dataset("mean", data=result.beat_mean).attrs["units"] = \
                "U, U, 1/t_w, rad (δu+, δw+, δq+, δθ)"
            seal(raw["beats"])
            if result.linear_x is not None:
                lin.create_dataset("t", data=result.t[result.t >= -1e-12]).attrs["units"] = \
                    "wing beats (from the release)"
                lin.create_dataset("x", data=result.linear_x).attrs["units"] = \
                    "U, U, 1/t_w, rad (δu+, δw+, δq+, δθ)"
                lin.create_dataset("controls", data=result.linear_c).attrs["units"] = "rad"
            for k, v in result.eigenvalues.items():
                lin.create_dataset(f"eigenvalues_{k}", data=np.column_stack(
                    [v.real, v.imag])).attrs["units"] = "1/wing beat (real, imaginary)"
            raw.attrs["fit"] = json.dumps({
                "simulated": None if result.fit is None else result.fit.summary(),
                "linear": None if result.linear_fit is None else result.linear_fit.summary(),
                "within_beat_peak_to_peak": result.within_beat, "notes": list(result.notes)})
        seal(raw["linear"])
        cp = f.create_group("checkpoint")
        write_state(cp.raw, flight.checkpoint_state())
        seal(raw["checkpoint"])


def _root_attrs(f: Any) -> dict[str, Any]:
    return {k: h5_text(v) if isinstance(v, (bytes, str)) else v for k, v in f.attrs.items()}


def _read_checkpoint(path: Path) -> tuple[dict[str, Any], dict[str, Any], np.ndarray]:
    with open_h5(path, FORMAT, what="derivs simulation file") as f:
        attrs = _root_attrs(f)
        for g in ("history", "checkpoint"):
            verify(f[g])
        hist = np.column_stack([f["history"][c][()] for c in FlightHistory.COLUMNS])
        state = read_state(f["checkpoint"])
    return attrs, state, hist


def read_simulation(path: str | Path) -> dict[str, Any]:
    """The attributes and arrays of a simulation file (for reports and
    tests): ``attrs``, ``history`` (by column), ``beats``, ``linear``,
    ``fit`` (parsed JSON)."""
    path = Path(path)
    with open_h5(path, FORMAT, what="derivs simulation file") as f:
        attrs = _root_attrs(f)
        out = {"attrs": attrs,
               "history": {c: f["history"][c][()] for c in FlightHistory.COLUMNS},
               "beats": {k: v[()] for k, v in f["beats"].items()} if "beats" in f else {},
               "linear": {k: v[()] for k, v in f["linear"].items()},
               "fit": json.loads(attrs["fit"]) if "fit" in attrs else None}
    return out


def run_simulation(
    dcase: DerivsCase, aero: str, settings: FlightSettings, *, source: Source,
    control: str | None = None, control_limit_deg: float = 10.0, level: str | None = None,
    out: str | Path | None = None, force: bool = False, threads: int = 0,
    progress: ProgressFn | None = None,
) -> FlightResult:
    """Build the flight of ``derivs simulate`` and fly it (module docstring).

    ``settings.controller`` is replaced by the design named ``control`` of
    the source's analysis; for ``cfd`` the steps per beat are the level's.
    With ``out``, a checkpoint is written at every beat's end, and a file of
    the same flight (same settings other than ``beats``) is continued from
    its checkpoint; one of another flight is refused unless ``force``.
    """
    case = dcase.case
    ref = case.ref
    body = RigidBody.from_reference(ref)
    analysis = source.analysis
    linear = analysis.model
    settings = replace(settings, controller=_controller(analysis, control, control_limit_deg))
    if settings.controller is not None and linear.B is None:
        raise ConfigError("a closed loop needs control derivatives; the source has none")
    if source.point is None and aero != "analytic":
        raise ConfigError(f"--aero {aero} needs an equilibrium: give --from a results file")
    point = source.point or EvalPoint.from_case(case)
    base = base_kinematics(kinematics_for(case, point))
    schedule = ControlSchedule(settings.blend)
    track = BodyTrack(ref.tau_c)
    motion = FreeKinematics(base, ControlTrack(schedule, ref.tau_c), track)
    run_level = None
    if aero == "analytic":
        model: Any = AnalyticFlight(motion, settings.steps_per_beat, linear, body.m, body.Iy,
                                    ref.W_plus)
    elif aero == "quasi-steady":
        model = QuasiSteadyFlight(motion, settings.steps_per_beat, case)
    elif aero == "cfd":
        from derivs.aero import CFDAero

        run_level = level or source.level or case["cfd"]["level"]
        if source.level is not None and run_level != source.level:
            raise ConfigError(f"--level {run_level}: the results file {source.path} holds runs "
                              f"on level {source.level}")
        if source.runs is None:
            raise ConfigError(f"--from {source.path}: not a CFD results file (no run store)")
        cfd = CFDAero(case, run_level, source.runs)
        flow = cfd.run_file(point)
        if not flow.is_file():
            raise ConfigError(f"--from {source.path}: the equilibrium's run file {flow} is "
                              "missing (the run store must be next to the results file)")
        if progress is not None:
            progress(f"free flight on level {run_level}, from the equilibrium's periodic flow "
                     f"{flow}")
        model = CFDFlight(motion, cfd.case_for(point), run_level, flow, threads)
        settings = replace(settings, steps_per_beat=model.steps_per_beat)
    else:
        raise ConfigError(f"--aero {aero}: unknown; choose analytic, quasi-steady or cfd")
    identity = _identity(settings, aero, run_level, source, dcase)
    case_text = case.resolved_text()
    path = Path(out) if out is not None else None
    resume = None
    if path is not None:
        check_output(path, FORMAT, force=force, what="derivs simulation file")
        if path.exists() and not force:
            attrs, state, hist = _read_checkpoint(path)
            if not _same_identity(attrs.get("identity"), identity):
                raise ConfigError(
                    f"{path}: holds another flight (other settings, model, level, equilibrium "
                    "or case); choose another --out, or add --force to replace it")
            resume = (state, hist)

    def checkpoint(fl: Flight) -> None:
        _write(path, fl, None, status="running", identity=identity, aero=aero,
               level=run_level, source=source, case_text=case_text, linear=linear)

    flight = Flight(settings, body, model, track, schedule,
                    checkpoint=checkpoint if path is not None else None, progress=progress)
    if resume is not None:
        flight.load_checkpoint(*resume)
        if progress is not None:
            progress(f"continuing {path} from beat {flight.t - settings.hold_beats:.0f}")
    notes = []
    if source.model_name and source.model_name != aero and aero != "analytic":
        notes.append(f"the linear model is the {source.model_name} pipeline's, the flight's "
                     f"aerodynamics {aero}: the comparison mixes two models")
    try:
        flight.run()
    except KeyboardInterrupt:
        if path is not None:
            raise KeyboardInterrupt(
                f"interrupted at beat {flight.t - settings.hold_beats:.2f}: the checkpoint of "
                f"the last complete beat is in {path}; the same command continues it") from None
        raise
    result = flight.result(linear, "finished", tuple(notes))
    if path is not None:
        _write(path, flight, result, status="finished", identity=identity, aero=aero,
               level=run_level, source=source, case_text=case_text, linear=linear)
    return result
