"""Normal damping parts: F_d = c d(delta)/dt, with r = d(delta)/dt by backward difference of the stored
overlap (correct across moving periodic images). They differ in c and in the first step's booking."""

from __future__ import annotations

import math

from numba import njit

from ..compose import DampingPart, parameter


@njit(inline="always")
def damping_force(p, rate):
    return p.damping * rate


@njit(inline="always")
def eq5_dissipation(p, rate, rate_old, made, dt):
    """c dt (3 r^2 + r_old^2)/4: the trapezoid work of the damping force over the step plus
    (r - r_old)^2/4 >= 0, so the booking is never negative and closes to O(dt^2); r_old = r on making."""
    ro = rate if made else rate_old
    return p.damping * dt * 0.25 * (3.0 * rate * rate + ro * ro)


class Eq5Damping(DampingPart):
    """T19 Eq. 5 with the sign corrected: c = k_n m0 / t_c (``damping_coefficient`` k_n, fiducial 0.01)."""

    history = ("previous_overlap_rate",)
    fields = {"damping_coefficient": parameter(0.01)}
    damping_force = staticmethod(damping_force)
    damping_dissipation = staticmethod(eq5_dissipation)
    # c = k_n 2 mu / t_c with t_c = sqrt(mu delta_c / F_c) (model_spec's Eq. 6 identity): mu^(1/2) R^(1/3)
    pair_scaling = {"damping": (1 / 3, 1 / 2)}

    @classmethod
    def param_values(cls, model):
        c = model.constants
        return dict(damping=model.damping_coefficient * c.mass / c.collision_time)

    @classmethod
    def is_null(cls, model):
        return model.damping_coefficient == 0.0


@njit(inline="always")
def viscous_dissipation(p, rate, rate_old, made, dt):
    """c dt (3 r^2 + r_old^2)/4, which exceeds the trapezoid work c dt (r_old + r) r/2 by
    c dt (r - r_old)^2/4 >= 0; on the making step F_d starts (r_old = 0): the trapezoid c dt r^2/2."""
    if made:
        return 0.5 * p.damping * rate * rate * dt
    return 0.25 * p.damping * (3.0 * rate * rate + rate_old * rate_old) * dt


class ViscousDamping(DampingPart):
    """c = 2 zeta sqrt((m0/2) k_eq): the fraction ``damping_ratio`` zeta of critical damping of the pair
    at the normal part's equilibrium stiffness k_eq."""

    history = ("previous_rate",)
    fields = {"damping_ratio": parameter(0.05)}
    damping_force = staticmethod(damping_force)
    damping_dissipation = staticmethod(viscous_dissipation)
    # c = 2 zeta sqrt(mu k_eq), k_eq ~ F_c / delta0 ~ R^(2/3) (JKR and DMT alike)
    pair_scaling = {"damping": (1 / 3, 1 / 2)}

    @classmethod
    def param_values(cls, model):
        return dict(damping=2.0 * model.damping_ratio * math.sqrt(0.5 * model.mass * model.normal.stiffness(model)))
