"""The ``derivs`` tables of a case file: ``[trim]``, ``[series]`` and
``[analysis]`` (docs/method.md §8–§10).

``flapcfd`` passes these tables through unchecked; :func:`derivs_case`
validates them with the same schema mechanism (:mod:`flapcfd.config`), fills
in the defaults and turns them into settings objects with angles in radians.
Every table is optional.

Run as ``python -m derivs.case --doc > docs/case-files.md``, the module
writes the reference of every case-file table and key and of the
derivative-set format (:func:`case_files_doc`).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from flapcfd.case import CASE_SCHEMA, DERIVS_TABLES, Case, load_case
from flapcfd.config import ConfigError, Field, Table, schema_doc, validate

from derivs import derivset
from derivs.problem import VARIABLES
from derivs.trim import TRIM_START_NAMES, TrimSettings
from derivs.linear import AnalysisSettings
from derivs.problem import CONTROLS

__all__ = [
    "DERIVS_SCHEMA",
    "SERIES_KEYS",
    "SeriesSettings",
    "DerivsCase",
    "derivs_case",
    "load_derivs_case",
    "case_files_doc",
]

F = Field

#: Key of each varied quantity in ``[series]``, in :data:`derivs.problem.VARIABLES` order.
SERIES_KEYS = {
    "u": "u_plus",
    "w": "w_plus",
    "q": "q_plus",
    "Phi": "delta_Phi_deg",
    "alpha1": "delta_alpha1_deg",
    "phi_bar": "delta_phi_bar_deg",
    "alpha2": "delta_alpha2_deg",
}
_CONTROL_SERIES = [-4.0, -2.0, 2.0, 4.0]
_ANALYSIS_DEFAULTS = AnalysisSettings()


def _poles_rows(poles: tuple[complex, ...]) -> list[list[float]]:
    return [[p.real, p.imag] for p in poles]


DERIVS_SCHEMA: dict[str, Table] = {
    "trim": Table(
        "Equilibrium search (docs/method.md §8): Newton/Broyden on alpha_d, alpha_u, phi_bar until "
        "|X+|, |Z+ + W+| and |M+| are below the tolerance.",
        {
            "tolerance": F(
                "float", "largest accepted |X+|, |Z+ + W+|, |M+| at equilibrium", default=0.01,
                lo=0, lo_open=True,
            ),
            "max_iterations": F(
                "int", "give up after this many Newton/Broyden steps", default=10, lo=1
            ),
            "method": F(
                "str", "'broyden': finite-difference Jacobian once, then Broyden updates; "
                "'newton': a new finite-difference Jacobian every step", default="broyden",
                choices=("broyden", "newton"),
            ),
            "step_alpha1_deg": F(
                "float", "finite-difference step in delta alpha1 for the Jacobian",
                default=2.0, lo=0, hi=10, lo_open=True, unit="deg",
            ),
            "step_alpha2_deg": F(
                "float", "finite-difference step in delta alpha2 for the Jacobian",
                default=2.0, lo=0, hi=10, lo_open=True, unit="deg",
            ),
            "step_phi_bar_deg": F(
                "float", "finite-difference step in delta phi_bar for the Jacobian",
                default=2.0, lo=0, hi=10, lo_open=True, unit="deg",
            ),
            "max_step_deg": F(
                "float", "largest change of alpha1, alpha2 or phi_bar in one step (longer "
                "steps are shortened)", default=10.0, lo=0, hi=45, lo_open=True, unit="deg",
            ),
            "start": F(
                "str", "starting guess: 'case': the case's [kinematics] plus [controls]; "
                "'quasi-steady': the quasi-steady equilibrium of the same case "
                "(derivs.aero_qs, with its [quasi_steady] table). In a results file holding a "
                "finished trim asked for another path (start, method, steps or max_step_deg) "
                "the trim starts from that trim's stored run with the smallest residual "
                "instead (docs/pipeline.md)", default="case",
                choices=TRIM_START_NAMES,
            ),
        },
        optional=True,
    ),
    "series": Table(
        "Series about equilibrium (docs/method.md §9): the offsets of each varied quantity (the "
        "equilibrium itself is always included) and the order of the least-squares "
        "polynomial differentiated at equilibrium.",
        {
            "u_plus": F("floats", "offsets of the forward velocity du/U",
                        default=[-0.1, -0.05, 0.05, 0.1], lo=-0.5, hi=0.5, unit="U"),
            "w_plus": F("floats", "offsets of the downward velocity dw/U",
                        default=[-0.1, -0.05, 0.05, 0.1], lo=-0.5, hi=0.5, unit="U"),
            "q_plus": F(
                "floats", "offsets of the pitch rate q t_w; q+ = 0.4 moves the wing at r2 by "
                "about 0.1 U, like u+ = 0.1, and lifts M_q q+ clear of the periodicity "
                "tolerance", default=[-0.4, -0.2, 0.2, 0.4], lo=-2, hi=2, unit="1/t_w",
            ),
            "delta_Phi_deg": F("floats", "offsets of the stroke amplitude",
                               default=_CONTROL_SERIES, lo=-30, hi=30, unit="deg"),
            "delta_alpha1_deg": F("floats", "offsets of alpha1 (both angles of attack)",
                                  default=_CONTROL_SERIES, lo=-30, hi=30, unit="deg"),
            "delta_phi_bar_deg": F("floats", "offsets of the mean stroke angle",
                                   default=_CONTROL_SERIES, lo=-30, hi=30, unit="deg"),
            "delta_alpha2_deg": F("floats", "offsets of alpha2 (+ downstroke, - upstroke)",
                                  default=_CONTROL_SERIES, lo=-30, hi=30, unit="deg"),
            "fit_order": F(
                "int", "order of the polynomial fitted through each series (equilibrium "
                "included); each series needs at least this many offsets", default=2,
                lo=1, hi=5,
            ),
            "response_rtol": F(
                "float", "a series run (CFD) ends when its response, the limit of its per-beat "
                "means of X+, Z+, M+ minus the equilibrium's, is known to this fraction of "
                "itself (flapcfd.settling; docs/pipeline.md, 'When a run ends'), or at "
                "cfd.max_cycles", default=0.02, lo=0, hi=1, hi_open=True,
            ),
            "response_atol": F(
                "float", "absolute floor of that tolerance, for responses near zero: at the "
                "smallest default offsets it is 0.005-0.03 on a derivative", default=0.001,
                lo=0, hi=1,
            ),
        },
        optional=True,
    ),
    "analysis": Table(
        "Linear analysis (docs/method.md §10), mapped onto derivs.linear.settings.AnalysisSettings; "
        "poles per wing beat, given as [re, im] rows.",
        {
            "vertical_pole": F(
                "float", "pole of the decoupled vertical equation (w+ fed to Phi or alpha1)",
                default=_ANALYSIS_DEFAULTS.vertical_pole, unit="1/wing beat",
            ),
            "longitudinal_poles": F(
                "table", "the three poles [re, im] of the u-q-theta subsystem",
                default=_poles_rows(_ANALYSIS_DEFAULTS.longitudinal_poles), unit="1/wing beat",
            ),
            "full_state_poles": F(
                "table", "four poles [re, im] of the general full-state placement; [] takes "
                "longitudinal_poles plus vertical_pole", default=[], unit="1/wing beat",
            ),
            "full_state_controls": F(
                "str", "controls of the full-state placement and LQR, names out of "
                f"{' '.join(CONTROLS)} separated by spaces or commas",
                default=" ".join(_ANALYSIS_DEFAULTS.full_state_controls),
            ),
            "lqr_Q": F("floats", "diagonal of the LQR state weight (u+, w+, q+, theta)",
                       default=list(_ANALYSIS_DEFAULTS.lqr_Q), lo=0),
            "lqr_R": F("floats", "diagonal of the LQR control weight, one per "
                       "full_state_controls entry; [] weights every control by 1", default=[],
                       lo=0, lo_open=True),
            "disturbance": F(
                "floats", "initial state [u+, w+, q+, theta] of the time responses",
                default=list(_ANALYSIS_DEFAULTS.disturbance),
            ),
            "duration": F("float", "length of the time responses",
                          default=_ANALYSIS_DEFAULTS.duration, lo=0, lo_open=True,
                          unit="wing beats"),
            "samples": F("int", "instants of the time responses, t = 0 included",
                         default=_ANALYSIS_DEFAULTS.samples, lo=2),
            "rank_rtol": F("float", "relative tolerance of the Kalman and PBH rank tests",
                           default=_ANALYSIS_DEFAULTS.rank_rtol, lo=0, hi=1, lo_open=True,
                           hi_open=True),
            "authority_threshold": F(
                "float", "a control moves a mode when its modal input is at least this "
                "fraction of the strongest control's",
                default=_ANALYSIS_DEFAULTS.authority_threshold, lo=0, hi=1, hi_open=True,
            ),
        },
        optional=True,
    ),
}


def _analysis_settings(t: dict[str, Any], source: str) -> AnalysisSettings:
    """AnalysisSettings from a validated ``[analysis]`` table."""
    controls = tuple(t["full_state_controls"].replace(",", " ").split())
    try:
        return AnalysisSettings(
            vertical_pole=t["vertical_pole"],
            longitudinal_poles=tuple(tuple(row) for row in t["longitudinal_poles"]),
            full_state_poles=tuple(tuple(row) for row in t["full_state_poles"]) or None,
            full_state_controls=controls,
            lqr_Q=tuple(t["lqr_Q"]),
            lqr_R=tuple(t["lqr_R"]) or None,
            disturbance=tuple(t["disturbance"]),
            duration=t["duration"],
            samples=t["samples"],
            rank_rtol=t["rank_rtol"],
            authority_threshold=t["authority_threshold"],
        )
    except ValueError as exc:
        raise ConfigError(f"{source}: [analysis] {exc}") from None


@dataclass(frozen=True)
class SeriesSettings:
    """The ``[series]`` table in code units: offsets of every variable of
    :data:`derivs.problem.VARIABLES` (U, q t_w, radians), sorted, the fit
    order, and the tolerance of each series run's response (relative, and
    its absolute floor)."""

    offsets: dict[str, tuple[float, ...]]
    fit_order: int = 2
    response_rtol: float = 0.02
    response_atol: float = 0.001

    @classmethod
    def from_table(cls, t: dict[str, Any], source: str) -> SeriesSettings:
        """From a validated ``[series]`` table; checks each series can carry the fit."""
        order = t["fit_order"]
        offsets = {}
        for var in VARIABLES:
            key = SERIES_KEYS[var]
            vals = t[key]
            if any(v == 0.0 for v in vals):
                raise ConfigError(
                    f"{source}: series.{key} contains 0: the equilibrium is always part of "
                    "the series, give only the offsets")
            if len(set(vals)) != len(vals):
                raise ConfigError(f"{source}: series.{key} repeats a value")
            if len(vals) < order:
                raise ConfigError(
                    f"{source}: series.{key} has {len(vals)} offsets; a fit of order {order} "
                    f"(series.fit_order) needs at least {order}")
            scale = math.pi / 180.0 if key.endswith("_deg") else 1.0
            offsets[var] = tuple(sorted(v * scale for v in vals))
        rtol, atol = t["response_rtol"], t["response_atol"]
        if rtol == 0.0 and atol == 0.0:
            raise ConfigError(
                f"{source}: series.response_rtol and series.response_atol are both 0: no "
                "response would ever count as settled; give at least one of them > 0")
        return cls(offsets=offsets, fit_order=order, response_rtol=rtol, response_atol=atol)

    @property
    def n_points(self) -> int:
        """Evaluations the series need besides the equilibrium."""
        return sum(len(v) for v in self.offsets.values())


@dataclass(frozen=True)
class DerivsCase:
    """A case with its validated ``derivs`` tables.

    ``case.tables`` holds the derivs tables with defaults filled in, so
    ``case.resolved_text()`` shows every value the pipeline used.
    """

    case: Case
    trim: TrimSettings
    series: SeriesSettings
    analysis: AnalysisSettings

    @property
    def name(self) -> str:
        """The case's name."""
        return self.case.name


def derivs_case(case: Case) -> DerivsCase:
    """Validate the ``[trim]``, ``[series]``, ``[analysis]`` tables of a loaded case.

    Raises
    ------
    ConfigError
        Unknown keys, wrong types or values out of range, naming the case
        file and ``table.key``.
    """
    raw = {t: case.tables[t] for t in DERIVS_TABLES if t in case.tables}
    tables = validate(raw, DERIVS_SCHEMA, case.source)
    motion = case["body_motion"]
    moving = [k for k, v in motion.items() if v != 0.0]
    if moving:
        raise ConfigError(
            f"{case.source}: body_motion.{moving[0]} = {motion[moving[0]]}: the pipeline trims "
            "at hover and sets the body motion of each series itself; leave [body_motion] out")
    resolved = replace(case, tables={**case.tables, **tables})
    return DerivsCase(
        case=resolved,
        trim=TrimSettings.from_table(tables["trim"]),
        series=SeriesSettings.from_table(tables["series"], case.source),
        analysis=_analysis_settings(tables["analysis"], case.source),
    )


def load_derivs_case(path: str | Path) -> DerivsCase:
    """Read a case file and validate it, ``derivs`` tables included."""
    return derivs_case(load_case(path))


DOC_COMMAND = "python -m derivs.case --doc > docs/case-files.md"

_DOC_HEAD = f"""# Case files and derivative sets: every table and key

Generated from the schemas by `{DOC_COMMAND}`
(`derivs.case.case_files_doc`).  Do not edit it by hand: change the doc
string of a `Field` or `Table` and run the command again
(`tests/test_case_files.py` fails while this file and the schemas disagree).

Case files and derivative sets are TOML.  Unknown tables and keys, missing
keys, wrong types and values out of range are errors that name the file and
the `table.key`.  Results files store the case with every default written
out (`/input/case`), so they show the values actually used.

**Units.**

- Angles: keys ending in `_deg` are in degrees (inside the code every angle
  is in radians).  Control derivatives are per radian.
- Dimensional keys carry their unit in the name (`_mg`, `_mm`, `_mm2`,
  `_hz`, `_kg_m2`, `_kg_m3`, `_m_s2`, `_m2_s`); ratios name what they are
  divided by (`r2_over_R`, `thickness_over_chord`).
- `*_plus` keys are the flight-dynamics non-dimensional quantities of
  docs/method.md §4, in units of the speed U and the time t_w: U = 2 Φ n r2 is the
  mean flapping speed at the radius of gyration r2, t_w = 1/n one wing
  beat; u⁺ = δu/U, w⁺ = δw/U, q⁺ = q t_w (unit `1/t_w` below).  The poles
  and durations of `[analysis]` are per wing beat and in wing beats.  The
  CFD's own units (length c̄, time c̄/U; one cycle lasts τ_c = U t_w / c̄)
  appear in no input file.

**Columns.**  *type*: `float`, `int`, `str`, `bool`, `floats` (a list of
numbers) or `table` (a list of rows of numbers).  *default*: `required`
(the key must be given), `—` (it may be left out and has no default), or
the value used when the key is absent.  *range*: `[`/`]` inclusive, `(`/`)`
exclusive, for every entry of a list; for a string the allowed values.  A
table may be left out when it is an *optional table* or none of its keys is
required.

## Case files

A case file (`cases/hoverfly.toml`) describes the insect, its wing and
kinematics, the fluid and the solver settings (`flapcfd.case.CASE_SCHEMA`,
read by `flapcfd` and `derivs`).
"""

_DOC_DERIVS = """## The derivs tables of a case file

`[trim]`, `[series]` and `[analysis]` configure the `derivs run` pipeline
(`derivs.case.DERIVS_SCHEMA`, explained in `docs/pipeline.md`); `flapcfd`
passes them through unchecked.
"""

_DOC_DERIVSET = """## Derivative sets

A derivative set (`cases/hoverfly-published-derivatives.toml`) holds
stability and control derivatives with the scaling they go with
(`derivs.derivset`), for `derivs analyze` and `derivs report --published`.
`[insect]` takes either the four numbers or `case`; `[control]` may be left
out as a whole, and when it is given all twelve keys are required.
"""


def case_files_doc() -> str:
    """The text of ``docs/case-files.md``: a header on units and columns, then
    :func:`flapcfd.config.schema_doc` of the case schema
    (:data:`flapcfd.case.CASE_SCHEMA`), of :data:`DERIVS_SCHEMA` and of the
    derivative-set schemas of :mod:`derivs.derivset`."""
    return "\n".join([
        _DOC_HEAD, schema_doc(CASE_SCHEMA),
        _DOC_DERIVS, schema_doc(DERIVS_SCHEMA),
        _DOC_DERIVSET, schema_doc(derivset.SCHEMA), schema_doc(derivset.CONTROL_SCHEMA),
    ])


def main(argv: list[str] | None = None) -> int:
    """``python -m derivs.case --doc``: print :func:`case_files_doc`."""
    parser = argparse.ArgumentParser(
        prog="python -m derivs.case", description=f"case-file reference: {DOC_COMMAND}")
    parser.add_argument("--doc", action="store_true", required=True,
                        help="print the Markdown reference of every case-file table and key")
    parser.parse_args(argv)
    sys.stdout.write(case_files_doc())
    return 0


if __name__ == "__main__":
    sys.exit(main())
