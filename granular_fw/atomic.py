"""Atomic file writes, the one helper every writer of the package uses (checkpoints, H5MD, results,
exports, sweep tables).

A file is written to a temporary name in its own folder, flushed to disk (fsync), then renamed over
the target (``os.replace``, atomic on POSIX). Readers see the old file or the whole new one; a crash or
a full disk leaves the old file intact and no temporary behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Iterator


def _fsync(path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path, mode: int = 0o644) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; once the block ends without error, fsync it and rename
    it onto ``path`` (permissions ``mode``: mkstemp's are private, results are for everyone)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, mode)
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            fh.write(text)


def atomic_write_json(path, obj, **dump_kw) -> None:
    """JSON through :func:`atomic_path` (``dump_kw`` go to ``json.dump``; default indent 1)."""
    dump_kw.setdefault("indent", 1)
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            json.dump(obj, fh, **dump_kw)


def atomic_h5(path, write, checksum: bool = True) -> None:
    """Call ``write(h5file)`` on a temporary HDF5 file, then put it in place atomically. With ``checksum``
    (default), the file's datasets and attributes are checksummed last (``preflight.write_checksum``), so a
    reader (``check_h5_file``: ``analyze``, ``export``, a resume) finds any later change."""
    import h5py

    with atomic_path(os.fspath(path)) as tmp:
        with h5py.File(tmp, "w") as h:
            write(h)
            if checksum:
                from .preflight import write_checksum

                write_checksum(h)


class OutputLocked(OSError):
    """Another process writes the same output (its lock file is held)."""


@contextlib.contextmanager
def output_lock(path, what: str = "--out") -> Iterator[Path]:
    """Hold an exclusive lock on ``<path>.lock`` for the block (``fcntl.flock``: the kernel releases it
    when the process dies, even by kill -9, so a lock is never stale). A second writer of the same output
    is refused with :class:`~granular_fw.preflight.InputError` naming the holder's pid, instead of both
    reporting success and the last rename winning."""
    import fcntl

    from .preflight import InputError

    lock = Path(os.fspath(path) + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            except OSError:
                holder = "?"
            raise InputError(f"{what} {os.fspath(path)!r} is being written by another process (pid {holder}, lock "
                             f"{str(lock)!r}); wait for it to finish or give another path") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield lock
        finally:
            with contextlib.suppress(OSError):
                os.unlink(lock)
    finally:
        os.close(fd)  # releases the flock


def stale_temporaries(path) -> list[Path]:
    """The temporary files :func:`atomic_path` (and ``preflight.check_output_path``'s probe) leave next to
    ``path`` when the process is killed mid-write: ``.<name>.*.tmp`` and ``.<name>.*.probe``, which covers
    ``<name>.ckpt``'s too."""
    path = Path(os.fspath(path))
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        return []
    return sorted(p for pat in (f".{path.name}.*.tmp", f".{path.name}.*.probe") for p in folder.glob(pat) if p.is_file())


def clean_stale_temporaries(path) -> list[Path]:
    """Remove :func:`stale_temporaries` (call it while holding :func:`output_lock`: no live writer then);
    returns what was removed."""
    removed = []
    for p in stale_temporaries(path):
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed
