"""The controls in free flight: smooth control signals and the per-wing-beat
state feedback of a design (docs/free-flight.md).

Feedback law (:class:`Controller`): at the start of every wing beat after
the release (the dorsal reversal, t⁺ an integer) the controller measures
the state x = (δu⁺, δw⁺, δq⁺, δθ) and asks for c = K x (the sign
convention of :mod:`derivs.linear.design`: c = +K x), each control clipped
to its limit.  The wing cannot jump to new angles, so the control signal
(:class:`ControlSchedule`) moves from the value held before to the new one
over the first ``blend`` of the beat along the flip law F (value, rate and
acceleration continuous, the rates zero at both ends of the blend) and then
holds it until the next beat's update.  Controls are thus updated once per
wing beat, as the cycle-averaged model of the study assumes them constant
over a beat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flapcfd.wing.kinematics import flip_law

from derivs.problem import CONTROLS

__all__ = ["ControlSchedule", "Controller"]


class ControlSchedule:
    """A control signal made of held values joined by flip-law blends.

    Time in wing beats (t⁺).  Before the first update all controls are zero.
    :meth:`update` at t_k to the value v_k makes the signal move from the
    value held before, v_{k−1}, to v_k over [t_k, t_k + blend] as
    v_{k−1} + (v_k − v_{k−1}) F((t − t_k)/blend).

    Parameters
    ----------
    blend : float
        Duration of each move, wing beats, in (0, 1].
    """

    def __init__(self, blend: float) -> None:
        if not 0.0 < blend <= 1.0:
            raise ValueError(f"blend = {blend}: must lie in (0, 1] wing beats")
        self.blend = float(blend)
        self.times: list[float] = []
        self.values: list[np.ndarray] = []

    def update(self, t: float, value: np.ndarray) -> None:
        """From time ``t`` (after the last update by at least ``blend``)
        move to ``value`` (4 controls, radians)."""
        if self.times and t < self.times[-1] + self.blend - 1e-12:
            raise ValueError(f"control update at t+ = {t} overlaps the blend that started at "
                             f"{self.times[-1]}")
        self.times.append(float(t))
        self.values.append(np.array(value, dtype=float).reshape(len(CONTROLS)))

    def held(self) -> np.ndarray:
        """The value the signal moves to (or holds) after the last update."""
        return self.values[-1].copy() if self.values else np.zeros(len(CONTROLS))

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c, dc/dt⁺, d²c/dt⁺²) at the times ``t`` (wing beats), each of
        shape ``t.shape + (4,)``."""
        t = np.asarray(t, dtype=float)
        n = len(CONTROLS)
        if not self.times:
            z = np.zeros(t.shape + (n,))
            return z, z.copy(), z.copy()
        times = np.array(self.times)
        vals = np.vstack([np.zeros(n)] + self.values)  # vals[k + 1] from times[k]
        k = np.searchsorted(times, t, side="right")  # updates at or before t
        new, old = vals[k], vals[np.maximum(k - 1, 0)]
        start = np.where(k > 0, times[np.maximum(k - 1, 0)], -np.inf)
        sig = np.clip((t - start) / self.blend, 0.0, 1.0)
        F, dF, ddF = flip_law(sig)
        moving = ((sig > 0.0) & (sig < 1.0))[..., None]
        d = new - old
        c = old + d * F[..., None]
        dc = np.where(moving, d * (dF / self.blend)[..., None], 0.0)
        ddc = np.where(moving, d * (ddF / self.blend**2)[..., None], 0.0)
        return c, dc, ddc

    def state(self) -> dict[str, np.ndarray]:
        """Its updates, for a checkpoint."""
        return {"times": np.array(self.times, dtype=float),
                "values": np.array(self.values, dtype=float).reshape(-1, len(CONTROLS))}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state`."""
        self.times = [float(t) for t in np.asarray(state["times"]).reshape(-1)]
        self.values = [np.array(v, dtype=float) for v in np.asarray(state["values"])]


@dataclass(frozen=True)
class Controller:
    """State feedback c = K x per wing beat, with limits.

    Attributes
    ----------
    name : str
        The design's name (``derivs analyze``'s designs), for the records.
    K : ndarray, shape (4 controls, 4 states)
        Gains, c = +K x (radians per unit state).
    limit : float
        The largest |control| allowed, radians (each control is clipped).
    """

    name: str
    K: np.ndarray
    limit: float = math.radians(10.0)

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float)
        if K.shape != (4, 4):
            raise ValueError(f"gain matrix of design {self.name!r} has shape {K.shape}, "
                             "not (4 controls, 4 states)")
        if not self.limit > 0.0:
            raise ValueError(f"control limit {self.limit} rad must be positive")
        object.__setattr__(self, "K", K)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The controls asked for at state ``x`` (δu⁺, δw⁺, δq⁺, δθ), clipped."""
        return np.clip(self.K @ np.asarray(x, dtype=float)[:4], -self.limit, self.limit)
