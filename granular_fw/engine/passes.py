"""The compiled bodies of the step's loops, one chunk per call: the pair chunk (the law's pair kernel,
the virial and boundary-work partials) and the particle chunks (gather, second half kick, next first
half). ``builder.build_advance`` runs them in its parallel regions; the benchmarks time them alone."""

from __future__ import annotations

import collections
import functools

from numba import njit

from .compile_tools import _register_rows, inlined
from .layout import CHUNK
from .neighbor import minimum_image


def _particle_chunk(GATHER, SECOND, FIRST, VIRIAL, first_half, second_half, wrap, POLY=False):
    """One chunk of particles: gather the pair rows into f, tau (GATHER), the second half kick of
    this step with its kinetic tensor partials (SECOND), the first half (kick, drift, rotation vector,
    wrap) of the next step with its partials (FIRST). Fusing them makes one pass over the particles
    and one parallel region instead of three; each particle sees the same operations in the same
    order as in separate passes, so the result is bitwise the same. ``POLY``: ``inv_m``, ``inv_I`` and
    ``mass`` are per-particle arrays, and the kinetic sums (tensor, wrapping) carry each mass."""

    def particle_chunk(c, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                       fc, ti, tj, part_n, mass=1.0):
        n = x.shape[0]
        dk = 0.0
        dmax = 0.0
        q00 = 0.0
        q01 = 0.0
        q02 = 0.0
        q11 = 0.0
        q12 = 0.0
        q22 = 0.0
        for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            if POLY:
                im = inv_m[i]
                iI = inv_I[i]
                mi = mass[i]
            else:
                im = inv_m
                iI = inv_I
                mi = 1.0
            if GATHER:
                fx = 0.0
                fy = 0.0
                fz = 0.0
                tx = 0.0
                ty = 0.0
                tz = 0.0
                for e in range(inc_start[i], inc_start[i + 1]):
                    code = inc[e]
                    k = code >> 1
                    if touching[k] != 0:
                        if code & 1 == 0:
                            fx += fc[k, 0]
                            fy += fc[k, 1]
                            fz += fc[k, 2]
                            tx += ti[k, 0]
                            ty += ti[k, 1]
                            tz += ti[k, 2]
                        else:
                            fx -= fc[k, 0]
                            fy -= fc[k, 1]
                            fz -= fc[k, 2]
                            tx += tj[k, 0]
                            ty += tj[k, 1]
                            tz += tj[k, 2]
                f[i, 0] = fx
                f[i, 1] = fy
                f[i, 2] = fz
                tau[i, 0] = tx
                tau[i, 1] = ty
                tau[i, 2] = tz
            if SECOND:
                second_half(i, v, w, f, tau, im, iI, dt)
                if VIRIAL:
                    if POLY:
                        q00 += mi * v[i, 0] * v[i, 0]
                        q01 += mi * v[i, 0] * v[i, 1]
                        q02 += mi * v[i, 0] * v[i, 2]
                        q11 += mi * v[i, 1] * v[i, 1]
                        q12 += mi * v[i, 1] * v[i, 2]
                        q22 += mi * v[i, 2] * v[i, 2]
                    else:
                        q00 += v[i, 0] * v[i, 0]
                        q01 += v[i, 0] * v[i, 1]
                        q02 += v[i, 0] * v[i, 2]
                        q11 += v[i, 1] * v[i, 1]
                        q12 += v[i, 1] * v[i, 2]
                        q22 += v[i, 2] * v[i, 2]
            if FIRST:
                first_half(i, x, v, w, f, tau, rot, disp, im, iI, dt)
                if POLY:
                    dk += mi * wrap(i, x, v, box)
                else:
                    dk += wrap(i, x, v, box)
                d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
                if d2 > dmax:
                    dmax = d2
        if FIRST:
            part_n[c, 0] = dk
            part_n[c, 1] = dmax
        if SECOND:
            part_n[c, 2] = q00
            part_n[c, 3] = q01
            part_n[c, 4] = q02
            part_n[c, 5] = q11
            part_n[c, 6] = q12
            part_n[c, 7] = q22

    return njit(particle_chunk)


def _pair_chunk(pair, VIRIAL, LEDGER, USES_VEL, ND, reduce=None, NRED=0, POLY=False):
    """One chunk of the pair list: the pair kernel, the virial and the boundary-work partials, and the
    observers' declared reducers (``reduce``: their chained kernels, ``NRED`` sums from column
    ``RED_COLUMN`` of ``part_v``; none compiled when none is declared)."""
    register_rows = _register_rows(ND)
    RED = reduce is not None and NRED > 0

    def pair_chunk(c, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v, rad):
        npair = pi.shape[0]
        diss = register_rows()
        # the chunk's virial and boundary-work sums in registers (the same additions in the same order
        # as into the zeroed part_v row before, so bitwise the same)
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        s5 = 0.0
        s6 = 0.0
        s7 = 0.0
        s8 = 0.0
        s9 = 0.0
        s10 = 0.0
        s11 = 0.0
        if RED:
            for q in range(RED_COLUMN, RED_COLUMN + NRED):
                part_v[c, q] = 0.0
        for k in range(c * CHUNK, min(npair, (c + 1) * CHUNK)):
            i = pi[k]
            j = pj[k]
            dx, m0 = minimum_image(x[i, 0] - x[j, 0], box[0], box[3])
            dy, m1 = minimum_image(x[i, 1] - x[j, 1], box[1], box[4])
            dz, m2 = minimum_image(x[i, 2] - x[j, 2], box[2], box[5])
            if USES_VEL and not first:  # the initial pass has no step behind it
                dvx = v[i, 0] - v[j, 0] - m0 * box[6]
                dvy = v[i, 1] - v[j, 1] - m1 * box[7]
                dvz = v[i, 2] - v[j, 2] - m2 * box[8]
            else:
                dvx = 0.0
                dvy = 0.0
                dvz = 0.0
            if POLY:  # the pair's radii (polydisperse kernel, contact/pairs.py)
                t = pair(p, k, touching[k], hist, dx, dy, dz, dvx, dvy, dvz,
                         rot[i, 0], rot[i, 1], rot[i, 2], rot[j, 0], rot[j, 1], rot[j, 2],
                         dt, fc, ti, tj, diss, 0, rad[i], rad[j])
            else:
                t = pair(p, k, touching[k], hist, dx, dy, dz, dvx, dvy, dvz,
                         rot[i, 0], rot[i, 1], rot[i, 2], rot[j, 0], rot[j, 1], rot[j, 2],
                         dt, fc, ti, tj, diss, 0)
            touching[k] = t
            if t != 0:
                if VIRIAL:
                    s0 += dx * fc[k, 0]
                    s1 += dx * fc[k, 1]
                    s2 += dx * fc[k, 2]
                    s3 += dy * fc[k, 0]
                    s4 += dy * fc[k, 1]
                    s5 += dy * fc[k, 2]
                    s6 += dz * fc[k, 0]
                    s7 += dz * fc[k, 1]
                    s8 += dz * fc[k, 2]
                if LEDGER:
                    # dU/dL_a at fixed particle positions = sum over pairs of m_a f_a
                    s9 += m0 * fc[k, 0]
                    s10 += m1 * fc[k, 1]
                    s11 += m2 * fc[k, 2]
                if RED:
                    reduce(k, dx, dy, dz, fc, ti, tj, hist, part_v, c)
        for q in range(diss.shape[1]):
            part_d[c, q] = diss[0, q]
        if VIRIAL:
            part_v[c, 0] = s0
            part_v[c, 1] = s1
            part_v[c, 2] = s2
            part_v[c, 3] = s3
            part_v[c, 4] = s4
            part_v[c, 5] = s5
            part_v[c, 6] = s6
            part_v[c, 7] = s7
            part_v[c, 8] = s8
        if LEDGER:
            part_v[c, 9] = s9
            part_v[c, 10] = s10
            part_v[c, 11] = s11

    return njit(pair_chunk)


Passes = collections.namedtuple("Passes", "pair_chunk first_only gather_only gather_second gather_second_first")


RED_COLUMN = 12  # part_v: 9 virial sums, 3 boundary-work sums, then the declared reducers' sums


@functools.cache
def build_passes(pair, first_half, second_half, wrap, n_diss, virial, ledger, uses_velocity, reducers=(),
                 poly=False):
    """The compiled bodies of the step's loops, one chunk per call (``advance`` runs them in its
    parallel regions; the benchmarks time them alone).

    ``pair_chunk(c, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v)``;
    the particle passes ``(c, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
    fc, ti, tj, part_n)``: first half alone (a call's first step), gather alone (initial forces), gather
    + second half (a call's last step), gather + second half + the next step's first half (the rest).
    ``reducers``: the ContactReducer classes the observers declare (observe/reducers.py). ``poly``: the
    polydisperse passes (per-particle radii ``rad`` to the pair kernel, per-particle masses)."""
    from ..observe.reducers import chain

    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    ND = max(int(n_diss), 1)
    pair = inlined(pair)
    first_half = inlined(first_half)
    second_half = inlined(second_half)
    wrap = inlined(wrap)
    P = bool(poly)
    return Passes(
        _pair_chunk(pair, VIRIAL, LEDGER, bool(uses_velocity), ND, chain(tuple(reducers), RED_COLUMN),
                    sum(r.size for r in reducers), P),
        _particle_chunk(False, False, True, VIRIAL, first_half, second_half, wrap, P),
        _particle_chunk(True, False, False, VIRIAL, first_half, second_half, wrap, P),
        _particle_chunk(True, True, False, VIRIAL, first_half, second_half, wrap, P),
        _particle_chunk(True, True, True, VIRIAL, first_half, second_half, wrap, P),
    )
