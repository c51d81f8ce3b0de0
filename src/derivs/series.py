"""Series about equilibrium and the derivatives they give (docs/method.md §9).

One quantity of :data:`derivs.problem.VARIABLES` is varied at a time; each
series gives X⁺, Z⁺, M⁺ against the offset, a least-squares polynomial
through the points (equilibrium included) is differentiated at equilibrium,
and the 21 slopes fill a :class:`~derivs.derivset.DerivativeSet`.

The value of each point is the limit of its run's per-beat means
(:func:`run_limits`, :func:`flapcfd.settling.estimate_limit`: extrapolated
where the approach is geometric, else the last beat's), with an error
bound; the slope's beat-convergence error is Σ |w_i| e_i over the points
(w the fit's slope weights, e their errors: a bound, since the runs of a
series drift together).  Every series also keeps its runs' per-beat means,
so that each derivative can be recomputed from each beat's means
(:meth:`Series.by_beat`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flapcfd.case import Reference
from flapcfd.results import RunResult
from flapcfd.settling import LimitEstimate, estimate_limit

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

__all__ = ["Series", "series_points", "build_series", "derivative_set", "beat_means",
           "run_limits"]


def beat_means(result: RunResult) -> dict[str, np.ndarray]:
    """The per-beat means of X⁺ = C_H, Z⁺ = −C_V, M⁺ = C_M of one evaluation."""
    return {"X": np.asarray(result.cycle_CH, dtype=float),
            "Z": -np.asarray(result.cycle_CV, dtype=float),
            "M": np.asarray(result.cycle_CM, dtype=float)}


def run_limits(result: RunResult) -> dict[str, LimitEstimate]:
    """The limit estimate of each force of one evaluation
    (:func:`flapcfd.settling.estimate_limit`).  A result of a single cycle
    that says it is periodic (the quasi-steady model: periodic by
    construction) is its own limit, error 0."""
    out = {}
    for f, v in beat_means(result).items():
        if v.size == 1 and result.periodic:
            out[f] = LimitEstimate(float(v[0]), 0.0, "constant", math.nan, float(v[0]), 1)
        else:
            out[f] = estimate_limit(v)
    return out


def series_points(equilibrium: EvalPoint, settings: SeriesSettings) -> dict[str, list[EvalPoint]]:
    """The points of every series (equilibrium excluded), by variable."""
    return {var: [equilibrium.perturbed(var, v) for v in settings.offsets[var]]
            for var in VARIABLES}


@dataclass(frozen=True)
class Series:
    """One series: offsets (equilibrium included, ascending), the forces
    there (each run's limit estimate) with their error bounds, the runs'
    per-beat means, the run keys and one fit per force.

    ``beats[f]`` has one row per offset and one column per beat up to the
    longest run of the series; a run that ended earlier keeps its last
    beat's mean in the columns after it, and the equilibrium's row holds its
    limit throughout (it is the periodic state the series runs start from,
    not a run that starts with them).  ``n_beats`` says how many beats each
    run had.
    """

    variable: str
    offsets: np.ndarray
    forces: dict[str, np.ndarray]  # "X", "Z", "M" -> values at the offsets
    keys: tuple[str, ...]
    fits: dict[str, PolyFit]
    errors: dict[str, np.ndarray]
    beats: dict[str, np.ndarray]
    n_beats: np.ndarray

    def derivatives(self) -> dict[str, float]:
        """The slopes at equilibrium by derivative name (``Xu``, ``Ma1`` ...)."""
        return {derivative_name(f, self.variable): self.fits[f].derivative for f in FORCES}

    def beat_errors(self) -> dict[str, float]:
        """Each slope's beat-convergence error Σ |w_i| e_i, by derivative name."""
        return {derivative_name(f, self.variable):
                float(np.abs(self.fits[f].weights) @ self.errors[f]) for f in FORCES}

    def fit_errors(self) -> dict[str, float]:
        """Each slope's fit error (:attr:`derivs.fit.PolyFit.slope_error`), by name."""
        return {derivative_name(f, self.variable): self.fits[f].slope_error for f in FORCES}

    def by_beat(self) -> dict[str, np.ndarray]:
        """Each derivative recomputed from each beat's means (the same fit
        through the columns of :attr:`beats`), by name."""
        return {derivative_name(f, self.variable): self.fits[f].weights @ self.beats[f]
                for f in FORCES}

    def summary(self) -> dict[str, Any]:
        """JSON-ready: offsets, forces and each fit's derivative, residual,
        stderr and the slope's beat-convergence error."""
        beat = self.beat_errors()
        return {
            "offsets": self.offsets.tolist(),
            **{f: self.forces[f].tolist() for f in FORCES},
            "fits": {derivative_name(f, self.variable): {
                "derivative": self.fits[f].derivative,
                "residual_rms": self.fits[f].residual_rms,
                "stderr": _finite(self.fits[f].stderr),
                "beat_error": _finite(beat[derivative_name(f, self.variable)]),
            } for f in FORCES},
        }


def _finite(v: float) -> float | None:
    """``v``, or ``None`` (JSON null) when it is not finite."""
    return float(v) if math.isfinite(v) else None


def build_series(variable: str, equilibrium: EvalPoint, eq_result: RunResult,
                 points: list[EvalPoint], results: list[RunResult], order: int) -> Series:
    """Assemble a series from its evaluations and fit every force."""
    index = VARIABLES.index(variable)
    offs = [0.0] + [float(p.variable_offsets(equilibrium)[index]) for p in points]
    allres = [eq_result] + list(results)
    keys = [equilibrium.key()] + [p.key() for p in points]
    order_idx = np.argsort(offs)
    x = np.asarray(offs)[order_idx]
    limits = [run_limits(r) for r in allres]
    forces = {f: np.array([limits[i][f].value for i in order_idx]) for f in FORCES}
    errors = {f: np.array([limits[i][f].error for i in order_idx]) for f in FORCES}
    means = [beat_means(r) for r in allres]
    n_beats = np.array([means[i]["X"].size for i in order_idx])
    width = max([means[i]["X"].size for i in range(1, len(allres))] or [1])
    beats = {}
    for f in FORCES:
        rows = []
        for i in order_idx:
            if i == 0:  # the equilibrium: its periodic state throughout
                rows.append(np.full(width, limits[0][f].value))
            else:
                v = means[i][f]
                rows.append(np.concatenate([v, np.full(width - v.size, v[-1])]))
        beats[f] = np.array(rows)
    fits = {f: fit_polynomial(x, forces[f], order) for f in FORCES}
    return Series(variable=variable, offsets=x, forces=forces,
                  keys=tuple(keys[i] for i in order_idx), fits=fits, errors=errors,
                  beats=beats, n_beats=n_beats)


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
