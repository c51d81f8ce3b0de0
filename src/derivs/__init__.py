"""derivs: trim, series, stability and control derivatives and the linear
flight-dynamics analysis of a hovering flapping insect.

Uses ``flapcfd``'s solver only through the aerodynamic-model interface
(:mod:`derivs.aero`), so a quasi-steady model or an analytic stand-in can
take the CFD's place, and its results file only through
:mod:`derivs.resultsfile`.  The vocabulary every module shares is the leaf
:mod:`derivs.problem`; the rest builds on it floor by floor
(docs/architecture.md; checked by tests/test_architecture.py).
"""

__version__ = "0.1.0"
