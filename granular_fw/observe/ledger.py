"""Energy ledger (YADE EnergyTracker style): named channels that must close.

E_total = K_trans + K_rot + sum(stored_*) + sum(dissipated_*) - boundary_work   (model_spec D.3)

Stored channels are recomputed from the contact history; dissipation channels are cumulative and are
booked by the pair kernel at the event that dissipates (snap-in and snap-off, damping, the exact
spring-energy drop at each pointer correction, twist clipping). Boundary work is booked by the engine:
dL_a * sum_pairs m_a f_a (trapezoid in time) for moving images, plus the kinetic jump of the velocity
remap when a particle wraps.
"""

from __future__ import annotations

from typing import ClassVar

import attrs
import numpy as np

from .base import Observer


def _every(instance, attribute, value):
    if not (isinstance(value, int) and value >= 1):
        raise ValueError(f"every must be an integer >= 1 (steps), got {value!r}")


@attrs.define
class EnergyLedger(Observer):
    """Records every ledger channel every ``every`` steps into ``self.records`` (lists)."""

    name: ClassVar[str] = "energy_ledger"
    channels: ClassVar[frozenset] = frozenset({"ledger"})
    every: int = attrs.field(default=1000, validator=_every)
    origin: int = 0
    records: dict = attrs.field(factory=dict)

    def observe(self, sim):
        e = sim.energies()
        e["step"] = sim.step
        e["time"] = sim.time
        if all(sim.periodic):
            e["filling_factor"] = sim.filling_factor()
        for k, v in e.items():
            self.records.setdefault(k, []).append(v)

    def as_arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.records.items()}

    def closure_error(self) -> float:
        """max |E_total(t) - E_total(0)| relative to the largest single channel magnitude seen."""
        a = self.as_arrays()
        tot = a["total"]
        scale = max(np.max(np.abs(v)) for k, v in a.items() if k not in ("step", "time", "total", "filling_factor"))
        return float(np.max(np.abs(tot - tot[0])) / max(scale, 1e-300))

    def state_dict(self):
        out = {k: np.asarray(v) for k, v in self.records.items()}
        out["_origin"] = np.asarray(self.origin)
        return out

    def load_state_dict(self, state):
        state = dict(state)
        self.origin = int(state.pop("_origin", 0))
        self.records = {k: list(np.asarray(v).tolist()) for k, v in state.items()}
