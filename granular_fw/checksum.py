"""SHA-256 checksums of HDF5 files written by granular-fw: over every dataset (name, dtype, shape, bytes) and,
since issue 29, every attribute (root, groups, datasets), stored as the root attribute ``sha256`` with
``sha256_scope = "datasets+attributes"`` (a file without the scope carries a checksum over its datasets only,
as written before). ``granular_fw.preflight`` re-exports these; ``check_h5_file`` verifies them."""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["CHECKSUM_ATTR", "SCOPE_ATTR", "attribute_checksum", "content_checksum", "dataset_checksum",
           "file_checksum", "verify_checksum", "write_checksum"]

#: root attribute that holds the SHA-256 of a file's datasets and attributes (see :func:`write_checksum`)
CHECKSUM_ATTR = "sha256"


def _name(path) -> str:
    import os

    return repr(os.fspath(path))


def _datasets(group) -> list:
    import h5py

    names = []
    group.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    return sorted(names)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


def dataset_checksum(h5file, names=None) -> str:
    """SHA-256 (hex) over datasets of an open h5py File/Group: for each name in sorted order, the name,
    dtype, shape and C-order bytes. ``names`` default: every dataset below ``h5file`` (recursive)."""
    names = _datasets(h5file) if names is None else sorted(names)
    h = hashlib.sha256()
    for name in names:
        if name not in h5file:
            raise KeyError(f"dataset {name!r} is not in the file")
        ds = h5file[name]
        data = ds[()]
        arr = np.asarray(data)
        h.update(name.encode() + b"\0")
        h.update(arr.dtype.str.encode() + b"\0" + repr(tuple(arr.shape)).encode() + b"\0")
        if arr.dtype.kind == "O":
            h.update(repr(arr.tolist()).encode())
        else:
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


#: root attribute naming what the checksum covers; "datasets+attributes" since issue 29 (before: datasets)
SCOPE_ATTR = CHECKSUM_ATTR + "_scope"
_OWN_ATTRS = (CHECKSUM_ATTR, CHECKSUM_ATTR + "_datasets", SCOPE_ATTR)


def _attr_bytes(value) -> bytes:
    if isinstance(value, bytes):
        return b"b" + value
    if isinstance(value, str):
        return b"s" + value.encode()
    arr = np.asarray(value)
    if arr.dtype.kind in "OUS":
        return b"o" + repr(arr.tolist()).encode()
    return arr.dtype.str.encode() + repr(arr.shape).encode() + np.ascontiguousarray(arr).tobytes()


def attribute_checksum(h5file) -> str:
    """SHA-256 (hex) over every attribute of an open file (root, groups and datasets: object name, attribute
    name, value; sorted), leaving out the checksum's own attributes. An edited root attribute of a
    checkpoint (its time, dt, model) or of its ``extra`` group (stage, digest) changes it."""
    import h5py

    objs = [("", h5file)]
    h5file.visititems(lambda n, o: objs.append((n, o)) if isinstance(o, (h5py.Group, h5py.Dataset)) else None)
    h = hashlib.sha256()
    for name, obj in sorted(objs, key=lambda t: t[0]):
        for key in sorted(obj.attrs):
            if name == "" and key in _OWN_ATTRS:
                continue
            h.update(name.encode() + b"\0" + key.encode() + b"\0" + _attr_bytes(obj.attrs[key]) + b"\0")
    return h.hexdigest()


def content_checksum(h5file, names=None) -> str:
    """SHA-256 (hex) of :func:`dataset_checksum` and :func:`attribute_checksum` together: what
    :func:`write_checksum` stores."""
    return hashlib.sha256((dataset_checksum(h5file, names) + attribute_checksum(h5file)).encode()).hexdigest()


def write_checksum(h5file, names=None) -> str:
    """Store :func:`content_checksum` (datasets and attributes) in the root attribute ``sha256`` of an open,
    writable file (call it after the last dataset and attribute are written, before closing); returns the
    digest. ``sha256_scope`` records what it covers, so files of either scope verify."""
    digest = content_checksum(h5file, names)
    h5file.attrs[CHECKSUM_ATTR] = digest
    h5file.attrs[SCOPE_ATTR] = "datasets+attributes"
    if names is not None:
        h5file.attrs[CHECKSUM_ATTR + "_datasets"] = "\n".join(sorted(names))
    return digest


def _input_error(msg):
    from .preflight import InputError

    return InputError(msg)


def verify_checksum(h5file, names=None, what: str | None = None) -> bool:
    """Recompute the checksum of an open file and compare it with its ``sha256`` attribute.

    Returns False when the file carries no checksum (older files); raises :class:`InputError` naming the
    file on a mismatch."""
    stored = h5file.attrs.get(CHECKSUM_ATTR)
    if stored is None:
        return False
    stored = _plain(stored)
    if names is None and CHECKSUM_ATTR + "_datasets" in h5file.attrs:
        names = _plain(h5file.attrs[CHECKSUM_ATTR + "_datasets"]).split("\n")
    try:
        scope = _plain(h5file.attrs.get(SCOPE_ATTR, "datasets"))
        # files written before issue 29 carry a checksum over their datasets only
        now = content_checksum(h5file, names) if scope == "datasets+attributes" else dataset_checksum(h5file, names)
    except KeyError as exc:
        label = what or _name(getattr(h5file, "filename", "?"))
        raise _input_error(f"{label}: {exc.args[0]}, which its checksum covers; the file is damaged") from None
    if now != stored:
        label = what or _name(getattr(h5file, "filename", "?"))
        raise _input_error(f"{label}: checksum mismatch (stored {stored[:12]}..., data {now[:12]}...); the file "
                         "(its data or attributes) was damaged or changed after it was written")
    return True


def file_checksum(path, chunk: int = 1 << 20) -> str:
    """SHA-256 (hex) of a whole file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
