"""Wing geometry (docs/method.md §5): the planform, the section and their union.

Everything here is in the wing frame of ``docs/architecture.md`` and in units
of the mean chord c̄ (the case's ``insect.mean_chord_mm``): ``y`` along the
span from the hinge (y = r), ``x`` along the chord towards the leading edge,
``z`` the thickness direction, the pitch axis is ``x = z = 0``.

Planform
    ``planform = 'beta'``: Ellington's beta-function chord
    c(r̂) = (S/R) r̂^(p−1) (1 − r̂)^(q−1) / B(p, q), r̂ = r/R, with p, q from
    r̂1, r̂2 (r̂1 the case's ``wing.r1_over_R``, or from Ellington's shape law
    r̂2 = 0.929 r̂1^0.732 when that is 0).  The
    beta function closes to zero chord at root and tip; a zero chord would
    give the grid degenerate cells, so the chord is closed smoothly onto a
    small end chord (:data:`END_CHORD`) with the smooth maximum
    ``(c^4 + c_end^4)^(1/4)`` (zero slope at both ends) and rescaled so that
    the area is exactly S.  Each section lies a fraction ``pitch_axis`` of
    its chord behind its leading edge: x ∈ [−(1−a) c, a c].

    ``planform = 'table'``: rows [r/R, leading edge, trailing edge] (edges
    in units of c̄ along x, forward positive, from any chordwise reference),
    interpolated with monotone cubic (PCHIP) splines and closed onto
    :data:`END_CHORD` in the same way, about the point ``pitch_axis`` of the
    local chord behind the leading edge.  The outline
    is shifted chordwise so that the pitch axis lies ``pitch_axis`` of the
    local chord behind the leading edge in the chord-weighted mean over the
    span, exactly at every station for an unswept outline.  A table is not
    rescaled: its S, c̄ and r̂2 must agree with the case's within 0.5 %.

Section
    A flat plate of thickness t c̄ (``thickness_over_chord``) with
    semicircular leading and trailing edges of radius t c̄ / 2 (a
    "stadium"), the same at every span station.  Towards the two span ends
    the thickness closes like a semicircle of the same radius, so the
    wing's surface ends in a sheet of zero thickness at root and tip, and
    beyond them (where the O-H grid continues) the section is the sheet
    along the chord of the end section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import brentq
from scipy.special import beta as beta_fn

from flapcfd.case import Case
from flapcfd.config import ConfigError

__all__ = [
    "END_CHORD",
    "MOMENT_TOLERANCE",
    "Planform",
    "Section",
    "Wing",
    "beta_chord",
    "beta_parameters",
    "shape_law_r1",
    "planform_moments",
    "quadrature_rule",
    "graded_breaks",
    "stadium_point",
    "stadium_arclength",
    "two_sided_stretching",
]

END_CHORD = 0.1
"""Chord (units of c̄) onto which the planform closes at root and tip.

Small enough that the closure changes S and r̂2 by less than 0.05 % before
the rescaling to S, large enough that the sheet beyond the span ends keeps
cells of sensible size."""

MOMENT_TOLERANCE = 0.005
"""Largest relative error of S, c̄ and r̂2 against the case (docs/method.md §5)."""

_CLOSURE_POWER = 4  # exponent of the smooth maximum: zero chord slope at the ends
_ArrayFn = Callable[[np.ndarray], np.ndarray]


def shape_law_r1(r2_hat: float) -> float:
    """r̂1 from Ellington's (1984) shape law r̂2 = 0.929 r̂1^0.732."""
    return (r2_hat / 0.929) ** (1.0 / 0.732)


def beta_parameters(r2_hat: float, r1_hat: float = 0.0) -> tuple[float, float, float]:
    """Ellington's beta-function parameters for given moments r̂1, r̂2.

    Parameters
    ----------
    r2_hat : float
        Non-dimensional radius of the second moment of area, r2/R.
    r1_hat : float
        Non-dimensional radius of the first moment, r1/R (the case's
        ``wing.r1_over_R``); 0 takes it from the shape law
        (:func:`shape_law_r1`).

    Returns
    -------
    p, q, r1_hat : float
        Exponents of the beta function and the first-moment radius used.

    Raises
    ------
    ConfigError
        If no beta function with p, q > 1 (a chord that closes at root and
        tip) has these moments; the message names ``wing.r1_over_R`` when
        r̂1 was given, ``insect.r2_over_R`` otherwise.
    """
    given = r1_hat != 0.0
    r1 = r1_hat if given else shape_law_r1(r2_hat)
    var = r2_hat**2 - r1**2
    bracket = r1 * (1.0 - r1) / var - 1.0 if var > 0 else -1.0
    p, q = r1 * bracket, (1.0 - r1) * bracket
    if not (p > 1.0 and q > 1.0):
        if given:
            raise ConfigError(
                f"wing.r1_over_R = {r1_hat:g} with insect.r2_over_R = {r2_hat:g} gives no "
                f"beta-function planform that closes at root and tip (p = {p:.4g}, "
                f"q = {q:.4g}; need p > 1 and q > 1: r1/R below r2/R and close enough to it; "
                f"the shape law gives {shape_law_r1(r2_hat):.4g}, 0 takes that)"
            )
        raise ConfigError(
            f"insect.r2_over_R = {r2_hat:g} gives no beta-function planform that closes at "
            f"root and tip (r1/R = {r1:.4g}, p = {p:.4g}, q = {q:.4g}; need p > 1 and q > 1)"
        )
    return p, q, r1


def beta_chord(r_hat: np.ndarray, p: float, q: float) -> np.ndarray:
    """Ellington's beta-function chord c/c̄ = r̂^(p−1) (1 − r̂)^(q−1) / B(p, q).

    Parameters
    ----------
    r_hat : ndarray
        Span positions r/R in [0, 1].
    p, q : float
        Exponents (see :func:`beta_parameters`).

    Returns
    -------
    ndarray
        Chord over the mean chord; its integral over r̂ ∈ [0, 1] is 1.
    """
    r = np.clip(np.asarray(r_hat, dtype=float), 0.0, 1.0)
    return r ** (p - 1.0) * (1.0 - r) ** (q - 1.0) / beta_fn(p, q)


def quadrature_rule(
    y0: float, y1: float, breaks: tuple[float, ...] = (), order: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss–Legendre nodes and weights on [y0, y1].

    One ``order``-point rule on every interval between ``breaks`` (those
    inside (y0, y1)); exact for piecewise polynomials of degree < 2 order
    with those breaks, and accurate for end singularities like r^0.63 when
    the breaks are graded geometrically towards them.
    """
    edges = np.array([y0, *sorted(b for b in breaks if y0 < b < y1), y1])
    u, w = np.polynomial.legendre.leggauss(order)
    half = 0.5 * np.diff(edges)[:, None]
    nodes = 0.5 * (edges[1:] + edges[:-1])[:, None] + half * u[None, :]
    return nodes.ravel(), (half * w[None, :]).ravel()


def planform_moments(
    chord: _ArrayFn, y_root: float, y_tip: float, R: float, breaks: tuple[float, ...] = ()
) -> dict[str, float]:
    """Area and moment radii of a chord distribution.

    Parameters
    ----------
    chord : callable
        c(y) in units of c̄, vectorized.
    y_root, y_tip : float
        Span ends (units of c̄, from the hinge).
    R : float
        Wing length (units of c̄) that normalizes the radii.
    breaks : tuple of float
        Break points of :func:`quadrature_rule`: where c(y) is not smooth,
        graded towards singular ends.

    Returns
    -------
    dict
        ``S`` (area, c̄²), ``cbar`` (S / R, c̄), ``r1_hat`` and ``r2_hat``
        (∫c r^k dr = S (r̂k R)^k).
    """
    y, w = quadrature_rule(y_root, y_tip, breaks)
    cw = chord(y) * w
    S, m1, m2 = cw.sum(), (cw * y).sum(), (cw * y * y).sum()
    return {"S": float(S), "cbar": float(S / R), "r1_hat": float(m1 / (S * R)),
            "r2_hat": float(np.sqrt(m2 / S) / R)}


def graded_breaks(y0: float, y1: float, levels: int = 14) -> tuple[float, ...]:
    """Break points graded geometrically (ratio 4) towards both ends of [y0, y1]."""
    f = 4.0 ** -np.arange(1, levels + 1)
    length = y1 - y0
    return tuple(np.concatenate([y0 + length * f, y1 - length * f]))


def _smooth_max(c: np.ndarray, floor: float) -> np.ndarray:
    n = _CLOSURE_POWER
    return (np.maximum(c, 0.0) ** n + floor**n) ** (1.0 / n)


@dataclass(frozen=True, eq=False)
class Planform:
    """Outline of the right wing in the wing frame (units of c̄).

    Build it with :meth:`from_case`.  Positions ``y`` outside
    [``y_root``, ``y_tip``] take the values at the nearer end (the chord of
    the sheet that continues the section beyond the span).

    Attributes
    ----------
    kind : str
        ``'beta'`` or ``'table'``.
    R : float
        Wing length (hinge to tip), units of c̄; ``y_tip = R``.
    y_root : float
        Span position of the root (0 for the beta planform).
    pitch_axis : float
        The case's ``wing.pitch_axis`` a.
    S_case, r2_hat_case : float
        The case's area (c̄²) and r2/R, the targets of :meth:`errors`.
    """

    kind: str
    R: float
    y_root: float
    pitch_axis: float
    S_case: float
    r2_hat_case: float
    _chord: _ArrayFn = field(repr=False)
    _mid: _ArrayFn = field(repr=False)
    _breaks: tuple[float, ...] = field(default=(), repr=False)

    @property
    def y_tip(self) -> float:
        """Span position of the tip, = R."""
        return self.R

    def _clamp(self, y: np.ndarray | float) -> np.ndarray:
        return np.clip(np.asarray(y, dtype=float), self.y_root, self.y_tip)

    def chord(self, y: np.ndarray | float) -> np.ndarray:
        """Local chord c(y), units of c̄."""
        return self._chord(self._clamp(y))

    def mid_chord(self, y: np.ndarray | float) -> np.ndarray:
        """x of the local mid-chord point."""
        return self._mid(self._clamp(y))

    def leading_edge(self, y: np.ndarray | float) -> np.ndarray:
        """x of the leading edge (beta planform: a c(y))."""
        return self.mid_chord(y) + 0.5 * self.chord(y)

    def trailing_edge(self, y: np.ndarray | float) -> np.ndarray:
        """x of the trailing edge (beta planform: −(1 − a) c(y))."""
        return self.mid_chord(y) - 0.5 * self.chord(y)

    @cached_property
    def moments(self) -> dict[str, float]:
        """``S``, ``cbar``, ``r1_hat``, ``r2_hat`` of this outline (quadrature)."""
        return planform_moments(self._chord, self.y_root, self.y_tip, self.R, self._breaks)

    def errors(self) -> dict[str, float]:
        """Relative errors of S, c̄ and r̂2 against the case's values.

        The case's mean chord is the unit of length, so its c̄ is 1.
        """
        m = self.moments
        return {
            "S": m["S"] / self.S_case - 1.0,
            "cbar": m["cbar"] - 1.0,
            "r2_hat": m["r2_hat"] / self.r2_hat_case - 1.0,
        }

    @classmethod
    def from_case(cls, case: Case) -> "Planform":
        """The planform of a case (``[wing]`` and ``[insect]`` tables).

        Raises
        ------
        ConfigError
            For a bad planform table, a planform whose moments miss the
            case's by more than :data:`MOMENT_TOLERANCE`, or a beta planform
            that cannot be built for the case's r̂2.
        """
        ins, wing = case["insect"], case["wing"]
        cbar_mm = ins["mean_chord_mm"]
        R = ins["wing_length_mm"] / cbar_mm
        S = ins["wing_area_mm2"] / cbar_mm**2
        r2_hat = ins["r2_over_R"]
        a = wing["pitch_axis"]
        if wing["planform"] == "beta":
            try:
                p, q, _ = beta_parameters(r2_hat, wing["r1_over_R"])
            except ConfigError as exc:
                raise ConfigError(f"{case.source}: {exc}") from None

            def raw(y: np.ndarray) -> np.ndarray:
                return (S / R) * beta_chord(y / R, p, q)

            breaks = graded_breaks(0.0, R)  # r^(p-1), (1-r)^(q-1) at the ends
            closed = planform_moments(lambda y: _smooth_max(raw(y), END_CHORD), 0.0, R, R, breaks)
            scale = S / closed["S"]

            def chord(y: np.ndarray) -> np.ndarray:
                return scale * _smooth_max(raw(y), END_CHORD)

            def mid(y: np.ndarray) -> np.ndarray:
                return (a - 0.5) * chord(y)

            pf = cls("beta", R, 0.0, a, S, r2_hat, chord, mid, breaks)
        else:
            pf = cls._from_table(case, R, S, r2_hat, a)
        pf._check_moments(case.source)
        return pf

    @classmethod
    def _from_table(cls, case: Case, R: float, S: float, r2_hat: float, a: float) -> "Planform":
        where = f"{case.source}: wing.planform_table"
        rows = np.asarray(case["wing"]["planform_table"], dtype=float)
        r_hat, le, te = rows[:, 0], rows[:, 1], rows[:, 2]
        if np.any(np.diff(r_hat) <= 0):
            raise ConfigError(f"{where}: r/R (first column) must increase strictly from row to row")
        if r_hat[0] < 0.0 or abs(r_hat[-1] - 1.0) > 1e-9:
            raise ConfigError(
                f"{where}: r/R must start at or after the hinge (>= 0) and end at the tip (= 1); "
                f"got {r_hat[0]:g} ... {r_hat[-1]:g}"
            )
        c_rows = le - te
        for i, c in enumerate(c_rows):
            end = i in (0, len(c_rows) - 1)
            if c < 0 or (c == 0 and not end):
                raise ConfigError(
                    f"{where}: row {i} (r/R = {r_hat[i]:g}) has a negative or zero chord "
                    f"(leading edge {le[i]:g} <= trailing edge {te[i]:g})"
                )
        le_fn = PchipInterpolator(r_hat * R, le)
        te_fn = PchipInterpolator(r_hat * R, te)
        y_root = float(r_hat[0] * R)
        dense = np.linspace(y_root, R, 4001)
        if np.any(le_fn(dense) - te_fn(dense) < 0):
            raise ConfigError(f"{where}: the interpolated outline has a negative chord between rows")

        def chord(y: np.ndarray) -> np.ndarray:
            return _smooth_max(le_fn(y) - te_fn(y), END_CHORD)

        def axis_point(y: np.ndarray) -> np.ndarray:  # a of the chord behind the table's LE
            return le_fn(y) - a * (le_fn(y) - te_fn(y))

        breaks = tuple(float(v) for v in r_hat[1:-1] * R) + graded_breaks(y_root, R)
        y, w = quadrature_rule(y_root, R, breaks)
        weight = chord(y) * w
        shift = float((weight * axis_point(y)).sum() / weight.sum())

        def mid(y: np.ndarray) -> np.ndarray:
            return axis_point(y) - shift + (a - 0.5) * chord(y)

        return cls("table", R, y_root, a, S, r2_hat, chord, mid, breaks)

    def _check_moments(self, source: str) -> None:
        key = {"S": "insect.wing_area_mm2", "cbar": "insect.mean_chord_mm",
               "r2_hat": "insect.r2_over_R"}
        if self.kind == "table":
            key = dict.fromkeys(key, "wing.planform_table")
        m = self.moments
        for name, err in self.errors().items():
            if abs(err) > MOMENT_TOLERANCE:
                raise ConfigError(
                    f"{source}: {key[name]}: the {self.kind} planform gives S = {m['S']:.5g}, "
                    f"c = {m['cbar']:.5g}, r2/R = {m['r2_hat']:.5g} (units of the mean chord); "
                    f"{name} is off the case's value by {100 * err:+.3f} % "
                    f"(allowed {100 * MOMENT_TOLERANCE:g} %)"
                )


def stadium_point(ell: np.ndarray, rho: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point on the lower half of a stadium, from the trailing edge.

    The stadium is a flat segment of half-length ``ell`` (centred at x = 0)
    with semicircular ends of radius ``rho``: it runs from the trailing edge
    (−ell − rho, 0) over a quarter circle, the flat lower side z = −rho and a
    quarter circle to the leading edge (ell + rho, 0).  Arrays broadcast.

    Parameters
    ----------
    ell, rho : ndarray
        Half-length of the flat part and edge radius (``rho`` may be 0: a
        segment).
    s : ndarray
        Arc length from the trailing edge, 0 <= s <= pi rho + 2 ell.

    Returns
    -------
    x, z : ndarray
        Coordinates relative to the stadium's centre.
    """
    ell, rho, s = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ell, rho, s)))
    quarter = 0.5 * np.pi * rho
    s = np.clip(s, 0.0, 2.0 * quarter + 2.0 * ell)
    safe = np.where(rho > 0, rho, 1.0)
    phi_te = s / safe
    phi_le = (s - quarter - 2.0 * ell) / safe
    on_te, on_le = s < quarter, s > quarter + 2.0 * ell
    x = np.where(on_te, -ell - rho * np.cos(phi_te),
                 np.where(on_le, ell + rho * np.sin(phi_le), -ell + (s - quarter)))
    z = np.where(on_te, -rho * np.sin(phi_te), np.where(on_le, -rho * np.cos(phi_le), -rho))
    return x, z


def stadium_arclength(
    ell: np.ndarray, rho: np.ndarray, x: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """Arc length from the trailing edge of a point on the lower half of a stadium.

    The inverse of :func:`stadium_point` for points (x, z), z <= 0, on the
    stadium (``ell``, ``rho`` > 0).  Arrays broadcast.
    """
    ell, rho, x, z = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ell, rho, x, z)))
    quarter = 0.5 * np.pi * rho
    te = rho * np.arctan2(-z, -(x + ell))
    le = quarter + 2.0 * ell + rho * np.arctan2(x - ell, -z)
    return np.where(x < -ell, te, np.where(x > ell, le, quarter + x + ell))


def two_sided_stretching(n: int, first: float, length: float) -> np.ndarray:
    """Points 0 = s_0 < ... < s_n = length clustered symmetrically at both ends.

    A hyperbolic-tangent distribution (Vinokur) whose first and last
    intervals are exactly ``first``.

    Raises
    ------
    ValueError
        If ``first`` is not smaller than the uniform interval length / n.
    """
    if not 0.0 < first < length / n:
        raise ValueError(
            f"an end spacing of {first:g} does not fit {n} intervals over {length:g} "
            f"(it must be smaller than the uniform spacing {length / n:.4g})"
        )
    u = np.arange(n + 1) / n

    def dist(delta: float) -> np.ndarray:
        return 0.5 * length * (1.0 + np.tanh(delta * (u - 0.5)) / np.tanh(0.5 * delta))

    delta = brentq(lambda dl: dist(dl)[1] - first, 1e-8, 200.0, xtol=1e-14)
    s = dist(delta)
    s[0], s[-1] = 0.0, length
    return s


@dataclass(frozen=True)
class Section:
    """Flat-plate section with semicircular edges (units of c̄).

    Attributes
    ----------
    thickness : float
        Plate thickness t c̄; the edge radius is half of it.
    """

    thickness: float

    @property
    def radius(self) -> float:
        """Radius of the rounded leading and trailing edges."""
        return 0.5 * self.thickness

    def perimeter_half(self, chord: np.ndarray | float, rho: np.ndarray | float) -> np.ndarray:
        """Length of one side (trailing edge to leading edge) at edge radius ``rho``."""
        rho = np.asarray(rho, dtype=float)
        return np.pi * rho + 2.0 * (0.5 * np.asarray(chord, dtype=float) - rho)

    def wall_fractions(self, m: int, edge_spacing: float) -> np.ndarray:
        """Arc-length fractions of the m + 1 points on one side, trailing to leading edge.

        They cluster towards both edges so that the spacing there is
        ``edge_spacing`` on a section of chord c̄; every station uses the same
        fractions, so the O-index lines run smoothly along the span.

        Raises
        ------
        ValueError
            If the spacing does not fit m intervals.
        """
        length = float(self.perimeter_half(1.0, self.radius))
        return two_sided_stretching(m, edge_spacing, length) / length

    def outline(
        self, fractions: np.ndarray, chord: float, x_mid: float, rho: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The closed O-index curve of a section: 2m + 1 points.

        j = 0 is the trailing edge; the lower side (z < 0) runs to the
        leading edge at j = m, the upper side back to j = 2m, which repeats
        j = 0.  Points j and 2m − j are mirror images in z, so for
        ``rho = 0`` (the sheet) they coincide.

        Parameters
        ----------
        fractions : ndarray
            Output of :meth:`wall_fractions` (m + 1 values).
        chord, x_mid : float
            Local chord and mid-chord position.
        rho : float
            Local edge radius = half-thickness (0 <= rho <= radius).

        Returns
        -------
        x, z : ndarray
        """
        ell = 0.5 * chord - rho
        x, z = stadium_point(ell, rho, fractions * self.perimeter_half(chord, rho))
        x = np.concatenate([x, x[-2::-1]]) + x_mid
        z = np.concatenate([z, -z[-2::-1]])
        return x, z

    def distance(
        self, x: np.ndarray, z: np.ndarray, chord: float, x_mid: float, rho: float
    ) -> np.ndarray:
        """Signed distance of points from the section surface (negative inside)."""
        ell = 0.5 * chord - rho
        dx = np.maximum(np.abs(np.asarray(x) - x_mid) - ell, 0.0)
        return np.hypot(dx, np.asarray(z)) - rho


@dataclass(frozen=True)
class Wing:
    """The right wing: a planform, a section, and the thickness closure at the span ends.

    Attributes
    ----------
    planform : Planform
    section : Section
    """

    planform: Planform
    section: Section

    @classmethod
    def from_case(cls, case: Case) -> "Wing":
        """The wing of a case.

        Raises
        ------
        ConfigError
            For a bad planform (see :meth:`Planform.from_case`) or a plate
            thicker than the smallest chord of the wing.
        """
        pf = Planform.from_case(case)
        t = case["wing"]["thickness_over_chord"]
        y = np.linspace(pf.y_root, pf.y_tip, 2001)
        c_min = float(pf.chord(y).min())
        if t >= c_min:
            raise ConfigError(
                f"{case.source}: wing.thickness_over_chord = {t:g} is not smaller than the "
                f"wing's smallest chord ({c_min:.4g} mean chords, at the root and tip closure)"
            )
        return cls(pf, Section(t))

    def half_thickness(self, y: np.ndarray | float) -> np.ndarray:
        """Local half-thickness = edge radius: the plate's, closing like a
        semicircle over the last edge radius at root and tip, 0 beyond."""
        y = np.asarray(y, dtype=float)
        h = self.section.radius
        d = np.minimum(y - self.planform.y_root, self.planform.y_tip - y)
        inside = np.clip(d / h, 0.0, 1.0)
        return h * np.sqrt(1.0 - (1.0 - inside) ** 2)

    def stations(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Chord, mid-chord x and half-thickness at span positions ``y``.

        Beyond the span ends the chord and mid-chord are the end section's
        and the half-thickness is 0 (the sheet).
        """
        return self.planform.chord(y), self.planform.mid_chord(y), self.half_thickness(y)
