"""Error bars of the derivatives and of the modes they give (docs/pipeline.md,
"Error bars").

Each derivative's error has up to three parts, by name in :data:`PARTS`:

- ``beats``: how well the runs' periodic limits are known
  (:meth:`derivs.series.Series.beat_errors`, from
  :func:`flapcfd.settling.estimate_limit`);
- ``fit``: the fit's standard error of the slope
  (:attr:`derivs.fit.PolyFit.slope_error`; none for a 3-point central
  difference);
- ``level``: the change from another grid level's results (``derivs run
  --compare OTHER``), |D − D_other|.

They are taken as independent and combined as the root sum of squares of
the parts present (:func:`combine`).  The modes' error bars come from the
derivatives' (:func:`mode_uncertainty`): each derivative with an error σ is
moved by ±σ, the eigenvalues of both sets are paired with the nominal ones,
and the central differences of the real and imaginary parts are summed in
squares over the derivatives; a period 2π/|Im λ| and a time to double or
halve ln 2/|Re λ| get the first-order error of that.  Only the stability
derivatives enter A, so only their errors move the eigenvalues.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from derivs.derivset import DerivativeSet
from derivs.linear.model import LinearModel
from derivs.linear.modes import eigen_modes
from derivs.problem import CONTROL_NAMES, STABILITY_NAMES
from derivs.series import Series

__all__ = ["PARTS", "DERIVATIVE_NAMES", "Uncertainty", "ModeUncertainty", "combine",
           "level_part", "totals", "derivative_uncertainty", "mode_uncertainty",
           "derivative_units"]

#: The parts of a derivative's error, in the order they are stored.
PARTS = ("beats", "fit", "level")
#: Every derivative, in the order of the stored arrays.
DERIVATIVE_NAMES = (*STABILITY_NAMES, *CONTROL_NAMES)
#: How the parts are combined (stored with them).
COMBINATION = "root sum of squares of the parts present (independent errors)"


def derivative_units(name: str) -> str:
    """The unit of a derivative (and of its error): ``1`` or ``1/rad``."""
    return "1/rad" if name in CONTROL_NAMES else "1"


def combine(parts: Mapping[str, float]) -> float:
    """Root sum of squares of the finite parts (``nan`` where none is)."""
    vals = [v for v in parts.values() if not math.isnan(v)]
    if not vals:
        return math.nan
    return math.sqrt(sum(v * v for v in vals))


def level_part(dset: DerivativeSet, other: DerivativeSet | None) -> dict[str, float]:
    """The ``level`` part of every derivative of ``dset``: |D − D_other|
    against ``other`` (another grid level's set), ``nan`` where ``other``
    is ``None`` or lacks the derivative."""
    values = {**dset.stability, **(dset.control or {})}
    theirs = {} if other is None else {**other.stability, **(other.control or {})}
    return {n: abs(values[n] - theirs[n]) if n in theirs else math.nan
            for n in DERIVATIVE_NAMES}


def totals(parts: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """Every derivative's error bar, :func:`combine` of its parts
    (``parts`` by part of :data:`PARTS`, then by derivative name)."""
    return {n: combine({p: parts[p][n] for p in PARTS}) for n in DERIVATIVE_NAMES}


@dataclass(frozen=True)
class ModeUncertainty:
    """Error bars of one mode (one eigenvalue of A).

    Attributes
    ----------
    index : int
        The mode's number (1-based, :func:`derivs.linear.modes.eigen_modes`).
    eigenvalue : complex
        The nominal eigenvalue, per wing beat.
    error_real, error_imag : float
        Errors of its real and imaginary parts, per wing beat.
    period_error, time_to_double_error, time_to_half_error : float
        Errors of the mode's period and time to double or to halve, in wing
        beats (``nan`` where the mode has none).
    stability_uncertain : bool
        The error of the real part reaches across zero: whether the mode
        grows or decays is not known.
    """

    index: int
    eigenvalue: complex
    error_real: float
    error_imag: float
    period_error: float
    time_to_double_error: float
    time_to_half_error: float
    stability_uncertain: bool

    def summary(self, wingbeat_frequency_hz: float) -> dict[str, Any]:
        """JSON-ready (errors in wing beats, and ``*_s`` in seconds; null
        where there is none)."""

        def val(v: float, scale: float = 1.0) -> float | None:
            return None if not math.isfinite(v) else float(v) * scale

        sec = 1.0 / wingbeat_frequency_hz
        return {
            "index": self.index,
            "eigenvalue_error": [val(self.error_real), val(self.error_imag)],
            "period_error": val(self.period_error),
            "time_to_double_error": val(self.time_to_double_error),
            "time_to_half_error": val(self.time_to_half_error),
            "period_error_s": val(self.period_error, sec),
            "time_to_double_error_s": val(self.time_to_double_error, sec),
            "time_to_half_error_s": val(self.time_to_half_error, sec),
            "stability_uncertain": self.stability_uncertain,
        }


@dataclass(frozen=True)
class Uncertainty:
    """The error bars of a derivative set and of its modes.

    Attributes
    ----------
    parts : dict of str to dict of str to float
        By part (:data:`PARTS`), by derivative name; ``nan`` where a part
        does not apply.
    total : dict of str to float
        :func:`combine` of the parts, by derivative name.
    by_beat : dict of str to ndarray
        Each derivative recomputed from each beat's means
        (:meth:`derivs.series.Series.by_beat`), beats 1, 2, ...
    modes : tuple of ModeUncertainty
    compare : str
        The results (or derivative-set) file of the ``level`` part, ``""``
        without one.
    compare_name : str
        That set's name.
    """

    parts: dict[str, dict[str, float]]
    total: dict[str, float]
    by_beat: dict[str, np.ndarray]
    modes: tuple[ModeUncertainty, ...] = ()
    compare: str = ""
    compare_name: str = ""
    combination: str = field(default=COMBINATION)

    @property
    def n_beats(self) -> int:
        """Columns of :attr:`by_beat` (the longest run of any series)."""
        return max((v.size for v in self.by_beat.values()), default=0)

    def by_beat_array(self) -> np.ndarray:
        """:attr:`by_beat` as one (21, beats) array in
        :data:`DERIVATIVE_NAMES` order, a shorter history padded with its
        last value."""
        n = self.n_beats
        rows = []
        for name in DERIVATIVE_NAMES:
            v = self.by_beat.get(name, np.full(1, math.nan))
            rows.append(np.concatenate([v, np.full(n - v.size, v[-1])]))
        return np.array(rows).reshape(len(DERIVATIVE_NAMES), n)

    def summary(self, wingbeat_frequency_hz: float) -> dict[str, Any]:
        """JSON-ready: ``total`` (by name), ``parts``, ``by_beat``, ``modes``,
        ``combination`` and ``compare`` (null where a value is not finite)."""

        def clean(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "total": {n: clean(v) for n, v in self.total.items()},
            "parts": {p: {n: clean(v) for n, v in d.items()} for p, d in self.parts.items()},
            "by_beat": {n: [clean(x) for x in v] for n, v in self.by_beat.items()},
            "modes": [m.summary(wingbeat_frequency_hz) for m in self.modes],
            "combination": self.combination,
            "compare": self.compare or None,
        }


def derivative_uncertainty(series: Mapping[str, Series], dset: DerivativeSet,
                           other: DerivativeSet | None = None,
                           compare: str = "") -> Uncertainty:
    """The error bars of the derivatives of ``series`` (``dset`` is their set)
    and of its modes.

    Parameters
    ----------
    series
        The series by variable.
    dset
        The derivative set they give (:func:`derivs.series.derivative_set`).
    other
        Another grid level's derivatives (the ``level`` part), or ``None``.
    compare
        Where ``other`` came from (recorded).
    """
    beats: dict[str, float] = {}
    fit: dict[str, float] = {}
    by_beat: dict[str, np.ndarray] = {}
    for s in series.values():
        beats.update(s.beat_errors())
        fit.update(s.fit_errors())
        by_beat.update(s.by_beat())
    parts = {"beats": {n: beats.get(n, math.nan) for n in DERIVATIVE_NAMES},
             "fit": {n: fit.get(n, math.nan) for n in DERIVATIVE_NAMES},
             "level": level_part(dset, other)}
    total = totals(parts)
    return Uncertainty(parts=parts, total=total, by_beat=by_beat,
                       modes=mode_uncertainty(dset, total), compare=compare,
                       compare_name="" if other is None else other.name)


def _eigenvalues(dset: DerivativeSet) -> np.ndarray:
    model = LinearModel.from_derivatives(dset)
    return np.array([m.eigenvalue for m in eigen_modes(model.A, dset.wingbeat_frequency_hz)])


def _paired(nominal: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """``moved`` reordered to pair with ``nominal`` (smallest total distance)."""
    n = nominal.size
    if n > 6:  # never for 4 states; a greedy pairing instead of n! orders
        left = list(moved)
        out = []
        for z in nominal:
            j = int(np.argmin([abs(z - w) for w in left]))
            out.append(left.pop(j))
        return np.array(out)
    best = min(itertools.permutations(range(n)),
               key=lambda p: sum(abs(nominal[i] - moved[p[i]]) for i in range(n)))
    return moved[list(best)]


def mode_uncertainty(dset: DerivativeSet,
                     errors: Mapping[str, float]) -> tuple[ModeUncertainty, ...]:
    """Error bars of the modes of ``dset`` from its derivatives' errors.

    Each stability derivative with a finite error σ > 0 is moved by +σ and
    by −σ; the eigenvalues of both sets, paired with the nominal ones, give
    the central difference of each; the changes are summed in squares over
    the derivatives, separately for the real and the imaginary parts.
    """
    modes = eigen_modes(LinearModel.from_derivatives(dset).A, dset.wingbeat_frequency_hz)
    lam = np.array([m.eigenvalue for m in modes])
    sq_re = np.zeros(lam.size)
    sq_im = np.zeros(lam.size)
    for name in STABILITY_NAMES:
        sigma = errors.get(name, math.nan)
        if not math.isfinite(sigma) or sigma <= 0.0:
            continue
        moved = []
        for sign in (1.0, -1.0):
            st = dict(dset.stability)
            st[name] = st[name] + sign * sigma
            moved.append(_paired(lam, _eigenvalues(replace(dset, stability=st))))
        delta = 0.5 * (moved[0] - moved[1])
        sq_re += delta.real**2
        sq_im += delta.imag**2
    # a derivative with an infinite error leaves every mode unknown
    unknown = any(math.isinf(errors.get(n, 0.0)) for n in STABILITY_NAMES)
    out = []
    for m, z, e_re, e_im in zip(modes, lam, np.sqrt(sq_re), np.sqrt(sq_im)):
        if unknown:
            e_re = e_im = math.inf
        re, im = z.real, abs(z.imag)
        out.append(ModeUncertainty(
            index=m.index, eigenvalue=complex(z), error_real=float(e_re),
            error_imag=float(e_im),
            period_error=2.0 * math.pi * e_im / im**2 if im > 0 else math.nan,
            time_to_double_error=math.log(2.0) * e_re / re**2 if re > 0 else math.nan,
            time_to_half_error=math.log(2.0) * e_re / re**2 if re < 0 else math.nan,
            stability_uncertain=bool(e_re >= abs(re)),
        ))
    return tuple(out)
