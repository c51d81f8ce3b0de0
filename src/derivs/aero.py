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
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flapcfd.case import Case
from flapcfd.results import RunResult, cycle_means

from derivs.derivset import CONTROL_SUFFIX

__all__ = [
    "EvalPoint",
    "AeroModel",
    "AeroUnavailableError",
    "AnalyticAero",
    "CFDAero",
    "AERO_MODELS",
    "make_model",
    "VARIABLES",
    "FORCES",
    "derivative_name",
]

#: The seven quantities one series varies, in the order of the derivative
#: tables: body motion (u+, w+, q+) then controls (Delta Phi, Delta alpha1,
#: Delta phi_bar, Delta alpha2, radians).
VARIABLES = ("u", "w", "q", "Phi", "alpha1", "phi_bar", "alpha2")

#: Suffix of each variable in the derivative names (``Xu``, ``Ma1``, ...).
_SUFFIX = {"u": "u", "w": "w", "q": "q", **CONTROL_SUFFIX}
#: The cycle-mean force and moment components of every evaluation.
FORCES = ("X", "Z", "M")

ProgressFn = Callable[[str], None]

# Absolute resolution of the store key: inputs are radians, U and q t_w, all
# of order one, so 12 decimals keep distinct runs apart while absorbing the
# last-bit differences of recomputed floats.
_KEY_DECIMALS = 12


def derivative_name(force: str, variable: str) -> str:
    """Name of a derivative in the tables, e.g. ``("M", "alpha1") -> "Ma1"``."""
    return force + _SUFFIX[variable]


@dataclass(frozen=True)
class EvalPoint:
    """Inputs of one aerodynamic evaluation (radians, U and q t_w units).

    ``alpha_d``, ``alpha_u`` are the downstroke and upstroke angles of attack,
    ``phi_bar`` the mean stroke angle (positive towards the tail), ``Phi`` the
    stroke amplitude; ``u_plus``, ``w_plus`` the steady body velocity
    perturbations over U and ``q_plus`` the steady pitch rate times t_w.
    """

    alpha_d: float
    alpha_u: float
    phi_bar: float
    Phi: float
    u_plus: float = 0.0
    w_plus: float = 0.0
    q_plus: float = 0.0

    @classmethod
    def from_case(cls, case: Case) -> EvalPoint:
        """The point a case file describes: kinematics plus its controls and body motion."""
        kin, ctl, body = case["kinematics"], case["controls"], case["body_motion"]
        base = cls(
            alpha_d=math.radians(kin["alpha_d_deg"]),
            alpha_u=math.radians(kin["alpha_u_deg"]),
            phi_bar=math.radians(kin["phi_bar_deg"]),
            Phi=math.radians(kin["stroke_amplitude_deg"]),
            u_plus=body["u_plus"],
            w_plus=body["w_plus"],
            q_plus=body["q_plus"],
        )
        return base.with_controls(*(math.radians(ctl[f"delta_{n}_deg"])
                                    for n in ("Phi", "alpha1", "phi_bar", "alpha2")))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvalPoint:
        """Inverse of :meth:`as_dict` (extra keys are ignored)."""
        return cls(**{f.name: float(d[f.name]) for f in fields(cls)})

    def as_dict(self) -> dict[str, float]:
        """The inputs by name."""
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """The inputs as a vector in field order."""
        return np.array([getattr(self, f.name) for f in fields(self)])

    def key(self) -> str:
        """Canonical text naming this point in the run store.

        Every input rounded to 1e-12 (absolute), so that the same point
        recomputed along another arithmetic path gets the same key.
        """
        parts = []
        for f in fields(self):
            v = round(getattr(self, f.name), _KEY_DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0
            text = f"{v:.{_KEY_DECIMALS}f}".rstrip("0").rstrip(".")
            parts.append(f"{f.name}={text}")
        return ",".join(parts)

    def with_controls(
        self,
        delta_Phi: float = 0.0,
        delta_alpha1: float = 0.0,
        delta_phi_bar: float = 0.0,
        delta_alpha2: float = 0.0,
    ) -> EvalPoint:
        """Apply controls (radians, SPEC §3): Δα1 adds to both angles of
        attack, Δα2 adds to αd and subtracts from αu."""
        return replace(
            self,
            alpha_d=self.alpha_d + delta_alpha1 + delta_alpha2,
            alpha_u=self.alpha_u + delta_alpha1 - delta_alpha2,
            phi_bar=self.phi_bar + delta_phi_bar,
            Phi=self.Phi + delta_Phi,
        )

    def perturbed(self, variable: str, value: float) -> EvalPoint:
        """This point with one of :data:`VARIABLES` changed by ``value``."""
        if variable in ("u", "w", "q"):
            name = f"{variable}_plus"
            return replace(self, **{name: getattr(self, name) + value})
        if variable in ("Phi", "alpha1", "phi_bar", "alpha2"):
            return self.with_controls(**{f"delta_{variable}": value})
        raise KeyError(f"unknown variable {variable!r}; known: {', '.join(VARIABLES)}")

    def variable_offsets(self, origin: EvalPoint) -> np.ndarray:
        """This point's offsets from ``origin`` in :data:`VARIABLES` order
        (u+, w+, q+, ΔΦ, Δα1, Δφ̄, Δα2): the inverse of :meth:`perturbed`."""
        dd = self.alpha_d - origin.alpha_d
        du = self.alpha_u - origin.alpha_u
        return np.array([
            self.u_plus - origin.u_plus,
            self.w_plus - origin.w_plus,
            self.q_plus - origin.q_plus,
            self.Phi - origin.Phi,
            0.5 * (dd + du),
            self.phi_bar - origin.phi_bar,
            0.5 * (dd - du),
        ])

    def describe(self) -> str:
        """Short human-readable form (degrees) for progress lines."""
        text = ", ".join(f"{n} {math.degrees(getattr(self, n)):.3f}"
                         for n in ("alpha_d", "alpha_u", "phi_bar", "Phi")) + " deg"
        motion = [f"{n} {getattr(self, n):+.4g}" for n in ("u_plus", "w_plus", "q_plus")
                  if getattr(self, n) != 0.0]
        return text + ("; " + ", ".join(motion) if motion else "")


class AeroModel(Protocol):
    """What the pipeline needs of an aerodynamic model.

    ``name`` is its registry name, ``description`` one sentence for
    reports.  :meth:`evaluate` runs one point to a periodic state;
    ``restart`` is the checkpoint of the nearest earlier finished periodic
    run, whose flow it may start from (models without checkpoints ignore
    it); a model that writes one puts its path in
    ``RunResult.meta["checkpoint"]``.  ``progress`` receives one line of text
    at a time.  :meth:`settings` returns what fixes the model's answers
    besides the point (level, solver settings, parameters),
    JSON-serialisable: runs stored under other settings are never reused.
    """

    name: str
    description: str

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None
    ) -> RunResult:
        """Cycle-mean forces and histories at ``point``, run until periodic."""
        ...

    def settings(self) -> dict[str, Any]:
        """What fixes the answers besides the point (JSON-serialisable)."""
        ...


class AeroUnavailableError(RuntimeError):
    """The chosen aerodynamic model cannot be used here (not built yet)."""


def _physics_tables(case: Case) -> dict[str, Any]:
    """The case tables that fix every evaluation besides the point itself."""
    keep = ("insect", "wing", "fluid", "cfd")
    out = {t: dict(case[t]) for t in keep}
    kin = dict(case["kinematics"])
    for k in ("alpha_d_deg", "alpha_u_deg", "phi_bar_deg"):  # given by each point
        kin.pop(k)
    out["kinematics"] = kin
    return out


# ---------------------------------------------------------------------------
# analytic stand-in

#: Linear part of the stand-in at its equilibrium: the published hoverfly
#: derivatives (SPEC §9), so that its linear analysis looks like the study's.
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
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None
    ) -> RunResult:
        """Synthetic periodic histories whose cycle means are :meth:`forces`.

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

    Each point becomes a case (``Case.with_values``: the angles of attack
    and mean stroke angle in ``[kinematics]``, ΔΦ in ``[controls]`` so that
    the reference speed U, and with it the time step, stays the case's, the
    motion in ``[body_motion]``) run by ``flapcfd.solver.run.run_case`` until
    periodic.  Its run file, ``workdir/<hash of the key>.h5``, holds the
    checkpoints: a run cut short by a kill continues from its last one, and a
    new point starts from the flow of the nearest finished periodic run
    (``restart``).

    Raises
    ------
    AeroUnavailableError
        When ``flapcfd.solver.run`` does not exist in this installation.
    """

    name = "cfd"
    description = "CFD: the flapcfd Navier-Stokes solver, one periodic run per point"

    def __init__(self, case: Case, level: str | None, workdir: Path) -> None:
        if importlib.util.find_spec("flapcfd.solver.run") is None:
            raise AeroUnavailableError(
                "--aero cfd: the CFD solver (module flapcfd.solver.run) is not available in this "
                "installation yet; use --aero analytic to exercise the pipeline"
            )
        self.case = case
        self.level = level or case["cfd"]["level"]
        self.workdir = Path(workdir)
        self._ref_Phi = math.radians(case["kinematics"]["stroke_amplitude_deg"])

    def case_for(self, point: EvalPoint) -> Case:
        """The case that runs ``point``."""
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
            cfd={"level": self.level},
        )

    def run_file(self, point: EvalPoint) -> Path:
        """The run file of ``point``."""
        return self.workdir / (hashlib.sha1(point.key().encode()).hexdigest()[:16] + ".h5")

    def evaluate(
        self, point: EvalPoint, restart: str | None = None, progress: ProgressFn | None = None
    ) -> RunResult:
        """Run the CFD at ``point`` until periodic, from the flow in ``restart``
        (or from rest), or on from this point's own checkpoint if an earlier
        attempt was cut short."""
        run = importlib.import_module("flapcfd.solver.run")
        self.workdir.mkdir(parents=True, exist_ok=True)
        out = self.run_file(point)
        case = self.case_for(point)
        if out.exists():
            try:
                return run.run_case(case, level=self.level, out=out, restart=out,
                                    progress=progress)
            except (run.RestartMismatch, OSError) as exc:
                if progress is not None:
                    progress(f"cannot continue the earlier attempt ({exc}); starting again")
                out.unlink()
        return run.run_case(case, level=self.level, out=out, initial_flow=restart,
                            progress=progress)

    def settings(self) -> dict[str, Any]:
        """Level and every case table that fixes a run besides the point."""
        return {"model": self.name, "level": self.level, "case": _physics_tables(self.case)}


ModelFactory = Callable[[Case, "str | None", Path], AeroModel]

#: Registry: ``--aero`` name -> factory(case, level, workdir).
AERO_MODELS: dict[str, ModelFactory] = {
    "cfd": CFDAero,
    "analytic": lambda case, level, workdir: AnalyticAero(case),
    "quasi-steady": lambda *a: importlib.import_module("derivs.aero_qs").QuasiSteadyAero(*a),
}


def make_model(name: str, case: Case, level: str | None, workdir: Path) -> AeroModel:
    """Build the model registered as ``name``; unknown names list the known ones."""
    try:
        factory = AERO_MODELS[name]
    except KeyError:
        raise AeroUnavailableError(
            f"unknown aerodynamic model {name!r}; known: {', '.join(AERO_MODELS)}") from None
    return factory(case, level, workdir)
