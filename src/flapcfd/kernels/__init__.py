"""Numba kernels of the flow solver: arrays and scalars in, arrays out.

Layout and conventions are described in :mod:`flapcfd.kernels.flux`; the
modules are

* :mod:`~flapcfd.kernels.flux` — reconstruction, flux-difference splitting,
  viscous face fluxes, the face loops;
* :mod:`~flapcfd.kernels.gradients` — Green–Gauss cell gradients, ∇·u;
* :mod:`~flapcfd.kernels.boundary` — ghost cells per boundary kind
  (codes in :mod:`~flapcfd.kernels.codes`), wall pressure, wall loads;
* :mod:`~flapcfd.kernels.sources` — frame term, BDF2 term, given sources,
  LU-SGS diagonal, residual norm (and a weighted one);
* :mod:`~flapcfd.kernels.lusgs` — the LU-SGS sweeps, the wall cells'
  block diagonal and the update;
* :mod:`~flapcfd.kernels.lines` — line-implicit (i-line) symmetric
  Gauss–Seidel sweeps, block-tridiagonal solves, the j-line relaxation of
  the cut sheets;
* :mod:`~flapcfd.kernels.multigrid` — restriction and prolongation of the
  FAS multigrid in pseudo time;
* :mod:`~flapcfd.kernels.tracing` — the grid generator's trajectory tracer.

Every kernel is decorated with :data:`flapcfd.kernels._jit.kernel`, numba's
``njit(cache=True, fastmath={"contract"})``: fused multiply-adds allowed, no
other fastmath freedom (no reassociation; NaN and infinity keep their IEEE
meaning).  Helpers called per face or per cell are ``inline="always"`` so
that numba's reference-count pruning sees through them (``docs/solver.md``,
*Performance*).
"""

from .boundary import (
    cell_laplacian, fill_ghost_gradients, fill_ghosts, first_nonfinite, wall_loads, wall_pressure,
)
from .codes import CUT, DIRICHLET, FARFIELD, KIND_CODES, PERIODIC, WALL
from .flux import (
    PAD, ac_abs_times, ac_eigenvalues, ac_jac_times, ac_outgoing_times, add_i_fluxes,
    add_jk_fluxes, face_flux, face_geometry, face_visc, wall_flux,
)
from .gradients import cell_gradients
from .lines import block_tridiag_solve, iline_factor, iline_sweeps, jline_sheet_relax
from .lusgs import (
    apply_update, lusgs_sweeps, lusgs_sweeps_kblocks,
    wall_block_diagonal, wall_block_matrix,
)
from .multigrid import fas_forcing, prolong_correction, restrict_mean
from .sources import add_sources, weighted_residual_norm

__all__ = [
    "CUT", "DIRICHLET", "FARFIELD", "KIND_CODES", "PAD", "PERIODIC", "WALL",
    "ac_abs_times", "ac_eigenvalues", "ac_jac_times", "ac_outgoing_times", "add_i_fluxes",
    "add_jk_fluxes", "add_sources", "apply_update", "block_tridiag_solve", "cell_gradients",
    "cell_laplacian", "face_flux", "face_geometry", "face_visc", "fas_forcing",
    "prolong_correction", "restrict_mean",
    "fill_ghost_gradients", "fill_ghosts", "first_nonfinite", "iline_factor",
    "iline_sweeps", "jline_sheet_relax", "lusgs_sweeps", "lusgs_sweeps_kblocks",
    "wall_block_diagonal", "wall_block_matrix", "wall_flux", "wall_loads", "wall_pressure",
    "weighted_residual_norm",
]
