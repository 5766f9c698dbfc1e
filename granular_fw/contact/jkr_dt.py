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
        return 0.1 * self.constants.collision_time

    def max_stable_dt(self):
        """1/omega_slide, omega_slide = sqrt(7 k_s / m0): the stiffest single-contact mode (relative
        tangential motion with both spins). Velocity Verlet needs omega dt < 2; the factor 2 of margin
        covers monomers with several contacts. Ice: 8.7e-11 s = 0.45 t_c, so T19's 0.7 t_c is refused."""
        c = self.constants
        return 1.0 / math.sqrt(7.0 * c.k_slide / c.mass)


# per-contact history columns, by name
(H_NIX, H_NIY, H_NIZ, H_NJX, H_NJY, H_NJZ, H_PHI, H_DELTA, H_ROOT, H_RATE) = (
    JKRDominikTielens.history_fields.index(f) for f in (
        "pointer_i_x", "pointer_i_y", "pointer_i_z", "pointer_j_x", "pointer_j_y", "pointer_j_z",
        "twist_angle", "previous_overlap", "sqrt_contact_radius_ratio", "previous_overlap_rate"))
