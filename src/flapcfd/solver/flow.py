"""Incompressible Navier–Stokes solver in the wing frame (docs/method.md §7).

    ∂u/∂t + ∇·[(u − u_g) ⊗ u] + Ω × u + ∇p = (1/Re) ∇²u,   ∇·u = 0,

u the absolute velocity in wing-frame components, u_g = V + Ω × x.  Method:
artificial compressibility (1/β) ∂p/∂τ + ∇·u = 0 with dual time stepping
(BDF2 in physical time, LU-SGS in pseudo-time), cell-centred finite volumes
with MUSCL κ = 1/3 flux-difference splitting and second-order central
viscous fluxes, grid fluxes from the exact face integrals
∫u_g·dS = V·S_f + Ω·M_f.  The numerics are the kernels of
:mod:`flapcfd.kernels`; this module builds their arguments, applies the
boundary conditions, runs the sub-iterations and integrates the wall loads.
The method and its verification are described in ``docs/solver.md``.

API used by ``run.py``: :class:`FlowSolver` with :meth:`~FlowSolver.step`,
:meth:`~FlowSolver.loads`, :meth:`~FlowSolver.state`,
:meth:`~FlowSolver.load_state`, :meth:`~FlowSolver.fields`,
:meth:`~FlowSolver.check_finite` and the attributes ``t``, ``dt``,
``step_count``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numba
import numpy as np
import numpy.typing as npt

from flapcfd import kernels as kn
from flapcfd.mesh.metrics import Metrics, compute_metrics
from flapcfd.solver.multigrid import Multigrid
from flapcfd.threads import resolve as resolve_threads
from flapcfd.threads import using as using_threads
from flapcfd.wing.kinematics import Motion

__all__ = [
    "SolverSettings", "StepInfo", "FlowSolver", "SolverDivergence", "SIDES", "OH_BOUNDARIES",
    "RELAXATIONS", "CONVERGENCE_TESTS", "DIVERGENCE_REGIONS",
]

Array = npt.NDArray[np.float64]
PointFunction = Callable[[float, Array], Array]

#: boundary sides, in the order (axis, hi)
SIDES = {"imin": (0, 0), "imax": (0, 1), "jmin": (1, 0), "jmax": (1, 1), "kmin": (2, 0),
         "kmax": (2, 1)}
#: the O-H grid of docs/architecture.md: wall on the span, cut beyond, j periodic
OH_BOUNDARIES = {"imin": "wing", "imax": "farfield", "jmin": "periodic", "jmax": "periodic",
                 "kmin": "farfield", "kmax": "farfield"}
_VARIABLES = ("p", "u", "v", "w")
#: LU-SGS sweep orderings (see flapcfd.kernels.lusgs), called with the
#: kernels' common arguments
SWEEPS: dict[str, Callable[..., None]] = {
    "hyperplane": kn.lusgs_sweeps,
    "kblocks": lambda *args: kn.lusgs_sweeps_kblocks(*args, KBLOCKS),
}
#: pseudo-time relaxation schemes: LU-SGS (point implicit, ordering ``sweep``)
#: or i-line symmetric Gauss–Seidel (block-tridiagonal solve along every
#: wall-normal line, kblocks ordering; flapcfd.kernels.lines), or
#: Jacobian-free Newton–Krylov (GMRES right-preconditioned by one sweep of
#: ``preconditioner``)
RELAXATIONS = ("lusgs", "iline", "gmres")
#: the smoothers of the FAS multigrid (``SolverSettings.multigrid_levels``)
MG_SMOOTHERS = ("lusgs", "iline")
#: its cycles and prolongations (``mg_cycle``, ``mg_prolong``)
MG_CYCLES = ("V", "W")
MG_PROLONGATIONS = ("injection", "trilinear")
#: span blocks of the kblocks orderings
KBLOCKS = 2
#: relaxation "iline": the lines of every level are factored anew after a
#: sub-iteration whose residual rose or is still above this fraction of the
#: step's first (the flow is still far from the step's first iterate: from
#: rest; FlowSolver._refactor_lines)
REFACTOR_ABOVE = 0.1
#: ... and in the first this many steps of a run from rest at every sweep
#: while it is above that fraction (the first step's flow moves so far that
#: one factorisation per cycle diverged on the paper grid)
REST_STEPS = 2
#: a step whose residual rises above this many times its smallest value of
#: the step is diverging: with ω (``omega``, ``omega_span``) below 1 it is
#: done again from its start with ω = 1 (docs/solver.md, "ω below one")
DIVERGED_ABOVE = 100.0
#: sub-iteration convergence tests (``SolverSettings.convergence``): the
#: residual over the whole grid, the residual over the wing's span sections
#: only, or the change of the wall loads; each together with the L2 ∇·u drop
CONVERGENCE_TESTS = ("global", "span", "loads")
#: where the L2 ∇·u of every convergence test is measured
#: (``SolverSettings.divergence_region``): the whole grid, the wing's span
#: sections only (the cells of the ``"span"`` test), or the cells within
#: ``divergence_distance`` of the wing's surface
DIVERGENCE_REGIONS = ("global", "span", "near")
#: where the fine sweeps after a step's first ``mg_cycles`` cycles update
#: the iterate (``SolverSettings.sweep_region``): the whole grid, or the i
#: rows of the ``divergence_region = "near"`` cells
SWEEP_REGIONS = ("all", "near")
#: rows beyond the last one holding a near cell that ``sweep_region =
#: "near"`` still updates
SWEEP_MARGIN = 2


class SolverDivergence(RuntimeError):
    """The flow field became non-finite."""


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of the flow solver.

    Attributes
    ----------
    beta : float
        Artificial-compressibility parameter β of the discretisation: the
        flux-difference dissipation |A(β)| and the far-field ghosts (it
        moves the solution, through the dissipation ∝ √β).
    beta_pseudo : float
        β of the pseudo-time iteration alone (0: ``beta``): the continuity
        row of R* is multiplied by β_τ/β before the sweeps, whose
        Jacobians and face coefficients are those of A(β_τ) (and so are
        the FAS levels'), so the pseudo-acoustic waves that carry the
        continuity error move at √β_τ while the converged flow stays
        that of ``beta`` (docs/solver.md, "β of the pseudo time").
    max_subiterations : int
        Pseudo-time sub-iterations per physical step at most.
    residual_drop : float
        A step has converged when the residual (L2 norm over the domain of
        R*/vol, the continuity row over β) and ∇·u (the net numerical volume
        flux per volume, in the norm ``divergence_norm``) have both dropped
        by this factor from their values at the first sub-iteration (the
        ``"global"`` test of ``convergence``; ∇·u by ``divergence_drop``
        when that is set).
    convergence : str
        The sub-iteration convergence test, one of
        :data:`CONVERGENCE_TESTS`; ∇·u must always have dropped by
        ``divergence_drop`` as well:
        ``"global"`` (the default): the residual over the whole grid dropped
        by ``residual_drop``;
        ``"span"``: the residual norm over the cells of the wing's span
        sections only (the cells k_wall[0] <= k < k_wall[1], every i and
        j) dropped by ``residual_drop`` from its first value: the collapsed
        cut cells beyond root and tip, which hold most of the global norm
        and converge slowest, do not enter (docs/solver.md, "A convergence
        test for the loads");
        ``"loads"``: the wall force F and moment M of the iterate (the
        step's loads, :meth:`FlowSolver.iterate_loads`) changed by at most
        ``loads_tolerance`` |F| and ``loads_tolerance`` |M| in each of the
        last ``loads_window`` sub-iterations, or the ``"global"`` test
        holds, whichever comes first.
    divergence_drop : float
        The drop of ∇·u (norm ``divergence_norm``) the step needs, in every
        test; 0 (the default): ``residual_drop``.
    divergence_region : str
        Where that ∇·u is measured, one of :data:`DIVERGENCE_REGIONS`:
        ``"global"`` (the default): over the whole grid; ``"span"``: over
        the cells of the ``"span"`` test only (k_wall[0] <= k < k_wall[1],
        every i and j), (Σ_span vol (∇·u)² / Σ_span vol)^½, so that the
        collapsed cut cells beyond root and tip, which hold most of the
        L2 ∇·u on coarse, do not decide the stop (docs/solver.md,
        "A span-restricted ∇·u").  Combines with every ``convergence``
        test (with ``"loads"`` also in its global fallback); needs
        ``divergence_norm = "l2"`` and wall faces.  Computed in the
        residual's own pass (:func:`flapcfd.kernels.add_sources`).
        ``"near"``: over the cells whose centroid lies within
        ``divergence_distance`` of the wing's surface (the nearest wall
        face centre), so that the far field, which holds most of the
        volume-weighted ∇·u (83 % of its square on the paper grid after a
        converged step, beyond 2.3 c̄) and converges slowest, does not
        decide the stop (docs/solver.md, "∇·u near the wing").  With
        ``convergence = "span"`` the span residual then takes a pass of its
        own (the residual's pass fills the near cells' sums).
    divergence_distance : float
        With ``divergence_region = "near"``: the distance from the wing's
        surface, in grid units (mean chords), of the cells whose ∇·u is
        measured.
    loads_tolerance : float
        With ``convergence = "loads"``: the largest relative change of the
        wall force and moment per sub-iteration.
    loads_window : int
        With ``convergence = "loads"``: the number of consecutive
        sub-iterations whose load changes must all be within
        ``loads_tolerance`` (a single small change may be a turning point).
    divergence_norm : str
        Norm of ∇·u in the convergence test: ``"l2"`` (volume-weighted,
        (Σ vol (∇·u)² / Σ vol)^½, the default) or ``"max"`` (max over the
        cells; dominated by the near-zero-volume cells of the collapsed
        sections beyond the tip, see docs/solver.md).
    cfl : float
        Pseudo-time CFL number of the local time step, vol/Δτ = Σ_f λ_f/CFL
        (λ_f the faces' spectral radii with the viscous part).
    omega : float
        Factor ω on the inviscid spectral radius in the sweeps' face
        coefficients ½ω·max|λ| + ν|S|²/(d·S): ≥ 1 for the point sweeps
        (LU-SGS); > 0 with ``relaxation = "iline"``.  Below 1 the sweeps'
        dissipation comes closer to the flux's Roe matrix (whose tangential
        eigenvalue U − W is far below the acoustic max|λ| near the wall),
        and a step converges in fewer sweeps; 0.7 diverged on coarse, in the
        sections beyond root and tip (docs/solver.md, "ω below one").  A
        step that diverges with ω or ``omega_span`` below 1 is done again
        with ω = 1 (:data:`DIVERGED_ABOVE`).  The converged solution does
        not depend on it.
    omega_span : float
        With ``"iline"``: 0 (the default): ``omega`` everywhere; > 0: the
        ω of the span sections (the k sections with wall faces on the imin
        side; a k face between such a section and one beyond takes the
        larger ω).
    muscl : bool
        Third-order MUSCL κ = 1/3 reconstruction (else first order).
    wall_viscous_pressure : bool
        Keep the viscous term ν∇²u·n in the wall pressure condition.
    implicit_wall : bool
        LU-SGS with the wall condition in the diagonal: a 4×4 block per
        wall cell holding the wall flux's true dependence on the cell
        (:func:`flapcfd.kernels.wall_block_diagonal`); else the scalar
        diagonal everywhere, the wall ghosts treated as frozen neighbours.
    implicit_cut : bool
        Couple the mirror cells across the cut, and the cells across a
        periodic j axis, in the LU-SGS sweeps (else those ghosts are frozen
        during a sweep).
    sweep : str
        LU-SGS ordering, a key of :data:`SWEEPS`: ``"hyperplane"`` (exact
        LU-SGS) or ``"kblocks"`` (two span blocks, fewer synchronisations).
    threads : int
        The most numba threads the solver's kernels may use, passed down by
        whoever started the work (0: the whole pool); grids below
        :data:`flapcfd.threads.SMALL_GRID_CELLS` cells run on one
        (:func:`flapcfd.threads.resolve`).  The results do not depend on it
        (the ``kblocks`` sweeps and every reduction are ordered
        independently of the thread count).
    relaxation : str
        Pseudo-time relaxation, one of :data:`RELAXATIONS`: ``"lusgs"``
        (point-implicit LU-SGS in the ordering ``sweep``) or ``"iline"``
        (the same linearisation with every i line, wall to far field,
        solved as a block-tridiagonal system inside a symmetric
        Gauss–Seidel over the j planes, ``sweep`` ignored;
        :mod:`flapcfd.kernels.lines`; docs/solver.md).
        ``"gmres"``: Jacobian-free Newton–Krylov: per Newton update a
        right-preconditioned GMRES on J δq = −R* (J v by a finite
        difference of R*, in the norm of the convergence test), the
        preconditioner one sweep of ``preconditioner``; every GMRES
        iteration (one R* evaluation and one sweep) counts as a
        sub-iteration.
    preconditioner : str
        With ``"gmres"``: ``"lusgs"`` or ``"iline"``.
    krylov_dim : int
        With ``"gmres"``: GMRES iterations per Newton update at most.
    krylov_tol : float
        With ``"gmres"``: a Newton update's GMRES stops at this relative
        (preconditioned-system) residual.
    sheet_lines : bool
        After every sweep, one line Gauss–Seidel pass along j (periodic,
        through both edges) on the cut rows i = 0 of the span sections
        beyond root and tip (:func:`flapcfd.kernels.jline_sheet_relax`):
        the collapsed cut cells there are thin in j.
    sheet_rows : int
        With ``sheet_lines``: the number of rows i = 0, …, sheet_rows − 1 of
        those sections that the j lines relax, one row after the other (the
        rows i ≥ 1 take their i ± 1 neighbours with the current Δq).  Beside
        the sheet, at the trailing-edge seam and the leading edge, the cells
        of rows 1–3 are thin in j as well (on the paper grid their j faces'
        coefficients are 8–10 times the i faces'); 1 (the default) is the
        cut row alone (docs/solver.md, "The sheet lines on more rows").
    line_refactor : int
        With ``"iline"``: 0 (the default): factor the line operators once
        per physical step, at its first sweep (on every multigrid level),
        and again after any sub-iteration whose residual rose or is still
        above :data:`REFACTOR_ABOVE` of the step's first, in the first
        :data:`REST_STEPS` steps from rest at every sweep while it is above
        (the flow has moved away from the factorisation; factored once per
        step the first step from rest diverged on coarse, medium and
        paper); n ≥ 1: also every n sweeps after that.  On the periodic
        hover the factorisation of the step's first iterate takes as few
        cycles as one refreshed at every sweep (docs/solver.md).
    line_factor_steps : int
        With ``"iline"``: the factorisation at a step's start is made in
        the steps whose count is a multiple of n only (1, the default:
        every step), and besides after a restart, a change of the flow
        from outside (:meth:`load_state`, :meth:`set_flow`) and a step
        done again with ω = 1; the other steps start from the last one
        (the rises of the residual still refactor).  On a paper step the
        factorisation costs about 2 % (docs/solver.md).  A restart from a
        step whose count is a multiple of n (every cycle's end, when n
        divides the steps per cycle) reproduces the run bit for bit; from
        another step it factors anew, and the run then agrees with the
        uninterrupted one to the steps' convergence.
    multigrid_levels : int
        FAS geometric multigrid in pseudo time (docs/solver.md, "Multigrid
        in pseudo time (FAS)"; :mod:`flapcfd.solver.multigrid`): 0 or 1
        (the default): off; n ≥ 2: up to n grid levels (the fine one
        included; fewer where a direction of the node-subsampled coarse
        grids would drop below 3 cells).  Then every sub-iteration is one
        FAS cycle whose smoother is ``relaxation`` (``"lusgs"`` or
        ``"iline"``; not ``"gmres"``).
    mg_pre, mg_post : int
        With multigrid: smoothing sweeps before the restriction and after
        the prolongation on every level but the coarsest (at least one of
        the two positive).
    mg_coarse : int
        With multigrid: sweeps on the coarsest level.
    mg_cycle : str
        With multigrid: ``"V"`` (one visit of the next coarser level per
        cycle) or ``"W"`` (two).
    mg_prolong : str
        With multigrid: the prolongation of the coarse correction,
        ``"injection"`` (the parent's value) or ``"trilinear"``
        (tensor-product linear interpolation between the coarse cell
        centres in index coordinates, periodic in j).
    mg_damping : float
        With multigrid: factor in (0, 2] on the prolonged correction.
    mg_cycles : int
        With multigrid: 0 (the default): every sub-iteration of a step is
        a FAS cycle; n ≥ 1: the first n are, the later ones are single
        sweeps of ``relaxation`` on the fine grid (each a residual and a
        sweep, the test checked after each); in the first
        :data:`REST_STEPS` steps from rest every sub-iteration is a cycle
        (there the fine sweeps alone converge slowly: 122 sub-iterations
        for the first paper step against 9 cycles).  After a periodic
        step's first cycles the coarse correction hardly moves the
        residual, and on smoke, coarse and medium fine sweeps then reach
        the test for 9–22 % less time a step; on paper as fast as cycles
        (docs/solver.md, "Fine sweeps after the first cycles").
    sweep_region : str
        With ``mg_cycles``: where the fine sweeps after the cycles update the
        iterate. ``"all"`` (the default): everywhere; ``"near"`` (with the i
        lines, ``divergence_region = "near"`` and the global residual test):
        the i rows < the last row holding a cell of the near region +
        :data:`SWEEP_MARGIN` + 1, the i lines cut there, and the residuals
        between the sweeps evaluated on those rows and the two beyond only
        (the rest of R* and of its norms cannot have changed).  A sweep
        stays global while the residual test does not hold, or where the
        residual norm of the rows it leaves alone is above half the step's
        residual target.
    drop_reference_steps : int
        0 (the default): every relative test (residual, ∇·u, span
        residual) measures the drop from the step's own first value.  N > 0:
        from the largest first value of this step and the N steps before it,
        so that a step whose flow hardly changes (mid-stroke, its own first
        norms small) stops at its neighbours' absolute level instead of
        converging far deeper (docs/solver.md, "A drop reference over the
        last steps").
    """

    beta: float = 10.0
    beta_pseudo: float = 0.0
    max_subiterations: int = 30
    residual_drop: float = 1e-2
    divergence_norm: str = "l2"
    convergence: str = "global"
    divergence_drop: float = 0.0
    divergence_region: str = "global"
    divergence_distance: float = 2.0
    loads_tolerance: float = 1e-4
    loads_window: int = 3
    cfl: float = 1e3
    omega: float = 1.0
    omega_span: float = 0.0
    muscl: bool = True
    wall_viscous_pressure: bool = True
    implicit_wall: bool = True
    implicit_cut: bool = True
    sweep: str = "kblocks"
    threads: int = 0
    relaxation: str = "lusgs"
    line_refactor: int = 0
    preconditioner: str = "lusgs"
    krylov_dim: int = 20
    krylov_tol: float = 0.05
    sheet_lines: bool = False
    sheet_rows: int = 1
    multigrid_levels: int = 0
    mg_pre: int = 1
    mg_post: int = 1
    mg_coarse: int = 2
    mg_cycle: str = "V"
    mg_prolong: str = "trilinear"
    mg_damping: float = 1.0
    mg_cycles: int = 0
    line_factor_steps: int = 1
    sweep_region: str = "all"
    drop_reference_steps: int = 0

    def __post_init__(self) -> None:
        if not self.beta > 0:
            raise ValueError(f"beta must be positive, got {self.beta}")
        if not self.beta_pseudo >= 0:
            raise ValueError(f"beta_pseudo must be >= 0 (0: beta), got {self.beta_pseudo}")
        if self.max_subiterations < 1:
            raise ValueError(f"max_subiterations must be >= 1, got {self.max_subiterations}")
        if not 0 < self.residual_drop < 1:
            raise ValueError(f"residual_drop must lie in (0, 1), got {self.residual_drop}")
        if self.divergence_norm not in ("l2", "max"):
            raise ValueError(f"divergence_norm must be 'l2' or 'max', got {self.divergence_norm!r}")
        if self.convergence not in CONVERGENCE_TESTS:
            raise ValueError(f"convergence must be one of {CONVERGENCE_TESTS}, got "
                             f"{self.convergence!r}")
        if not 0 <= self.divergence_drop < 1:
            raise ValueError(f"divergence_drop must lie in (0, 1), or be 0 for residual_drop, "
                             f"got {self.divergence_drop}")
        if self.divergence_region not in DIVERGENCE_REGIONS:
            raise ValueError(f"divergence_region must be one of {DIVERGENCE_REGIONS}, got "
                             f"{self.divergence_region!r}")
        if self.divergence_region != "global" and self.divergence_norm != "l2":
            raise ValueError(f"divergence_region = {self.divergence_region!r} needs "
                             f"divergence_norm = 'l2', got {self.divergence_norm!r}")
        if not self.divergence_distance > 0:
            raise ValueError(f"divergence_distance must be positive, got "
                             f"{self.divergence_distance}")
        if not 0 < self.loads_tolerance < 1:
            raise ValueError(f"loads_tolerance must lie in (0, 1), got {self.loads_tolerance}")
        if self.loads_window < 1:
            raise ValueError(f"loads_window must be >= 1, got {self.loads_window}")
        if not self.cfl > 0:
            raise ValueError(f"cfl must be positive, got {self.cfl}")
        if not self.omega > 0 or (self.omega < 1 and self.relaxation != "iline"):
            raise ValueError(f"omega must be >= 1 for the point sweeps (LU-SGS), > 0 with "
                             f"relaxation = 'iline', got {self.omega} with relaxation = "
                             f"{self.relaxation!r}")
        if not self.omega_span >= 0:
            raise ValueError(f"omega_span must be >= 0 (0: omega), got {self.omega_span}")
        if self.omega_span and self.relaxation != "iline":
            raise ValueError(f"omega_span needs relaxation = 'iline' (the point sweeps need "
                             f"omega >= 1), got relaxation = {self.relaxation!r}")
        if self.sweep not in SWEEPS:
            raise ValueError(f"sweep must be one of {sorted(SWEEPS)}, got {self.sweep!r}")
        if self.relaxation not in RELAXATIONS:
            raise ValueError(f"relaxation must be one of {RELAXATIONS}, got {self.relaxation!r}")
        if self.preconditioner not in ("lusgs", "iline"):
            raise ValueError(f"preconditioner must be 'lusgs' or 'iline', got "
                             f"{self.preconditioner!r}")
        if self.krylov_dim < 1:
            raise ValueError(f"krylov_dim must be >= 1, got {self.krylov_dim}")
        if self.sheet_rows < 1:
            raise ValueError(f"sheet_rows must be >= 1, got {self.sheet_rows}")
        if self.line_refactor < 0:
            raise ValueError(f"line_refactor must be >= 0, got {self.line_refactor}")
        if self.line_factor_steps < 1:
            raise ValueError(f"line_factor_steps must be >= 1, got {self.line_factor_steps}")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0, got {self.threads}")
        if self.multigrid_levels < 0:
            raise ValueError(f"multigrid_levels must be >= 0, got {self.multigrid_levels}")
        if self.multigrid_levels > 1 and self.relaxation not in MG_SMOOTHERS:
            raise ValueError(f"multigrid_levels > 1 needs relaxation in {MG_SMOOTHERS} (the "
                             f"smoother of the FAS cycle), got {self.relaxation!r}")
        if self.mg_pre < 0 or self.mg_post < 0 or self.mg_pre + self.mg_post < 1:
            raise ValueError(f"mg_pre and mg_post must be >= 0 and not both 0, got "
                             f"{self.mg_pre}, {self.mg_post}")
        if self.mg_coarse < 1:
            raise ValueError(f"mg_coarse must be >= 1, got {self.mg_coarse}")
        if self.mg_cycle not in MG_CYCLES:
            raise ValueError(f"mg_cycle must be one of {MG_CYCLES}, got {self.mg_cycle!r}")
        if self.mg_prolong not in MG_PROLONGATIONS:
            raise ValueError(f"mg_prolong must be one of {MG_PROLONGATIONS}, got "
                             f"{self.mg_prolong!r}")
        if not 0 < self.mg_damping <= 2:
            raise ValueError(f"mg_damping must lie in (0, 2], got {self.mg_damping}")
        if self.mg_cycles < 0:
            raise ValueError(f"mg_cycles must be >= 0, got {self.mg_cycles}")
        if self.sweep_region not in SWEEP_REGIONS:
            raise ValueError(f"sweep_region must be one of {SWEEP_REGIONS}, got "
                             f"{self.sweep_region!r}")
        if self.sweep_region == "near":
            need = {"relaxation": "iline", "divergence_region": "near", "convergence": "global"}
            for key, value in need.items():
                if getattr(self, key) != value:
                    raise ValueError(f"sweep_region = 'near' needs {key} = {value!r}, got "
                                     f"{getattr(self, key)!r}")
            if self.multigrid_levels < 2 or self.mg_cycles < 1:
                raise ValueError(f"sweep_region = 'near' needs multigrid_levels >= 2 and "
                                 f"mg_cycles >= 1 (the sweeps after the cycles), got "
                                 f"{self.multigrid_levels} and {self.mg_cycles}")
        if self.drop_reference_steps < 0:
            raise ValueError(f"drop_reference_steps must be >= 0, got "
                             f"{self.drop_reference_steps}")

    @property
    def beta_tau(self) -> float:
        """β of the pseudo-time iteration (``beta_pseudo``, else ``beta``)."""
        return self.beta_pseudo or self.beta

    @property
    def div_drop(self) -> float:
        """The drop of ∇·u a step needs (``divergence_drop``, else
        ``residual_drop``)."""
        return self.divergence_drop or self.residual_drop

    @classmethod
    def from_case(cls, case: Any, **overrides: Any) -> SolverSettings:
        """Settings from a case's ``[cfd]`` table (the keys of
        :data:`CASE_KEYS`); the others from ``overrides`` or the
        defaults."""
        cfd = case["cfd"]
        values = {key: cfd[key] for key in CASE_KEYS if key in cfd}
        values.update(overrides)
        return cls(**values)


#: The settings a case file's ``[cfd]`` table holds (docs/case-files.md).
CASE_KEYS = ("beta", "beta_pseudo", "max_subiterations", "residual_drop", "convergence",
             "divergence_drop", "divergence_region", "divergence_distance", "loads_tolerance",
             "loads_window", "multigrid_levels", "mg_pre", "mg_post", "mg_coarse", "mg_cycle",
             "mg_prolong", "mg_damping", "mg_cycles", "sheet_lines", "sheet_rows",
             "drop_reference_steps", "relaxation", "line_refactor", "line_factor_steps", "omega",
             "omega_span", "sweep_region")


def face_geometries(xcg: Array, Si: Array, Sj: Array, Sk: Array) -> tuple[Array, Array, Array]:
    """(Gi, Gj, Gk): the viscous geometry of the i, j and k faces
    (:func:`flapcfd.kernels.face_geometry`) from the padded centroids
    ``xcg`` (ghosts included) and the face vectors."""
    out = []
    for axis, S in enumerate((Si, Sj, Sk)):
        G = np.zeros(S.shape[:3] + (5,))
        kn.face_geometry(xcg, np.ascontiguousarray(S), *(int(a == axis) for a in range(3)), G)
        out.append(G)
    return out[0], out[1], out[2]


def _loads_within(loads: Array, before: Array, tol: float) -> bool:
    """Whether force (loads[:3]) and moment (loads[3:]) changed from
    ``before`` by at most ``tol`` times their magnitude."""
    for part in (slice(0, 3), slice(3, 6)):
        if np.linalg.norm(loads[part] - before[part]) > tol * np.linalg.norm(loads[part]):
            return False
    return True


@dataclass(frozen=True)
class StepInfo:
    """Convergence of one physical time step.

    ``res0``/``res`` and ``div0``/``div`` are the residual norm and max|∇·u|
    at the first and at the last sub-iteration, ``div_l2_0``/``div_l2`` the
    volume-weighted L2 norm of ∇·u; ``n_sub`` the number of LU-SGS updates
    done (of FAS cycles with ``multigrid_levels``, of GMRES iterations with
    ``"gmres"``); ``converged`` whether the step met the settings' convergence test.
    ``div_region_0``/``div_region``: the L2 ∇·u over the cells of
    ``divergence_region`` when that is not ``"global"`` (else NaN).
    ``redone``: the step diverged with ω below 1 and was done again with
    ω = 1 (the counts are the second try's).
    """

    t: float
    step: int
    n_sub: int
    res0: float
    res: float
    div0: float
    div: float
    converged: bool
    div_l2_0: float = math.nan
    div_l2: float = math.nan
    div_region_0: float = math.nan
    div_region: float = math.nan
    redone: bool = False


@dataclass
class _Side:
    axis: int
    hi: int
    codes: npt.NDArray[np.int8]
    nrm: Array  # outward unit normal
    sface: Array  # outward area vector
    xf: Array  # face centroid
    dval: Array  # Dirichlet ghost values (2, na, nb, 4)
    has_wall: bool
    has_dirichlet: bool


def _face_side(m: Metrics, axis: int, hi: int) -> tuple[Array, Array]:
    S, X = ((m.Si, m.xi), (m.Sj, m.xj), (m.Sk, m.xk))[axis]
    idx = [slice(None)] * 3
    idx[axis] = -1 if hi else 0
    s = S[tuple(idx)]
    return np.ascontiguousarray(s if hi else -s), np.ascontiguousarray(X[tuple(idx)])


class FlowSolver:
    """Dual-time-stepping AC solver on one structured block.

    Parameters
    ----------
    grid_nodes : ndarray (NI, NJ, NK, 3) or Grid-like
        Wing-frame node coordinates (docs/architecture.md), or an object
        with ``nodes`` and ``k_wall`` attributes.
    k_wall : (int, int) or None
        Cells k_wall[0] <= k < k_wall[1] of the i = 0 side are wall, the
        others cut (boundary kind ``"wing"``); taken from a Grid-like object
        when None.
    motion : object with ``frame(t) -> FrameState``
        The rigid motion of the wing frame (V, Omega, dV, dOmega used).
    Re : float
        Reynolds number (ν = 1/Re; ``inf`` for inviscid).
    dt : float
        Physical time step (CFD units); ``inf`` solves a steady problem (no
        time derivative, t does not advance).
    settings : SolverSettings, optional
    boundaries : dict, optional
        Kind per side ``imin imax jmin jmax kmin kmax``: ``"periodic"``
        (both ends of an axis), ``"wall"``, ``"farfield"``, ``"dirichlet"``,
        ``"cut"`` or ``"wing"`` (``imin`` only).  Default
        :data:`OH_BOUNDARIES`.
    dirichlet : callable (t, x (..., 3)) -> (..., 4), optional
        Ghost values (p, u, v, w) at points x for ``"dirichlet"`` sides.
    source : callable (t, x (..., 3)) -> (..., 4), optional
        Source (s_p, s_u) per unit volume of ∇·u = s_p and of the momentum
        equation, evaluated at the cell centroids (manufactured solutions).
    freestream : (p, u, v, w), optional
        Far-field state; still air (zeros) by default.
    metrics : Metrics, optional
        The grid's metrics, when not those of the bilinear faces of
        ``grid_nodes`` (the agglomerated metrics of a FAS coarse level,
        :func:`flapcfd.solver.multigrid.agglomerate_metrics`).

    Notes
    -----
    The initial state is still air, u = 0, p = 0, at t = 0 (both time
    levels); :meth:`set_flow` sets another one.
    """

    #: Its kernels are numba-compiled (a run says so before the first step).
    jit = True

    def __init__(
        self,
        grid_nodes: Any,
        k_wall: tuple[int, int] | None,
        motion: Motion,
        Re: float,
        dt: float,
        settings: SolverSettings | None = None,
        *,
        boundaries: dict[str, str] | None = None,
        dirichlet: PointFunction | None = None,
        source: PointFunction | None = None,
        freestream: npt.ArrayLike | None = None,
        metrics: Metrics | None = None,
    ) -> None:
        if hasattr(grid_nodes, "nodes"):
            if k_wall is None:
                k_wall = getattr(grid_nodes, "k_wall", None)
            grid_nodes = grid_nodes.nodes
        nodes = np.ascontiguousarray(grid_nodes, dtype=np.float64)
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        if not Re > 0:
            raise ValueError(f"Re must be positive, got {Re}")
        self.settings = settings or SolverSettings()
        self.motion = motion
        self.Re = float(Re)
        self.nu = 0.0 if math.isinf(Re) else 1.0 / Re
        self.dt = float(dt)
        self.steady = math.isinf(dt)
        self.t = 0.0
        self.step_count = 0
        #: the first residual, ∇·u and span residual of the last steps
        #: (``drop_reference_steps``)
        self._first_norms: list[tuple[float, float, float]] = []
        self.metrics = m = compute_metrics(nodes) if metrics is None else metrics
        if m.vol.shape != tuple(n - 1 for n in nodes.shape[:3]):
            raise ValueError(f"metrics of cells {m.vol.shape} do not fit nodes {nodes.shape}")
        self._nodes = nodes
        self._k_wall = None if k_wall is None else (int(k_wall[0]), int(k_wall[1]))
        self._boundaries = dict(boundaries or OH_BOUNDARIES)
        self.shape = ni, nj, nk = m.vol.shape
        self._dirichlet = dirichlet
        self._source = source
        self._qinf = np.zeros(4) if freestream is None else np.asarray(freestream, float).copy()
        if self._qinf.shape != (4,):
            raise ValueError("freestream must be (p, u, v, w)")

        P = kn.PAD
        pshape = (ni + 2 * P, nj + 2 * P, nk + 2 * P)
        self._vol = np.ascontiguousarray(m.vol)
        self._vol_total = float(m.vol.sum())
        self._S = [np.ascontiguousarray(a) for a in (m.Si, m.Sj, m.Sk)]
        self._M = [np.ascontiguousarray(a) for a in (m.Mi, m.Mj, m.Mk)]
        self._W = [np.zeros(a.shape[:-1]) for a in self._S]
        self._lam = [np.zeros(a.shape[:-1]) for a in self._S]
        self._q = np.zeros(pshape + (4,))
        self._dq = np.zeros(pshape + (4,))
        self._grad = np.zeros(pshape + (9,))
        self._res = np.zeros((ni, nj, nk, 4))
        self._diag = np.zeros((ni, nj, nk, 2))
        self._qn = np.zeros((ni, nj, nk, 4))
        self._qnm1 = np.zeros((ni, nj, nk, 4))
        self._qprev = np.zeros((ni, nj, nk, 4))
        self._src = np.zeros((ni, nj, nk, 4) if source is not None else (1, 1, 1, 4))
        self._has_src = source is not None
        #: the FAS levels (flapcfd.solver.multigrid) per multigrid_levels, made on first use
        self._mg: dict[int, Multigrid] = {}
        self._div_partial = np.zeros(ni)
        self._sq_partial = np.zeros(ni)
        self._divsq_partial = np.zeros(ni)
        self._V = np.zeros(3)
        self._Om = np.zeros(3)
        self._dV = np.zeros(3)
        self._dOm = np.zeros(3)
        self._sides = self._build_sides(boundaries or OH_BOUNDARIES, k_wall)
        #: the span sections (nk,): the k sections with wall faces on the imin side
        self._span_k = (self._sides[0].codes == kn.WALL).any(axis=0)
        self._xcg = self._ghost_centroids(nodes)
        #: the viscous face geometry per direction (kn.face_geometry), fixed with the grid
        self._G = face_geometries(self._xcg, *self._S)
        self._build_wall_blocks()
        self._j_periodic = int(bool((self._sides[2].codes == kn.PERIODIC).all()))
        self._frame_time: float | None = None
        #: if a list, :meth:`step` appends (residual, L2 ∇·u) of every
        #: sub-iteration's residual evaluation (convergence histories)
        self.sub_history: list[tuple[float, float]] | None = None
        #: if set, :meth:`step` calls it with the solver after every
        #: sub-iteration's residual evaluation (the work array then holds R*
        #: of the iterate and :meth:`iterate_loads` its loads; diagnostics)
        self.sub_monitor: Callable[[FlowSolver], None] | None = None
        #: cell weights of the restricted norms and their volumes, by
        #: region ("span", "near:<distance>"), made on first use
        self._weights: dict[str, tuple[Array, float]] = {}
        self._region_rows: dict[str, int] = {}  # sweep_region "near": rows per region
        self._span_partial = np.zeros(ni)
        self._span_divsq_partial = np.zeros(ni)
        #: the restricted norms' per-slab sums of the last residual() (filled
        #: by add_sources when the settings' test needs them) and the key of
        #: the weight they were taken with (None: not filled)
        self._wsq_partial = np.zeros(ni)
        self._wdivsq_partial = np.zeros(ni)
        self._fresh_weight: str | None = None
        self._no_weight = np.zeros((1, 1, 1))
        self._check_convergence_test()

    # ------------------------------------------------------------------ set-up
    def _build_sides(self, boundaries: dict[str, str],
                     k_wall: tuple[int, int] | None) -> list[_Side]:
        unknown = set(boundaries) - set(SIDES)
        if unknown or set(boundaries) != set(SIDES):
            raise ValueError(f"boundaries must name exactly the sides {sorted(SIDES)}, "
                             f"got {sorted(boundaries)}")
        ni, nj, nk = self.shape
        sides = []
        for name, (axis, hi) in SIDES.items():
            kind = boundaries[name]
            other = boundaries[[n for n, ah in SIDES.items() if ah == (axis, 1 - hi)][0]]
            if (kind == "periodic") != (other == "periodic"):
                raise ValueError(f"{name}: periodic must be paired with the opposite side")
            if kind in ("cut", "wing") and name != "imin":
                raise ValueError(f"{name}: kind {kind!r} exists only on imin")
            s, xf = _face_side(self.metrics, axis, hi)
            na, nb = s.shape[:2]
            if kind == "wing":
                if k_wall is None:
                    raise ValueError("imin kind 'wing' needs k_wall")
                k0, k1 = int(k_wall[0]), int(k_wall[1])
                if not 0 <= k0 <= k1 <= nk:
                    raise ValueError(f"k_wall {k_wall} outside 0..{nk}")
                codes = np.full((na, nb), kn.CUT, dtype=np.int8)
                codes[:, k0:k1] = kn.WALL
            elif kind in kn.KIND_CODES:
                codes = np.full((na, nb), kn.KIND_CODES[kind], dtype=np.int8)
            else:
                raise ValueError(f"{name}: unknown boundary kind {kind!r}")
            if kind in ("cut", "wing") and nj % 2:
                raise ValueError("a cut needs an even number of cells around (j)")
            if kind == "dirichlet" and self._dirichlet is None:
                raise ValueError(f"{name}: a 'dirichlet' side needs the dirichlet callable")
            area = np.linalg.norm(s, axis=-1)
            nrm = s / np.where(area > 0, area, 1.0)[..., None]
            has_d = kind == "dirichlet"
            sides.append(_Side(axis, hi, codes, np.ascontiguousarray(nrm), s, xf,
                               np.zeros((2, na, nb, 4) if has_d else (2, 1, 1, 4)),
                               bool((codes == kn.WALL).any()), has_d))
        return sides

    def _build_wall_blocks(self) -> None:
        """Tables of the wall cells' LU-SGS blocks: a block slot per cell
        with a wall face (``_wslot``, −1 elsewhere), per wall face its slot,
        face index, orientation and the viscous coefficients of its blocks:
        2(d·S)/|d|² for the LU-SGS sweeps (``_wf_ds``), 2|S|²/(d·S) for the
        i lines (``_wf_dn``; :meth:`_blocks`)."""
        P = kn.PAD
        ni, nj, nk = self.shape
        self._wslot = np.full((ni, nj, nk), -1, dtype=np.int32)
        cells: list[tuple[int, int, int]] = []
        faces, slots, ds, dn = [], [], [], []
        for side in self._sides:
            if not side.has_wall:
                continue
            ax, hi = side.axis, side.hi
            n = self.shape[ax]
            for a, b in zip(*np.nonzero(side.codes == kn.WALL)):
                cell = [int(a), int(b)]
                cell.insert(ax, n - 1 if hi else 0)
                face = [int(a), int(b)]
                face.insert(ax, n if hi else 0)
                i, j, k = cell
                if self._wslot[i, j, k] < 0:
                    self._wslot[i, j, k] = len(cells)
                    cells.append((i, j, k))
                ghost = list(cell)
                ghost[ax] += 1 if hi else -1
                d = self._xcg[tuple(g + P for g in ghost)] - self.metrics.xc[i, j, k]
                s_out = side.sface[a, b]
                slots.append(int(self._wslot[i, j, k]))
                faces.append([ax, *face, 1 if hi else -1])
                ds.append(2.0 * float(d @ s_out) / float(d @ d))
                dn.append(2.0 * float(s_out @ s_out) / float(d @ s_out))
        self._wall_lists = (list(cells), list(faces), list(slots), list(ds))
        ns = max(len(cells), 1)
        self._slot_cell = np.zeros((ns, 3), dtype=np.int64)
        if cells:
            self._slot_cell[:] = cells
        self._wf_slot = np.array(slots, dtype=np.int64)
        self._wf_face = np.array(faces, dtype=np.int64).reshape(-1, 5)
        self._wf_ds = np.array(ds, dtype=np.float64)
        self._wf_dn = np.array(dn, dtype=np.float64)
        self._dblk = np.zeros((ns, 4, 4))
        self._dblk_work = np.zeros((4, 8))
        self._no_slot: npt.NDArray[np.int32] | None = None  # all −1, made when needed
        self._nwall_cells = len(cells)
        self._line_work: tuple[Array, ...] | None = None  # made on first i-line sweep
        self._line_minv: Array | None = None
        self._line_c: Array | None = None  # the lines' back-substitution blocks Minv U
        self._line_age = -1  # sweeps since the line factorisation (−1: none this step)
        self._line_eager = False  # factor the lines at every sweep (early steps from rest)
        self._line_stale = True  # factor the lines at the next step's start whatever the settings

    def _ghost_centroids(self, nodes: Array) -> Array:
        """Cell centroids with ghosts: periodic images (translated by the
        period), mirror cells across the cut, point reflections of the
        interior cells through the face centroid elsewhere."""
        P = kn.PAD
        ni, nj, nk = self.shape
        xc = self.metrics.xc
        xcg = np.zeros(self._q.shape[:3] + (3,))
        xcg[P:-P, P:-P, P:-P] = xc
        for side in self._sides:
            ax, hi = side.axis, side.hi
            n = self.shape[ax]
            shift = np.take(nodes, -1, axis=ax) - np.take(nodes, 0, axis=ax)
            for layer in (0, 1):
                g = n + P + layer if hi else P - 1 - layer
                c = n - 1 - layer if hi else layer  # interior index of the source cell
                sel_g = [slice(P, -P)] * 3
                sel_g[ax] = g
                xin = np.take(xc, c, axis=ax)
                per = np.take(xc, layer if hi else n - 1 - layer, axis=ax)
                # shift of a periodic axis: node translation, one value per face
                sh = 0.25 * (shift[:-1, :-1] + shift[1:, :-1] + shift[:-1, 1:] + shift[1:, 1:])
                val = 2.0 * side.xf - xin
                codes = side.codes[..., None]
                if (side.codes == kn.PERIODIC).any():
                    if np.ptp(shift, axis=(0, 1)).max() > 1e-9 * (1 + np.abs(nodes).max()):
                        raise ValueError("periodic sides must be translates of each other")
                    val = np.where(codes == kn.PERIODIC, per + (sh if hi else -sh), val)
                if (side.codes == kn.CUT).any():
                    mir = xc[layer, ::-1]
                    val = np.where(codes == kn.CUT, mir, val)
                xcg[tuple(sel_g)] = val
        return xcg

    def _check_convergence_test(self) -> None:
        """Refuse a convergence test the boundaries cannot support."""
        test = self.settings.convergence
        if test in ("span", "loads") and not any(s.has_wall for s in self._sides):
            raise ValueError(f"convergence = {test!r} needs wall faces (the wing), and this "
                             "grid's boundaries have none; use 'global'")
        region = self.settings.divergence_region
        if region != "global" and not any(s.has_wall for s in self._sides):
            raise ValueError(f"divergence_region = {region!r} needs wall faces (the wing), and "
                             "this grid's boundaries have none; use 'global'")

    def _test_weight_key(self) -> str | None:
        """The key of the cell weight the settings' test needs in the
        residual's pass (``"span"``, ``"near:<distance>"``), None for none."""
        st = self.settings
        if st.divergence_region != "global":
            return self._region_key()
        return "span" if st.convergence == "span" else None

    def _region_key(self) -> str:
        """The weight key of the settings' ``divergence_region`` (not
        ``"global"``)."""
        st = self.settings
        return f"near:{st.divergence_distance!r}" if st.divergence_region == "near" else "span"

    def _weight(self, key: str) -> tuple[Array, float]:
        """The cell weight (ni, nj, nk) of ``key`` and its weighted volume,
        made on first use (the grid is rigid in the wing frame)."""
        if key not in self._weights:
            w = self.span_weight() if key == "span" else self.near_weight(
                float(key.split(":", 1)[1]))
            self._weights[key] = (w, float((w * self._vol).sum()))
        return self._weights[key]

    def span_weight(self) -> Array:
        """The cell weight of the ``"span"`` convergence test (ni, nj, nk):
        1 in the span sections that hold wall faces on the imin side (the
        cells k_wall[0] <= k < k_wall[1] of the O-H grid), 0 in the cut
        sections beyond them; all ones without such a side."""
        w = np.zeros(self.shape)
        if self._sides[0].has_wall:
            w[:, :, self._span_k] = 1.0
        else:
            w[...] = 1.0
        return w

    def near_weight(self, distance: float) -> Array:
        """The cell weight of ``divergence_region = "near"`` (ni, nj, nk): 1
        where the cell centroid lies within ``distance`` of the nearest
        wall face centre (every wall side of the grid), 0 elsewhere."""
        from scipy.spatial import cKDTree

        walls = []
        faces = (self.metrics.xi, self.metrics.xj, self.metrics.xk)
        for s in self._sides:
            if s.has_wall:
                xf = np.take(faces[s.axis], -1 if s.hi else 0, axis=s.axis)
                walls.append(xf[s.codes == kn.WALL])
        if not walls:
            raise ValueError("divergence_region = 'near' needs wall faces")
        xc = self.metrics.xc
        d = cKDTree(np.concatenate(walls)).query(xc.reshape(-1, 3))[0]
        return (d.reshape(xc.shape[:3]) <= distance).astype(np.float64)

    def span_residual(self) -> float:
        """The residual norm of the work array (R* of the last
        :meth:`residual`) over the span cells (:meth:`span_weight`):
        (Σ_span vol |r|² / Σ_span vol)^½, r = R*/vol, continuity row over β.
        From the residual's own pass when that computed it (the settings'
        test uses it), else by a pass over the work array."""
        _, vol = self._weight("span")
        if self._fresh_weight == "span":
            return math.sqrt(self._wsq_partial.sum() / vol)
        self._weighted_pass("span")
        return math.sqrt(self._span_partial.sum() / vol)

    def region_divergence(self) -> float:
        """The L2 ∇·u of the work array over the cells of the settings'
        ``divergence_region`` (``"span"``: :meth:`span_weight`, ``"near"``:
        :meth:`near_weight`), (Σ vol w (∇·u)² / Σ vol w)^½, ∇·u =
        R*_p/(β vol); as :meth:`span_residual`, from the residual's pass
        when that computed it."""
        key = self._region_key()
        _, vol = self._weight(key)
        if self._fresh_weight == key:
            return math.sqrt(self._wdivsq_partial.sum() / vol)
        self._weighted_pass(key)
        return math.sqrt(self._span_divsq_partial.sum() / vol)

    def _weighted_pass(self, key: str) -> None:
        """Both restricted norms' per-slab sums of the work array with the
        weight ``key``, by a pass."""
        kn.weighted_residual_norm(self._res, self._vol, self._weight(key)[0],
                                  self.settings.beta_tau, self._span_partial,
                                  self._span_divsq_partial)

    def iterate_loads(self) -> Array:
        """Force and moment (6,) on the wall faces of the current iterate,
        as :meth:`loads` gives them, from the ghosts and gradients of the
        last :meth:`residual` evaluation (inside :meth:`step`: the iterate
        of the sub-iteration; no frame change)."""
        out = np.zeros(6)
        for s in self._sides:
            if s.has_wall:
                kn.wall_loads(self._q, self._grad, self._xcg, s.axis, s.hi, s.codes, s.sface,
                              s.xf, self.nu, out)
        return out

    # ------------------------------------------------------------------ state
    def set_flow(self, p: npt.ArrayLike, u: npt.ArrayLike, u_prev: npt.ArrayLike | None = None,
                 t: float | None = None) -> None:
        """Set the current flow (cell values p (ni, nj, nk), u (ni, nj, nk, 3))
        and the previous time level's velocity (default: the same)."""
        P = kn.PAD
        q = self._q[P:-P, P:-P, P:-P]
        q[..., 0] = p
        q[..., 1:] = u
        self._qprev[...] = q
        if u_prev is not None:
            self._qprev[..., 1:] = u_prev
        if t is not None:
            self.t = float(t)
        self._frame_time = None
        self._line_stale = True

    def state(self) -> dict[str, Any]:
        """Everything for an exact restart: both time levels, t, step count."""
        P = kn.PAD
        return {"q": self._q[P:-P, P:-P, P:-P].copy(), "q_prev": self._qprev.copy(),
                "t": self.t, "step": self.step_count,
                "drop_reference": np.array(self._first_norms, dtype=np.float64).reshape(-1, 3)}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state`; the following steps reproduce the
        un-restarted run bit for bit (with ``line_factor_steps`` n > 1:
        from a step whose count is a multiple of n)."""
        P = kn.PAD
        q = np.asarray(state["q"], dtype=np.float64)
        qp = np.asarray(state["q_prev"], dtype=np.float64)
        if q.shape != self._qprev.shape or qp.shape != self._qprev.shape:
            raise ValueError(f"state has shape {q.shape}, the grid needs {self._qprev.shape}")
        self._q[P:-P, P:-P, P:-P] = q
        self._qprev[...] = qp
        self.t = float(state["t"])
        self.step_count = int(state["step"])
        self._first_norms = [tuple(float(x) for x in row)
                             for row in np.asarray(state.get("drop_reference", ())).reshape(-1, 3)]
        self._frame_time = None
        self._line_stale = True

    def fields(self) -> dict[str, Array]:
        """Cell-centred ``p`` (ni, nj, nk), ``u`` (ni, nj, nk, 3) and the
        cell centroids ``xc`` (copies, no ghosts)."""
        P = kn.PAD
        q = self._q[P:-P, P:-P, P:-P]
        return {"p": q[..., 0].copy(), "u": q[..., 1:].copy(), "xc": self.metrics.xc.copy()}

    def check_finite(self) -> None:
        """Raise :class:`SolverDivergence` naming the step, cell and variable
        of the first non-finite value."""
        i, j, k, c = kn.first_nonfinite(self._q)
        if i >= 0:
            raise SolverDivergence(
                f"flow solution diverged at step {self.step_count} (t = {self.t:.6g}): "
                f"{_VARIABLES[c]} is not finite in cell (i, j, k) = ({i}, {j}, {k})")

    # ------------------------------------------------------------------ numerics
    @property
    def threads(self) -> int:
        """Numba threads the kernels run on (:func:`flapcfd.threads.resolve`
        of ``settings.threads``)."""
        return resolve_threads(self.settings.threads, self._res.size // 4)

    def _threads(self) -> contextlib.AbstractContextManager[None]:
        """Run on :attr:`threads` numba threads, restoring the count after."""
        return using_threads(self.threads)

    def motion_changed(self) -> None:
        """Forget the frame state computed for the current time: the motion
        was changed at this time (a free body released), so the next
        evaluation recomputes the grid fluxes and boundary values (on the
        FAS coarse levels too)."""
        self._frame_time = None
        for mg in self._mg.values():
            for c in mg.levels[1:]:
                c._frame_time = None

    def _set_frame(self, t: float) -> None:
        """Frame motion, grid fluxes, Dirichlet ghosts and sources at time t."""
        if self._frame_time == t:
            return
        fs = self.motion.frame(t)
        for dst, name in ((self._V, "V"), (self._Om, "Omega"), (self._dV, "dV"),
                          (self._dOm, "dOmega")):
            dst[:] = np.asarray(getattr(fs, name), dtype=np.float64).reshape(3)
        for W, S, M in zip(self._W, self._S, self._M):
            W[...] = S @ self._V + M @ self._Om
        P = kn.PAD
        for side in self._sides:
            if side.has_dirichlet:
                n = self.shape[side.axis]
                for layer in (0, 1):
                    g = n + P + layer if side.hi else P - 1 - layer
                    sel = [slice(P, -P)] * 3
                    sel[side.axis] = g
                    side.dval[layer] = self._dirichlet(t, self._xcg[tuple(sel)])
        if self._source is not None:
            s = np.asarray(self._source(t, self.metrics.xc), dtype=np.float64)
            self._src[...] = s * self._vol[..., None]
            self._src[..., 0] *= self.settings.beta_tau
        self._frame_time = t

    def _boundaries_and_gradients(self, rows: int = 0) -> None:
        """Ghosts, cell gradients (of the i rows < ``rows``, 0: all) and wall
        pressure for the current iterate."""
        st = self.settings
        q, g = self._q, self._grad
        for s in self._sides:
            kn.fill_ghosts(q, s.axis, s.hi, s.codes, s.nrm, s.xf, s.dval, self._V, self._Om,
                           self._qinf, st.beta)
        kn.cell_gradients(q, *self._S, self._vol, g, rows or self.shape[0])
        for s in self._sides:
            kn.fill_ghost_gradients(g, s.axis, s.hi, s.codes)
        for s in self._sides:
            if s.has_wall:
                kn.wall_pressure(q, g, self._xcg, *self._G, self._vol, s.axis, s.hi, s.codes,
                                 s.nrm, s.xf, self._V, self._Om, self._dV, self._dOm, self.nu,
                                 int(st.wall_viscous_pressure))

    def _omega_sections(self) -> Array:
        """The ω of the sweeps' face coefficients per k section (nk,):
        ``omega_span`` in the span sections (wall faces on the imin side)
        where it is set, ``omega`` elsewhere."""
        st = self.settings
        om = np.full(self.shape[2], float(st.omega))
        if st.omega_span:
            om[self._span_k] = st.omega_span
        return om

    def residual(self, rows: int = 0, coefficients: bool = True) -> tuple[float, float]:
        """Evaluate R* of the current iterate into the work array; returns
        (L2 norm of the residual per unit volume, max|∇·u|, L2 norm of ∇·u).
        The frame state must have been set.  ``rows`` > 0: only the cells of
        the i rows < ``rows`` are evaluated, the others keep their R*, the
        diagonal and their slabs' norms (exact where the iterate has not
        changed since in the rows ≥ ``rows`` − 2: the residual's stencil
        reaches two cells).  ``coefficients`` false: the sweeps' face
        coefficients and diagonal are not made (they keep an earlier
        iterate's), for a residual no sweep follows (the restriction's)."""
        st = self.settings
        rows = rows or self.shape[0]
        self._boundaries_and_gradients(rows)
        q, g, (Gi, Gj, Gk) = self._q, self._grad, self._G
        (Si, Sj, Sk), (Wi, Wj, Wk), (li, lj, lk) = self._S, self._W, self._lam
        muscl = 1.0 if st.muscl else 0.0
        c = [s.codes for s in self._sides]
        om = self._omega_sections()
        bt = st.beta_tau
        kn.add_jk_fluxes(q, g, Gj, Gk, Sj, Wj, Sk, Wk, self._res, lj, lk, st.beta, bt, self.nu,
                         om, muscl, c[2], c[3], c[4], c[5], rows, coefficients)
        kn.add_i_fluxes(q, g, Gi, Si, Wi, self._res, li, st.beta, bt, self.nu, om, muscl,
                        c[0], c[1], rows, coefficients)
        rdt = 0.0 if self.steady else 1.0 / self.dt
        key = self._test_weight_key()
        w = self._weight(key)[0] if key is not None else self._no_weight
        kn.add_sources(q, self._qn, self._qnm1, self._vol, self._src, self._has_src,
                       self._Om, rdt, li, lj, lk, 1.0 / st.cfl, bt, self._res, self._diag,
                       self._sq_partial, self._div_partial, self._divsq_partial, w,
                       key is not None, self._wsq_partial, self._wdivsq_partial, rows,
                       coefficients)
        self._fresh_weight = key
        return (math.sqrt(self._sq_partial.sum() / self._vol_total),
                float(self._div_partial.max()),
                math.sqrt(self._divsq_partial.sum() / self._vol_total))

    def _enable_forcing(self) -> None:
        """Give the cell-integrated source slot a full array (zeros) for a
        forcing set from outside (the FAS coarse levels); it stays
        subtracted from R* until ``_has_src`` is cleared."""
        if self._src.shape[:3] != self.shape:
            self._src = np.zeros(self.shape + (4,))
        self._has_src = True

    def multigrid(self) -> Any:
        """The FAS levels (:class:`flapcfd.solver.multigrid.Multigrid`) of
        the settings' ``multigrid_levels``, made on first use (None with
        multigrid off)."""
        n = self.settings.multigrid_levels
        if n < 2:
            return None
        if n not in self._mg:
            self._mg[n] = Multigrid(self, n)
        return self._mg[n]

    def spatial_residual(self, t: float | None = None) -> Array:
        """The spatial operator R(q) (face fluxes, frame term and any given
        source; no time derivative) of the current flow at time t (default
        the current time), per cell (ni, nj, nk, 4): vol dq/dt = −R."""
        self._set_frame(self.t if t is None else float(t))
        steady = self.steady
        self.steady = True  # drop the BDF2 term for this evaluation
        try:
            with self._threads():
                self.residual()
        finally:
            self.steady = steady
        return self._res.copy()

    def _blocks(self, invert: bool) -> tuple[npt.NDArray[np.int32], Array]:
        """(wslot, blocks) of the cells with a block diagonal for the
        current iterate (the wall cells, with implicit_wall): inverted for
        the LU-SGS sweeps (``invert``) with the compact difference's own
        viscous coefficient 2(d·S)/|d|², as they are for the i lines with
        the normal-distance estimate 2|S|²/(d·S) (the same on an orthogonal
        cell, larger on a skewed one).  On a skewed wall cell the compact
        difference is only part of the viscous flux's dependence on the
        cell (the rest goes through the cell gradients), and with its own
        coefficient the exact line solves diverged on the paper grid
        (docs/solver.md, "Why the i lines diverged on the paper grid")."""
        st = self.settings
        if st.implicit_wall or not self._nwall_cells:
            if self._nwall_cells:
                if invert:
                    kn.wall_block_diagonal(self._q, self._diag, *self._lam, *self._S, *self._W,
                                           self._slot_cell, self._wf_slot, self._wf_face,
                                           self._wf_ds, st.beta_tau, self.nu, self._dblk,
                                           self._dblk_work)
                else:
                    kn.wall_block_matrix(self._q, self._diag, *self._lam, *self._S, *self._W,
                                         self._slot_cell, self._wf_slot, self._wf_face,
                                         self._wf_dn, st.beta_tau, self.nu, self._dblk)
            return self._wslot, self._dblk
        if self._no_slot is None:
            self._no_slot = np.full(self.shape, -1, dtype=np.int32)
        return self._no_slot, self._dblk

    def _line_sweep(self, update: bool = True, rhs: Array | None = None, rows: int = 0) -> None:
        """Δq from one i-line symmetric Gauss–Seidel pass (relaxation "iline");
        ``rows`` > 0: on the i rows < ``rows`` only, the lines cut there
        (Δq = 0 beyond)."""
        st = self.settings
        if self._line_work is None:
            ni, nj, nk = self.shape
            self._line_minv = np.zeros((nj, ni, nk, 4, 4))
            self._line_c = np.zeros((nj, ni, nk, 4, 4))
            self._line_work = (np.zeros((nj, 4, 4)), np.zeros((nj, 4, 4)), np.zeros((nj, 4, 8)))
            self._line_forward = np.zeros((nj, ni, nk, 4))
            self._line_rhs = np.zeros((nj, ni, nk, 4))
            self._line_age = -1
        if self._line_age < 0 or 0 < st.line_refactor <= self._line_age or self._line_eager:
            wslot, dblk = self._blocks(invert=False)
            kn.iline_factor(self._q, self._diag, wslot, dblk, self._S[0], self._W[0],
                            self._lam[0], st.beta_tau, self._line_minv, self._line_c,
                            *self._line_work)
            self._line_age = 0
        self._line_age += 1
        kn.iline_sweeps(self._q, self._res if rhs is None else rhs, self._line_minv,
                        self._line_c, self._sides[0].codes, int(st.implicit_cut),
                        self._j_periodic * int(st.implicit_cut), *self._S, *self._W, *self._lam,
                        st.beta_tau, self._dq, self._line_forward, self._line_rhs,
                        numba.get_num_threads(), rows or self.shape[0])
        if st.sheet_lines:
            self._sheet_relax(rhs)
        if update:
            kn.apply_update(self._q, self._dq, rows or self.shape[0])

    def _sweep(self, update: bool = True, rhs: Array | None = None, rows: int = 0) -> None:
        """Δq of one sweep (relaxation "lusgs" or "iline", or the
        preconditioner of "gmres") for the residual ``rhs`` (default the
        current R*); q += Δq if ``update``.  ``rows`` > 0 (the i lines
        only): the i rows < ``rows`` alone."""
        st = self.settings
        if st.relaxation == "iline" or (st.relaxation == "gmres"
                                        and st.preconditioner == "iline"):
            self._line_sweep(update, rhs, rows)
            return
        wslot, dblk = self._blocks(invert=True)
        SWEEPS[st.sweep](self._q, self._res if rhs is None else rhs, self._diag, wslot, dblk,
                         self._sides[0].codes,
                         int(st.implicit_cut), self._j_periodic * int(st.implicit_cut), *self._S,
                         *self._W, *self._lam, st.beta_tau, self._dq)
        if st.sheet_lines:
            self._sheet_relax(rhs)
        if update:
            kn.apply_update(self._q, self._dq, self.shape[0])

    def _sheet_relax(self, rhs: Array | None) -> None:
        """The j-line pass of ``sheet_lines`` on the current Δq."""
        st = self.settings
        if getattr(self, "_sheet_work", None) is None:
            codes = self._sides[0].codes
            ks = np.nonzero((codes == kn.CUT).all(axis=0))[0].astype(np.int64)
            nj, ns = self.shape[1], max(len(ks), 1)
            self._sheet_k = ks
            self._sheet_work = (np.zeros((ns, nj, 4, 4)), np.zeros((ns, nj, 4, 4)),
                                np.zeros((ns, nj, 4, 4)), np.zeros((ns, nj, 4, 4)),
                                np.zeros((ns, nj, 4)), np.zeros((ns, 4, 4)),
                                np.zeros((ns, 4, 4)), np.zeros((ns, 4, 8)))
        if not len(self._sheet_k):
            return
        kn.jline_sheet_relax(self._q, self._res if rhs is None else rhs, self._diag,
                             self._sheet_k, self._sides[0].codes, int(st.implicit_cut),
                             *self._S, *self._W, *self._lam, st.beta_tau, self._dq,
                             *self._sheet_work, st.sheet_rows)

    def _precondition(self, v: Array) -> Array:
        """P⁻¹ v: one sweep on the right-hand side v (cells, 4), i.e. the
        Δq that the sweep gives for the residual −v (a view of the work
        array, valid until the next sweep)."""
        P = kn.PAD
        self._sweep(update=False, rhs=np.ascontiguousarray(-v))
        return self._dq[P:-P, P:-P, P:-P]

    def _newton_krylov_update(self, budget: int) -> int:
        """One Newton update δq from GMRES(k ≤ min(krylov_dim, budget)) on
        J δq = −R* (the residual of the current iterate in the work array),
        right-preconditioned, in the norm of the convergence test; returns
        the number of GMRES iterations done."""
        st = self.settings
        P = kn.PAD
        qi = self._q[P:-P, P:-P, P:-P]
        m = max(1, min(st.krylov_dim, budget))
        n = self._res.size
        ws = getattr(self, "_gm_work", None)
        if ws is None or ws[0].shape[0] < st.krylov_dim + 1:
            # weights of the convergence norm: r/vol, continuity over β
            wsq = np.empty(self._res.shape)
            wsq[...] = 1.0 / np.sqrt(self._vol)[..., None]
            wsq[..., 0] /= st.beta_tau
            ws = (np.empty((st.krylov_dim + 1, n)), np.empty((st.krylov_dim, n)), wsq,
                  np.empty(self._res.shape), np.empty(self._diag.shape),
                  [np.empty(a.shape) for a in self._lam], np.empty(qi.shape), st.beta_tau)
            self._gm_work = ws
        V, Z, wsq, R0, diag0, lam0, q0, wbeta = ws
        if wbeta != st.beta_tau:
            wsq[...] = 1.0 / np.sqrt(self._vol)[..., None]
            wsq[..., 0] /= st.beta_tau
            self._gm_work = ws = ws[:-1] + (st.beta_tau,)
        R0[...] = self._res
        diag0[...] = self._diag
        for a, a0 in zip(self._lam, lam0):
            a0[...] = a
        q0[...] = qi
        wflat = wsq.reshape(-1)
        b = -(wflat * R0.reshape(-1))
        bnorm = float(np.linalg.norm(b))
        if bnorm == 0.0:
            return 0
        H = np.zeros((m + 1, m))
        np.multiply(b, 1.0 / bnorm, out=V[0])
        qscale = 1.0 + float(np.sqrt(np.mean(q0 * q0)))
        g = np.zeros(m + 1)
        g[0] = bnorm
        k = 0
        for j in range(m):
            # z = P⁻¹ S⁻¹ v_j, with the base iterate's diagonal and λ
            self._diag[...] = diag0
            for a, a0 in zip(self._lam, lam0):
                a[...] = a0
            z = self._precondition((V[j] / wflat).reshape(R0.shape))
            Z[j] = z.reshape(-1)
            zn = float(np.sqrt(np.mean(Z[j] * Z[j])))
            eps = 1e-7 * qscale / zn if zn > 0 else 1e-7
            np.multiply(z, eps, out=qi)
            qi += q0
            self.residual()
            w = self._res.reshape(-1) - R0.reshape(-1)
            w *= wflat / eps
            # classical Gram–Schmidt (BLAS-2), a second pass only where the
            # first cancelled (DGKS criterion)
            Vj = V[:j + 1]
            wn0 = float(np.linalg.norm(w))
            h = Vj @ w
            w -= h @ Vj
            wn = float(np.linalg.norm(w))
            if wn < 0.7071 * wn0:
                h2 = Vj @ w
                w -= h2 @ Vj
                h += h2
                wn = float(np.linalg.norm(w))
            H[:j + 1, j] = h
            H[j + 1, j] = wn
            k = j + 1
            y, *_ = np.linalg.lstsq(H[:k + 1, :k], g[:k + 1], rcond=None)
            est = float(np.linalg.norm(g[:k + 1] - H[:k + 1, :k] @ y))
            if H[j + 1, j] == 0.0 or est <= st.krylov_tol * bnorm:
                break
            np.multiply(w, 1.0 / H[j + 1, j], out=V[j + 1])
        y, *_ = np.linalg.lstsq(H[:k + 1, :k], g[:k + 1], rcond=None)
        qi[...] = q0 + (y @ Z[:k]).reshape(q0.shape)
        return k

    def _drop_reference(self, res0: float, d0: float, rs0: float) -> tuple[float, float, float]:
        """The references of the relative tests for a step whose first
        residual, ∇·u and span residual are ``res0``, ``d0``, ``rs0``: these
        themselves, or with ``drop_reference_steps`` = N the largest of them
        and the last N steps' first values (which this step's join)."""
        n = self.settings.drop_reference_steps
        if n == 0:
            return res0, d0, rs0
        ref = tuple(max([v, *(row[c] for row in self._first_norms)])
                    for c, v in enumerate((res0, d0, rs0)))
        self._first_norms = [*self._first_norms, (res0, d0, rs0)][-n:]
        return ref  # type: ignore[return-value]

    def _sweep_rows(self, res: float, target: float) -> int:
        """The rows a fine sweep after the cycles updates (0: all) under
        ``sweep_region``, for a step whose residual is ``res`` and its target
        ``target`` (the norms of the last :meth:`residual`): the near rows
        only while the residual test holds (the two rows beyond them are
        evaluated, never relaxed: on medium the residual rose there above
        its target and the step stalled)."""
        if self.settings.sweep_region == "all":
            return 0
        key = self._region_key()
        if key not in self._region_rows:
            last = int(np.nonzero(self._weight(key)[0].any(axis=(1, 2)))[0].max())
            self._region_rows[key] = last + 1 + SWEEP_MARGIN
        rows = self._region_rows[key]
        if rows + 2 >= self.shape[0]:
            return 0
        frozen = math.sqrt(self._sq_partial[rows + 2:].sum() / self._vol_total)
        return rows if frozen <= 0.5 * target and res <= target else 0

    def _refactor_lines(self, mg: Any, eager: bool, now: bool) -> None:
        """Have every level factor its line operators at every sweep
        (``eager``) or as ``line_refactor`` says, and anew at the next sweep
        (``now``)."""
        for s in (self, *(mg.levels[1:] if mg is not None else ())):
            s._line_eager = eager
            if now:
                s._line_age = -1

    def step(self) -> StepInfo:
        """Advance one physical time step (sub-iterate to convergence or to
        ``max_subiterations``); a step that diverges with ω below 1 is done
        again from its start with ω = 1 (``StepInfo.redone``)."""
        st = self.settings
        P = kn.PAD
        t_new = self.t if self.steady else self.t + self.dt
        self._set_frame(t_new)
        self._qnm1[...] = self._qprev
        self._qn[...] = self._q[P:-P, P:-P, P:-P]
        low_omega = min(st.omega, st.omega_span or 1.0) < 1.0  # the i lines only (settings)
        first_norms = self._first_norms
        info, diverged = self._subiterate(t_new, low_omega)
        if diverged:
            self._line_stale = True  # factored with the omega below 1
            self._q[P:-P, P:-P, P:-P] = self._qn
            self._first_norms = first_norms
            self.settings = dataclasses.replace(st, omega=1.0, omega_span=0.0)
            try:
                info, _ = self._subiterate(t_new, False)
            finally:
                self.settings = st
            info = dataclasses.replace(info, redone=True)
            self._line_stale = True  # factored with omega 1
        self._qprev[...] = self._qn
        self.t = t_new
        self.step_count += 1
        self.check_finite()
        return info

    def _subiterate(self, t_new: float, watch: bool) -> tuple[StepInfo, bool]:
        """The sub-iterations of the step to ``t_new`` from the current
        iterate; with ``watch``, stopped as soon as the residual rises above
        :data:`DIVERGED_ABOVE` times its smallest value (or is not finite).
        Returns the step's StepInfo (step and time as after the step) and
        whether it was stopped so."""
        st = self.settings
        res0 = div0 = res = div = dl0 = dl = rs0 = res_last = 0.0
        res_min = math.inf
        ds0 = ds = math.nan
        n_sub = 0
        converged = diverged = False
        use_l2 = st.divergence_norm == "l2"
        div_region = st.divergence_region != "global"
        test = st.convergence
        drop, ddrop = st.residual_drop, st.div_drop
        loads_prev: Array | None = None
        calm = 0  # consecutive sub-iterations with the loads within tolerance
        rows = 0  # the rows the last sweep updated (0: all)
        mg = self.multigrid()
        from_rest = self.step_count < REST_STEPS
        self._refactor_lines(mg, from_rest and st.relaxation == "iline",
                             from_rest or self._line_stale
                             or self.step_count % st.line_factor_steps == 0)
        self._line_stale = False
        with self._threads():
            if mg is not None:
                mg.start_step(t_new)
            for m in range(st.max_subiterations + 1):
                res, div, dl = self.residual(rows and rows + 2)  # _sweep_rows: rows + 2 < ni
                if self.sub_history is not None:
                    self.sub_history.append((res, dl))
                if self.sub_monitor is not None:
                    self.sub_monitor(self)
                if div_region:
                    ds = self.region_divergence()
                if m == 0:
                    res0, div0, dl0, ds0 = res, div, dl, ds
                if div_region:
                    d, d0 = ds, ds0
                else:
                    d, d0 = (dl, dl0) if use_l2 else (div, div0)
                if test == "span":
                    rs = self.span_residual()
                    if m == 0:
                        rs0 = rs
                if m == 0:
                    ref = self._drop_reference(res0, d0, rs0)
                div_ok = d <= ddrop * ref[1] or d == 0.0
                converged = (res <= drop * ref[0] or res == 0.0) and div_ok
                if test == "span":
                    converged = (rs <= drop * ref[2] or rs == 0.0) and div_ok
                elif test == "loads":
                    loads = self.iterate_loads()
                    if loads_prev is not None:
                        calm = calm + 1 if _loads_within(loads, loads_prev,
                                                         st.loads_tolerance) else 0
                    loads_prev = loads
                    converged = converged or (calm >= st.loads_window and div_ok)
                res_min = min(res_min, res)
                diverged = watch and not (res <= DIVERGED_ABOVE * res_min)
                if (converged or diverged or n_sub >= st.max_subiterations
                        or not math.isfinite(res)):
                    break
                if st.relaxation == "iline" and m > 0:  # has the flow moved away from it?
                    far = res > REFACTOR_ABOVE * res0
                    self._refactor_lines(mg, from_rest and far, far or res > res_last)
                res_last = res
                if st.relaxation == "gmres":
                    n_sub += self._newton_krylov_update(st.max_subiterations - n_sub)
                    continue
                if mg is not None and (st.mg_cycles == 0 or m < st.mg_cycles or from_rest):
                    mg.cycle()
                    n_sub += 1
                    continue
                rows = self._sweep_rows(res, drop * ref[0])
                self._sweep(rows=rows)
                n_sub += 1
        info = StepInfo(t=t_new, step=self.step_count + 1, n_sub=n_sub, res0=res0, res=res,
                        div0=div0, div=div, converged=bool(converged), div_l2_0=dl0,
                        div_l2=dl, div_region_0=ds0, div_region=ds)
        return info, diverged

    def loads(self) -> tuple[Array, Array]:
        """Force and moment about the wing-frame origin (the hinge) that the
        fluid exerts on the wall faces, wing-frame components, CFD units
        (force ρU²c̄², moment ρU²c̄³): pressure and viscous stresses."""
        self._set_frame(self.t)
        with self._threads():
            self._boundaries_and_gradients()
        out = np.zeros(6)
        for s in self._sides:
            if s.has_wall:
                kn.wall_loads(self._q, self._grad, self._xcg, s.axis, s.hi, s.codes, s.sface,
                              s.xf, self.nu, out)
        return out[:3].copy(), out[3:].copy()
