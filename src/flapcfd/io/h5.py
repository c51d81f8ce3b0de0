"""HDF5 helpers shared by every file format of the project: opening a file
of one format (:func:`open_h5`) and the atomic whole-file write
(:func:`atomic_h5`)."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import h5py

from flapcfd.config import ConfigError
from flapcfd.io.provenance import h5_text

__all__ = ["atomic_h5", "open_h5"]


def open_h5(path: str | Path, format: str | None, mode: str = "r", *,
            what: str | None = None) -> h5py.File:
    """Open an HDF5 file of one format (its root attribute ``format``).

    ``mode`` is h5py's; a file opened with ``"r"`` or ``"r+"`` must exist,
    one opened with ``"a"`` is created when missing (and then not checked),
    ``"w"`` creates or truncates it.  ``format`` ``None`` skips the check.
    ``what`` names the kind of file in the messages (default
    ``"<format> file"``).

    Raises
    ------
    ConfigError
        Naming the file: it is missing, not a readable HDF5 file, or of
        another format.
    """
    path = Path(path)
    what = what or f"{format} file"
    exists = path.is_file()
    if mode in ("r", "r+") and not exists:
        raise ConfigError(f"{path}: {what} not found")
    try:
        f = h5py.File(path, mode)
    except OSError as exc:
        raise ConfigError(f"{path}: not a readable HDF5 file ({exc})") from None
    if format is not None and exists and mode != "w":
        kind = h5_text(f.attrs.get("format", ""))
        if kind != format:
            f.close()
            raise ConfigError(f"{path}: not a {what} (format = {kind!r})")
    return f


@contextlib.contextmanager
def atomic_h5(path: str | Path, update: bool = False) -> Iterator[h5py.File]:
    """Open ``<path>.tmp`` for writing; on success flush it to disk and
    rename it to ``path``.

    With ``update`` the temporary file starts as a copy of an existing
    ``path`` (opened for appending), so the body adds to the file's content.
    If the body raises (a crash, an interrupt), the temporary file is removed
    and an existing ``path`` is left exactly as it was.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        if update and path.exists():
            shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a" if update else "w") as f:
            yield f
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    # the rename itself reaches the disk once the directory entry does
    with contextlib.suppress(OSError):
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
