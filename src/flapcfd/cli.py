"""The ``flapcfd`` command: the grid generator and the flow solver of a case.

    flapcfd grid CASE --level L [--out grid.h5] [--plot3d P] [--openfoam DIR] [--png P]
                 [--json] [--force]
    flapcfd run  CASE --level L [--cycles N] [--out run.h5] [--restart run.h5]
                 [--initial-flow other.h5] [--fields-at 0.25,0.5 [--fields-out P]] [--json]
                 [--force]
    flapcfd compile CASE

Every option, the case and the grid level are checked before anything is
computed or written; an output path that holds a file of another kind (not
HDF5, or HDF5 of another format) is refused unless ``--force`` is given.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from flapcfd.config import CommandError, ConfigError


def _cmd_grid(args: argparse.Namespace) -> int:
    from flapcfd.case import load_case
    from flapcfd.io.gridfile import GRID_FORMAT, write_grid, write_plot3d
    from flapcfd.io.h5 import check_output
    from flapcfd.mesh.grid import build_grid, get_level
    from flapcfd.mesh.metrics import compute_metrics
    from flapcfd.mesh.plots import plot_grid
    from flapcfd.mesh.quality import format_quality, quality
    from flapcfd.wing.geometry import Wing

    case = load_case(args.case)
    level = get_level(args.level or case["cfd"]["level"])
    if args.out:
        check_output(args.out, GRID_FORMAT, force=args.force, what="flapcfd grid file")
    for opt, path in (("--plot3d", args.plot3d), ("--png", args.png)):
        if path:
            check_output(path, None, force=True, option=opt)
    if args.openfoam:
        check_output(args.openfoam, None, option="--openfoam", folder=True)
    wing = Wing.from_case(case)
    grid = build_grid(case, level)
    m, err = wing.planform.moments, wing.planform.errors()
    if not args.json:
        print(
        f"planform ({wing.planform.kind}): S = {m['S']:.5f} c^2 ({100 * err['S']:+.3f} %), "
        f"c = {m['cbar']:.5f} ({100 * err['cbar']:+.3f} %), "
        f"r2/R = {m['r2_hat']:.5f} ({100 * err['r2_hat']:+.3f} %) against the case"
        )
    q = quality(grid, compute_metrics(grid.nodes))
    if args.json:
        print(_summary("flapcfd-grid-quality", case=case.name, level=level.name, planform=m,
                       planform_errors=err, quality=q))
    else:
        print(format_quality(q))
    if args.out:
        write_grid(grid, args.out, case)
        print(f"wrote {args.out}")
    if args.plot3d:
        write_plot3d(grid, args.plot3d)
        print(f"wrote {args.plot3d} (PLOT3D whole-format ASCII, units of the mean chord)")
    if args.openfoam:
        from flapcfd.io.openfoam import write_openfoam

        mesh = write_openfoam(grid, args.openfoam)
        counts = ", ".join(f"{name} {n}" for name, (_, n) in mesh.patches.items())
        print(f"wrote {args.openfoam}/constant/polyMesh (OpenFOAM, ASCII, units of the mean "
              f"chord): {mesh.n_cells} cells, {len(mesh.points)} points, "
              f"{mesh.n_internal_faces} internal faces, patches {counts}")
    if args.png:
        plot_grid(grid, wing, args.png)
        print(f"wrote {args.png}")
    return 0


def _plain(obj):
    """A JSON-able copy of a summary (numpy numbers and arrays to Python)."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _summary(kind: str, **fields) -> str:
    import json

    from flapcfd import __version__

    return json.dumps({"format": kind, "format_version": 1, "creator": "flapcfd",
                       "creator_version": __version__, **_plain(fields)}, indent=2,
                      allow_nan=True)


def wrapped(text: str) -> str:
    """A help paragraph wrapped to 79 columns (for the raw-description formatter)."""
    import textwrap

    return textwrap.fill(text, 79)


def _cmd_compile(args: argparse.Namespace) -> int:
    import os
    import time

    from flapcfd.case import load_case
    from flapcfd.solver.run import make_setup
    from flapcfd.solver.transfer import interpolate_cells

    case = load_case(args.case)
    print("compiling the solver kernels (or loading them from numba's cache): about 2-4 min "
          "on 2 cores the first time, seconds afterwards", flush=True)
    t0 = time.perf_counter()
    setup = make_setup(case, "smoke")
    for _ in range(2):
        setup.solver.step()
    xc = setup.solver.fields()["xc"]  # the transfer between levels (--initial-flow)
    interpolate_cells(xc, [xc], xc[:2, :2, :2])
    cache = os.environ.get("NUMBA_CACHE_DIR", "numba's default cache (__pycache__ beside the "
                           "installed modules)")
    print(f"solver kernels ready in {time.perf_counter() - t0:.0f} s, cached in {cache}; "
          "runs now start at once")
    return 0


def _phases(text: str) -> list[float]:
    try:
        phases = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected numbers separated by commas") from None
    if not phases or not all(0.0 <= x <= 1.0 for x in phases):
        raise argparse.ArgumentTypeError(f"{text!r}: phases must lie in [0, 1] (cycles)")
    return phases


def _whole(lo: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number") from None
        if n < lo:
            raise argparse.ArgumentTypeError(f"{n}: must be at least {lo}")
        return n

    return parse


def _cmd_run(args: argparse.Namespace) -> int:
    from functools import partial
    from pathlib import Path

    from flapcfd.case import load_case
    from flapcfd.io.h5 import check_output
    from flapcfd.io.runfile import RUN_FORMAT
    from flapcfd.mesh.grid import get_level
    from flapcfd.solver.run import RunDiverged, RunInterrupted, run_case

    if args.fields_at and not (args.fields_out or args.out or args.restart):
        raise ConfigError("--fields-at needs --fields-out or --out")
    if args.restart and args.initial_flow:
        raise ConfigError("--restart and --initial-flow exclude each other: --restart "
                          "continues a run file's own run, --initial-flow starts a new run "
                          "from another run's flow")
    case = load_case(args.case)
    get_level(args.level or case["cfd"]["level"])
    for opt, path in (("--restart", args.restart), ("--initial-flow", args.initial_flow)):
        if path and not Path(path).is_file():
            raise ConfigError(f"{opt} {path}: run file not found")
    out = args.out or args.restart
    if out:
        check_output(out, RUN_FORMAT, force=args.force, what="flapcfd run file")
    if args.fields_at:
        prefix = args.fields_out or str(Path(out).with_suffix("")) + "_fields"
        check_output(prefix + ".h5", "flapcfd-fields", force=args.force,
                     option="--fields-out", what="flapcfd flow-field file")
    try:
        res = run_case(
            case, level=args.level, cycles=args.cycles, out=args.out, restart=args.restart,
            progress=None if args.quiet or args.json else partial(print, flush=True),
            checkpoint_every=args.checkpoint_every, initial_flow=args.initial_flow,
            progress_every=args.progress_every, fields_at=args.fields_at or (),
            fields_out=args.fields_out, fields_body=args.fields_body, threads=args.threads,
        )
    except RunDiverged as exc:
        print(f"flapcfd run: {exc}", file=sys.stderr)
        return 3
    except RunInterrupted as exc:
        print(f"flapcfd run: {exc}", file=sys.stderr)
        return 130
    n = len(res.cycle_CV)
    if args.json:
        print(_summary(
            "flapcfd-run-summary", case=case.name, level=res.meta["level"], cycles=n,
            steps_per_cycle=res.meta["steps_per_cycle"], periodic=bool(res.periodic),
            change=res.meta["change"] if n > 1 else None,
            cycle_means={"CV": res.cycle_CV, "CH": res.cycle_CH, "CM": res.cycle_CM},
            subiterations_per_step=float(res.meta["n_sub"].mean()),
            steps_not_converged=int((~res.meta["converged"].astype(bool)).sum()),
            wall_s=float(res.meta["wall_s"].sum()), out=res.meta.get("path")))
        return 0
    state = ("periodicity not judged (it needs 2 cycles)" if n < 2 else
             f"{'periodic' if res.periodic else 'NOT periodic'} (change of the cycle means "
             f"{res.meta['change']:.2e}, tolerance {case['cfd']['periodic_tolerance']:g})")
    print(f"{case.name} at level {res.meta['level']}: {n} cycles, {state}; "
          f"last cycle mean C_V {res.cycle_CV[-1]:+.5f}, C_H {res.cycle_CH[-1]:+.5f}, "
          f"C_M {res.cycle_CM[-1]:+.5f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``flapcfd`` argument parser, with the ``grid`` and ``run`` subcommands."""
    from flapcfd import __version__
    from flapcfd.mesh.grid import load_levels

    try:
        levels = ", ".join(load_levels())
    except ConfigError:
        levels = "see grids/levels.toml"
    raw = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(
        prog="flapcfd", formatter_class=raw,
        description=wrapped("The flow solver of a flapping wing: build the body-fitted O-H grid of a "
        "case's wing (flapcfd grid) and run the incompressible Navier-Stokes solver through "
        "its flapping and flip kinematics (flapcfd run).  Grid levels: " + levels + " (the "
        "file grids/levels.toml; FLAPCFD_GRIDS=DIR reads DIR/levels.toml)."),
        epilog="examples:\n"
        "  flapcfd grid cases/hoverfly.toml --level coarse --png grid.png\n"
        "  flapcfd run cases/hoverfly.toml --level smoke --cycles 2 --out run.h5\n"
        "  flapcfd run cases/hoverfly.toml --level smoke --restart run.h5 --cycles 4\n"
        "  flapcfd compile cases/hoverfly.toml   # numba's kernels compiled ahead, once\n"
        "docs: docs/method.md (the method), docs/solver.md, docs/grid.md, docs/hdf5-schema.md")
    p.add_argument("--version", action="version", version=f"flapcfd {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="{grid,run,compile}")

    c = sub.add_parser("compile", formatter_class=raw,
                       help="compile the solver kernels now (first run only, a few minutes)",
                       description=wrapped("Compile numba's solver kernels (or load them from its "
                       "cache) by two steps of the case on the smallest grid, so that the "
                       "first real run starts at once.  make install does it."),
                       epilog="example:\n  flapcfd compile cases/hoverfly.toml")
    c.add_argument("case", help="a case file (TOML), e.g. cases/hoverfly.toml")
    c.set_defaults(func=_cmd_compile)

    g = sub.add_parser(
        "grid", formatter_class=raw, help="generate a wing grid and print its quality report",
        description=wrapped("Build the O-H grid of the case's wing at a grid level and print its "
        "planform check and quality report; optionally write it (HDF5, PLOT3D) and draw it."),
        epilog="example:\n  flapcfd grid cases/hoverfly.toml --level smoke --out grid.h5 "
        "--plot3d grid.p3d --png grid.png\n"
        "  flapcfd grid cases/hoverfly.toml --level smoke --openfoam hoverfly-foam")
    g.add_argument("case", help="case file (TOML)")
    g.add_argument("--level", help=f"grid level ({levels}); default: the case's [cfd] level")
    g.add_argument("--json", action="store_true",
                   help="print the planform check and quality report as JSON")
    g.add_argument("--out", help="write the grid to this HDF5 file")
    g.add_argument("--plot3d", help="also write a PLOT3D whole-format ASCII grid")
    g.add_argument("--openfoam", metavar="DIR",
                   help="also write an OpenFOAM case folder with the grid's polyMesh "
                   "(DIR/constant/polyMesh; patches wing and farfield)")
    g.add_argument("--png", help="draw planform and grid slices to this PNG")
    g.add_argument("--force", action="store_true",
                   help="replace an --out file of another kind (not a grid file)")
    g.set_defaults(func=_cmd_grid)

    r = sub.add_parser(
        "run", formatter_class=raw, help="run the flow solver through the case's kinematics",
        description=wrapped("Run the flow solver through the case's flapping kinematics, cycle by "
        "cycle, until the cycle means of C_V, C_H, C_M are periodic (within [cfd] "
        "min/max_cycles) or for --cycles; prints a progress line per step and a summary per "
        "cycle, checkpoints the run file at every cycle's end, and resumes with --restart.  "
        "Ctrl-C finishes the step and writes a checkpoint."),
        epilog="examples:\n"
        "  flapcfd run cases/hoverfly.toml --level smoke --cycles 2 --out run.h5\n"
        "  flapcfd run cases/hoverfly.toml --level smoke --restart run.h5 --cycles 4\n"
        "  flapcfd run cases/hoverfly.toml --level smoke --out run.h5 --fields-at 0.25,0.5\n"
        "     (flow fields: open run_fields.pvd in ParaView)\n"
        "exit status: 0 done, 2 an error in an input or option, 3 the flow diverged, "
        "130 interrupted")
    r.add_argument("case", help="case file (TOML)")
    r.add_argument("--level", help=f"grid level ({levels}); default: the case's [cfd] level")
    r.add_argument("--cycles", type=_whole(1), help="run until exactly this many cycles are "
                   "complete (restarts included); default: until periodic, within [cfd] "
                   "min/max_cycles")
    r.add_argument("--out", default=None, help="results/checkpoint HDF5 file (default with "
                   "--restart: the restart file)")
    r.add_argument("--restart", default=None, help="resume from this run file's checkpoint "
                   "(same case, level and time step)")
    r.add_argument("--initial-flow", default=None, help="start from the flow (not the "
                   "histories) of this run file at the end of a cycle: another case's periodic "
                   "flow, on this grid and step or carried over from another level or step")
    r.add_argument("--checkpoint-every", type=_whole(0), default=0, metavar="STEPS",
                   help="also checkpoint every this many steps (default: at cycle ends only)")
    r.add_argument("--fields-at", type=_phases, metavar="PHASES", help="write the flow field "
                   "at these phases of the last cycle, e.g. 0.25,0.5 (in cycles)")
    r.add_argument("--fields-out", default=None, metavar="PREFIX", help="flow-field files "
                   "PREFIX.pvd (+ PREFIX_vtk/), PREFIX.h5 / PREFIX.xmf (default: the run "
                   "file's name + _fields)")
    r.add_argument("--fields-body", action="store_true",
                   help="also write the flow field in body axes (PREFIX_body.pvd, .xmf)")
    r.add_argument("--progress-every", type=_whole(1), default=1, metavar="STEPS",
                   help="print a progress line every this many steps (default 1)")
    r.add_argument("--threads", type=_whole(0), default=0, metavar="N",
                   help="use at most N numba threads (default 0: all of NUMBA_NUM_THREADS; "
                   "grids below 16384 cells run on one); the log says how many ran")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--json", action="store_true",
                   help="print a JSON summary at the end instead of the text (no progress)")
    r.add_argument("--force", action="store_true",
                   help="replace an --out (or flow-field) file of another kind (not a run "
                        "file); a run file at --out is replaced (or, with --restart, "
                        "continued) in any case")
    r.set_defaults(func=_cmd_run)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the ``flapcfd`` command.

    Parameters
    ----------
    argv
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success; 2 for an error in an input file or an
        option (one line on standard error naming the file and key); for
        ``run`` also 3 when the flow diverged and 130 when the run was
        interrupted (the message says what was saved and how to resume).
    """
    return dispatch(build_parser(), argv)


def dispatch(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse ``argv`` and call the chosen subcommand (its ``func`` default).

    Shared by the ``flapcfd`` and ``derivs`` commands: a
    :class:`~flapcfd.config.ConfigError` becomes one line
    ``<prog>: error: <message>`` on standard error and exit status 2, a
    :class:`~flapcfd.config.CommandError` (a file that cannot be written)
    the same line and exit status 1.

    Parameters
    ----------
    parser
        A parser whose subcommands set ``func`` (a function of the parsed
        arguments returning the exit status, ``None`` meaning 0).
    argv
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The subcommand's exit status, 2 for a ``ConfigError``, 1 for a
        ``CommandError``.
    """
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except CommandError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
