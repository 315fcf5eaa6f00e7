"""Atomic file writes: a reader (a later pipeline stage, a resumed run) never sees half a file.

Every output of the package goes through :func:`atomic_write`: the content is written to a
hidden temporary file in the target's folder, flushed to disk, given the permissions of an
ordinary new file, and renamed over the target with ``os.replace`` (atomic on POSIX). A crash
or a kill leaves either the previous version or the new one, and no temporary file behind
(a ``.<name>.<random>.tmp`` left by a SIGKILL is removed by :func:`clean_stale_temps`).
Torch-free, so evaluation workers and the report can use it.

Integrity (issue 11): :func:`seal_zip` appends a SHA-256 of a zip archive's bytes (torch's
file format) as the archive's comment, so the file stays an ordinary zip that ``torch.load``
reads; :func:`read_sealed` verifies it and raises :class:`CorruptFileError` (one line naming
the file and what to do) for flipped bytes or a truncation. :func:`folder_lock` gives one
process at a time an output folder and checks that it is writable; :func:`set_aside` renames
a file out of the way instead of deleting it.

JSON and hashes: :func:`jsonable` (numpy and NaN to plain JSON types), :func:`write_json`
(indented, sorted keys, atomic: the metrics files), :func:`file_sha256`, :func:`fsync_path`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import io
import json
import math
import os
import shutil
import socket
import sys
import tempfile
import warnings
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import filelock
import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "CorruptFileError",
           "seal_zip", "read_sealed", "set_aside", "clean_stale_temps", "folder_lock",
           "FolderLocked", "FolderNotWritable", "LOCK_NAME", "ALLOW_UNSEALED_ENV",
           "UnsealedFileWarning", "unsealed_allowed", "publish_lock", "publish_folder",
           "repair_folder", "naming_errors", "jsonable", "write_json", "file_sha256",
           "fsync_path"]

#: The comment that :func:`seal_zip` gives a zip archive: this prefix, then 64 hex digits.
SEAL_PREFIX = b"aamrepro-sha256="
_SEAL_LEN = len(SEAL_PREFIX) + 64
_EOCD = b"PK\x05\x06"  # end of central directory record (22 bytes + comment), last in a zip
#: The lock file of an output folder (:func:`folder_lock`).
LOCK_NAME = ".lock"
#: Set to ``1`` to read policy files and checkpoints written before seals existed (D63).
ALLOW_UNSEALED_ENV = "AAMREPRO_ALLOW_UNSEALED"


class UnsealedFileWarning(UserWarning):
    """A file without an integrity seal was read because the user opted in (D63)."""


class CorruptFileError(ValueError):
    """A file that the package reads back is damaged (flipped bytes, truncated, a non-finite
    tensor, unreadable): ``path``, ``problem``; the message is one line and says what to do."""

    def __init__(self, path: str | Path, problem: str, hint: str = "") -> None:
        self.path = Path(path)
        self.problem = problem
        hint = hint or "it was not used; delete it or move it away and write it again"
        super().__init__(f"{self.path} is corrupt: {problem}; {hint}")


class FolderLocked(OSError):
    """Another live process holds the output folder's lock (:func:`folder_lock`); an
    ``OSError`` (the folder is busy), so command lines print it as one line."""


class FolderNotWritable(PermissionError):
    """An output folder that cannot be written to (checked before any long work starts)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to fill a temporary file beside ``path``, then replace ``path`` by it.

    The parent folder is created if missing. ``write`` receives the temporary file's
    :class:`~pathlib.Path` (its name ends in ``.tmp``: pass an explicit format to writers that
    infer one from the suffix). Returns ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:  # the content is on disk before the rename
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600
        os.replace(tmp, path)
    except OSError as err:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if err.filename is None:  # e.g. "No space left on device" from a writer: name the file
            raise OSError(err.errno, err.strerror or str(err), str(path)) from err
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    return path


@contextlib.contextmanager
def naming_errors(path: str | Path) -> Iterator[None]:
    """Re-raise an ``OSError`` that names no file (a writer's "No space left on device") as
    one naming ``path``, so that the one-line error says which write failed."""
    try:
        yield
    except OSError as err:
        if err.filename is None:
            raise OSError(err.errno, err.strerror or str(err), str(path)) from err
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """:func:`atomic_write` of ``data``."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of ``text`` (UTF-8)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# --------------------------------------------------------------------------------------------
# JSON and hashes
# --------------------------------------------------------------------------------------------
def jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays -> Python, tuples -> lists, NaN/inf -> None."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def write_json(obj: Any, path: str | Path) -> Path:
    """Write ``obj`` as indented JSON atomically (:func:`jsonable`, sorted keys), for example a
    DVC metrics file."""
    target = Path(path)
    text = json.dumps(jsonable(obj), indent=2, sort_keys=True) + "\n"
    atomic_write(target, lambda tmp: Path(tmp).write_text(text))
    return target


def file_sha256(path: str | Path) -> str:
    """The SHA-256 (hex) of the bytes of ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fsync_path(path: str | Path) -> None:
    """Flush ``path`` (a file or a folder, whose entries then survive a crash) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------------
# Integrity: a SHA-256 in the zip comment
# --------------------------------------------------------------------------------------------
def _seal(body: bytes) -> bytes:
    return SEAL_PREFIX + hashlib.sha256(body).hexdigest().encode()


def seal_zip(data: bytes) -> bytes:
    """``data`` (a zip archive without a comment, as ``torch.save`` writes) with a SHA-256 of
    its bytes as the archive comment: still a valid zip, readable by ``torch.load``."""
    if len(data) < 22 or data[-22:-18] != _EOCD or data[-2:] != b"\x00\x00":
        raise ValueError("seal_zip needs a zip archive that ends in an empty comment")
    body = data[:-2] + _SEAL_LEN.to_bytes(2, "little")
    return body + _seal(body)


def unsealed_allowed(allow: bool | None = None) -> bool:
    """Whether files without a seal may be read: ``allow`` if given, else the environment
    variable :data:`ALLOW_UNSEALED_ENV` set to ``1`` (what the CLI's ``--allow-unsealed``
    sets, so that Ray workers and notebooks started from it inherit the opt-in; D63)."""
    if allow is not None:
        return bool(allow)
    return os.environ.get(ALLOW_UNSEALED_ENV, "").strip().lower() in ("1", "true", "yes")


def _check_zip(path: Path, data: bytes) -> None:
    """Refuse a zip whose directory is unreadable or whose members fail their CRC-32."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            bad = zf.testzip()
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError) as err:
        raise CorruptFileError(path, f"its zip structure is damaged ({type(err).__name__})") \
            from None
    if bad is not None:
        raise CorruptFileError(path, f"zip member {bad} fails its CRC-32 check (flipped bytes)")


def read_sealed(path: str | Path, *, allow_unsealed: bool | None = None) -> tuple[bytes, bool]:
    """The bytes of a file written through :func:`seal_zip`, verified; ``(data, sealed)``.

    Raises :class:`CorruptFileError` if the digest does not match (flipped bytes), the seal is
    missing or damaged (a truncated file), a zip member fails its CRC-32, or the file is a
    zip without a seal (written before seals existed) and unsealed files are not allowed
    (:func:`unsealed_allowed`: the ``allow_unsealed`` argument, else the environment variable
    :data:`ALLOW_UNSEALED_ENV`; D63). An unsealed file that is allowed is returned with
    ``sealed`` False after a one-line :class:`UnsealedFileWarning`. A folder or a missing file
    raises ``IsADirectoryError`` / ``FileNotFoundError`` naming it.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file of this package (give "
                                "the file inside it)", str(path))
    data = path.read_bytes()
    if len(data) > _SEAL_LEN and data[-_SEAL_LEN:].startswith(SEAL_PREFIX):
        body, seal = data[:-_SEAL_LEN], data[-_SEAL_LEN:]
        if body[-22:-18] != _EOCD or int.from_bytes(body[-2:], "little") != _SEAL_LEN:
            raise CorruptFileError(path, "its zip directory is damaged")
        if _seal(body) != seal:
            raise CorruptFileError(path, "its SHA-256 does not match its content (flipped or "
                                         "overwritten bytes)")
        _check_zip(path, data)
        return data, True
    if len(data) >= 22 and data[-22:-18] == _EOCD and data[-2:] == b"\x00\x00":
        if not unsealed_allowed(allow_unsealed):
            raise CorruptFileError(path, "it carries no integrity seal (not written by this "
                                         "package, or by a version before the seals)",
                                   f"it was not used; write it again, or opt in to files "
                                   f"written before seals with --allow-unsealed / "
                                   f"{ALLOW_UNSEALED_ENV}=1")
        _check_zip(path, data)
        warnings.warn(f"{path}: read without an integrity seal (allowed by "
                      f"--allow-unsealed / {ALLOW_UNSEALED_ENV}); only its zip CRC was checked",
                      UnsealedFileWarning, stacklevel=2)
        return data, False
    raise CorruptFileError(path, f"it is truncated or not a file of this package "
                                 f"({len(data)} bytes, no integrity seal at its end)")


# --------------------------------------------------------------------------------------------
# Output folders: set aside, stale temporaries, one lock per folder
# --------------------------------------------------------------------------------------------
def set_aside(path: str | Path, tag: str) -> Path:
    """Rename ``path`` to ``<stem>.<tag>-<n><suffix>`` beside it (first free ``n`` from 1)
    instead of deleting it; return the new path."""
    path = Path(path)
    n = 1
    while True:
        target = path.with_name(f"{path.stem}.{tag}-{n}{path.suffix}")
        if not target.exists():
            os.replace(path, target)
            return target
        n += 1


def clean_stale_temps(folder: str | Path, names: Iterable[str]) -> list[Path]:
    """Remove the temporary files that :func:`atomic_write` leaves for ``names`` when a
    process is killed mid-write (``.<name>.<random>.tmp``); return those removed. Call it
    only while holding the folder's lock (no live writer then)."""
    folder = Path(folder)
    removed = []
    for name in names:
        for tmp in folder.glob(f".{name}.*.tmp"):
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
                removed.append(tmp)
    return removed


def _read_owner(lock: Path) -> tuple[int | None, str]:
    """``(pid, host)`` that the holder of ``lock`` wrote into it (for the message only)."""
    try:
        parts = lock.read_text().split()
    except OSError:
        return None, ""
    pid = int(parts[0]) if parts and parts[0].isdigit() else None
    return pid, parts[1] if len(parts) > 1 else ""


def _not_writable(folder: Path, err: OSError) -> FolderNotWritable:
    return FolderNotWritable(f"output folder {folder} is not writable ({err.strerror or err}); "
                             f"fix its permissions or choose another folder")


def _mark_owner(fd: int) -> None:
    """Write who holds a just-taken lock into it, for the message of a refused taker."""
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)


def _os_lock(lock: Path) -> filelock.BaseFileLock:
    """The one OS lock object of this process for ``lock`` (a singleton: taking it again in
    the same process, e.g. ``evaluate`` then ``write_tables``, nests instead of blocking)."""
    return filelock.FileLock(lock, timeout=0, thread_local=False, is_singleton=True,
                             on_acquired=_mark_owner)


@contextlib.contextmanager
def folder_lock(folder: str | Path, *, lock_file: str | Path | None = None) -> Iterator[Path]:
    """Hold an OS lock (``flock`` through :mod:`filelock`) on ``folder`` for the ``with`` block.

    The lock file is ``folder/.lock`` unless ``lock_file`` names another (an evaluation folder,
    which is replaced as a whole, is locked through the sibling ``.<name>.lock``:
    :func:`publish_lock`). The operating system releases the lock when its holder dies, so a
    killed run leaves no stale lock, and two takers cannot both win (D64). Creating the lock
    file is also the check that the folder is writable (:class:`FolderNotWritable`); a lock
    held by another process (or another lock object) raises :class:`FolderLocked` naming the
    holder's PID and host. The lock file stays (deleting it would race with a new taker).
    """
    folder = Path(folder)
    lock = Path(lock_file) if lock_file is not None else folder / LOCK_NAME
    os_lock = _os_lock(lock)
    try:
        os_lock.acquire()
    except filelock.Timeout:
        pid, owner = _read_owner(lock)
        where = (f"process {pid}" + (f" on {owner}" if owner else "")) if pid else \
            "another process"
        raise FolderLocked(f"output folder {folder} is in use by {where} (OS lock on {lock}); "
                           f"wait for it to finish") from None
    except OSError as err:
        if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise _not_writable(folder, err) from None
        raise
    try:
        yield lock
    finally:
        os_lock.release()


# --------------------------------------------------------------------------------------------
# Folders published as one unit (an evaluation's tables): lock, repair, atomic swap
# --------------------------------------------------------------------------------------------
_RENAME_EXCHANGE = 2  # linux/fs.h: renameat2 flag that swaps two paths atomically
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the folders ``a`` and ``b`` in one atomic step (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``); False where the system or file system does not offer it."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _siblings(out: Path, tag: str) -> list[Path]:
    """The hidden sibling folders ``.<name>.<tag>-*`` of ``out``, newest first."""
    found = [p for p in out.parent.glob(f".{out.name}.{tag}-*") if p.is_dir()]
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def repair_folder(out: str | Path) -> Path | None:
    """Put a half-swapped ``out`` back (call it holding :func:`publish_lock`).

    A writer killed between the two renames of the fallback swap (:func:`publish_folder`
    where ``renameat2`` is missing) leaves no ``out`` and the previous complete set in
    ``.<name>.old-*``: that set is renamed back to ``out`` (repaired, never deleted; D64), and
    the folder restored is returned. Unpublished ``.<name>.tmp-*`` folders of dead writers are
    removed (the lock proves their writer gone), and so are ``.old-*`` sets once ``out``
    exists. Returns None when nothing had to be restored.
    """
    out = Path(out)
    restored = None
    olds = _siblings(out, "old")
    if not out.exists() and olds:
        os.rename(olds[0], out)
        restored = out
        print(f"aamrepro: notice: repaired {out} from {olds[0].name} (a killed write had "
              f"left the previous set hidden)", file=sys.stderr)
        olds = olds[1:]
    for p in _siblings(out, "tmp") + (olds if out.exists() else []):
        shutil.rmtree(p, ignore_errors=True)
    return restored


@contextlib.contextmanager
def publish_lock(out: str | Path) -> Iterator[Path]:
    """Lock ``out`` (a folder replaced as one unit) through its sibling ``.<name>.lock``,
    check that ``out`` and its parent are writable, and repair a half-swapped state
    (:func:`repair_folder`); the same OS lock as :func:`folder_lock`. Take it before any long
    work, so that a busy or read-only target fails first (D64)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with folder_lock(out.parent, lock_file=out.parent / f".{out.name}.lock") as lock:
        if out.is_dir() and not os.access(out, os.W_OK):
            raise _not_writable(out, PermissionError(errno.EACCES, "permission denied"))
        repair_folder(out)
        yield lock


def publish_folder(new: str | Path, out: str | Path) -> Path:
    """Make the complete folder ``new`` (a sibling of ``out``) visible as ``out``.

    ``out`` is never absent at any instant: an existing ``out`` is swapped with ``new`` in one
    atomic ``renameat2(RENAME_EXCHANGE)`` and the previous set (now at ``new``'s name) is
    removed. Without that call, the previous set is renamed to ``.<name>.old-<pid>-...`` and
    ``new`` into place; a kill between those renames is repaired by the next
    :func:`publish_lock` (:func:`repair_folder`). Call it holding :func:`publish_lock`.
    """
    new, out = Path(new), Path(out)
    if not out.exists():
        os.rename(new, out)
    elif _exchange(new, out):
        shutil.rmtree(new, ignore_errors=True)
    else:
        old = out.parent / f".{out.name}.old-{os.getpid()}-{new.name.rsplit('-', 1)[-1]}"
        os.rename(out, old)
        os.rename(new, out)
        shutil.rmtree(old, ignore_errors=True)
    with contextlib.suppress(OSError):
        fd = os.open(out.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return out
