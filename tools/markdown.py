"""Generated sections of the Markdown pages in ``docs/``.

A generated section sits between ``<!-- BEGIN name -->`` and
``<!-- END name -->``; the command that writes it replaces only that block,
so the hand-written text around it stays.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["update_section"]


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
