"""granular_fw: a numba-compiled DEM framework for adhesive granular matter."""

from .engine import kernel_cache as _kernel_cache  # noqa: F401  (first: numba function ids, see there)
from .boundary.base import Boundary
from .boundary.periodic import CompressingPeriodic, MovingPeriodic, Open, Periodic
from .contact.base import ContactModel
from .contact.jkr_dt import JKRDominikTielens
from .integrate.base import Integrator
from .integrate.verlet import VelocityVerlet
from .materials import Material, derived, material
from .observe.base import Observer
from .protocol.base import Protocol
from .registry import available, get_class, refresh, register
from .simulation import Simulation

__version__ = "0.1.0"

__all__ = [
    "Boundary", "CompressingPeriodic", "ContactModel", "Integrator", "JKRDominikTielens", "Material",
    "MovingPeriodic", "Observer", "Open", "Periodic", "Protocol", "Simulation", "VelocityVerlet", "available",
    "derived", "get_class", "material", "refresh", "register",
]
