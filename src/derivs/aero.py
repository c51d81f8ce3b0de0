"""The aerodynamic-model interface: the only way ``derivs`` reaches ``flapcfd``.

Every evaluation of the pipeline (a trim step, a point of a series) is an
:class:`EvalPoint` (wing kinematics and steady body motion) handed to an
:class:`AeroModel`, which returns a :class:`flapcfd.results.RunResult`
(cycle-mean X+, Z+, M+ and the C_V, C_H, C_M time histories).

Implementations, chosen by name through :data:`AERO_MODELS`:

- ``cfd``: the flow solver (:class:`CFDAero`, calls ``flapcfd.solver.run.run_case``);
- ``quasi-steady``: the blade-element model (``derivs.aero_qs``, imported
  only when chosen: it builds on this module);
- ``analytic``: a smooth nonlinear stand-in with known derivatives at a known
  equilibrium (:class:`AnalyticAero`), for the pipeline's own tests and
  demonstrations.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flapcfd.case import Case, physics_signature
from flapcfd.config import ConfigError
from flapcfd.io.h5 import DamagedError
from flapcfd.results import RunResult, cycle_means
from flapcfd.settling import ResponseTarget

from derivs.problem import FORCES, VARIABLES, EvalPoint, derivative_name, kinematics_for

__all__ = [
    "AeroModel",
    "AnalyticAero",
    "CFDAero",
    "AERO_MODELS",
    "make_model",
]


ProgressFn = Callable[[str], None]


class EvaluationFailed(RuntimeError):
    """An evaluation that cannot give a result (the flow diverged); the
    message names the evaluation, where it failed and what the user can do."""


class AeroModel(Protocol):
    """What the pipeline needs of an aerodynamic model.

    ``name`` is its registry name, ``description`` one sentence for
    reports.  :meth:`evaluate` runs one point to a periodic state;
    ``restart`` is the checkpoint of the nearest earlier finished periodic
    run, whose flow it may start from (models without checkpoints ignore
    it); a model that writes one puts its path in
    ``RunResult.meta["checkpoint"]``.  ``progress`` receives one line of text
    at a time; ``threads`` is the evaluation's share of numba's threads
    (models that run no kernels ignore it).  ``target``, when given, is what
    the point is used for: the response (cycle means minus
    ``target.reference``) a series needs settled to ``target.rtol`` with the
    floor ``target.atol``; a model whose runs approach their periodic state
    beat by beat (the CFD) runs until then
    (:class:`flapcfd.solver.run.SettledResponse`), others ignore it.
    :meth:`settings` returns what fixes the model's answers
    besides the point (level, solver settings, parameters),
    JSON-serialisable: runs stored under other settings are never reused.
    Optionally, ``can_continue(result) -> bool`` says whether a stored
    result can be run for more beats (the CFD's below the case's
    ``[cfd] max_cycles``): the pipeline then continues a series run whose
    response has not settled instead of reusing it
    (:class:`derivs.pipeline.Evaluator`).  Without it, stored results are
    final.
    """

    name: str
    description: str

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None,
        threads: int = 0, target: ResponseTarget | None = None,
    ) -> RunResult:
        """Cycle-mean forces and histories at ``point``, run until periodic,
        on ``threads`` numba threads (0: all; :mod:`flapcfd.threads`)."""
        ...

    def settings(self) -> dict[str, Any]:
        """What fixes the answers besides the point (JSON-serialisable)."""
        ...


#: What each evaluation point sets itself, and so never identifies a model's
#: runs: the angles of attack and mean stroke angle, the controls and the
#: body motion (:meth:`CFDAero.case_for`).
_POINT_KEYS = {"kinematics": ("alpha_d_deg", "alpha_u_deg", "phi_bar_deg"),
               "controls": None, "body_motion": None}


def _without_point(signature: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {}
    for table, vals in signature.items():
        keys = _POINT_KEYS.get(table, ())
        if keys is not None:
            out[table] = {k: v for k, v in vals.items() if k not in keys}
    return out


# ---------------------------------------------------------------------------
# analytic stand-in

#: Linear part of the stand-in at its equilibrium: the published hoverfly
#: derivatives (docs/method.md §9), so that its linear analysis looks like the study's.
#: Rows X+, Z+, M+; columns :data:`VARIABLES` (controls per radian).
_STANDIN_DERIVATIVES = np.array([
    # u      w      q      Phi    a1     phibar a2
    [-1.28, 0.01, -0.28, 0.00, 0.04, -0.19, -3.08],  # X
    [-0.04, -1.26, 0.00, -2.06, -2.91, 0.00, 0.01],  # Z
    [2.32, 0.05, -0.03, 0.03, 0.03, -3.58, 0.53],  # M
])


class AnalyticAero:
    """A smooth analytic stand-in for the CFD with known derivatives.

    With v the offsets of a point from the model's equilibrium in
    :data:`VARIABLES` order (u+, w+, q+, ΔΦ, Δα1, Δφ̄, Δα2),

        F_k(v) = F_k,e + D_k·v + ½ vᵀ H_k v + Σ_i C_ki v_i³,   k = X, Z, M,

    with F_e = (0, −W⁺, 0): the equilibrium is exact, D holds the
    derivatives there (by default the published hoverfly values), and the
    quadratic and cubic terms (fixed pseudo-random coefficients of size
    ``nonlinearity`` at one typical excursion :attr:`scales` of each
    variable) make trim and fits non-trivial.  Along a series (one
    variable varied) F is a cubic polynomial, so a cubic fit recovers the
    derivative exactly and a quadratic fit with a known bias.

    Parameters
    ----------
    case
        The case; its kinematics and W⁺ place the equilibrium.
    equilibrium_offset_deg
        (Δα1, Δα2, Δφ̄) of the model's equilibrium from the case's
        kinematics, so that the trim has work to do.
    derivatives
        3×7 linear part D at the equilibrium (rows X, Z, M).
    nonlinearity
        Size of each quadratic and cubic term (times a standard normal
        number) when its variables are at their typical excursion; 0 makes
        the model linear.
    seed
        Seed of the pseudo-random nonlinear coefficients.
    cost_s
        Seconds each evaluation sleeps, standing in for the cost of a CFD
        run (to watch progress, estimates and resume at work).
    """

    name = "analytic"
    description = ("analytic stand-in for the CFD (a test model whose derivatives are set to "
                   "the published ones: agreement checks the pipeline, not the aerodynamics)")
    steps_per_cycle = 48
    n_cycles = 3
    #: Typical excursion of each variable (the default series' largest offsets).
    scales = np.array([0.1, 0.1, 0.4] + [math.radians(4.0)] * 4)

    def __init__(
        self,
        case: Case,
        equilibrium_offset_deg: tuple[float, float, float] = (1.0, -0.5, 1.5),
        derivatives: np.ndarray = _STANDIN_DERIVATIVES,
        nonlinearity: float = 0.003,
        seed: int = 5,
        cost_s: float = 0.0,
    ) -> None:
        self.W_plus = case.ref.W_plus
        d1, d2, dphi = (math.radians(x) for x in equilibrium_offset_deg)
        ref = EvalPoint.from_case(case)
        self.equilibrium = replace(ref, u_plus=0.0, w_plus=0.0, q_plus=0.0).with_controls(
            delta_alpha1=d1, delta_alpha2=d2, delta_phi_bar=dphi)
        self.D = np.array(derivatives, dtype=float)
        if self.D.shape != (3, len(VARIABLES)):
            raise ValueError(f"derivatives must be 3 x {len(VARIABLES)}, not {self.D.shape}")
        rng = np.random.default_rng(seed)
        n = len(VARIABLES)
        h = rng.normal(size=(3, n, n))
        s = self.scales
        self.H = nonlinearity * 0.5 * (h + h.transpose(0, 2, 1)) / np.outer(s, s)
        self.C = nonlinearity * rng.normal(size=(3, n)) / self.scales**3
        self.F_e = np.array([0.0, -self.W_plus, 0.0])
        self.cost_s = cost_s
        self._params = dict(equilibrium_offset_deg=list(equilibrium_offset_deg),
                            equilibrium=self.equilibrium.as_dict(), derivatives=self.D.tolist(),
                            nonlinearity=nonlinearity, seed=seed, W_plus=self.W_plus)

    @property
    def derivatives(self) -> dict[str, float]:
        """The model's derivatives at its equilibrium, by name (``Xu`` ... ``Ma2``)."""
        return self._named(self.D)

    def _named(self, J: np.ndarray) -> dict[str, float]:
        return {derivative_name(f, v): float(J[k, i]) for k, f in enumerate(FORCES)
                for i, v in enumerate(VARIABLES)}

    def forces(self, point: EvalPoint) -> np.ndarray:
        """Cycle-mean (X+, Z+, M+) at ``point``."""
        v = point.variable_offsets(self.equilibrium)
        return self.F_e + self.D @ v + 0.5 * np.einsum("kij,i,j->k", self.H, v, v) + self.C @ v**3

    def jacobian(self, point: EvalPoint) -> dict[str, float]:
        """Exact derivatives of the model at any point, by name."""
        v = point.variable_offsets(self.equilibrium)
        return self._named(self.D + np.einsum("kij,j->ki", self.H, v) + 3.0 * self.C * v**2)

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None,
        threads: int = 0, target: ResponseTarget | None = None,
    ) -> RunResult:
        """Synthetic periodic histories whose cycle means are :meth:`forces`
        (``restart``, ``threads`` and ``target`` are ignored: periodic at once).

        The shapes (two lift peaks per beat, a horizontal force and moment
        reversing with the half-strokes) only look like flapping-wing
        histories; over each whole cycle of samples their oscillating parts
        average to zero exactly.
        """
        if self.cost_s > 0.0:
            time.sleep(self.cost_s)
        X, Z, M = self.forces(point)
        n = self.steps_per_cycle
        t = np.arange(1, self.n_cycles * n + 1) / n
        w = 2.0 * np.pi * t
        CV = -Z + self.W_plus * (-0.8 * np.cos(2 * w) + 0.2 * np.sin(w))
        CH = X + self.W_plus * (0.9 * np.sin(w) + 0.1 * np.sin(2 * w))
        CM = M + self.W_plus * (0.3 * np.cos(w) - 0.15 * np.sin(2 * w))
        result = RunResult(
            t=t, CV=CV, CH=CH, CM=CM,
            cycle_CV=cycle_means(CV, n), cycle_CH=cycle_means(CH, n), cycle_CM=cycle_means(CM, n),
            periodic=True, meta={"model": self.name, "steps_per_cycle": n},
        )
        if progress is not None:
            progress(f"analytic: X+ {X:+.5f}, Z+ {Z:+.5f}, M+ {M:+.5f}")
        return result

    def settings(self) -> dict[str, Any]:
        """The model's parameters (equal settings give equal answers)."""
        return {"model": self.name, **self._params}


# ---------------------------------------------------------------------------
# the CFD solver


class CFDAero:
    """The flow solver behind the interface: one CFD run per point.

    The run flies the point's kinematics (:func:`derivs.problem.kinematics_for`,
    the same motion the quasi-steady model flies) and records the point as a
    case (:meth:`case_for`: the angles of attack and mean stroke angle in
    ``[kinematics]``, ΔΦ in ``[controls]`` so that the reference speed U, and
    with it the time step, stays the case's, the motion in ``[body_motion]``)
    for provenance and the restart check.  Its run file,
    ``workdir/<hash of the key>.h5``, holds the checkpoints: a run cut short
    by a kill continues from its last one, and a new point starts from the
    flow of the nearest finished periodic run (``restart``).
    """

    name = "cfd"
    description = "CFD: the flapcfd Navier-Stokes solver, one periodic run per point"

    def __init__(self, case: Case, level: str | None, workdir: Path,
                 setup_factory: Any = None) -> None:
        self.level = level or case["cfd"]["level"]
        #: ``flapcfd.solver.run.SetupFactory`` of the runs (``None``: the
        #: real grid and solver; tests pass a stand-in solver).
        self.setup_factory = setup_factory
        self.case = case.with_values(cfd={"level": self.level})
        self.workdir = Path(workdir)
        self._ref_Phi = math.radians(case["kinematics"]["stroke_amplitude_deg"])

    def case_for(self, point: EvalPoint) -> Case:
        """The case that records ``point`` (its run file's ``/input/case``)."""
        return self.case.with_values(
            kinematics={
                "alpha_d_deg": math.degrees(point.alpha_d),
                "alpha_u_deg": math.degrees(point.alpha_u),
                "phi_bar_deg": math.degrees(point.phi_bar),
            },
            controls={
                "delta_Phi_deg": math.degrees(point.Phi - self._ref_Phi),
                "delta_alpha1_deg": 0.0,
                "delta_phi_bar_deg": 0.0,
                "delta_alpha2_deg": 0.0,
            },
            body_motion={"u_plus": point.u_plus, "w_plus": point.w_plus, "q_plus": point.q_plus},
        )

    def run_file(self, point: EvalPoint) -> Path:
        """The run file of ``point``."""
        return self.workdir / (hashlib.sha1(point.key().encode()).hexdigest()[:16] + ".h5")

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None,
        threads: int = 0, target: ResponseTarget | None = None,
    ) -> RunResult:
        """Run the CFD at ``point`` until periodic, or with a ``target`` until
        its response has settled (:class:`flapcfd.solver.run.SettledResponse`),
        from the flow in ``restart`` (or from rest), or on from this point's
        own checkpoint if an earlier attempt was cut short; on ``threads``
        numba threads (0: all)."""
        from flapcfd.solver import run  # the solver (numba) only when a CFD run is asked for

        self.workdir.mkdir(parents=True, exist_ok=True)
        out = self.run_file(point)
        case = self.case_for(point)
        common = dict(level=self.level, out=out, progress=progress,
                      motion=kinematics_for(self.case, point), threads=threads)
        if target is not None:
            common["stop"] = run.SettledResponse.from_target(target)
        if self.setup_factory is not None:
            common["setup_factory"] = self.setup_factory
        if out.exists():
            try:
                return self._run(run, point, out, case, dict(restart=out, **common))
            except (run.RestartMismatch, DamagedError, OSError) as exc:
                if progress is not None:
                    progress(f"cannot continue the earlier attempt ({exc}); starting again")
                out.unlink()
        return self._run(run, point, out, case, dict(initial_flow=restart, **common))

    def _run(self, run: Any, point: EvalPoint, out: Path, case: Case,
             kw: dict[str, Any]) -> RunResult:
        try:
            return run.run_case(case, **kw)
        except run.RunDiverged as exc:
            cell = f", cell (i, j, k) = {exc.cell}" if exc.cell is not None else ""
            raise EvaluationFailed(
                f"the CFD run at {point.describe()} diverged at step {exc.step}{cell} "
                f"({exc}); its run file {out} keeps its last good checkpoint. The runs "
                "finished so far stay in the results file. What can help: a smaller time "
                "step ([cfd] steps_per_cycle) or a finer grid level (both need another "
                "--out), or a smaller [series] step if this is a series point") from None

    def can_continue(self, result: RunResult) -> bool:
        """Whether a stored run of this model may run more beats: it has
        fewer cycles than the case's ``[cfd] max_cycles`` (the pipeline
        continues it from its run file's checkpoint)."""
        return len(result.cycle_CV) < int(self.case["cfd"]["max_cycles"])

    def settings(self) -> dict[str, Any]:
        """What identifies every run besides its point: the case's
        :func:`flapcfd.case.physics_signature` (level included) without the
        keys each point sets."""
        return {"model": self.name, "level": self.level,
                "flow": _without_point(physics_signature(self.case))}


ModelFactory = Callable[[Case, "str | None", Path], AeroModel]

#: Registry: ``--aero`` name -> factory(case, level, workdir).
AERO_MODELS: dict[str, ModelFactory] = {
    "cfd": CFDAero,
    "analytic": lambda case, level, workdir: AnalyticAero(case),
    "quasi-steady": lambda *a: importlib.import_module("derivs.aero_qs").QuasiSteadyAero(*a),
}


def make_model(name: str, case: Case, level: str | None, workdir: Path) -> AeroModel:
    """Build the model registered as ``name``.

    Raises
    ------
    ConfigError
        For an unknown name, listing the known ones.
    """
    try:
        factory = AERO_MODELS[name]
    except KeyError:
        raise ConfigError(
            f"unknown aerodynamic model {name!r}; known: {', '.join(AERO_MODELS)}") from None
    return factory(case, level, workdir)
