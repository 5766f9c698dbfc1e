"""What acts on a scene's :class:`~granular_fw.state.State`, as HOOMD's ``Operations``.

* ``model`` -- the contact law: the pair forces and torques, the history it keeps, its energy channels;
* ``integrator`` -- the two half-kicks and the drift of velocity Verlet (or a plugin's scheme);
* ``boundary`` -- space: the box and its motion, wrapping with the velocity remap, the minimum image;
* ``observers`` -- read-only: they fire on their own step grids, declare the engine channels they read
  (``virial``, ``ledger``) and keep their own windows of the running totals.

* ``stages`` -- protocol stages (``granular_fw.protocol.stages``: Compress, Relax, Stretch), as HOOMD's
  updaters: between chunks of steps they set the boundary's motion and decide when they end;
  ``run_stages`` lists them here with ``stage_index``, the one running.

The compiled step is built from the first three (``engine.builder.build_advance``); observers and
stages run in Python between chunks.
"""

from __future__ import annotations

import attrs


@attrs.define(eq=False)
class Operations:
    model: object
    integrator: object
    boundary: object
    observers: list = attrs.Factory(list)
    stages: list = attrs.Factory(list)
    stage_index: int | None = None


__all__ = ["Operations"]
