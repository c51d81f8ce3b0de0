"""Cost of free flight against a plain CFD run: one wing beat of the CFD with
the body held (the pipeline's runs) and one with the body free and coupled
(``derivs simulate --aero cfd``), from the same periodic flow, on the same
machine in the same process.

    python benchmarks/bench_flight.py [--levels smoke,coarse] [--beats 1] [--threads 0]

The flow is first run from rest for ``--warm`` cycles (body held) and saved;
both timed runs start from it.  Printed per level: steps per beat, mean
sub-iterations per step, wall seconds per beat, seconds per sub-iteration,
and the coupled/held ratios.  The per-beat ratio includes the coupled flow's
own (slightly different) sub-iteration count; the per-sub-iteration ratio
is the coupling's overhead alone.  A timing, never an assertion.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from derivs.case import load_derivs_case
from derivs.flight.body import RigidBody
from derivs.flight.control import ControlSchedule
from derivs.flight.models import BodyTrack, CFDFlight, ControlTrack, base_kinematics
from derivs.flight.simulate import Flight, FlightSettings
from derivs.problem import EvalPoint, kinematics_for
from flapcfd.solver.run import CfdRun, make_setup
from flapcfd.io.runfile import read_record
from flapcfd.wing.kinematics import FreeKinematics

ROOT = Path(__file__).resolve().parents[1]


def bench_level(dcase, level: str, beats: int, warm: int, threads: int, tmp: Path) -> dict:
    case = dcase.case.with_values(cfd={"level": level})
    point = EvalPoint.from_case(case)
    kin = base_kinematics(kinematics_for(case, point))
    flow = tmp / f"{level}-flow.h5"
    CfdRun(case, level, out=flow, progress=None, motion=kin, threads=threads).run(cycles=warm)

    held = make_setup(case, level, kin, threads)
    state = dict(read_record(flow).state)
    state["t"], state["step"] = 0.0, 0
    held.solver.load_state(state)
    spb = held.steps_per_cycle
    n_sub = 0
    start = time.perf_counter()
    for _ in range(beats * spb):
        n_sub += held.solver.step().n_sub
        held.solver.loads()
    t_held = time.perf_counter() - start

    ref = case.ref
    schedule, track = ControlSchedule(0.25), BodyTrack(ref.tau_c)
    motion = FreeKinematics(kin, ControlTrack(schedule, ref.tau_c), track)
    model = CFDFlight(motion, case, level, flow, threads)
    flight = Flight(FlightSettings(beats=beats, initial={"u": 0.005}, steps_per_beat=spb),
                    RigidBody.from_reference(ref), model, track, schedule)
    start = time.perf_counter()
    flight.run()
    t_free = time.perf_counter() - start
    n_free = float(np.nansum(flight.history.column("n_sub")))
    return {"level": level, "spb": spb, "threads": held.solver.threads,
            "sub_held": n_sub / (beats * spb), "sub_free": n_free / (beats * spb),
            "s_beat_held": t_held / beats, "s_beat_free": t_free / beats,
            "s_sub_held": t_held / n_sub, "s_sub_free": t_free / n_free}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="smoke")
    ap.add_argument("--beats", type=int, default=1)
    ap.add_argument("--warm", type=int, default=1, help="cycles from rest before timing")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--case", default=str(ROOT / "cases" / "hoverfly.toml"))
    args = ap.parse_args()
    dcase = load_derivs_case(args.case)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min), threads cap {args.threads or 'all'}")
    print(f"{'level':7s} {'steps':>5s} {'thr':>3s} {'sub/step held':>13s} {'free':>6s} "
          f"{'s/beat held':>11s} {'free':>7s} {'ratio':>6s} {'ms/sub held':>11s} {'free':>7s} "
          f"{'ratio':>6s}")
    with tempfile.TemporaryDirectory() as tmp:
        for level in args.levels.split(","):
            r = bench_level(dcase, level, args.beats, args.warm, args.threads, Path(tmp))
            print(f"{r['level']:7s} {r['spb']:5d} {r['threads']:3d} {r['sub_held']:13.1f} "
                  f"{r['sub_free']:6.1f} {r['s_beat_held']:11.2f} {r['s_beat_free']:7.2f} "
                  f"{r['s_beat_free'] / r['s_beat_held']:6.3f} {1e3 * r['s_sub_held']:11.3f} "
                  f"{1e3 * r['s_sub_free']:7.3f} {r['s_sub_free'] / r['s_sub_held']:6.3f}",
                  flush=True)


if __name__ == "__main__":
    main()
