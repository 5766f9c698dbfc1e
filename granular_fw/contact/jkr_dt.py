"""JKR normal force + Dominik-Tielens / Wada et al. (2007) tangential springs, composed from parts.

The monomer interaction of Tatsuuma, Kataoka & Tanaka (2019, "T19") section 2.1, as implemented by
Wada et al. (2007, "W07") and Seizinger's dustsimulation. Every equation is written out in
``docs/model.md`` next to the test that checks it. Conventions: n_c = (x_i - x_j)/|x_i - x_j|,
delta = 2 r0 - d (> 0 compresses), F_N > 0 repulsive, reduced radius R = r0/2 in every JKR quantity.

Parts (``granular_fw.contact.parts``): ``JKRNormal``, ``Eq5Damping``, ``DTSliding``, ``DTRolling``,
``DTTwisting``; the pair kernel is written by ``granular_fw.contact.assemble``. Sub-kernels (static,
``@njit``) a subclass may override one at a time:

* ``jkr_root``        u = a/a0 from delta/delta0 = 3u^2 - 2u^(1/2) (stable branch)          W07 / B.2
* ``normal_force``    F_N = 4 F_c (u^3 - u^(3/2))                                          W07 / B.1
* ``normal_energy``   U_N = 4 6^(1/3) F_c delta_c [(4/5)u^5 - (4/3)u^(7/2) + (1/3)u^2]     B.3
* ``sliding_yield`` / ``sliding_force`` / ``sliding_energy``: zeta = r0[dn - (dn.n)n], F_i = -k_s Lambda zeta
* ``rolling_yield`` / ``rolling_torque`` / ``rolling_energy``: xi = R(n_i + n_j), T_i = -k_r R^2 n_i x n_j
* ``twisting_yield``  |phi| <= phi_crit (both signs); ``twisting_torque``, ``twisting_energy``  C.4
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
import numpy as np

from ..physics import compressive_strength_eq9, sound_speed_eq10, tensile_strength_eq33
from .compose import ComposedContactModel
from .parts.damping import Eq5Damping
from .parts.dt import (DTRolling, DTSliding, DTTwisting, rolling_energy, rolling_torque, rolling_yield,
                       sliding_energy, sliding_force, sliding_yield, twisting_yield)
from .parts.jkr import SIX_THIRD, X_BREAK, JKRNormal, jkr_root, normal_energy, normal_force

__all__ = ["JKRDominikTielens", "SIX_THIRD", "X_BREAK", "jkr_root", "normal_energy", "normal_force"]


@attrs.frozen(kw_only=True)
class JKRDominikTielens(ComposedContactModel):
    """JKR-DT monomer contact (T19 section 2.1).

    Parameters
    ----------
    material : Material or preset name ("ice", "silicate")
    damping_coefficient : k_n of T19 Eq. 5 (sign corrected), c = k_n m0 / t_c. Fiducial 0.01.
    twist_shear : G_t in k_t = (16/3) G_t a0^3: "half" (G/2, default), "full" (G) or "reduced" (G*).
    """

    name: ClassVar[str] = "jkr_dt"
    normal = JKRNormal
    damping = Eq5Damping
    tangential = DTSliding
    rolling = DTRolling
    twisting = DTTwisting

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

    def default_dt(self):
        """0.1 t_c (model_spec A.4: T19's "0.7 t_c" is a slip; its 1.9e-11 s is 0.1 t_c)."""
        return 0.1 * self.collision_time()

    def max_stable_dt(self):
        """1/omega_slide, omega_slide = sqrt(7 k_s / m0): the stiffest single-contact mode (relative
        tangential motion with both spins). Velocity Verlet needs omega dt < 2; the factor 2 of margin
        covers monomers with several contacts. Ice: 8.7e-11 s = 0.45 t_c, so T19's 0.7 t_c is refused."""
        c = self.constants
        return 1.0 / math.sqrt(7.0 * c.k_slide / c.mass)

    # --- the protocol's scales (ContactModel) -----------------------------------------------------
    # The closed forms hold for T19's own parts. A subclass that replaces a part or overrides one of its
    # roles gets the scale from its own roles instead (ComposedContactModel, contact/scales.py): a JKR-DT
    # with 10x softer rolling has sqrt(10) x lower c_s,eff and 10x lower Eq. 9, not T19's.
    @classmethod
    def shipped(cls, slot) -> bool:
        """True when ``slot`` holds JKR-DT's own part with JKR-DT's own roles (the closed forms apply)."""
        part = getattr(JKRDominikTielens, slot)
        if getattr(cls, slot) is not part:
            return False
        return all(cls.kernel(slot, r) is JKRDominikTielens.kernel(slot, r) for r in part.roles())

    def collision_time(self):
        """t_c = 0.95 r0^(7/6) rho^(1/2) / (gamma^(1/6) E*^(1/3)) (T19 Eq. 6, W07); 1.9365e-10 s for ice.
        It is 1/omega_0 of the normal oscillation about equilibrium, omega_0^2 = k_eq / (m0/2) with
        k_eq = 1.2 E* a0: sqrt(m0 / (2.4 E* a0)) has the prefactor 0.9536 (0.4 % above Eq. 6's 0.95).
        Another normal part: its own sqrt((m0/2) / k_eq)."""
        if type(self).shipped("normal"):
            return self.constants.collision_time
        return super().collision_time()

    def rolling_barrier_energy(self):
        """E_roll = 6 pi^2 gamma r0 xi_crit (T19 Eq. 1) with T19's rolling; else measured from the roles."""
        if type(self).shipped("rolling"):
            return self.constants.rolling_energy
        return super().rolling_barrier_energy()

    def network_sound_speed(self, phi):
        """c_s,eff = sqrt(E_roll / (rho r0^3)) phi, E_roll = 6 pi^2 gamma r0 xi_crit (T19 Eq. 10 and Eq. 1):
        a network whose softest restructuring mode is rolling; 21.77 phi m/s for ice. Another rolling part
        or role: Eq. 10 with its own E_roll (``rolling_barrier_energy``)."""
        if type(self).shipped("rolling"):
            return float(sound_speed_eq10(self.material, phi))
        return super().network_sound_speed(phi)

    def contact_breaking_energy(self):
        """E_break = 1.54 F_c delta_c (W07 Eq. 18 with the JKR hysteresis; 6.1e-17 J for ice, 1.2e-17 J for
        silicate at r0 = 0.6 um). Another normal part or role: measured along its own roles."""
        if type(self).shipped("normal"):
            return self.constants.breaking_energy
        return super().contact_breaking_energy()

    def tensile_strength_prediction(self, phi):
        """P_max = 0.12 F_c / r0^2 phi^1.8 (T19 Eq. 33); 8.96e3 Pa for ice at phi = 0.1. Another normal part
        or role: Eq. 33 with its own pull-off force."""
        if type(self).shipped("normal"):
            return tensile_strength_eq33(self.material, phi)
        f = self.pull_off_force()
        return None if f is None else 0.12 * f / self.radius**2 * np.asarray(phi, dtype=float) ** 1.8

    def compressive_strength_prediction(self, phi):
        """P_comp = E_roll phi^3 / r0^3 (K13b; T19 Eq. 9 with T19's E_roll); with another rolling part or
        role its own E_roll."""
        if type(self).shipped("rolling"):
            return compressive_strength_eq9(self.material, phi)
        e = self.rolling_barrier_energy()
        return None if e is None else e * np.asarray(phi, dtype=float) ** 3 / self.radius**3


# per-contact history columns, by name
(H_NIX, H_NIY, H_NIZ, H_NJX, H_NJY, H_NJZ, H_PHI, H_DELTA, H_ROOT, H_RATE) = (
    JKRDominikTielens.history_fields.index(f) for f in (
        "pointer_i_x", "pointer_i_y", "pointer_i_z", "pointer_j_x", "pointer_j_y", "pointer_j_z",
        "twist_angle", "previous_overlap", "sqrt_contact_radius_ratio", "previous_overlap_rate"))
