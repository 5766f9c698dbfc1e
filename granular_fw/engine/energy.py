"""The stored-energy pass: the contact law's ``energy`` kernel over the touching pairs, summed per
fixed chunk and then serially (bitwise the same for any thread count). Called by
``Simulation.energies`` between steps, never inside the step."""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, prange

from .kernel_cache import cached
from .neighbor import minimum_image

from .layout import CHUNK  # the step's chunks, so the same sums


@functools.cache
def build_energy_pass(energy, n_stored, parallel=True, poly=False):
    NS = max(int(n_stored), 1)
    POLY = bool(poly)

    @njit(parallel=bool(parallel))
    def stored(p, x, box, pi, pj, touching, hist, rad):
        npair = pi.shape[0]
        nch = (npair + CHUNK - 1) // CHUNK
        part = np.zeros((max(nch, 1), NS))
        for c in prange(nch):
            for k in range(c * CHUNK, min(npair, (c + 1) * CHUNK)):
                if touching[k] != 0:
                    i = pi[k]
                    j = pj[k]
                    dx, m0 = minimum_image(x[i, 0] - x[j, 0], box[0], box[3])
                    dy, m1 = minimum_image(x[i, 1] - x[j, 1], box[1], box[4])
                    dz, m2 = minimum_image(x[i, 2] - x[j, 2], box[2], box[5])
                    if POLY:
                        energy(p, k, hist, dx, dy, dz, part[c], rad[i], rad[j])
                    else:
                        energy(p, k, hist, dx, dy, dz, part[c])
        out = np.zeros(NS)
        for c in range(nch):
            for q in range(NS):
                out[q] += part[c, q]
        return out

    return cached(stored, "energy")
