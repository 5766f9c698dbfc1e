"""Shipped contact-law parts (see ``granular_fw.contact.compose`` and docs/write_a_contact_law.md)."""

from .damping import Eq5Damping, ViscousDamping
from .dt import DTRolling, DTSliding, DTTwisting
from .jkr import JKRNormal

__all__ = ["DTRolling", "DTSliding", "DTTwisting", "Eq5Damping", "JKRNormal", "ViscousDamping"]
