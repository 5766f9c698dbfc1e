"""Initial aggregates (BCCA, BPCA) and their structure analysis. See docs/aggregates.md."""

from .bcca import BCCA, Aggregate, generate_bcca
from .bpca import BPCA, generate_bpca

__all__ = ["Aggregate", "BCCA", "BPCA", "generate_bcca", "generate_bpca"]
