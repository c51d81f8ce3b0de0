"""The wings' instantaneous loads in free flight, from three aerodynamic
models (docs/free-flight.md): the analytic stand-in with known derivatives
(:class:`AnalyticFlight`), the quasi-steady model
(:class:`QuasiSteadyFlight`) and the CFD (:class:`CFDFlight`).

Each is bound to a :class:`flapcfd.wing.kinematics.FreeKinematics` whose
control and body signals the simulation extends step by step, and offers
``loads()`` (X⁺, Z⁺, M⁺ of both wings about the CM at the current time
level), ``advance()`` (one time step, then the loads at the new level),
``state()``/``load_state()`` for checkpoints and ``step_info`` (the last
step's solver figures, empty for the models without a solver).
The signals hold the motion in CFD units (:class:`BodyTrack`,
:class:`ControlTrack`), converted from the simulation's flight-dynamics
units.
"""

from __future__ import annotations

import abc
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flapcfd.case import Case
from flapcfd.wing.kinematics import BodyMotion, FlappingKinematics, FreeKinematics
from flapcfd.wing.loads import coefficients, st_c2
from flapcfd.wing.quasisteady import QuasiSteadyModel

from derivs.aero import EvaluationFailed
from derivs.flight.control import ControlSchedule
from derivs.linear.model import LinearModel

__all__ = ["BodyTrack", "ControlTrack", "FlightAero", "AnalyticFlight", "QuasiSteadyFlight",
           "CFDFlight", "FLIGHT_MODELS"]

#: Two CFD times closer than this fraction of a cycle are the same level.
_SAME_TIME = 1e-9


class BodyTrack:
    """The body's motion at the time levels the simulation knows (CFD units).

    The simulation :meth:`set` s the motion of the current level and the
    predicted one of the next; the signal answers for those times only and
    refuses any other (a wrong time would silently fly another motion).

    Parameters
    ----------
    tau_c : float
        The wing beat in CFD time (converts t⁺ and the rates).
    """

    def __init__(self, tau_c: float) -> None:
        self.tau_c = float(tau_c)
        self._levels: dict[float, np.ndarray] = {}

    def set(self, t_plus: float, y: np.ndarray, rate: np.ndarray) -> None:
        """The motion at t⁺ (wing beats): state ``y`` and its rate
        (:data:`derivs.flight.body.STATE_NAMES`, flight-dynamics units).
        Only the latest two levels are kept."""
        row = np.array([y[0], y[1], y[2], rate[0], rate[1], rate[2]], dtype=float)
        self._levels[float(t_plus)] = row
        while len(self._levels) > 2:
            self._levels.pop(min(self._levels))

    def __call__(self, t: np.ndarray) -> BodyMotion:
        t = np.asarray(t, dtype=float)
        levels = np.array(sorted(self._levels))
        if levels.size == 0:
            raise RuntimeError("the body's motion was asked for before it was set")
        tp = t / self.tau_c
        idx = np.abs(tp[..., None] - levels).argmin(axis=-1)
        if np.any(np.abs(levels[idx] - tp) > _SAME_TIME * max(1.0, float(np.max(np.abs(tp))))):
            raise RuntimeError(f"the body's motion was asked for at t+ = {tp} but is known at "
                               f"{levels} only")
        rows = np.array([self._levels[levels[i]] for i in np.ravel(idx)]).reshape(
            t.shape + (6,))
        u, w, q, du, dw, dq = np.moveaxis(rows, -1, 0)
        tau = self.tau_c
        zero = np.zeros(t.shape)
        return BodyMotion(v_cm=np.stack([u, zero, w], axis=-1),
                          dv_cm=np.stack([du, zero, dw], axis=-1) / tau,
                          q=q / tau, dq=dq / tau**2)


class ControlTrack:
    """A :class:`~derivs.flight.control.ControlSchedule` (wing beats) as the
    control signal of the kinematics (CFD time)."""

    def __init__(self, schedule: ControlSchedule, tau_c: float) -> None:
        self.schedule, self.tau_c = schedule, float(tau_c)

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = self.tau_c
        c, dc, ddc = self.schedule(np.asarray(t, dtype=float) / tau)
        return c, dc / tau, ddc / tau**2


class FlightAero(Protocol):
    """What the simulation needs of an aerodynamic model (module docstring)."""

    name: str
    step_info: dict[str, Any]

    def loads(self, fresh: bool = False) -> np.ndarray:
        """(X⁺, Z⁺, M⁺) at the current time level; ``fresh`` after the
        motion at this level was changed (the release of a held body)."""
        ...

    def advance(self) -> np.ndarray:
        """One time step; the loads at the new level."""
        ...

    def held_beat_loads(self) -> np.ndarray | None:
        """(N, 3) loads of one hover beat with the body at rest, at t_n = n/N
        beats (n = 1..N, ending at phase 0), or ``None`` when unknown."""
        ...

    def state(self) -> dict[str, Any]:
        """Everything for an exact restart."""
        ...

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state`."""
        ...


class _Memoryless(abc.ABC):
    """Common part of the models without a flow state: the time level is a
    step count, the loads a function of the motion at that time."""

    name = ""

    def __init__(self, motion: FreeKinematics, steps_per_beat: int) -> None:
        self.motion = motion
        self.dt = motion.period / steps_per_beat
        self.step = 0
        self.step_info: dict[str, Any] = {}

    @abc.abstractmethod
    def _at(self, t: float) -> np.ndarray:
        """(X⁺, Z⁺, M⁺) at CFD time t."""

    def loads(self, fresh: bool = False) -> np.ndarray:
        """(X⁺, Z⁺, M⁺) at the current time level (always evaluated anew)."""
        return self._at(self.step * self.dt)

    def advance(self) -> np.ndarray:
        """One time step; the loads at the new level."""
        self.step += 1
        return self.loads()

    def held_beat_loads(self) -> np.ndarray:
        """One hover beat of loads with the body at rest (t_n = n/N beats)."""
        n = int(round(self.motion.period / self.dt))
        t = self.dt * np.arange(1, n + 1)
        return np.array([self._at_rest(tk) for tk in t])

    @abc.abstractmethod
    def _at_rest(self, t: float) -> np.ndarray:
        """(X⁺, Z⁺, M⁺) at CFD time t with the body at rest, no controls."""

    def state(self) -> dict[str, Any]:
        """The step count (the model has no other memory)."""
        return {"step": self.step}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.step = int(state["step"])


class AnalyticFlight(_Memoryless):
    """The analytic stand-in: loads linear in the body's velocity, pitch rate
    and the controls, with the derivatives of a linear model and nothing
    within the beat,

        X = m⁺ (A_x · (u, w, q) + B_x · c),   Z = −W⁺ + m⁺ (A_z · … + B_z · c),
        M = I_y⁺ (A_M · … + B_M · c),

    (A, B of docs/method.md §10 without the gravity column), so that the
    simulation's only departures from the linear model are the body's
    nonlinear terms and the time discretization.
    """

    name = "analytic"

    def __init__(self, motion: FreeKinematics, steps_per_beat: int, model: LinearModel,
                 m_plus: float, Iy_plus: float, W_plus: float) -> None:
        super().__init__(motion, steps_per_beat)
        if model.B is None:
            raise ValueError("the analytic flight model needs control derivatives")
        scale = np.array([m_plus, m_plus, Iy_plus])
        self._A = scale[:, None] * model.A[:3, :3]
        self._B = scale[:, None] * model.B[:3, :]
        self._F0 = np.array([0.0, -W_plus, 0.0])

    def _at(self, t: float) -> np.ndarray:
        b = self.motion.body(np.asarray(t))
        tau = self.motion.period
        x = np.array([float(b.v_cm[0]), float(b.v_cm[2]), float(b.q) * tau])
        c = self.motion.controls(np.asarray(t))[0]
        return self._F0 + self._A @ x + self._B @ np.asarray(c, dtype=float)

    def _at_rest(self, t: float) -> np.ndarray:
        return self._F0.copy()


class QuasiSteadyFlight(_Memoryless):
    """The quasi-steady model's instantaneous loads (its translational,
    rotational and added-mass terms, :mod:`flapcfd.wing.quasisteady`) for
    the wing's actual motion, body motion and controls included."""

    name = "quasi-steady"

    def __init__(self, motion: FreeKinematics, steps_per_beat: int, case: Case) -> None:
        super().__init__(motion, steps_per_beat)
        self.model = QuasiSteadyModel.from_case(case)
        self._area = st_c2(case.ref)

    def _at(self, t: float) -> np.ndarray:
        return self._loads(self.motion, t)

    def _at_rest(self, t: float) -> np.ndarray:
        return self._loads(self.motion.base, t)

    def _loads(self, motion: Any, t: float) -> np.ndarray:
        wl = self.model.wing_loads(motion, np.array([t]))
        CV, CH, CM = coefficients(wl.state, wl.force, wl.moment, self._area)
        return np.array([float(CH[0]), -float(CV[0]), float(CM[0])])


class CFDFlight:
    """The flow solver, one time step per simulation step.

    Parameters
    ----------
    motion : FreeKinematics
        The wing's free-flight motion.
    case : Case
        The case whose grid, fluid and solver settings the run uses (the
        equilibrium's, as the pipeline recorded it).
    level : str
        Grid level.
    initial_flow : path or None
        A run file whose checkpoint (the end of a cycle) is the start's flow
        (the equilibrium's periodic flow; from another level or time step
        it is carried over, :func:`flapcfd.solver.run.initial_flow`);
        ``None`` starts from rest.
    threads : int
        Numba threads (0: all).
    """

    name = "cfd"

    def __init__(self, motion: FreeKinematics, case: Case, level: str,
                 initial_flow: str | Path | None = None, threads: int = 0) -> None:
        from flapcfd.solver.run import initial_flow as flow_of, make_setup

        self.setup = make_setup(case, level, motion, threads)
        self.solver = self.setup.solver
        self.steps_per_beat = self.setup.steps_per_cycle
        self.level = level
        self.step_info: dict[str, Any] = {}
        self._held_loads: np.ndarray | None = None
        if initial_flow is not None:
            rec, state, carried = flow_of(initial_flow, case, level, self.setup)
            state = dict(state)
            state["t"], state["step"] = 0.0, 0  # the same phase: a cycle's end is t = 0
            self.solver.load_state(state)
            if carried is None:  # this grid's and step's own periodic flow
                spc = rec.steps_per_cycle
                h = {k: np.asarray(rec.history[k][-spc:], dtype=float) for k in ("CV", "CH", "CM")}
                self._held_loads = np.column_stack([h["CH"], -h["CV"], h["CM"]])

    def held_beat_loads(self) -> np.ndarray | None:
        """The last cycle of the initial flow's run (``None`` from rest, or
        from a flow carried over from another grid or time step: not this
        level's periodic flow)."""
        return None if self._held_loads is None else self._held_loads.copy()

    def loads(self, fresh: bool = False) -> np.ndarray:
        """(X⁺, Z⁺, M⁺) of both wings about the CM at the solver's time;
        ``fresh``: the motion at this time changed since the last step."""
        if fresh:
            self.solver.motion_changed()
        F_w, M_w = (np.asarray(v, dtype=np.float64) for v in self.solver.loads())
        CV, CH, CM = self.setup.coefficients(self.solver.t, F_w, M_w)
        return np.array([CH, -CV, CM])

    def advance(self) -> np.ndarray:
        """One flow-solver time step with the motion's current signals; the
        loads at the new level (:class:`~derivs.aero.EvaluationFailed` when
        the flow diverges or the loads are not finite)."""
        try:
            info = self.solver.step()
        except self.setup.divergence_error as exc:
            raise EvaluationFailed(f"the free-flight CFD diverged: {exc}") from None
        self.step_info = {"n_sub": int(info.n_sub), "residual": float(info.res),
                          "converged": bool(info.converged)}
        out = self.loads()
        if not np.all(np.isfinite(out)):
            raise EvaluationFailed(f"the free-flight CFD gave non-finite loads at step "
                                   f"{self.solver.step_count}: {out}")
        return out

    def state(self) -> dict[str, Any]:
        """The flow solver's exact restart state."""
        return self.solver.state()

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state`."""
        self.solver.load_state(state)


#: The aerodynamic models ``derivs simulate --aero`` offers.
FLIGHT_MODELS = ("quasi-steady", "cfd", "analytic")


def base_kinematics(kin: FlappingKinematics) -> FlappingKinematics:
    """The equilibrium's kinematics with the body at rest (the free-flight
    motion adds the body's own)."""
    return replace(kin, u_plus=0.0, w_plus=0.0, q=0.0)
