"""Checkpoints: the whole :class:`~granular_fw.state.State` (``State.SCHEMA``: contact history, box and
the engine's running totals included) plus the observers' records, written atomically (temp file, fsync,
rename) with a SHA-256 checksum over the datasets and the attributes (root, ``extra``: time, dt, stage,
digest) that restore verifies. Version 1 is the schema the
project has written since its first checkpoint; files of other versions are refused."""

from __future__ import annotations

import os

import numpy as np

from ..atomic import atomic_h5
from ..preflight import verify_checksum

CHECKPOINT_VERSION = 1


def write_checkpoint(path, state, *, model_description: str, observers=(), extra: dict | None = None) -> None:
    """Write ``state`` and the ``state_dict()`` of each observer (in order) to ``path`` atomically."""

    def write(h):
        h.attrs["version"] = CHECKPOINT_VERSION
        h.attrs["dt"] = state.dt
        h.attrs["time"] = state.time
        h.attrs["model"] = model_description
        for name, arr in state.arrays().items():
            h.create_dataset(name, data=arr)
        for i, o in enumerate(observers):
            g = h.create_group(f"observer_{i}")
            for k, v in o.state_dict().items():
                g.create_dataset(k, data=np.asarray(v))
        if extra:
            g = h.create_group("extra")
            for k, v in extra.items():
                g.attrs[k] = v

    atomic_h5(path, write, checksum=True)  # over datasets and attributes (issue 29)


def read_checkpoint(path, state, observers=()) -> dict:
    """Load ``path`` into ``state`` (same particle count) and the observers; returns the ``extra``
    attributes. A file whose checksum, version or particle count does not match is refused, naming it."""
    import h5py

    with h5py.File(path, "r") as h:
        verify_checksum(h, what=f"checkpoint {os.fspath(path)!r}")
        if h.attrs["version"] != CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {h.attrs['version']} is not supported "
                             f"(this version reads {CHECKPOINT_VERSION})")
        if h["x"].shape != state.particles.x.shape:
            raise ValueError(f"checkpoint has {h['x'].shape[0]} particles, this scene {state.n}")
        state.load_arrays({k: h[k][()] for k, _ in state.SCHEMA})
        state.dt = float(h.attrs["dt"])
        state.time = float(h.attrs["time"])
        for i, o in enumerate(observers):
            g = h.get(f"observer_{i}")
            if g is not None:
                o.load_state_dict({k: g[k][()] for k in g})
        return dict(h["extra"].attrs) if "extra" in h else {}


__all__ = ["CHECKPOINT_VERSION", "read_checkpoint", "write_checkpoint"]
