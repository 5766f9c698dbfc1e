"""Checks of the command line's inputs and outputs before the first step.

Each check raises :class:`InputError` (a ``ValueError``) whose message names the parameter or file and
says what is allowed, so the CLI can print one line (``granular-fw <cmd>: error: ...``) and exit 2 in
seconds instead of failing with a traceback at the end of a long run.

* :func:`check_output_path` -- an output file can be created (its folder exists or can be made and is
  writable; the path is not a folder);
* :func:`load_toml` -- a TOML file, with the file name, line and column of a syntax error;
* :func:`check_h5_file` -- an HDF5 input (state, checkpoint, H5MD output) exists, is HDF5, is not
  truncated, has the layout of its kind and, where it carries one, matches its checksum;
* :func:`check_distinct_paths`, :func:`check_overwrite` -- no output is another output or an input; an
  existing result is kept unless ``--overwrite`` (issue 29);
* :func:`dataset_checksum`, :func:`write_checksum`, :func:`verify_checksum`, :func:`file_checksum` (from
  ``granular_fw.checksum``) -- SHA-256 over a file's datasets and attributes, stored as the root attribute
  ``sha256`` of a state, checkpoint or run H5MD file and checked when it is read back.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path


__all__ = [
    "InputError",
    "check_output_path",
    "check_input_file",
    "check_distinct_paths",
    "check_overwrite",
    "load_toml",
    "check_h5_file",
    "dataset_checksum",
    "attribute_checksum",
    "content_checksum",
    "write_checksum",
    "verify_checksum",
    "file_checksum",
    "CHECKSUM_ATTR",
    "H5_KINDS",
]

# the checksums live in granular_fw/checksum.py; re-exported here, where the readers look for them
from .checksum import (CHECKSUM_ATTR, SCOPE_ATTR, _datasets, _plain, attribute_checksum,  # noqa: E402,F401
                       content_checksum, dataset_checksum, file_checksum, verify_checksum, write_checksum)


class InputError(ValueError):
    """A bad input or output given by the user; the message names it and says what is allowed."""


def _name(path) -> str:
    return repr(os.fspath(path))


# --------------------------------------------------------------------------------------------------- outputs
def check_output_path(path, what: str = "--out", min_free_bytes: int = 0) -> Path:
    """Check that the file ``path`` can be written; returns it as a :class:`~pathlib.Path`.

    Refused: ``path`` is a folder; an ancestor of it is a file; its folder cannot be created or a file
    cannot be created in it (tested by creating and removing a temporary file there); less than
    ``min_free_bytes`` free there. Folders made for the test are removed again, so the check leaves
    nothing behind. ``what`` names the parameter in the message (e.g. ``"--out"``).
    """
    if path is None or os.fspath(path) == "":
        raise InputError(f"{what}: an output file name is required")
    p = Path(os.fspath(path))
    label = f"{what} {_name(path)}"
    if p.is_dir():
        raise InputError(f"{label} is a folder; give a file name (e.g. {os.path.join(os.fspath(path), 'out.h5')!r})")
    parent = p.parent if str(p.parent) else Path(".")
    # the nearest ancestor that exists must be a folder
    missing = []
    anc = parent
    while not anc.exists():
        if anc.is_symlink():
            raise InputError(f"{label}: {str(anc)!r} is a broken symbolic link; give a path in a writable folder")
        missing.append(anc)
        if anc.parent == anc:
            break
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise InputError(f"{label}: {str(anc)!r} is a file, not a folder; give a path in a writable folder")
    made = []
    try:
        for d in reversed(missing):
            try:
                d.mkdir()
            except FileExistsError:
                if not d.is_dir():
                    raise InputError(f"{label}: {str(d)!r} is a file, not a folder; give a path in a writable folder")
                continue
            except OSError as exc:
                raise InputError(f"{label}: cannot create the folder {str(d)!r} ({exc.strerror or exc}); "
                                 "give a path in a writable folder") from None
            made.append(d)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=parent)
        except OSError as exc:
            raise InputError(f"{label}: cannot create a file in {str(parent)!r} ({exc.strerror or exc}); "
                             "give a path in a writable folder") from None
        os.close(fd)
        os.remove(tmp)
        if min_free_bytes:
            import shutil

            free = shutil.disk_usage(parent).free
            if free < min_free_bytes:
                raise InputError(f"{label}: only {free / 2**20:.1f} MiB free in {str(parent)!r}, "
                                 f"{min_free_bytes / 2**20:.1f} MiB needed")
    finally:
        for d in reversed(made):
            try:
                d.rmdir()
            except OSError:
                pass
    return p


def _same(a, b) -> bool:
    """Whether two paths name one file: equal after resolving links and '..', or the same inode."""
    if os.path.realpath(os.path.abspath(a)) == os.path.realpath(os.path.abspath(b)):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_distinct_paths(outputs: dict, inputs: dict | None = None) -> None:
    """Refuse an output that is another output or an input (issue 29: ``--out run.h5md --json run.h5md``
    left a JSON where the H5MD file was). ``outputs`` and ``inputs``: {what: path}, None entries skipped.
    Compared after resolving links, so ``./a/../run.h5`` and a hard link count as the same file."""
    outs = [(w, os.fspath(p)) for w, p in outputs.items() if p]
    ins = [(w, os.fspath(p)) for w, p in (inputs or {}).items() if p]
    for i, (wa, a) in enumerate(outs):
        for wb, b in outs[i + 1:]:
            if _same(a, b):
                raise InputError(f"{wa} {a!r} and {wb} {b!r} are the same file; give each output its own path")
        for wb, b in ins:
            if _same(a, b):
                raise InputError(f"{wa} {a!r} is also the input {wb} {b!r}; writing it would destroy the input: "
                                 "give the output another path")


def check_overwrite(path, what: str = "--out", overwrite: bool = False) -> None:
    """Refuse an existing file at ``path`` unless ``overwrite`` (the ``--overwrite`` flag)."""
    if path and os.path.lexists(path) and not overwrite:
        import time

        st = os.stat(path) if os.path.exists(path) else None
        when = f", {st.st_size} bytes, written {time.strftime('%Y-%m-%d %H:%M', time.localtime(st.st_mtime))}" if st else ""
        raise InputError(f"{what} {_name(path)} exists already{when}; give --overwrite to replace it, or another "
                         f"path")


def check_input_file(path, what: str) -> Path:
    """Check that ``path`` is an existing, readable regular file; returns it as a Path."""
    if path is None or os.fspath(path) == "":
        raise InputError(f"{what}: a file name is required")
    p = Path(os.fspath(path))
    label = f"{what} {_name(path)}"
    if not p.exists():
        hint = ""
        if p.parent != Path("") and not p.parent.exists():
            hint = f" (the folder {str(p.parent)!r} does not exist either)"
        raise InputError(f"{label}: no such file{hint}")
    if p.is_dir():
        raise InputError(f"{label} is a folder, not a file")
    if not os.access(p, os.R_OK):
        raise InputError(f"{label}: permission denied (the file is not readable)")
    return p


# --------------------------------------------------------------------------------------------------- TOML
_AT_LINE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_AT_END = re.compile(r"\s*\(at end of document\)\s*$")


def _toml_position(exc, text: str):
    """(message without the position, line, column) of a ``tomllib.TOMLDecodeError``."""
    msg = str(exc.args[0]) if exc.args else str(exc)
    lineno = getattr(exc, "lineno", None)  # Python >= 3.14
    colno = getattr(exc, "colno", None)
    if getattr(exc, "msg", None) and lineno is not None:
        msg = exc.msg
    m = _AT_LINE.search(msg)
    if m:
        lineno, colno = int(m.group(1)), int(m.group(2))
        msg = msg[: m.start()]
    elif _AT_END.search(msg):
        msg = msg[: _AT_END.search(msg).start()]
        lines = text.splitlines() or [""]
        lineno, colno = len(lines), len(lines[-1]) + 1
        msg += " (at the end of the file)"
    return msg, lineno, colno


def load_toml(path, what: str = "--config") -> dict:
    """Read a TOML file. A missing or unreadable file, invalid UTF-8 or invalid TOML raise
    :class:`InputError` naming the file and, for a syntax error, ``file:line:column``."""
    import tomllib

    p = check_input_file(path, what)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} {_name(path)}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputError(f"{what} {os.fspath(path)}:{line}: not UTF-8 text (TOML files must be UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg, line, col = _toml_position(exc, text)
        where = f"{os.fspath(path)}:{line}:{col}" if line is not None else os.fspath(path)
        src = ""
        if line is not None:
            lines = text.splitlines()
            if 0 < line <= len(lines):
                src = f"\n    {line} | {lines[line - 1]}"
        raise InputError(f"{what} {where}: invalid TOML: {msg}{src}") from None


# --------------------------------------------------------------------------------------------------- HDF5
#: required content of each kind of HDF5 input: (datasets or groups, root attributes)
H5_KINDS = {
    "h5md": (("h5md", "particles"), ()),
    "trajectory": (("particles/all/position/value",), ()),
    "checkpoint": (("x", "v", "w", "box", "counters"), ("version",)),
    "state": (("x", "v", "w", "box", "counters"), ("version",)),
}


def check_h5_file(path, what: str, kind: str | None = None, read_all: bool = True, checksum: bool = True) -> dict:
    """Check an HDF5 input and return its metadata.

    Refused with :class:`InputError`: a missing file, a file that is not HDF5 (``h5py.is_hdf5``), one
    that HDF5 cannot open (truncated: its end-of-file address is past the file's end; damaged), one whose
    datasets cannot all be read (``read_all``), one that lacks what ``kind`` needs (see :data:`H5_KINDS`:
    ``"h5md"``, ``"trajectory"``, ``"checkpoint"``, ``"state"``), and one whose datasets do not match
    the checksum stored in its root attribute ``sha256`` (``checksum``).

    Returns ``{"path", "size", "attrs" (root attributes), "datasets" ({name: (shape, dtype str)}),
    "checksum" (the stored one or None)}``.
    """
    import h5py

    p = check_input_file(path, what)
    label = f"{what} {_name(path)}"
    size = p.stat().st_size
    if size == 0:
        raise InputError(f"{label} is empty (0 bytes); was the run that wrote it killed before its first write?")
    try:
        is_h5 = h5py.is_hdf5(os.fspath(p))
    except OSError:
        is_h5 = False
    if not is_h5:
        head = p.read_bytes()[:16]
        if head.startswith(b"\x89HDF"):
            raise InputError(f"{label} is a damaged HDF5 file (its header cannot be read)")
        raise InputError(f"{label} is not an HDF5 file; give a file written by granular-fw")
    if kind is not None and kind not in H5_KINDS:
        raise ValueError(f"kind must be one of {sorted(H5_KINDS)} or None, got {kind!r}")
    try:
        with h5py.File(p, "r") as h:
            attrs = {k: _plain(v) for k, v in h.attrs.items()}
            names = _datasets(h)
            meta = {name: (tuple(h[name].shape), h[name].dtype.str) for name in names}
            if kind is not None:
                need, need_attrs = H5_KINDS[kind]
                lacking = [n for n in need if n not in h] + [f"attribute {a}" for a in need_attrs if a not in h.attrs]
                if lacking:
                    raise InputError(f"{label} is not a {kind} file: it lacks {', '.join(lacking)}")
            if read_all:
                for name in names:
                    try:
                        h[name][()]
                    except (OSError, RuntimeError) as exc:
                        raise InputError(f"{label}: dataset {name!r} cannot be read ({exc}); "
                                         "the file is damaged or truncated") from None
            stored = h.attrs.get(CHECKSUM_ATTR)
            if checksum and stored is not None:
                verify_checksum(h, what=label)
    except InputError:
        raise
    except (OSError, RuntimeError, KeyError) as exc:
        msg = str(exc)
        if "truncated" in msg:
            raise InputError(f"{label} is truncated ({size} bytes; {msg}); the write that made it was "
                             "interrupted, use an earlier copy or rerun") from None
        raise InputError(f"{label} cannot be read as HDF5 ({msg})") from None
    return {"path": p, "size": size, "attrs": attrs, "datasets": meta,
            "checksum": None if stored is None else _plain(stored)}
