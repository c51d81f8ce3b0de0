"""Equilibrium (trim, docs/method.md §8): find αd, αu, φ̄ with X̄⁺ = 0, Z̄⁺ = −W⁺, M̄⁺ = 0.

The unknowns are the controls Δα1, Δα2, Δφ̄ about the current guess.  The
Jacobian of the residual (X⁺, Z⁺ + W⁺, M⁺) by them is taken once by finite
differences (its columns are the control derivatives for α1, α2, φ̄) and then
updated by Broyden's rank-one formula after every step (``method =
"broyden"``), or taken anew by finite differences at every step
(``"newton"``).  Every evaluation is kept in the history.

Given its evaluations, the trim's path depends only on the point it starts
from and the settings of :func:`trim_request`; the tolerance and the
iteration limit only decide where along that path it stops.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flapcfd.results import RunResult

from derivs.problem import EvalPoint

__all__ = ["TrimSettings", "TRIM_START_NAMES", "TrimEvaluation", "Equilibrium", "TrimError", "trim",
           "trim_request", "residual"]

#: The ``[trim] start`` rules (:func:`derivs.pipeline.requested_start`).
TRIM_START_NAMES = ("case", "quasi-steady")


@dataclass(frozen=True)
class TrimSettings:
    """The ``[trim]`` table with angles in radians.

    ``steps`` are the finite-difference steps in (Δα1, Δα2, Δφ̄); ``start``
    names the starting guess, one of :data:`TRIM_START_NAMES`
    (:func:`derivs.pipeline.requested_start` turns it into a point).
    """

    tolerance: float = 0.01
    max_iterations: int = 10
    method: str = "broyden"
    steps: tuple[float, float, float] = (math.radians(2.0),) * 3
    max_step: float = math.radians(10.0)
    start: str = "case"

    @classmethod
    def from_table(cls, t: dict[str, Any]) -> TrimSettings:
        """From a validated ``[trim]`` table."""
        return cls(
            tolerance=t["tolerance"],
            max_iterations=t["max_iterations"],
            method=t["method"],
            steps=tuple(math.radians(t[k]) for k in
                        ("step_alpha1_deg", "step_alpha2_deg", "step_phi_bar_deg")),
            max_step=math.radians(t["max_step_deg"]),
            start=t["start"],
        )


#: Names of the three trim conditions, in residual order.
CONDITIONS = ("X", "Z_plus_W", "M")
#: The trim unknowns, in Jacobian column order.
UNKNOWNS = ("alpha1", "alpha2", "phi_bar")

Evaluator = Callable[[Sequence[EvalPoint]], list[RunResult]]


class TrimError(RuntimeError):
    """The trim did not reach its tolerance; ``equilibrium`` holds the history."""

    def __init__(self, message: str, equilibrium: Equilibrium) -> None:
        super().__init__(message)
        self.equilibrium = equilibrium


def residual(result: RunResult, W_plus: float) -> np.ndarray:
    """Trim residual (X̄⁺, Z̄⁺ + W⁺, M̄⁺) of one evaluation."""
    return np.array([result.X, result.Z + W_plus, result.M])


def trim_request(start: EvalPoint, settings: TrimSettings) -> dict[str, Any]:
    """What fixes the path of a trim besides its evaluations (JSON-ready).

    Parameters
    ----------
    start
        The starting point the ``[trim]`` settings ask for.
    settings
        The trim settings.

    Returns
    -------
    dict
        ``start`` (the point's store key), ``method``, ``steps`` and
        ``max_step`` (radians).  ``tolerance`` and ``max_iterations`` are
        left out: they only decide where along the same path a trim stops.
    """
    return {"start": start.key(), "method": settings.method,
            "steps": [float(s) for s in settings.steps], "max_step": float(settings.max_step)}


def _apply(point: EvalPoint, dc: np.ndarray) -> EvalPoint:
    return point.with_controls(delta_alpha1=float(dc[0]), delta_alpha2=float(dc[1]),
                               delta_phi_bar=float(dc[2]))


@dataclass(frozen=True)
class TrimEvaluation:
    """One evaluation of the trim: ``role`` is ``"iterate"`` (a Newton/Broyden
    iterate, iteration ``iteration``) or ``"jacobian"`` (a finite-difference
    point about iterate ``iteration``)."""

    iteration: int
    role: str
    point: EvalPoint
    residual: np.ndarray


@dataclass
class Equilibrium:
    """The trimmed state and how it was found.

    Attributes
    ----------
    point : EvalPoint
        The last iterate (the equilibrium when ``converged``).
    result : RunResult
        The evaluation at ``point`` (histories for the report).
    residual : ndarray
        (X̄⁺, Z̄⁺ + W⁺, M̄⁺) at ``point``.
    converged : bool
        Whether every |residual| is below ``tolerance``.
    iterations : int
        Newton/Broyden steps taken.
    jacobian : ndarray
        The last 3×3 Jacobian of the residual by (Δα1, Δα2, Δφ̄), per radian
        (NaN when the start met the tolerance and none was needed).
    history : list of TrimEvaluation
        Every evaluation in order; the first is the start.
    start_from : str
        Where the start came from: a ``[trim] start`` rule (``"case"``,
        ``"quasi-steady"``), ``"stored"`` (the best stored run of an earlier
        trim, see :func:`derivs.pipeline.trim_start`) or ``"given"`` (a
        direct call of :func:`trim`).
    request : dict
        :func:`trim_request` of the start the settings asked for.
    """

    point: EvalPoint
    result: RunResult
    residual: np.ndarray
    converged: bool
    iterations: int
    tolerance: float
    W_plus: float
    method: str
    jacobian: np.ndarray
    history: list[TrimEvaluation] = field(default_factory=list)
    start_from: str = "given"
    request: dict[str, Any] = field(default_factory=dict)

    @property
    def start(self) -> EvalPoint:
        """The point the trim started from."""
        return self.history[0].point

    @property
    def n_evaluations(self) -> int:
        """How many evaluations the trim used."""
        return len(self.history)

    def summary(self) -> dict[str, Any]:
        """JSON-ready: angles in degrees (keys ``*_deg``), residuals, convergence."""
        p = self.point
        return {
            "alpha_d_deg": math.degrees(p.alpha_d),
            "alpha_u_deg": math.degrees(p.alpha_u),
            "phi_bar_deg": math.degrees(p.phi_bar),
            "Phi_deg": math.degrees(p.Phi),
            "residuals": {c: float(r) for c, r in zip(CONDITIONS, self.residual)},
            "tolerance": self.tolerance,
            "converged": self.converged,
            "iterations": self.iterations,
            "evaluations": self.n_evaluations,
            "start_from": self.start_from,
        }


def trim(evaluate: Evaluator, start: EvalPoint, W_plus: float, settings: TrimSettings,
         log: Callable[[str], None] = lambda _: None, *, start_from: str = "given",
         requested: EvalPoint | None = None) -> Equilibrium:
    """Newton/Broyden iteration on (Δα1, Δα2, Δφ̄) from ``start``.

    Parameters
    ----------
    evaluate
        Evaluates a batch of independent points (in parallel where it can).
    start
        First guess; its body motion must be zero (hover).
    W_plus
        Non-dimensional weight; the target is Z̄⁺ = −W⁺.
    settings
        Tolerance, iteration limit, method and finite-difference steps.
    log
        Receives one line per iterate.
    start_from
        Where ``start`` came from, recorded in :attr:`Equilibrium.start_from`.
    requested
        The start the settings asked for, when ``start`` was chosen in its
        place (default: ``start``); recorded as :attr:`Equilibrium.request`.

    Returns
    -------
    Equilibrium
        ``converged`` is False when ``settings.max_iterations`` steps did not
        reach the tolerance.
    """
    if (start.u_plus, start.w_plus, start.q_plus) != (0.0, 0.0, 0.0):
        raise ValueError("the trim starts from hover: body motion must be zero")
    steps = np.asarray(settings.steps, dtype=float)
    history: list[TrimEvaluation] = []

    def evaluate_iterate(point: EvalPoint, it: int) -> tuple[RunResult, np.ndarray]:
        (result,) = evaluate([point])
        r = residual(result, W_plus)
        history.append(TrimEvaluation(it, "iterate", point, r))
        log(f"trim iteration {it}: alpha_d {math.degrees(point.alpha_d):.4f}, alpha_u "
            f"{math.degrees(point.alpha_u):.4f}, phi_bar {math.degrees(point.phi_bar):.4f} deg; "
            f"X+ {r[0]:+.2e}, Z+ + W+ {r[1]:+.2e}, M+ {r[2]:+.2e}")
        return result, r

    def jacobian(point: EvalPoint, r: np.ndarray, it: int) -> np.ndarray:
        # only when the iterate is not converged, so no evaluation is wasted
        pts = [_apply(point, steps[i] * np.eye(3)[i]) for i in range(3)]
        rs = [residual(res, W_plus) for res in evaluate(pts)]
        history.extend(TrimEvaluation(it, "jacobian", p, ri) for p, ri in zip(pts, rs))
        return np.column_stack([(rs[i] - r) / steps[i] for i in range(3)])

    def converged(r: np.ndarray) -> bool:
        return bool(np.max(np.abs(r)) < settings.tolerance)

    point, it = start, 0
    result, r = evaluate_iterate(point, it)
    J = np.full((3, 3), np.nan) if converged(r) else jacobian(point, r, it)
    while not converged(r) and it < settings.max_iterations:
        if it > 0 and settings.method == "newton":
            J = jacobian(point, r, it)
        dc = np.linalg.solve(J, -r)
        longest = float(np.max(np.abs(dc)))
        if longest > settings.max_step:
            dc *= settings.max_step / longest
        it += 1
        new_point = _apply(point, dc)
        result, new_r = evaluate_iterate(new_point, it)
        if settings.method == "broyden":
            J = J + np.outer(new_r - r - J @ dc, dc) / float(dc @ dc)
        point, r = new_point, new_r
    return Equilibrium(
        point=point, result=result, residual=r,
        converged=converged(r), iterations=it,
        tolerance=settings.tolerance, W_plus=W_plus, method=settings.method, jacobian=J,
        history=history, start_from=start_from,
        request=trim_request(start if requested is None else requested, settings),
    )
