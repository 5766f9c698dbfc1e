"""The one pair kernel (and the stored-energy kernel) of a composed law (``compose.ComposedContactModel``).

Everything every law shares is written here once, in this order: geometry; the history read (pointers
turned by this step's spins) or, for a new contact, its fresh state and the overlap at the start of the
step; breaking (stored energy of the last state less the trapezoid work of the last force and torques,
rows zeroed); the normal state and force; the making booking (-U_N less the trapezoid work of the new
force); damping; the pointer yields in the order sliding, rolling (each books the drop of the shared
pointer springs' energy less the spring energy of the excess: yield force x slip); the tangential force;
the rolling and twisting torques; the history and row writes. The contract is in ``contact/base.py``.

Closure specialisation: only the parts a scene enables are referenced (``if T_PTR:`` is a compile-time
constant, pruned before typing); history columns and ledger channels are integer constants resolved by
name when the kernel is built; parameter values stay runtime arguments in ``p``.
"""

from __future__ import annotations

import math

from numba import njit

from ._vec import add, axpy, rotate, scale, sub
from .columns import OVERLAP_FIELD, POINTER_FIELDS
from .pairs import build_pair_params

ZERO3 = (0.0, 0.0, 0.0)
_BUILD_COUNT = [0]


def unique_njit(fn, cls, effects, ledger):
    """njit a built closure under a name unique to its class, effects and flags: numba/LLVM aborted
    when many same-named closures were compiled into one process (seen with > 12 scene variants)."""
    _BUILD_COUNT[0] += 1
    tag = "_".join(sorted(effects)) + ("_ledger" if ledger else "")
    fn.__name__ = f"{fn.__name__}_{cls.__name__}_{tag}_{_BUILD_COUNT[0]}"
    fn.__qualname__ = fn.__name__
    return njit(fn)


@njit
def _absent(*args):  # stands in for the roles of a part that is off (never typed: its branch is pruned)
    return 0.0


class _Layout:
    """Structure flags, resolved roles, history columns and channels of ``law`` for ``effects``."""

    def __init__(self, law, effects):
        parts = law.parts()
        on = {s: p for s, p in parts.items() if p.effect in effects}
        self.normal = parts["normal"]
        self.damping = "damping" in on
        t = on.get("tangential")
        self.t_ptr = t is not None and t.pointers
        self.t_vec = t is not None and not t.pointers
        self.r_ptr = "rolling" in on
        self.twisting = "twisting" in on
        self.pointers = self.t_ptr or self.r_ptr
        col = {name: c for c, name in enumerate(law.history_fields)}
        self.c_ptr = col.get(POINTER_FIELDS[0], 0)
        self.c_delta = col[OVERLAP_FIELD]
        self.c_n = col[self.normal.history[0]] if self.normal.history else 0
        self.c_rate = col[parts["damping"].history[0]] if self.damping else 0
        self.c_t = col[t.history[0]] if self.t_vec else 0
        self.c_phi = col[parts["twisting"].history[0]] if self.twisting else 0
        dch = {name: c for c, name in enumerate(law.dissipation_channels)}
        sch = {name: c for c, name in enumerate(law.stored_channels)}

        def channel(table, slot, what):
            names = getattr(parts[slot], what) if slot in on else ()
            return table[names[0]] if names else 0

        self.d = {s: channel(dch, s, "dissipation") for s in ("normal", "damping", "tangential", "rolling", "twisting")}
        self.s = {s: channel(sch, s, "stored") for s in ("normal", "tangential", "rolling", "twisting")}
        self.on = on
        self.law = law

    def role(self, slot, role, poly=False):
        """The role's kernel; with ``poly`` its unequal-sphere form where the part has one."""
        if slot not in self.on:
            return _absent
        part = self.on[slot]
        kernel = self.law.kernel(slot, role)
        if poly and role in part.pair_roles:
            if kernel is not getattr(part, part.kernel_name(role)):
                raise TypeError(f"{self.law.__name__} overrides the {role!r} role of {part.__name__}, which has an "
                                f"unequal-sphere form ({part.pair_roles[role]!r}) the override lacks: a polydisperse "
                                "scene would ignore the override; give all monomers one radius")
            return getattr(part, part.pair_roles[role])
        return kernel


def build_pair(law, effects, ledger, params_type=None):
    """The pair kernel of ``law`` (a ComposedContactModel class) with only ``effects`` compiled in.

    ``params_type`` (the law's parameter class) builds the polydisperse kernel: two more arguments,
    the radii r_i, r_j, make the pair's parameters (contact/pairs.py) and pick the unequal-sphere roles;
    without it the kernel is the monodisperse one, unchanged."""
    L = _Layout(law, effects)
    LEDGER = bool(ledger)
    POLY = params_type is not None
    pair_params = build_pair_params(law, params_type) if POLY else _absent
    DAMPING, T_PTR, T_VEC, R_PTR, TWISTING, POINTERS = L.damping, L.t_ptr, L.t_vec, L.r_ptr, L.twisting, L.pointers
    N_STATE = bool(L.normal.history)
    MIDPOINT = bool(L.normal.midpoint_rule)
    BOOK_SEEDED = bool(L.normal.book_seeded)
    FRESH = float(L.normal.fresh_state)
    C_P, C_DELTA, C_N, C_RATE, C_T, C_PHI = L.c_ptr, L.c_delta, L.c_n, L.c_rate, L.c_t, L.c_phi
    D_N, D_D, D_T, D_R, D_W = (L.d[s] for s in ("normal", "damping", "tangential", "rolling", "twisting"))
    normal_state, normal_force, normal_energy = (L.role("normal", r) for r in ("state", "force", "energy"))
    detaches = L.role("normal", "detaches")
    must_detach = L.role("normal", "must_detach") if MIDPOINT else _absent
    friction_load = L.role("normal", "friction_load") if T_VEC else _absent
    damping_force, damping_dissipation = L.role("damping", "force"), L.role("damping", "dissipation")
    if T_PTR:
        t_yield, t_energy, t_force, t_excess = (L.role("tangential", r, POLY) for r in ("yield", "energy", "force",
                                                                                       "excess"))
        t_spring = _absent
    else:
        t_spring, t_energy = L.role("tangential", "spring"), L.role("tangential", "energy")
        t_yield = t_force = t_excess = _absent
    r_yield, r_energy, r_torque, r_excess = (L.role("rolling", r, POLY) for r in ("yield", "energy", "torque",
                                                                                   "excess"))
    w_yield, w_energy, w_torque, w_dissipation = (
        L.role("twisting", r) for r in ("yield", "energy", "torque", "dissipation"))

    def springs(p, ni, nj, n, ri, rj):
        """Energy of the pointer springs (sliding and rolling share the pointers)."""
        e = 0.0
        if T_PTR:
            if POLY:
                e += t_energy(p, ni, nj, n, ri, rj)
            else:
                e += t_energy(p, ni, nj, n)
        if R_PTR:
            e += r_energy(p, ni, nj)
        return e

    springs = unique_njit(springs, law, effects, LEDGER)

    def pair(p0, k, touching, hist, dx, dy, dz, dvx, dvy, dvz,
             thix, thiy, thiz, thjx, thjy, thjz, dt, fc, ti, tj, diss, row, ri=0.0, rj=0.0):
        d2 = dx * dx + dy * dy + dz * dz
        if POLY:
            rsum = ri + rj
            if touching == 0 and d2 > rsum * rsum:
                return 0  # a listed pair out of reach pays no pair constants
            p = pair_params(p0, ri, rj)  # r0 -> 2R, contact distance r_i + r_j, every constant at R, mu
        else:
            p = p0
            rsum = 2.0 * p0.r0
            if touching == 0 and d2 > p.contact_distance_sq:
                return 0
        d = math.sqrt(d2)
        inv_d = 1.0 / d  # one division for the three components
        n = (dx * inv_d, dy * inv_d, dz * inv_d)
        delta = rsum - d
        made = touching != 1
        if touching == 1:
            ni = n
            nj = n
            if POINTERS:
                ni = rotate((hist[k, C_P], hist[k, C_P + 1], hist[k, C_P + 2]), (thix, thiy, thiz))
                nj = rotate((hist[k, C_P + 3], hist[k, C_P + 4], hist[k, C_P + 5]), (thjx, thjy, thjz))
            s = ZERO3
            if T_VEC:
                s = (hist[k, C_T], hist[k, C_T + 1], hist[k, C_T + 2])
            phi = 0.0
            if TWISTING:
                phi = hist[k, C_PHI]
            delta_old = hist[k, C_DELTA]
            x_old = delta_old
            if N_STATE:
                x_old = hist[k, C_N]
            rate_old = 0.0
            if DAMPING:
                rate_old = hist[k, C_RATE]
            if detaches(p, delta):
                # break: the stored energy of the last state is lost, less the work the pair's last
                # force and torques do in this step (trapezoid rule, as velocity Verlet sees it)
                lost = normal_energy(p, x_old)
                if POINTERS:
                    # the springs of the last state: its pointers (stored, before this step's rotation)
                    # and its normal, from the separation a step ago, r - dt dv (the drift of velocity
                    # Verlet), not this step's rotated pointers and new normal (an O(dt) error per break)
                    ox = dx - dt * dvx
                    oy = dy - dt * dvy
                    oz = dz - dt * dvz
                    od = math.sqrt(ox * ox + oy * oy + oz * oz)
                    lost += springs(p, (hist[k, C_P], hist[k, C_P + 1], hist[k, C_P + 2]),
                                    (hist[k, C_P + 3], hist[k, C_P + 4], hist[k, C_P + 5]),
                                    (ox / od, oy / od, oz / od), ri, rj)
                if T_VEC:
                    lost += t_energy(p, s)
                if TWISTING:
                    lost += w_energy(p, phi)
                work = 0.5 * (dt * (fc[k, 0] * dvx + fc[k, 1] * dvy + fc[k, 2] * dvz)
                              + ti[k, 0] * thix + ti[k, 1] * thiy + ti[k, 2] * thiz
                              + tj[k, 0] * thjx + tj[k, 1] * thjy + tj[k, 2] * thjz)
                res = lost - work
                gone = True
                if MIDPOINT:
                    gone = res >= 0.0 or must_detach(p, delta)
                if gone:
                    if LEDGER:
                        diss[row, D_N] += res
                    for a in range(3):
                        fc[k, a] = 0.0
                        ti[k, a] = 0.0
                        tj[k, a] = 0.0
                    return 0
        else:
            # creation at delta >= 0 (or seeded): pointers along the line of centres
            ni = (-n[0], -n[1], -n[2])
            nj = n
            s = ZERO3
            phi = 0.0
            x_old = FRESH
            rate_old = 0.0
            if touching == 2:
                delta_old = delta  # seeded contact: no approach speed
            else:
                # overlap at the start of this step, from the relative displacement dt * dv. Not
                # clamped at 0: a pair that already overlaps at t = 0 then gets its real normal
                # velocity as damping rate, not delta/dt (a spurious kick and loss ~ 1/dt)
                ex = dx - dt * dvx
                ey = dy - dt * dvy
                ez = dz - dt * dvz
                delta_old = rsum - math.sqrt(ex * ex + ey * ey + ez * ez)
        x = normal_state(p, delta, x_old)
        fn = normal_force(p, x)
        if made:
            # stored energy appears (-U_N: the snap-in), less the work of the new force during this
            # step (trapezoid, half the step): keeps the ledger exact
            work = 0.0
            if touching != 2:
                work = 0.5 * fn * (delta_old - delta)
            res = -(normal_energy(p, x) + work)
            if MIDPOINT:
                if touching == 0 and res < 0.0 and delta_old < 0.0:
                    return 0  # mid-point rule: make it next step
            if LEDGER:
                if BOOK_SEEDED or touching != 2:
                    diss[row, D_N] += res
        if T_VEC:
            load = friction_load(p, delta, x)
        if DAMPING:
            rate = (delta - delta_old) / dt  # backward difference: correct across moving images
            fn += damping_force(p, rate)
            if LEDGER:
                diss[row, D_D] += damping_dissipation(p, rate, rate_old, made, dt)
            hist[k, C_RATE] = rate
        f = scale(fn, n)
        tqi = ZERO3
        tqj = ZERO3
        # inelastic pointer corrections, sliding then rolling (W07 appendix). Each books the drop of
        # all spring energy it causes less the spring energy of the excess: that is yield force x slip,
        # the work velocity Verlet's trapezoid rule actually removes (docs/model.md, "ledger").
        if T_PTR:
            if POLY:
                mi, mj, excess = t_yield(p, ni, nj, n, ri, rj)
            else:
                mi, mj, excess = t_yield(p, ni, nj, n)
            if excess > 0.0:
                if LEDGER:
                    diss[row, D_T] += (springs(p, ni, nj, n, ri, rj) - springs(p, mi, mj, n, ri, rj)
                                       - t_excess(p, excess))
                ni = mi
                nj = mj
        if R_PTR:
            if POLY:
                mi, mj, excess = r_yield(p, ni, nj, ri, rj)
            else:
                mi, mj, excess = r_yield(p, ni, nj)
            if excess > 0.0:
                if LEDGER:
                    diss[row, D_R] += (springs(p, ni, nj, n, ri, rj) - springs(p, mi, mj, n, ri, rj)
                                       - r_excess(p, excess))
                ni = mi
                nj = mj
        if T_PTR:
            if POLY:
                fs, tsi, tsj = t_force(p, ni, nj, n, d, ri, rj)
            else:
                fs, tsi, tsj = t_force(p, ni, nj, n, d)
            f = add(f, fs)
            tqi = add(tqi, tsi)
            tqj = add(tqj, tsj)
        if T_VEC:
            s, fs, tsi, tsj, slip = t_spring(p, s, made, n, d, (dvx, dvy, dvz), (thix, thiy, thiz),
                                             (thjx, thjy, thjz), dt, load)
            if LEDGER:
                diss[row, D_T] += slip
            f = add(f, fs)
            tqi = add(tqi, tsi)
            tqj = add(tqj, tsj)
        if R_PTR:
            tr = r_torque(p, ni, nj)
            tqi = add(tqi, tr)
            tqj = sub(tqj, tr)
        if TWISTING:
            phi += (thix - thjx) * n[0] + (thiy - thjy) * n[1] + (thiz - thjz) * n[2]
            clipped = w_yield(p, phi)
            if LEDGER:
                diss[row, D_W] += w_dissipation(p, phi, clipped)
            phi = clipped
            tw = w_torque(p, phi)
            tqi = axpy(-tw, n, tqi)
            tqj = axpy(tw, n, tqj)
            hist[k, C_PHI] = phi
        if POINTERS:
            hist[k, C_P] = ni[0]
            hist[k, C_P + 1] = ni[1]
            hist[k, C_P + 2] = ni[2]
            hist[k, C_P + 3] = nj[0]
            hist[k, C_P + 4] = nj[1]
            hist[k, C_P + 5] = nj[2]
        if T_VEC:
            hist[k, C_T] = s[0]
            hist[k, C_T + 1] = s[1]
            hist[k, C_T + 2] = s[2]
        hist[k, C_DELTA] = delta
        if N_STATE:
            hist[k, C_N] = x
        for a in range(3):
            fc[k, a] = f[a]
            ti[k, a] = tqi[a]
            tj[k, a] = tqj[a]
        return 1

    return unique_njit(pair, law, effects | ({"poly"} if POLY else set()), LEDGER)


def build_energy(law, effects, params_type=None):
    """The stored-energy kernel ``energy(p, k, hist, dx, dy, dz, out)`` per ``law.stored_channels``
    (with ``params_type``, the polydisperse one: ``energy(p, k, hist, dx, dy, dz, out, ri, rj)``)."""
    L = _Layout(law, effects)
    POLY = params_type is not None
    pair_params = build_pair_params(law, params_type) if POLY else _absent
    T_PTR, T_VEC, R_PTR, TWISTING, POINTERS = L.t_ptr, L.t_vec, L.r_ptr, L.twisting, L.pointers
    N_STATE = bool(L.normal.history)
    C_P, C_N, C_T, C_PHI = L.c_ptr, L.c_n, L.c_t, L.c_phi
    S_N, S_T, S_R, S_W = (L.s[s] for s in ("normal", "tangential", "rolling", "twisting"))
    normal_energy = L.role("normal", "energy")
    t_energy = L.role("tangential", "energy", POLY)
    r_energy = L.role("rolling", "energy")
    w_energy = L.role("twisting", "energy")

    def energy(p0, k, hist, dx, dy, dz, out, ri=0.0, rj=0.0):
        if POLY:
            p = pair_params(p0, ri, rj)
            rsum = ri + rj
        else:
            p = p0
            rsum = 2.0 * p0.r0
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        n = (dx / d, dy / d, dz / d)
        ni = n
        nj = n
        if POINTERS:
            ni = (hist[k, C_P], hist[k, C_P + 1], hist[k, C_P + 2])
            nj = (hist[k, C_P + 3], hist[k, C_P + 4], hist[k, C_P + 5])
        if N_STATE:
            out[S_N] += normal_energy(p, hist[k, C_N])
        else:
            out[S_N] += normal_energy(p, rsum - d)
        if T_PTR:
            if POLY:
                out[S_T] += t_energy(p, ni, nj, n, ri, rj)
            else:
                out[S_T] += t_energy(p, ni, nj, n)
        if T_VEC:
            out[S_T] += t_energy(p, (hist[k, C_T], hist[k, C_T + 1], hist[k, C_T + 2]))
        if R_PTR:
            out[S_R] += r_energy(p, ni, nj)
        if TWISTING:
            out[S_W] += w_energy(p, hist[k, C_PHI])

    return unique_njit(energy, law, effects | ({"poly"} if POLY else set()), True)
