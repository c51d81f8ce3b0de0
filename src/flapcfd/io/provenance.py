"""Provenance for every HDF5 file the project writes (docs/method.md §11).

Each file carries, as root attributes, ``format`` (what kind of file),
``format_version``, ``creator`` and ``creator_version``, ``created`` (UTC,
ISO 8601), the Python/numpy/numba/h5py versions, and the full input text that
produced it in the string dataset ``/input/<name>``.
"""

from __future__ import annotations

import datetime as _dt
import platform

import h5py
import numpy as np

from flapcfd import __version__

__all__ = ["FORMAT_VERSION", "stamp", "read_stamp", "h5_text"]

FORMAT_VERSION = "1.0"


def stamp(f: h5py.File, kind: str, inputs: dict[str, str] | None = None,
          version: str = FORMAT_VERSION) -> None:
    """Write provenance into an open, writable HDF5 file.

    ``kind`` names the file's format (``"flapcfd-grid"``, ``"flapcfd-run"``,
    ``"derivs-results"``, ...) and ``version`` its version (default
    :data:`FORMAT_VERSION`; a format whose layout changed passes its own);
    ``inputs`` maps names (``"case"``, ``"derivatives"``) to the full text
    of the input files.
    """
    import numba

    f.attrs["format"] = kind
    f.attrs["format_version"] = version
    f.attrs["creator"] = "flapcfd"
    f.attrs["creator_version"] = __version__
    f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    f.attrs["python_version"] = platform.python_version()
    f.attrs["numpy_version"] = np.__version__
    f.attrs["numba_version"] = numba.__version__
    f.attrs["h5py_version"] = h5py.__version__
    grp = f.require_group("input")
    for name, text in (inputs or {}).items():
        if name in grp:
            del grp[name]
        ds = grp.create_dataset(name, data=text, dtype=h5py.string_dtype())
        ds.attrs["units"] = "text (the input file, TOML)"


def read_stamp(f: h5py.File) -> dict[str, str]:
    """The provenance attributes and input texts of an open file."""
    out = {k: h5_text(v) for k, v in f.attrs.items()}
    for name, ds in f.get("input", {}).items():
        out[f"input/{name}"] = h5_text(ds[()])
    return out


def h5_text(v: object) -> str:
    """A string attribute or dataset value as ``str`` (h5py returns ``bytes``
    for some string types)."""
    return v.decode() if isinstance(v, bytes) else str(v)
