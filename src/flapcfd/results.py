"""The result of one aerodynamic evaluation (a CFD run or a quasi-steady
evaluation): coefficient time histories and their cycle means.

C_V = -Z+, C_H = X+, C_M = M+: both wings, about the centre of mass, body
axes, on 1/2 rho U^2 St (and c for the moment), docs/method.md §4 and §7.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RunResult", "cycle_means", "periodic_change"]


def cycle_means(values: np.ndarray, steps_per_cycle: int) -> np.ndarray:
    """Mean of each completed cycle of a history sampled at the end of every
    time step, t_n = n dt (n = 1, 2, ...).

    For a periodic integrand the average of the N samples t_1..t_N of one
    cycle is the trapezoidal rule over exactly one period (its end points
    coincide), spectrally accurate and consistent with the time steps.
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[0] // steps_per_cycle
    return values[: n * steps_per_cycle].reshape(n, steps_per_cycle, *values.shape[1:]).mean(axis=1)


@dataclass
class RunResult:
    """Histories and cycle means of one evaluation.

    ``t`` is in wing-beat cycles from the start of the run (restarts
    included); ``cycle_*`` hold one mean per completed cycle; ``periodic`` says
    whether the last two cycle means agree within the run's tolerance.
    ``meta`` carries what produced it (model, level, settings, convergence).
    """

    t: np.ndarray
    CV: np.ndarray
    CH: np.ndarray
    CM: np.ndarray
    cycle_CV: np.ndarray
    cycle_CH: np.ndarray
    cycle_CM: np.ndarray
    periodic: bool
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def X(self) -> float:
        """Cycle-mean X+ of the last completed cycle."""
        return float(self.cycle_CH[-1])

    @property
    def Z(self) -> float:
        """Cycle-mean Z+ of the last completed cycle (Z = -C_V)."""
        return float(-self.cycle_CV[-1])

    @property
    def M(self) -> float:
        """Cycle-mean M+ of the last completed cycle."""
        return float(self.cycle_CM[-1])


def periodic_change(cycle_CV: np.ndarray, cycle_CH: np.ndarray, cycle_CM: np.ndarray) -> float:
    """Largest change of the cycle means of X⁺ = C_H, Z⁺ = −C_V and
    M⁺ = C_M between the last two cycles (``inf`` before two cycles)."""
    if len(cycle_CV) < 2:
        return float("inf")
    return float(max(abs(c[-1] - c[-2]) for c in (cycle_CV, cycle_CH, cycle_CM)))
