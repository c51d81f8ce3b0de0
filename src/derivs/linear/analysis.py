"""The whole linear analysis of one derivative set: :func:`analyze` does
everything docs/method.md §10 asks for and returns a :class:`LinearAnalysis`, which
writes itself to JSON; its HDF5 form, the ``linear/`` group of a results file,
is :mod:`derivs.resultsfile`'s (:func:`~derivs.resultsfile.write_linear`,
:func:`~derivs.resultsfile.read_linear`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from flapcfd.config import ConfigError

from derivs.derivset import DerivativeSet
from derivs.linear.controllability import Controllability, controllability
from derivs.linear.design import (
    DECOUPLED_PAIRS,
    Design,
    DesignError,
    _pairs,
    decoupled_design,
    lqr_design,
    placement_design,
)
from derivs.linear.modal import ModalDecomposition, modal_decomposition
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, STATES
from derivs.linear.modes import Mode, eigen_modes
from derivs.linear.response import Response, response
from derivs.linear.settings import AnalysisSettings

__all__ = ["LinearAnalysis", "analyze"]


def _degeneracies(dset: DerivativeSet, model: LinearModel) -> list[str]:
    """Notes on what makes the set degenerate (the steps it leaves out
    follow in the notes of :func:`analyze`)."""
    notes = []
    if not np.any(dset.stability_array()):
        notes.append("degenerate set: every stability derivative is zero (the modes are "
                     "those of gravity alone; A is defective)")
    if dset.control is not None and not np.any(dset.control_array()):
        notes.append("degenerate set: every control derivative is zero (no control moves "
                     "the insect: controllability is nil and no design can be made)")
    return notes


@dataclass(frozen=True)
class LinearAnalysis:
    """Everything docs/method.md §10 asks for, for one derivative set.

    Attributes
    ----------
    name : str
        The derivative set's name.
    settings : AnalysisSettings
    model : LinearModel
    modes : tuple of Mode
    modal : ModalDecomposition or None
        ``None`` when A is defective (see ``notes``).
    controllability : Controllability or None
        ``None`` without control derivatives.
    designs : dict of str to Design
        Decoupled designs by pair name, then ``"placement"`` and ``"lqr"``;
        empty without control derivatives.
    responses : dict of str to Response
        ``"open_loop"`` and one per design.
    notes : tuple of str
        What was left out and why (no control table, infeasible designs).
    """

    name: str
    settings: AnalysisSettings
    model: LinearModel
    modes: tuple[Mode, ...]
    modal: ModalDecomposition | None
    controllability: Controllability | None
    designs: dict[str, Design]
    responses: dict[str, Response]
    notes: tuple[str, ...] = ()

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A in mode order."""
        return np.array([m.eigenvalue for m in self.modes])

    @property
    def eigenvectors(self) -> np.ndarray:
        """Eigenvectors (columns, unit norm) in mode order."""
        return np.column_stack([m.eigenvector for m in self.modes])

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (see ``docs/hdf5-schema.md`` for the meanings)."""
        m = self.model
        out: dict[str, Any] = {
            "name": self.name,
            "states": list(STATES),
            "controls": list(CONTROLS),
            "time_unit": "wing beat",
            "wingbeat_frequency_hz": m.wingbeat_frequency_hz,
            "settings": self.settings.to_dict(),
            "A": m.A.tolist(),
            "B": None if m.B is None else m.B.tolist(),
            "eigenvalues": _pairs(self.eigenvalues),
            "stable": bool(all(mode.stable for mode in self.modes)),
            "modes": [mode.summary() for mode in self.modes],
            "modal_M": None,
            "modal_A": None,
            "modal_B": None,
            "mode_control_authority": None,
            "controllability": None,
            "controllable_subsets": None,
            "kalman_controllable_subsets": None,
            "designs": {k: d.summary() for k, d in self.designs.items()},
            "notes": list(self.notes),
        }
        if self.modal is not None:
            out["modal_M"] = self.modal.M.tolist()
            out["modal_A"] = self.modal.A_nn.tolist()
            if self.modal.B_n is not None:
                out["modal_B"] = self.modal.B_n.tolist()
                out["mode_control_authority"] = self.modal.authority.tolist()
        c = self.controllability
        if c is not None:
            out["controllability"] = [
                {
                    "controls": list(s),
                    "kalman_rank": int(c.kalman_rank[i]),
                    "kalman_sigma_ratio": float(c.kalman_sigma_ratio[i]),
                    "pbh_margin": c.pbh_margin[i].tolist(),
                    "authority": c.authority[i].tolist(),
                    "mode_controllable": c.mode_controllable[i].tolist(),
                    "controllable": bool(c.controllable[i]),
                }
                for i, s in enumerate(c.subsets)
            ]
            out["controllable_subsets"] = [list(s) for s in c.controllable_subsets]
            out["kalman_controllable_subsets"] = [list(s) for s in c.kalman_controllable_subsets]
        return out

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`summary` as JSON text (strict JSON: no NaN or infinity)."""
        return json.dumps(self.summary(), indent=indent, allow_nan=False)


def analyze(dset: DerivativeSet, settings: AnalysisSettings | None = None) -> LinearAnalysis:
    """The whole linear analysis of docs/method.md §10 for a derivative set.

    Without control derivatives it stops after the modes and the modal
    form of A.  A design that cannot be made is left out with a note.
    """
    settings = settings or AnalysisSettings()
    model = LinearModel.from_derivatives(dset)
    notes: list[str] = _degeneracies(dset, model)
    if not np.isfinite(model.A).all() or (model.B is not None and not np.isfinite(model.B).all()):
        raise ConfigError(f"{dset.source or dset.name}: the system matrices are not finite "
                          "(derivatives too large for the scaling m+, Iy+)")
    modes = eigen_modes(model.A, model.wingbeat_frequency_hz)
    try:
        modal = modal_decomposition(model, modes, settings.authority_threshold)
    except np.linalg.LinAlgError as exc:
        modal = None
        notes.append(f"no modal decomposition: {exc}")
    designs: dict[str, Design] = {}
    ctrl = None
    if model.B is None:
        notes.append("no control derivatives: controllability and designs left out")
    else:
        try:
            ctrl = controllability(model, modes, settings.rank_rtol,
                                   settings.authority_threshold)
        except (np.linalg.LinAlgError, ValueError) as exc:
            notes.append(f"controllability left out: {exc} (A is defective: its eigenvectors "
                         "do not span the state space)")
        makers = [
            (f"{v}+{lg}", lambda v=v, lg=lg: decoupled_design(model, v, lg, settings))
            for v, lg in DECOUPLED_PAIRS
        ]
        makers += [
            ("placement", lambda: placement_design(model, settings)),
            ("lqr", lambda: lqr_design(model, settings)),
        ]
        for name, make in makers:
            try:
                designs[name] = make()
            except DesignError as exc:
                notes.append(f"design {name} left out: {exc}")
            except (np.linalg.LinAlgError, ValueError) as exc:
                notes.append(f"design {name} left out: the problem is degenerate ({exc})")
    responses = {"open_loop": response(model, settings)}
    for name, d in list(designs.items()):
        try:
            responses[name] = response(model, settings, d)
        except (np.linalg.LinAlgError, ValueError) as exc:
            notes.append(f"response {name} left out: {exc}")
    return LinearAnalysis(
        name=dset.name, settings=settings, model=model, modes=modes, modal=modal,
        controllability=ctrl, designs=designs, responses=responses, notes=tuple(notes),
    )
