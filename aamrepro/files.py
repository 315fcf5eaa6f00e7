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
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import socket
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "CorruptFileError",
           "seal_zip", "read_sealed", "set_aside", "clean_stale_temps", "folder_lock",
           "FolderLocked", "FolderNotWritable", "LOCK_NAME"]

#: The comment that :func:`seal_zip` gives a zip archive: this prefix, then 64 hex digits.
SEAL_PREFIX = b"aamrepro-sha256="
_SEAL_LEN = len(SEAL_PREFIX) + 64
_EOCD = b"PK\x05\x06"  # end of central directory record (22 bytes + comment), last in a zip
#: The lock file of an output folder (:func:`folder_lock`).
LOCK_NAME = ".lock"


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
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """:func:`atomic_write` of ``data``."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of ``text`` (UTF-8)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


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


def read_sealed(path: str | Path, *, allow_unsealed: bool = False) -> tuple[bytes, bool]:
    """The bytes of a file written through :func:`seal_zip`, verified; ``(data, sealed)``.

    Raises :class:`CorruptFileError` if the digest does not match (flipped bytes), the seal is
    missing or damaged (a truncated file), or, unless ``allow_unsealed``, the file is a zip
    without a seal (written before seals existed; ``sealed`` is then False). A missing file
    raises ``FileNotFoundError`` as usual.
    """
    path = Path(path)
    data = path.read_bytes()
    if len(data) > _SEAL_LEN and data[-_SEAL_LEN:].startswith(SEAL_PREFIX):
        body, seal = data[:-_SEAL_LEN], data[-_SEAL_LEN:]
        if body[-22:-18] != _EOCD or int.from_bytes(body[-2:], "little") != _SEAL_LEN:
            raise CorruptFileError(path, "its zip directory is damaged")
        if _seal(body) != seal:
            raise CorruptFileError(path, "its SHA-256 does not match its content (flipped or "
                                         "overwritten bytes)")
        return data, True
    if len(data) >= 22 and data[-22:-18] == _EOCD and data[-2:] == b"\x00\x00":
        if allow_unsealed:
            return data, False
        raise CorruptFileError(path, "it carries no integrity seal (not written by this "
                                     "package, or by a version before the seals)")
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


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read_lock(lock: Path) -> tuple[int | None, str]:
    try:
        parts = lock.read_text().split()
    except OSError:
        return None, ""
    pid = int(parts[0]) if parts and parts[0].isdigit() else None
    return pid, parts[1] if len(parts) > 1 else ""


def _not_writable(folder: Path, err: OSError) -> FolderNotWritable:
    return FolderNotWritable(f"output folder {folder} is not writable ({err.strerror or err}); "
                             f"fix its permissions or choose another folder")


@contextlib.contextmanager
def folder_lock(folder: str | Path) -> Iterator[Path]:
    """Hold ``folder/.lock`` (holding ``"<pid> <host>"``) for the ``with`` block.

    Creating the lock file is also the check that the folder is writable
    (:class:`FolderNotWritable`). A lock held by a live process of this host, or by any process
    of another host (its PID cannot be checked from here), raises :class:`FolderLocked`; the lock
    of a dead process (a killed run) is taken over. Released at exit.
    """
    folder = Path(folder)
    lock = folder / LOCK_NAME
    host = socket.gethostname()
    mine = f"{os.getpid()} {host}\n"
    for _attempt in range(3):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            pid, owner = _read_lock(lock)
            if pid is not None and (owner not in ("", host) or _pid_alive(pid)):
                where = f"process {pid}" + (f" on {owner}" if owner and owner != host else "")
                raise FolderLocked(f"output folder {folder} is in use by {where} (lock file "
                                   f"{lock}); wait for it to finish, or delete the lock file "
                                   f"if that process is gone") from None
            with contextlib.suppress(FileNotFoundError):  # a dead run's lock: take it over
                lock.unlink()
            continue
        except OSError as err:
            if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
                raise _not_writable(folder, err) from None
            raise
        try:
            os.write(fd, mine.encode())
        finally:
            os.close(fd)
        break
    else:
        raise FolderLocked(f"output folder {folder}: could not take its lock file {lock}; "
                           f"another run is starting there")
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError):
            if lock.read_text() == mine:
                lock.unlink()
