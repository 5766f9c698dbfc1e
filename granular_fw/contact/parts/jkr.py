"""JKR normal force with hysteresis (W07 / T19 section 2.1; docs/model.md "Normal force").

With u = a/a0 and x = sqrt(u): delta/delta0 = 3x^4 - 2x, F_N = 4 F_c (u^3 - u^(3/2)) (positive
repulsive), U_N = 4 6^(1/3) F_c delta_c [(4/5)u^5 - (4/3)u^(7/2) + (1/3)u^2]. The state x is kept per
contact (Newton from the previous root). A contact is made at delta >= 0 and broken at delta < -delta_c.
"""

from __future__ import annotations

from numba import njit

from ..compose import NormalPart

SIX_THIRD = 6.0 ** (1.0 / 3.0)
X_BREAK = 6.0 ** (-1.0 / 3.0)  # sqrt(u) at the breaking point u = 6^(-2/3)


CHEBYSHEV_STEP = 1e-5  # |s| / x and |s g''/g'| below which one Chebyshev step is the root to round-off


@njit
def jkr_root(p, delta, x):
    """x = sqrt(a/a0) solving g(x) = 3x^4 - 2x - delta/delta0 = 0 on the stable branch x >= 6^(-1/3).

    From the previous root (warm start) with s = g/g' the Newton step and r = s g''/g': if
    |s| <= 1e-5 x and |r| <= 1e-5 (a contact between steps, away from the breaking point where g' = 0),
    one Chebyshev step x - s - (g''/2g') s^2: third order, one division, error (2 c2^2 - c3) s^3 with
    c_k = g^(k)/(k! g'), which these bounds keep below 1e-15 x. Else (a new contact, a fast approach,
    the end of the branch) Newton to convergence: g is convex for x > 0, so from any start right of the
    breaking point the iteration lands right of the root and then decreases monotonically.
    Kernel k2 (k1: the Newton loop only; tests/test_kernel_k2.py).
    """
    t = delta * p.inv_delta0
    if x <= X_BREAK * 1.0001:
        x = 1.0 + max(t, 0.0)
    x2 = x * x
    g = 3.0 * x2 * x2 - 2.0 * x - t
    inv = 1.0 / (12.0 * x2 * x - 2.0)
    step = g * inv
    half_r = 18.0 * x2 * inv * step  # (g''/2g') s, g'' = 36 x^2
    if abs(step) <= CHEBYSHEV_STEP * x and abs(half_r) <= 0.5 * CHEBYSHEV_STEP:
        return max(x - step - half_r * step, X_BREAK)
    x -= step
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


@njit(inline="always")
def jkr_detaches(p, delta):
    """Snap-off at delta < -delta_c."""
    return delta < -p.delta_c


@njit(inline="always")
def jkr_friction_load(p, delta, x):
    """|F_N + 2 F_c| (Thornton & Yin 1991; LAMMPS's JKR F_n,crit): >= F_c on the stable branch."""
    return abs(normal_force(p, x) + 2.0 * p.f_c)


class JKRNormal(NormalPart):
    """JKR normal force; state: x = sqrt(a/a0) ("sqrt_contact_radius_ratio")."""

    history = ("sqrt_contact_radius_ratio",)
    fresh_state = 1.0  # Newton starts a new contact from a = a0
    names = {"state": "jkr_root", "detaches": "jkr_detaches", "friction_load": "jkr_friction_load"}
    jkr_root = staticmethod(jkr_root)
    normal_force = staticmethod(normal_force)
    normal_energy = staticmethod(normal_energy)
    jkr_detaches = staticmethod(jkr_detaches)
    jkr_friction_load = staticmethod(jkr_friction_load)
    # a0 ~ R^(2/3): delta0, delta_c ~ R^(1/3), F_c = 3 pi gamma R, U_N's scale F_c delta_c ~ R^(4/3)
    pair_scaling = {"delta0": (1 / 3, 0), "inv_delta0": (-1 / 3, 0), "delta_c": (1 / 3, 0), "f_c": (1, 0),
                    "u_scale": (4 / 3, 0)}

    @classmethod
    def param_values(cls, model):
        c = model.constants
        return dict(delta0=c.delta0, inv_delta0=1.0 / c.delta0, delta_c=c.delta_c, f_c=c.critical_force,
                    u_scale=4.0 * SIX_THIRD * c.critical_force * c.delta_c)

    @classmethod
    def interaction_range(cls, model):
        c = model.constants
        return 2.0 * c.r0 + c.delta_c

    @classmethod
    def stiffness(cls, model):
        """(6/5) F_c / delta0 (B.1)."""
        c = model.constants
        return 1.2 * c.critical_force / c.delta0

    @classmethod
    def contact_radius(cls, model):
        return model.constants.a0
