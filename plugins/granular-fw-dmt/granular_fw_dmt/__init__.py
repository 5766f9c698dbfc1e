"""granular-fw-dmt: a third-party contact model for granular_fw.

Installing this distribution registers ``dmt_mindlin`` in the ``granular_fw.contact_models`` entry-point
group, so ``granular_fw.Simulation(x, model="dmt_mindlin")`` finds it with no import. The class can also be
passed directly: ``Simulation(x, model=DMTMindlin(friction_coefficient=0.5))``.
"""

from .model import DMTMindlin

__version__ = "0.1.0"
__all__ = ["DMTMindlin"]
