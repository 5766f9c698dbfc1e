"""Hierarchical ballistic cluster-cluster aggregation (BCCA) and the ``Aggregate`` container.

Algorithm (model_spec E, after Mukai et al. 1992 and Okuzumi et al. 2009; REF ``SimLib::hitAndStick``):

1. start from N = 2**k free monomers of radius r0 (or of radii r_i: log-normal or from a file, below);
2. at level l, pair the 2**(k-l) clusters of 2**l monomers at random;
3. rotate each cluster of a pair by an independent uniform random rotation about its centre of mass;
4. draw an isotropic direction e and an impact parameter b uniform over the disk perpendicular to e of
   radius b_max = rho1 + rho2 + 2 r0 (rho_k = largest monomer distance from cluster k's centre of mass);
   unequal radii: b_max = rho1 + rho2 + r_max,1 + r_max,2 (r_max,k the largest radius in cluster k), which
   bounds |b_perp| <= |x_p,perp| + |x_q,perp| + r_p + r_q of every touching pair;
   cluster 2 starts at c1 + b - D e with D large;
5. move cluster 2 along +e until the first monomer pair touches: for every pair (p in 1, q in 2),
   w = x_q - x_p, the travel s solves |w + s e| = r_p + r_q (= 2 r0 for equal spheres), smallest root
   ``s = -(w.e) - sqrt((r_p + r_q)^2 - h^2)``, h^2 = |w|^2 - (w.e)^2; the travel is the minimum over
   pairs, so no pair ever overlaps (every other pair is still at d >= r_i + r_j).
   If no pair can touch (h >= r_p + r_q for all pairs), redraw e and b;
6. stick rigidly: exactly one new contact, at d = r_p + r_q; re-centre on the centre of mass (masses r_i^3).

The touch search works in the frame (t, u, v) = (x.e, x.e1, x.e2). Only pairs whose projections onto the
plane perpendicular to e are closer than 2 r0 can touch, so cluster 1's projections go into a 2-D spatial
hash with cells of side 2 r0 (r_max,1 + r_max,2 for unequal radii) and each monomer of cluster 2 visits the 3 x 3 cells around its own
projection: O(n1 + n2) per try instead of O(n1 n2). The distance D drops out (only s - D is needed).

Monomer order encodes the hierarchy: every aligned block ``[j 2**l, (j+1) 2**l)`` of the final
``positions`` is one level-l sub-cluster (a BCCA of 2**l monomers in its own right). The contacts are stored in
formation order, level by level: contacts ``[N - N/2**l, N - N/2**(l+1))`` were made at level l.

Everything random comes from ``Generator.random()`` (uniform doubles), which numba and numpy draw
identically from the same bit generator, so an aggregate is a pure function of its seed, with or without JIT.

Polydisperse monomers (issue 26): ``radius_sigma > 0`` draws r_i = r_med exp(sigma z_i) from the seed's
generator (numpy ``standard_normal``, before any aggregation draw), ``radii_file`` reads them (radii.py).
The kernel works in units of the median radius; with all radii equal every operation is the one of the
monodisperse algorithm, and sigma = 0 draws nothing, so monodisperse aggregates are bit for bit those of before.
"""

from __future__ import annotations

import math
from typing import Optional

import attrs
import numpy as np
from numba import njit

# the container and the parameter helpers live in aggregate.py (re-exported here: Aggregate, the helpers bpca.py
# and older callers import from this module)
from .aggregate import (  # noqa: F401
    Aggregate,
    _check_seed,
    _length_converter,
    _optional_length,
    _optional_positive_length,
    _positive_length,
    _radii_field,
    _sigma_field,
    finish_aggregate,
)

# the hit-and-stick geometry kernels live in geometry.py; imported here for the merge loop and for bpca.py
from .geometry import (
    orthonormal_basis,
    random_direction,
    random_impact,
    random_rotation,
    snap_to_contact,
)

__all__ = ["Aggregate", "BCCA", "generate_bcca"]


# --------------------------------------------------------------------------------------------------------------
# BCCA kernels (radii in units of the median radius inside; the caller scales to metres)
# --------------------------------------------------------------------------------------------------------------


@njit(cache=True)
def _hash2(ix, iy, mask):
    # large odd multipliers (Teschner et al. 2003 spatial hashing); collisions only add candidates
    return ((ix * 73856093) ^ (iy * 19349663)) & mask


@njit(cache=True)
def _rotate_block(pos, start, stop, rot):
    for i in range(start, stop):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        pos[i, 0] = rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z
        pos[i, 1] = rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z
        pos[i, 2] = rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z


@njit(cache=True)
def _max_radius(pos, start, stop):
    r2 = 0.0
    for i in range(start, stop):
        d2 = pos[i, 0] ** 2 + pos[i, 1] ** 2 + pos[i, 2] ** 2
        if d2 > r2:
            r2 = d2
    return math.sqrt(r2)


@njit(cache=True)
def _max_of(v, start, stop):
    out = v[start]
    for i in range(start + 1, stop):
        if v[i] > out:
            out = v[i]
    return out


@njit(cache=True)
def _touch_travel(pos, rad, a, m, e, e1, e2, bu, bv, sep, tp, up, vp, cell_start, fill, cell_items, mask):
    """First-touch travel of block [a+m, a+2m) moving along +e past block [a, a+m).

    Returns (sigma, p, q) with sigma = s - D the travel relative to the start plane (inf on a miss).
    The 2-D hash of block 1's projections is built here in the (e1, e2) plane, cell side = sep, the largest
    touching distance r_p + r_q between the blocks (2 r0 for equal spheres); ``rad`` holds each slot's radius.
    """
    nb = mask + 1
    inv_h = 1.0 / sep
    # projections of cluster 1
    for i in range(m):
        x = pos[a + i, 0]
        y = pos[a + i, 1]
        z = pos[a + i, 2]
        tp[i] = x * e[0] + y * e[1] + z * e[2]
        up[i] = x * e1[0] + y * e1[1] + z * e1[2]
        vp[i] = x * e2[0] + y * e2[1] + z * e2[2]
    # counting sort into hash buckets (CSR)
    for k in range(nb + 1):
        cell_start[k] = 0
    for i in range(m):
        h = _hash2(int(math.floor(up[i] * inv_h)), int(math.floor(vp[i] * inv_h)), mask)
        cell_start[h + 1] += 1
    for k in range(nb):
        cell_start[k + 1] += cell_start[k]
    for k in range(nb):
        fill[k] = cell_start[k]
    for i in range(m):
        h = _hash2(int(math.floor(up[i] * inv_h)), int(math.floor(vp[i] * inv_h)), mask)
        cell_items[fill[h]] = i
        fill[h] += 1

    best = np.inf
    bp = -1
    bq = -1
    b0 = a + m
    for j in range(m):
        x = pos[b0 + j, 0]
        y = pos[b0 + j, 1]
        z = pos[b0 + j, 2]
        tq = x * e[0] + y * e[1] + z * e[2]
        rq = rad[b0 + j]
        uq = x * e1[0] + y * e1[1] + z * e1[2] + bu
        vq = x * e2[0] + y * e2[1] + z * e2[2] + bv
        cx = int(math.floor(uq * inv_h))
        cy = int(math.floor(vq * inv_h))
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                h = _hash2(cx + dx, cy + dy, mask)
                for kk in range(cell_start[h], cell_start[h + 1]):
                    i = cell_items[kk]
                    du = uq - up[i]
                    dv = vq - vp[i]
                    h2 = du * du + dv * dv
                    dij = rad[a + i] + rq
                    sep2 = dij * dij
                    if h2 < sep2:
                        # w.e = (tq - D) - tp; s = -(w.e) - sqrt((r_p + r_q)^2 - h^2); sigma = s - D
                        sig = tp[i] - tq - math.sqrt(sep2 - h2)
                        if sig < best:
                            best = sig
                            bp = a + i
                            bq = b0 + j
    return best, bp, bq


@njit(cache=True)
def _bcca_kernel(k, rng, radii):
    """Hierarchical BCCA of 2**k monomers of radii ``radii`` (units of the median; all 1.0 for equal spheres).

    Returns (positions, contacts, tries, slot radii). With all radii 1.0 each floating-point operation is
    the one of the equal-sphere algorithm (sep = 1 + 1, weights 1), so the positions are bit for bit the same.
    """
    n = 1 << k
    pos = np.zeros((n, 3))
    rad = radii.copy()
    rbuf = np.empty(n)
    buf = np.empty((n, 3))
    label = np.arange(n)
    lbuf = np.empty(n, dtype=np.int64)
    contacts = np.empty((max(n - 1, 0), 2), dtype=np.int64)
    half = max(n // 2, 1)
    tp = np.empty(half)
    up = np.empty(half)
    vp = np.empty(half)
    cell_items = np.empty(half, dtype=np.int64)
    cell_start = np.empty(2 * half + 2, dtype=np.int64)
    fill = np.empty(2 * half + 1, dtype=np.int64)
    rot = np.empty((3, 3))
    e = np.empty(3)
    e1 = np.empty(3)
    e2 = np.empty(3)
    nc = 0
    tries = 0
    for level in range(k):
        m = 1 << level
        ncl = n >> level
        # random pairing = random order of the blocks, then neighbours (2c, 2c+1) pair up
        order = np.arange(ncl)
        for i in range(ncl - 1, 0, -1):
            j = int(rng.random() * (i + 1))
            t = order[i]
            order[i] = order[j]
            order[j] = t
        for c in range(ncl):
            src = order[c] * m
            dst = c * m
            for i in range(m):
                buf[dst + i, 0] = pos[src + i, 0]
                buf[dst + i, 1] = pos[src + i, 1]
                buf[dst + i, 2] = pos[src + i, 2]
                lbuf[dst + i] = label[src + i]
                rbuf[dst + i] = rad[src + i]
        pos, buf = buf, pos
        label, lbuf = lbuf, label
        rad, rbuf = rbuf, rad
        # hash table size: a power of two >= 2m keeps buckets short
        nb = 1
        while nb < 2 * m:
            nb *= 2
        mask = nb - 1
        for c in range(ncl // 2):
            a = 2 * c * m
            random_rotation(rng, rot)
            _rotate_block(pos, a, a + m, rot)
            random_rotation(rng, rot)
            _rotate_block(pos, a + m, a + 2 * m, rot)
            # largest touching distance between the two clusters: the hash cell side and the b_max margin
            sep = _max_of(rad, a, a + m) + _max_of(rad, a + m, a + 2 * m)
            b_max = _max_radius(pos, a, a + m) + _max_radius(pos, a + m, a + 2 * m) + sep
            while True:
                tries += 1
                random_direction(rng, e)
                orthonormal_basis(e, e1, e2)
                bu, bv = random_impact(rng, b_max)
                sig, p, q = _touch_travel(
                    pos, rad, a, m, e, e1, e2, bu, bv, sep, tp, up, vp, cell_start, fill, cell_items, mask
                )
                if p >= 0:
                    break
            # place cluster 2: centre at c1 + b + sigma e (c1 = origin)
            s0 = bu * e1[0] + bv * e2[0] + sig * e[0]
            s1 = bu * e1[1] + bv * e2[1] + sig * e[1]
            s2 = bu * e1[2] + bv * e2[2] + sig * e[2]
            for i in range(a + m, a + 2 * m):
                pos[i, 0] += s0
                pos[i, 1] += s1
                pos[i, 2] += s2
            snap_to_contact(pos, a + m, a + 2 * m, p, q, rad[p] + rad[q])
            contacts[nc, 0] = label[p]
            contacts[nc, 1] = label[q]
            nc += 1
            # re-centre the merged cluster on its centre of mass, masses r^3 (rotations are about the c.o.m.)
            cx = 0.0
            cy = 0.0
            cz = 0.0
            wsum = 0.0
            for i in range(a, a + 2 * m):
                w = rad[i] * rad[i] * rad[i]
                cx += w * pos[i, 0]
                cy += w * pos[i, 1]
                cz += w * pos[i, 2]
                wsum += w
            inv = 1.0 / wsum
            cx *= inv
            cy *= inv
            cz *= inv
            for i in range(a, a + 2 * m):
                pos[i, 0] -= cx
                pos[i, 1] -= cy
                pos[i, 2] -= cz
    # contacts were recorded by monomer label; translate to final slots
    slot = np.empty(n, dtype=np.int64)
    for i in range(n):
        slot[label[i]] = i
    for c in range(nc):
        i = slot[contacts[c, 0]]
        j = slot[contacts[c, 1]]
        contacts[c, 0] = min(i, j)
        contacts[c, 1] = max(i, j)
    return pos, contacts, tries, rad


# --------------------------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------------------------


def _check_power_of_two(inst, attribute, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"n must be an integer, got {type(value).__name__}")
    if value < 2 or (int(value) & (int(value) - 1)) != 0:
        raise ValueError(
            f"n must be a power of two, n = 2**k with k >= 1 (2, 4, ..., 1024, 4096, 16384, 65536, ...); "
            f"got n={value}. Hierarchical BCCA pairs equal clusters at every level; use generate_bpca for other N."
        )


@attrs.frozen
class BCCA:
    """Parameters of a hierarchical BCCA (model_spec E).

    Parameters
    ----------
    n : number of monomers, a power of two 2**k (k >= 1).
    radius : monomer radius r0 in metres (float) or a length string such as "0.1um"; with unequal monomers the
        median radius (None with ``radii``: their median).
    material : material name, carried as metadata.
    radius_sigma : sigma of ln r of log-normal monomer radii (0 = equal spheres, the default), drawn from the
        seed's generator.
    radii : (n,) monomer radii in metres (e.g. ``radii.read_radii_file``) instead of a log-normal; monomer i
        of the input is the i-th free monomer (the random pairing mixes them).
    """

    n: int = attrs.field(validator=_check_power_of_two)
    radius: Optional[float] = attrs.field(converter=_optional_length, validator=_optional_positive_length)
    material: Optional[str] = attrs.field(default=None)
    radius_sigma: float = attrs.field(default=0.0, converter=_sigma_field)
    radii: Optional[np.ndarray] = attrs.field(default=None, converter=_radii_field, eq=False)

    def generate(self, seed: Optional[int]) -> Aggregate:
        """Build one aggregate from ``numpy.random.default_rng(seed)`` (radii drawn first, then the merges)."""
        from .radii import monomer_radii

        seed = _check_seed(seed)
        rng = np.random.default_rng(seed)
        ref, rel = monomer_radii(int(self.n), self.radius, self.radius_sigma, self.radii, rng)
        k = int(self.n).bit_length() - 1
        pos, contacts, _, rad = _bcca_kernel(k, rng, np.ones(int(self.n)) if rel is None else rel)
        return finish_aggregate(pos, contacts, ref, rel, rad, seed, "bcca", self.material)


def generate_bcca(n: int, radius, seed: Optional[int] = None, material: Optional[str] = None,
                  radius_sigma: float = 0.0, radii=None) -> Aggregate:
    """Hierarchical BCCA of ``n = 2**k`` monomers of radius ``radius`` (m, or e.g. "0.1um").

    ``radius_sigma > 0``: log-normal radii of median ``radius``; ``radii``: given radii (m). Same seed, same
    aggregate (bit for bit). See the module docstring for the algorithm and the ordering of monomers and
    contacts (aligned blocks of 2**l monomers are the level-l sub-clusters).
    """
    return BCCA(n=n, radius=radius, material=material, radius_sigma=radius_sigma, radii=radii).generate(seed)

