"""Virial stress: the full 3x3 pressure tensor, windowed time averages, T19's tensile stress.

P_ab = (1/V) [ sum_i m v_a v_b + sum_{i<j} r_ij,a f_ij,b ]   (compression positive; T19 Eqs. 16-22)

with r_ij the minimum-image separation x_i - x_j and f_ij the total pair force on i (normal + damping
+ sliding; rolling and twisting give torques only). The tensile stress of T19 Eq. 23 is
P_x = -P_xx (tension positive); the compressive pressure is P = tr(P)/3. Each step's sums are divided
by that step's volume, so windows stay correct while the box moves.
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
import numpy as np

from .base import Observer
from .ledger import _every


@attrs.define
class VirialStress(Observer):
    """Window-averaged pressure tensor every ``every`` steps (the window is the interval since the last
    record). With ``max_phi_change`` set, :meth:`check_window` warns when phi changes by more than that
    fraction within a window (T19 section 2.5 keeps it below 10 %)."""

    name: ClassVar[str] = "virial_stress"
    channels: ClassVar[frozenset] = frozenset({"virial"})
    every: int = attrs.field(default=10_000, validator=_every)
    max_phi_change: float = 0.1
    origin: int = 0
    records: dict = attrs.field(factory=dict)
    _last_phi: float = attrs.field(default=math.nan, alias="_last_phi")
    # the engine's running stress totals at the start of this observer's window (Simulation.stress_totals)
    _start_sum: np.ndarray = attrs.field(factory=lambda: np.zeros((3, 3)), alias="_start_sum")
    _start_count: int = attrs.field(default=0, alias="_start_count")

    def attach(self, sim):
        if sim.step == 0 or math.isnan(self._last_phi):
            self._last_phi = sim.filling_factor() if all(sim.periodic) else math.nan
            self.start_window(sim)

    def start_window(self, sim):
        """Start a window at the current step (e.g. after restoring a compressed state, whose running
        totals belong to the compression)."""
        total, count = sim.stress_totals()
        self._start_sum = total.copy()
        self._start_count = count

    def take(self, sim):
        """(mean pressure tensor [Pa] since the window started, steps in it), and start the next window.
        Reads the engine's totals only."""
        total, count = sim.stress_totals()
        n = count - self._start_count
        mean = (total - self._start_sum) / n if n > 0 else np.full((3, 3), np.nan)
        self._start_sum = total.copy()
        self._start_count = count
        return mean, n

    def observe(self, sim):
        mean, count = self.take(sim)
        if count == 0:
            return
        phi = sim.filling_factor() if all(sim.periodic) else math.nan
        rec = self.records
        rec.setdefault("step", []).append(sim.step)
        rec.setdefault("time", []).append(sim.time)
        rec.setdefault("pressure_tensor", []).append(mean.copy())
        rec.setdefault("tensile_stress", []).append(-mean[0, 0])
        rec.setdefault("pressure", []).append(np.trace(mean) / 3.0)
        rec.setdefault("filling_factor", []).append(phi)
        rec.setdefault("window_phi_change", []).append(abs(phi - self._last_phi) / self._last_phi if self._last_phi else math.nan)
        rec.setdefault("box_lengths", []).append(sim.boundary.edges(sim.box))
        rec.setdefault("window_steps", []).append(count)
        self._last_phi = phi

    def as_arrays(self):
        return {k: np.asarray(v) for k, v in self.records.items()}

    def state_dict(self):
        out = {k: np.asarray(v) for k, v in self.records.items()}
        out["_last_phi"] = np.asarray(self._last_phi)
        out["_origin"] = np.asarray(self.origin)
        out["_start_sum"] = np.asarray(self._start_sum)
        out["_start_count"] = np.asarray(self._start_count)
        return out

    def load_state_dict(self, state):
        state = dict(state)
        self._last_phi = float(state.pop("_last_phi", math.nan))
        self.origin = int(state.pop("_origin", 0))
        self._start_sum = np.asarray(state.pop("_start_sum", np.zeros((3, 3))), dtype=float).reshape(3, 3).copy()
        self._start_count = int(state.pop("_start_count", 0))
        self.records = {k: [np.asarray(x) if np.ndim(x) else x.item() if hasattr(x, "item") else x for x in np.asarray(v)] for k, v in state.items()}
