"""Validated TOML input: a small schema mechanism shared by case files and
derivative sets.

A schema maps table names to :class:`Table` objects whose :class:`Field`
entries give the type, the allowed range, the default and a one-line doc
string of every key.  :func:`validate` checks a parsed TOML document against a
schema and returns plain nested dicts with the defaults filled in; every
error is a :class:`ConfigError` that names the file and the ``table.key`` at
fault.  :func:`dump_toml` writes the resolved document back, so stored input
always shows the values actually used.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "ConfigError", "CommandError", "Field", "Table", "validate", "read_toml", "parse_toml",
    "dump_toml",
    "schema_doc",
]

REQUIRED = object()


class ConfigError(ValueError):
    """An input file that cannot be used; the message names file and key."""


class CommandError(RuntimeError):
    """A command that cannot go on for a reason outside its input files (a
    file that cannot be written); the message says what and where.  The
    command-line tools print it as one line and exit with status 1."""


@dataclass(frozen=True)
class Field:
    """One key of a table.

    ``kind`` is one of ``float``, ``int``, ``str``, ``bool``, ``floats``
    (a list of numbers) or ``table`` (a list of lists of numbers).  ``lo`` and
    ``hi`` bound numbers (and every entry of a list); ``lo_open`` / ``hi_open``
    make a bound strict.  ``choices`` restricts a string.
    """

    kind: str
    doc: str
    default: Any = REQUIRED
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    unit: str = ""

    @property
    def required(self) -> bool:
        """Whether the key must be given (it has no default)."""
        return self.default is REQUIRED


@dataclass(frozen=True)
class Table:
    """One table of a schema: its ``doc`` string and its keys, ``fields``
    (:class:`Field` by key name).

    A file may leave the table out (its defaults then apply) when
    ``optional`` is set or none of its keys is required.  ``extra`` carries
    any further data a tool attaches to the table; :func:`validate` ignores
    it.
    """

    doc: str
    fields: dict[str, Field]
    optional: bool = False  # the whole table may be absent (defaults apply)
    extra: dict[str, Any] = field(default_factory=dict)


def read_toml(path: str | Path) -> tuple[dict, str]:
    """Parse a TOML file; returns (document, text).  Errors name the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, not a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        kind = "UTF-16 text" if data[:2] in (b"\xff\xfe", b"\xfe\xff") else "binary data"
        raise ConfigError(f"{path}: not a TOML file: not UTF-8 text (it looks like {kind}; "
                          f"byte {exc.start} cannot be decoded)") from None
    return parse_toml(text, str(path)), text


def parse_toml(text: str, source: str) -> dict:
    """Parse TOML text; a syntax error is a :class:`ConfigError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: not a usable TOML file: arrays or tables nested too "
                          "deeply") from None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_range(v: float, f: Field, where: str) -> None:
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(f"{where} = {v!r} is not finite")
    if f.lo is not None and (v < f.lo or (f.lo_open and v == f.lo)):
        rel = ">" if f.lo_open else ">="
        raise ConfigError(f"{where} = {v!r} is out of range: must be {rel} {f.lo}")
    if f.hi is not None and (v > f.hi or (f.hi_open and v == f.hi)):
        rel = "<" if f.hi_open else "<="
        raise ConfigError(f"{where} = {v!r} is out of range: must be {rel} {f.hi}")


def _coerce(v: Any, f: Field, where: str) -> Any:
    k = f.kind
    if k == "float":
        if not _is_number(v):
            raise ConfigError(f"{where} = {v!r}: expected a number")
        try:
            v = float(v)
        except OverflowError:
            raise ConfigError(f"{where} = {v!r} is not finite (too large)") from None
        _check_range(v, f, where)
        return v
    if k == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigError(f"{where} = {v!r}: expected an integer")
        _check_range(v, f, where)
        return v
    if k == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{where} = {v!r}: expected true or false")
        return v
    if k == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{where} = {v!r}: expected a string")
        if f.choices is not None and v not in f.choices:
            raise ConfigError(f"{where} = {v!r}: must be one of {', '.join(f.choices)}")
        return v
    if k == "floats":
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            raise ConfigError(f"{where} = {v!r}: expected a list of numbers")
        try:
            out = [float(x) for x in v]
        except OverflowError:
            raise ConfigError(f"{where}: a number is not finite (too large)") from None
        for i, x in enumerate(out):
            _check_range(x, f, f"{where}[{i}]")
        return out
    if k == "table":
        if not isinstance(v, list) or not all(
            isinstance(row, list) and all(_is_number(x) for x in row) for row in v
        ):
            raise ConfigError(f"{where}: expected a list of rows of numbers")
        try:
            rows = [[float(x) for x in row] for row in v]
        except OverflowError:
            raise ConfigError(f"{where}: a number is not finite (too large)") from None
        for i, row in enumerate(rows):
            for j, x in enumerate(row):
                if not math.isfinite(x):
                    raise ConfigError(f"{where}[{i}][{j}] = {x!r} is not finite")
                _check_range(x, f, f"{where}[{i}][{j}]")
        return rows
    raise AssertionError(f"unknown field kind {k!r}")


def validate(
    doc: dict,
    schema: dict[str, Table],
    source: str,
    passthrough: tuple[str, ...] = (),
) -> dict[str, dict[str, Any]]:
    """Check ``doc`` against ``schema``; return tables with defaults filled in.

    Tables named in ``passthrough`` belong to another tool reading the same
    file; they are kept as they are, unchecked.
    """
    out: dict[str, dict[str, Any]] = {}
    for name in doc:
        if name not in schema and name not in passthrough:
            known = ", ".join(sorted(schema))
            raise ConfigError(f"{source}: unknown table or key [{name}] (known tables: {known})")
    for tname, table in schema.items():
        raw = doc.get(tname)
        if raw is None:
            if not table.optional and any(f.required for f in table.fields.values()):
                raise ConfigError(f"{source}: missing table [{tname}]")
            raw = {}
        if not isinstance(raw, dict):
            raise ConfigError(f"{source}: [{tname}] must be a table")
        for key in raw:
            if key not in table.fields:
                known = ", ".join(table.fields)
                raise ConfigError(f"{source}: unknown key {tname}.{key} (known keys: {known})")
        vals: dict[str, Any] = {}
        for key, f in table.fields.items():
            where = f"{source}: {tname}.{key}"
            if key in raw:
                vals[key] = _coerce(raw[key], f, where)
            elif f.required:
                raise ConfigError(f"{source}: missing key {tname}.{key} ({f.doc})")
            else:
                vals[key] = f.default
        out[tname] = vals
    for name in passthrough:
        if name in doc:
            out[name] = doc[name]
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        raise ConfigError("cannot write None to TOML")
    raise ConfigError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(tables: dict[str, dict[str, Any]]) -> str:
    """Write nested dicts (one level of tables) as TOML text."""
    lines: list[str] = []
    for tname, vals in tables.items():
        lines.append(f"[{tname}]")
        for key, v in vals.items():
            if v is None:
                continue
            if isinstance(v, dict):
                raise ConfigError(f"[{tname}].{key}: nested tables are not written")
            lines.append(f"{key} = {_toml_value(v)}")
        lines.append("")
    return "\n".join(lines)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def schema_doc(schema: dict[str, Table]) -> str:
    """Markdown reference of a schema (used to generate docs/case-files.md).

    Parameters
    ----------
    schema
        Table name -> :class:`Table`, as given to :func:`validate`.

    Returns
    -------
    str
        One Markdown section per table (heading ``[name]``): its doc string,
        then a table of its keys with type, default (``required``, or ``—`` for a key
        that may be left out and has no default), unit, range (``[``/``]``
        inclusive, ``(``/``)`` exclusive; the allowed values of a string)
        and doc string.
    """
    out = []
    for tname, table in schema.items():
        opt = " (optional table)" if table.optional else ""
        out.append(f"### `[{tname}]`{opt}\n\n{table.doc}\n")
        out.append("| key | type | default | unit | range | meaning |")
        out.append("|---|---|---|---|---|---|")
        for key, f in table.fields.items():
            if f.required:
                default = "required"
            elif f.default is None:
                default = "—"
            else:
                default = f"`{_toml_value(f.default)}`"
            rng = ""
            if f.lo is not None or f.hi is not None:
                lo = "" if f.lo is None else ("(" if f.lo_open else "[") + f"{f.lo:g}"
                hi = "" if f.hi is None else f"{f.hi:g}" + (")" if f.hi_open else "]")
                rng = f"{lo or '(-inf'}, {hi or 'inf)'}"
            if f.choices:
                rng = " / ".join(f"`{c}`" for c in f.choices)
            out.append(f"| `{key}` | {f.kind} | {default} | {_md_cell(f.unit)} | {rng} | "
                       f"{_md_cell(f.doc)} |")
        out.append("")
    return "\n".join(out)
