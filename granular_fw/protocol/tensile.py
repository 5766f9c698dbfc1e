"""The tensile-strength pipeline of T19 (``granular-fw tensile``), under its historical import path.

The code lives in four modules: ``config`` (:class:`TensileConfig`), ``pipeline`` (``run_tensile``,
``run_compress``, compressed states, checkpoints and resume), ``analysis`` (the peak, merged windows, the
results dictionary) and ``plots``. Every public name is re-exported here, so
``from granular_fw.protocol.tensile import TensileConfig, run_tensile`` keeps working.
"""

from __future__ import annotations

from .analysis import coarsen_windows, results, stretch_series
from .config import TensileConfig, contact_model_class
from .pipeline import read_state_info, run_compress, run_tensile, state_path, write_state
from .plots import plot_compression, plot_results

__all__ = ["TensileConfig", "coarsen_windows", "contact_model_class", "plot_compression", "plot_results",
           "read_state_info", "results", "run_compress", "run_tensile", "state_path", "stretch_series",
           "write_state"]
