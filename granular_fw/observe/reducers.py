"""Per-contact reducers that observers declare and the engine compiles into its pair pass.

A :class:`ContactReducer` adds, for every touching pair and every step, ``size`` numbers into a running
total that is never reset (as the stress sums are). An observer names the reducers it needs in its
``reducers`` attribute; ``Simulation`` compiles the union of them into the step (a scene that declares
none compiles the step without them, unchanged). Observers read ``sim.reducer_totals(name)`` and
difference two readings, so observing changes no engine state and windows are the observer's own.

The kernel of a reducer is a small ``@njit`` function::

    kernel(k, dx, dy, dz, fc, ti, tj, hist, acc, c, base)

called after the contact law for touching pair ``k`` (i = pi[k], j = pj[k]) with the minimum-image
separation x_i - x_j = (dx, dy, dz) [m], the pair force on i ``fc[k]`` [N], the torques ``ti[k]``,
``tj[k]`` [N m] and the history row ``hist[k]``; it adds its ``size`` sums into
``acc[c, base + 0 .. base + size - 1]`` (``c`` is the chunk: fixed-size chunks, reduced serially, so the
totals are bitwise the same for any thread count). The built-in virial and ledger channels (``channels``
of :class:`~granular_fw.observe.base.Observer`) are the engine's own specialised reducers.
"""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import numpy as np
from numba import njit

from .base import Observer


class ContactReducer(abc.ABC):
    """A named per-contact sum of ``size`` components, accumulated every step by the engine."""

    name: ClassVar[str] = ""
    size: ClassVar[int] = 1
    #: names of the components (for output)
    components: ClassVar[tuple] = ()

    @classmethod
    @abc.abstractmethod
    def kernel(cls):
        """The compiled per-contact function (signature in the module docstring); build it once per
        class (cache it), since the step is compiled once per set of kernels."""


def _cached(fn):
    cache = {}

    def get(cls):
        if cls not in cache:
            cache[cls] = fn(cls)
        return cache[cls]

    return classmethod(get)


class FabricReducer(ContactReducer):
    """Contact count and the fabric sums: N_c and sum over contacts of n_a n_b with the unit normal
    n = (x_i - x_j)/|x_i - x_j| (Satake 1982; Oda 1982), and the sum of the normal force component
    f.n [N] (positive when repulsive). Their step averages give the coordination number Z = 2 <N_c>/N
    and the fabric tensor F_ab = <sum n_a n_b>/<N_c>, trace 1."""

    name = "fabric"
    size = 8
    components = ("contacts", "nxx", "nxy", "nxz", "nyy", "nyz", "nzz", "normal_force")

    @_cached
    def kernel(cls):
        @njit(inline="always")
        def fabric(k, dx, dy, dz, fc, ti, tj, hist, acc, c, base):
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            nx = dx / d
            ny = dy / d
            nz = dz / d
            acc[c, base] += 1.0
            acc[c, base + 1] += nx * nx
            acc[c, base + 2] += nx * ny
            acc[c, base + 3] += nx * nz
            acc[c, base + 4] += ny * ny
            acc[c, base + 5] += ny * nz
            acc[c, base + 6] += nz * nz
            acc[c, base + 7] += fc[k, 0] * nx + fc[k, 1] * ny + fc[k, 2] * nz

        return fabric


def chain(reducers, offset):
    """One inlined function that calls each reducer's kernel at its own base (``offset`` + the sizes
    before it), or None for none. Built recursively so numba sees plain calls, no tuple of functions."""
    if not reducers:
        return None
    head = reducers[0].kernel()
    rest = chain(reducers[1:], offset + reducers[0].size)
    base = offset
    if rest is None:
        @njit(inline="always")
        def one(k, dx, dy, dz, fc, ti, tj, hist, acc, c):
            head(k, dx, dy, dz, fc, ti, tj, hist, acc, c, base)

        return one

    @njit(inline="always")
    def more(k, dx, dy, dz, fc, ti, tj, hist, acc, c):
        head(k, dx, dy, dz, fc, ti, tj, hist, acc, c, base)
        rest(k, dx, dy, dz, fc, ti, tj, hist, acc, c)

    return more


def declared(observers) -> tuple:
    """The reducer classes the observers declare, each once, in a fixed order (by name)."""
    out = {}
    for o in observers:
        for r in getattr(o, "reducers", ()):
            cls = r if isinstance(r, type) else type(r)
            if not (issubclass(cls, ContactReducer) and cls.name and cls.size >= 1):
                raise TypeError(f"{type(o).__name__}.reducers: {cls!r} is not a ContactReducer with a name and size >= 1")
            if out.get(cls.name, cls) is not cls:
                raise ValueError(f"two reducers named {cls.name!r}: {out[cls.name]!r} and {cls!r}")
            out[cls.name] = cls
    return tuple(out[k] for k in sorted(out))


class ContactFabric(Observer):
    """Coordination number Z = 2 <N_c>/N, fabric tensor F_ab = <sum_c n_a n_b>/<N_c> (trace 1; its
    anisotropy F_xx - (F_yy + F_zz)/2 tracks chains aligning with a stretch along x) and the mean normal
    force <f.n> [N] per contact, each averaged over the steps of a window of ``every`` steps. Uses the
    ``fabric`` reducer (compiled into the step only when an observer declares it)."""

    name = "contact_fabric"
    reducers = (FabricReducer,)

    def __init__(self, every: int = 1000):
        if int(every) < 1:
            raise ValueError(f"every must be >= 1 step, got {every!r}")
        self.every = int(every)
        self.records = {k: [] for k in ("step", "coordination_number", "fabric", "normal_force_N",
                                        "window_steps")}
        self._last = None

    def attach(self, sim) -> None:
        if self._last is None:  # (a restored observer keeps the reading of its checkpoint)
            self._last = (sim.reducer_totals("fabric"), sim.step)

    def observe(self, sim) -> None:
        tot, step = sim.reducer_totals("fabric"), sim.step
        if self._last is None:
            self._last = (tot, step)
        prev, s0 = self._last
        self._last = (tot, step)
        steps = step - s0
        if steps <= 0:
            return
        d = (tot - prev) / steps
        nc = d[0]
        fab = np.array([[d[1], d[2], d[3]], [d[2], d[4], d[5]], [d[3], d[5], d[6]]])
        r = self.records
        r["step"].append(step)
        r["window_steps"].append(steps)
        r["coordination_number"].append(2.0 * nc / sim.n)
        r["fabric"].append(fab / nc if nc > 0 else np.full((3, 3), np.nan))
        r["normal_force_N"].append(d[7] / nc if nc > 0 else np.nan)

    def as_arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.records.items()}

    def state_dict(self) -> dict:
        out = {k: np.asarray(v) for k, v in self.records.items()}
        if self._last is not None:
            out["_last_totals"] = np.asarray(self._last[0])
            out["_last_step"] = np.asarray(self._last[1])
        return out

    def load_state_dict(self, state: dict) -> None:
        for k in self.records:
            if k in state:
                self.records[k] = list(np.asarray(state[k]))
        if "_last_totals" in state:
            self._last = (np.asarray(state["_last_totals"]).copy(), int(state["_last_step"]))


__all__ = ["ContactFabric", "ContactReducer", "FabricReducer", "chain", "declared"]
