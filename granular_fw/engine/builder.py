"""Builds the compiled step, specialised to the effects and channels a scene enables.

``build_advance`` closes over *structure* only (the model's pair kernel for the enabled effects, the
boundary and integrator kernels, and the VIRIAL / LEDGER flags). Disabled branches are pruned before
typing, so their code is never compiled. Every *value* (parameters, dt, box, arrays) is an argument.
Built functions are memoised per process.

One call of ``advance`` runs ``nsteps`` full steps inside numba: first half (kick, drift, pointer
rotation vector), box motion and wrapping, neighbour-list rebuild when the skin is used up, the pair
pass (parallel over fixed-size chunks of pairs), the gather pass (parallel over particles through a
CSR incidence list) and the second half kick. Reductions (dissipation, virial, boundary work) are
summed per fixed chunk and then serially, so results are bitwise identical for any thread count.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit, prange

from .neighbor import build_pairs, incidence, minimum_image, transfer

CHUNK = 512  # pairs or particles per reduction chunk (fixed: results do not depend on threads)

# counters layout (int64)
C_STEP, C_REBUILDS, C_LOST = 0, 1, 2
# work layout (float64)
W_BOUNDARY, W_SX, W_SY, W_SZ = 0, 1, 2, 3
# accum layout (float64): running sums over steps of (virial / V) and (kinetic / V) for windowed
# averages, the step count, and the last instantaneous raw sums; virial entry 3a+b is sum r_a f_b
A_VIR, A_KIN, A_COUNT, A_VIR_LAST, A_KIN_LAST = 0, 9, 18, 19, 28
ACCUM_SIZE = 37


@functools.cache
def build_advance(pair, first_half, second_half, advance_box, wrap, n_diss, virial, ledger, uses_velocity,
                  parallel=True):
    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    USES_VEL = bool(uses_velocity)
    ND = max(int(n_diss), 1)

    # small scenes run serial: a parallel region costs ~10 us to launch, more than their whole step
    PAR = bool(parallel)

    @njit(parallel=PAR)
    def rebuild(x, box, rc, pi, pj, pstart, touching, hist, fc, ti, tj):
        npi, npj, nstart = build_pairs(x, box, rc)
        m = npi.shape[0]
        ntouch = np.zeros(m, dtype=np.int8)
        nhist = np.zeros((m, hist.shape[1]))
        old_rows = np.empty((pi.shape[0], 9))
        old_rows[:, 0:3] = fc
        old_rows[:, 3:6] = ti
        old_rows[:, 6:9] = tj
        rows = np.zeros((m, 9))
        transfer(npi, npj, pj, pstart, touching, hist, ntouch, nhist, old_rows, rows)
        inc_start, inc = incidence(npi, npj, x.shape[0])
        return (npi, npj, nstart, ntouch, nhist, np.ascontiguousarray(rows[:, 0:3]),
                np.ascontiguousarray(rows[:, 3:6]), np.ascontiguousarray(rows[:, 6:9]), inc_start, inc)

    @njit(parallel=PAR)
    def advance(nsteps, prime, dt, p, x, v, w, f, tau, rot, disp, inv_m, inv_I, mass, box, box_ref,
                rc, skin, pi, pj, pstart, touching, hist, fc, ti, tj, inc_start, inc,
                diss_total, work, accum, counters):
        n = x.shape[0]
        npc = (n + CHUNK - 1) // CHUNK
        part_n = np.zeros((npc, 10))
        nch = (pi.shape[0] + CHUNK - 1) // CHUNK
        part_d = np.zeros((max(nch, 1), ND))
        part_v = np.zeros((max(nch, 1), 12))
        nsub = nsteps + (1 if prime else 0)
        for s in range(nsub):
            first = prime and s == 0
            dL0 = 0.0
            dL1 = 0.0
            dL2 = 0.0
            ekin_jump = 0.0
            if not first:
                # ---- first half: kick, drift, box motion, wrapping
                L0 = box[0]
                L1 = box[1]
                L2 = box[2]
                advance_box(box, dt)
                dL0 = box[0] - L0
                dL1 = box[1] - L1
                dL2 = box[2] - L2
                for c in prange(npc):
                    dk = 0.0
                    dmax = 0.0
                    for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
                        first_half(i, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt)
                        dk += wrap(i, x, v, box)
                        d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
                        if d2 > dmax:
                            dmax = d2
                    part_n[c, 0] = dk
                    part_n[c, 1] = dmax
                dmax = 0.0
                for c in range(npc):
                    ekin_jump += part_n[c, 0]
                    dmax = max(dmax, part_n[c, 1])
                moved = 2.0 * math.sqrt(dmax)
                for a in range(3):
                    moved += abs(box[a] - box_ref[a])
                need = moved > skin
            else:
                need = True
            # ---- neighbour list
            if need:
                pi, pj, pstart, touching, hist, fc, ti, tj, inc_start, inc = rebuild(
                    x, box, rc, pi, pj, pstart, touching, hist, fc, ti, tj)
                for i in range(n):
                    for a in range(3):
                        disp[i, a] = 0.0
                for a in range(3):
                    box_ref[a] = box[a]
                counters[C_REBUILDS] += 1
                nch = (pi.shape[0] + CHUNK - 1) // CHUNK
                part_d = np.zeros((max(nch, 1), ND))
                part_v = np.zeros((max(nch, 1), 12))
            npair = pi.shape[0]
            # ---- pair pass
            for c in prange(nch):
                for k in range(c * CHUNK, min(npair, (c + 1) * CHUNK)):
                    i = pi[k]
                    j = pj[k]
                    dx, m0 = minimum_image(x[i, 0] - x[j, 0], box[0], box[3])
                    dy, m1 = minimum_image(x[i, 1] - x[j, 1], box[1], box[4])
                    dz, m2 = minimum_image(x[i, 2] - x[j, 2], box[2], box[5])
                    if USES_VEL:
                        dvx = v[i, 0] - v[j, 0] - m0 * box[6]
                        dvy = v[i, 1] - v[j, 1] - m1 * box[7]
                        dvz = v[i, 2] - v[j, 2] - m2 * box[8]
                    else:
                        dvx = 0.0
                        dvy = 0.0
                        dvz = 0.0
                    t = pair(p, k, touching[k], hist, dx, dy, dz, dvx, dvy, dvz,
                             rot[i, 0], rot[i, 1], rot[i, 2], rot[j, 0], rot[j, 1], rot[j, 2],
                             dt, fc, ti, tj, part_d, c)
                    touching[k] = t
                    if t != 0:
                        if VIRIAL:
                            part_v[c, 0] += dx * fc[k, 0]
                            part_v[c, 1] += dx * fc[k, 1]
                            part_v[c, 2] += dx * fc[k, 2]
                            part_v[c, 3] += dy * fc[k, 0]
                            part_v[c, 4] += dy * fc[k, 1]
                            part_v[c, 5] += dy * fc[k, 2]
                            part_v[c, 6] += dz * fc[k, 0]
                            part_v[c, 7] += dz * fc[k, 1]
                            part_v[c, 8] += dz * fc[k, 2]
                        if LEDGER:
                            # dU/dL_a at fixed particle positions = sum over pairs of m_a f_a
                            part_v[c, 9] += m0 * fc[k, 0]
                            part_v[c, 10] += m1 * fc[k, 1]
                            part_v[c, 11] += m2 * fc[k, 2]
            # ---- gather pass (deterministic order, no atomics)
            for i in prange(n):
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
            # ---- second half kick (+ kinetic tensor)
            if not first:
                for c in prange(npc):
                    k00 = 0.0
                    k01 = 0.0
                    k02 = 0.0
                    k11 = 0.0
                    k12 = 0.0
                    k22 = 0.0
                    for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
                        second_half(i, v, w, f, tau, inv_m, inv_I, dt)
                        if VIRIAL:
                            k00 += v[i, 0] * v[i, 0]
                            k01 += v[i, 0] * v[i, 1]
                            k02 += v[i, 0] * v[i, 2]
                            k11 += v[i, 1] * v[i, 1]
                            k12 += v[i, 1] * v[i, 2]
                            k22 += v[i, 2] * v[i, 2]
                    part_n[c, 2] = k00
                    part_n[c, 3] = k01
                    part_n[c, 4] = k02
                    part_n[c, 5] = k11
                    part_n[c, 6] = k12
                    part_n[c, 7] = k22
                counters[C_STEP] += 1
            # ---- serial reductions
            if LEDGER:
                for c in range(nch):
                    for q in range(ND):
                        diss_total[q] += part_d[c, q]
                sx = 0.0
                sy = 0.0
                sz = 0.0
                for c in range(nch):
                    sx += part_v[c, 9]
                    sy += part_v[c, 10]
                    sz += part_v[c, 11]
                if not first:
                    work[W_BOUNDARY] += (0.5 * (work[W_SX] + sx) * dL0 + 0.5 * (work[W_SY] + sy) * dL1
                                         + 0.5 * (work[W_SZ] + sz) * dL2 + mass * ekin_jump)
                work[W_SX] = sx
                work[W_SY] = sy
                work[W_SZ] = sz
            if VIRIAL:
                for q in range(9):
                    acc = 0.0
                    for c in range(nch):
                        acc += part_v[c, q]
                    accum[A_VIR_LAST + q] = acc
                if first:
                    for c in range(npc):
                        for q in range(6):
                            part_n[c, 2 + q] = 0.0
                    for i in range(n):
                        part_n[0, 2] += v[i, 0] * v[i, 0]
                        part_n[0, 3] += v[i, 0] * v[i, 1]
                        part_n[0, 4] += v[i, 0] * v[i, 2]
                        part_n[0, 5] += v[i, 1] * v[i, 1]
                        part_n[0, 6] += v[i, 1] * v[i, 2]
                        part_n[0, 7] += v[i, 2] * v[i, 2]
                k00 = 0.0
                k01 = 0.0
                k02 = 0.0
                k11 = 0.0
                k12 = 0.0
                k22 = 0.0
                for c in range(npc):
                    k00 += part_n[c, 2]
                    k01 += part_n[c, 3]
                    k02 += part_n[c, 4]
                    k11 += part_n[c, 5]
                    k12 += part_n[c, 6]
                    k22 += part_n[c, 7]
                accum[A_KIN_LAST + 0] = mass * k00
                accum[A_KIN_LAST + 1] = mass * k01
                accum[A_KIN_LAST + 2] = mass * k02
                accum[A_KIN_LAST + 3] = mass * k01
                accum[A_KIN_LAST + 4] = mass * k11
                accum[A_KIN_LAST + 5] = mass * k12
                accum[A_KIN_LAST + 6] = mass * k02
                accum[A_KIN_LAST + 7] = mass * k12
                accum[A_KIN_LAST + 8] = mass * k22
                if not first:
                    inv_vol = box[3] * box[4] * box[5]  # 0 unless fully periodic
                    for q in range(9):
                        accum[A_VIR + q] += accum[A_VIR_LAST + q] * inv_vol
                        accum[A_KIN + q] += accum[A_KIN_LAST + q] * inv_vol
                    accum[A_COUNT] += 1.0
            # reset the chunk partials for the next step
            for c in range(nch):
                for q in range(ND):
                    part_d[c, q] = 0.0
                for q in range(12):
                    part_v[c, q] = 0.0
        return pi, pj, pstart, touching, hist, fc, ti, tj, inc_start, inc

    return advance


@functools.cache
def build_energy_pass(energy, n_stored):
    NS = max(int(n_stored), 1)

    @njit(parallel=True)
    def stored(p, x, box, pi, pj, touching, hist):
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
                    energy(p, k, hist, dx, dy, dz, part[c])
        out = np.zeros(NS)
        for c in range(nch):
            for q in range(NS):
                out[q] += part[c, q]
        return out

    return stored
