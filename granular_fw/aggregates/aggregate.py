"""The ``Aggregate`` container (positions, contacts, per-monomer radii) and the parameter helpers shared by the
BCCA and BPCA generators (seed, lengths, radii, scaling the kernel output to metres).

Separate from bcca.py, which holds the cluster-cluster algorithm; bcca.py re-exports ``Aggregate``.
"""

from __future__ import annotations

import math
from typing import Optional

import attrs
import numpy as np

__all__ = ["Aggregate", "finish_aggregate"]

# --------------------------------------------------------------------------------------------------------------
# Aggregate container
# --------------------------------------------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _positions_converter(x) -> np.ndarray:
    return _readonly(np.asarray(x, dtype=np.float64))


def _contacts_converter(c) -> np.ndarray:
    c = np.asarray(c)
    if c.size == 0:
        c = c.reshape(0, 2)
    return _readonly(c.astype(np.int64))


def _check_positions(inst, attribute, value):
    if value.ndim != 2 or value.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {value.shape}")
    if not np.all(np.isfinite(value)):
        raise ValueError("positions must be finite")


def _check_contacts(inst, attribute, value):
    if value.ndim != 2 or value.shape[1] != 2:
        raise ValueError(f"contacts must have shape (M, 2), got {value.shape}")
    n = inst.positions.shape[0]
    if value.size and (value.min() < 0 or value.max() >= n):
        raise ValueError(f"contacts index out of range [0, {n})")


def _radii_converter(r):
    return None if r is None else _readonly(np.asarray(r, dtype=np.float64))


def _check_radii(inst, attribute, value):
    if value is None:
        return
    n = inst.positions.shape[0]
    if value.shape != (n,):
        raise ValueError(f"radii must have shape (N,) = ({n},), got {value.shape}")
    if not (np.all(np.isfinite(value)) and np.all(value > 0)):
        raise ValueError("radii must be finite lengths > 0 m")


def _positive_length(inst, attribute, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{attribute.name} must be a finite length > 0 m, got {value!r}")


def _length_converter(value) -> float:
    """Accept a float in metres or a string such as '0.1um' (parsed by :func:`lengths.parse_length`)."""
    if isinstance(value, str):
        from .lengths import parse_length

        return parse_length(value)
    return float(value)


@attrs.frozen(eq=False)
class Aggregate:
    """A rigid aggregate of spherical monomers, as built by hit-and-stick.

    Attributes
    ----------
    positions : (N, 3) float64, metres, centred at the centre of mass (masses r_i^3); read-only.
    radius : monomer radius r0 in metres; for unequal monomers the reference (median) radius, the length
        unit of R_g/r0 in the fractal analysis.
    contacts : (M, 2) int64 index pairs at first touch (d = r_i + r_j, delta = 0); M = N - 1 for a BCCA/BPCA
        tree.
    seed : the integer seed of ``numpy.random.default_rng`` that reproduces the aggregate (None if unknown).
    method : "bcca", "bpca" or a free label for imported data.
    material : material name, metadata only.
    radii : (N,) float64 per-monomer radii in metres, or None when every monomer has ``radius``.
    """

    positions: np.ndarray = attrs.field(converter=_positions_converter, validator=_check_positions)
    radius: float = attrs.field(converter=_length_converter, validator=_positive_length)
    contacts: np.ndarray = attrs.field(converter=_contacts_converter, validator=_check_contacts)
    seed: Optional[int] = attrs.field(default=None)
    method: str = attrs.field(default="unknown", converter=str)
    material: Optional[str] = attrs.field(default=None)
    radii: Optional[np.ndarray] = attrs.field(default=None, converter=_radii_converter, validator=_check_radii)

    @property
    def n(self) -> int:
        """Number of monomers N."""
        return int(self.positions.shape[0])

    @property
    def monomer_radii(self) -> np.ndarray:
        """(N,) radius of each monomer in metres (``radii``, or ``radius`` repeated)."""
        return self.radii if self.radii is not None else np.full(self.n, self.radius)

    @property
    def polydisperse(self) -> bool:
        """True when the monomers have unequal radii."""
        return self.radii is not None and bool(np.any(self.radii != self.radii[0]))

    @property
    def hierarchical(self) -> bool:
        """True when aligned blocks of 2**l monomers are the level-l sub-clusters (BCCA order)."""
        n = self.n
        return self.method == "bcca" and n > 0 and (n & (n - 1)) == 0

    def __repr__(self) -> str:
        return (
            f"Aggregate(method={self.method!r}, n={self.n}, radius={self.radius:.4g} m, "
            f"contacts={len(self.contacts)}, seed={self.seed}, material={self.material!r}"
            + (f", radii {self.radii.min():.4g} ... {self.radii.max():.4g} m" if self.radii is not None else "")
            + ")"
        )


def _check_seed(seed) -> int:
    if seed is None:
        # fresh entropy, but recorded, so the aggregate stays reproducible from its .seed
        return int(np.random.SeedSequence().generate_state(1, np.uint32)[0])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    return int(seed)


def _optional_length(value):
    return None if value is None else _length_converter(value)


def _optional_positive_length(inst, attribute, value):
    if value is not None:
        _positive_length(inst, attribute, value)


def _radii_field(r):
    return None if r is None else np.asarray(r, dtype=np.float64)


def _sigma_field(value) -> float:
    from .radii import check_radius_sigma

    return check_radius_sigma(value)


def finish_aggregate(pos, contacts, ref, rel, rad_out, seed, method, material) -> Aggregate:
    """Scale kernel output (units of ``ref``) to metres and centre it on the centre of mass: the plain mean
    for equal spheres (as always), masses r^3 otherwise. Shared by BCCA and BPCA."""
    pos *= ref
    if rel is None:
        pos -= pos.mean(axis=0)
        radii = None
    else:
        radii = rad_out * ref
        w = radii**3
        pos -= (w[:, None] * pos).sum(axis=0) / w.sum()
    return Aggregate(positions=pos, radius=ref, contacts=contacts, seed=seed, method=method, material=material,
                     radii=radii)
