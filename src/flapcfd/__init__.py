"""flapcfd: incompressible Navier-Stokes on a body-fitted grid moving with a
flapping wing (artificial compressibility, dual time stepping).

Floors, imports running downwards only (docs/architecture.md; checked by
tests/test_architecture.py):

0. :mod:`~flapcfd.config`, :mod:`~flapcfd.case`, :mod:`~flapcfd.results`,
   :mod:`~flapcfd.threads`, :mod:`~flapcfd.convergence`, and
   :mod:`flapcfd.kernels` (numba kernels, nothing else of flapcfd);
1. :mod:`flapcfd.wing`: geometry, kinematics, loads, the quasi-steady model;
2. :mod:`flapcfd.mesh`: grid levels, generation, metrics, quality, figures;
3. :mod:`flapcfd.io`: run, grid and field files, provenance;
4. :mod:`flapcfd.solver`: the flow solver and the CFD run;
5. :mod:`flapcfd.cli`.

``flapcfd`` never imports ``derivs`` or the page writers of ``tools/``.
"""

__version__ = "0.1.0"
