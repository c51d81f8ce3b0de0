"""The whole pipeline on the analytic stand-in: equilibrium and derivatives
recovered, kill and resume, one writer at a time, MPI equals serial, the
command line and the results file."""

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from derivs.aero import AnalyticAero

from derivs.problem import (
    CONTROL_NAMES,
    EvalPoint,
    FORCES,
    STABILITY_NAMES,
    VARIABLES,
    derivative_name,
)
from derivs.case import derivs_case
from derivs.cli import main
from derivs.resultsfile import read_derivative_set_h5, run_keys
from derivs.pipeline import run_pipeline
from derivs.store import RunStore, StoreLockedError, StoreMismatchError
from derivs.trim import TrimError
from flapcfd.case import case_from_text

BIN = Path(sys.executable).parent
N_SERIES = 28


class Counting:
    """A model that records every point it is asked to evaluate."""

    def __init__(self, model):
        self.model = model
        self.name, self.description = model.name, model.description
        self.points = []

    def evaluate(self, point, restart=None, progress=None, threads=0, target=None):
        self.points.append(point)
        self.threads = threads
        return self.model.evaluate(point, restart, progress)

    def settings(self):
        return self.model.settings()


def _quiet(_line):
    pass


def _dcase(hoverfly_case, extra=""):
    return derivs_case(case_from_text(hoverfly_case.text + "\n" + extra, hoverfly_case.source))


def _all(dset):
    return {**dset.stability, **dset.control}


@pytest.fixture(scope="module")
def default_run(hoverfly_case, tmp_path_factory):
    """The hoverfly case with its default tables through the stand-in, once."""
    dcase = _dcase(hoverfly_case)
    model = AnalyticAero(dcase.case)
    out = tmp_path_factory.mktemp("default") / "r.h5"
    return model, run_pipeline(dcase, model, out, log=_quiet)


def test_cubic_fits_recover_the_standin_exactly(hoverfly_case, tmp_path):
    dcase = _dcase(hoverfly_case, "[series]\nfit_order = 3")
    model = AnalyticAero(dcase.case)
    res = run_pipeline(dcase, model, tmp_path / "r.h5", log=_quiet)
    eq = res.equilibrium
    assert eq.converged and np.max(np.abs(eq.residual)) < 0.01
    # the trim stops within tolerance, near the model's equilibrium
    off = np.degrees(eq.point.variable_offsets(model.equilibrium)[4:])
    assert np.max(np.abs(off)) < 0.05
    # along each series the stand-in is cubic: the fits give its exact
    # derivatives at the trimmed point ...
    exact = model.jacobian(eq.point)
    got = _all(res.derivatives)
    for name in STABILITY_NAMES + CONTROL_NAMES:
        assert got[name] == pytest.approx(exact[name], abs=1e-9), name
    # ... which differ from those at the true equilibrium by the curvature
    # over the trim's last error
    known = model.derivatives
    assert max(abs(got[n] - known[n]) for n in known) < 0.01
    assert res.n_evaluated == eq.n_evaluations + N_SERIES and res.n_reused == 0


def test_quadratic_fits_have_the_predicted_bias(default_run):
    """Default fits (order 2 through 5 symmetric points): the cubic term c t^3
    of the stand-in along a series shifts the slope by c sum(x^4)/sum(x^2),
    which the fit's residual and standard error reveal."""
    model, res = default_run
    exact = model.jacobian(res.equilibrium.point)
    for i, var in enumerate(VARIABLES):
        s = res.series[var]
        x = s.offsets
        gain = np.sum(x**4) / np.sum(x**2)
        for k, f in enumerate(FORCES):
            name = derivative_name(f, var)
            fit = s.fits[f]
            c = model.C[k, i]
            assert fit.derivative - exact[name] == pytest.approx(c * gain, abs=1e-9), name
            # the residual is the cubic's part the quadratic cannot follow; for
            # points at (-2, -1, 0, 1, 2) a the bias is 3.4 / sqrt(0.72) = 4.007
            # standard errors
            resid = c * (x**3 - gain * x)
            assert fit.residual_rms == pytest.approx(np.sqrt(np.mean(resid**2)), rel=1e-6,
                                                     abs=1e-12)
            assert abs(fit.derivative - exact[name]) == pytest.approx(
                3.4 / np.sqrt(0.72) * fit.stderr, rel=1e-6, abs=1e-12)


def test_results_file_and_analyze(default_run, capsys):
    _, res = default_run
    out = res.out
    with h5py.File(out, "r") as f:
        assert f.attrs["format"] == "derivs-results"
        assert len(f["runs"]) == res.n_evaluated
        # runs named by number, in the order they finished, the key an attribute
        assert list(f["runs"]) == [f"{i:04d}" for i in range(res.n_evaluated)]
        assert [f["runs"][n].attrs["index"] for n in f["runs"]] == list(range(res.n_evaluated))
        keys = set(run_keys(f))
        assert len(keys) == res.n_evaluated
        assert set(f["series"]) == set(VARIABLES)
        assert set(f["fits"]) == set(STABILITY_NAMES + CONTROL_NAMES)
        assert f["fits/Mphibar"].attrs["derivative"] == res.derivatives.control["Mphibar"]
        assert f["equilibrium"].attrs["key"] in keys
        for var in VARIABLES:  # every series point is a stored run
            assert all(k in keys for k in f["series"][var]["key"].asstr()[()])
        assert "A" in f["linear"] and "fit_order = 2" in f["input/case"].asstr()[()]
    back = read_derivative_set_h5(out)
    assert _all(back) == _all(res.derivatives)
    # derivs analyze re-runs the analysis on the finished file
    assert main(["analyze", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(np.array(summary["A"]), res.analysis.model.A, atol=1e-15)


def test_resume_after_a_kill_redoes_only_unfinished_runs(hoverfly_case, repo_root, tmp_path,
                                                         default_run):
    out = tmp_path / "r.h5"
    case_path = repo_root / "cases" / "hoverfly.toml"
    script = textwrap.dedent(f"""
        from derivs.aero import AnalyticAero
        from derivs.case import load_derivs_case
        from derivs.pipeline import run_pipeline
        d = load_derivs_case({str(case_path)!r})
        run_pipeline(d, AnalyticAero(d.case, cost_s=0.05), {str(out)!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    done = 0
    for line in proc.stderr:
        if "done: series" in line:
            done += 1
            if done == 3:  # killed in the middle of the series
                proc.send_signal(signal.SIGKILL)
                break
    proc.wait(timeout=30)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    with h5py.File(out, "r") as f:
        before = set(run_keys(f))
        assert "linear" not in f
    dcase = derivs_case(hoverfly_case)
    counting = Counting(AnalyticAero(dcase.case))
    with pytest.warns(UserWarning, match="no longer running"):  # the killed run's lock
        res = run_pipeline(dcase, counting, out, log=_quiet)
    redone = [p.key() for p in counting.points]
    total = res.equilibrium.n_evaluations + N_SERIES
    assert len(before) >= res.equilibrium.n_evaluations + 3
    assert not set(redone) & before  # nothing finished was run again
    assert len(redone) == len(set(redone)) == total - len(before)
    assert res.n_evaluated == len(redone) and res.n_reused == len(before)
    # and the result is that of an uninterrupted run
    assert _all(res.derivatives) == _all(default_run[1].derivatives)


def test_second_pipeline_on_the_same_file_is_refused(hoverfly_case, tmp_path, capsys):
    out = tmp_path / "r.h5"
    dcase = _dcase(hoverfly_case)
    model = AnalyticAero(dcase.case)
    with RunStore(out, model.name, model.settings(), {"case": ""}):
        with pytest.raises(StoreLockedError, match=f"pid {os.getpid()}"):
            run_pipeline(dcase, model, out, log=_quiet)
        code = main(["run", dcase.case.source, "--aero", "analytic", "--out", str(out)])
    assert code == 1
    err = capsys.readouterr().err
    assert "derivs: error:" in err and "another derivs pipeline is writing" in err


def test_other_model_settings_are_not_reused(hoverfly_case, tmp_path):
    out = tmp_path / "r.h5"
    dcase = _dcase(hoverfly_case, "[trim]\nmax_iterations = 1\ntolerance = 0.5")
    run_pipeline(dcase, AnalyticAero(dcase.case), out, log=_quiet)
    with pytest.raises(StoreMismatchError, match="differing: seed"):
        run_pipeline(dcase, AnalyticAero(dcase.case, seed=9), out, log=_quiet)


def test_trim_failure_is_an_error_with_its_history_kept(hoverfly_case, tmp_path):
    dcase = _dcase(hoverfly_case, "[trim]\nmax_iterations = 1\ntolerance = 1e-12")
    with pytest.raises(TrimError, match="did not converge in 1 iterations"):
        run_pipeline(dcase, AnalyticAero(dcase.case), tmp_path / "r.h5", log=_quiet)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert not f["equilibrium"].attrs["converged"]
        assert len(f["runs"]) == 5 and "series" not in f


def test_cli_json_summary(hoverfly_case, tmp_path, capsys):
    out = tmp_path / "r.h5"
    assert main(["run", hoverfly_case.source, "--aero", "analytic", "--out", str(out),
                 "--json"]) == 0
    captured = capsys.readouterr()
    s = json.loads(captured.out)
    for key in ("eigenvalues", "modes", "A", "B", "modal_A", "modal_B",
                "controllable_subsets", "designs", "equilibrium", "derivatives"):
        assert key in s, key
    eq = s["equilibrium"]
    assert 30 < eq["alpha_d_deg"] < 36 and 30 < eq["alpha_u_deg"] < 36 and 0 < eq["phi_bar_deg"] < 6
    assert set(eq["residuals"]) == {"X", "Z_plus_W", "M"} and eq["converged"]
    assert list(s["derivatives"]["stability"]) == list(STABILITY_NAMES)
    assert list(s["derivatives"]["control"]) == list(CONTROL_NAMES)
    assert s["evaluations"]["evaluated"] == len(h5py.File(out, "r")["runs"])
    # progress on stderr: which evaluation, how many left, time
    assert re.search(r"evaluation \d+/\d+ done: series .* left, elapsed", captured.err)


@pytest.mark.mpi
def test_mpi_gives_the_serial_derivatives(hoverfly_case, tmp_path, default_run):
    mpiexec = BIN / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("mpiexec (mpich wheel) not installed")
    out = tmp_path / "mpi.h5"
    proc = subprocess.run(
        [str(mpiexec), "-n", "2", str(BIN / "derivs"), "run", hoverfly_case.source,
         "--aero", "analytic", "--out", str(out), "--json"],
        capture_output=True, text=True, timeout=120,
        env=dict(os.environ, NUMBA_NUM_THREADS="2"))
    assert proc.returncode == 0, proc.stderr
    parallel = json.loads(proc.stdout)  # one summary: only rank 0 prints
    assert re.search(r"done: series .*rank 1\)", proc.stderr)  # rank 1 did evaluate
    # the lone base point of the trim gets both threads, rank 0 in a batch one
    assert re.search(r"\] trim at [^\n]*: rank 1, 2 thread\(s\)", proc.stderr), proc.stderr
    assert re.search(r"\] series [^\n]*: rank 0, 1 thread\(s\)", proc.stderr)
    serial = default_run[1]
    for table in ("stability", "control"):
        for name, v in getattr(serial.derivatives, table).items():
            assert parallel["derivatives"][table][name] == pytest.approx(v, abs=1e-12), name
    with h5py.File(out, "r") as f:
        with h5py.File(serial.out, "r") as g:
            assert set(run_keys(f)) == set(run_keys(g))


@pytest.mark.parametrize("pool, running, queued, ranks, expected", [
    (4, 0, 0, 2, 4),   # lone evaluation: the whole pool
    (4, 0, 27, 2, 2),  # full batch on 2 ranks: half each
    (4, 1, 0, 2, 2),   # the last point while another runs
    (4, 0, 1, 4, 2),   # two at once on four ranks
    (4, 3, 5, 4, 1),   # full batch on four ranks
    (2, 0, 9, 8, 1),   # more ranks than threads: never zero
])
def test_evaluation_threads_split_the_pool(pool, running, queued, ranks, expected):
    from derivs.parallel import evaluation_threads

    assert evaluation_threads(pool, running, queued, ranks) == expected


# ------------------------------------------------------------ where the trim starts


def test_the_thread_count_is_passed_down_explicitly(hoverfly_case, tmp_path):
    """One policy (flapcfd.threads): a serial pipeline hands every evaluation
    the whole pool, the solver runs on resolve(cap, cells) of it."""
    from flapcfd.threads import SMALL_GRID_CELLS, pool_size, resolve

    dcase = _dcase(hoverfly_case)
    model = Counting(AnalyticAero(dcase.case))
    run_pipeline(dcase, model, tmp_path / "r.h5", log=_quiet)
    assert model.threads == pool_size()
    big = 10 * SMALL_GRID_CELLS
    assert resolve(0, big) == pool_size() and resolve(1, big) == 1
    assert resolve(pool_size() + 5, big) == pool_size()
    assert resolve(0, SMALL_GRID_CELLS - 1) == 1  # tiny grids: one thread
    with pytest.raises(ValueError, match="threads = -1"):
        resolve(-1, big)


def test_trim_starts_from_the_quasi_steady_equilibrium(hoverfly_case, tmp_path, capsys):
    """``derivs run --aero analytic`` with ``[trim] start = "quasi-steady"``: the
    trim starts at the quasi-steady equilibrium (about 13 deg below the
    stand-in's) and converges from there."""
    from derivs.aero_qs import quasi_steady_initial_guess

    case_file = tmp_path / "qs-start.toml"
    case_file.write_text(hoverfly_case.text + '\n[trim]\nstart = "quasi-steady"\n')
    out = tmp_path / "r.h5"
    assert main(["run", str(case_file), "--aero", "analytic", "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    eq = json.loads(captured.out)["equilibrium"]
    assert eq["converged"] and eq["start_from"] == "quasi-steady" and eq["iterations"] >= 2
    assert "trim starts from the quasi-steady equilibrium" in captured.err
    qs = quasi_steady_initial_guess(hoverfly_case)
    with h5py.File(out, "r") as f:
        g = f["equilibrium"]
        assert g.attrs["start_from"] == "quasi-steady"
        first = dict(zip(g["history/inputs"].attrs["columns"], g["history/inputs"][0]))
        assert (first["alpha_d"], first["alpha_u"], first["phi_bar"]) == qs
        assert g["history/role"].asstr()[0] == "iterate"
        end = np.array([g.attrs["alpha_d"], g.attrs["alpha_u"], g.attrs["phi_bar"]])
    standin = AnalyticAero(hoverfly_case).equilibrium
    np.testing.assert_allclose(
        np.degrees(end), np.degrees([standin.alpha_d, standin.alpha_u, standin.phi_bar]),
        atol=0.05)
    assert np.degrees(standin.alpha_d - qs[0]) > 10.0  # a start far from the answer


class FailingAfter(Counting):
    """Fails (like a crash) when asked for its ``n + 1``-th evaluation."""

    def __init__(self, model, n):
        super().__init__(model)
        self.n = n

    def evaluate(self, point, restart=None, progress=None, threads=0, target=None):
        if len(self.points) == self.n:
            raise RuntimeError("killed")
        return super().evaluate(point, restart, progress)


def _copy(src, dst):
    dst.write_bytes(Path(src).read_bytes())
    return dst


def _keys(eq):
    return [e.point.key() for e in eq.history]


def test_a_trim_with_other_settings_starts_from_the_best_stored_run(hoverfly_case, tmp_path,
                                                                    default_run):
    """A file holding a finished trim: a trim asked for another path (here other
    finite-difference steps and a tighter tolerance) starts from that trim's
    stored run with the smallest residual; cut short, it resumes along the
    same path; run again, it replays."""
    _, first = default_run
    best = min(first.equilibrium.history,
               key=lambda e: float(np.max(np.abs(e.residual)))).point
    assert best == first.equilibrium.point
    dcase = _dcase(hoverfly_case, "[trim]\nstep_alpha1_deg = 1.0\ntolerance = 1e-6")
    model = Counting(AnalyticAero(dcase.case))
    res = run_pipeline(dcase, model, _copy(first.out, tmp_path / "a.h5"), log=_quiet)
    eq = res.equilibrium
    assert eq.start_from == "stored" and eq.start == best
    assert eq.converged and np.max(np.abs(eq.residual)) < 1e-6 and eq.iterations >= 1
    assert np.max(np.abs(eq.history[0].residual)) < 0.01  # the earlier equilibrium
    assert best.key() not in {p.key() for p in model.points}  # taken from the store
    assert eq.request["start"] == EvalPoint.from_case(dcase.case).key()
    # cut short after two new evaluations, then resumed: the same path
    out = _copy(first.out, tmp_path / "b.h5")
    with pytest.raises(RuntimeError, match="killed"):
        run_pipeline(dcase, FailingAfter(AnalyticAero(dcase.case), 2), out, log=_quiet)
    again = Counting(AnalyticAero(dcase.case))
    resumed = run_pipeline(dcase, again, out, log=_quiet)
    assert _keys(resumed.equilibrium) == _keys(eq)
    assert len(again.points) == len(model.points) - 2
    # run once more on the finished file: replayed from the store, nothing evaluated
    rerun = Counting(AnalyticAero(dcase.case))
    res2 = run_pipeline(dcase, rerun, out, log=_quiet)
    assert rerun.points == [] and res2.equilibrium.start_from == "stored"
    assert _keys(res2.equilibrium) == _keys(eq)
    assert _all(res2.derivatives) == _all(resumed.derivatives)


def test_a_stored_trim_beats_the_quasi_steady_guess(hoverfly_case, tmp_path, default_run):
    """The quasi-steady equilibrium is the start only when no better one exists:
    in a file with a finished trim, that trim's equilibrium is the start and
    nothing needs evaluating."""
    _, first = default_run
    dcase = _dcase(hoverfly_case, '[trim]\nstart = "quasi-steady"')
    model = Counting(AnalyticAero(dcase.case))
    res = run_pipeline(dcase, model, _copy(first.out, tmp_path / "a.h5"), log=_quiet)
    assert res.equilibrium.start_from == "stored" and res.equilibrium.iterations == 0
    assert res.equilibrium.point == first.equilibrium.point and model.points == []


def test_another_tolerance_replays_the_stored_trim(hoverfly_case, tmp_path, default_run):
    """Tolerance and iteration limit leave the path as it was: the trim replays
    the stored one from the case's start and goes on where it stopped."""
    _, first = default_run
    dcase = _dcase(hoverfly_case, "[trim]\ntolerance = 1e-8")
    model = Counting(AnalyticAero(dcase.case))
    res = run_pipeline(dcase, model, _copy(first.out, tmp_path / "a.h5"), log=_quiet)
    eq = res.equilibrium
    n = first.equilibrium.n_evaluations
    assert eq.start_from == "case" and _keys(eq)[:n] == _keys(first.equilibrium)
    assert eq.n_evaluations > n and len(model.points) <= eq.n_evaluations - n + N_SERIES


def test_stored_runs_at_another_stroke_amplitude_are_no_start(hoverfly_case, tmp_path,
                                                              default_run):
    """The trim keeps Φ fixed, so stored runs at another Φ (here a CFD-like case
    whose [controls] changed ΔΦ, which the stand-in's settings would refuse) do
    not qualify as its start."""
    from derivs.pipeline import trim_start
    from derivs.trim import trim_request

    model, first = default_run
    out = _copy(first.out, tmp_path / "a.h5")
    dcase = _dcase(hoverfly_case, "[trim]\nstep_alpha1_deg = 1.0")
    W = hoverfly_case.ref.W_plus
    with RunStore(out, model.name, model.settings(), {"case": ""}) as store:
        same = EvalPoint.from_case(dcase.case)
        got = trim_start(store, same, trim_request(same, dcase.trim), "case", W)
        assert got == (first.equilibrium.point, "stored")
        other = same.with_controls(delta_Phi=np.radians(2.0))
        got = trim_start(store, other, trim_request(other, dcase.trim), "case", W)
        assert got == (other, "case")


def test_series_handed_out_smallest_offsets_first(hoverfly_case, tmp_path):
    """Round by round: the smallest offset of every series, then the next, so
    that u+ = 0.1 starts from the finished u+ = 0.05 flow, not the equilibrium."""
    from derivs.pipeline import series_order
    from derivs.series import series_points

    dcase = _dcase(hoverfly_case)
    model = Counting(AnalyticAero(dcase.case))
    result = run_pipeline(dcase, model, tmp_path / "r.h5", log=_quiet)
    eq = result.equilibrium.point
    series = model.points[result.equilibrium.n_evaluations:]
    assert len(series) == N_SERIES
    offsets = [p.variable_offsets(eq) for p in series]
    moved = [int(np.argmax(np.abs(v) > 1e-12)) for v in offsets]
    assert [VARIABLES[i] for i in moved] == list(VARIABLES) * 4
    sizes = [abs(v[i]) / model.model.scales[i] for v, i in zip(offsets, moved)]
    signs = [np.sign(v[i]) for v, i in zip(offsets, moved)]
    assert np.allclose(sizes, [0.5] * 14 + [1.0] * 14)  # the defaults: ±half, ±full
    assert signs == [-1] * 7 + [1] * 7 + [-1] * 7 + [1] * 7
    # the same order from the function, any number of offsets per series
    pts = series_points(eq, dcase.series)
    pts["q"] = pts["q"][:2]
    order = series_order(pts, eq)
    assert [var for var, _ in order][:8] == ["u", "w", "q", "Phi", "alpha1", "phi_bar",
                                              "alpha2", "u"]
    assert len(order) == N_SERIES - 2 and "q" not in [var for var, _ in order[14:]]


class Approaching:
    """The stand-in's forces reached beat by beat: every cycle mean is the
    stand-in's value plus 0.05 * 0.8**beat, for ``max_cycles`` beats (a CFD
    run that stopped at its cap), and it can run on while a stored run has
    fewer beats than that."""

    def __init__(self, model, max_cycles):
        self.model = model
        self.name, self.description = model.name, model.description
        self.max_cycles = max_cycles
        self.points = []

    def evaluate(self, point, restart=None, progress=None, threads=0, target=None):
        from flapcfd.results import RunResult

        self.points.append(point)
        base = self.model.evaluate(point, restart, progress)
        tail = 0.05 * 0.8 ** np.arange(1, self.max_cycles + 1)
        cv, ch, cm = -(base.Z + tail), base.X + tail, base.M + tail
        return RunResult(t=np.arange(1.0, self.max_cycles + 1), CV=cv, CH=ch, CM=cm,
                         cycle_CV=cv, cycle_CH=ch, cycle_CM=cm, periodic=False)

    def can_continue(self, result):
        return len(result.cycle_CV) < self.max_cycles

    def settings(self):
        return self.model.settings()


def test_unsettled_series_runs_are_continued_when_the_cap_is_raised(hoverfly_case, tmp_path):
    """Runs that ended at the cap (3 beats: responses not settled) are
    continued, not reused, once the model may run more beats; the trim's
    runs (no response target) are reused; a third pass continues nothing."""
    dcase = _dcase(hoverfly_case, "[series]\nfit_order = 1")
    model = Approaching(AnalyticAero(dcase.case), max_cycles=3)
    out = tmp_path / "r.h5"
    first = run_pipeline(dcase, model, out, log=_quiet)
    n_trim = first.equilibrium.n_evaluations
    assert first.n_continued == 0
    assert all(set(first.series[v].n_beats.tolist()) == {3} for v in VARIABLES)

    model.max_cycles, model.points = 12, []
    second = run_pipeline(dcase, model, out, log=_quiet)
    assert second.n_continued == N_SERIES and second.n_evaluated == N_SERIES
    assert second.n_reused == n_trim
    assert len(model.points) == N_SERIES
    for v in VARIABLES:  # the equilibrium (the trim's last run) keeps its 3 beats
        beats = second.series[v].n_beats.tolist()
        assert beats.count(12) == len(beats) - 1 and beats.count(3) == 1
    # more beats, smaller beat-convergence error bars
    for name in ("Xu", "Zw", "Mq"):
        assert second.uncertainty.parts["beats"][name] < first.uncertainty.parts["beats"][name]

    model.points = []
    third = run_pipeline(dcase, model, out, log=_quiet)
    assert third.n_continued == 0 and third.n_evaluated == 0 and model.points == []
