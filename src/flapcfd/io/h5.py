"""HDF5 helpers shared by every file format of the project: opening a file
of one format (:func:`open_h5`), the atomic whole-file write
(:func:`atomic_h5`), checksums (:func:`checked`, :func:`seal`,
:func:`verify`) and the check of an output path before anything is written
(:func:`check_output`).

Checksums (``docs/hdf5-schema.md``, "Checksums"): every numeric dataset a
writer creates through :func:`checked` carries HDF5's Fletcher32 filter, which
HDF5 verifies on every read; because attributes (and string datasets) are
not covered by it, :func:`seal` also records a SHA-256 content hash of a
whole group -- its datasets, their attributes and its own attributes, in a
canonical order -- as the group's attribute ``sha256``, and :func:`verify`
recomputes it.  Every file written by :func:`atomic_h5` also records the
hash of its root attributes (:data:`ROOT_HASH_ATTR`), which :func:`open_h5`
checks.  A mismatch, or a read the filter refuses, is a
:class:`DamagedError` naming the file and the damaged item.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from flapcfd.config import CommandError, ConfigError
from flapcfd.io.provenance import h5_text

__all__ = [
    "HASH_ATTR",
    "ROOT_HASH_ATTR",
    "DamagedError",
    "WriteFailed",
    "atomic_h5",
    "attrs_hash",
    "check_output",
    "checked",
    "content_hash",
    "file_format",
    "open_h5",
    "read_data",
    "seal",
    "verify",
]

#: The attribute that holds a group's content hash.
HASH_ATTR = "sha256"
#: The root attribute that holds the hash of the root's other attributes
#: (every file written by :func:`atomic_h5`).
ROOT_HASH_ATTR = "attrs_sha256"
#: Bookkeeping attributes of HDF5 dimension scales (object references, which
#: depend on where HDF5 put things): left out of the hash.
_SKIP_ATTRS = frozenset({HASH_ATTR, ROOT_HASH_ATTR, "DIMENSION_LIST", "REFERENCE_LIST", "CLASS",
                         "NAME"})
#: Pseudo file systems no output may go to.
_PSEUDO = (Path("/proc"), Path("/sys"), Path("/dev"))


class DamagedError(ConfigError):
    """A file whose content does not match its checksum (altered or damaged
    after it was written); ``path`` and ``item`` name the file and the
    damaged group or dataset."""

    def __init__(self, path: str | Path, item: str, detail: str) -> None:
        super().__init__(f"{path}: {item} is damaged ({detail}); the file was altered "
                         "or corrupted after it was written")
        self.path, self.item = str(path), item


class WriteFailed(CommandError):
    """Writing a file failed (a full disk, a file-size limit, an I/O error);
    the file on disk is the one before the write."""


def read_data(ds: h5py.Dataset) -> Any:
    """``ds[()]``, with a read that HDF5 refuses (a Fletcher32 mismatch, a
    damaged chunk) as a :class:`DamagedError` naming file and dataset."""
    try:
        return ds[()]
    except OSError as exc:
        raise DamagedError(ds.file.filename, ds.name, f"cannot read it: {exc}") from None


def _canon(v: Any) -> bytes:
    if isinstance(v, bytes):
        return b"b:" + v
    if isinstance(v, str):
        return b"s:" + v.encode("utf-8", "surrogatepass")
    if isinstance(v, h5py.Reference):
        return b"r:"
    if isinstance(v, (np.ndarray, np.generic)):
        a = np.asarray(v)
        if a.dtype.kind == "O":
            return (f"O{a.shape}:".encode() + b"\0".join(_canon(x) for x in a.ravel()))
        if a.dtype.fields is not None and any(
                h5py.check_dtype(ref=a.dtype.fields[n][0]) for n in a.dtype.names):
            return f"c{a.dtype.names}".encode()
        return f"{a.dtype.str}{a.shape}:".encode() + np.ascontiguousarray(a).tobytes()
    return b"p:" + repr(v).encode()


def _walk(obj: h5py.Group | h5py.Dataset, h: Any, attrs_only: bool = False) -> None:
    for k in sorted(obj.attrs, key=str):
        if k in _SKIP_ATTRS:
            continue
        try:
            v = obj.attrs[k]
        except OSError as exc:
            raise DamagedError(obj.file.filename, f"{obj.name} attribute {k}",
                               f"cannot read it: {exc}") from None
        h.update(b"A" + k.encode() + b"=" + _canon(v) + b";")
    if attrs_only:
        return
    if isinstance(obj, h5py.Dataset):
        h.update(b"D" + _canon(read_data(obj)) + b";")
        return
    for k in sorted(obj, key=str):
        try:
            item = obj[k]
        except (OSError, KeyError) as exc:
            raise DamagedError(obj.file.filename, f"{obj.name}/{k}",
                               f"cannot open it: {exc}") from None
        if not isinstance(item, (h5py.Group, h5py.Dataset)):
            raise DamagedError(obj.file.filename, f"{obj.name}/{k}",
                               f"it is a {type(item).__name__}, not a group or dataset")
        h.update(b"N" + k.encode() + (b"/" if isinstance(item, h5py.Group) else b"") + b"{")
        _walk(item, h)
        h.update(b"}")


def content_hash(obj: h5py.Group | h5py.Dataset) -> str:
    """SHA-256 (hex) of a group's or dataset's content: attributes (but
    :data:`HASH_ATTR` and dimension-scale bookkeeping) and data, members in
    name order, recursively."""
    h = hashlib.sha256()
    try:
        _walk(obj, h)
    except (ConfigError, CommandError):
        raise
    except _STRUCTURE_ERRORS as exc:
        raise DamagedError(obj.file.filename, obj.name,
                           f"cannot read it: {type(exc).__name__}: {exc}") from None
    return h.hexdigest()


def attrs_hash(obj: h5py.Group) -> str:
    """SHA-256 (hex) of the attributes of ``obj`` alone (the root's, in
    :data:`ROOT_HASH_ATTR`)."""
    h = hashlib.sha256()
    _walk(obj, h, attrs_only=True)
    return h.hexdigest()


def seal(group: h5py.Group) -> None:
    """Record :func:`content_hash` of ``group`` as its attribute ``sha256``
    (call it once the group is complete)."""
    group = group.raw if isinstance(group, _Checked) else group
    group.attrs[HASH_ATTR] = content_hash(group)


def verify(group: h5py.Group) -> bool:
    """Check a group against its recorded hash.

    Returns ``True`` when it matches, ``False`` when the group carries no
    hash (a file written before hashes were recorded: unverified).

    Raises
    ------
    DamagedError
        The content differs from the recorded hash, or a dataset cannot be
        read (its Fletcher32 checksum fails).
    """
    try:
        recorded = group.attrs.get(HASH_ATTR)
    except OSError as exc:
        raise DamagedError(group.file.filename, group.name, f"cannot read it: {exc}") from None
    actual = content_hash(group)
    if recorded is None:
        return False
    if h5_text(recorded) != actual:
        raise DamagedError(group.file.filename, group.name, "its content does not match the "
                           "SHA-256 checksum recorded when it was written")
    return True


class _Checked:
    """A group whose new datasets carry the Fletcher32 filter (see :func:`checked`)."""

    def __init__(self, group: h5py.Group) -> None:
        self._g = group

    def __getattr__(self, name: str) -> Any:
        return getattr(self._g, name)

    def create_dataset(self, name: str, shape: Any = None, dtype: Any = None,
                       data: Any = None, **kw: Any) -> h5py.Dataset:
        if data is not None and not isinstance(data, (str, bytes)):
            arr = np.asarray(data, dtype=dtype)
            if arr.ndim > 0 and arr.size > 0 and arr.dtype.kind in "biufc":
                kw.setdefault("fletcher32", True)
                kw.setdefault("chunks", True)
        return self._g.create_dataset(name, shape=shape, dtype=dtype, data=data, **kw)

    def create_group(self, name: str, **kw: Any) -> _Checked:
        return _Checked(self._g.create_group(name, **kw))

    def require_group(self, name: str) -> _Checked:
        return _Checked(self._g.require_group(name))

    def __getitem__(self, name: str) -> Any:
        item = self._g[name]
        return _Checked(item) if isinstance(item, h5py.Group) else item

    def __setitem__(self, name: str, value: Any) -> None:
        if isinstance(value, (np.ndarray, list, tuple, np.generic, int, float, complex)):
            self.create_dataset(name, data=value)
        else:
            self._g[name] = value

    def __delitem__(self, name: str) -> None:
        del self._g[name]

    def __contains__(self, name: object) -> bool:
        return name in self._g

    def __iter__(self) -> Iterator[str]:
        return iter(self._g)

    def __len__(self) -> int:
        return len(self._g)

    @property
    def raw(self) -> h5py.Group:
        """The h5py group itself."""
        return self._g


def checked(group: h5py.Group | _Checked) -> Any:
    """``group`` for writing: every numeric, non-empty, non-scalar dataset
    created in it or in its sub-groups (``create_dataset`` or ``g[name] =
    array``) carries the Fletcher32 checksum filter."""
    return group if isinstance(group, _Checked) else _Checked(group)


def check_output(path: str | Path, format: str | None, *, force: bool = False,
                 option: str = "--out", what: str | None = None, folder: bool = False) -> Path:
    """Check an output path before anything is computed or written.

    Refused (a :class:`~flapcfd.config.ConfigError` naming the path):
    a path under ``/proc``, ``/sys`` or ``/dev``; one whose parent is a file;
    a folder that cannot be written; an existing folder where a file is
    expected (or a file where a folder is, ``folder=True``); and, unless
    ``force``, an existing file that is not an HDF5 file of ``format`` (a
    text file, another kind of HDF5 file).  A file of ``format`` is allowed:
    the caller's resume/replace rules decide.

    Returns the path.
    """
    path = Path(path)
    what = what or (f"{format} file" if format else "output")
    full = Path(os.path.abspath(path))
    for p in _PSEUDO:
        if full == p or p in full.parents:
            raise ConfigError(f"{option} {path}: {p} is a system pseudo file system, not a "
                              "place for output")
    if folder:
        if path.exists() and not path.is_dir():
            raise ConfigError(f"{option} {path}: exists and is not a folder")
        anc = full
    else:
        if path.is_dir():
            raise ConfigError(f"{option} {path}: is a folder; give a file name")
        anc = full.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(f"{option} {path}: {anc} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".flapcfd-probe-", dir=anc)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write in {anc} ({exc.strerror})") from None
    if folder or not path.exists() or force:
        return path
    if not h5py.is_hdf5(path):
        raise ConfigError(f"{option} {path}: exists and is not an HDF5 file (not a {what}); "
                          "refusing to overwrite it (choose another path, or add --force to "
                          "replace it)")
    if format is not None:
        kind = file_format(path)
        if kind != format:
            raise ConfigError(f"{option} {path}: holds a file of another kind (format = "
                              f"{kind!r}, not a {what}); refusing to overwrite it (choose "
                              "another path, or add --force to replace it)")
    return path


def file_format(path: str | Path) -> str | None:
    """The ``format`` attribute of an existing HDF5 file (``""`` when it has
    none, ``"unreadable"`` when HDF5 cannot open it); ``None`` when ``path``
    is not an HDF5 file."""
    path = Path(path)
    if not path.is_file() or not h5py.is_hdf5(path):
        return None
    try:
        with h5py.File(path, "r") as f:
            return h5_text(f.attrs.get("format", ""))
    except OSError:
        return "unreadable"


_DISK = {errno.ENOSPC: "the disk is full", errno.EFBIG: "a file-size limit was reached",
         errno.EDQUOT: "the disk quota is exceeded"}


def _why(exc: OSError) -> str:
    if exc.errno in _DISK:
        return _DISK[exc.errno]
    text = str(exc)
    for code, why in _DISK.items():
        if f"errno = {code}," in text or os.strerror(code) in text:
            return why
    return "an I/O error"


#: What h5py raises on a file whose HDF5 structure is damaged.
_STRUCTURE_ERRORS = (OSError, RuntimeError, ValueError, KeyError, TypeError,
                     AttributeError)


def _from_h5py(exc: BaseException) -> bool:
    """Whether ``exc`` is one of :data:`_STRUCTURE_ERRORS` raised inside h5py
    (not by the project's own code in the ``with`` block)."""
    if not isinstance(exc, _STRUCTURE_ERRORS) or isinstance(exc, (ConfigError, CommandError)):
        return False
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    return "h5py" in tb.tb_frame.f_code.co_filename


class _File(h5py.File):
    """An h5py file whose ``with`` block turns an error of h5py reading a
    damaged structure (a flipped byte in a B-tree, a heap, a header) into a
    :class:`DamagedError` naming the file, instead of a traceback."""

    def __exit__(self, kind: object, value: BaseException | None, tb: object) -> None:
        try:
            super().__exit__(kind, value, tb)
        except _STRUCTURE_ERRORS:
            pass  # closing a damaged file
        if value is not None and _from_h5py(value):
            raise DamagedError(getattr(self, "_path", "<file>"), "its HDF5 structure",
                               f"cannot read it: {type(value).__name__}: {value}") from value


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
        f = _File(path, mode)
    except OSError as exc:
        raise ConfigError(f"{path}: not a readable HDF5 file ({exc})") from None
    except (RuntimeError, ValueError) as exc:
        raise DamagedError(path, "its HDF5 structure", f"cannot open it: {exc}") from None
    f._path = str(path)  # type: ignore[attr-defined]
    if format is not None and exists and mode != "w":
        try:
            kind = h5_text(f.attrs.get("format", ""))
        except _STRUCTURE_ERRORS as exc:
            f.close()
            raise DamagedError(path, "the attribute set of /",
                               f"cannot read it: {exc}") from None
        if kind != format:
            f.close()
            raise ConfigError(f"{path}: not a {what} (format = {kind!r})")
    if exists and mode != "w":
        try:
            if (ROOT_HASH_ATTR in f.attrs
                    and h5_text(f.attrs[ROOT_HASH_ATTR]) != attrs_hash(f)):
                raise DamagedError(path, "the attribute set of /", "it does not match the "
                                   "SHA-256 checksum recorded when the file was written")
        except (ConfigError, CommandError):
            f.close()
            raise
        except _STRUCTURE_ERRORS as exc:
            f.close()
            raise DamagedError(path, "the attribute set of /",
                               f"cannot read it: {exc}") from None
    return f


@contextlib.contextmanager
def atomic_h5(path: str | Path, update: bool = False) -> Iterator[h5py.File]:
    """Open a new file for writing; on success write it to ``<path>.tmp``,
    flush that to disk and rename it to ``path``.

    The file is built in memory (HDF5's core driver, no backing store) and
    written to disk by plain file I/O only once the body has finished, so a
    write that fails (a full disk, a file-size limit) fails outside HDF5
    and leaves no half-flushed HDF5 objects behind.  With ``update`` the
    file starts as a copy of an existing ``path`` (copied to ``<path>.tmp``
    first and read from there, so ``path`` is never locked against
    readers), so the body adds to the file's content.  If the body raises
    (a crash, an interrupt), nothing is written and an existing ``path`` is
    left exactly as it was.

    A failure to write (an ``OSError``) is a :class:`WriteFailed` naming the
    file and saying that it was left as it was.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    existing = update and path.exists()
    try:
        if existing:
            # a plain copy to work from: HDF5 locks the file it opens, and
            # readers of ``path`` must not be locked out meanwhile
            shutil.copyfile(path, tmp)
            try:
                f = h5py.File(tmp, "r+", driver="core", backing_store=False)
            except (OSError, RuntimeError, ValueError) as exc:
                raise DamagedError(path, "its HDF5 structure", f"cannot open it: {exc}") from None
        else:
            f = h5py.File(tmp, "w", driver="core", backing_store=False)
        try:
            with f:
                yield f
                f.attrs[ROOT_HASH_ATTR] = attrs_hash(f)
                f.flush()
                image = f.id.get_file_image()
        except _STRUCTURE_ERRORS as exc:
            # the body works on an in-memory copy: an error of h5py there is a
            # damaged structure of the file it started from
            if not (existing and _from_h5py(exc)):
                raise
            raise DamagedError(path, "its HDF5 structure",
                               f"cannot update it: {type(exc).__name__}: {exc}") from exc
        with open(tmp, "wb") as fh:
            fh.write(image)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        kept = "left as it was" if path.exists() else "not written"
        raise WriteFailed(f"{path}: cannot write it: {_why(exc)} ({exc.strerror or exc}); the "
                          f"file was {kept}") from exc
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
