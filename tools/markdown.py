"""Generated sections of the Markdown pages in ``docs/``.

A generated section sits between ``<!-- BEGIN name -->`` and
``<!-- END name -->``; the command that writes it replaces only that block,
so the hand-written text around it stays.  The numbers a section is rendered
from are kept as JSON in ``docs/data/`` (:func:`write_section`), so a page
can be rendered again without rerunning the study that made them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["update_section", "write_section", "section_data", "data_path"]


def update_section(path: str | Path, name: str, text: str, header: str = "") -> None:
    """Replace the section ``name`` of the Markdown file ``path``, appending
    it (with its markers) if absent; a missing file is created with
    ``header`` above the section."""
    path = Path(path)
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    block = f"{begin}\n{text.rstrip()}\n{end}"
    doc = path.read_text() if path.exists() else header
    if begin in doc and end in doc:
        head, rest = doc.split(begin, 1)
        doc = head + block + rest.split(end, 1)[1]
    else:
        doc = doc.rstrip() + ("\n\n" if doc.strip() else "") + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(doc)


def data_path(path: str | Path, name: str) -> Path:
    """Where the numbers of section ``name`` of page ``path`` are kept:
    ``data/<page>.<name>.json`` beside the page."""
    path = Path(path)
    return path.parent / "data" / f"{path.stem}.{name}.json"


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot keep {type(obj).__name__} as JSON")


def write_section(path: str | Path, name: str, text: str, data: dict[str, Any],
                  header: str = "") -> Path:
    """:func:`update_section`, and the numbers the section was rendered from
    as JSON (:func:`data_path`), so that the section can be rendered again
    (:func:`section_data`) without rerunning the study behind it."""
    update_section(path, name, text, header)
    out = data_path(path, name)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"page": Path(path).name, "section": name, "data": data},
                              default=_plain, indent=1, sort_keys=True) + "\n")
    return out


def section_data(path: str | Path, name: str) -> dict[str, Any]:
    """The numbers :func:`write_section` kept for section ``name`` of ``path``.

    Raises
    ------
    FileNotFoundError
        When the section was written before its numbers were kept (run the
        study once more).
    """
    src = data_path(path, name)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no numbers kept for section {name!r} of {path}; "
                                "run the study that writes it once")
    return json.loads(src.read_text())["data"]
