"""O-H grid around the right wing (docs/method.md §6), its levels, quality report and files.

Topology and array conventions are those of ``docs/architecture.md``:
``nodes[i, j, k]`` in the wing frame, units of c̄; i from the wing surface
(or the sheet beyond the span) to the outer boundary, j around the section
(j = 0 trailing edge, lower side, leading edge at j = (NJ−1)/2, upper side,
j = NJ−1 repeats j = 0), k along the span from beyond the root to beyond
the tip.  Every k plane is a plane y = const.

Construction (``docs/grid.md`` has the details and figures), in every k
plane: the i = const lines are stadia (flat segment with semicircular ends)
of radius phi around a segment that, from the wall outwards, shrinks from
the section's flat part to a point and moves to a far-field centre common
to all planes, so the wall is i = 0, the first lines are the exact offset
curves of the section and the outer lines are the same circles in every
plane; the stadia are nested, so no cell can fold.  The j lines are the
orthogonal trajectories of that family from the wall nodes (traced with a
numba kernel), which makes the grid orthogonal near the wall; further out
the nodes slide along their i lines to an even spacing around the outer
boundary.  Beyond the span ends, and at the two span ends of the wing
itself, the section is the zero-thickness sheet along the end chord: the
wall nodes of the full-thickness grid are moved onto it and the
displacement decays away from the wall.  The ``paper`` level builds in
about a second.

Levels are defined in ``grids/levels.toml`` (directory overridable with the
environment variable ``FLAPCFD_GRIDS``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from flapcfd.case import Case
from flapcfd.config import ConfigError, Field, Table, read_toml, validate
from flapcfd.wing.geometry import Wing, stadium_arclength, stadium_point, two_sided_stretching
from flapcfd.kernels.tracing import trace_orthogonal

__all__ = [
    "Grid",
    "Level",
    "build_grid",
    "geometric_stretching",
    "grids_dir",
    "load_levels",
    "get_level",
]


# In each plane the i-line stadia shrink their segment and move their centre
# over _SHRINK_LENGTH times (half-length + centre shift) of the wall's
# segment: |dc/dphi| + |dL/dphi| <= 0.86 / _SHRINK_LENGTH keeps them nested
# and the spacing beyond leading and trailing edge smooth.
_SHRINK_LENGTH = 1.5
# Runge-Kutta substeps per level when tracing the j lines.
_SUBSTEPS = 4
# Distances from the wall (units of c̄) between which the nodes move along
# the i lines from the orthogonal trajectories to an even spacing.
_EVEN_FROM = 0.15
_EVEN_AT = 4.0
# Decay length of the wall displacement onto the sheet, in plate thicknesses.
_SHEET_DECAY = 3.0

F = Field
LEVEL_TABLE = Table(
    "One grid level (lengths in units of the mean chord).",
    {
        "description": F("str", "what the level is for", default=""),
        "ni": F("int", "nodes normal to the wall, wall to outer boundary", lo=3),
        "nj": F("int", "nodes around the section (odd; node nj-1 repeats node 0)", lo=9),
        "nk": F("int", "nodes along the span", lo=4),
        "root_cells": F("int", "span cells beyond the root", lo=1),
        "wing_cells": F("int", "span cells on the wing", lo=2),
        "tip_cells": F("int", "span cells beyond the tip", lo=1),
        "wall_spacing": F("float", "first normal spacing at the wall", lo=0, lo_open=True),
        "outer_distance": F(
            "float", "distance of the outer boundary and of the span-end planes from the wing",
            lo=0, lo_open=True,
        ),
        "edge_spacing": F(
            "float", "spacing around the section at leading and trailing edge (chord c)", lo=0,
            lo_open=True,
        ),
        "span_end_spacing": F("float", "span spacing at root and tip", lo=0, lo_open=True),
        "steps_per_cycle": F("int", "default physical time steps per wing beat", lo=4),
    },
)


@dataclass(frozen=True)
class Level:
    """A grid level from ``grids/levels.toml`` (see :data:`LEVEL_TABLE`)."""

    name: str
    ni: int
    nj: int
    nk: int
    root_cells: int
    wing_cells: int
    tip_cells: int
    wall_spacing: float
    outer_distance: float
    edge_spacing: float
    span_end_spacing: float
    steps_per_cycle: int
    description: str = ""
    source: str = "grids/levels.toml"

    @property
    def shape(self) -> tuple[int, int, int]:
        """Nodes (NI, NJ, NK)."""
        return self.ni, self.nj, self.nk

    def _err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.name}.{key} = {getattr(self, key)!r}: {msg}")


def grids_dir() -> Path:
    """The directory of ``levels.toml``: ``$FLAPCFD_GRIDS`` when set, else the
    package's own copy (installed with it; in a checkout it is a link to the
    repository's ``grids/levels.toml``, the file a user edits)."""
    env = os.environ.get("FLAPCFD_GRIDS")
    return Path(env) if env else Path(__file__).resolve().parent


def geometric_stretching(n: int, first: float, length: float) -> np.ndarray:
    """Points 0 = s_0 < ... < s_n = length with a constant growth ratio.

    Raises
    ------
    ValueError
        If ``n`` intervals of at least ``first`` exceed ``length``.
    """
    if not 0.0 < first * n < length:
        raise ValueError(
            f"{n} intervals growing from {first:g} cannot end at {length:g} "
            f"(they need first spacing < {length / n:.4g})"
        )
    if n == 1:
        return np.array([0.0, length])
    log_r = brentq(lambda lr: first * math.expm1(n * lr) / math.expm1(lr) - length,
                   1e-14, 50.0 / n, xtol=1e-15)
    s = first * np.expm1(np.arange(n + 1) * log_r) / math.expm1(log_r)
    s[-1] = length
    return s


def load_levels(path: str | Path | None = None) -> dict[str, Level]:
    """Read and validate every level of ``levels.toml``.

    Parameters
    ----------
    path : path-like, optional
        The file; default ``grids_dir() / "levels.toml"``.

    Raises
    ------
    ConfigError
        Naming the file and ``level.key`` for unknown keys, bad values, an
        even ``nj``, span cells that do not add up to ``nk − 1`` or normal
        and span-end spacings that cannot fit.
    """
    path = Path(path) if path is not None else (grids_dir() / "levels.toml").resolve()
    doc, _ = read_toml(path)
    source = str(path)
    for name, raw in doc.items():
        if not isinstance(raw, dict):
            raise ConfigError(f"{source}: {name} must be a table [{name}]")
    tables = validate(doc, dict.fromkeys(doc, LEVEL_TABLE), source)
    levels = {}
    for name, vals in tables.items():
        lv = Level(name=name, source=source, **vals)
        if lv.nj % 2 == 0:
            raise lv._err("nj", "must be odd (a node at the leading edge)")
        cells = lv.root_cells + lv.wing_cells + lv.tip_cells
        if cells != lv.nk - 1:
            raise lv._err("nk", f"root_cells + wing_cells + tip_cells = {cells} must be nk - 1")
        for key, n, length in (
            ("wall_spacing", lv.ni - 1, lv.outer_distance),
            ("span_end_spacing", lv.root_cells, lv.outer_distance),
            ("span_end_spacing", lv.tip_cells, lv.outer_distance),
        ):
            try:
                geometric_stretching(n, getattr(lv, key), length)
            except ValueError as exc:
                raise lv._err(key, f"cannot fit: {exc}") from None
        levels[name] = lv
    return levels


def get_level(name: str, path: str | Path | None = None) -> Level:
    """One level by name; an unknown name is a ConfigError listing the known ones."""
    levels = load_levels(path)
    if name not in levels:
        src = next(iter(levels.values())).source if levels else str(path)
        raise ConfigError(
            f"{src}: unknown grid level {name!r} (known levels: {', '.join(levels)})"
        )
    return levels[name]


@dataclass(frozen=True, eq=False)
class Grid:
    """An O-H grid in the wing frame.

    Attributes
    ----------
    nodes : ndarray, shape (NI, NJ, NK, 3)
        Node coordinates, float64, C-contiguous, units of c̄.
    level : Level
        The level it was built for.
    k_wall : tuple of int
        Cells ``k_wall[0] <= k < k_wall[1]`` have a wall at i = 0; the other
        i = 0 faces are the cut (sheet).
    """

    nodes: np.ndarray
    level: Level
    k_wall: tuple[int, int]

    @property
    def shape(self) -> tuple[int, int, int]:
        """Nodes (NI, NJ, NK)."""
        return self.nodes.shape[:3]

    @property
    def cells(self) -> int:
        """Number of cells."""
        ni, nj, nk = self.shape
        return (ni - 1) * (nj - 1) * (nk - 1)

    @property
    def j_mirror(self) -> np.ndarray:
        """For each cell index j, the cell across the cut: NJ − 2 − j."""
        nj = self.shape[1]
        return nj - 2 - np.arange(nj - 1)

    @property
    def wall_cells(self) -> np.ndarray:
        """Boolean (NJ−1, NK−1): True where the i = 0 face of cell (0, j, k) is a wall."""
        _, nj, nk = self.shape
        mask = np.zeros((nj - 1, nk - 1), dtype=bool)
        mask[:, self.k_wall[0]:self.k_wall[1]] = True
        return mask


def _span_stations(lv: Level, y_root: float, y_tip: float) -> np.ndarray:
    ds = lv.span_end_spacing
    try:
        wing = y_root + two_sided_stretching(lv.wing_cells, ds, y_tip - y_root)
    except ValueError as exc:
        raise lv._err("span_end_spacing", f"cannot fit on the wing: {exc}") from None
    root = y_root - geometric_stretching(lv.root_cells, ds, lv.outer_distance)[:0:-1]
    tip = y_tip + geometric_stretching(lv.tip_cells, ds, lv.outer_distance)[1:]
    return np.concatenate([root, wing, tip])


def _levels(lv: Level, wing: Wing, lo: float, hi: float, lam: float) -> np.ndarray:
    """Radii phi of the level-set stadia (the same in every plane), (NI,).

    phi − h grows geometrically from the level's first spacing; the outer
    level, a circle about the far-field centre (lo + hi)/2, is the smallest
    that encloses the whole wing's outline (the segment [lo, hi] thickened
    by the edge radius) offset by the outer distance: no outer node comes
    nearer the wing than that.
    """
    h = wing.section.radius
    outer = 0.5 * (hi - lo) + h + lv.outer_distance
    if math.exp(-(((outer - h) / lam) ** 2)) > 1e-12:
        raise lv._err("outer_distance", "too small for the far field to become circular")
    return h + geometric_stretching(lv.ni - 1, lv.wall_spacing, outer - h)


def _redistribute(x, z, levels, ell, shift, h, lam, m):
    """Move the nodes along their level sets towards an even spacing far out.

    The fraction of the way around each level set blends from the
    trajectories' (orthogonal) to uniform in j, over distances from
    ``_EVEN_FROM`` to ``_EVEN_AT`` from the wall (smooth in log distance).
    """
    d = np.maximum(levels - h, 1e-300)[:, None, None]
    t = np.clip(np.log(d / _EVEN_FROM) / math.log(_EVEN_AT / _EVEN_FROM), 0.0, 1.0)
    beta = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    radius = levels[:, None, None]
    g = np.exp(-(((radius - h) / lam[None, None, :]) ** 2))  # as in stadium_segment
    c, seg = shift[None, None, :] * (1.0 - g), ell[None, None, :] * g
    half = np.pi * radius + 2.0 * seg
    w = stadium_arclength(seg, radius, x - c, z) / half
    w = (1.0 - beta) * w + beta * (np.arange(m + 1) / m)[None, :, None]
    xn, zn = stadium_point(seg, radius, w * half)
    return xn + c, zn


def build_grid(case: Case, level: str | Level) -> Grid:
    """Generate the O-H grid of a case's wing at a level.

    Parameters
    ----------
    case : Case
        Supplies the planform and section (``[wing]``, ``[insect]``).
    level : str or Level
        A level name from ``grids/levels.toml`` or a :class:`Level`.

    Returns
    -------
    Grid

    Raises
    ------
    ConfigError
        For bad geometry (see :meth:`flapcfd.wing.geometry.Wing.from_case`), an
        unknown level, or spacings that do not fit this wing.
    """
    lv = get_level(level) if isinstance(level, str) else level
    wing = Wing.from_case(case)
    sec, pf = wing.section, wing.planform
    m = (lv.nj - 1) // 2
    try:
        frac = sec.wall_fractions(m, lv.edge_spacing)
    except ValueError as exc:
        raise lv._err("edge_spacing", f"cannot fit around the section: {exc}") from None
    y = _span_stations(lv, pf.y_root, pf.y_tip)
    chord, x_mid, rho_k = wing.stations(y)

    # Full-thickness grid in every plane: the i lines are stadia around a
    # segment that shrinks from the wall's to the far-field centre (circles,
    # the same in every plane, far out), the j lines their orthogonal
    # trajectories from the wall nodes, moved along the i lines to an even
    # spacing far from the wing.
    h = sec.radius
    ell = 0.5 * chord - h
    yy = np.linspace(pf.y_root, pf.y_tip, 1001)
    lo, hi = pf.trailing_edge(yy).min() + h, pf.leading_edge(yy).max() - h
    shift = 0.5 * (lo + hi) - x_mid
    lam = _SHRINK_LENGTH * (ell + np.abs(shift))
    levels = _levels(lv, wing, lo, hi, float(lam.max()))
    x0, z0 = stadium_point(ell[None, :], h, frac[:, None] * sec.perimeter_half(chord, h)[None, :])
    x, z = trace_orthogonal(np.ascontiguousarray(x0), np.ascontiguousarray(z0), ell, shift, h, lam,
                  levels, _SUBSTEPS)
    x, z = _redistribute(x, z, levels, ell, shift, h, lam, m)
    z[:, [0, m]] = 0.0  # trailing- and leading-edge lines: on the chord line exactly
    x += x_mid[None, None, :]

    # thinner sections (span ends, sheet): move the wall nodes, decay outwards
    thin = rho_k < h
    if np.any(thin):
        xt, zt = stadium_point(
            (0.5 * chord[thin] - rho_k[thin])[None, :], rho_k[thin][None, :],
            frac[:, None] * sec.perimeter_half(chord[thin], rho_k[thin])[None, :],
        )
        xt = xt + x_mid[thin][None, :]
        decay = np.exp(-(levels - h) / (_SHEET_DECAY * sec.thickness))[:, None, None]
        x[:, :, thin] += decay * (xt - x[0][:, thin])[None]
        z[:, :, thin] += decay * (zt - z[0][:, thin])[None]
        x[0][:, thin] = xt  # exactly on the sheet or the thinned section
        z[0][:, thin] = zt

    ni, nk = lv.ni, len(y)
    nodes = np.empty((ni, lv.nj, nk, 3))
    nodes[:, : m + 1, :, 0] = x
    nodes[:, : m + 1, :, 2] = z
    nodes[:, m + 1 :, :, 0] = nodes[:, m - 1 :: -1, :, 0]
    nodes[:, m + 1 :, :, 2] = -nodes[:, m - 1 :: -1, :, 2]
    nodes[..., 1] = y[None, None, :]
    k_wall = (lv.root_cells, lv.root_cells + lv.wing_cells)
    return Grid(np.ascontiguousarray(nodes), lv, k_wall)


