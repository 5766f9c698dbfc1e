"""Dominik-Tielens / Wada et al. (2007) sliding, rolling and twisting springs with inelastic yields.

Body-fixed contact pointers n_i, n_j (the composer's shared "pointer" history) turn with the spins.
Sliding zeta = r0 [dn - (dn.n)n], dn = n_i - n_j (C.1); rolling xi = R (n_i + n_j); twisting
phi = integral of (omega_i - omega_j).n dt. Forces and torques are exact gradients of
U = k_s|zeta|^2/2 + k_r|xi|^2/2 + k_t phi^2/2 (C.3); a yield moves the pointers back to the yield
surface (W07 appendix) or clips phi (C.4). Constants from ``model.constants`` (docs/model.md).
"""

from __future__ import annotations

import math

from numba import njit

from .._vec import add, axpy, cross, dot, normalize, scale, sub
from ..compose import RollingPart, TangentialPart, TwistingPart


# ---------------------------------------------------------------- the shared pointer slip
@njit(inline="always")
def pointer_slip(v, v2, limit, ni, nj):
    """A displacement v (|v|^2 = v2) past its yield ``limit``: the slip Delta = (1 - limit/|v|) v that puts it
    back on the yield surface, W07's factors alpha_k = 1/(1 - (n_k . Delta/|Delta|)^2) by which each pointer
    must move for its projection to take its share of Delta, and the excess |v| - limit. Each yield below
    moves the pointers by its own multiples of alpha_k Delta."""
    vn = math.sqrt(v2)
    s = 1.0 - limit / vn
    delta = scale(s, v)
    dh = scale(1.0 / (s * vn), delta)
    ai = 1.0 / (1.0 - dot(ni, dh) ** 2)
    aj = 1.0 / (1.0 - dot(nj, dh) ** 2)
    return delta, ai, aj, vn - limit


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
    z2 = dot(zeta, zeta)
    if z2 > p.xi_s * p.xi_s:  # compared squared: the root is paid only when the yield fires
        delta, ai, aj, excess = pointer_slip(zeta, z2, p.xi_s, ni, nj)
        return normalize(axpy(-ai / (2.0 * p.r0), delta, ni)), normalize(axpy(aj / (2.0 * p.r0), delta, nj)), excess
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


@njit(inline="always")
def sliding_excess_energy(p, excess):
    return 0.5 * p.k_s * excess * excess


# unequal spheres (polydisperse scenes): the contact points sit at r_i n_i and r_j n_j (Dominik & Tielens
# 1995, 1997; W07 section 2.2 with r0 -> each sphere's own radius); with r_i = r_j = r0 these are the
# kernels above (the monodisperse build keeps those, bitwise)
@njit
def sliding_displacement_pair(p, ni, nj, n, ri, rj):
    """zeta = w - (w.n_c) n_c with w = r_i n_i - r_j n_j; returns (zeta, w.n_c)."""
    w = sub(scale(ri, ni), scale(rj, nj))
    wn = dot(w, n)
    return axpy(-wn, n, w), wn


@njit
def sliding_yield_pair(p, ni, nj, n, ri, rj):
    """W07's correction for unequal spheres: dn_i = -dn_j = -Delta/(r_i + r_j) (the same alpha factors),
    which takes the slip Delta off zeta and leaves xi = R (n_i + n_j) unchanged, as W07's equal-sphere
    correction (Delta/(2 r0) each) does. Moving each contact point by Delta/2 instead (r_i dn_i = -Delta/2)
    would change xi by R Delta (1/r_j - 1/r_i)/2: the sliding slip would load the rolling spring."""
    zeta, wn = sliding_displacement_pair(p, ni, nj, n, ri, rj)
    z2 = dot(zeta, zeta)
    if z2 > p.xi_s * p.xi_s:
        delta, ai, aj, excess = pointer_slip(zeta, z2, p.xi_s, ni, nj)
        rs = ri + rj
        return normalize(axpy(-ai / rs, delta, ni)), normalize(axpy(aj / rs, delta, nj)), excess
    return ni, nj, 0.0


@njit
def sliding_energy_pair(p, ni, nj, n, ri, rj):
    zeta, wn = sliding_displacement_pair(p, ni, nj, n, ri, rj)
    return 0.5 * p.k_s * dot(zeta, zeta)


@njit
def sliding_force_pair(p, ni, nj, n, d, ri, rj):
    """Exact gradients of U_s = k_s |zeta|^2/2 for unequal spheres: F_s,i = -k_s Lambda zeta with
    Lambda = -(w.n_c)/d; T_s,i = -k_s r_i n_i x zeta, T_s,j = +k_s r_j n_j x zeta."""
    zeta, wn = sliding_displacement_pair(p, ni, nj, n, ri, rj)
    f = scale(p.k_s * wn / d, zeta)
    return f, scale(-p.k_s * ri, cross(ni, zeta)), scale(p.k_s * rj, cross(nj, zeta))


class DTSliding(TangentialPart):
    """Sliding spring k_s = 8 G* a0 on the pointers, yield at |zeta| = xi_s,crit = (2 - nu) a0 / (16 pi)."""

    effect = "sliding"
    pointers = True
    dissipation = ("sliding",)
    stored = ("sliding",)
    names = {"yield": "sliding_yield", "energy": "sliding_energy", "force": "sliding_force",
             "excess": "sliding_excess_energy"}
    sliding_yield = staticmethod(sliding_yield)
    sliding_energy = staticmethod(sliding_energy)
    sliding_force = staticmethod(sliding_force)
    sliding_excess_energy = staticmethod(sliding_excess_energy)
    pair_scaling = {"k_s": (2 / 3, 0), "xi_s": (2 / 3, 0)}  # k_s = 8 G* a0, xi_s ~ a0 ~ R^(2/3)
    pair_roles = {"yield": "sliding_yield_pair", "energy": "sliding_energy_pair", "force": "sliding_force_pair"}
    sliding_yield_pair = staticmethod(sliding_yield_pair)
    sliding_energy_pair = staticmethod(sliding_energy_pair)
    sliding_force_pair = staticmethod(sliding_force_pair)

    @classmethod
    def param_values(cls, model):
        c = model.constants
        return dict(k_s=c.k_slide, xi_s=c.xi_slide_crit)

    @classmethod
    def frequency(cls, model):
        """sqrt(7 k_s / m0): relative tangential motion with both spins."""
        c = model.constants
        return math.sqrt(7.0 * c.k_slide / c.mass)


# ---------------------------------------------------------------- rolling
@njit
def rolling_yield(p, ni, nj):
    """W07 pointer correction: if |xi| > xi_crit, n_k <- normalize(n_k - alpha_k Delta / r0)."""
    R = p.reduced_radius
    xi = scale(R, add(ni, nj))
    x2 = dot(xi, xi)
    if x2 > p.xi_r * p.xi_r:  # compared squared: the root is paid only when the yield fires
        delta, ai, aj, excess = pointer_slip(xi, x2, p.xi_r, ni, nj)
        return normalize(axpy(-ai / p.r0, delta, ni)), normalize(axpy(-aj / p.r0, delta, nj)), excess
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


@njit(inline="always")
def rolling_excess_energy(p, excess):
    return 0.5 * p.k_r * excess * excess


@njit
def rolling_yield_pair(p, ni, nj, ri, rj):
    """W07's rolling correction for unequal spheres: n_k <- normalize(n_k - alpha_k Delta / r_k), which takes
    Delta off xi = R (n_i + n_j) (R (1/r_i + 1/r_j) = 1) and leaves the sliding displacement
    r_i n_i - r_j n_j unchanged, as the equal-sphere correction (Delta/r0 each) does."""
    xi = scale(p.reduced_radius, add(ni, nj))
    x2 = dot(xi, xi)
    if x2 > p.xi_r * p.xi_r:
        delta, ai, aj, excess = pointer_slip(xi, x2, p.xi_r, ni, nj)
        return normalize(axpy(-ai / ri, delta, ni)), normalize(axpy(-aj / rj, delta, nj)), excess
    return ni, nj, 0.0


class DTRolling(RollingPart):
    """Rolling spring k_r = 4 F_c / R on the pointers, yield at |xi| = xi_crit (the material's)."""

    effect = "rolling"
    dissipation = ("rolling",)
    stored = ("rolling",)
    names = {"excess": "rolling_excess_energy"}
    rolling_yield = staticmethod(rolling_yield)
    rolling_energy = staticmethod(rolling_energy)
    rolling_torque = staticmethod(rolling_torque)
    rolling_excess_energy = staticmethod(rolling_excess_energy)
    # k_r = 4 F_c / R does not depend on R; energy and torque read R alone, the yield each sphere's radius
    pair_scaling = {"k_r": (0, 0), "xi_r": (0, 0), "reduced_radius": (1, 0)}
    pair_roles = {"yield": "rolling_yield_pair"}
    rolling_yield_pair = staticmethod(rolling_yield_pair)

    @classmethod
    def param_values(cls, model):
        c = model.constants
        return dict(k_r=c.k_roll, xi_r=c.xi_roll_crit, reduced_radius=c.reduced_radius)

    @classmethod
    def frequency(cls, model):
        """sqrt(2 k_r R^2 / I): counter-rotation."""
        c = model.constants
        return math.sqrt(2.0 * c.k_roll * c.reduced_radius**2 / c.moment_of_inertia)


# ---------------------------------------------------------------- twisting
@njit
def twisting_yield(p, phi):
    """Clip |phi| to phi_t,crit = 1/(16 pi) for both signs (REF clips only phi > 0: a bug)."""
    if phi > p.phi_t:
        return p.phi_t
    if phi < -p.phi_t:
        return -p.phi_t
    return phi


@njit(inline="always")
def twisting_energy(p, phi):
    return 0.5 * p.k_t * phi**2


@njit(inline="always")
def twisting_torque(p, phi):
    """T_t,i = -k_t phi n_c = -T_t,j."""
    return p.k_t * phi


@njit(inline="always")
def twisting_dissipation(p, phi, clipped):
    """k_t phi_c (|phi| - phi_c): yield torque x slip (the spring drop less k_t excess^2 / 2)."""
    excess = abs(phi) - abs(clipped)
    return 0.5 * p.k_t * (phi * phi - clipped * clipped - excess * excess)


def _twist_shear(instance, attribute, value):
    if value not in ("half", "full", "reduced"):
        raise ValueError(f"twist_shear must be 'half', 'full' or 'reduced', got {value!r}")


class DTTwisting(TwistingPart):
    """Twisting spring k_t = (16/3) G_t a0^3, G_t per ``twist_shear`` ("half": G/2, "full": G,
    "reduced": G*), clipped at |phi| = 1/(16 pi)."""

    effect = "twisting"
    history = ("twist_angle",)
    dissipation = ("twisting",)
    stored = ("twisting",)
    fields = {"twist_shear": dict(default="half", validator=_twist_shear, type=str)}
    derived_options = ("twist_shear",)
    twisting_yield = staticmethod(twisting_yield)
    twisting_energy = staticmethod(twisting_energy)
    twisting_torque = staticmethod(twisting_torque)
    twisting_dissipation = staticmethod(twisting_dissipation)
    pair_scaling = {"k_t": (2, 0), "phi_t": (0, 0)}  # k_t = (16/3) G_t a0^3 ~ R^2

    @classmethod
    def param_values(cls, model):
        c = model.constants
        return dict(k_t=c.k_twist, phi_t=c.phi_twist_crit)

    @classmethod
    def frequency(cls, model):
        """sqrt(2 k_t / I): counter-twist."""
        c = model.constants
        return math.sqrt(2.0 * c.k_twist / c.moment_of_inertia)
