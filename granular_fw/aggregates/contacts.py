"""Geometric contacts: the pairs whose centres lie within touching distance, r_i + r_j (2 r0 for equal
monomers) plus a tolerance, minimum image in a periodic box. For files that store no contact list and for the
coordination of unequal monomers (issue 26). io.py and analysis.py re-export these names.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Union

import numpy as np

__all__ = ["geometric_contacts", "contact_pairs"]

ArrayLike = Union[np.ndarray, Sequence]


def geometric_contacts(positions, radius: float, box_lengths=None, reach: Optional[float] = None,
                       radii=None) -> np.ndarray:
    """(M, 2) pairs i < j whose centres lie within ``reach`` (default 2 r0 (1 + 1e-6)), minimum image in a
    periodic box (``box_lengths`` (3,), inf = open axis). For files that store no contact list.

    With per-particle ``radii`` (N,) the contact test is d_ij <= r_i + r_j + (reach - 2 r0): the same
    tolerance beyond touching as for equal spheres of ``radius``."""
    if radii is not None:
        return _geometric_contacts_radii(positions, radius, box_lengths, reach, radii)
    from scipy.spatial import cKDTree

    x = np.asarray(positions, dtype=np.float64)
    reach = 2.0 * radius * (1.0 + 1e-6) if reach is None else float(reach)
    if box_lengths is None:
        tree = cKDTree(x)
    else:
        box = np.asarray(box_lengths, dtype=np.float64)
        per = np.isfinite(box) & (box > 2 * reach)
        lo = x.min(axis=0)
        span = x.max(axis=0) - lo
        size = np.where(per, box, span + 4.0 * reach + 1.0 * radius)
        xs = np.where(per, np.mod(x + 0.5 * np.where(per, box, 0.0), np.where(per, box, 1.0)), x - lo + reach)
        xs = np.minimum(xs, np.nextafter(size, 0.0))
        tree = cKDTree(xs, boxsize=size)
    pairs = tree.query_pairs(reach, output_type="ndarray")
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def _geometric_contacts_radii(positions, radius, box_lengths, reach, radii) -> np.ndarray:
    r = np.asarray(radii, dtype=np.float64).ravel()
    tol = 2.0 * radius * 1e-6 if reach is None else float(reach) - 2.0 * radius
    cand = geometric_contacts(positions, float(r.max()), box_lengths, 2.0 * float(r.max()) + tol)
    if len(cand) == 0:
        return cand
    x = np.asarray(positions, dtype=np.float64)
    d = x[cand[:, 1]] - x[cand[:, 0]]
    if box_lengths is not None:
        box = np.asarray(box_lengths, dtype=np.float64)
        per = np.isfinite(box)
        d[:, per] -= box[per] * np.rint(d[:, per] / box[per])
    keep = np.linalg.norm(d, axis=1) <= r[cand[:, 0]] + r[cand[:, 1]] + tol
    return cand[keep]


def contact_pairs(
    positions: ArrayLike, radii: ArrayLike, box_lengths: Optional[ArrayLike] = None, tolerance: float = 0.0
) -> np.ndarray:
    """(M, 2) pairs i < j in contact: centre distance d_ij <= r_i + r_j + ``tolerance`` (m), minimum image
    in a periodic box (``box_lengths`` (3,), inf = open axis). Feed to :func:`coordination_numbers`."""
    r = np.asarray(radii, dtype=np.float64).ravel()
    x = np.asarray(positions, dtype=np.float64)
    if r.shape != (len(x),) or not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise ValueError(f"radii must be N = {len(x)} finite lengths > 0, got shape {r.shape}")
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite length >= 0 m, got {tolerance!r}")
    r_ref = float(r.max())
    return geometric_contacts(x, r_ref, box_lengths, 2.0 * r_ref + tolerance, radii=r)
