"""Ballistic particle-cluster aggregation (BPCA).

Monomers arrive one at a time on straight lines and stick where they first touch (Meakin 1984; the
"BPCA" of Mukai et al. 1992 and Okuzumi et al. 2009, D close to 3, filling factor about 0.15):

1. start with one monomer;
2. for each new monomer draw an isotropic direction e and an impact parameter b uniform over the disk
   perpendicular to e, centred on the cluster's centre of mass c, of radius b_max = rho + 2 r0, where rho bounds
   the largest monomer distance from c;
3. the monomer moves along x(s) = c + b + s e from s = -inf; it touches monomer p at the smallest root of
   |x(s) - x_p| = 2 r0, i.e. s_p = t_p - sqrt(4 r0^2 - h_p^2) with t_p, h_p the axial and perpendicular
   coordinates of x_p relative to the line; the first touch is the smallest s_p. On a miss, redraw e and b;
4. stick (one new contact at d = 2 r0) and repeat until N monomers.

Unequal monomers (issue 26; radii as in bcca.py): the touching distance of monomers j and i is r_j + r_i,
b_max = rho + r_max + r_i (r_max the largest radius in the cluster so far), and the hash lengths below scale
with the largest radius r_max of all N (cells 2.5 r_max, samples every 2 r_max). With all radii equal every
operation is the equal-sphere one, bit for bit.

Touch search: a 3-D spatial hash (cells of side 2.5 r0, linked lists) of the cluster grown so far. The line is
sampled every 2 r0; each sample visits the 3 x 3 x 3 cells around its own cell, which covers every monomer
within sqrt(2^2 + 1^2) r0 = 2.24 r0 < 2.5 r0 of the sample, hence every monomer within 2 r0 of the line near
that sample (unequal radii: within r_j + r_i <= 2 r_max of the line, sqrt(2^2 + 1^2) r_max < 2.5 r_max). Samples run in the direction of travel and stop once no later sample can beat the best touch,
so a hit costs O(depth / r0), not O(N).
"""

from __future__ import annotations

import math
from typing import Optional

import attrs
import numpy as np
from numba import njit

from .bcca import (
    Aggregate,
    _check_seed,
    _optional_length,
    _optional_positive_length,
    _radii_field,
    _sigma_field,
    finish_aggregate,
    orthonormal_basis,
    random_direction,
    random_impact,
    snap_to_contact,
)

__all__ = ["BPCA", "generate_bpca"]

_CELL = 2.5  # hash cell side in r0 (see module docstring for the coverage argument)
_STEP = 2.0  # sampling step along the trajectory in r0


@njit(cache=True)
def _hash3(ix, iy, iz, mask):
    return ((ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)) & mask


@njit(cache=True)
def _cell_of(x, inv_h):
    return int(math.floor(x * inv_h))


@njit(cache=True)
def _bpca_kernel(n, rng, rad):
    """BPCA of n monomers of radii ``rad`` (units of the median; all 1.0 for equal spheres).
    Returns (positions, contacts, tries)."""
    rmax_all = rad[0]
    for j in range(1, n):
        if rad[j] > rmax_all:
            rmax_all = rad[j]
    step = _STEP * rmax_all
    inv_h = 1.0 / (_CELL * rmax_all)
    pos = np.zeros((n, 3))
    contacts = np.empty((max(n - 1, 0), 2), dtype=np.int64)
    nb = 1
    while nb < 2 * n:
        nb *= 2
    mask = nb - 1
    head = np.full(nb, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    h0 = _hash3(0, 0, 0, mask)
    head[h0] = 0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    rho = 0.0  # upper bound of max |x_i - c|
    rmax = rad[0]  # largest radius in the cluster so far
    e = np.empty(3)
    e1 = np.empty(3)
    e2 = np.empty(3)
    tries = 0
    for i in range(1, n):
        cx = sx / i
        cy = sy / i
        cz = sz / i
        if (i & (i - 1)) == 0:
            # tighten the bound exactly now and then (amortised O(N) in total)
            r2 = 0.0
            for j in range(i):
                d2 = (pos[j, 0] - cx) ** 2 + (pos[j, 1] - cy) ** 2 + (pos[j, 2] - cz) ** 2
                if d2 > r2:
                    r2 = d2
            rho = math.sqrt(r2)
        ri = rad[i]
        sep = rmax + ri  # largest touching distance of the new monomer
        b_max = rho + sep
        while True:
            tries += 1
            random_direction(rng, e)
            orthonormal_basis(e, e1, e2)
            bu, bv = random_impact(rng, b_max)
            p0x = cx + bu * e1[0] + bv * e2[0]
            p0y = cy + bu * e1[1] + bv * e2[1]
            p0z = cz + bu * e1[2] + bv * e2[2]
            best = np.inf
            bp = -1
            # monomers lie within rho of c, so their axial coordinate t is within [-rho, rho]
            tau = -rho - 0.5 * step
            while tau <= rho + 0.5 * step:
                if tau - 0.5 * step - sep > best:
                    break  # every monomer found later has t > best + sep, hence s > best
                qx = p0x + tau * e[0]
                qy = p0y + tau * e[1]
                qz = p0z + tau * e[2]
                ix = _cell_of(qx, inv_h)
                iy = _cell_of(qy, inv_h)
                iz = _cell_of(qz, inv_h)
                for dx in range(-1, 2):
                    for dy in range(-1, 2):
                        for dz in range(-1, 2):
                            j = head[_hash3(ix + dx, iy + dy, iz + dz, mask)]
                            while j >= 0:
                                wx = pos[j, 0] - p0x
                                wy = pos[j, 1] - p0y
                                wz = pos[j, 2] - p0z
                                t = wx * e[0] + wy * e[1] + wz * e[2]
                                h2 = wx * wx + wy * wy + wz * wz - t * t
                                dj = rad[j] + ri
                                sep2 = dj * dj
                                if h2 < sep2:
                                    s = t - math.sqrt(sep2 - h2)
                                    if s < best:
                                        best = s
                                        bp = j
                                j = nxt[j]
                tau += step
            if bp >= 0:
                break
        pos[i, 0] = p0x + best * e[0]
        pos[i, 1] = p0y + best * e[1]
        pos[i, 2] = p0z + best * e[2]
        snap_to_contact(pos, i, i + 1, bp, i, rad[bp] + ri)
        if ri > rmax:
            rmax = ri
        contacts[i - 1, 0] = bp
        contacts[i - 1, 1] = i
        hh = _hash3(_cell_of(pos[i, 0], inv_h), _cell_of(pos[i, 1], inv_h), _cell_of(pos[i, 2], inv_h), mask)
        nxt[i] = head[hh]
        head[hh] = i
        sx += pos[i, 0]
        sy += pos[i, 1]
        sz += pos[i, 2]
        ncx = sx / (i + 1)
        ncy = sy / (i + 1)
        ncz = sz / (i + 1)
        shift = math.sqrt((ncx - cx) ** 2 + (ncy - cy) ** 2 + (ncz - cz) ** 2)
        dnew = math.sqrt((pos[i, 0] - ncx) ** 2 + (pos[i, 1] - ncy) ** 2 + (pos[i, 2] - ncz) ** 2)
        rho = max(rho + shift, dnew)
    return pos, contacts, tries


def _check_n(inst, attribute, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"n must be an integer, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"n must be >= 1, got n={value}")


@attrs.frozen
class BPCA:
    """Parameters of a ballistic particle-cluster aggregate: any ``n >= 1``, radius in m (or "0.1um");
    ``radius_sigma`` and ``radii`` as for :class:`granular_fw.aggregates.BCCA` (monomer i arrives i-th)."""

    n: int = attrs.field(validator=_check_n)
    radius: Optional[float] = attrs.field(converter=_optional_length, validator=_optional_positive_length)
    material: Optional[str] = attrs.field(default=None)
    radius_sigma: float = attrs.field(default=0.0, converter=_sigma_field)
    radii: Optional[np.ndarray] = attrs.field(default=None, converter=_radii_field, eq=False)

    def generate(self, seed: Optional[int]) -> Aggregate:
        from .radii import monomer_radii

        seed = _check_seed(seed)
        rng = np.random.default_rng(seed)
        ref, rel = monomer_radii(int(self.n), self.radius, self.radius_sigma, self.radii, rng)
        rad = np.ones(int(self.n)) if rel is None else np.ascontiguousarray(rel)
        pos, contacts, _ = _bpca_kernel(int(self.n), rng, rad)
        return finish_aggregate(pos, contacts, ref, rel, rad, seed, "bpca", self.material)


def generate_bpca(n: int, radius, seed: Optional[int] = None, material: Optional[str] = None,
                  radius_sigma: float = 0.0, radii=None) -> Aggregate:
    """Ballistic particle-cluster aggregate of ``n`` monomers (contacts[i-1] = (parent, i)); unequal radii as
    :func:`generate_bcca`."""
    return BPCA(n=n, radius=radius, material=material, radius_sigma=radius_sigma, radii=radii).generate(seed)
