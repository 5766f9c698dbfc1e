"""The state of a scene, as HOOMD's ``State``: plain arrays that the operations act on.

* :class:`Particles` -- positions, velocities, spins, the forces and torques of the current step, and the
  two per-particle accumulators the engine keeps (rotation of the body frame, displacement since the last
  neighbour build);
* :class:`ContactList` -- the listed pairs in CSR order, which of them touch, their named history columns
  and the per-pair force/torque rows the gather pass reads;
* :class:`Totals` -- the engine's running totals: step and rebuild counters, the dissipation channels,
  the boundary work and the stress sums (observers difference two readings, they never reset them);
* :class:`State` -- the three plus the box, the time and dt. ``State.arrays()`` is the one checkpoint
  schema (``granular_fw.io.checkpoint`` writes and reads it).

The operations (contact model, integrator, boundary, observers; ``Simulation.operations``) hold no
particle data: a checkpoint of the state and the scene's configuration is a full restart.
"""

from __future__ import annotations

import attrs
import numpy as np


def _zeros3(n):
    return np.zeros((n, 3))


@attrs.define(eq=False)
class Particles:
    """Per-particle arrays, (N, 3) float64, SI: x [m], v [m/s], w [rad/s], f [N], tau [N m]; ``rot`` and
    ``disp`` [m] are the engine's accumulated rotation and displacement since the last rebuild."""

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    f: np.ndarray
    tau: np.ndarray
    rot: np.ndarray
    disp: np.ndarray

    @classmethod
    def at_rest(cls, x, v, w) -> "Particles":
        n = x.shape[0]
        return cls(x=x, v=v, w=w, f=_zeros3(n), tau=_zeros3(n), rot=_zeros3(n), disp=_zeros3(n))

    @property
    def n(self) -> int:
        return self.x.shape[0]


@attrs.define(eq=False)
class ContactList:
    """The neighbour pairs (i < j, CSR by i: ``pstart``), ``touching`` (0 apart, 1 in contact, 2 to be
    created at the next force pass), ``hist`` (M, n_history) in the model's ``history_fields`` order, the
    pair force ``fc`` on i and torques ``ti``/``tj``, and the incidence lists ``inc_start``/``inc`` the
    gather pass walks."""

    pi: np.ndarray
    pj: np.ndarray
    pstart: np.ndarray
    touching: np.ndarray
    hist: np.ndarray
    fc: np.ndarray
    ti: np.ndarray
    tj: np.ndarray
    inc_start: np.ndarray
    inc: np.ndarray

    @classmethod
    def empty(cls, n: int, n_history: int) -> "ContactList":
        return cls(pi=np.zeros(0, dtype=np.int32), pj=np.zeros(0, dtype=np.int32),
                   pstart=np.zeros(n + 1, dtype=np.int64), touching=np.zeros(0, dtype=np.int8),
                   hist=np.zeros((0, max(n_history, 1))), fc=_zeros3(0), ti=_zeros3(0), tj=_zeros3(0),
                   inc_start=np.zeros(n + 1, dtype=np.int64), inc=np.zeros(0, dtype=np.int64))

    # the rebuild kernel takes the first eight (to carry the touching pairs' history over) and returns all ten
    REBUILD_IN = ("pi", "pj", "pstart", "touching", "hist", "fc", "ti", "tj")
    FIELDS = REBUILD_IN + ("inc_start", "inc")

    def rebuild_inputs(self) -> tuple:
        return tuple(getattr(self, k) for k in self.REBUILD_IN)

    def replace(self, arrays) -> None:
        for k, a in zip(self.FIELDS, arrays):
            setattr(self, k, a)

    def pairs(self) -> np.ndarray:
        """(M, 2) touching pairs."""
        sel = self.touching != 0
        return np.stack([self.pi[sel], self.pj[sel]], axis=1).astype(np.int64)

    def history(self, fields) -> dict:
        """Touching pairs with their history columns named by ``fields``."""
        sel = self.touching != 0
        out = {"i": self.pi[sel].copy(), "j": self.pj[sel].copy()}
        for c, name in enumerate(fields):
            out[name] = self.hist[sel, c].copy()
        return out

    def mark_created(self, pairs) -> None:
        """Mark listed pairs ``(M, 2)`` to be created as contacts at the next force pass (seeded contacts,
        e.g. hit-and-stick at d = 2 r0). A pair that is not listed is farther apart than the range."""
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        a = np.minimum(pairs[:, 0], pairs[:, 1])
        b = np.maximum(pairs[:, 0], pairs[:, 1])
        for i, j in zip(a, b):
            lo, hi = self.pstart[i], self.pstart[i + 1]
            q = lo + np.searchsorted(self.pj[lo:hi], j)
            if q >= hi or self.pj[q] != j:
                raise ValueError(f"seeded contact ({i}, {j}) is farther apart than the interaction range")
            self.touching[q] = 2


@attrs.define(eq=False)
class Totals:
    """The engine's running totals (engine/layout.py names the slots): ``counters`` (step, rebuilds, ...),
    ``diss_total`` [J] per dissipation channel, ``work`` [J] (boundary work) and ``accum`` (stress sums)."""

    counters: np.ndarray
    diss_total: np.ndarray
    work: np.ndarray
    accum: np.ndarray

    @classmethod
    def zero(cls, n_dissipation: int, work_size: int, accum_size: int) -> "Totals":
        return cls(counters=np.zeros(4, dtype=np.int64), diss_total=np.zeros(max(n_dissipation, 1)),
                   work=np.zeros(work_size), accum=np.zeros(accum_size))


@attrs.define(eq=False)
class State:
    """Particles, contacts, box (``box`` now, ``box_ref`` at the last neighbour build; the Boundary reads
    and moves them), totals, time [s] and dt [s]."""

    particles: Particles
    contacts: ContactList
    box: np.ndarray
    box_ref: np.ndarray
    totals: Totals
    time: float = 0.0
    dt: float = 0.0

    # the checkpoint schema: dataset name -> (group, attribute); names kept from checkpoint version 1
    SCHEMA = tuple(
        [(k, "particles") for k in ("x", "v", "w", "f", "tau", "rot", "disp")]
        + [("box", None), ("box_ref", None), ("counters", "totals")]
        + [(k, "contacts") for k in ContactList.FIELDS]
        + [(k, "totals") for k in ("diss_total", "work", "accum")]
    )

    def _owner(self, group):
        return self if group is None else getattr(self, group)

    def arrays(self) -> dict:
        """Every array of the state by its checkpoint name."""
        return {k: getattr(self._owner(g), k) for k, g in self.SCHEMA}

    def load_arrays(self, arrays: dict) -> None:
        """Replace every array from ``arrays`` (checkpoint names; all must be present)."""
        missing = [k for k, _ in self.SCHEMA if k not in arrays]
        if missing:
            raise ValueError(f"state arrays missing: {missing}")
        for k, g in self.SCHEMA:
            setattr(self._owner(g), k, np.ascontiguousarray(arrays[k]))

    @property
    def n(self) -> int:
        return self.particles.n


__all__ = ["ContactList", "Particles", "State", "Totals"]
