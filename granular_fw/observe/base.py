"""Abstract observer.

An observer runs in Python between compiled chunks, every ``every`` steps (HOOMD-style periodic
trigger). It declares the engine channels it needs in ``channels`` ("ledger": dissipation and
boundary-work accumulators; "virial": per-step stress sums) and any per-contact sums of its own in
``reducers`` (ContactReducer classes, observe/reducers.py); the engine compiles in only those.
Observers only read the state, so output never changes the trajectory.
"""

from __future__ import annotations

import abc
from typing import ClassVar


class Observer(abc.ABC):
    name: ClassVar[str] = ""
    #: engine channels this observer needs
    channels: ClassVar[frozenset] = frozenset()
    #: per-contact reducers (ContactReducer classes) this observer reads with sim.reducer_totals(name)
    reducers: ClassVar[tuple] = ()
    #: period in steps (instances set it)
    every: int = 1000
    #: the step the period counts from: the observer fires when (step - origin) % every == 0. A protocol
    #: stage sets it to its first step (:meth:`restart_windows`), so windows start with the stage
    origin: int = 0

    def due_in(self, step: int) -> int:
        """Steps from ``step`` to the next firing (``every`` when it fires at ``step``)."""
        return self.every - (step - self.origin) % self.every

    def restart_windows(self, sim) -> None:
        """Close the running window at ``sim.step`` and count the next ones from there."""
        if (sim.step - self.origin) % self.every:
            self.observe(sim)
        self.origin = sim.step

    def attach(self, sim) -> None:
        """Called once when the simulation is built (after the initial force evaluation)."""

    @abc.abstractmethod
    def observe(self, sim) -> None:
        """Called every ``every`` steps counted from ``origin`` (and at the first step)."""

    def close(self, sim) -> None:
        """Called by :meth:`Simulation.close` and at the end of a protocol."""

    def state_dict(self) -> dict:
        """Data to store in checkpoints so a resumed run continues the same record."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass
