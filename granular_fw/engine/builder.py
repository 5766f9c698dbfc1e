"""Builds the compiled step, specialised to the effects and channels a scene enables.

``build_advance`` closes over *structure* only (the model's pair kernel for the enabled effects, the
boundary and integrator kernels, and the VIRIAL / LEDGER flags). Disabled branches are pruned before
typing, so their code is never compiled. Every *value* (parameters, dt, box, arrays) is an argument.
Built functions are memoised per process.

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

import collections
import functools
import math
import types

import numpy as np
from numba import njit, prange, types as nbtypes
from numba.core import cgutils
from numba.extending import intrinsic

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


@intrinsic
def borrowed(typingctx, arr):
    """A view of ``arr`` (same data, shape and strides) that carries no reference count.

    The pair kernel passes its arrays on to sub-kernels and returns early on several paths, so numba's
    reference-count pruning leaves an atomic incref/decref of each array it touches in every call (10
    per pair, the largest single cost of the serial step). A threaded build never paid it: numba hands
    a parallel region's body arrays without a reference count. Borrowed views give the serial build the
    same. Only for arrays the caller of ``advance`` holds (its arguments): a view of an array made
    inside would outlive it (numba frees a local after its last use)."""
    if not isinstance(arr, nbtypes.Array):
        return None

    def codegen(context, builder, sig, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        context.populate_array(dst, data=src.data, shape=src.shape, strides=src.strides, itemsize=src.itemsize,
                               meminfo=None, parent=None)
        return dst._getvalue()

    return arr(arr), codegen


@functools.cache
def inlined(kernel):
    """``kernel`` (an ``@njit`` dispatcher) re-jitted with LLVM's ``alwaysinline``, same options.

    A plugin's kernel is called once per pair or particle from the engine's loops. Left to its own
    heuristics LLVM did not inline the pair kernel into the serial step (one large function): every
    pair then paid a call with ~80 scalar arguments (exploded arrays, the parameter tuple) and the loop
    lost the optimisations across the call. Inlining changes no arithmetic: the trajectory stays
    bitwise the same."""
    py = getattr(kernel, "py_func", None)
    if py is None or getattr(kernel, "targetoptions", {}).get("forceinline"):
        return kernel
    opts = {k: v for k, v in kernel.targetoptions.items() if k != "nopython"}
    opts["forceinline"] = True
    return njit(**opts)(py)


@functools.cache
def _register_rows(ncols):
    """An intrinsic returning a zeroed (1, ncols) float64 array on the calling function's stack.

    The pair kernel adds its dissipation to ``diss[row, q]``. Into the chunk's row of a heap array,
    every pair made a load and a store per channel, chained from pair to pair through memory: LLVM
    cannot keep them in registers while the kernel also stores to other arrays that might alias. A
    stack array with constant strides, passed with ``row = 0``, is promoted to registers once the
    kernel is inlined; the chunk writes it to its row at the end (the same additions from the same
    zero, so bitwise the same sums)."""

    @intrinsic
    def register_rows(typingctx):
        arrty = nbtypes.Array(nbtypes.float64, 2, "C")

        def codegen(context, builder, sig, args):
            dbl = context.get_value_type(nbtypes.float64)
            intp = context.get_value_type(nbtypes.intp)
            buf = cgutils.alloca_once(builder, dbl, size=ncols)
            for q in range(ncols):
                builder.store(dbl(0.0), builder.gep(buf, [intp(q)]))
            ary = context.make_array(arrty)(context, builder)
            context.populate_array(ary, data=buf, shape=[intp(1), intp(ncols)], strides=[intp(8 * ncols), intp(8)],
                                   itemsize=intp(8), meminfo=None)
            return ary._getvalue()

        return arrty(), codegen

    return register_rows


def _particle_chunk(GATHER, SECOND, FIRST, VIRIAL, first_half, second_half, wrap):
    """One chunk of particles: gather the pair rows into f, tau (GATHER), the second half kick of
    this step with its kinetic tensor partials (SECOND), the first half (kick, drift, rotation vector,
    wrap) of the next step with its partials (FIRST). Fusing them makes one pass over the particles
    and one parallel region instead of three; each particle sees the same operations in the same
    order as in separate passes, so the result is bitwise the same."""

    def particle_chunk(c, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                       fc, ti, tj, part_n):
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
                second_half(i, v, w, f, tau, inv_m, inv_I, dt)
                if VIRIAL:
                    q00 += v[i, 0] * v[i, 0]
                    q01 += v[i, 0] * v[i, 1]
                    q02 += v[i, 0] * v[i, 2]
                    q11 += v[i, 1] * v[i, 1]
                    q12 += v[i, 1] * v[i, 2]
                    q22 += v[i, 2] * v[i, 2]
            if FIRST:
                first_half(i, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt)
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


def _pair_chunk(pair, VIRIAL, LEDGER, USES_VEL, ND):
    """One chunk of the pair list: the pair kernel, the virial and the boundary-work partials."""
    register_rows = _register_rows(ND)

    def pair_chunk(c, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v):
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


Passes = collections.namedtuple("Passes", "pair_chunk first_only gather_only gather_second gather_second_first")


@functools.cache
def build_passes(pair, first_half, second_half, wrap, n_diss, virial, ledger, uses_velocity):
    """The compiled bodies of the step's loops, one chunk per call (``advance`` runs them in its
    parallel regions; the benchmarks time them alone).

    ``pair_chunk(c, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v)``;
    the particle passes ``(c, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
    fc, ti, tj, part_n)``: first half alone (a call's first step), gather alone (initial forces), gather
    + second half (a call's last step), gather + second half + the next step's first half (the rest)."""
    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    ND = max(int(n_diss), 1)
    pair = inlined(pair)
    first_half = inlined(first_half)
    second_half = inlined(second_half)
    wrap = inlined(wrap)
    return Passes(
        _pair_chunk(pair, VIRIAL, LEDGER, bool(uses_velocity), ND),
        _particle_chunk(False, False, True, VIRIAL, first_half, second_half, wrap),
        _particle_chunk(True, False, False, VIRIAL, first_half, second_half, wrap),
        _particle_chunk(True, True, False, VIRIAL, first_half, second_half, wrap),
        _particle_chunk(True, True, True, VIRIAL, first_half, second_half, wrap),
    )


@functools.cache
def build_advance(pair, first_half, second_half, advance_box, wrap, n_diss, virial, ledger, uses_velocity,
                  parallel=True):
    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    ND = max(int(n_diss), 1)

    # small scenes run serial: a parallel region costs ~10 us to launch, more than their whole step
    PAR = bool(parallel)
    pair_chunk, first_only, gather_only, gather_second, gather_second_first = build_passes(
        pair, first_half, second_half, wrap, n_diss, virial, ledger, uses_velocity)

    def advance(nsteps, phase, dt, p, x, v, w, f, tau, rot, disp, inv_m, inv_I, mass, box, box_ref,
                skin, pi, pj, touching, hist, fc, ti, tj, inc_start, inc,
                diss_total, work, accum, counters):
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
        part_v = np.zeros((max(nch, 1), 12))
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
                           fc, ti, tj, part_n)
            if _first_half_done(work, part_n, npc, box, box_ref, L0, L1, L2) > skin:
                return done, True
        while True:
            # ---- pair pass (the first half of this step is done)
            for c2 in prange(nch):
                pair_chunk(c2, first, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v)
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
                                fc, ti, tj, part_n)
            elif more:
                L0 = box[0]
                L1 = box[1]
                L2 = box[2]
                advance_box(box, dt)
                for c4 in prange(npc):
                    gather_second_first(c4, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc,
                                        touching, fc, ti, tj, part_n)
            else:
                for c5 in prange(npc):
                    gather_second(c5, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching,
                                  fc, ti, tj, part_n)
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
                                         + 0.5 * (work[W_SZ] + sz) * dl2 + mass * ekj_step)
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
