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


def atomic_h5(path, write) -> None:
    """Call ``write(h5file)`` on a temporary HDF5 file, then put it in place atomically."""
    import h5py

    with atomic_path(os.fspath(path)) as tmp:
        with h5py.File(tmp, "w") as h:
            write(h)
