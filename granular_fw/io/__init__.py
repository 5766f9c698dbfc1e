"""The io layer: one place for what the project writes and reads.

* checkpoints of a scene's full state (:mod:`granular_fw.io.checkpoint`);
* H5MD trajectories and results of a run (the :class:`~granular_fw.observe.h5md.H5MDWriter` observer) and
  of aggregates (:mod:`granular_fw.aggregates.io`), both with the time in ps and a unit on every dataset;
* the one atomic-write helper every writer goes through (:mod:`granular_fw.atomic`).
"""

from ..atomic import atomic_h5, atomic_path, atomic_write_json, atomic_write_text
from .checkpoint import CHECKPOINT_VERSION, read_checkpoint, write_checkpoint

__all__ = ["CHECKPOINT_VERSION", "atomic_h5", "atomic_path", "atomic_write_json", "atomic_write_text",
           "read_checkpoint", "write_checkpoint"]
