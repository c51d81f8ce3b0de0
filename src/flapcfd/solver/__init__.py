"""The flow solver (:mod:`~flapcfd.solver.flow`: artificial compressibility,
dual time stepping, LU-SGS, boundary conditions, surface loads; its numba
kernels are :mod:`flapcfd.kernels`) and a CFD run as a user drives it
(:mod:`~flapcfd.solver.run`: cycles, histories, periodicity, checkpoints,
progress).

Floor: the top of the library below the command line; may import every
other part of :mod:`flapcfd`.
"""
