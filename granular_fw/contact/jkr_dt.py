"""JKR normal force + Dominik-Tielens / Wada et al. (2007) tangential springs.

The monomer interaction of Tatsuuma, Kataoka & Tanaka (2019, "T19") section 2.1, as implemented by
Wada et al. (2007, "W07") and Seizinger's dustsimulation. Every equation is written out in
``docs/model.md`` next to the test that checks it. Conventions: n_c = (x_i - x_j)/|x_i - x_j|,
delta = 2 r0 - d (> 0 compresses), F_N > 0 repulsive, reduced radius R = r0/2 in every JKR quantity.

Sub-kernels (static, ``@njit``) a subclass may override one at a time:

* ``jkr_root``        u = a/a0 from delta/delta0 = 3u^2 - 2u^(1/2) (stable branch)          W07 / B.2
* ``normal_force``    F_N = 4 F_c (u^3 - u^(3/2))                                          W07 / B.1
* ``normal_energy``   U_N = 4 6^(1/3) F_c delta_c [(4/5)u^5 - (4/3)u^(7/2) + (1/3)u^2]     B.3
* ``sliding_yield`` / ``sliding_force``: zeta = r0[dn - (dn.n)n], F_i = -k_s Lambda zeta   C.1/C.3
* ``rolling_yield`` / ``rolling_torque``: xi = R(n_i + n_j), T_i = -k_r R^2 n_i x n_j      C.1/C.3
* ``twisting_yield``  |phi| <= phi_crit (both signs)                                        C.4
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
import numpy as np
from numba import njit

from ..materials import Material, derived, material as _preset
from ._vec import add, axpy, cross, dot, norm, normalize, rotate, scale, sub
from .base import ContactModel

SIX_THIRD = 6.0 ** (1.0 / 3.0)
X_BREAK = 6.0 ** (-1.0 / 3.0)  # sqrt(u) at the breaking point u = 6^(-2/3)

# per-contact history columns
H_NIX, H_NIY, H_NIZ, H_NJX, H_NJY, H_NJZ, H_PHI, H_DELTA, H_ROOT, H_RATE = range(10)


def _material_converter(value):
    if isinstance(value, str):
        return _preset(value)
    if isinstance(value, Material):
        return value
    raise TypeError(f"material must be a Material or a preset name, got {value!r}")


def _nonneg(instance, attribute, value):
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{attribute.name} must be finite and >= 0, got {value!r}")


_BUILD_COUNT = [0]


def _unique_njit(fn, cls, effects, ledger):
    """njit a built closure under a name unique to its class, effects and flags: numba/LLVM aborted
    when many same-named closures were compiled into one process (seen with > 12 scene variants)."""
    _BUILD_COUNT[0] += 1
    tag = "_".join(sorted(effects)) + ("_ledger" if ledger else "")
    fn.__name__ = f"{fn.__name__}_{cls.__name__}_{tag}_{_BUILD_COUNT[0]}"
    fn.__qualname__ = fn.__name__
    return njit(fn)


# ---------------------------------------------------------------- sub-kernels
@njit
def jkr_root(p, delta, x):
    """x = sqrt(a/a0) solving 3x^4 - 2x = delta/delta0 on the stable branch x >= 6^(-1/3).

    Newton from the previous root (warm start). g is convex for x > 0, so from any start right of
    the breaking point the iteration lands right of the root and then decreases monotonically.
    """
    t = delta * p.inv_delta0
    if x <= X_BREAK * 1.0001:
        x = 1.0 + max(t, 0.0)
    for _ in range(100):
        x2 = x * x
        g = 3.0 * x2 * x2 - 2.0 * x - t
        gp = 12.0 * x2 * x - 2.0
        step = g / gp
        x -= step
        if abs(step) <= 1e-9 * x:  # quadratic convergence: the error left is ~2 step^2 ~ 1e-18
            break
    return max(x, X_BREAK)

@njit
def normal_force(p, x):
    """F_N = 4 F_c (u^3 - u^(3/2)), u = x^2 (positive repulsive)."""
    x3 = x * x * x
    return 4.0 * p.f_c * (x3 * x3 - x3)

@njit
def normal_energy(p, x):
    """U_N = 4 6^(1/3) F_c delta_c [(4/5)u^5 - (4/3)u^(7/2) + (1/3)u^2], zero when separated."""
    x2 = x * x
    x4 = x2 * x2
    x3 = x2 * x
    return p.u_scale * x4 * (0.8 * x3 * x3 - (4.0 / 3.0) * x3 + 1.0 / 3.0)

# ---------------------------------------------------------------- sliding
@njit
def sliding_displacement(p, ni, nj, n):
    """zeta = r0 [dn - (dn.n_c) n_c], dn = n_i - n_j; returns (zeta, dn.n_c)."""
    dn = sub(ni, nj)
    dnn = dot(dn, n)
    return scale(p.r0, axpy(-dnn, n, dn)), dnn

@njit
def sliding_yield(p, ni, nj, n):
    """W07 pointer correction: if |zeta| > xi_s,crit move both pointers back to the yield surface."""
    zeta, dnn = sliding_displacement(p, ni, nj, n)
    zn = norm(zeta)
    if zn > p.xi_s:
        s = 1.0 - p.xi_s / zn
        delta = scale(s, zeta)
        dl = s * zn
        dh = scale(1.0 / dl, delta)
        ai = 1.0 / (1.0 - dot(ni, dh) ** 2)
        aj = 1.0 / (1.0 - dot(nj, dh) ** 2)
        return normalize(axpy(-ai / (2.0 * p.r0), delta, ni)), normalize(axpy(aj / (2.0 * p.r0), delta, nj)), zn - p.xi_s
    return ni, nj, 0.0

@njit
def sliding_energy(p, ni, nj, n):
    zeta, dnn = sliding_displacement(p, ni, nj, n)
    return 0.5 * p.k_s * dot(zeta, zeta)

@njit
def sliding_force(p, ni, nj, n, d):
    """F_s,i = -k_s Lambda zeta, Lambda = -(dn.n_c) r0/d; T_s,i = -k_s r0 n_i x zeta,
    T_s,j = +k_s r0 n_j x zeta (exact gradients of U_s = k_s |zeta|^2 / 2)."""
    zeta, dnn = sliding_displacement(p, ni, nj, n)
    lam = -dnn * p.r0 / d
    f = scale(-p.k_s * lam, zeta)
    kr = p.k_s * p.r0
    return f, scale(-kr, cross(ni, zeta)), scale(kr, cross(nj, zeta))

# ---------------------------------------------------------------- rolling
@njit
def rolling_yield(p, ni, nj):
    """W07 pointer correction: if |xi| > xi_crit, n_k <- normalize(n_k - alpha_k Delta / r0)."""
    R = p.reduced_radius
    xi = scale(R, add(ni, nj))
    xn = norm(xi)
    if xn > p.xi_r:
        s = 1.0 - p.xi_r / xn
        delta = scale(s, xi)
        dh = scale(1.0 / (s * xn), delta)
        ai = 1.0 / (1.0 - dot(ni, dh) ** 2)
        aj = 1.0 / (1.0 - dot(nj, dh) ** 2)
        return normalize(axpy(-ai / p.r0, delta, ni)), normalize(axpy(-aj / p.r0, delta, nj)), xn - p.xi_r
    return ni, nj, 0.0

@njit
def rolling_energy(p, ni, nj):
    """U_r = k_r |xi|^2 / 2, xi = R (n_i + n_j)."""
    s = add(ni, nj)
    return 0.5 * p.k_r * p.reduced_radius**2 * dot(s, s)

@njit
def rolling_torque(p, ni, nj):
    """T_r,i = -k_r R^2 (n_i x n_j); T_r,j = -T_r,i."""
    return scale(-p.k_r * p.reduced_radius**2, cross(ni, nj))

# ---------------------------------------------------------------- twisting
@njit
def twisting_yield(p, phi):
    """Clip |phi| to phi_t,crit = 1/(16 pi) for both signs (REF clips only phi > 0: a bug)."""
    if phi > p.phi_t:
        return p.phi_t
    if phi < -p.phi_t:
        return -p.phi_t
    return phi



@attrs.frozen(kw_only=True)
class JKRDominikTielens(ContactModel):
    """JKR-DT monomer contact (T19 section 2.1).

    Parameters
    ----------
    material : Material or preset name ("ice", "silicate")
    damping_coefficient : k_n of T19 Eq. 5 (sign corrected), c = k_n m0 / t_c. Fiducial 0.01.
    twist_shear : G_t in k_t = (16/3) G_t a0^3: "half" (G/2, default), "full" (G) or "reduced" (G*).
    """

    name: ClassVar[str] = "jkr_dt"
    effects: ClassVar[tuple] = ("normal", "damping", "sliding", "rolling", "twisting")
    history_fields: ClassVar[tuple] = (
        "pointer_i_x", "pointer_i_y", "pointer_i_z",
        "pointer_j_x", "pointer_j_y", "pointer_j_z",
        "twist_angle", "previous_overlap", "sqrt_contact_radius_ratio", "previous_overlap_rate",
    )
    dissipation_channels: ClassVar[tuple] = ("normal", "damping", "sliding", "rolling", "twisting")
    stored_channels: ClassVar[tuple] = ("normal", "sliding", "rolling", "twisting")
    uses_relative_velocity: ClassVar[bool] = True

    material: Material = attrs.field(default="ice", converter=_material_converter)
    damping_coefficient: float = attrs.field(default=0.01, converter=float, validator=_nonneg)
    twist_shear: str = attrs.field(default="half")
    _constants: object = attrs.field(init=False, repr=False, eq=False, alias="_constants")

    @twist_shear.validator
    def _check_twist(self, attribute, value):
        if value not in ("half", "full", "reduced"):
            raise ValueError(f"twist_shear must be 'half', 'full' or 'reduced', got {value!r}")

    def __attrs_post_init__(self):
        object.__setattr__(self, "_constants", derived(self.material, self.twist_shear))

    @property
    def constants(self):
        return self._constants

    @property
    def radius(self):
        return self.material.radius

    @property
    def mass(self):
        return self.constants.mass

    def interaction_range(self):
        c = self.constants
        return 2.0 * c.r0 + c.delta_c

    def default_dt(self):
        """0.1 t_c (model_spec A.4: T19's "0.7 t_c" is a slip; its 1.9e-11 s is 0.1 t_c)."""
        return 0.1 * self.constants.collision_time

    def max_stable_dt(self):
        """1/omega_slide, omega_slide = sqrt(7 k_s / m0): the stiffest single-contact mode (relative
        tangential motion with both spins). Velocity Verlet needs omega dt < 2; the factor 2 of margin
        covers monomers with several contacts. Ice: 8.7e-11 s = 0.45 t_c, so T19's 0.7 t_c is refused."""
        c = self.constants
        return 1.0 / math.sqrt(7.0 * c.k_slide / c.mass)

    def param_values(self):
        c = self.constants
        return dict(
            r0=c.r0,
            contact_distance_sq=(2.0 * c.r0) ** 2,
            delta0=c.delta0,
            inv_delta0=1.0 / c.delta0,
            delta_c=c.delta_c,
            f_c=c.critical_force,
            u_scale=4.0 * SIX_THIRD * c.critical_force * c.delta_c,
            damping=self.damping_coefficient * c.mass / c.collision_time,
            k_s=c.k_slide,
            k_r=c.k_roll,
            k_t=c.k_twist,
            xi_s=c.xi_slide_crit,
            xi_r=c.xi_roll_crit,
            phi_t=c.phi_twist_crit,
            reduced_radius=c.reduced_radius,
        )

    # sub-kernels: override one in a subclass to change one effect
    jkr_root = staticmethod(jkr_root)
    normal_force = staticmethod(normal_force)
    normal_energy = staticmethod(normal_energy)
    sliding_yield = staticmethod(sliding_yield)
    sliding_energy = staticmethod(sliding_energy)
    sliding_force = staticmethod(sliding_force)
    rolling_yield = staticmethod(rolling_yield)
    rolling_energy = staticmethod(rolling_energy)
    rolling_torque = staticmethod(rolling_torque)
    twisting_yield = staticmethod(twisting_yield)

    # ---------------------------------------------------------------- kernels for the engine
    def build_pair_kernel(self, effects, ledger=True):
        effects = self.check_effects(effects)
        LEDGER = bool(ledger)
        cls = type(self)
        DAMPING = "damping" in effects
        SLIDING = "sliding" in effects
        ROLLING = "rolling" in effects
        TWISTING = "twisting" in effects
        jkr_root = cls.jkr_root
        normal_force = cls.normal_force
        normal_energy = cls.normal_energy
        sliding_yield = cls.sliding_yield
        sliding_energy = cls.sliding_energy
        sliding_force = cls.sliding_force
        rolling_yield = cls.rolling_yield
        rolling_energy = cls.rolling_energy
        rolling_torque = cls.rolling_torque
        twisting_yield = cls.twisting_yield

        def springs(p, ni, nj, n):
            e = 0.0
            if SLIDING:
                e += sliding_energy(p, ni, nj, n)
            if ROLLING:
                e += rolling_energy(p, ni, nj)
            return e

        springs = _unique_njit(springs, cls, effects, LEDGER)

        def pair(p, k, touching, hist, dx, dy, dz, dvx, dvy, dvz,
                 thix, thiy, thiz, thjx, thjy, thjz, dt, fc, ti, tj, diss, row):
            d2 = dx * dx + dy * dy + dz * dz
            if touching == 0 and d2 > p.contact_distance_sq:
                return 0
            d = math.sqrt(d2)
            n = (dx / d, dy / d, dz / d)
            delta = 2.0 * p.r0 - d
            if touching == 1:
                if delta < -p.delta_c:
                    # break: the normal energy at the last state and the springs' energy are lost
                    ni = rotate((hist[k, 0], hist[k, 1], hist[k, 2]), (thix, thiy, thiz))
                    nj = rotate((hist[k, 3], hist[k, 4], hist[k, 5]), (thjx, thjy, thjz))
                    if LEDGER:
                        # stored energy at the last state is lost, less the work the pair's last
                        # force and torques do in this step (trapezoid rule, as velocity Verlet sees it)
                        lost = normal_energy(p, hist[k, H_ROOT]) + springs(p, ni, nj, n)
                        if TWISTING:
                            lost += 0.5 * p.k_t * hist[k, H_PHI] ** 2
                        work = 0.5 * (dt * (fc[k, 0] * dvx + fc[k, 1] * dvy + fc[k, 2] * dvz)
                                      + ti[k, 0] * thix + ti[k, 1] * thiy + ti[k, 2] * thiz
                                      + tj[k, 0] * thjx + tj[k, 1] * thjy + tj[k, 2] * thjz)
                        diss[row, 0] += lost - work
                    for a in range(3):
                        fc[k, a] = 0.0
                        ti[k, a] = 0.0
                        tj[k, a] = 0.0
                    return 0
                ni = rotate((hist[k, 0], hist[k, 1], hist[k, 2]), (thix, thiy, thiz))
                nj = rotate((hist[k, 3], hist[k, 4], hist[k, 5]), (thjx, thjy, thjz))
                phi = hist[k, H_PHI]
                delta_old = hist[k, H_DELTA]
                x = jkr_root(p, delta, hist[k, H_ROOT])
            else:
                # creation at delta >= 0 (or forced): pointers along the line of centres
                ni = (-n[0], -n[1], -n[2])
                nj = n
                phi = 0.0
                x = jkr_root(p, delta, 1.0)
                if touching == 2:
                    delta_old = delta  # seeded contact: no approach speed
                else:
                    # overlap at the start of this step, from the relative displacement dt * dv. Not
                    # clamped at 0: a pair that already overlaps at t = 0 then gets its real normal
                    # velocity as damping rate, not delta/dt (a spurious kick and loss ~ 1/dt)
                    ex = dx - dt * dvx
                    ey = dy - dt * dvy
                    ez = dz - dt * dvz
                    delta_old = 2.0 * p.r0 - math.sqrt(ex * ex + ey * ey + ez * ez)
                if LEDGER:
                    # snap-in from a = 0 (0.8466 F_c delta_c at delta = 0), less the work of the new
                    # force during this step (trapezoid, half the step): keeps the ledger exact
                    work = 0.0
                    if touching != 2:
                        work = 0.5 * normal_force(p, x) * (delta_old - delta)
                    diss[row, 0] -= normal_energy(p, x) + work
            fn = normal_force(p, x)
            if DAMPING:
                rate = (delta - delta_old) / dt  # backward difference: correct across moving images
                fn += p.damping * rate
                if LEDGER:
                    # c dt (3 r^2 + r_old^2)/4: the trapezoid work of the damping force over the step
                    # plus (r - r_old)^2/4 >= 0, so the booking is never negative and closes to O(dt^2)
                    rate_old = rate if touching != 1 else hist[k, H_RATE]
                    diss[row, 1] += p.damping * dt * 0.25 * (3.0 * rate * rate + rate_old * rate_old)
                hist[k, H_RATE] = rate
            f = scale(fn, n)
            tqi = (0.0, 0.0, 0.0)
            tqj = (0.0, 0.0, 0.0)
            # inelastic pointer corrections, sliding then rolling (W07 appendix). Each books the drop of
            # all spring energy it causes less (1/2) k excess^2: that is yield force x slip, which is
            # the work velocity Verlet's trapezoid rule actually removes (docs/model.md, "ledger").
            if SLIDING:
                mi, mj, excess = sliding_yield(p, ni, nj, n)
                if excess > 0.0:
                    if LEDGER:
                        diss[row, 2] += springs(p, ni, nj, n) - springs(p, mi, mj, n) - 0.5 * p.k_s * excess * excess
                    ni = mi
                    nj = mj
            if ROLLING:
                mi, mj, excess = rolling_yield(p, ni, nj)
                if excess > 0.0:
                    if LEDGER:
                        diss[row, 3] += springs(p, ni, nj, n) - springs(p, mi, mj, n) - 0.5 * p.k_r * excess * excess
                    ni = mi
                    nj = mj
            if SLIDING:
                fs, tsi, tsj = sliding_force(p, ni, nj, n, d)
                f = add(f, fs)
                tqi = add(tqi, tsi)
                tqj = add(tqj, tsj)
            if ROLLING:
                tr = rolling_torque(p, ni, nj)
                tqi = add(tqi, tr)
                tqj = sub(tqj, tr)
            if TWISTING:
                phi += (thix - thjx) * n[0] + (thiy - thjy) * n[1] + (thiz - thjz) * n[2]
                clipped = twisting_yield(p, phi)
                if LEDGER:
                    # = k_t phi_c (|phi| - phi_c): yield torque x slip, as for the springs above
                    excess = abs(phi) - abs(clipped)
                    diss[row, 4] += 0.5 * p.k_t * (phi * phi - clipped * clipped - excess * excess)
                phi = clipped
                tqi = axpy(-p.k_t * phi, n, tqi)
                tqj = axpy(p.k_t * phi, n, tqj)
            hist[k, 0] = ni[0]
            hist[k, 1] = ni[1]
            hist[k, 2] = ni[2]
            hist[k, 3] = nj[0]
            hist[k, 4] = nj[1]
            hist[k, 5] = nj[2]
            hist[k, H_PHI] = phi
            hist[k, H_DELTA] = delta
            hist[k, H_ROOT] = x
            for a in range(3):
                fc[k, a] = f[a]
                ti[k, a] = tqi[a]
                tj[k, a] = tqj[a]
            return 1

        return _unique_njit(pair, cls, effects, LEDGER)

    def build_energy_kernel(self, effects):
        effects = self.check_effects(effects)
        cls = type(self)
        SLIDING = "sliding" in effects
        ROLLING = "rolling" in effects
        TWISTING = "twisting" in effects
        normal_energy = cls.normal_energy
        sliding_energy = cls.sliding_energy
        rolling_energy = cls.rolling_energy

        def energy(p, k, hist, dx, dy, dz, out):
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            n = (dx / d, dy / d, dz / d)
            ni = (hist[k, 0], hist[k, 1], hist[k, 2])
            nj = (hist[k, 3], hist[k, 4], hist[k, 5])
            out[0] += normal_energy(p, hist[k, H_ROOT])
            if SLIDING:
                out[1] += sliding_energy(p, ni, nj, n)
            if ROLLING:
                out[2] += rolling_energy(p, ni, nj)
            if TWISTING:
                out[3] += 0.5 * p.k_t * hist[k, H_PHI] ** 2

        return _unique_njit(energy, cls, effects, True)
