"""The HDF5 format of the linear analysis (``docs/hdf5-schema.md``): the
``linear/`` group of a results file (:func:`write_analysis`,
:func:`read_analysis_fields`, behind
:meth:`LinearAnalysis.write_h5 <derivs.linear.analysis.LinearAnalysis.write_h5>`
and :meth:`~derivs.linear.analysis.LinearAnalysis.read_h5`), a whole results
file (:func:`write_results`) and the settings stored in one
(:func:`stored_settings`).  No files are touched except by these functions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from flapcfd.io.provenance import h5_text, stamp

from derivs import __version__
from derivs.derivset import DerivativeSet
from derivs.linear.controllability import Controllability
from derivs.linear.design import Design
from derivs.linear.modal import ModalDecomposition
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, STATES
from derivs.linear.modes import Mode
from derivs.linear.response import Response
from derivs.linear.settings import AnalysisSettings

if TYPE_CHECKING:  # the analysis imports this module, not the other way round
    from derivs.linear.analysis import LinearAnalysis

__all__ = ["write_analysis", "read_analysis_fields", "write_results", "stored_settings"]


def write_analysis(group: h5py.Group, analysis: LinearAnalysis) -> None:
    """Write ``analysis`` into ``group`` (the ``linear/`` group of a results
    file), replacing what the group held."""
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
    for key in ("period", "time_to_double", "time_to_half"):
        g[key] = np.array([_nan(getattr(mode, key)) for mode in analysis.modes])
        g[key].attrs["units"] = "wing beats"
        g[key + "_s"] = np.array([_nan(getattr(mode, key + "_s")) for mode in analysis.modes])
        g[key + "_s"].attrs["units"] = "s"
    g["reference"] = np.array([mode.reference for mode in analysis.modes])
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
        dg["target_poles"] = d.target_poles.astype(complex)
        dg["closed_loop_eigenvalues"] = d.closed_loop_eigenvalues
        dg["subsystem_eigenvalues"] = d.subsystem_eigenvalues.astype(complex)
    g = group.create_group("responses")
    g.attrs["order"] = _strs(analysis.responses)
    for name, r in analysis.responses.items():
        rg = g.create_group(name)
        rg["t"] = r.t
        rg["t"].attrs["units"] = "wing beats"
        _ds(rg, "x", r.x, rows=None, cols=STATES, units="u+, w+, q+, rad")
        if r.c is not None:
            _ds(rg, "c", r.c, rows=None, cols=CONTROLS, units="rad")


def read_analysis_fields(group: h5py.Group) -> dict[str, Any]:
    """The fields of the :class:`~derivs.linear.analysis.LinearAnalysis` that
    :func:`write_analysis` wrote into ``group``, by name."""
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
    return {
        "name": h5_text(group.attrs["name"]), "settings": settings, "model": model,
        "modes": modes, "modal": modal, "controllability": ctrl, "designs": designs,
        "responses": responses, "notes": tuple(h5_text(s) for s in group.attrs["notes"]),
    }


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def _none(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _strs(items) -> np.ndarray:
    """A string array for an HDF5 attribute (also when empty)."""
    return np.array(list(items), dtype=h5py.string_dtype())


def _ds(group: h5py.Group, name: str, data: np.ndarray, rows, cols, units: str) -> None:
    ds = group.create_dataset(name, data=data)
    if rows is not None:
        ds.attrs["rows"] = list(rows)
    if cols is not None:
        ds.attrs["columns"] = list(cols)
    ds.attrs["units"] = units


def write_results(path: str | Path, dset: DerivativeSet, analysis: LinearAnalysis) -> None:
    """A results HDF5 file with provenance, ``derivatives/`` and ``linear/``.

    The file is created (or replaced).  Its root attributes are those of
    :func:`flapcfd.io.provenance.stamp` with ``format = "derivs-results"``; the
    derivative set's input text (and that of a referenced case) is in
    ``/input``.
    """
    with h5py.File(path, "w") as f:
        stamp(f, "derivs-results", dset.inputs())
        f.attrs["derivs_version"] = __version__
        dset.write_h5(f.create_group("derivatives"))
        analysis.write_h5(f.create_group("linear"))


def stored_settings(path: str | Path) -> AnalysisSettings | None:
    """The settings an earlier analysis stored in a results file
    (``linear/`` attribute ``settings``), so that re-analysing the file
    repeats it; ``None`` for a file that is not HDF5 or holds none."""
    path = Path(path)
    if not (path.is_file() and h5py.is_hdf5(path)):
        return None
    with h5py.File(path, "r") as f:
        if "linear" not in f or "settings" not in f["linear"].attrs:
            return None
        return AnalysisSettings.from_dict(json.loads(h5_text(f["linear"].attrs["settings"])))
