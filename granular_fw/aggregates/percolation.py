"""Percolation of a periodic contact network by image shifts (model_spec F.6): the minimum-image shift of
each bond, a BFS over the bond graph that gives every monomer an image offset and finds the axes the network
wraps around, and the positions unwrapped along the bonds.

Separate from analysis.py, which measures the structure of an aggregate (R_g, D, N(r < r_in), coordination):
this is about a contact network in a periodic box. analysis.py re-exports every name here.
"""

from __future__ import annotations

from typing import Iterable, Optional, Sequence, Tuple, Union

import numpy as np
from numba import njit

__all__ = [
    "minimum_image_shifts",
    "network_images",
    "spanning_axes",
    "percolates",
    "unwrap_positions",
]

ArrayLike = Union[np.ndarray, Sequence]


# shared with analysis.neighbour_counts (periodic images of a box)
def _box_array(box_lengths) -> np.ndarray:
    box = np.asarray(box_lengths, dtype=np.float64).reshape(3)
    if np.any(~(box > 0)):
        raise ValueError(f"box_lengths must be > 0 (np.inf for an open axis), got {box}")
    return box


# --------------------------------------------------------------------------------------------------------------
# Percolation of a periodic contact network (model_spec F.6)
# --------------------------------------------------------------------------------------------------------------


def minimum_image_shifts(positions: ArrayLike, pairs: ArrayLike, box_lengths: ArrayLike) -> np.ndarray:
    """Integer image shift of each bond (i, j): the s in Z^3 that makes x_j + s L - x_i the minimum image.

    Convention as ``ContactState.shift``: the shift is the image of j seen from i. Open axes (L = inf) get 0.
    """
    x = np.asarray(positions, dtype=np.float64)
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    box = _box_array(box_lengths)
    d = x[p[:, 1]] - x[p[:, 0]]
    with np.errstate(invalid="ignore"):
        s = -np.rint(d / box)
    s[:, ~np.isfinite(box)] = 0
    return s.astype(np.int64)


@njit(cache=True)
def _network_images(n, pi, pj, shift):
    """BFS over the bond graph assigning each node an image offset (unwrapped = x + img L).

    Bond (i, j, s) asks img_j = img_i + s. A bond that meets an already placed node with
    img_i + s - img_j != 0 closes a cycle that winds around the box: the network spans those axes.
    """
    m = len(pi)
    deg = np.zeros(n + 1, dtype=np.int64)
    for c in range(m):
        deg[pi[c] + 1] += 1
        deg[pj[c] + 1] += 1
    for i in range(n):
        deg[i + 1] += deg[i]
    nbr = np.empty(2 * m, dtype=np.int64)
    sgn = np.empty(2 * m, dtype=np.int64)
    bond = np.empty(2 * m, dtype=np.int64)
    fill = deg[:n].copy()
    for c in range(m):
        i = pi[c]
        j = pj[c]
        nbr[fill[i]] = j
        sgn[fill[i]] = 1
        bond[fill[i]] = c
        fill[i] += 1
        nbr[fill[j]] = i
        sgn[fill[j]] = -1
        bond[fill[j]] = c
        fill[j] += 1
    img = np.zeros((n, 3), dtype=np.int64)
    seen = np.zeros(n, dtype=np.bool_)
    span = np.zeros(3, dtype=np.bool_)
    queue = np.empty(n, dtype=np.int64)
    for root in range(n):
        if seen[root]:
            continue
        seen[root] = True
        head = 0
        tail = 0
        queue[tail] = root
        tail += 1
        while head < tail:
            u = queue[head]
            head += 1
            for k in range(deg[u], deg[u + 1]):
                v = nbr[k]
                c = bond[k]
                if not seen[v]:
                    seen[v] = True
                    for a in range(3):
                        img[v, a] = img[u, a] + sgn[k] * shift[c, a]
                    queue[tail] = v
                    tail += 1
                else:
                    for a in range(3):
                        if img[u, a] + sgn[k] * shift[c, a] - img[v, a] != 0:
                            span[a] = True
    return img, span


def network_images(n: int, pairs: ArrayLike, shifts: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """(images (n, 3) int64, spans (3,) bool) of the bond network with explicit integer shifts (M, 3)."""
    p = np.ascontiguousarray(np.asarray(pairs, dtype=np.int64).reshape(-1, 2))
    s = np.ascontiguousarray(np.asarray(shifts, dtype=np.int64).reshape(-1, 3))
    if len(s) != len(p):
        raise ValueError(f"need one shift per bond: {len(p)} bonds, {len(s)} shifts")
    if p.size and (p.min() < 0 or p.max() >= n):
        raise ValueError(f"bond index out of range [0, {n})")
    return _network_images(int(n), np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), s)


def spanning_axes(
    positions: ArrayLike, contacts: ArrayLike, box_lengths: ArrayLike, shifts: Optional[ArrayLike] = None
) -> Tuple[bool, bool, bool]:
    """Per axis, whether the periodic contact network spans the box (wraps around it).

    Each bond (i, j) carries an integer image shift s (``shifts``, or the minimum image from ``positions``).
    A BFS assigns unwrapped positions; a bond that closes a cycle with a non-zero net image shift along an axis
    means an infinite connected path along that axis (model_spec F.6). An isolated cluster spans nothing; a
    periodic chain along x spans x only. Open axes (L = inf) never span.
    """
    x = np.asarray(positions, dtype=np.float64)
    if shifts is None:
        shifts = minimum_image_shifts(x, contacts, box_lengths)
    _, span = network_images(len(x), contacts, shifts)
    return bool(span[0]), bool(span[1]), bool(span[2])


def percolates(
    positions: ArrayLike,
    pairs: ArrayLike,
    box_lengths: ArrayLike,
    axes: Iterable[int] = (0, 1, 2),
    shifts: Optional[ArrayLike] = None,
) -> bool:
    """True when the contact network spans the periodic box along every axis in ``axes`` (default all three;
    stretching along x needs at least ``axes=(0,)``). See :func:`spanning_axes`."""
    span = spanning_axes(positions, pairs, box_lengths, shifts)
    return all(span[a] for a in axes)


def unwrap_positions(
    positions: ArrayLike, pairs: ArrayLike, box_lengths: ArrayLike, shifts: Optional[ArrayLike] = None
) -> np.ndarray:
    """Positions made continuous along the bonds (x + img L from the BFS), e.g. to draw a wrapped cluster."""
    x = np.asarray(positions, dtype=np.float64)
    box = _box_array(box_lengths)
    if shifts is None:
        shifts = minimum_image_shifts(x, pairs, box)
    img, _ = network_images(len(x), pairs, shifts)
    return x + img * np.where(np.isfinite(box), box, 0.0)
