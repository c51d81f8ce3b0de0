"""The ``derivs`` command: verb subcommands that parse arguments and call
the library API, nothing more.

    derivs analyze FILE [--out results.h5] [--figures DIR] [--json]
    derivs run CASE [--level L] [--aero cfd|quasi-steady|...] [--out results.h5] [--json]
    derivs report results.h5 [--out DIR] [--published FILE] [--no-figures]
"""

from __future__ import annotations

import argparse
import sys

from flapcfd.cli import dispatch
from flapcfd.config import ConfigError

from derivs.aero import AERO_MODELS


def _cmd_analyze(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from derivs.linear import analyze
    from derivs.resultsfile import load_derivative_set, stored_settings, write_results
    from derivs.linear_report import format_report, write_figures

    src = Path(args.file)
    if args.out and src.is_file() and Path(args.out).resolve() == src.resolve():
        raise ConfigError(f"{args.out}: is the input file; write the analysis to another file")
    dset = load_derivative_set(src)
    analysis = analyze(dset, stored_settings(src))
    written: list[str] = []
    if args.out:
        write_results(args.out, dset, analysis)
        written.append(args.out)
    figures = args.figures
    if figures is None and args.out:
        figures = str(Path(args.out).with_suffix("")) + "_figures"
    if figures:
        written += [str(p) for p in write_figures(analysis, figures)]
    if args.json:
        summary = analysis.summary()
        summary["source"] = dset.source
        summary["files"] = written
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(format_report(dset, analysis), end="")
        for path in written:
            print(f"wrote {path}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from derivs.aero import make_model
    from derivs.case import load_derivs_case
    from derivs.parallel import PipelineError, mpi_world
    from derivs.pipeline import default_output, run_pipeline, with_level
    from derivs.store import StoreLockedError, StoreMismatchError
    from derivs.trim import TrimError

    comm = mpi_world()
    rank = 0 if comm is None else comm.Get_rank()
    try:
        dcase = with_level(load_derivs_case(args.case), args.level)
        out = Path(args.out) if args.out else default_output(dcase.name, args.aero, args.level)
        model = make_model(args.aero, dcase.case, args.level, out.with_suffix(".runs"))
        result = run_pipeline(dcase, model, out, comm=comm)
    except (StoreLockedError, StoreMismatchError, TrimError, PipelineError) as exc:
        if rank == 0:
            print(f"derivs: error: {exc}", file=sys.stderr)
        return 1
    if result is None:  # a worker rank
        return 0
    print(result.to_json() if args.json else result.text_summary(), end="\n" if args.json else "")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from derivs.report import write_report

    path = write_report(args.results, args.out, args.published, figures=not args.no_figures)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``derivs`` argument parser, with the ``analyze``, ``run`` and
    ``report`` subcommands (``--aero`` choices from :data:`derivs.aero.AERO_MODELS`)."""
    p = argparse.ArgumentParser(prog="derivs", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    a = sub.add_parser("analyze", help="linear flight-dynamics analysis of a derivative set")
    a.add_argument("file", help="derivative set (TOML) or a results HDF5 file")
    a.add_argument("--out", help="write the derivatives and the analysis to this HDF5 file")
    a.add_argument(
        "--figures",
        help="write PNG figures into this folder (default with --out: OUT without .h5 + "
        "'_figures')",
    )
    a.add_argument("--json", action="store_true", help="print a JSON summary to stdout")
    a.set_defaults(func=_cmd_analyze)

    r = sub.add_parser("run", help="trim, series, derivatives and analysis from a case")
    r.add_argument("case", help="case file (TOML)")
    r.add_argument("--level", help="grid level; default: the case's")
    r.add_argument("--aero", default="cfd", choices=list(AERO_MODELS),
                   help="aerodynamic model (default: cfd)")
    r.add_argument("--out", default=None,
                   help="results HDF5 file, also the run store a killed run resumes from "
                        "(default: results/<case>-<aero>[-<level>].h5)")
    r.add_argument("--json", action="store_true", help="print a JSON summary to stdout")
    r.set_defaults(func=_cmd_run)

    rep = sub.add_parser("report", help="write a report with figures from a results file")
    rep.add_argument("results", help="results HDF5 file")
    rep.add_argument("--out", help="folder for the report (default: <results>-report/ beside "
                                   "the file)")
    rep.add_argument("--published", help="derivative set to compare with (default: "
                                         "<case folder>/<case>-published-derivatives.toml)")
    rep.add_argument("--no-figures", action="store_true", help="tables only, no PNG figures")
    rep.set_defaults(func=_cmd_report)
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
        not converge, an evaluation failed, the model is not available); 2
        for an error in an input file (naming the file and key).  The error
        is one line on standard error.
    """
    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
