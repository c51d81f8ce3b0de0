"""The ``derivs`` command: stability and control derivatives of a hovering
insect and their linear flight-dynamics analysis.

    derivs analyze FILE [--out results.h5] [--figures [DIR]] [--mat model.mat] [--json]
                   [--force]
    derivs run CASE [--level L] [--aero cfd|quasi-steady|...] [--out results.h5] [--json]
               [--quiet] [--force]
    derivs report results.h5 [--out DIR] [--published FILE] [--no-figures]
    derivs simulate CASE [--aero quasi-steady|cfd|analytic] [--from RESULTS] --beats N
               [--initial u=0.005,...] [--control DESIGN|none] [--out SIM.h5] [--json]

Inputs, options and output paths are checked before anything is computed or
written.  An output path holding a file of another kind (not HDF5, or HDF5
of another format) is refused unless ``--force`` is given; ``derivs analyze
--out`` also refuses a pipeline's results file (it would drop its stored
runs, equilibrium, series and fits) unless ``--force``.  A results file of
``derivs run`` follows the resume rules (docs/pipeline.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from derivs.aero import AERO_MODELS
from derivs.flight.models import FLIGHT_MODELS
from flapcfd.cli import dispatch, wrapped
from flapcfd.config import ConfigError

#: Rough wall seconds per wing-beat cycle of one CFD evaluation on one core of
#: a 2-core machine (docs/solver-performance.md, 30 sub-iterations per step),
#: for the plan `derivs run --aero cfd` prints before it starts.
_SECONDS_PER_CYCLE = {"smoke": 2.0, "coarse": 90.0, "medium": 600.0, "fine": 2000.0,
                      "paper": 4000.0}
#: Cycles one evaluation typically runs: 7.4 on average in the smoke 3-point
#: pipeline whose series runs end on their settled response (2-15 cycles).
_CYCLES_PER_EVALUATION = 8


def _cmd_analyze(args: argparse.Namespace) -> int:
    import json

    from derivs.linear import analyze
    from derivs.linear_report import format_report, write_figures
    from derivs.resultsfile import (
        FORMAT,
        load_derivative_set,
        open_results,
        stored_settings,
        write_results,
    )
    from flapcfd.io.h5 import check_output

    src = Path(args.file)
    if args.out and src.is_file() and Path(args.out).resolve() == src.resolve():
        raise ConfigError(f"{args.out}: is the input file; write the analysis to another file")
    dset = load_derivative_set(src)
    settings = stored_settings(src)
    if args.out:
        out = check_output(args.out, FORMAT, force=args.force, what="derivs results file")
        if out.exists() and not args.force:
            with open_results(out) as f:
                pipeline = [g for g in ("runs", "equilibrium", "series", "fits") if g in f]
            if pipeline:
                raise ConfigError(
                    f"--out {out}: is a pipeline's results file; writing the analysis there "
                    f"would drop its {', '.join(pipeline)} (write it to another file, or add "
                    "--force to replace the file)")
    figures = args.figures
    if figures == "" or (figures is None and args.out):  # the default folder
        figures = (str(Path(args.out).with_suffix("")) if args.out
                   else (dset.name or Path(args.file).stem)) + "_figures"
    if figures:
        check_output(figures, None, folder=True, option="--figures")
    if args.mat:
        check_output(args.mat, None, force=True, option="--mat")
    analysis = analyze(dset, settings)
    written: list[str] = []
    if args.out:
        write_results(args.out, dset, analysis)
        written.append(args.out)
    if figures:
        written += [str(p) for p in write_figures(analysis, figures)]
    if args.mat:
        from derivs.linear.export import write_mat

        write_mat(args.mat, analysis.model, m_plus=dset.m_plus, Iy_plus=dset.Iy_plus,
                  g_plus=dset.g_plus, wingbeat_frequency_hz=dset.wingbeat_frequency_hz,
                  gains={name: d.K for name, d in analysis.designs.items()})
        written.append(str(args.mat))
    if args.json:
        from derivs._version import summary_header

        summary = {**summary_header("derivs-analysis-summary"), **analysis.summary()}
        summary["derivatives"] = dset.summary()
        summary["source"] = dset.source
        summary["files"] = written
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(format_report(dset, analysis), end="")
        for path in written:
            print(f"wrote {path}")
    return 0


def _stored_runs(out: Path) -> str:
    """How many finished runs ``out`` keeps, as words."""
    from derivs.resultsfile import open_results, run_keys

    try:
        with open_results(out) as f:
            n = len(run_keys(f))
    except (ConfigError, OSError):
        return f"{out} holds no finished runs"
    return f"the {n} finished run(s) stored in {out} are kept"


def _resume_command(args: argparse.Namespace, out: Path) -> str:
    import shlex

    argv = ["derivs", "run", args.case]
    if args.level:
        argv += ["--level", args.level]
    argv += ["--aero", args.aero, "--out", str(out)]
    return shlex.join(argv)


def _cfd_plan(dcase, comm) -> str:
    """What ``derivs run --aero cfd`` is about to do, and about how long it takes."""
    level = dcase.case["cfd"]["level"]
    ranks = 1 if comm is None else comm.Get_size()
    n = dcase.series.n_points + 4  # the series, and a trim of a base point and 3 columns or so
    text = (f"[derivs] the CFD pipeline on grid level {level!r}: about {n} CFD evaluations "
            f"(a trim, then {dcase.series.n_points} series points), each run until periodic "
            f"(typically 3-8 wing beats), on {ranks} process(es)")
    per_cycle = _SECONDS_PER_CYCLE.get(level)
    if per_cycle is not None:
        hours = n * _CYCLES_PER_EVALUATION * per_cycle / ranks / 3600.0
        took = f"{hours * 60:.0f} min" if hours < 1.5 else f"{hours:.1f} h"
        text += (f"; expect roughly {took} on a 2-core machine (the log's estimate after the "
                 "first evaluations is better)")
    return text + ("; stop it with Ctrl-C and run the same command again to resume.  For the "
                   "same pipeline in seconds use --aero quasi-steady.")


def _cmd_run(args: argparse.Namespace) -> int:

    from derivs.aero import EvaluationFailed, make_model
    from derivs.case import load_derivs_case
    from derivs.parallel import PipelineError, mpi_world
    from derivs.pipeline import default_output, log_stderr, run_pipeline, with_level
    from derivs.resultsfile import FORMAT
    from derivs.store import StoreLockedError, StoreMismatchError
    from derivs.trim import TrimError
    from flapcfd.io.h5 import WriteFailed, check_output, file_format
    from flapcfd.mesh.grid import get_level

    comm = mpi_world()
    rank = 0 if comm is None else comm.Get_rank()
    # everything is checked before a file is created
    dcase = with_level(load_derivs_case(args.case), args.level)
    if args.aero == "cfd" or args.level:
        try:
            get_level(dcase.case["cfd"]["level"])
        except ConfigError as exc:
            opt = f"--level {args.level}" if args.level else f"{args.case}: cfd.level"
            raise ConfigError(f"{opt}: {exc}") from None
    out = Path(args.out) if args.out else default_output(dcase.name, args.aero, args.level)
    check_output(out, FORMAT, force=args.force, what="derivs results file")
    if args.compare:  # read before anything is written: a bad file stops here
        from derivs.resultsfile import load_derivative_set

        if Path(args.compare).resolve() == out.resolve():
            raise ConfigError(f"--compare {args.compare}: is the --out file itself")
        load_derivative_set(args.compare)
    runs_dir = out.with_suffix(".runs")
    check_output(runs_dir, None, folder=True, option="--out")
    if args.force and rank == 0 and out.exists() and file_format(out) != FORMAT:
        out.unlink()
    runs_existed = runs_dir.exists()
    model = make_model(args.aero, dcase.case, args.level, runs_dir)
    if args.aero == "cfd" and rank == 0 and not args.quiet:
        print(_cfd_plan(dcase, comm), file=sys.stderr, flush=True)
    log = (lambda line: None) if args.quiet else log_stderr
    try:
        result = run_pipeline(dcase, model, out, comm=comm, log=log, compare=args.compare)
    except (StoreLockedError, StoreMismatchError, TrimError, PipelineError,
            EvaluationFailed) as exc:
        if rank == 0:
            print(f"derivs: error: {exc}", file=sys.stderr)
        return 1
    except WriteFailed as exc:
        if rank == 0:
            print(f"derivs: error: {exc}; {_stored_runs(out)}: free some space and run the "
                  f"same command again to resume ({_resume_command(args, out)})",
                  file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if rank == 0:
            print(f"derivs run: interrupted; {_stored_runs(out)} (a CFD run cut short "
                  f"continues from its checkpoint in {runs_dir}). To resume, run the same "
                  f"command again:\n  {_resume_command(args, out)}", file=sys.stderr)
        return 130
    finally:
        if rank == 0 and not runs_existed and runs_dir.is_dir() and not any(runs_dir.iterdir()):
            runs_dir.rmdir()
    if result is None:  # a worker rank
        return 0
    print(result.to_json() if args.json else result.text_summary(), end="\n" if args.json else "")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:

    from derivs.report import default_report_dir, write_report
    from flapcfd.io.h5 import check_output

    folder = Path(args.out) if args.out else default_report_dir(Path(args.results))
    check_output(folder, None, folder=True)
    path = write_report(args.results, args.out, args.published, figures=not args.no_figures)
    print(f"wrote {path}")
    return 0


def _initial(text: str) -> dict[str, float]:
    """``u=0.005,q=-0.01`` -> {"u": 0.005, "q": -0.01} (theta in rad)."""
    from derivs.problem import STATES

    out: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, eq, value = part.partition("=")
        name = name.strip().removeprefix("delta_").removesuffix("_plus")
        if not eq or name not in STATES:
            raise ConfigError(f"--initial {text}: {part!r} is not STATE=VALUE with STATE one of "
                              + ", ".join(STATES))
        try:
            out[name] = float(value)
        except ValueError:
            raise ConfigError(f"--initial {text}: {value!r} is not a number") from None
    return out


def _cmd_simulate(args: argparse.Namespace) -> int:
    import json

    from derivs.aero import EvaluationFailed
    from derivs.case import load_derivs_case
    from derivs.flight.figures import write_flight_figures
    from derivs.flight.simfile import load_source, run_simulation
    from derivs.flight.simulate import FlightSettings
    from derivs.pipeline import log_stderr

    dcase = load_derivs_case(args.case)
    log = (lambda line: None) if (args.quiet or args.json) else log_stderr
    try:
        settings = FlightSettings(
            beats=args.beats, initial=_initial(args.initial), hold_beats=args.hold,
            steps_per_beat=args.steps_per_beat, blend=args.blend, fit_skip=args.fit_skip)
    except ValueError as exc:
        raise ConfigError(f"derivs simulate: {exc}") from None
    source = load_source(dcase, args.source, args.aero, log)
    try:
        result = run_simulation(dcase, args.aero, settings, source=source, control=args.control,
                                control_limit_deg=args.limit, level=args.level, out=args.out,
                                force=args.force, threads=args.threads, progress=log)
    except EvaluationFailed as exc:
        print(f"derivs: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"derivs simulate: {exc or 'interrupted'}", file=sys.stderr)
        return 130
    if args.figures is not None:
        folder = Path(args.figures) if args.figures else (
            Path(args.out).with_suffix("") if args.out else Path(f"{dcase.name}-flight"))
        if not args.figures:
            folder = folder.with_name(folder.name + "_figures")
        ref = dcase.case.ref
        for path in write_flight_figures(result, folder, ref.n, 1e3 * ref.U * ref.t_w,
                                         _flight_text(result)):
            log(f"wrote {path}")
    if args.json:
        print(json.dumps(result.summary(), allow_nan=False))
        return 0
    print(_flight_text(result))
    return 0


def _flight_text(r) -> str:
    import math

    s = r.settings
    lines = [f"free flight, {r.aero}, {s.beats} wing beats after the release"
             + (f" ({s.hold_beats} held)" if s.hold_beats else "")
             + f", {s.steps_per_beat} steps per beat, {r.wall_s:.1f} s"]
    y = r.beat_start[-1]
    lines.append("state at the end (less the hover oscillation): " + ", ".join(
        f"{k} {v:+.5f}" for k, v in zip(("u+", "w+", "q+", "theta"), y)))
    if r.fit is not None:
        per = f", period {r.fit.period:.2f} wing beats" if r.fit.period else ""
        lines.append(f"fitted to the beat means (beats {r.fit.beats[0] + 1}-{r.fit.beats[1] + 1}): "
                     f"oscillation growth rate {r.fit.growth_rate:+.4f} per wing beat{per}; "
                     f"slowest rate {r.fit.dominant:+.4f}")
    for key, label in (("open_loop", "linear model, open loop"),
                       ("design", "design, continuous feedback"),
                       ("sampled", "design, updated once per beat")):
        if key in r.eigenvalues:
            ev = r.eigenvalues[key]
            lines.append(f"{label}: " + ", ".join(
                f"{z.real:+.4f}{z.imag:+.4f}i" if abs(z.imag) > 1e-12 else f"{z.real:+.4f}"
                for z in ev))
    wb = r.within_beat
    lines.append("within-beat oscillation (peak to peak): " + ", ".join(
        f"{k} {wb[k]:.2e}" for k in ("u", "w", "q"))
        + f", theta {math.degrees(wb['theta']):.3f} deg")
    lines += [f"note: {n}" for n in r.notes]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The ``derivs`` argument parser, with the ``analyze``, ``run`` and
    ``report`` subcommands (``--aero`` choices from :data:`derivs.aero.AERO_MODELS`)."""
    from derivs import __version__

    raw = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(
        prog="derivs", formatter_class=raw,
        description=wrapped("Stability and control derivatives of a hovering insect and its "
                            "linear flight dynamics: the whole pipeline from a case file "
                            "(derivs run: trim, series, fits, derivatives, analysis), the "
                            "analysis of a derivative set (derivs analyze), a report of a "
                            "results file (derivs report) and free flight (derivs simulate)."),
        epilog="examples:\n"
        "  derivs run cases/hoverfly.toml --aero quasi-steady        # seconds\n"
        "  mpiexec -n 2 derivs run cases/hoverfly.toml --aero cfd --level smoke  # minutes\n"
        "  derivs analyze cases/hoverfly-published-derivatives.toml --figures --mat model.mat\n"
        "  derivs report results/hoverfly-cfd-smoke.h5\n"
        "docs: docs/pipeline.md, docs/method.md, docs/python-api.md, docs/case-files.md")
    p.add_argument("--version", action="version", version=f"derivs {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    a = sub.add_parser(
        "analyze", formatter_class=raw,
        help="linear flight-dynamics analysis of a derivative set",
        description=wrapped("The linear analysis of a derivative set (TOML, or the "
                            "derivatives of a results file): system and control matrices, "
                            "natural modes with damping ratio and natural frequency, modal "
                            "decomposition, controllability, feedback designs (gains c = +K x) "
                            "and responses; printed as a report, or as JSON."),
        epilog="example:\n  derivs analyze cases/hoverfly-published-derivatives.toml "
        "--out hoverfly.h5 --mat hoverfly.mat")
    a.add_argument("file", help="derivative set (TOML) or a results HDF5 file")
    a.add_argument("--out", help="write the derivatives and the analysis to this HDF5 file")
    a.add_argument(
        "--figures", nargs="?", const="", metavar="DIR",
        help="write PNG figures into DIR (without DIR: OUT without .h5 + '_figures' with "
        "--out, else <set name>_figures; with --out they are written anyway)",
    )
    a.add_argument("--mat", metavar="FILE",
                   help="write the linear model as a MATLAB file: A, B, state and input names "
                   "and units, the scaling and every design's gains (c = +K x)")
    a.add_argument("--json", action="store_true", help="print a JSON summary to stdout")
    a.add_argument("--force", action="store_true",
                   help="replace an --out file of another kind, or a pipeline's results file")
    a.set_defaults(func=_cmd_analyze)

    r = sub.add_parser(
        "run", formatter_class=raw, help="trim, series, derivatives and analysis from a case",
        description=wrapped("The whole pipeline of a case: the trim (αd, αu, φ̄ that balance "
                            "the weight), the series in u, w, q and the four controls, their "
                            "fits, the stability and control derivatives and the linear "
                            "analysis, into one results file.  Every finished evaluation is "
                            "stored at once: run the same command again after an interruption "
                            "to resume.  With the CFD (the default) it says before it starts "
                            "what it will do and roughly how long it takes; under mpiexec the "
                            "evaluations are spread over the processes."),
        epilog="examples:\n"
        "  derivs run cases/hoverfly.toml --aero quasi-steady --json\n"
        "  mpiexec -n 2 derivs run cases/hoverfly.toml --aero cfd --level smoke\n"
        "grid levels: smoke (minutes), coarse (hours), medium, fine, paper (grids/levels.toml)")
    r.add_argument("case", help="case file (TOML)")
    r.add_argument("--level", help="CFD grid level (smoke, coarse, medium, fine, paper); "
                   "default: the case's [cfd] level")
    r.add_argument("--aero", default="cfd", choices=list(AERO_MODELS),
                   help="aerodynamic model: cfd (default; minutes to hours), quasi-steady "
                   "(seconds), analytic (a test stand-in)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--out", default=None,
                   help="results HDF5 file, also the run store a killed run resumes from "
                        "(default: results/<case>-<aero>[-<level>].h5)")
    r.add_argument("--json", action="store_true", help="print a JSON summary to stdout")
    r.add_argument("--compare", metavar="OTHER",
                   help="another grid level's results file (or a derivative set): each "
                   "derivative's change from it is the 'level' part of its error bar "
                   "(a finished --out is only replayed, in seconds)")
    r.add_argument("--force", action="store_true",
                   help="replace an --out file of another kind (not a derivs results file)")
    r.set_defaults(func=_cmd_run)

    rep = sub.add_parser(
        "report", formatter_class=raw, help="write a report with figures from a results file",
        description=wrapped("A Markdown report of a results file: equilibrium, series with "
                            "their fits, derivatives beside a published set, the analysis, and "
                            "figures."),
        epilog="example:\n  derivs report results/hoverfly-cfd-smoke.h5 --published "
        "cases/hoverfly-published-derivatives.toml")
    rep.add_argument("results", help="results HDF5 file")
    rep.add_argument("--out", help="folder for the report (default: <results>-report/ beside "
                                   "the file)")
    rep.add_argument("--published", help="derivative set to compare with (default: "
                                         "<case folder>/<case>-published-derivatives.toml)")
    rep.add_argument("--no-figures", action="store_true", help="tables only, no PNG figures")
    rep.set_defaults(func=_cmd_report)

    sim = sub.add_parser(
        "simulate", formatter_class=raw,
        help="fly the insect: body equations of motion coupled with the aerodynamics",
        description=wrapped("Free flight in the longitudinal plane: the body's nonlinear "
                            "equations of motion coupled at every time step with the wings' "
                            "loads (the quasi-steady model, the CFD or the analytic stand-in), "
                            "released from the trimmed equilibrium with a disturbance, open "
                            "loop or with the state feedback of a design of derivs analyze "
                            "(controls updated once per wing beat).  Prints the fitted growth "
                            "rate and period beside the linear model's eigenvalues; the file "
                            "holds the histories, the linear prediction and a checkpoint per "
                            "beat (run the same command again to continue or extend it)."),
        epilog="examples:\n"
        "  derivs simulate cases/hoverfly.toml --aero quasi-steady --beats 40 --initial u=0.005\n"
        "  derivs simulate cases/hoverfly.toml --aero quasi-steady --beats 30 --initial u=0.005 "
        "--control Phi+phi_bar --figures\n"
        "  derivs simulate cases/hoverfly.toml --aero cfd --from results/hoverfly-cfd-smoke.h5 "
        "--beats 40 --initial u=0.005 --out flight.h5\n"
        "designs: Phi+phi_bar (the study's), alpha1+phi_bar, Phi+alpha2, alpha1+alpha2, "
        "placement, lqr; docs: docs/free-flight.md")
    sim.add_argument("case", help="case file (TOML)")
    sim.add_argument("--aero", default="quasi-steady", choices=list(FLIGHT_MODELS),
                     help="aerodynamic model (default quasi-steady: seconds; cfd: the level's "
                     "cost per beat)")
    sim.add_argument("--from", dest="source", metavar="RESULTS",
                     help="results file of derivs run (equilibrium, derivatives, designs; for "
                     "cfd also the equilibrium's periodic flow from its run store), or a "
                     "derivative set for --aero analytic; default: the case's quasi-steady "
                     "pipeline, run now")
    sim.add_argument("--level", help="CFD grid level (default: the results file's)")
    sim.add_argument("--beats", type=int, required=True, help="wing beats after the release")
    sim.add_argument("--initial", default="", metavar="STATE=VALUE,...",
                     help="disturbance at the release, e.g. u=0.005,q=-0.01 (u, w in U, q in "
                     "1/t_w, theta in rad)")
    sim.add_argument("--control", default="none", metavar="DESIGN",
                     help="feedback design of the analysis, or none (default)")
    sim.add_argument("--limit", type=float, default=10.0, metavar="DEG",
                     help="largest |control| the controller may ask for, degrees (default 10)")
    sim.add_argument("--blend", type=float, default=0.25, metavar="BEATS",
                     help="each control update is blended in over this part of the beat "
                     "(default 0.25)")
    sim.add_argument("--hold", type=int, default=0, metavar="BEATS",
                     help="hold the body at rest for this many beats before the release")
    sim.add_argument("--steps-per-beat", type=int, default=96,
                     help="time steps per beat of the quasi-steady and analytic models "
                     "(default 96; the CFD uses its level's)")
    sim.add_argument("--fit-skip", type=int, default=2, metavar="BEATS",
                     help="beats after the release left out of the growth-rate fit (default 2)")
    sim.add_argument("--threads", type=int, default=0, help="numba threads of the CFD (0: all)")
    sim.add_argument("--out", help="simulation HDF5 file (checkpoint per beat; resumed by the "
                     "same command)")
    sim.add_argument("--figures", nargs="?", const="", metavar="DIR",
                     help="write states.png, controls.png, path.png and report.md into DIR "
                     "(without DIR: OUT without .h5 + '_figures')")
    sim.add_argument("--quiet", action="store_true", help="no progress lines")
    sim.add_argument("--json", action="store_true", help="print a JSON summary to stdout")
    sim.add_argument("--force", action="store_true",
                     help="replace an --out file of another kind or of another flight")
    sim.set_defaults(func=_cmd_simulate)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the ``derivs`` command.

    Parameters
    ----------
    argv
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success; 1 when ``run`` fails (another pipeline
        writes the file, the file holds runs of other settings, the trim did
        not converge, an evaluation failed or diverged, the model is not
        available, a file cannot be written); 2 for an error in an input
        file, an option or an output path (naming the file and key); 130
        when ``run`` was interrupted (the message gives the command that
        resumes it).  The error is one line on standard error.
    """
    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
