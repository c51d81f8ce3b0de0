"""The O-H grid around the wing: grid levels and generation
(:mod:`~flapcfd.mesh.grid`), exact face vectors, moments and volumes
(:mod:`~flapcfd.mesh.metrics`), the quality report and grid figures.

Floor: may import :mod:`flapcfd.config`, :mod:`flapcfd.case`,
:mod:`flapcfd.wing` (the wing's shape) and :mod:`flapcfd.kernels` (the
trajectory tracer); never the solver or the files.
"""
