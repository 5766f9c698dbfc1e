"""Hertz + DMT adhesion and a Coulomb-limited linear (Mindlin) tangential spring: two parts, composed with
granular_fw's ``ViscousDamping`` into ``DMTMindlin``. Conventions of ``granular_fw.contact.jkr_dt``:
n = (x_i - x_j)/d, delta = 2 r0 - d (> 0 compresses), F_N > 0 repulsive, R = r0/2, E* = E / [2 (1 - nu^2)].

Normal (Derjaguin-Muller-Toporov), F_a = 2 pi w R with w = 2 gamma::

    F_N = (4/3) E* sqrt(R) delta^(3/2) - F_a,   U_N = (8/15) E* sqrt(R) delta^(5/2) - F_a delta   (delta >= 0)
    F_N = -F_a,                                 U_N = -F_a delta                                  (delta < 0)

U_N is continuous at delta = 0 but F_N jumps by F_a; velocity Verlet integrates the jump with an
O(F_a v dt) error per crossing, which the composer books ("normal"). Make/break (the mid-point rule):
a contact is made in the first step with delta >= 0 *and* a booked residual >= 0, broken in the first
step with delta < 0 *and* a residual >= 0 (for the adhesive part the residuals are +-F_a times the
mid-step overlap), and always once delta < -delta_eq, which bounds ``interaction_range()``. Seeded
contacts are taken as given, nothing booked.

Tangential: spring s (history, lab frame), lever arm d/2 on both sides (angular momentum exact)::

    s <- |s| P_n(s)/|P_n(s)| turned about n by (th_i + th_j).n/2,  s <- s + P_n[dt dv - (d/2)(th_i + th_j) x n]
    |k_t s| <= mu F_H (F_H the Hertz load),  F_t,i = -k_t s,  T_i = T_j = -(d/2) n x F_t,i,  U_t = k_t |s|^2 / 2

k_t = 8 G* a_eq (Mindlin at the equilibrium contact radius, constant so U_t is a potential). A Coulomb
clip s = c t of the trial spring t = a + ds books k_t (1 - c)(a.t + c|t|^2)/2: yield force x slip.
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
from numba import njit

from granular_fw.contact.compose import ComposedContactModel, NormalPart, TangentialPart, parameter
from granular_fw.contact.parts import ViscousDamping
from granular_fw.contact.vec import add, axpy, cross, dot, scale, sub


# ---------------------------------------------------------------- DMT normal part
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


@njit(inline="always")
def dmt_detaches(p, delta):
    return delta < 0.0


@njit(inline="always")
def dmt_must_detach(p, delta):
    return delta < -p.delta_break


@njit(inline="always")
def dmt_friction_load(p, delta, x):
    return hertz_load(p, delta)


class DMTNormal(NormalPart):
    """Hertz + DMT adhesion; no history (the state is the overlap). Mid-point make/break rule."""

    midpoint_rule = True
    book_seeded = False
    names = {"detaches": "dmt_detaches", "must_detach": "dmt_must_detach", "friction_load": "dmt_friction_load"}
    normal_force = staticmethod(normal_force)
    normal_energy = staticmethod(normal_energy)
    dmt_detaches = staticmethod(dmt_detaches)
    dmt_must_detach = staticmethod(dmt_must_detach)
    dmt_friction_load = staticmethod(dmt_friction_load)

    @staticmethod
    def adhesion_force(model):
        """F_a = 2 pi w R with w = 2 gamma [N] (4/3 of the JKR pull-off force 3 pi gamma R)."""
        return 2.0 * math.pi * (2.0 * model.material.surface_energy) * model.constants.reduced_radius

    @staticmethod
    def hertz_coefficient(model):
        c = model.constants
        return 4.0 / 3.0 * c.reduced_youngs_modulus * math.sqrt(c.reduced_radius)

    @classmethod
    def equilibrium_overlap(cls, model):
        """delta_eq with F_N(delta_eq) = 0 [m]: (4/3) E* sqrt(R) delta^(3/2) = F_a."""
        return (cls.adhesion_force(model) / cls.hertz_coefficient(model)) ** (2.0 / 3.0)

    @classmethod
    def stiffness(cls, model):
        """dF_N/d delta at delta_eq = 2 E* sqrt(R) delta_eq^(1/2) [N/m]."""
        return 1.5 * cls.hertz_coefficient(model) * math.sqrt(cls.equilibrium_overlap(model))

    @classmethod
    def contact_radius(cls, model):
        return math.sqrt(model.constants.reduced_radius * cls.equilibrium_overlap(model))

    @classmethod
    def interaction_range(cls, model):
        return 2.0 * model.radius + cls.equilibrium_overlap(model)

    @classmethod
    def frequency(cls, model):
        """The normal mode at 4 delta_eq: sqrt(2 k_n/m), k_n growing as delta^(1/2)."""
        return math.sqrt(2.0 * 2.0 * cls.stiffness(model) / model.mass)

    @classmethod
    def param_values(cls, model):
        h = cls.hertz_coefficient(model)
        return dict(delta_break=cls.equilibrium_overlap(model), hertz=h, hertz_energy=0.4 * h,
                    f_adh=cls.adhesion_force(model))


# ---------------------------------------------------------------- Mindlin / Coulomb tangential part
@njit
def friction_limit(p, load):
    """Largest tangential spring force |k_t s| (Coulomb): mu F_H."""
    return p.mu * load


@njit
def carry_spring(s, n, twist):
    """Carry the spring with the pair: project on the new tangent plane keeping |s|, then turn it
    about n by ``twist`` (the mean spin angle of the two bodies about n). Norm preserving."""
    s2 = dot(s, s)
    if s2 == 0.0:
        return s
    t = axpy(-dot(s, n), n, s)
    t2 = dot(t, t)
    if t2 == 0.0:
        return (0.0, 0.0, 0.0)
    t = scale(math.sqrt(s2 / t2), t)
    return axpy(math.sin(twist), cross(n, t), scale(math.cos(twist), t))


@njit(inline="always")
def mindlin_spring(p, s, made, n, d, dv, thi, thj, dt, load):
    """The new spring, F_t,i, T_i, T_j and the Coulomb slip's dissipation (see the module docstring)."""
    th = add(thi, thj)
    carried = (0.0, 0.0, 0.0)
    if not made:
        carried = carry_spring(s, n, 0.5 * dot(th, n))
        du = sub(scale(dt, dv), scale(0.5 * d, cross(th, n)))
        s = add(carried, axpy(-dot(du, n), n, du))
    smax = friction_limit(p, load) / p.k_tan
    s2 = dot(s, s)
    dissipated = 0.0
    if s2 > smax * smax:
        # Coulomb: s = c t (t the trial spring, a the carried old one). The trapezoid work of the spring
        # force is -k (a + s).(t - a)/2, the stored energy changes by k (|s|^2 - |a|^2)/2, so k (1 - c)
        # (a.t + c |t|^2)/2 leaves: >= 0 whenever |a| <= s_max (a step where a load drop makes it
        # negative books 0)
        c = smax / math.sqrt(s2)
        dissipated = max(0.5 * p.k_tan * (1.0 - c) * (dot(carried, s) + c * s2), 0.0)
        s = scale(c, s)
    ft = scale(-p.k_tan, s)
    tq = scale(-0.5 * d, cross(n, ft))
    return s, ft, tq, tq, dissipated


@njit(inline="always")
def mindlin_energy(p, s):
    return 0.5 * p.k_tan * dot(s, s)


class MindlinCoulomb(TangentialPart):
    """Linear spring k_t = 8 G* a_eq (a_eq: the normal part's equilibrium contact radius), Coulomb limit
    mu F_load (the normal part's ``friction_load``: the Hertz load for DMT)."""

    effect = "tangential"
    history = ("spring_x", "spring_y", "spring_z")
    dissipation = ("tangential",)
    stored = ("tangential",)
    fields = {"friction_coefficient": parameter(0.3)}
    names = {"spring": "mindlin_spring", "energy": "mindlin_energy"}
    mindlin_spring = staticmethod(mindlin_spring)
    mindlin_energy = staticmethod(mindlin_energy)

    @staticmethod
    def stiffness(model):
        return 8.0 * model.constants.reduced_shear_modulus * model.normal.contact_radius(model)

    @classmethod
    def frequency(cls, model):
        return math.sqrt(7.0 * cls.stiffness(model) / model.mass)

    @classmethod
    def param_values(cls, model):
        return dict(k_tan=cls.stiffness(model), mu=model.friction_coefficient)


# ---------------------------------------------------------------- the law
@attrs.frozen(kw_only=True)
class DMTMindlin(ComposedContactModel):
    """Hertz + DMT adhesion, normal damping, a Coulomb-limited linear tangential spring; t_c, dt: the composer's.

    Parameters
    ----------
    material : Material or preset name ("ice", "silicate"); uses r0, rho, gamma (w = 2 gamma), E, nu
    damping_ratio : zeta >= 0, fraction of critical damping of the pair at the equilibrium overlap
    friction_coefficient : mu >= 0, Coulomb coefficient on the Hertz load
    """

    name: ClassVar[str] = "dmt_mindlin"
    normal = DMTNormal
    damping = ViscousDamping
    tangential = MindlinCoulomb
    hertz_load = staticmethod(hertz_load)

    adhesion_force = property(DMTNormal.adhesion_force)
    hertz_coefficient = property(DMTNormal.hertz_coefficient)
    equilibrium_overlap = property(DMTNormal.equilibrium_overlap)
    normal_stiffness = property(DMTNormal.stiffness)
    tangential_stiffness = property(MindlinCoulomb.stiffness)
    damping_constant = property(lambda self: ViscousDamping.param_values(self)["damping"])

    def contact_breaking_energy(self):
        """E_b = (8/5) F_a delta_eq [J]: the work to pull a contact apart quasi-statically from delta_eq to the
        break at -delta_eq (F_N = F_H - F_a; (2/5) F_a delta_eq of Hertz work back, F_a delta_eq on each side
        of touching). The kinetic check of the compression and the breaking-speed bounds of the defaults use
        it (v_break = sqrt(2 E_b / m0) = 8.4 m/s for ice)."""
        return 1.6 * self.adhesion_force * self.equilibrium_overlap

    def network_sound_speed(self, phi):
        """T19 Eq. 10, sqrt(E / (rho r0^3)) phi, E_roll -> E: rolling is free here, and loose networks of freely rolling
        spheres (coordination < 4) lack linear rigidity. Erring slow, E = min > 0 of E_t = (mu F_a)^2 / (2 k_t) (spring
        at the Coulomb limit, load F_a), E_b = (8/5) F_a delta_eq (breaking); ice: E_roll / 146. See docs/tensile.md"""
        e_t = (self.friction_coefficient * self.adhesion_force) ** 2 / (2.0 * self.tangential_stiffness)
        e = min(e for e in (e_t, 1.6 * self.adhesion_force * self.equilibrium_overlap) if e > 0.0)
        return math.sqrt(e / (self.density * self.radius**3)) * phi
