"""Case files: the insect, its wing, its kinematics, the fluid and the CFD
settings (docs/method.md §2–§7), with the reference quantities that follow from them.

A case is a TOML file.  Every key is documented in :data:`CASE_SCHEMA` (and
in ``docs/case-files.md``, generated from it); angles are in degrees in the
file (``*_deg``) and in radians everywhere in the code.  Tables that belong
to the ``derivs`` pipeline (``[trim]``, ``[series]``, ``[analysis]``) are
kept as they are here and checked by ``derivs``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from flapcfd.config import ConfigError, Field, Table, dump_toml, parse_toml, read_toml, validate

__all__ = ["Case", "Reference", "load_case", "case_from_text", "CASE_SCHEMA", "DERIVS_TABLES",
           "RUN_CONTROL_KEYS", "SIGNATURE_DEFAULTS", "physics_signature", "normalized_signature",
           "signature_differences",
           "DICKINSON_1999_LIFT", "DICKINSON_1999_DRAG"]

DERIVS_TABLES = ("trim", "series", "analysis")

#: C_L = a0 + a1 sin(a2 α - a3), a3 in degrees: the robotic Drosophila wing of
#: Dickinson, Lehmann & Sane (1999) at Re of order 10² (α in degrees there too);
#: the quasi-steady model's default lift curve.
DICKINSON_1999_LIFT = (0.225, 1.58, 2.13, 7.20)
#: C_D = b0 - b1 cos(b2 α - b3), b3 in degrees (same source).
DICKINSON_1999_DRAG = (1.92, 1.55, 2.04, 9.82)

#: Case keys that steer a CFD run without changing the flow it computes.
RUN_CONTROL_KEYS = frozenset({
    ("cfd", "max_cycles"),
    ("cfd", "min_cycles"),
    ("cfd", "periodic_tolerance"),
})
#: Keys added after results files were first written, with the value that
#: reproduces the flow from before they existed: :func:`physics_signature`
#: leaves such a key out while it holds that value, so that the run stores and
#: checkpoints written before the key existed stay valid.
SIGNATURE_DEFAULTS = {
    ("wing", "r1_over_R"): 0.0,
    ("cfd", "multigrid_levels"): 0,
    ("cfd", "mg_pre"): 1,
    ("cfd", "mg_post"): 1,
    ("cfd", "mg_coarse"): 2,
    ("cfd", "mg_cycle"): "V",
    ("cfd", "mg_prolong"): "trilinear",
    ("cfd", "mg_damping"): 1.0,
    ("cfd", "mg_cycles"): 0,
    ("cfd", "sheet_lines"): False,
    ("cfd", "sheet_rows"): 1,
    ("cfd", "relaxation"): "lusgs",
    ("cfd", "line_refactor"): 0,
    ("cfd", "line_factor_steps"): 1,
    ("cfd", "omega"): 1.0,
    ("cfd", "omega_span"): 0.0,
    ("cfd", "sweep_region"): "all",
    ("cfd", "drop_reference_steps"): 0,
    ("cfd", "divergence_distance"): 2.0,
    ("cfd", "beta_pseudo"): 0.0,
}
#: Tables that never enter a CFD run's flow: the case's names, the derivs
#: pipeline's tables, and the quasi-steady model's coefficients.
_NON_FLOW_TABLES = ("case", "quasi_steady", *DERIVS_TABLES)

F = Field
CASE_SCHEMA: dict[str, Table] = {
    "case": Table(
        "Identification.",
        {
            "name": F("str", "short name of the case, used in file names and reports"),
            "description": F("str", "free text", default=""),
            "extends": F(
                "str", "another case file (path relative to this one) to start from: "
                "its tables, replaced key by key by this file's (e.g. a variant with "
                "another [series]); '' for none", default="",
            ),
        },
    ),
    "insect": Table(
        "Morphology (docs/method.md §2).",
        {
            "mass_mg": F("float", "body mass m", lo=0, hi=1e5, lo_open=True, unit="mg"),
            "wing_length_mm": F("float", "wing length R", lo=0, hi=300, lo_open=True, unit="mm"),
            "mean_chord_mm": F("float", "mean chord c = S/R", lo=0, hi=200, lo_open=True,
                               unit="mm"),
            "wing_area_mm2": F("float", "area of one wing S", lo=0, hi=6e4, lo_open=True,
                               unit="mm^2"),
            "r2_over_R": F("float", "radius of second moment of wing area over R", lo=0.3, hi=0.8),
            "free_body_angle_deg": F("float", "free body angle chi0", lo=0, hi=90, unit="deg"),
            "body_length_over_R": F("float", "body length lb over R", lo=0, hi=20, lo_open=True),
            "l1_over_lb": F("float", "hinge-to-CM distance l1 over lb", lo=0, hi=1),
            "Ib_kg_m2": F(
                "float", "pitch moment of inertia about the wing-root axis", lo=0, hi=1e-2,
                lo_open=True, unit="kg m^2",
            ),
        },
    ),
    "wing": Table(
        "Wing geometry (docs/method.md §5).",
        {
            "planform": F(
                "str", "'beta': Ellington beta-function chord matched to S, R, r2; "
                "'table': the outline given in planform_table", default="beta",
                choices=("beta", "table"),
            ),
            "planform_table": F(
                "table", "rows [r/R, leading edge, trailing edge] for planform = 'table': r/R "
                "strictly increasing from >= 0 to 1; edges in units of the mean chord, forward "
                "positive, from any chordwise reference; chord > 0 except possibly at the first "
                "and last row. Edges are interpolated with monotone cubics and closed onto a "
                "0.1-chord end; the outline is shifted chordwise so that the pitch axis lies "
                "pitch_axis of the local chord behind the leading edge in the chord-weighted "
                "mean over the span. Not rescaled: S, c and r2/R must match [insect] within "
                "0.5 %", default=[],
            ),
            "thickness_over_chord": F(
                "float", "flat-plate thickness over the mean chord", default=0.03, lo=0,
                hi=0.2, lo_open=True,
            ),
            "pitch_axis": F(
                "float", "pitch (flip) axis position behind the leading edge, fraction of local "
                "chord [model choice]", default=0.2, lo=0, hi=1,
            ),
            "r1_over_R": F(
                "float", "radius of the first moment of wing area over R for planform = 'beta' "
                "[model choice]: 0 takes it from Ellington's shape law r2/R = 0.929 "
                "(r1/R)^0.732; otherwise the beta function's p, q follow from this r1/R and "
                "insect.r2_over_R and must both exceed 1", default=0.0, lo=0, hi=1, hi_open=True,
            ),
        },
    ),
    "kinematics": Table(
        "Wing kinematics at the reference state (docs/method.md §3).",
        {
            "stroke_amplitude_deg": F("float", "stroke amplitude Phi", lo=0, hi=180, lo_open=True,
                                      unit="deg"),
            "frequency_hz": F("float", "wing-beat frequency n", lo=0, hi=2000, lo_open=True,
                              unit="Hz"),
            "flip_fraction": F(
                "float", "flip duration as a fraction of the cycle", default=0.25, lo=0, hi=0.5,
                lo_open=True,
            ),
            "stroke_plane_deg": F("float", "stroke-plane angle beta", default=0.0, lo=-90, hi=90,
                                  unit="deg"),
            "body_angle_deg": F("float", "body angle chi", lo=0, hi=90, unit="deg"),
            "alpha_d_deg": F("float", "downstroke angle of attack", lo=0, hi=90, lo_open=True,
                             unit="deg"),
            "alpha_u_deg": F("float", "upstroke angle of attack", lo=0, hi=90, lo_open=True,
                             unit="deg"),
            "phi_bar_deg": F("float", "mean stroke angle (positive towards the tail)", lo=-90,
                             hi=90, unit="deg"),
        },
    ),
    "controls": Table(
        "Control inputs added to the kinematics (docs/method.md §3); zero at the reference state.",
        {
            "delta_Phi_deg": F("float", "change of stroke amplitude", default=0.0, lo=-90, hi=90,
                               unit="deg"),
            "delta_alpha1_deg": F("float", "added to alpha_d and alpha_u", default=0.0, lo=-60,
                                  hi=60, unit="deg"),
            "delta_phi_bar_deg": F("float", "change of mean stroke angle", default=0.0, lo=-60,
                                   hi=60, unit="deg"),
            "delta_alpha2_deg": F(
                "float", "added to alpha_d, subtracted from alpha_u", default=0.0, lo=-60, hi=60,
                unit="deg",
            ),
        },
        optional=True,
    ),
    "body_motion": Table(
        "Steady body motion for derivative runs (docs/method.md §4 units).",
        {
            "u_plus": F("float", "forward velocity perturbation du/U", default=0.0, lo=-1, hi=1,
                        unit="U"),
            "w_plus": F("float", "downward velocity perturbation dw/U", default=0.0, lo=-1, hi=1,
                        unit="U"),
            "q_plus": F("float", "pitch rate q t_w (nose-up positive)", default=0.0, lo=-2, hi=2,
                        unit="1/t_w"),
        },
        optional=True,
    ),
    "fluid": Table(
        "Fluid and gravity.",
        {
            "density_kg_m3": F("float", "air density rho (up to a liquid's, for a robotic wing)",
                               default=1.23, lo=0, hi=2000, lo_open=True, unit="kg/m^3"),
            "gravity_m_s2": F("float", "gravitational acceleration g", default=9.81, lo=0,
                              hi=100, unit="m/s^2"),
            "kinematic_viscosity_m2_s": F(
                "float", "kinematic viscosity nu [model choice]", default=1.5e-5, lo=1e-8,
                hi=1e-2, unit="m^2/s",
            ),
        },
        optional=True,
    ),
    "cfd": Table(
        "Flow-solver settings (docs/method.md §6–§7).",
        {
            "level": F("str", "grid level, defined in grids/levels.toml", default="coarse"),
            "steps_per_cycle": F(
                "int", "physical time steps per wing beat; 0 takes the level's value", default=0,
                lo=0, hi=100000,
            ),
            "max_cycles": F("int", "stop after this many cycles even if not periodic (or, for a "
                            "series run, not settled)", default=30, lo=1, hi=10000),
            "min_cycles": F("int", "run at least this many cycles", default=2, lo=1, hi=10000),
            "periodic_tolerance": F(
                "float", "periodic when successive cycle means of X+, Z+, M+ differ by less",
                default=0.005, lo=0, lo_open=True,
            ),
            "beta": F(
                "float", "artificial-compressibility parameter of the discretisation (its "
                "dissipation, so it moves the flow)", default=10.0, lo=0, hi=1e4, lo_open=True,
            ),
            "beta_pseudo": F(
                "float", "artificial-compressibility parameter of the pseudo-time iteration "
                "alone (0: beta); the converged flow stays that of beta (docs/solver.md)",
                default=0.0, lo=0, hi=1e4,
            ),
            "max_subiterations": F("int", "pseudo-time sub-iterations per step at most",
                                   default=30, lo=1, hi=100000),
            "residual_drop": F(
                "float", "sub-iterate until the residual and div u dropped by this factor",
                default=1e-2, lo=0, hi=1, lo_open=True, hi_open=True,
            ),
            "convergence": F(
                "str", "sub-iteration convergence test, always with the L2 div u drop: "
                "'global': the residual over the whole grid dropped by residual_drop; 'span': "
                "the residual over the wing's span sections only (not the cut cells beyond "
                "root and tip) dropped by residual_drop; 'loads': the wall force and moment "
                "changed by at most loads_tolerance of their magnitude in each of the last "
                "loads_window sub-iterations, or the 'global' test holds (docs/solver.md)",
                default="global", choices=("global", "span", "loads"),
            ),
            "divergence_drop": F(
                "float", "drop of the L2 norm of div u a step needs; 0: residual_drop",
                default=0.0, lo=0, hi=1, hi_open=True,
            ),
            "divergence_region": F(
                "str", "where that div u is measured: 'global': the whole grid; 'span': the "
                "wing's span sections only (the cells of convergence = 'span'), so that the "
                "collapsed cut cells beyond root and tip do not decide the stop; 'near': the "
                "cells within divergence_distance of the wing's surface, so that the far field "
                "does not decide it; with every convergence test (docs/solver.md)",
                default="global", choices=("global", "span", "near"),
            ),
            "divergence_distance": F(
                "float", "divergence_region = 'near': distance from the wing's surface, in mean "
                "chords, of the cells whose div u is measured", default=2.0, lo=0, lo_open=True,
                hi=1000,
            ),
            "loads_tolerance": F(
                "float", "convergence = 'loads': largest change of the wall force and moment "
                "per sub-iteration, relative to their magnitude",
                default=1e-4, lo=0, hi=1, lo_open=True, hi_open=True,
            ),
            "loads_window": F(
                "int", "convergence = 'loads': consecutive sub-iterations that must all be "
                "within loads_tolerance", default=3, lo=1, hi=1000,
            ),
            "relaxation": F(
                "str", "pseudo-time relaxation (the smoother of every multigrid level): "
                "'lusgs' (point-implicit LU-SGS) or 'iline' (every i line, wall to far field, "
                "solved exactly as a block-tridiagonal system inside a Gauss-Seidel sweep over "
                "the j planes; docs/solver.md)", default="lusgs", choices=("lusgs", "iline"),
            ),
            "line_refactor": F(
                "int", "relaxation = 'iline': 0: factor the line operators once per physical "
                "step (at its first sweep), and again after a sub-iteration whose residual "
                "rose or is above a tenth of the step's first (the first steps from rest: at "
                "every sweep while it is); n >= 1: also every n sweeps after that",
                default=0, lo=0, hi=1000,
            ),
            "line_factor_steps": F(
                "int", "relaxation = 'iline': the line operators factored at the start of "
                "every n-th physical step only (1: every step), and after a restart or a step "
                "done again; the other steps start from the last factorisation",
                default=1, lo=1, hi=1000,
            ),
            "multigrid_levels": F(
                "int", "FAS geometric multigrid in pseudo time: 0 or 1: off; n >= 2: up to n "
                "grid levels (node-subsampled, the fine one included), every sub-iteration "
                "one cycle (docs/solver.md)", default=0, lo=0, hi=10,
            ),
            "mg_pre": F("int", "multigrid: smoothing sweeps before the restriction",
                        default=1, lo=0, hi=100),
            "mg_post": F("int", "multigrid: smoothing sweeps after the prolongation (mg_pre + "
                         "mg_post >= 1)", default=1, lo=0, hi=100),
            "mg_coarse": F("int", "multigrid: sweeps on the coarsest level", default=2, lo=1,
                           hi=1000),
            "mg_cycle": F("str", "multigrid: 'V' (one coarse visit per cycle) or 'W' (two)",
                          default="V", choices=("V", "W")),
            "mg_prolong": F(
                "str", "multigrid: prolongation of the coarse correction, 'injection' or "
                "'trilinear' (interpolation between coarse cell centres)", default="trilinear",
                choices=("injection", "trilinear"),
            ),
            "mg_damping": F("float", "multigrid: factor on the prolonged correction",
                            default=1.0, lo=0, hi=2, lo_open=True),
            "mg_cycles": F(
                "int", "multigrid: 0: every sub-iteration a FAS cycle; n >= 1: the first n "
                "of a step, the later ones single sweeps on the fine grid (docs/solver.md)",
                default=0, lo=0, hi=1000,
            ),
            "omega": F(
                "float", "the factor omega on the spectral radius in the sweeps' face "
                "coefficients: >= 1 with the point sweeps (LU-SGS); with relaxation 'iline' "
                "below 1 allowed (fewer sweeps a step; a step that diverges is done again with "
                "1; docs/solver.md)", default=1.0, lo=0, hi=2, lo_open=True,
            ),
            "omega_span": F(
                "float", "with relaxation 'iline': the factor omega in the span sections only "
                "(0: omega as elsewhere; docs/solver.md)", default=0.0, lo=0, hi=2,
            ),
            "sweep_region": F(
                "str", "with mg_cycles: where the fine sweeps after a step's cycles update the "
                "flow: 'all', or 'near' (the i rows of the divergence_region = 'near' cells, "
                "the residual re-evaluated there only; needs relaxation 'iline' and the global "
                "residual test; docs/solver.md)", default="all", choices=("all", "near"),
            ),
            "sheet_lines": F(
                "bool", "after every sweep, one line Gauss-Seidel pass along j on the cut "
                "cells beyond root and tip (the stiffest cells of the grid; docs/solver.md)",
                default=False,
            ),
            "sheet_rows": F(
                "int", "with sheet_lines: the j lines relax the cut sections' first this many "
                "rows in i (the cells beside the collapsed sheet at the edges are thin in j "
                "too; docs/solver.md)", default=1, lo=1, hi=16,
            ),
            "drop_reference_steps": F(
                "int", "0: the drops are measured from each step's own first residual and "
                "div u; N > 0: from the largest first values of the step and the N before it "
                "(mid-stroke steps, whose own first values are small, then stop at their "
                "neighbours' level; docs/solver.md)", default=0, lo=0,
            ),
        },
        optional=True,
    ),
    "quasi_steady": Table(
        "Blade-element quasi-steady model (flapcfd.wing.quasisteady, docs/quasi-steady.md); the "
        "defaults are the robotic-wing fit of Dickinson, Lehmann & Sane (1999).",
        {
            "curves": F(
                "str", "translational coefficients: 'fit': CL = cl_offset + cl_amplitude "
                "sin(cl_rate alpha - cl_phase), CD = cd_offset - cd_amplitude "
                "cos(cd_rate alpha - cd_phase); 'table': coefficient_table", default="fit",
                choices=("fit", "table"),
            ),
            "cl_offset": F("float", "lift fit: constant term", default=DICKINSON_1999_LIFT[0],
                             lo=-100, hi=100),
            "cl_amplitude": F("float", "lift fit: amplitude", default=DICKINSON_1999_LIFT[1],
                             lo=-100, hi=100),
            "cl_rate": F("float", "lift fit: factor of alpha", default=DICKINSON_1999_LIFT[2],
                             lo=-100, hi=100),
            "cl_phase_deg": F("float", "lift fit: phase", default=DICKINSON_1999_LIFT[3],
                              lo=-360, hi=360, unit="deg"),
            "cd_offset": F("float", "drag fit: constant term", default=DICKINSON_1999_DRAG[0],
                             lo=-100, hi=100),
            "cd_amplitude": F("float", "drag fit: amplitude", default=DICKINSON_1999_DRAG[1],
                             lo=-100, hi=100),
            "cd_rate": F("float", "drag fit: factor of alpha", default=DICKINSON_1999_DRAG[2],
                             lo=-100, hi=100),
            "cd_phase_deg": F("float", "drag fit: phase", default=DICKINSON_1999_DRAG[3],
                              lo=-360, hi=360, unit="deg"),
            "coefficient_table": F(
                "table", "rows [alpha_deg, CL, CD], alpha increasing from 0 to 90, linearly "
                "interpolated, for curves = 'table'", default=[],
            ),
            "rotational": F(
                "bool", "include the rotational-circulation (Kramer) force", default=True
            ),
            "added_mass": F(
                "str", "'impulse': minus the rate of change of each section's added-mass "
                "impulse; 'normal': its normal part only (Sane & Dickinson 2001); 'none'",
                default="impulse", choices=("impulse", "normal", "none"),
            ),
            "centre_of_pressure": F(
                "float", "where the translational and rotational forces act, fraction of the "
                "local chord behind the leading edge", default=0.25, lo=0, hi=1,
            ),
            "blade_elements": F(
                "int", "spanwise blade elements (Gauss-Legendre)", default=40, lo=4, hi=10000
            ),
            "samples_per_cycle": F("int", "time samples per wing beat", default=240, lo=16,
                                   hi=100000),
        },
        optional=True,
    ),
}


@dataclass(frozen=True)
class Reference:
    """Dimensional data and reference quantities (docs/method.md §2 table, §4).

    SI units unless the name says otherwise; ``*_plus`` are the
    flight-dynamics non-dimensional values (speed U, time t_w).
    """

    mass: float  # kg
    R: float  # m
    c: float  # m, mean chord
    S: float  # m^2, one wing
    St: float  # m^2, both wings
    r2: float  # m
    Ib: float  # kg m^2
    Iy: float  # kg m^2, about the CM
    l1: float  # m
    rho: float
    g: float
    nu: float
    n: float  # Hz
    U: float  # m/s, 2 Phi n r2
    Re: float
    t_w: float  # s
    tau_c: float  # cycle in CFD time units c/U
    m_plus: float
    Iy_plus: float
    g_plus: float
    W_plus: float
    r_hinge: tuple[float, float, float]  # hinge rel. CM in body axes, units of c


@dataclass(frozen=True)
class Case:
    """A validated case: ``tables`` holds every table with defaults filled in
    (angles still in degrees, as in the file); ``source`` names its origin."""

    tables: dict[str, dict[str, Any]]
    source: str
    text: str

    def __getitem__(self, table: str) -> dict[str, Any]:
        return self.tables[table]

    @property
    def name(self) -> str:
        """The case's short name (``[case] name``)."""
        return self.tables["case"]["name"]

    @property
    def ref(self) -> Reference:
        """The reference quantities that follow from the tables (docs/method.md §2, §4)."""
        return reference_quantities(self.tables)

    def resolved_text(self) -> str:
        """The case as TOML with every default written out (for provenance);
        self-contained: the tables of a case it extends are written out too."""
        flat = {k: v for k, v in self.tables.items() if k not in DERIVS_TABLES}
        flat["case"] = {k: v for k, v in flat["case"].items() if k != "extends"}
        text = dump_toml(flat)
        for t in DERIVS_TABLES:  # kept verbatim from the original file
            if t in self.tables:
                text += "\n" + dump_toml({t: {k: v for k, v in self.tables[t].items()
                                              if not isinstance(v, dict)}})
        return text

    def with_values(self, **tables: dict[str, Any]) -> "Case":
        """A copy with some keys replaced, e.g. ``with_values(controls={...})``.
        The new values are validated like a file's."""
        merged = {k: dict(v) for k, v in self.tables.items()}
        for t, vals in tables.items():
            merged.setdefault(t, {}).update(vals)
        checked = validate(merged, CASE_SCHEMA, self.source, passthrough=DERIVS_TABLES)
        _check_consistency(checked, self.source)
        return replace(self, tables=checked)


def physics_signature(case: Case) -> dict[str, dict[str, Any]]:
    """What identifies the flow of a CFD run of ``case``: every table and key
    but the case's names (``[case]``), the ``derivs`` tables, the
    quasi-steady model's ``[quasi_steady]`` and the run controls
    (:data:`RUN_CONTROL_KEYS`).

    A restart must agree with its run file on all of it, and the pipeline's
    run store keys its CFD runs by it, so that the two never disagree about
    which runs may be continued or reused.  A key of
    :data:`SIGNATURE_DEFAULTS` at its listed value is left out (it was added
    later, and that value is the flow from before).
    """
    return normalized_signature({t: {k: v for k, v in vals.items()
                                     if (t, k) not in RUN_CONTROL_KEYS}
                                 for t, vals in case.tables.items()
                                 if t not in _NON_FLOW_TABLES})


def normalized_signature(signature: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``signature`` (a :func:`physics_signature`, perhaps one stored by an
    earlier version) sorted, without the keys of :data:`SIGNATURE_DEFAULTS`
    at their listed value: what a stored signature is compared by, so that
    one written while such a key was spelled out at its default (or before
    it existed) still matches."""
    return {t: {k: v for k, v in sorted(vals.items())
                if not ((t, k) in SIGNATURE_DEFAULTS and v == SIGNATURE_DEFAULTS[(t, k)])}
            for t, vals in sorted(signature.items())}


def signature_differences(here: dict[str, dict[str, Any]],
                          there: dict[str, dict[str, Any]]) -> list[str]:
    """The keys on which two :func:`physics_signature` values differ, as
    ``"table.key = <there> there, <here> here"`` lines."""
    out = []
    for t in sorted(set(here) | set(there)):
        a, b = here.get(t, {}), there.get(t, {})
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                out.append(f"{t}.{k} = {b.get(k)!r} there, {a.get(k)!r} here")
    return out


def reference_quantities(t: dict[str, dict[str, Any]]) -> Reference:
    ins, kin, fl = t["insect"], t["kinematics"], t["fluid"]
    m = ins["mass_mg"] * 1e-6
    R = ins["wing_length_mm"] * 1e-3
    c = ins["mean_chord_mm"] * 1e-3
    S = ins["wing_area_mm2"] * 1e-6
    St = 2.0 * S
    r2 = ins["r2_over_R"] * R
    lb = ins["body_length_over_R"] * R
    l1 = ins["l1_over_lb"] * lb
    Ib = ins["Ib_kg_m2"]
    Iy = Ib - l1**2 * m
    rho, g, nu = fl["density_kg_m3"], fl["gravity_m_s2"], fl["kinematic_viscosity_m2_s"]
    n = kin["frequency_hz"]
    Phi = math.radians(kin["stroke_amplitude_deg"])
    U = 2.0 * Phi * n * r2
    t_w = 1.0 / n
    q_dyn = 0.5 * rho * U**2 * St
    tilt = math.radians(ins["free_body_angle_deg"] - kin["body_angle_deg"])
    r_hinge = (l1 / c * math.sin(tilt), 0.0, -l1 / c * math.cos(tilt))
    return Reference(
        mass=m, R=R, c=c, S=S, St=St, r2=r2, Ib=Ib, Iy=Iy, l1=l1, rho=rho, g=g, nu=nu, n=n,
        U=U, Re=c * U / nu, t_w=t_w, tau_c=U * t_w / c,
        m_plus=m / (0.5 * rho * U * St * t_w),
        Iy_plus=Iy / (q_dyn * c * t_w**2),
        g_plus=g * t_w / U,
        W_plus=m * g / q_dyn,
        r_hinge=r_hinge,
    )


#: Plausible ranges of the derived quantities (docs/method.md §2, §4), with
#: the inputs each follows from: outside them no model of this project
#: applies, and the numbers would overflow or make the analysis degenerate.
_DERIVED = (
    ("Re", "the Reynolds number Re = c U / nu", 1.0, 1e5,
     ("insect.mean_chord_mm", "insect.wing_length_mm", "insect.r2_over_R",
      "kinematics.stroke_amplitude_deg", "kinematics.frequency_hz",
      "fluid.kinematic_viscosity_m2_s")),
    ("tau_c", "the cycle in CFD time tau_c = U t_w / c", 0.5, 200.0,
     ("kinematics.stroke_amplitude_deg", "insect.r2_over_R", "insect.wing_length_mm",
      "insect.mean_chord_mm")),
    ("m_plus", "the non-dimensional mass m+", 0.1, 1e5,
     ("insect.mass_mg", "fluid.density_kg_m3", "insect.wing_area_mm2",
      "kinematics.stroke_amplitude_deg", "kinematics.frequency_hz", "insect.r2_over_R",
      "insect.wing_length_mm")),
    ("Iy_plus", "the non-dimensional pitch moment of inertia Iy+", 1e-3, 1e5,
     ("insect.Ib_kg_m2", "insect.mass_mg", "insect.l1_over_lb", "insect.body_length_over_R",
      "fluid.density_kg_m3", "insect.wing_area_mm2", "insect.mean_chord_mm",
      "kinematics.frequency_hz")),
    ("g_plus", "the non-dimensional gravity g+ = g t_w / U", 0.0, 10.0,
     ("fluid.gravity_m_s2", "kinematics.frequency_hz", "kinematics.stroke_amplitude_deg",
      "insect.r2_over_R", "insect.wing_length_mm")),
    ("W_plus", "the non-dimensional weight W+ = m g / (1/2 rho U^2 St)", 0.0, 100.0,
     ("insect.mass_mg", "fluid.gravity_m_s2", "fluid.density_kg_m3", "insect.wing_area_mm2",
      "kinematics.frequency_hz", "kinematics.stroke_amplitude_deg")),
)


def _check_derived(t: dict[str, dict[str, Any]], source: str) -> Reference:
    """The reference quantities, each finite and within its plausible range
    (:data:`_DERIVED`); a ConfigError names the quantity and its inputs."""
    try:
        ref = reference_quantities(t)
    except (ZeroDivisionError, OverflowError) as exc:
        raise ConfigError(f"{source}: the reference quantities cannot be computed ({exc}): "
                          "check [insect], [kinematics] and [fluid]") from None
    for attr, what, lo, hi, inputs in _DERIVED:
        v = getattr(ref, attr)
        if not (math.isfinite(v) and lo <= v <= hi):
            given = ", ".join(f"{k} = {t[k.split('.')[0]][k.split('.')[1]]!r}" for k in inputs)
            raise ConfigError(
                f"{source}: {what} = {v:.4g} is outside the plausible range [{lo:g}, {hi:g}]; "
                f"it follows from {given}")
    return ref


def _check_consistency(t: dict[str, dict[str, Any]], source: str) -> None:
    ins = t["insect"]
    cbar = ins["wing_area_mm2"] / ins["wing_length_mm"]
    if abs(cbar - ins["mean_chord_mm"]) > 0.01 * ins["mean_chord_mm"]:
        raise ConfigError(
            f"{source}: insect.mean_chord_mm = {ins['mean_chord_mm']} disagrees with "
            f"wing_area_mm2 / wing_length_mm = {cbar:.4g} by more than 1 %"
        )
    if reference_quantities(t).Iy <= 0:
        raise ConfigError(
            f"{source}: insect.Ib_kg_m2 = {ins['Ib_kg_m2']} is smaller than l1^2 m: "
            "the moment of inertia about the centre of mass would be negative"
        )
    w = t["wing"]
    if w["planform"] == "table":
        rows = w["planform_table"]
        if len(rows) < 3 or any(len(r) != 3 for r in rows):
            raise ConfigError(
                f"{source}: wing.planform_table needs at least 3 rows [r/R, le, te]"
            )
        if w["r1_over_R"] != 0.0:
            raise ConfigError(
                f"{source}: wing.r1_over_R = {w['r1_over_R']:g} is given but wing.planform = "
                "'table' (a table's outline has its own moments; r1_over_R shapes the 'beta' "
                "planform only)")
    elif w["planform_table"]:
        raise ConfigError(f"{source}: wing.planform_table is given but wing.planform = 'beta'")
    _check_derived(t, source)
    kin, ctl = t["kinematics"], t["controls"]
    for k_a, sign in (("alpha_d_deg", 1.0), ("alpha_u_deg", -1.0)):
        a = kin[k_a] + ctl["delta_alpha1_deg"] + sign * ctl["delta_alpha2_deg"]
        if not 0.0 < a < 90.0:
            raise ConfigError(
                f"{source}: kinematics.{k_a} with the controls gives {a:g} deg, "
                "outside (0, 90)"
            )
    if kin["stroke_amplitude_deg"] + ctl["delta_Phi_deg"] <= 0:
        raise ConfigError(f"{source}: controls.delta_Phi_deg makes the stroke amplitude <= 0")
    cfd = t["cfd"]
    if cfd["min_cycles"] > cfd["max_cycles"]:
        raise ConfigError(f"{source}: cfd.min_cycles = {cfd['min_cycles']} > cfd.max_cycles")


def _extend(doc: dict, source: str, seen: frozenset[Path] = frozenset()) -> dict:
    """``doc`` on top of the case file its ``case.extends`` names (recursively):
    the base's tables with this document's keys replacing theirs."""
    ext = doc.get("case", {}).get("extends", "") if isinstance(doc.get("case"), dict) else ""
    if not ext:
        return doc
    if not isinstance(ext, str):
        raise ConfigError(f"{source}: case.extends must be a string (a case file), not {ext!r}")
    path = (Path(source).parent / ext).resolve()
    if path in seen:
        raise ConfigError(f"{source}: case.extends = {ext!r} leads back to itself")
    try:
        base = _extend(read_toml(path)[0], str(path), seen | {path})
        # the base must be a whole case: its errors then name its own file
        _check_consistency(validate(base, CASE_SCHEMA, str(path), passthrough=DERIVS_TABLES),
                           str(path))
    except ConfigError as exc:
        raise ConfigError(f"{source}: case.extends = {ext!r}: {exc}") from None
    merged = {t: dict(v) if isinstance(v, dict) else v for t, v in base.items()}
    for t, v in doc.items():
        if isinstance(v, dict) and isinstance(merged.get(t), dict):
            merged[t].update(v)
        else:
            merged[t] = v
    return merged


def case_from_text(text: str, source: str = "<case>") -> Case:
    """Validate a case given as TOML text (``source`` names it in errors; a
    relative ``case.extends`` is taken from the folder of ``source``)."""
    doc = _extend(parse_toml(text, source), source, frozenset({Path(source).resolve()}))
    tables = validate(doc, CASE_SCHEMA, source, passthrough=DERIVS_TABLES)
    _check_consistency(tables, source)
    return Case(tables=tables, source=source, text=text)


def load_case(path: str | Path) -> Case:
    """Read and validate a case file; errors name the file and the key."""
    _, text = read_toml(path)
    return case_from_text(text, str(path))
