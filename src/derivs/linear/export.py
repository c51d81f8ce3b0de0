"""The linear model where the field's other tools take it: a python-control
``StateSpace`` (:func:`to_statespace`; python-control is an optional extra,
``pip install 'flapcfd[control]'``) and a MATLAB file
(:func:`write_mat`, by :func:`scipy.io.savemat`).

Both carry the state and input names and units.  Time is in wing beats
(t⁺ = t/t_w), as everywhere in the analysis; gains follow our sign
convention c = +K x, where python-control's ``place``/``lqr`` return K for
u = −K x (so K_ours = −K_python-control).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from derivs.linear.model import LinearModel
from derivs.problem import CONTROL_LABELS, CONTROLS, STATE_LABELS, STATES

__all__ = ["STATE_UNITS", "CONTROL_UNITS", "to_statespace", "write_mat"]

#: Units of the states (flight-dynamics units: speed U, time t_w).
STATE_UNITS = {"u": "U", "w": "U", "q": "1/t_w", "theta": "rad"}
#: Units of the controls.
CONTROL_UNITS = {c: "rad" for c in CONTROLS}


def to_statespace(model: LinearModel) -> Any:
    """``control.StateSpace(A, B, I, 0)`` with the states and inputs named
    (``u w q theta``; ``Phi alpha1 phi_bar alpha2``) and all states as
    outputs; continuous time in wing beats.

    Raises
    ------
    ImportError
        When python-control is not installed (the message says how).
    ValueError
        Without control derivatives (B).
    """
    try:
        import control
    except ImportError:
        raise ImportError("python-control is not installed: pip install control "
                          "(or the project's extra: pip install '.[control]')") from None
    if model.B is None:
        raise ValueError("a state-space model needs the control derivatives (matrix B)")
    n, m = len(STATES), len(CONTROLS)
    return control.ss(model.A, model.B, np.eye(n), np.zeros((n, m)),
                      states=list(STATES), inputs=list(CONTROLS), outputs=list(STATES),
                      name="hover longitudinal")


def write_mat(path: str | Path, model: LinearModel, *, m_plus: float, Iy_plus: float,
              g_plus: float, wingbeat_frequency_hz: float,
              gains: dict[str, np.ndarray] | None = None) -> Path:
    """A MATLAB ``.mat`` file: ``A``, ``B`` (when known), ``state_names``,
    ``state_labels``, ``state_units``, ``input_names``, ``input_labels``,
    ``input_units``, ``time_unit``, the scaling ``m_plus``, ``Iy_plus``,
    ``g_plus``, ``wingbeat_frequency_hz``, ``gain_convention`` and, given
    designs, ``K_<design>`` (4 × 4, c = +K x)."""
    import scipy.io

    path = Path(path)
    data: dict[str, Any] = {
        "A": model.A,
        "state_names": np.array(STATES, dtype=object),
        "state_labels": np.array([STATE_LABELS[s] for s in STATES], dtype=object),
        "state_units": np.array([STATE_UNITS[s] for s in STATES], dtype=object),
        "input_names": np.array(CONTROLS, dtype=object),
        "input_labels": np.array([CONTROL_LABELS[c] for c in CONTROLS], dtype=object),
        "input_units": np.array([CONTROL_UNITS[c] for c in CONTROLS], dtype=object),
        "time_unit": "wing beat (t_w = 1/n)",
        "gain_convention": "c = +K x (python-control and MATLAB place/lqr: u = -K x)",
        "m_plus": m_plus, "Iy_plus": Iy_plus, "g_plus": g_plus,
        "wingbeat_frequency_hz": wingbeat_frequency_hz,
    }
    if model.B is not None:
        data["B"] = model.B
    for name, K in (gains or {}).items():
        data["K_" + name.replace("+", "_").replace("-", "_")] = np.asarray(K)
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, data, oned_as="row")
    return path
