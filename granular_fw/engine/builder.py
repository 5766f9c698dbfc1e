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
import types

import numpy as np
from numba import njit, prange

from .neighbor import incidence, make_neighbor, minimum_image

CHUNK = 512  # pairs or particles per reduction chunk (fixed: results do not depend on threads)

# counters layout (int64)
C_STEP, C_REBUILDS = 0, 1
# work layout (float64)
W_BOUNDARY, W_SX, W_SY, W_SZ, W_DL, W_EKJ = 0, 1, 2, 3, 4, 7
WORK_SIZE = 8
# accum layout (float64): running sums over steps of (virial / V) and (kinetic / V) for windowed
# averages, the step count, and the last instantaneous raw sums; virial entry 3a+b is sum r_a f_b
A_VIR, A_KIN, A_COUNT, A_VIR_LAST, A_KIN_LAST = 0, 9, 18, 19, 28
ACCUM_SIZE = 37


def _rebuild_impl(x, box, rc, pi, pj, pstart, touching, hist, fc, ti, tj):
    """New sorted pair list with contact flags, history and last force rows carried over (one
    compiled function for every scene: its parallel parts live in neighbor.py)."""
    npi, npj, nstart = build_pairs(x, box, rc)
    m = npi.shape[0]
    ntouch = np.zeros(m, dtype=np.int8)
    nhist = np.zeros((m, hist.shape[1]))
    old_rows = np.empty((pi.shape[0], 9))
    for q in range(pi.shape[0]):
        for a in range(3):
            old_rows[q, a] = fc[q, a]
            old_rows[q, 3 + a] = ti[q, a]
            old_rows[q, 6 + a] = tj[q, a]
    rows = np.zeros((m, 9))
    transfer(npi, npj, pj, pstart, touching, hist, ntouch, nhist, old_rows, rows)
    inc_start, inc = incidence(npi, npj, x.shape[0])
    nfc = np.empty((m, 3))
    nti = np.empty((m, 3))
    ntj = np.empty((m, 3))
    for q in range(m):
        for a in range(3):
            nfc[q, a] = rows[q, a]
            nti[q, a] = rows[q, 3 + a]
            ntj[q, a] = rows[q, 6 + a]
    return npi, npj, nstart, ntouch, nhist, nfc, nti, ntj, inc_start, inc


@functools.cache
def make_rebuild(parallel):
    """The rebuild for a threaded or a serial scene."""
    bp, tr = make_neighbor(bool(parallel))
    glb = dict(_rebuild_impl.__globals__)
    glb["build_pairs"] = bp
    glb["transfer"] = tr
    fn = types.FunctionType(_rebuild_impl.__code__, glb, "rebuild_" + ("par" if parallel else "ser"))
    return njit(fn)


_BUILDS = [0]


@functools.cache
def build_advance(pair, first_half, second_half, advance_box, wrap, n_diss, virial, ledger, uses_velocity,
                  parallel=True):
    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    USES_VEL = bool(uses_velocity)
    ND = max(int(n_diss), 1)

    # small scenes run serial: a parallel region costs ~10 us to launch, more than their whole step
    PAR = bool(parallel)

    def advance(nsteps, phase, dt, p, x, v, w, f, tau, rot, disp, inv_m, inv_I, mass, box, box_ref,
                skin, pi, pj, touching, hist, fc, ti, tj, inc_start, inc,
                diss_total, work, accum, counters):
        """Run up to ``nsteps`` steps; returns (steps done, True if it stopped for a rebuild).

        ``phase`` 0 starts a step; 1 resumes a step whose first half is done (after a rebuild);
        2 only evaluates forces (initial state). The arrays are never reassigned here (numba's
        parallel array analysis miscompiles reassignment in loops); the caller rebuilds between calls.
        """
        n = x.shape[0]
        npc = (n + CHUNK - 1) // CHUNK
        npair = pi.shape[0]
        nch = (npair + CHUNK - 1) // CHUNK
        part_n = np.zeros((npc, 10))
        part_d = np.zeros((max(nch, 1), ND))
        part_v = np.zeros((max(nch, 1), 12))
        done = 0
        ph = phase
        while True:
            first = ph == 2
            if ph == 0:
                if done >= nsteps:
                    break
                # ---- first half: kick, drift, box motion, wrapping
                L0 = box[0]
                L1 = box[1]
                L2 = box[2]
                advance_box(box, dt)
                work[W_DL] = box[0] - L0
                work[W_DL + 1] = box[1] - L1
                work[W_DL + 2] = box[2] - L2
                for c1 in prange(npc):
                    dk1 = 0.0
                    dmax1 = 0.0
                    for i1 in range(c1 * CHUNK, min(n, (c1 + 1) * CHUNK)):
                        first_half(i1, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt)
                        dk1 += wrap(i1, x, v, box)
                        d21 = disp[i1, 0] ** 2 + disp[i1, 1] ** 2 + disp[i1, 2] ** 2
                        if d21 > dmax1:
                            dmax1 = d21
                    part_n[c1, 0] = dk1
                    part_n[c1, 1] = dmax1
                ekj = 0.0
                dmax = 0.0
                for c in range(npc):
                    ekj += part_n[c, 0]
                    dmax = max(dmax, part_n[c, 1])
                work[W_EKJ] = ekj
                moved = 2.0 * math.sqrt(dmax)
                for a in range(3):
                    moved += abs(box[a] - box_ref[a])
                if moved > skin:
                    return done, True
            ph = 0
            # ---- pair pass
            for c2 in prange(nch):
                for k2 in range(c2 * CHUNK, min(npair, (c2 + 1) * CHUNK)):
                    i2 = pi[k2]
                    j2 = pj[k2]
                    dx2, m02 = minimum_image(x[i2, 0] - x[j2, 0], box[0], box[3])
                    dy2, m12 = minimum_image(x[i2, 1] - x[j2, 1], box[1], box[4])
                    dz2, m22 = minimum_image(x[i2, 2] - x[j2, 2], box[2], box[5])
                    if USES_VEL and not first:  # the initial pass has no step behind it
                        dvx2 = v[i2, 0] - v[j2, 0] - m02 * box[6]
                        dvy2 = v[i2, 1] - v[j2, 1] - m12 * box[7]
                        dvz2 = v[i2, 2] - v[j2, 2] - m22 * box[8]
                    else:
                        dvx2 = 0.0
                        dvy2 = 0.0
                        dvz2 = 0.0
                    t2 = pair(p, k2, touching[k2], hist, dx2, dy2, dz2, dvx2, dvy2, dvz2,
                             rot[i2, 0], rot[i2, 1], rot[i2, 2], rot[j2, 0], rot[j2, 1], rot[j2, 2],
                             dt, fc, ti, tj, part_d, c2)
                    touching[k2] = t2
                    if t2 != 0:
                        if VIRIAL:
                            part_v[c2, 0] += dx2 * fc[k2, 0]
                            part_v[c2, 1] += dx2 * fc[k2, 1]
                            part_v[c2, 2] += dx2 * fc[k2, 2]
                            part_v[c2, 3] += dy2 * fc[k2, 0]
                            part_v[c2, 4] += dy2 * fc[k2, 1]
                            part_v[c2, 5] += dy2 * fc[k2, 2]
                            part_v[c2, 6] += dz2 * fc[k2, 0]
                            part_v[c2, 7] += dz2 * fc[k2, 1]
                            part_v[c2, 8] += dz2 * fc[k2, 2]
                        if LEDGER:
                            # dU/dL_a at fixed particle positions = sum over pairs of m_a f_a
                            part_v[c2, 9] += m02 * fc[k2, 0]
                            part_v[c2, 10] += m12 * fc[k2, 1]
                            part_v[c2, 11] += m22 * fc[k2, 2]
            # ---- gather pass (deterministic order, no atomics)
            for i3 in prange(n):
                fx3 = 0.0
                fy3 = 0.0
                fz3 = 0.0
                tx3 = 0.0
                ty3 = 0.0
                tz3 = 0.0
                for e3 in range(inc_start[i3], inc_start[i3 + 1]):
                    code3 = inc[e3]
                    k3 = code3 >> 1
                    if touching[k3] != 0:
                        if code3 & 1 == 0:
                            fx3 += fc[k3, 0]
                            fy3 += fc[k3, 1]
                            fz3 += fc[k3, 2]
                            tx3 += ti[k3, 0]
                            ty3 += ti[k3, 1]
                            tz3 += ti[k3, 2]
                        else:
                            fx3 -= fc[k3, 0]
                            fy3 -= fc[k3, 1]
                            fz3 -= fc[k3, 2]
                            tx3 += tj[k3, 0]
                            ty3 += tj[k3, 1]
                            tz3 += tj[k3, 2]
                f[i3, 0] = fx3
                f[i3, 1] = fy3
                f[i3, 2] = fz3
                tau[i3, 0] = tx3
                tau[i3, 1] = ty3
                tau[i3, 2] = tz3
            # ---- second half kick (+ kinetic tensor)
            if not first:
                for c4 in prange(npc):
                    q004 = 0.0
                    q014 = 0.0
                    q024 = 0.0
                    q114 = 0.0
                    q124 = 0.0
                    q224 = 0.0
                    for i4 in range(c4 * CHUNK, min(n, (c4 + 1) * CHUNK)):
                        second_half(i4, v, w, f, tau, inv_m, inv_I, dt)
                        if VIRIAL:
                            q004 += v[i4, 0] * v[i4, 0]
                            q014 += v[i4, 0] * v[i4, 1]
                            q024 += v[i4, 0] * v[i4, 2]
                            q114 += v[i4, 1] * v[i4, 1]
                            q124 += v[i4, 1] * v[i4, 2]
                            q224 += v[i4, 2] * v[i4, 2]
                    part_n[c4, 2] = q004
                    part_n[c4, 3] = q014
                    part_n[c4, 4] = q024
                    part_n[c4, 5] = q114
                    part_n[c4, 6] = q124
                    part_n[c4, 7] = q224
                counters[C_STEP] += 1
                done += 1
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
                    work[W_BOUNDARY] += (0.5 * (work[W_SX] + sx) * work[W_DL] + 0.5 * (work[W_SY] + sy) * work[W_DL + 1]
                                         + 0.5 * (work[W_SZ] + sz) * work[W_DL + 2] + mass * work[W_EKJ])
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
            if first:
                break
        return done, False

    _BUILDS[0] += 1
    advance.__name__ = advance.__qualname__ = f"advance_{_BUILDS[0]}_{'v' if VIRIAL else ''}{'l' if LEDGER else ''}{'p' if PAR else 's'}"
    return njit(parallel=PAR)(advance), make_rebuild(PAR)


@functools.cache
def build_energy_pass(energy, n_stored, parallel=True):
    NS = max(int(n_stored), 1)

    @njit(parallel=bool(parallel))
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
