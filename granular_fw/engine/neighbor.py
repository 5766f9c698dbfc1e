"""O(N) cell-list neighbour search with the periodic minimum image, and the persistent pair list.

The pair list holds every pair (i < j) closer than the cutoff ``rc = interaction_range + skin``,
sorted by (i, j). Contacts are pairs whose ``touching`` flag is set; their history rows travel with
them when the list is rebuilt (``transfer``), so a stretched contact between 2r0 and 2r0 + delta_c
keeps its pointers and twist. Occupied cells are found by binary search in the sorted cell keys, so
memory is O(N) even for an open, sparse aggregate.

Box layout (float64 array, shared with the boundaries): ``box[0:3]`` edge lengths L, ``box[3:6]``
1/L (0 for an open axis, whose L is a huge finite number), ``box[6:9]`` dL/dt used by this step.
"""

import functools
import types

import numpy as np
from numba import njit, prange

OPEN_LENGTH = 1e300


@njit(inline="always")
def minimum_image(d, L, invL):
    """d - L round(d/L); returns (d_min, image shift m). invL = 0 on open axes gives m = 0."""
    m = np.floor(d * invL + 0.5)
    return d - m * L, m


@njit
def _cell_grid(x, box, rc):
    n = x.shape[0]
    origin = np.empty(3)
    size = np.empty(3)
    ncell = np.empty(3, dtype=np.int64)
    for a in range(3):
        if box[3 + a] > 0.0:
            nc = int(box[a] / rc)
            if nc < 1:
                nc = 1
            ncell[a] = nc
            size[a] = box[a] / nc
            origin[a] = -0.5 * box[a]
        else:
            lo = x[0, a]
            hi = x[0, a]
            for i in range(1, n):
                lo = min(lo, x[i, a])
                hi = max(hi, x[i, a])
            ncell[a] = int((hi - lo) / rc) + 1
            size[a] = rc
            origin[a] = lo
    cells = np.empty((n, 3), dtype=np.int64)
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        for a in range(3):
            c = int(np.floor((x[i, a] - origin[a]) / size[a]))
            if c < 0:
                c = 0 if box[3 + a] == 0.0 else (c % ncell[a])
            if c >= ncell[a]:
                c = ncell[a] - 1 if box[3 + a] == 0.0 else (c % ncell[a])
            cells[i, a] = c
        keys[i] = cells[i, 0] + ncell[0] * (cells[i, 1] + ncell[1] * cells[i, 2])
    order = np.argsort(keys, kind="mergesort")
    skeys = keys[order]
    # unique occupied cells
    nu = 0
    for s in range(n):
        if s == 0 or skeys[s] != skeys[s - 1]:
            nu += 1
    ukeys = np.empty(nu, dtype=np.int64)
    ustart = np.empty(nu + 1, dtype=np.int64)
    u = 0
    for s in range(n):
        if s == 0 or skeys[s] != skeys[s - 1]:
            ukeys[u] = skeys[s]
            ustart[u] = s
            u += 1
    ustart[nu] = n
    # dense table of cell starts when the grid is not much larger than N (compressed periodic boxes):
    # a direct lookup instead of a binary search per neighbour cell
    total = ncell[0] * ncell[1] * ncell[2]
    if total <= 8 * n + 64:
        dense = np.zeros(total + 1, dtype=np.int64)
        for s in range(n):
            dense[skeys[s] + 1] += 1
        for q in range(total):
            dense[q + 1] += dense[q]
    else:
        dense = np.zeros(0, dtype=np.int64)
    return ncell, cells, order, ukeys, ustart, dense


@njit(inline="always")
def _offsets(nc, periodic):
    # unique neighbour-cell offsets along one axis (no double visit when a periodic axis has < 3 cells)
    if periodic and nc == 1:
        return 0, 0
    if periodic and nc == 2:
        return 0, 1
    return -1, 1


def _scan_impl(x, box, rc, ncell, cells, order, ukeys, ustart, dense, count, start, out_j, fill):
    n = x.shape[0]
    rc2 = rc * rc
    lo0, hi0 = _offsets(ncell[0], box[3] > 0.0)
    lo1, hi1 = _offsets(ncell[1], box[4] > 0.0)
    lo2, hi2 = _offsets(ncell[2], box[5] > 0.0)
    for i in prange(n):
        c = 0
        base = start[i] if fill else 0
        for oz in range(lo2, hi2 + 1):
            cz = cells[i, 2] + oz
            if box[5] > 0.0:
                cz %= ncell[2]
            elif cz < 0 or cz >= ncell[2]:
                continue
            for oy in range(lo1, hi1 + 1):
                cy = cells[i, 1] + oy
                if box[4] > 0.0:
                    cy %= ncell[1]
                elif cy < 0 or cy >= ncell[1]:
                    continue
                for ox in range(lo0, hi0 + 1):
                    cx = cells[i, 0] + ox
                    if box[3] > 0.0:
                        cx %= ncell[0]
                    elif cx < 0 or cx >= ncell[0]:
                        continue
                    key = cx + ncell[0] * (cy + ncell[1] * cz)
                    if dense.shape[0] > 0:
                        s0 = dense[key]
                        s1 = dense[key + 1]
                    else:
                        u = np.searchsorted(ukeys, key)
                        if u >= ukeys.shape[0] or ukeys[u] != key:
                            continue
                        s0 = ustart[u]
                        s1 = ustart[u + 1]
                    for s in range(s0, s1):
                        j = order[s]
                        if j <= i:
                            continue
                        r2 = 0.0
                        for a in range(3):
                            d, m = minimum_image(x[i, a] - x[j, a], box[a], box[3 + a])
                            r2 += d * d
                        if r2 < rc2:
                            if fill:
                                out_j[base + c] = j
                            c += 1
        if fill:
            # insertion sort of this particle's partners: the list is sorted by (i, j)
            for a in range(base + 1, base + c):
                v = out_j[a]
                b = a - 1
                while b >= base and out_j[b] > v:
                    out_j[b + 1] = out_j[b]
                    b -= 1
                out_j[b + 1] = v
        else:
            count[i] = c


def _build_pairs_impl(x, box, rc):
    """All pairs i < j with minimum-image distance < rc, sorted by (i, j).

    Returns (pi, pj, start) with start[i]:start[i+1] the rows whose first index is i.
    """
    n = x.shape[0]
    for i in range(n):
        for a in range(3):
            if not np.isfinite(x[i, a]):
                raise ValueError("positions must be finite to build the neighbour list")
    for a in range(3):
        if box[3 + a] > 0.0 and box[a] <= 2.0 * rc:
            raise ValueError("periodic box edge must exceed twice the neighbour cutoff")
    ncell, cells, order, ukeys, ustart, dense = _cell_grid(x, box, rc)
    count = np.zeros(n, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int32)
    _scan(x, box, rc, ncell, cells, order, ukeys, ustart, dense, count, start, dummy, False)
    for i in range(n):
        start[i + 1] = start[i] + count[i]
    npair = start[n]
    pj = np.empty(npair, dtype=np.int32)
    _scan(x, box, rc, ncell, cells, order, ukeys, ustart, dense, count, start, pj, True)
    pi = np.empty(npair, dtype=np.int32)
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            pi[k] = i
    return pi, pj, start


def _transfer_impl(pi, pj, old_pj, old_start, old_touching, old_hist, touching, hist, old_rows, rows):
    """Copy contact flags, history rows and the last per-pair force/torque rows (stacked in
    ``old_rows``, shape (P, 9)) from the old sorted pair list to the new one."""
    for k in prange(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        touching[k] = 0
        for q in range(old_start[i], old_start[i + 1]):
            if old_pj[q] == j:
                touching[k] = old_touching[q]
                for c in range(hist.shape[1]):
                    hist[k, c] = old_hist[q, c]
                for c in range(9):
                    rows[k, c] = old_rows[q, c]
                break
            if old_pj[q] > j:
                break


@functools.cache
def make_neighbor(parallel):
    """(build_pairs, transfer) compiled threaded or serial: serial scenes never start the OpenMP
    runtime (mixing it into many small compiled scenes corrupted the heap in one process)."""
    scan = njit(parallel=bool(parallel))(_scan_impl)
    glb = dict(_build_pairs_impl.__globals__)
    glb["_scan"] = scan
    bp = types.FunctionType(_build_pairs_impl.__code__, glb, "build_pairs_" + ("par" if parallel else "ser"))
    return njit(bp), njit(parallel=bool(parallel))(_transfer_impl)


@njit
def incidence(pi, pj, n):
    """CSR incidence list: for particle a, inc[inc_start[a]:inc_start[a+1]] = 2k + side.

    The gather pass sums per-pair rows in this fixed order, so forces are bitwise identical for any
    number of threads (no atomic scatter)."""
    count = np.zeros(n + 1, dtype=np.int64)
    for k in range(pi.shape[0]):
        count[pi[k] + 1] += 1
        count[pj[k] + 1] += 1
    for a in range(n):
        count[a + 1] += count[a]
    inc = np.empty(2 * pi.shape[0], dtype=np.int64)
    cursor = count[:n].copy()
    for k in range(pi.shape[0]):
        inc[cursor[pi[k]]] = 2 * k
        cursor[pi[k]] += 1
        inc[cursor[pj[k]]] = 2 * k + 1
        cursor[pj[k]] += 1
    return count, inc


build_pairs, transfer = make_neighbor(True)
