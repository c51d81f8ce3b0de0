"""The blade-element quasi-steady model behind the aerodynamic-model
interface (``--aero quasi-steady``), and the quasi-steady equilibrium as a
first guess for the CFD trim.

The model is :class:`flapcfd.wing.quasisteady.QuasiSteadyModel`; each
:class:`~derivs.problem.EvalPoint` becomes its wing motion through
:func:`derivs.problem.kinematics_for`, the function the CFD's runs use too,
so the two backends see identical wing motions.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from flapcfd.case import Case
from flapcfd.wing.quasisteady import QuasiSteadyModel
from flapcfd.results import RunResult
from flapcfd.settling import ResponseTarget

from derivs.aero import ProgressFn

from derivs.problem import EvalPoint, kinematics_for
from derivs.case import derivs_case
from derivs.trim import TrimError, trim

__all__ = ["QuasiSteadyAero", "quasi_steady_initial_guess"]


class QuasiSteadyAero:
    """:class:`derivs.aero.AeroModel` of the quasi-steady model.

    Parameters
    ----------
    case : Case
        The case (planform, kinematics, ``[quasi_steady]``).
    level, workdir
        Unused (the registry's factory signature): the model has no grid and
        writes no files.
    """

    name = "quasi-steady"
    description = ("quasi-steady blade-element model (translational C_L, C_D fit, rotational "
                   "circulation, added mass), one wing-beat cycle per point")

    def __init__(self, case: Case, level: str | None = None, workdir: Path | None = None) -> None:
        self.case = case
        self.model = QuasiSteadyModel.from_case(case)

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None,
        threads: int = 0, target: ResponseTarget | None = None,
    ) -> RunResult:
        """One periodic cycle at ``point`` flying :func:`derivs.problem.kinematics_for`
        (``restart``, ``threads`` and ``target`` are ignored: no memory, no
        kernels, periodic at once)."""
        result = self.model.evaluate(kinematics_for(self.case, point))
        if progress is not None:
            progress(f"quasi-steady: X+ {result.X:+.5f}, Z+ {result.Z:+.5f}, M+ {result.M:+.5f}")
        return result

    def settings(self) -> dict[str, Any]:
        """What fixes the answers besides the point: the model's parameters and
        the case tables of the insect, wing, fluid and fixed kinematics."""
        kin = {k: v for k, v in self.case["kinematics"].items()
               if k not in ("alpha_d_deg", "alpha_u_deg", "phi_bar_deg")}
        return {"model": self.name, "quasi_steady": self.model.settings(),
                "case": {"insect": dict(self.case["insect"]), "wing": dict(self.case["wing"]),
                         "fluid": dict(self.case["fluid"]), "kinematics": kin}}


def quasi_steady_initial_guess(case: Case) -> tuple[float, float, float]:
    """The quasi-steady equilibrium (αd, αu, φ̄) in radians, for a CFD trim
    that has no better starting point.

    The trim of :func:`derivs.trim.trim` with the case's ``[trim]`` settings,
    started from the case's kinematics in hover, on the quasi-steady model
    (a few milliseconds per evaluation).

    Raises
    ------
    derivs.trim.TrimError
        When the quasi-steady trim does not converge.
    """
    model = QuasiSteadyAero(case)
    start = replace(EvalPoint.from_case(case), u_plus=0.0, w_plus=0.0, q_plus=0.0)
    eq = trim(lambda points: [model.evaluate(p) for p in points], start, case.ref.W_plus,
              derivs_case(case).trim)
    if not eq.converged:
        r = eq.residual
        raise TrimError(
            f"{case.source}: the quasi-steady trim did not converge in {eq.iterations} "
            f"iterations (X+ {r[0]:+.3g}, Z+ + W+ {r[1]:+.3g}, M+ {r[2]:+.3g}); last iterate "
            f"alpha_d {math.degrees(eq.point.alpha_d):.2f}, alpha_u "
            f"{math.degrees(eq.point.alpha_u):.2f}, phi_bar {math.degrees(eq.point.phi_bar):.2f} "
            "deg", eq)
    return eq.point.alpha_d, eq.point.alpha_u, eq.point.phi_bar
