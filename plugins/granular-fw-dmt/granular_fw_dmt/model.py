"""Hertz + DMT adhesion, normal viscous damping, linear (Mindlin) tangential spring with Coulomb friction.

Conventions as in ``granular_fw.contact.jkr_dt``: n = (x_i - x_j)/d, delta = 2 r0 - d (> 0 compresses),
F_N > 0 repulsive, reduced radius R = r0/2, reduced modulus E* = E / [2 (1 - nu^2)].

Normal (Derjaguin-Muller-Toporov)::

    F_N(delta) = (4/3) E* sqrt(R) delta^(3/2) - F_a        delta >= 0,   F_a = 2 pi w R,  w = 2 gamma
    F_N(delta) = -F_a                                      delta <  0    (only during a breaking step)
    U_N(delta) = (8/15) E* sqrt(R) delta^(5/2) - F_a delta  (and -F_a delta for delta < 0)

U_N is continuous at delta = 0, so in the continuum limit making and breaking a contact at delta = 0
costs nothing; the force, however, jumps by F_a. Velocity Verlet integrates a jump with an O(F_a v dt)
error per crossing, which the pair kernel books exactly ("normal" dissipation channel).

Make/break rule (the discrete hysteresis, stated): a contact is made in the first step whose overlap
delta >= 0 *and* whose booked residual is >= 0, and broken in the first step whose overlap delta < 0
*and* whose booked residual is >= 0. For the adhesive part the residual is F_a (delta_old + delta_new)/2
(making) and -F_a (delta_old + delta_new)/2 (breaking), so this is a mid-point rule: the contact exists
during a step when the overlap at mid-step is >= 0. It costs at most one step of delay and makes every
booked event non-negative. A contact is always broken once delta < -delta_eq (the DMT equilibrium
overlap), which bounds ``interaction_range()`` = 2 r0 + delta_eq. Seeded contacts (``contacts=``) are
created as they are, with no booking.

Damping: F_d = c r, r = d(delta)/dt by backward difference of the stored overlap,
c = 2 zeta sqrt(m_red k_eq), m_red = m/2, k_eq = dF_N/d delta at delta_eq. Each step books
c dt (3 r^2 + r_old^2)/4 >= 0, which exceeds the trapezoid work c dt (r_old + r) r/2 by
c dt (r - r_old)^2/4: O(dt^2), never negative, and without the O(dt) transient c dt r^2/4 of the
plain c r^2 dt. The making step books the trapezoid c dt r^2/2 exactly.

Tangential: spring vector s (history, lab frame) of the slip of i relative to j at the contact point,
lever arm d/2 on both sides so angular momentum is conserved to round-off::

    s <- |s| P_n(s)/|P_n(s)|, then turned about n by the mean spin angle (theta_i + theta_j).n / 2
    s <- s + P_n[dt dv - (d/2)(theta_i + theta_j) x n]
    |k_t s| <= mu F_H  (Coulomb, F_H = (4/3) E* sqrt(R) delta^(3/2): the Hertz load on the contact area)
    F_t,i = -k_t s,   T_i = T_j = -(d/2) n x F_t,i,   U_t = k_t |s|^2 / 2

k_t = 8 G* a_eq (Mindlin's stiffness at the equilibrium contact radius a_eq = sqrt(R delta_eq), kept
constant so that U_t is an exact potential). A Coulomb clip s = c t of the trial spring t = a + ds
(a the carried old spring) books k_t (1 - c)(a.t + c|t|^2)/2 ("tangential"): the stored-energy drop
less the trapezoid work velocity Verlet actually does, i.e. yield force x slip, not the larger
k_t (|t|^2 - |s|^2)/2, whose excess k_t |t - s|^2/2 per step would leave an O(dt) ledger error.
At breaking, the stored energy of the last state minus the trapezoid work of the last force and torques
in this step is booked ("normal"), exactly as the reference model does.
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
from numba import njit

from granular_fw.contact._vec import add, axpy, cross, dot, scale, sub
from granular_fw.contact.base import ContactModel
from granular_fw.materials import Material, derived, material as _preset

H_SX, H_SY, H_SZ, H_DELTA, H_RATE = range(5)


def _material_converter(value):
    if isinstance(value, str):
        return _preset(value)
    if isinstance(value, Material):
        return value
    raise TypeError(f"material must be a Material or a preset name, got {value!r}")


def _nonneg(instance, attribute, value):
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{attribute.name} must be finite and >= 0, got {value!r}")


# ---------------------------------------------------------------- sub-kernels (override one at a time)
@njit
def hertz_load(p, delta):
    """F_H = (4/3) E* sqrt(R) delta^(3/2) for delta > 0, else 0 (the compressive load on the contact)."""
    if delta <= 0.0:
        return 0.0
    return p.hertz * delta * math.sqrt(delta)


@njit
def normal_force(p, delta):
    """F_N = F_H - F_a (positive repulsive)."""
    return hertz_load(p, delta) - p.f_adh


@njit
def normal_energy(p, delta):
    """U_N = (8/15) E* sqrt(R) delta^(5/2) - F_a delta; -F_a delta for delta < 0 (dU/d delta = F_N)."""
    u = -p.f_adh * delta
    if delta > 0.0:
        u += p.hertz_energy * delta * delta * math.sqrt(delta)
    return u


@njit
def friction_limit(p, load):
    """Largest tangential spring force |k_t s| (Coulomb): mu F_H."""
    return p.mu * load


@njit
def carry_spring(s, n, twist):
    """Carry the spring with the pair: project on the new tangent plane keeping |s|, then turn it
    about n by ``twist`` (the mean spin angle of the two bodies about n). Norm preserving, so the
    stored tangential energy is unchanged."""
    s2 = dot(s, s)
    if s2 == 0.0:
        return s
    t = axpy(-dot(s, n), n, s)
    t2 = dot(t, t)
    if t2 == 0.0:
        return (0.0, 0.0, 0.0)
    t = scale(math.sqrt(s2 / t2), t)
    c = math.cos(twist)
    sn = math.sin(twist)
    return axpy(sn, cross(n, t), scale(c, t))


def _equilibrium(hertz, f_adh):
    """DMT equilibrium overlap: (4/3) E* sqrt(R) delta^(3/2) = F_a."""
    return (f_adh / hertz) ** (2.0 / 3.0)


@attrs.frozen(kw_only=True)
class DMTMindlin(ContactModel):
    """Hertz + DMT adhesion with normal damping and a Coulomb-limited linear tangential spring.

    Parameters
    ----------
    material : Material or preset name ("ice", "silicate"); uses r0, rho, gamma (w = 2 gamma), E, nu
    damping_ratio : zeta >= 0, fraction of critical damping of the pair at the equilibrium overlap
    friction_coefficient : mu >= 0, Coulomb coefficient on the Hertz load
    """

    name: ClassVar[str] = "dmt_mindlin"
    effects: ClassVar[tuple] = ("normal", "damping", "tangential")
    history_fields: ClassVar[tuple] = ("spring_x", "spring_y", "spring_z", "previous_overlap", "previous_rate")
    dissipation_channels: ClassVar[tuple] = ("normal", "damping", "tangential")
    stored_channels: ClassVar[tuple] = ("normal", "tangential")
    uses_relative_velocity: ClassVar[bool] = True

    material: Material = attrs.field(default="ice", converter=_material_converter)
    damping_ratio: float = attrs.field(default=0.05, converter=float, validator=_nonneg)
    friction_coefficient: float = attrs.field(default=0.3, converter=float, validator=_nonneg)

    # ------------------------------------------------------------ constants
    @property
    def constants(self):
        """The material's derived constants (JKR-DT set; E*, G*, R, m, t_c are shared)."""
        return derived(self.material)

    @property
    def radius(self):
        return self.material.radius

    @property
    def mass(self):
        return self.constants.mass

    @property
    def adhesion_force(self):
        """F_a = 2 pi w R with w = 2 gamma [N] (4/3 of the JKR pull-off force 3 pi gamma R)."""
        return 2.0 * math.pi * (2.0 * self.material.surface_energy) * self.constants.reduced_radius

    @property
    def hertz_coefficient(self):
        c = self.constants
        return 4.0 / 3.0 * c.reduced_youngs_modulus * math.sqrt(c.reduced_radius)

    @property
    def equilibrium_overlap(self):
        """delta_eq with F_N(delta_eq) = 0 [m]."""
        return _equilibrium(self.hertz_coefficient, self.adhesion_force)

    @property
    def normal_stiffness(self):
        """dF_N/d delta at delta_eq = 2 E* sqrt(R) delta_eq^(1/2) [N/m]."""
        return 1.5 * self.hertz_coefficient * math.sqrt(self.equilibrium_overlap)

    @property
    def tangential_stiffness(self):
        """k_t = 8 G* a_eq, a_eq = sqrt(R delta_eq) [N/m]."""
        c = self.constants
        return 8.0 * c.reduced_shear_modulus * math.sqrt(c.reduced_radius * self.equilibrium_overlap)

    @property
    def damping_constant(self):
        """c = 2 zeta sqrt((m/2) k_eq) [kg/s]."""
        return 2.0 * self.damping_ratio * math.sqrt(0.5 * self.mass * self.normal_stiffness)

    def interaction_range(self):
        return 2.0 * self.radius + self.equilibrium_overlap

    def default_dt(self):
        """0.1 t_c of the material (the same step as jkr_dt, so the two models compare step for step)."""
        return 0.1 * self.constants.collision_time

    def max_stable_dt(self):
        """1/omega for the stiffer of the tangential mode (sqrt(7 k_t/m), spins included) and the
        normal mode at 4 delta_eq (sqrt(2 k_n/m), k_n growing as delta^(1/2))."""
        w_t = math.sqrt(7.0 * self.tangential_stiffness / self.mass)
        w_n = math.sqrt(2.0 * 2.0 * self.normal_stiffness / self.mass)
        return 1.0 / max(w_t, w_n)

    def param_values(self):
        r0 = self.radius
        return dict(
            r0=r0,
            contact_distance_sq=(2.0 * r0) ** 2,
            delta_break=self.equilibrium_overlap,
            hertz=self.hertz_coefficient,
            hertz_energy=0.4 * self.hertz_coefficient,
            f_adh=self.adhesion_force,
            damping=self.damping_constant,
            k_t=self.tangential_stiffness,
            mu=self.friction_coefficient,
        )

    hertz_load = staticmethod(hertz_load)
    normal_force = staticmethod(normal_force)
    normal_energy = staticmethod(normal_energy)
    friction_limit = staticmethod(friction_limit)
    carry_spring = staticmethod(carry_spring)

    # ------------------------------------------------------------ kernels
    def build_pair_kernel(self, effects, ledger=True):
        effects = self.check_effects(effects)
        LEDGER = bool(ledger)
        DAMPING = "damping" in effects
        TANGENTIAL = "tangential" in effects
        cls = type(self)
        hertz_load = cls.hertz_load
        normal_force = cls.normal_force
        normal_energy = cls.normal_energy
        friction_limit = cls.friction_limit
        carry_spring = cls.carry_spring

        @njit
        def pair(p, k, touching, hist, dx, dy, dz, dvx, dvy, dvz,
                 thix, thiy, thiz, thjx, thjy, thjz, dt, fc, ti, tj, diss, row):
            d2 = dx * dx + dy * dy + dz * dz
            if touching == 0 and d2 > p.contact_distance_sq:
                return 0
            d = math.sqrt(d2)
            n = (dx / d, dy / d, dz / d)
            delta = 2.0 * p.r0 - d
            s = (0.0, 0.0, 0.0)
            rate_old = 0.0
            made = False
            if touching == 0:
                # overlap at the start of the step, from the exact drift dt * v(t + dt/2)
                ex = dx - dt * dvx
                ey = dy - dt * dvy
                ez = dz - dt * dvz
                delta_old = 2.0 * p.r0 - math.sqrt(ex * ex + ey * ey + ez * ez)
                # stored energy appears, less the trapezoid work of the new force in this step
                res = 0.5 * normal_force(p, delta) * (delta - delta_old) - normal_energy(p, delta)
                if res < 0.0 and delta_old < 0.0:
                    return 0  # mid-point rule: make it next step
                if LEDGER:
                    diss[row, 0] += res
                made = True
            elif touching == 2:
                delta_old = delta  # seeded: exists as given, nothing booked
                made = True
            else:
                delta_old = hist[k, H_DELTA]
                rate_old = hist[k, H_RATE]
                s = (hist[k, H_SX], hist[k, H_SY], hist[k, H_SZ])
                if delta < 0.0:
                    # stored energy of the last state is lost, less the trapezoid work of the last
                    # force and torques in this step (as velocity Verlet integrates it)
                    lost = normal_energy(p, delta_old)
                    if TANGENTIAL:
                        lost += 0.5 * p.k_t * dot(s, s)
                    work = 0.5 * (dt * (fc[k, 0] * dvx + fc[k, 1] * dvy + fc[k, 2] * dvz)
                                  + ti[k, 0] * thix + ti[k, 1] * thiy + ti[k, 2] * thiz
                                  + tj[k, 0] * thjx + tj[k, 1] * thjy + tj[k, 2] * thjz)
                    res = lost - work
                    if res >= 0.0 or delta < -p.delta_break:
                        if LEDGER:
                            diss[row, 0] += res
                        for a in range(3):
                            fc[k, a] = 0.0
                            ti[k, a] = 0.0
                            tj[k, a] = 0.0
                        return 0
            load = hertz_load(p, delta)
            fn = normal_force(p, delta)
            rate = (delta - delta_old) / dt
            if DAMPING:
                fn += p.damping * rate
                if LEDGER:
                    # the trapezoid work of F_d in this step is c dt (r_old + r) r / 2; booking
                    # c dt (3 r^2 + r_old^2) / 4 exceeds it by c dt (r - r_old)^2 / 4 >= 0, so the
                    # channel never decreases and the difference is O(dt^2) with no O(dt) transient
                    # (c r^2 dt would carry one of c dt r^2 / 4). On the making step F_d starts: r_old
                    # is 0 and the trapezoid c dt r^2 / 2 is booked exactly.
                    if made:
                        diss[row, 1] += 0.5 * p.damping * rate * rate * dt
                    else:
                        diss[row, 1] += 0.25 * p.damping * (3.0 * rate * rate + rate_old * rate_old) * dt
            f = scale(fn, n)
            tq = (0.0, 0.0, 0.0)
            if TANGENTIAL:
                th = (thix + thjx, thiy + thjy, thiz + thjz)
                carried = (0.0, 0.0, 0.0)
                if not made:
                    carried = carry_spring(s, n, 0.5 * dot(th, n))
                    du = sub(scale(dt, (dvx, dvy, dvz)), scale(0.5 * d, cross(th, n)))
                    s = add(carried, axpy(-dot(du, n), n, du))
                smax = friction_limit(p, load) / p.k_t
                s2 = dot(s, s)
                if s2 > smax * smax:
                    # Coulomb: s = c t with t the trial spring (carried old spring a plus the slip
                    # increment), c = s_max/|t|. The trapezoid work of the spring force in this step
                    # is -k (a + s).(t - a)/2 and the stored energy changes by k (|s|^2 - |a|^2)/2,
                    # so the energy that leaves is k (1 - c)(a.t + c |t|^2)/2: yield force x slip,
                    # >= 0 whenever |a| <= s_max (only a load drop with a slip reversal larger than
                    # the spring in one step could make it negative; such a step books 0).
                    c = smax / math.sqrt(s2)
                    if LEDGER:
                        dissipated = 0.5 * p.k_t * (1.0 - c) * (dot(carried, s) + c * s2)
                        if dissipated > 0.0:
                            diss[row, 2] += dissipated
                    s = scale(c, s)
                ft = scale(-p.k_t, s)
                f = add(f, ft)
                tq = scale(-0.5 * d, cross(n, ft))
            hist[k, H_SX] = s[0]
            hist[k, H_SY] = s[1]
            hist[k, H_SZ] = s[2]
            hist[k, H_DELTA] = delta
            hist[k, H_RATE] = rate
            for a in range(3):
                fc[k, a] = f[a]
                ti[k, a] = tq[a]
                tj[k, a] = tq[a]
            return 1

        return pair

    def build_energy_kernel(self, effects):
        effects = self.check_effects(effects)
        TANGENTIAL = "tangential" in effects
        normal_energy = type(self).normal_energy

        @njit
        def energy(p, k, hist, dx, dy, dz, out):
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            out[0] += normal_energy(p, 2.0 * p.r0 - d)
            if TANGENTIAL:
                out[1] += 0.5 * p.k_t * (hist[k, H_SX] ** 2 + hist[k, H_SY] ** 2 + hist[k, H_SZ] ** 2)

        return energy
