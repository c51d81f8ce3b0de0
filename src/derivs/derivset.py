"""Derivative sets: the stability and control derivatives of a hovering
insect with the non-dimensional mass, inertia and gravity they are scaled
with (docs/method.md §9, §10).

A derivative set is a TOML file::

    [set]                  # optional
    name = "hoverfly-published"
    description = "..."

    [insect]               # either the four numbers ...
    m_plus = 64.24
    Iy_plus = 11.65
    g_plus = 0.0227
    wingbeat_frequency_hz = 160.0
    # ... or a case file they follow from (path relative to this file):
    # case = "hoverfly.toml"

    [stability]            # dX+/du+ etc., all nine required
    Xu = -1.28
    ...

    [control]              # optional; per radian, all twelve when present
    XPhi = 0.0
    ...

Keys are checked with :mod:`flapcfd.config`: unknown or missing keys, wrong
types and non-finite numbers are :class:`~flapcfd.config.ConfigError` naming
the file and the ``table.key``.  The same set is stored in the ``derivatives/``
group of a results HDF5 file (``docs/hdf5-schema.md``), written and read by
:mod:`derivs.resultsfile`, whose :func:`~derivs.resultsfile.load_derivative_set`
reads either form.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapcfd.case import load_case
from flapcfd.config import (
    ConfigError, Field, Table, dump_toml, parse_toml, validate,
)

from derivs.problem import CONTROL_NAMES, CONTROL_SUFFIX, STABILITY_NAMES

__all__ = [
    "INSECT_NAMES",
    "DerivativeSet",
    "derivative_set_from_text",
]

#: The largest magnitude of a derivative taken as plausible (non-dimensional
#: derivatives of a hovering insect are of order 0.01 to 10).
DERIVATIVE_LIMIT = 1e4

#: The scaling quantities of docs/method.md §2 / §10.
INSECT_NAMES = ("m_plus", "Iy_plus", "g_plus", "wingbeat_frequency_hz")

_STATE_WORDS = {"u": "u+", "w": "w+", "q": "q+"}
_CONTROL_WORDS = {k: name for name, k in CONTROL_SUFFIX.items()}


def _derivative_doc(name: str) -> str:
    force = {"X": "X+", "Z": "Z+", "M": "M+"}[name[0]]
    wrt = name[1:]
    if wrt in _STATE_WORDS:
        return f"d{force}/d{_STATE_WORDS[wrt]}"
    return f"d{force}/d{_CONTROL_WORDS[wrt]} per radian"


F = Field
_INSECT = Table(
    "Scaling of the equations of motion (docs/method.md §2): give all four numbers, or `case`.",
    {
        "m_plus": F("float", "non-dimensional mass m+", default=None, lo=0.1, hi=1e5),
        "Iy_plus": F(
            "float", "non-dimensional pitch moment of inertia about the CM Iy+", default=None,
            lo=1e-3, hi=1e5,
        ),
        "g_plus": F("float", "non-dimensional gravity g t_w / U", default=None, lo=0, hi=10),
        "wingbeat_frequency_hz": F(
            "float", "wing-beat frequency n (converts wing beats to seconds)", default=None,
            lo=0, hi=2000, lo_open=True, unit="Hz",
        ),
        "case": F(
            "str", "case file (path relative to this file) from which m+, Iy+, g+ and n "
            "follow; instead of the four numbers", default=None,
        ),
    },
)
SCHEMA: dict[str, Table] = {
    "set": Table(
        "Identification.",
        {
            "name": F("str", "short name; default: the file name without extension", default=""),
            "description": F("str", "free text: where the numbers come from", default=""),
        },
        optional=True,
    ),
    "insect": _INSECT,
    "stability": Table(
        "Stability derivatives (non-dimensional, docs/method.md §4, §9).",
        {n: F("float", _derivative_doc(n), lo=-DERIVATIVE_LIMIT, hi=DERIVATIVE_LIMIT)
         for n in STABILITY_NAMES},
    ),
}
CONTROL_SCHEMA: dict[str, Table] = {
    "control": Table(
        "Control derivatives per radian (docs/method.md §9); optional: without them the analysis "
        "stops after the modes.",
        {n: F("float", _derivative_doc(n), unit="1/rad", lo=-DERIVATIVE_LIMIT,
              hi=DERIVATIVE_LIMIT) for n in CONTROL_NAMES},
    ),
}


@dataclass(frozen=True)
class DerivativeSet:
    """Stability and (optional) control derivatives with their scaling.

    Attributes
    ----------
    stability : dict
        The nine stability derivatives by the names of :data:`STABILITY_NAMES`.
    control : dict or None
        The twelve control derivatives (per radian) by :data:`CONTROL_NAMES`,
        or ``None`` when the set has none.
    m_plus, Iy_plus, g_plus : float
        Non-dimensional mass, pitch moment of inertia and gravity (docs/method.md §2).
    wingbeat_frequency_hz : float
        Wing-beat frequency n, which turns wing beats into seconds.
    name, description : str
        Identification for reports.
    source : str
        Where the set was read from (a path, ``path.h5:derivatives``, ...).
    text : str
        The input text (TOML) the set came from; empty when it was built in
        code, in which case :meth:`to_toml` gives an equivalent text.
    case_text, case_path : str
        Text and path of the referenced case file when ``[insect] case`` was
        used, else empty.
    """

    stability: dict[str, float]
    control: dict[str, float] | None
    m_plus: float
    Iy_plus: float
    g_plus: float
    wingbeat_frequency_hz: float
    name: str = ""
    description: str = ""
    source: str = ""
    text: str = ""
    case_text: str = ""
    case_path: str = ""

    def summary(self) -> dict[str, object]:
        """JSON-ready: the derivatives by name (``stability``; ``control``,
        per radian, or ``None``) and the scaling they go with (``m_plus``,
        ``Iy_plus``, ``g_plus``, ``wingbeat_frequency_hz``)."""
        return {"stability": dict(self.stability),
                "control": None if self.control is None else dict(self.control),
                "m_plus": self.m_plus, "Iy_plus": self.Iy_plus, "g_plus": self.g_plus,
                "wingbeat_frequency_hz": self.wingbeat_frequency_hz}

    def __post_init__(self) -> None:
        if set(self.stability) != set(STABILITY_NAMES):
            raise ConfigError(
                f"{self.source or '<derivatives>'}: stability derivatives must be exactly "
                f"{', '.join(STABILITY_NAMES)}"
            )
        if self.control is not None and set(self.control) != set(CONTROL_NAMES):
            raise ConfigError(
                f"{self.source or '<derivatives>'}: control derivatives must be exactly "
                f"{', '.join(CONTROL_NAMES)}"
            )

    @property
    def has_control(self) -> bool:
        """Whether control derivatives are present."""
        return self.control is not None

    def stability_array(self) -> np.ndarray:
        """Stability derivatives in :data:`STABILITY_NAMES` order."""
        return np.array([self.stability[n] for n in STABILITY_NAMES], dtype=float)

    def control_array(self) -> np.ndarray | None:
        """Control derivatives in :data:`CONTROL_NAMES` order, or ``None``."""
        if self.control is None:
            return None
        return np.array([self.control[n] for n in CONTROL_NAMES], dtype=float)

    def to_toml(self) -> str:
        """The set as a derivative-set TOML text with the numbers written out."""
        tables: dict[str, dict] = {
            "set": {"name": self.name, "description": self.description},
            "insect": {k: getattr(self, k) for k in INSECT_NAMES},
            "stability": dict(self.stability),
        }
        if self.control is not None:
            tables["control"] = dict(self.control)
        return dump_toml(tables)

    def inputs(self) -> dict[str, str]:
        """Input texts for the provenance of a results file (``/input/...``)."""
        out = {"derivatives": self.text or self.to_toml()}
        if self.case_text:
            out["case"] = self.case_text
        return out


def derivative_set_from_text(
    text: str, source: str = "<derivatives>", base: Path | None = None
) -> DerivativeSet:
    """Validate a derivative set given as TOML text.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        Names the text in error messages (usually its path).
    base : Path, optional
        Folder against which ``[insect] case`` is resolved; default: the
        folder of ``source``.

    Returns
    -------
    DerivativeSet

    Raises
    ------
    ConfigError
        Unknown, missing, mistyped or non-finite keys; a case reference mixed
        with explicit numbers; an unreadable or invalid case file.
    """
    doc = parse_toml(text, source)
    # [control] is optional as a whole but complete when present, which the
    # schema mechanism expresses as a second schema checked only if given.
    tables = validate(doc, SCHEMA, source, passthrough=("control",))
    control = None
    if "control" in doc:
        control = validate({"control": doc["control"]}, CONTROL_SCHEMA, source)["control"]
    ins = tables["insect"]
    given = [k for k in INSECT_NAMES if ins[k] is not None]
    case_text, case_path = "", ""
    if ins["case"] is not None:
        if given:
            raise ConfigError(
                f"{source}: insect.case and insect.{', insect.'.join(given)} are both given: "
                "use either the case file or the four numbers"
            )
        base = Path(source).parent if base is None else base
        path = base / ins["case"]
        try:
            case = load_case(path)
        except ConfigError as exc:
            raise ConfigError(f"{source}: insect.case = {ins['case']!r}: {exc}") from None
        ref = case.ref
        scaling = {
            "m_plus": ref.m_plus, "Iy_plus": ref.Iy_plus, "g_plus": ref.g_plus,
            "wingbeat_frequency_hz": ref.n,
        }  # fmt: skip
        case_text, case_path = case.text, str(path)
    else:
        missing = [k for k in INSECT_NAMES if ins[k] is None]
        if missing:
            raise ConfigError(
                f"{source}: missing key insect.{', insect.'.join(missing)} "
                "(or give insect.case, a case file they follow from)"
            )
        scaling = {k: ins[k] for k in INSECT_NAMES}
    name = tables["set"]["name"] or Path(source).stem
    return DerivativeSet(
        stability=tables["stability"],
        control=control,
        **scaling,
        name=name,
        description=tables["set"]["description"],
        source=source,
        text=text,
        case_text=case_text,
        case_path=case_path,
    )
