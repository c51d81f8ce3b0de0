"""Linear longitudinal flight dynamics of a hovering insect (docs/method.md §10).

State x = [δu⁺, δw⁺, δq⁺, δθ], controls c = [ΔΦ, Δα1, Δφ̄, Δα2], time in
wing beats: ẋ = A x + B c.  From a :class:`~derivs.derivset.DerivativeSet`
this package computes

- A and B (:class:`LinearModel`);
- eigenvalues and modes (:class:`Mode`): kind, stability, period and time to
  double or half, eigenvectors relative to δθ;
- the modal decomposition x = M ξ (:class:`ModalDecomposition`) with the
  modal control matrix and which control moves which mode;
- controllability of every non-empty subset of the controls
  (:class:`Controllability`);
- the study's decoupled stabilization for four control pairs, general
  full-state pole placement and LQR (:class:`Design`), each with the
  closed-loop eigenvalues of the full coupled 4-state system;
- open- and closed-loop responses to an initial disturbance
  (:class:`Response`).

:func:`analyze` does all of it and returns a :class:`LinearAnalysis`, which
writes itself to JSON.  The functions are pure: no files are touched here;
the HDF5 form (the ``linear/`` group, ``docs/hdf5-schema.md``) is
:mod:`derivs.resultsfile`'s.

Sign convention of gains: the controls are c = K x (not −K x), as in the
paper's ΔΦ = k1 δw⁺ and Δφ̄ = k2 δu⁺ + k3 δq⁺ + k4 δθ; the closed loop is
ẋ = (A + B K) x.  K always has one row per control of :data:`derivs.problem.CONTROLS`
(rows of unused controls are zero) and one column per state.

Modules, each importing only those above it in this list:

- :mod:`~derivs.linear.model`:
  :class:`LinearModel`, :func:`system_matrices`;
- :mod:`~derivs.linear.settings`: :class:`AnalysisSettings`;
- :mod:`~derivs.linear.modes`: :class:`Mode`, :func:`eigen_modes`;
- :mod:`~derivs.linear.modal`: :class:`ModalDecomposition`,
  :func:`modal_authority`, :func:`modal_decomposition`;
- :mod:`~derivs.linear.controllability`: :class:`Controllability`,
  :func:`controllability`;
- :mod:`~derivs.linear.design`: :data:`DECOUPLED_PAIRS`, :class:`Design`,
  :class:`DesignError`, :func:`place`, :func:`decoupled_design`,
  :func:`placement_design`, :func:`lqr_design`;
- :mod:`~derivs.linear.response`: :class:`Response`, :func:`response`, and
  the control responses :func:`~derivs.linear.response.step_response`,
  :func:`~derivs.linear.response.forced_response`;
- :mod:`~derivs.linear.analysis`: :class:`LinearAnalysis`, :func:`analyze`;
- :mod:`~derivs.linear.export`: the model as a python-control ``StateSpace``
  and as a MATLAB file (imported on its own, not from this package).

The names listed are re-exported here: ``from derivs.linear import ...``
works for all of them.
"""

from __future__ import annotations

from derivs.linear.analysis import LinearAnalysis, analyze
from derivs.linear.controllability import Controllability, controllability
from derivs.linear.design import (
    DECOUPLED_PAIRS,
    Design,
    DesignError,
    decoupled_design,
    lqr_design,
    place,
    placement_design,
)
from derivs.linear.modal import ModalDecomposition, modal_authority, modal_decomposition
from derivs.linear.model import LinearModel, system_matrices
from derivs.linear.modes import Mode, eigen_modes
from derivs.linear.response import Response, response
from derivs.linear.settings import AnalysisSettings

__all__ = [
    "DECOUPLED_PAIRS",
    "AnalysisSettings",
    "LinearModel",
    "Mode",
    "ModalDecomposition",
    "Controllability",
    "Design",
    "DesignError",
    "Response",
    "LinearAnalysis",
    "system_matrices",
    "eigen_modes",
    "modal_decomposition",
    "modal_authority",
    "controllability",
    "place",
    "decoupled_design",
    "placement_design",
    "lqr_design",
    "response",
    "analyze",
]
