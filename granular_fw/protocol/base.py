"""Protocol stages, chained inside one Simulation (HOOMD-style operations, no global phase).

A stage sets the boundary motion at ``start``, says at each decision point whether it is ``done``,
and reports its results. Decisions are taken only at multiples of ``grid`` steps, so a run that is
checkpointed, killed and resumed takes exactly the same decisions: restarts are bitwise.
"""

from __future__ import annotations

import abc
from typing import ClassVar


class Protocol(abc.ABC):
    name: ClassVar[str] = ""
    #: decision grid in steps
    grid: int = 100

    def start(self, sim, context: dict) -> None:
        """Called once when the stage begins (not again on resume)."""

    def update(self, sim, context: dict) -> None:
        """Called at every grid step before ``done`` (e.g. to adapt the boundary rate)."""

    @abc.abstractmethod
    def done(self, sim, context: dict) -> bool:
        """Whether the stage is finished (evaluated at grid steps only)."""

    def finish(self, sim, context: dict) -> None:
        """Called once when the stage ends."""

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass
