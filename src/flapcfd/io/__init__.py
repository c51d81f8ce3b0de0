"""Files of flapcfd: run files (histories, cycle means, checkpoints), grid
files (HDF5, PLOT3D, an OpenFOAM polyMesh), flow-field files (XDMF) and the
provenance stamp they all carry.

Floor: may import :mod:`flapcfd.config`, :mod:`flapcfd.case`,
:mod:`flapcfd.results`, :mod:`flapcfd.wing` and :mod:`flapcfd.mesh` (for the
grid and planform it writes); never the solver.
"""
