"""The wing and its motion, without any CFD: planform and section
(:mod:`~flapcfd.wing.geometry`), flapping and flip kinematics with the body
motion (:mod:`~flapcfd.wing.kinematics`), loads of both wings about the
centre of mass (:mod:`~flapcfd.wing.loads`) and the blade-element
quasi-steady model (:mod:`~flapcfd.wing.quasisteady`).

Floor: may import :mod:`flapcfd.config`, :mod:`flapcfd.case` and
:mod:`flapcfd.results`; never the mesh, the solver or the files.
"""
