"""Builds the compiled step, specialised to the effects and channels a scene enables.

``build_advance`` closes over *structure* only (the model's pair kernel for the enabled effects, the
boundary and integrator kernels, and the VIRIAL / LEDGER flags). Disabled branches are pruned before
typing, so their code is never compiled. Every *value* (parameters, dt, box, arrays) is an argument.
Built functions are memoised per process. The loop bodies are in ``passes.py``, the numba tools in
``compile_tools.py``, the array layouts in ``layout.py`` and the stored-energy pass in ``energy.py``.

One call of ``advance`` runs ``nsteps`` full steps inside numba, two parallel regions per step: the
pair pass (fixed-size chunks of pairs), then one pass over the particles that gathers the pair rows
through a CSR incidence list (deterministic order, no atomics), completes the step (second half kick)
and starts the next one (box motion, first half kick, drift, pointer rotation vector, wrapping). A
neighbour-list rebuild, when the skin is used up, returns to the caller between the first half and the
pair pass. Reductions (dissipation, virial, boundary work) are summed per fixed chunk and then
serially, so results are bitwise identical for any thread count, and for the serial build.

What keeps the serial build (small scenes) as fast per particle as the threaded one: the plugin
kernels are inlined into the loops (``inlined``), the arrays are passed without reference counts
(``borrowed``), the pair kernel's dissipation row lives in registers (``_register_rows``) and the step
uses numpy's error model (division by zero gives inf/nan, caught by the finite check, as in a parallel
region). None of it changes an operation: the trajectory is bitwise that of the plain loops.
"""

from __future__ import annotations

import functools
import math
import types

import numpy as np
from numba import njit, prange

from .compile_tools import _register_rows, borrowed, inlined  # noqa: F401  (re-exported)
from .kernel_cache import cached
from .energy import build_energy_pass  # noqa: F401  (re-exported: Simulation builds it from here)
from .neighbor import incidence, make_neighbor, minimum_image  # noqa: F401  (re-exported)

from .layout import *  # noqa: F401,F403  (CHUNK and the counters / work / accum layouts)
from .layout import ACCUM_SIZE, A_COUNT, A_KIN, A_KIN_LAST, A_VIR, A_VIR_LAST, CHUNK, C_STEP, C_REBUILDS, W_BOUNDARY, W_DL, W_EKJ, W_SX, W_SY, W_SZ
from .passes import RED_COLUMN, Passes, build_passes  # noqa: F401  (re-exported: the benchmarks time them)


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
    return cached(njit(fn), "rebuild")


_BUILDS = [0]


@njit(inline="always")
def _first_half_done(work, part_n, npc, box, box_ref, L0, L1, L2):
    """After a step's first half (box motion from edges L0, L1, L2, kick, drift, wrap): book the box
    change and the kinetic change of wrapping for the boundary work, and return the skin used up
    (twice the largest displacement since the rebuild plus the box's change)."""
    work[W_DL] = box[0] - L0
    work[W_DL + 1] = box[1] - L1
    work[W_DL + 2] = box[2] - L2
    ekj = 0.0
    dmax = 0.0
    for c in range(npc):
        ekj += part_n[c, 0]
        dmax = max(dmax, part_n[c, 1])
    work[W_EKJ] = ekj
    moved = 2.0 * math.sqrt(dmax)
    for a in range(3):
        moved += abs(box[a] - box_ref[a])
    return moved


@functools.cache
def build_advance(pair, first_half, second_half, advance_box, wrap, n_diss, virial, ledger, uses_velocity,
                  parallel=True, reducers=(), poly=False):
    """The compiled step (see the module docstring) and its rebuild. ``reducers``: the ContactReducer
    classes observers declare; their running totals follow the fixed layout in ``accum`` (from
    ``ACCUM_SIZE``, in the order given). ``poly``: the polydisperse step (``pair`` is the law's
    polydisperse kernel; ``inv_m``, ``inv_I`` and ``mass`` are per-particle arrays, ``rad`` the radii);
    the monodisperse step passes scalars and a dummy ``rad``, and is unchanged."""
    POLY = bool(poly)
    VIRIAL = bool(virial)
    NRED = sum(r.size for r in reducers)
    LEDGER = bool(ledger)
    ND = max(int(n_diss), 1)

    # small scenes run serial: a parallel region costs ~10 us to launch, more than their whole step
    PAR = bool(parallel)
    pair_chunk, first_only, gather_only, gather_second, gather_second_first = build_passes(
        pair, first_half, second_half, wrap, n_diss, virial, ledger, uses_velocity, tuple(reducers), POLY)

    def advance(nsteps, phase, dt, p, x, v, w, f, tau, rot, disp, inv_m, inv_I, mass, box, box_ref,
                skin, pi, pj, touching, hist, fc, ti, tj, inc_start, inc,
                diss_total, work, accum, counters, rad):
        """Run up to ``nsteps`` steps; returns (steps done, True if it stopped for a rebuild).

        ``phase`` 0 starts a step; 1 resumes a step whose first half is done (after a rebuild);
        2 only evaluates forces (initial state). The arrays are never reassigned in a loop or a branch
        (numba's parallel array analysis miscompiles that); the caller rebuilds between calls.

        Two parallel regions per step: the pair pass, then one pass over the particles that gathers
        the forces, completes this step (second half kick) and, unless this is the call's last step,
        starts the next one (box motion first, then first half kick, drift and wrap).
        """
        n = x.shape[0]
        npc = (n + CHUNK - 1) // CHUNK
        npair = pi.shape[0]
        nch = (npair + CHUNK - 1) // CHUNK
        # (arrays made here are not borrowed: numba frees a local after its last use)
        part_n = np.zeros((npc, 10))
        part_d = np.zeros((max(nch, 1), ND))
        part_v = np.zeros((max(nch, 1), RED_COLUMN + NRED))
        x = borrowed(x)
        v = borrowed(v)
        w = borrowed(w)
        f = borrowed(f)
        tau = borrowed(tau)
        rot = borrowed(rot)
        disp = borrowed(disp)
        box = borrowed(box)
        pi = borrowed(pi)
        pj = borrowed(pj)
        touching = borrowed(touching)
        hist = borrowed(hist)
        fc = borrowed(fc)
        ti = borrowed(ti)
        tj = borrowed(tj)
        inc_start = borrowed(inc_start)
        inc = borrowed(inc)
        if POLY:
            mfac = 1.0  # the particle passes weight the kinetic sums by each mass
        else:
            mfac = mass
        done = 0
        first = phase == 2
        if phase == 0:
            if nsteps <= 0:
                return 0, False
            # ---- first half of the first step: box motion, kick, drift, wrapping
            L0 = box[0]
            L1 = box[1]
            L2 = box[2]
            advance_box(box, dt)
            for c1 in prange(npc):
                first_only(c1, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                           fc, ti, tj, part_n, mass)
            if _first_half_done(work, part_n, npc, box, box_ref, L0, L1, L2) > skin:
                return done, True
        while True:
            # ---- pair pass (the first half of this step is done)
            for c2 in prange(nch):
                pair_chunk(c2, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v,
                           rad)
            # values of this step that the next step's box motion overwrites
            dl0 = work[W_DL]
            dl1 = work[W_DL + 1]
            dl2 = work[W_DL + 2]
            ekj_step = work[W_EKJ]
            inv_vol = box[3] * box[4] * box[5]  # 0 unless fully periodic
            more = (not first) and done + 1 < nsteps
            # ---- gather, second half kick (+ kinetic tensor), and the next step's first half
            if first:
                for c3 in prange(npc):
                    gather_only(c3, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                                fc, ti, tj, part_n, mass)
            elif more:
                L0 = box[0]
                L1 = box[1]
                L2 = box[2]
                advance_box(box, dt)
                for c4 in prange(npc):
                    gather_second_first(c4, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc,
                                        touching, fc, ti, tj, part_n, mass)
            else:
                for c5 in prange(npc):
                    gather_second(c5, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                                  fc, ti, tj, part_n, mass)
            if not first:
                counters[C_STEP] += 1
                done += 1
            # ---- serial reductions of this step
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
                    work[W_BOUNDARY] += (0.5 * (work[W_SX] + sx) * dl0 + 0.5 * (work[W_SY] + sy) * dl1
                                         + 0.5 * (work[W_SZ] + sz) * dl2 + mfac * ekj_step)
                work[W_SX] = sx
                work[W_SY] = sy
                work[W_SZ] = sz
            if NRED > 0 and not first:
                for q in range(NRED):
                    acc = 0.0
                    for c in range(nch):
                        acc += part_v[c, RED_COLUMN + q]
                    accum[ACCUM_SIZE + q] += acc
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
                        if POLY:
                            mi = mass[i]
                            part_n[0, 2] += mi * v[i, 0] * v[i, 0]
                            part_n[0, 3] += mi * v[i, 0] * v[i, 1]
                            part_n[0, 4] += mi * v[i, 0] * v[i, 2]
                            part_n[0, 5] += mi * v[i, 1] * v[i, 1]
                            part_n[0, 6] += mi * v[i, 1] * v[i, 2]
                            part_n[0, 7] += mi * v[i, 2] * v[i, 2]
                        else:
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
                accum[A_KIN_LAST + 0] = mfac * k00
                accum[A_KIN_LAST + 1] = mfac * k01
                accum[A_KIN_LAST + 2] = mfac * k02
                accum[A_KIN_LAST + 3] = mfac * k01
                accum[A_KIN_LAST + 4] = mfac * k11
                accum[A_KIN_LAST + 5] = mfac * k12
                accum[A_KIN_LAST + 6] = mfac * k02
                accum[A_KIN_LAST + 7] = mfac * k12
                accum[A_KIN_LAST + 8] = mfac * k22
                if not first:
                    for q in range(9):
                        accum[A_VIR + q] += accum[A_VIR_LAST + q] * inv_vol
                        accum[A_KIN + q] += accum[A_KIN_LAST + q] * inv_vol
                    accum[A_COUNT] += 1.0
            # (the pair pass writes whole chunk rows of part_d / part_v: nothing to reset)
            if not more:
                break
            # ---- the next step's first half is done: its box change, kinetic change of wrapping, skin
            if _first_half_done(work, part_n, npc, box, box_ref, L0, L1, L2) > skin:
                return done, True
        return done, False

    _BUILDS[0] += 1
    advance.__name__ = advance.__qualname__ = (f"advance_{_BUILDS[0]}_{'v' if VIRIAL else ''}{'l' if LEDGER else ''}"
                                               f"{'r' if NRED else ''}{'p' if PAR else 's'}{'d' if POLY else ''}")
    # the on-disk cache keys the step on the code it reaches (kernel_cache.py), not on this unique name
    return cached(njit(parallel=PAR)(advance), "advance"), make_rebuild(PAR)
