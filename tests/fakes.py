"""A stand-in flow solver for the tests of the run machinery (run.py, io.py,
the ``flapcfd run`` command): the same duck-typed API as
:class:`flapcfd.solver.flow.FlowSolver`, with known loads.

Its loads are periodic signals plus a transient that decays by a factor
``r`` per step and lives in the solver state, so the cycle means are known
in closed form and an inexact restart shows in the histories:

    C_V = 1.46 + 0.8 sin(2 pi s) + 0.3 a,   C_H = 0.1 cos(2 pi s) + 0.2 a,
    C_M = -0.05 + 0.2 sin(4 pi s) + 0.1 a,  s = n / N,  a_n = a_0 r^n.

The mean of N equispaced samples of sin and cos over a period is zero, so
the mean over cycle c (steps (c-1)N+1 ... cN) of the transient is
a_0 r^((c-1)N+1) (1 - r^N) / ((1 - r) N).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from flapcfd.solver.run import Setup

SHAPE = (5, 6, 4)  # cells


class FakeDivergence(RuntimeError):
    """Like :class:`flapcfd.solver.flow.SolverDivergence`: the cell only in the text."""


@dataclass
class StepInfo:
    t: float
    step: int
    n_sub: int
    res0: float
    res: float
    div: float
    converged: bool
    redone: bool = False


def transient_mean(c: int, N: int, r: float, a0: float = 1.0) -> float:
    """Mean of a_n over cycle c (1-based)."""
    return a0 * r ** ((c - 1) * N + 1) * (1.0 - r**N) / ((1.0 - r) * N)


def fake_nodes(shape: tuple[int, int, int] = SHAPE) -> np.ndarray:
    i, j, k = np.meshgrid(*(np.arange(n + 1, dtype=float) for n in shape), indexing="ij")
    return np.stack([i + 0.1 * j, j, 0.5 * k + 0.05 * i * j], axis=-1)


class FakeSolver:
    """Deterministic solver whose state is (step, t, a, p, u)."""

    def __init__(self, dt: float, steps_per_cycle: int, r: float, nodes: np.ndarray, *,
                 diverge_at: int | None = None, blowup_at: int | None = None,
                 nan_loads_at: int | None = None, interrupt_at: int | None = None,
                 sleep: float = 0.0) -> None:
        self.dt, self.N, self.r = dt, steps_per_cycle, r
        self.nodes = nodes
        cells = tuple(n - 1 for n in nodes.shape[:3])
        self.step_count, self.t, self.a = 0, 0.0, 1.0
        self.p = np.zeros(cells)
        self.u = np.zeros(cells + (3,))
        self.diverge_at, self.blowup_at = diverge_at, blowup_at
        self.nan_loads_at, self.interrupt_at = nan_loads_at, interrupt_at
        self.sleep = sleep

    def step(self) -> StepInfo:
        self.step_count += 1
        self.t = self.step_count * self.dt
        if self.step_count == self.interrupt_at:
            self.p += 1.0  # the flow of this step is half done
            raise KeyboardInterrupt
        if self.sleep:
            time.sleep(self.sleep)
        self.a *= self.r
        self.p = self.p * 0.5 + self.a
        self.u[..., 0] = np.sin(self.t) + self.a
        if self.step_count == self.diverge_at:
            self.u[2, 1, 3, 1] = np.nan
            self.check_finite()  # like the real solver, at the end of the step
        res0 = 1.0 + 0.1 * (self.step_count % 3)
        res = res0 * (1e7 if self.step_count == self.blowup_at else 1e-3)
        return StepInfo(self.t, self.step_count, 3 + self.step_count % 4, res0, res,
                        1e-5 * res0, self.step_count % 5 != 0)

    def loads(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.step_count / self.N
        a = self.a
        CV = 1.46 + 0.8 * np.sin(2 * np.pi * s) + 0.3 * a
        CH = 0.1 * np.cos(2 * np.pi * s) + 0.2 * a
        CM = -0.05 + 0.2 * np.sin(4 * np.pi * s) + 0.1 * a
        if self.step_count == self.nan_loads_at:
            CV = np.nan
        return np.array([CV, CH, 0.0]), np.array([0.0, CM, 0.0])

    def state(self) -> dict:
        return {"step": self.step_count, "t": self.t, "a": self.a,
                "flow": {"p": self.p.copy(), "u": self.u.copy()}}

    def load_state(self, state: dict) -> None:
        self.step_count, self.t, self.a = state["step"], state["t"], state["a"]
        self.p = np.array(state["flow"]["p"])
        self.u = np.array(state["flow"]["u"])

    def fields(self) -> dict:
        n = self.nodes
        cen = 0.125 * sum(n[a:a + n.shape[0] - 1, b:b + n.shape[1] - 1, c:c + n.shape[2] - 1]
                          for a in (0, 1) for b in (0, 1) for c in (0, 1))
        return {"p": self.p.copy(), "u": self.u.copy(), "xc": cen}

    def check_finite(self) -> None:
        bad = ~np.isfinite(self.u).all(axis=-1) | ~np.isfinite(self.p)
        if bad.any():
            cell = tuple(int(i) for i in np.argwhere(bad)[0])
            raise FakeDivergence(f"non-finite velocity at step {self.step_count} in cell "
                                 f"{cell}")


@dataclass(frozen=True)
class FakeMotion:
    """Rotation about y at unit rate (only R_bw and origin_b are used)."""

    rate: float = 1.0

    def frame(self, t: float) -> SimpleNamespace:
        c, s = np.cos(self.rate * t), np.sin(self.rate * t)
        R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return SimpleNamespace(t=t, R_bw=R, origin_b=np.array([0.1, 0.0, -0.6]))


def fake_factory(r: float = 0.5 ** (1 / 8), default_steps: int = 8, rate: float = 1.0,
                 **opts):
    """A ``setup_factory`` for :func:`flapcfd.solver.run.run_case` building a
    :class:`FakeSolver` (``opts`` go to it); coefficients are read off the
    fake's loads directly."""

    def factory(case, level: str, motion=None, threads: int = 0) -> Setup:
        spc = case["cfd"]["steps_per_cycle"] or default_steps
        dt = case.ref.tau_c / spc
        nodes = fake_nodes()
        solver = FakeSolver(dt, spc, r, nodes, **opts)

        def coefficients(t, F_w, M_w):
            return float(F_w[0]), float(F_w[1]), float(M_w[1])

        return Setup(solver=solver, motion=FakeMotion(rate), steps_per_cycle=spc,
                     dt=dt, Re=case.ref.Re, nodes=nodes, coefficients=coefficients,
                     divergence_error=FakeDivergence)

    return factory


class ApproachSolver:
    """A stand-in flow solver for the pipeline's CFD path (``derivs.aero.CFDAero``
    with a ``setup_factory``): its loads approach the cycle means ``target``
    (X+, Z+, M+) of an analytic model beat by beat, as two transients that
    shrink by ``ratios`` per cycle (weights ``weights``), so the per-beat
    means converge almost but not exactly geometrically.  The transients
    live in the state, so a run started from another run's flow starts
    from that run's loads."""

    def __init__(self, dt: float, steps_per_cycle: int, target: np.ndarray,
                 ratios: tuple[float, float], weights: tuple[float, float],
                 nodes: np.ndarray) -> None:
        self.dt, self.N = dt, steps_per_cycle
        self.target = np.asarray(target, dtype=float)
        self.r = np.array(ratios, dtype=float) ** (1.0 / steps_per_cycle)  # per step
        self.w = np.array(weights, dtype=float)
        self.nodes = nodes
        self.step_count, self.t = 0, 0.0
        self.means = np.zeros(3)  # from rest: no force
        self.dev = np.outer(self.w, self.means - self.target)  # (2 modes, 3 forces)

    def step(self) -> StepInfo:
        self.step_count += 1
        self.t = self.step_count * self.dt
        self.dev = self.dev * self.r[:, None]
        self.means = self.target + self.dev.sum(axis=0)
        return StepInfo(self.t, self.step_count, 3, 1.0, 1e-3, 1e-6, True)

    def loads(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.step_count / self.N
        X, Z, M = self.means
        CV = -Z + 0.8 * np.sin(2 * np.pi * s)
        CH = X + 0.3 * np.cos(2 * np.pi * s)
        CM = M + 0.2 * np.sin(4 * np.pi * s)
        return np.array([CV, CH, 0.0]), np.array([0.0, CM, 0.0])

    def state(self) -> dict:
        return {"step": self.step_count, "t": self.t, "dev": self.dev.copy(),
                "means": self.means.copy()}

    def load_state(self, state: dict) -> None:
        self.step_count, self.t = int(state["step"]), float(state["t"])
        self.means = np.array(state["means"], dtype=float)
        if np.allclose(np.asarray(state["dev"]).sum(axis=0) + self.target, self.means):
            self.dev = np.array(state["dev"], dtype=float)  # our own checkpoint
        else:  # another point's flow: its loads now, this point's target
            self.dev = np.outer(self.w, self.means - self.target)

    def fields(self) -> dict:
        cells = tuple(n - 1 for n in self.nodes.shape[:3])
        return {"p": np.zeros(cells), "u": np.zeros(cells + (3,)),
                "xc": np.zeros(cells + (3,))}

    def check_finite(self) -> None:
        pass


def approach_factory(model, ratios=(0.6, 0.3), weights=(0.8, 0.2)):
    """A ``setup_factory`` whose runs approach ``model.forces(point)`` (an
    :class:`derivs.aero.AnalyticAero`) with :class:`ApproachSolver`; the
    point is read back from the run's case (``CFDAero.case_for``)."""
    from derivs.problem import EvalPoint

    def factory(case, level: str, motion=None, threads: int = 0) -> Setup:
        spc = case["cfd"]["steps_per_cycle"] or 8
        dt = case.ref.tau_c / spc
        nodes = fake_nodes()
        target = model.forces(EvalPoint.from_case(case))
        solver = ApproachSolver(dt, spc, target, ratios, weights, nodes)

        def coefficients(t, F_w, M_w):
            return float(F_w[0]), float(F_w[1]), float(M_w[1])

        return Setup(solver=solver, motion=motion if motion is not None else FakeMotion(),
                     steps_per_cycle=spc, dt=dt, Re=case.ref.Re, nodes=nodes,
                     coefficients=coefficients, divergence_error=FakeDivergence)

    return factory
