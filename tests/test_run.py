"""The run machinery (flapcfd.solver.run) driven by the fake solver of fakes.py:
histories, cycle means, periodicity, checkpoints, restarts, divergence,
interrupts.  A real-solver smoke run is at the end (marked slow)."""

import math
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from fakes import fake_factory, transient_mean
from flapcfd.io.runfile import read_record, read_run
from flapcfd.results import cycle_means, periodic_change
from flapcfd.settling import estimate_limit
from flapcfd.solver.run import (
    RestartMismatch,
    RunDiverged,
    RunInterrupted,
    SettledResponse,
    run_case,
)

N = 8
R = 0.5 ** (1 / N)  # the fake's transient halves every cycle


@pytest.fixture
def case(hoverfly_case):
    return hoverfly_case.with_values(cfd={"steps_per_cycle": N, "level": "smoke"})


def run(case, **kw):
    factory = fake_factory(**kw.pop("fake", {}))
    return run_case(case, progress=kw.pop("progress", None), setup_factory=factory, **kw)


def same_histories(a, b):
    for key in ("t", "CV", "CH", "CM", "cycle_CV", "cycle_CH", "cycle_CM"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    for key in ("n_sub", "residual0", "residual", "div", "converged", "F_w", "M_w"):
        np.testing.assert_array_equal(a.meta[key], b.meta[key], err_msg=key)


def test_history_lengths_and_times(case, tmp_path):
    res = run(case, cycles=3, out=tmp_path / "r.h5")
    assert len(res.t) == len(res.CV) == len(res.CH) == len(res.CM) == 3 * N
    np.testing.assert_array_equal(res.t, np.arange(1, 3 * N + 1) / N)
    assert len(res.cycle_CV) == len(res.cycle_CH) == len(res.cycle_CM) == 3
    assert res.meta["n_sub"].shape == (3 * N,) and res.meta["F_w"].shape == (3 * N, 3)
    assert res.meta["checkpoint"] == str(tmp_path / "r.h5")
    assert res.meta["level"] == "smoke" and res.meta["steps_per_cycle"] == N
    assert res.meta["grid_shape"] == (6, 7, 5) and res.meta["motion"] == "FakeMotion(rate=1.0)"


def test_cycle_means_are_the_analytic_means(case):
    res = run(case, cycles=4)
    m = np.array([transient_mean(c, N, R) for c in range(1, 5)])
    np.testing.assert_allclose(res.cycle_CV, 1.46 + 0.3 * m, rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.cycle_CH, 0.2 * m, rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.cycle_CM, -0.05 + 0.1 * m, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(res.cycle_CV, cycle_means(res.CV, N))
    assert res.X == res.cycle_CH[-1] and res.Z == -res.cycle_CV[-1]


def expected_stop(tol, min_cycles, max_cycles):
    """First cycle >= min_cycles whose mean changed by less than tol (CV's
    transient amplitude 0.3 is the largest of the three)."""
    for c in range(max(2, min_cycles), max_cycles + 1):
        if 0.3 * abs(transient_mean(c - 1, N, R) - transient_mean(c, N, R)) < tol:
            return c, True
    return max_cycles, False


@pytest.mark.parametrize("tol, min_cycles, max_cycles", [
    (0.005, 2, 12), (0.02, 2, 12), (0.02, 6, 12), (0.005, 2, 4),
])
def test_periodicity_stops_at_the_right_cycle(case, tol, min_cycles, max_cycles):
    c = case.with_values(cfd={"periodic_tolerance": tol, "min_cycles": min_cycles,
                              "max_cycles": max_cycles})
    res = run(c)
    stop, periodic = expected_stop(tol, min_cycles, max_cycles)
    assert len(res.cycle_CV) == stop
    assert res.periodic is periodic
    change = periodic_change(res.cycle_CV, res.cycle_CH, res.cycle_CM)
    assert (change < tol) is periodic and res.meta["change"] == change


def _analytic_means(c):
    """X+, Z+, M+ means of cycles 1..c of the fake (the transient halves every cycle)."""
    m = np.array([transient_mean(k, N, R) for k in range(1, c + 1)])
    return 0.2 * m, -(1.46 + 0.3 * m), -0.05 + 0.1 * m


@pytest.mark.parametrize("rtol, atol, min_cycles", [
    (0.02, 0.001, 2), (0.002, 0.0001, 2), (0.02, 0.001, 7), (0.5, 0.05, 2),
])
def test_settled_response_stops_when_the_response_is_known(case, rtol, atol, min_cycles):
    """The run stops at the first cycle whose response (limit estimate minus
    the reference) has an error within max(rtol |response|, atol), not before."""
    reference = (-0.1, -1.26, 0.0)  # responses 0.1, -0.2, -0.05 at the limit
    c = case.with_values(cfd={"min_cycles": min_cycles, "max_cycles": 30})
    res = run(c, stop=SettledResponse(reference, rtol, atol))

    def ok(n):
        est = [estimate_limit(v) for v in _analytic_means(n)]
        return all(e.error <= max(rtol * abs(e.value - r), atol)
                   for e, r in zip(est, reference))

    n = len(res.cycle_CV)
    assert res.periodic and n >= min_cycles and ok(n)
    assert n == max(min_cycles, 2) or not ok(n - 1)
    stop = res.meta["stop"]
    assert stop["rule"] == "response" and stop["settled"] is True
    assert stop["reference"] == list(reference) and stop["rtol"] == rtol
    # the limit is the analytic one (0, -1.46, -0.05) to within the stated error
    for value, err, exact in zip(stop["limit"], stop["error"], (0.0, -1.46, -0.05)):
        assert abs(value - exact) <= err


def test_settled_response_takes_longer_for_a_tighter_tolerance(case):
    c = case.with_values(cfd={"max_cycles": 30})
    ref = (-0.1, -1.26, 0.0)
    loose = run(c, stop=SettledResponse(ref, 0.05, 0.01))
    tight = run(c, stop=SettledResponse(ref, 0.001, 1e-5))
    assert len(loose.cycle_CV) < len(tight.cycle_CV) < 30


def test_settled_response_at_max_cycles_is_not_periodic(case, tmp_path):
    c = case.with_values(cfd={"max_cycles": 3})
    res = run(c, stop=SettledResponse((0.0, -1.46, -0.05), 1e-6, 1e-9), out=tmp_path / "r.h5")
    assert len(res.cycle_CV) == 3 and res.periodic is False
    assert res.meta["stop"]["settled"] is False
    assert read_record(tmp_path / "r.h5").periodic is False
    with pytest.raises(ValueError):
        SettledResponse((0.0, 1.0), 0.1, 0.1)
    with pytest.raises(ValueError):
        SettledResponse((0.0, 0.0, 0.0), 0.0, 0.0)


def test_cycles_overrides_the_periodicity_test(case):
    assert len(run(case, cycles=9).cycle_CV) == 9


def test_restart_reproduces_the_histories_exactly(case, tmp_path):
    straight = run(case, cycles=2, out=tmp_path / "a.h5")
    run(case, cycles=1, out=tmp_path / "b.h5")
    resumed = run(case, cycles=2, restart=tmp_path / "b.h5")
    same_histories(straight, resumed)
    a, b = read_record(tmp_path / "a.h5"), read_record(tmp_path / "b.h5")
    assert b.status == "finished" and b.steps == 2 * N
    np.testing.assert_array_equal(a.state["flow"]["u"], b.state["flow"]["u"])
    assert a.state["a"] == b.state["a"]


def test_restart_of_a_finished_run_adds_nothing(case, tmp_path):
    first = run(case, cycles=2, out=tmp_path / "a.h5")
    again = run(case, cycles=2, restart=tmp_path / "a.h5")
    same_histories(first, again)


def test_restart_may_change_run_control_keys(case, tmp_path):
    run(case, cycles=1, out=tmp_path / "a.h5")
    longer = case.with_values(cfd={"max_cycles": 3, "min_cycles": 3},
                              case={"name": "other", "description": "other words"})
    assert len(run(longer, restart=tmp_path / "a.h5").cycle_CV) == 3


def test_restart_ignores_the_quasi_steady_table(case, tmp_path):
    """[quasi_steady] never enters the flow: editing it between a kill and a
    resume keeps the CFD checkpoint (it was deleted as a mismatch before)."""
    run(case, cycles=1, out=tmp_path / "a.h5")
    edited = case.with_values(quasi_steady={"cl_rate": 2.5})
    assert len(run(edited, cycles=2, restart=tmp_path / "a.h5").cycle_CV) == 2


@pytest.mark.parametrize("change, key", [
    ({"cfd": {"beta": 20.0}}, "cfd.beta"),
    ({"kinematics": {"alpha_d_deg": 30.0}}, "kinematics.alpha_d_deg"),
    ({"cfd": {"level": "coarse"}}, "cfd.level"),
    ({"cfd": {"steps_per_cycle": 2 * N}}, "cfd.steps_per_cycle"),
    ({"body_motion": {"q_plus": 0.1}}, "body_motion.q_plus"),
])
def test_restart_from_another_case_or_level_is_refused(case, tmp_path, change, key):
    run(case, cycles=1, out=tmp_path / "a.h5")
    other = case.with_values(**change)
    with pytest.raises(RestartMismatch, match=key.replace(".", r"\.")):
        run(other, cycles=2, restart=tmp_path / "a.h5")


def test_restart_with_another_motion_is_refused(case, tmp_path):
    run(case, cycles=1, out=tmp_path / "a.h5")
    with pytest.raises(RestartMismatch, match=r"motion FakeMotion\(rate=1.0\) there"):
        run(case, cycles=2, restart=tmp_path / "a.h5", fake={"rate": 2.0})


def test_restart_from_an_explicit_level_is_checked_against_it(case, tmp_path):
    run(case, cycles=1, out=tmp_path / "a.h5", level="medium")
    with pytest.raises(RestartMismatch, match="cfd.level = 'medium' there, 'smoke' here"):
        run(case, cycles=2, restart=tmp_path / "a.h5")
    assert len(run(case, cycles=2, restart=tmp_path / "a.h5", level="medium").CV) == 2 * N


def test_initial_flow_takes_the_flow_not_the_histories(case, tmp_path):
    run(case, cycles=2, out=tmp_path / "a.h5")
    other = case.with_values(kinematics={"alpha_d_deg": 30.0})
    res = run(other, cycles=1, initial_flow=tmp_path / "a.h5", out=tmp_path / "b.h5")
    np.testing.assert_array_equal(res.t, np.arange(1, N + 1) / N)
    # the fake's transient carries on from where run a left it
    np.testing.assert_allclose(res.cycle_CV[0], 1.46 + 0.3 * transient_mean(3, N, R),
                               atol=1e-13)
    assert res.meta["initial_flow"] == str(tmp_path / "a.h5")
    assert read_record(tmp_path / "b.h5").initial_flow == str(tmp_path / "a.h5")


def test_initial_flow_must_be_at_a_cycle_end(case, tmp_path):
    # (another grid or time step is carried over: tests/test_transfer.py)
    with pytest.raises(RunInterrupted):
        run(case, cycles=2, out=tmp_path / "m.h5", fake={"interrupt_at": N + 3},
            checkpoint_every=2)
    with pytest.raises(RestartMismatch, match="end of a cycle"):
        run(case, cycles=1, initial_flow=tmp_path / "m.h5")


def test_checkpoints_at_cycle_ends_and_every_n_steps(case, tmp_path, monkeypatch):
    import flapcfd.solver.run as run_module

    written = []
    real = run_module.write_run
    monkeypatch.setattr(run_module, "write_run",
                        lambda path, rec: (written.append((rec.steps, rec.status)),
                                           real(path, rec)))
    run(case, cycles=2, out=tmp_path / "a.h5", checkpoint_every=3)
    assert written == [(3, "running"), (6, "running"), (8, "running"), (9, "running"),
                       (12, "running"), (15, "running"), (16, "finished")]


def test_divergence_names_step_and_cell_and_keeps_the_checkpoint(case, tmp_path):
    out = tmp_path / "a.h5"
    with pytest.raises(RunDiverged) as err:
        run(case, cycles=3, out=out, fake={"diverge_at": N + 5})
    msg = str(err.value)
    assert f"step {N + 5} (cycle 2, step 5 of {N})" in msg
    assert "(2, 1, 3)" in msg and err.value.cell == (2, 1, 3)
    assert f"last good checkpoint (step {N})" in msg and err.value.step == N + 5
    rec = read_record(out)
    assert rec.steps == N and np.isfinite(rec.state["flow"]["u"]).all()
    assert not (tmp_path / "a.h5.tmp").exists()


def test_residual_blowup_is_divergence(case, tmp_path):
    with pytest.raises(RunDiverged, match=r"residual blow-up.*cell \(i, j, k\)") as err:
        run(case, cycles=2, out=tmp_path / "a.h5", fake={"blowup_at": 3})
    assert err.value.step == 3 and len(err.value.cell) == 3
    assert "no checkpoint had been written" in str(err.value)
    assert not (tmp_path / "a.h5").exists()


def test_nan_loads_are_divergence(case):
    with pytest.raises(RunDiverged, match="step 4 .*non-finite loads"):
        run(case, cycles=2, fake={"nan_loads_at": 4})


def test_interrupt_between_steps_saves_the_last_step(case, tmp_path):
    out = tmp_path / "a.h5"

    def progress(line):
        if line.startswith("cycle   2 step    3/"):
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted, match=r"checkpoint of step 11 .*--restart") as err:
        run(case, cycles=3, out=out, progress=progress)
    assert err.value.step == N + 3
    rec = read_record(out)
    assert rec.steps == N + 3 and rec.status == "interrupted"
    straight = run(case, cycles=3)
    same_histories(straight, run(case, cycles=3, restart=out))


def test_interrupt_during_a_step_keeps_the_previous_checkpoint(case, tmp_path):
    out = tmp_path / "a.h5"
    with pytest.raises(RunInterrupted, match=rf"during step {N + 4}.*\(step {N}\)") as err:
        run(case, cycles=3, out=out, fake={"interrupt_at": N + 4})
    assert err.value.step == N
    assert read_record(out).steps == N
    same_histories(run(case, cycles=3), run(case, cycles=3, restart=out))


def test_progress_reports_steps_and_cycles(case):
    lines = []
    run(case, cycles=2, progress=lines.append)
    steps = [ln for ln in lines if " step " in ln and "/" in ln]
    assert len(steps) == 2 * N
    for word in ("cycle", "sub", "res", "div", "CV", "CH", "CM", "s/step"):
        assert word in steps[0]
    summaries = [ln for ln in lines if "done: mean CV" in ln]
    assert len(summaries) == 2 and "change" in summaries[1] and "sub-iterations" in summaries[1]
    lines.clear()
    run(case, cycles=1, progress=lines.append, progress_every=4)
    assert len([ln for ln in lines if ln.endswith(" s/step")]) == 2


def test_bad_arguments(case):
    with pytest.raises(ValueError, match="at least 1"):
        run(case, cycles=0)
    with pytest.raises(ValueError, match="outside"):
        run(case, cycles=1, fields_at=(1.5,), fields_out="x")
    with pytest.raises(ValueError, match="not both"):
        run(case, restart="a.h5", initial_flow="b.h5")


def test_field_output_holds_the_last_cycle(case, tmp_path):
    run(case, cycles=3, out=tmp_path / "a.h5", fields_at=(0.25, 0.0))
    with h5py.File(tmp_path / "a_fields.h5") as f:
        snaps = f["snapshots"]
        assert sorted(snaps) == ["phase_0.2500", "phase_1.0000"]
        assert snaps["phase_0.2500"].attrs["cycle"] == 3
        assert snaps["phase_0.2500"].attrs["step"] == 2 * N + 2
        assert snaps["phase_1.0000"].attrs["t"] == 3.0
    assert (tmp_path / "a_fields.xmf").is_file()


SIGINT_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from fakes import fake_factory
    from flapcfd.case import load_case
    from flapcfd.solver.run import RunInterrupted, run_case

    case = load_case({case!r}).with_values(cfd={{"steps_per_cycle": 8, "level": "smoke"}})
    try:
        run_case(case, cycles=50, out={out!r}, progress=lambda s: print(s, flush=True),
                 setup_factory=fake_factory(sleep=0.02))
    except RunInterrupted as exc:
        print("STOPPED:", exc, flush=True)
        sys.exit(130)
""")


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_finishes_the_step_and_writes_a_checkpoint(case, tmp_path, repo_root):
    out = tmp_path / "a.h5"
    script = SIGINT_SCRIPT.format(tests=str(repo_root / "tests"),
                                  case=str(repo_root / "cases" / "hoverfly.toml"), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    for line in proc.stdout:
        if line.startswith("cycle   2 step    2/"):
            proc.send_signal(signal.SIGINT)
            break
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "finishing the current step" in stderr
    assert "STOPPED: interrupted: checkpoint of step" in stdout and "--restart" in stdout
    rec = read_record(out)
    assert rec.status == "interrupted" and N + 2 <= rec.steps < 50 * N
    n = rec.steps
    resumed = run(case, cycles=math.ceil(n / N) + 1, restart=out)
    straight = run(case, cycles=math.ceil(n / N) + 1)
    same_histories(straight, resumed)


@pytest.mark.slow
def test_real_solver_smoke_cycle_and_exact_restart(hoverfly_case, tmp_path):
    case = hoverfly_case.with_values(cfd={"level": "smoke"})
    full = run_case(case, cycles=1, out=tmp_path / "a.h5", progress=None)
    spc = full.meta["steps_per_cycle"]
    assert len(full.CV) == spc and np.isfinite(full.CV).all()
    assert np.all(full.meta["n_sub"] >= 1)
    np.testing.assert_array_equal(read_run(tmp_path / "a.h5").CV, full.CV)

    def stop_half_way(line):
        if line.startswith(f"cycle   1 step {spc // 2:4d}/"):
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        run_case(case, cycles=1, out=tmp_path / "b.h5", progress=stop_half_way)
    assert read_record(tmp_path / "b.h5").steps == spc // 2
    same_histories(full, run_case(case, cycles=1, restart=tmp_path / "b.h5", progress=None))


@pytest.mark.slow
def test_real_solver_smoke_settled_response(hoverfly_case, tmp_path):
    """The real solver under the response criterion: it ends when the
    stated errors of the responses are within tolerance (or at max_cycles),
    and its run file's periodic flag says which."""
    case = hoverfly_case.with_values(cfd={"level": "smoke", "max_cycles": 4})
    lines = []
    stop = SettledResponse((0.0, 0.0, 0.0), rtol=0.05, atol=0.01)
    res = run_case(case, out=tmp_path / "a.h5", progress=lines.append, stop=stop)
    n = len(res.cycle_CV)
    meta = res.meta["stop"]
    assert 2 <= n <= 4 and meta["rule"] == "response"
    ok = all(e <= max(0.05 * abs(v), 0.01) for v, e in zip(meta["limit"], meta["error"]))
    assert meta["settled"] is ok is res.periodic is read_record(tmp_path / "a.h5").periodic
    assert ok or n == 4
    assert any("response X+" in line for line in lines)


def test_observers_and_stop_criteria_extend_the_run(case):
    """An observer of one's own sees every step and cycle and the finish; a
    stop criterion of one's own ends the run; the history has named columns."""
    from flapcfd.solver.run import CfdRun, Observer, StopCriterion

    class Counter(Observer):
        def __init__(self):
            self.steps, self.cycles, self.finished = 0, [], False

        def step(self, run, info, row):
            self.steps += 1
            assert row["CV"] == run.history.column("CV")[-1]

        def cycle(self, run, done):
            self.cycles.append(done)

        def finish(self, run):
            self.finished = True

    class AfterThree(StopCriterion):
        def __call__(self, run):
            return run.steps // run.spc >= 3

    r = CfdRun(case, progress=None, setup_factory=fake_factory())
    counter = Counter()
    r.observers.append(counter)
    res = r.run(stop=AfterThree())
    assert counter.steps == 3 * N and counter.cycles == [False, False, True]
    assert counter.finished and len(res.cycle_CV) == 3
    assert r.history.column("n_sub").shape == (3 * N,)
    assert r.history.column("F_w").shape == (3 * N, 3)
    with pytest.raises(KeyError, match="columns"):
        r.history.append(t=1.0)
