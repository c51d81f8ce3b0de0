"""derivs: trim, series, stability and control derivatives and the linear
flight-dynamics analysis of a hovering flapping insect.

Uses ``flapcfd``'s solver only through the aerodynamic-model interface
(:mod:`derivs.aero`), so a quasi-steady model or an analytic stand-in can
take the CFD's place, and its results file only through
:mod:`derivs.resultsfile`.  The vocabulary every module shares is the leaf
:mod:`derivs.problem`; the rest builds on it floor by floor
(docs/architecture.md; checked by tests/test_architecture.py).

The Python interface of :mod:`derivs.api` is available from the package
itself, loaded on first use (so ``derivs --help`` stays quick)::

    from derivs import load_case, run_study, analyze, load_derivative_set
"""

from derivs._version import __version__

__all__ = ["__version__"]

_API = ("load_case", "run_study", "analyze", "load_derivative_set", "format_report",
        "write_figures", "AERO_MODELS", "AnalysisSettings", "DerivativeSet", "DerivsCase",
        "EvalPoint", "LinearAnalysis", "PipelineResult")


def __getattr__(name: str):
    """The names of :mod:`derivs.api`, imported when first asked for."""
    if name in _API:
        from derivs import api

        return getattr(api, name)
    raise AttributeError(f"module 'derivs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
