"""HDF5 helpers shared by every file format of the project: the atomic
whole-file write (:func:`atomic_h5`)."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import h5py

__all__ = ["atomic_h5"]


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
