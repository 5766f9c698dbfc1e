"""Sweeps: grids of tensile runs, executed resumably on a process pool or dask, collected and fitted.

``granular-fw sweep GRID.toml`` (``runner.run_sweep``), ``granular-fw collect DIR`` (``collect.collect``),
``granular-fw fit DIR`` (``fits.report``). Grid files: ``grid.load_grid``; see ``docs/sweeps.md``.
"""

from .grid import GridError, expand, load_grid, run_hash, state_hash

__all__ = ["GridError", "expand", "load_grid", "run_hash", "state_hash"]
