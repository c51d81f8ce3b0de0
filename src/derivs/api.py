"""The Python interface for notebooks and scripts: everything a study needs
in a few names (``from derivs import ...``).

    from derivs import load_case, run_study, analyze, load_derivative_set

    study = run_study("cases/hoverfly.toml", aero="quasi-steady", out="qs.h5")
    print(study.equilibrium.point.describe(), study.analysis.modes[0].eigenvalue)
    published = analyze(load_derivative_set("cases/hoverfly-published-derivatives.toml"))

:func:`run_study` is ``derivs run`` as a function: the same pipeline, the
same results file, serial (for MPI use the command line).  The objects it
returns are the library's own (:class:`~derivs.pipeline.PipelineResult`
holding the :class:`~derivs.trim.Equilibrium`, the series, the
:class:`~derivs.derivset.DerivativeSet` and the
:class:`~derivs.linear.LinearAnalysis`).  ``docs/python-api.md`` walks
through a whole study.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from derivs.aero import AERO_MODELS, make_model
from derivs.case import DerivsCase, load_derivs_case
from derivs.derivset import DerivativeSet
from derivs.linear import AnalysisSettings, LinearAnalysis, analyze
from derivs.linear_report import format_report, write_figures
from derivs.pipeline import PipelineResult, default_output, run_pipeline, with_level
from derivs.problem import EvalPoint
from derivs.resultsfile import load_derivative_set

__all__ = [
    "load_case",
    "run_study",
    "analyze",
    "load_derivative_set",
    "format_report",
    "write_figures",
    "AERO_MODELS",
    "AnalysisSettings",
    "DerivativeSet",
    "DerivsCase",
    "EvalPoint",
    "LinearAnalysis",
    "PipelineResult",
]


def load_case(path: str | Path) -> DerivsCase:
    """A case file, validated with its ``[trim]``, ``[series]`` and
    ``[analysis]`` tables (errors name the file and the key)."""
    return load_derivs_case(path)


def run_study(case: str | Path | DerivsCase, aero: str = "quasi-steady", *,
              level: str | None = None, out: str | Path | None = None,
              log: Callable[[str], None] | None = None) -> PipelineResult:
    """Trim, series, derivatives and linear analysis of a case, as
    ``derivs run CASE --aero AERO [--level L] --out OUT``.

    Parameters
    ----------
    case
        A case file or a loaded :class:`~derivs.case.DerivsCase`.
    aero
        The aerodynamic model, a key of :data:`derivs.aero.AERO_MODELS`:
        ``"quasi-steady"`` (seconds), ``"cfd"`` (hours on a real grid) or
        ``"analytic"`` (the test stand-in).
    level
        Grid level of the CFD; default the case's ``[cfd] level``.
    out
        Results file; default ``results/<case>-<model>[-<level>].h5``.  A file
        holding finished runs of the same model and settings is resumed.
    log
        Receives the progress lines; default: none.

    Returns
    -------
    PipelineResult
        The equilibrium, series, derivatives and analysis; ``out`` holds them
        too (``docs/hdf5-schema.md``).
    """
    dcase = case if isinstance(case, DerivsCase) else load_derivs_case(case)
    dcase = with_level(dcase, level)
    out = Path(out) if out is not None else default_output(dcase.name, aero, level)
    model = make_model(aero, dcase.case, level, out.with_suffix(".runs"))
    result = run_pipeline(dcase, model, out, log=log or (lambda line: None))
    assert result is not None  # serial: this process is rank 0
    return result
