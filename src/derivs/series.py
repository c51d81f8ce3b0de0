"""Series about equilibrium and the derivatives they give (docs/method.md §9).

One quantity of :data:`derivs.problem.VARIABLES` is varied at a time; each
series gives X⁺, Z⁺, M⁺ against the offset, a least-squares polynomial
through the points (equilibrium included) is differentiated at equilibrium,
and the 21 slopes fill a :class:`~derivs.derivset.DerivativeSet`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flapcfd.case import Reference
from flapcfd.results import RunResult

from derivs.problem import (
    CONTROL_NAMES,
    FORCES,
    STABILITY_NAMES,
    VARIABLES,
    EvalPoint,
    derivative_name,
)
from derivs.case import SeriesSettings
from derivs.derivset import DerivativeSet
from derivs.fit import PolyFit, fit_polynomial

__all__ = ["Series", "series_points", "build_series", "derivative_set"]


def series_points(equilibrium: EvalPoint, settings: SeriesSettings) -> dict[str, list[EvalPoint]]:
    """The points of every series (equilibrium excluded), by variable."""
    return {var: [equilibrium.perturbed(var, v) for v in settings.offsets[var]]
            for var in VARIABLES}


@dataclass(frozen=True)
class Series:
    """One series: offsets (equilibrium included, ascending), the cycle-mean
    forces there, the run keys and one fit per force."""

    variable: str
    offsets: np.ndarray
    forces: dict[str, np.ndarray]  # "X", "Z", "M" -> values at the offsets
    keys: tuple[str, ...]
    fits: dict[str, PolyFit]

    def derivatives(self) -> dict[str, float]:
        """The slopes at equilibrium by derivative name (``Xu``, ``Ma1`` ...)."""
        return {derivative_name(f, self.variable): self.fits[f].derivative for f in FORCES}

    def summary(self) -> dict[str, Any]:
        """JSON-ready: offsets, forces and each fit's derivative, residual, stderr."""
        return {
            "offsets": self.offsets.tolist(),
            **{f: self.forces[f].tolist() for f in FORCES},
            "fits": {derivative_name(f, self.variable): {
                "derivative": self.fits[f].derivative,
                "residual_rms": self.fits[f].residual_rms,
                "stderr": None if math.isnan(self.fits[f].stderr) else self.fits[f].stderr,
            } for f in FORCES},
        }


def build_series(variable: str, equilibrium: EvalPoint, eq_result: RunResult,
                 points: list[EvalPoint], results: list[RunResult], order: int) -> Series:
    """Assemble a series from its evaluations and fit every force."""
    index = VARIABLES.index(variable)
    offs = [0.0] + [float(p.variable_offsets(equilibrium)[index]) for p in points]
    allres = [eq_result] + list(results)
    keys = [equilibrium.key()] + [p.key() for p in points]
    order_idx = np.argsort(offs)
    x = np.asarray(offs)[order_idx]
    forces = {f: np.array([getattr(allres[i], f) for i in order_idx]) for f in FORCES}
    fits = {f: fit_polynomial(x, forces[f], order) for f in FORCES}
    return Series(variable=variable, offsets=x, forces=forces,
                  keys=tuple(keys[i] for i in order_idx), fits=fits)


def derivative_set(series: dict[str, Series], ref: Reference, name: str,
                   description: str, source: str) -> DerivativeSet:
    """The stability and control derivatives of the series, with the case's scaling."""
    values: dict[str, float] = {}
    for s in series.values():
        values.update(s.derivatives())
    return DerivativeSet(
        stability={n: values[n] for n in STABILITY_NAMES},
        control={n: values[n] for n in CONTROL_NAMES},
        m_plus=ref.m_plus, Iy_plus=ref.Iy_plus, g_plus=ref.g_plus,
        wingbeat_frequency_hz=ref.n, name=name, description=description, source=source,
    )
