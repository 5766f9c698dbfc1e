"""Kernel k2 (granular_fw.engine.KERNEL_VERSION): the cheaper formulation of the same per-contact physics.

k2 changes round-off, not the model. These tests bound what it changes: the JKR root against a
reference root over the whole stable branch (0.01-10 delta0 and the hysteresis branch down to
-delta_c), the pointer rotation's drift of |n| and its error against the exact rotation, and the pair
forces and torques of k2 against k1's formulation (the k1 sub-kernels are written out below as the
reference) on a grid of overlaps, rotations and histories."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

import granular_fw as gf
from granular_fw.contact.vec import cross, normalize, rotate
from granular_fw.contact.parts.jkr import CHEBYSHEV_STEP, X_BREAK, jkr_root, normal_force
from granular_fw.engine import KERNEL_VERSION


# ------------------------------------------------------------------ k1's formulation, the reference
@njit
def root_k1(inv_delta0, delta, x):
    """k1: Newton from the previous root to |step| <= 1e-9 x."""
    t = delta * inv_delta0
    if x <= X_BREAK * 1.0001:
        x = 1.0 + max(t, 0.0)
    for _ in range(100):
        x2 = x * x
        step = (3.0 * x2 * x2 - 2.0 * x - t) / (12.0 * x2 * x - 2.0)
        x -= step
        if abs(step) <= 1e-9 * x:
            break
    return max(x, X_BREAK)


@njit
def rotate_k1(n, th):
    c1 = cross(th, n)
    c2 = cross(th, c1)
    return normalize((n[0] + c1[0] + 0.5 * c2[0], n[1] + c1[1] + 0.5 * c2[1], n[2] + c1[2] + 0.5 * c2[2]))


def reference_root(t):
    """The root of 3x^4 - 2x = t on x >= 6^(-1/3), by bisection in long double then Newton polish."""
    lo, hi = np.longdouble(X_BREAK), np.longdouble(max(2.0, (abs(t) / 3.0) ** 0.25 + 1.0))
    tt = np.longdouble(t)
    for _ in range(200):
        mid = (lo + hi) / 2
        if 3 * mid**4 - 2 * mid - tt > 0:
            hi = mid
        else:
            lo = mid
    x = (lo + hi) / 2
    return float(x)


def test_kernel_version_is_k2():
    assert KERNEL_VERSION == "k2"


def _branch():
    """t = delta/delta0 over 0.01-10 and the hysteresis branch down to the break, -delta_c/delta0."""
    t_break = 3.0 * X_BREAK**4 - 2.0 * X_BREAK  # = -delta_c/delta0 (the end of the stable branch)
    return np.concatenate([np.geomspace(0.01, 10.0, 120), np.linspace(t_break * 0.999999, 0.0, 120)]), t_break


@pytest.mark.parametrize("start", ["near", "threshold", "previous_step", "fresh"])
def test_jkr_root_matches_the_reference_over_the_branch(start):
    """Worst relative error of the k2 root, in units of the root's condition number: <= 4e-15 from a warm
    start one step away (the Chebyshev path), from the root of a 1 % different overlap (Newton path) and
    from a fresh contact."""
    ts, t_break = _branch()
    p = gf.JKRDominikTielens(material="ice").params()
    worst = 0.0
    for t in ts:
        xr = reference_root(t)
        if start == "near":
            x0 = xr * (1.0 + 3e-7)
        elif start == "threshold":  # the largest warm start the Chebyshev step takes
            x0 = xr * (1.0 + 0.9 * CHEBYSHEV_STEP)
        elif start == "previous_step":
            x0 = reference_root(t * 1.01 if t > 0 else max(t * 0.99, t_break))
        else:
            x0 = 1.0
        x = jkr_root(p, t / p.inv_delta0, x0)
        # the root's own condition |t / (x g'(x))| (353 at the end of the branch, where g' -> 0): the
        # round-off of t alone moves the exact root by that many ulp, for any method
        cond = max(1.0, abs(t) / (xr * abs(12.0 * xr**3 - 2.0)))
        worst = max(worst, abs(x - xr) / xr / cond)
    assert worst <= 4e-15, worst


def test_jkr_root_k2_against_k1():
    """Pair level: k2's root against k1's along a trajectory of small overlap changes (the warm starts the
    engine sees), force difference relative to F_c stated and bounded."""
    p = gf.JKRDominikTielens(material="ice").params()
    rng = np.random.default_rng(4)
    worst_x = worst_f = 0.0
    ts, t_break = _branch()
    for t in ts:
        x1 = x2 = reference_root(t)
        tt = t
        for _ in range(30):
            tt = max(tt + rng.normal(0.0, 2e-6) * max(abs(tt), 1.0), t_break * 0.99999)
            d = tt / p.inv_delta0
            x1 = root_k1(p.inv_delta0, d, x1)
            x2 = jkr_root(p, d, x2)
            worst_x = max(worst_x, abs(x2 - x1) / x1)
            worst_f = max(worst_f, abs(normal_force(p, x2) - normal_force(p, x1)) / p.f_c)
    assert worst_x <= 4e-15, worst_x
    assert worst_f <= 1e-13, worst_f


@njit
def _spin(n, th, steps):
    worst = 0.0
    for k in range(steps):
        n = rotate(n, (th[k % th.shape[0], 0], th[k % th.shape[0], 1], th[k % th.shape[0], 2]))
        worst = max(worst, abs(math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) - 1.0))
    return n, worst


def test_pointer_length_does_not_drift():
    """|n| stays 1 to round-off over 10^6 rotations of up to 1e-2 rad per step (the stable-dt bound is
    far below: omega dt ~ 1e-4), with no sqrt or division in the rotation."""
    rng = np.random.default_rng(1)
    th = rng.normal(size=(1000, 3)) * 5e-3
    n, worst = _spin((0.6, 0.0, 0.8), th, 1_000_000)
    assert worst <= 2e-15, worst


def test_pointer_length_recovers_from_a_perturbation():
    """The renormalisation is a Newton step of 1/sqrt: an error eps in |n|^2 becomes ~(3/4) eps^2."""
    th = np.full((1, 3), 1e-4)
    n, _ = _spin((1.01, 0.0, 0.0), th, 1)
    e1 = abs(n[0] ** 2 + n[1] ** 2 + n[2] ** 2 - 1.0)
    assert e1 == pytest.approx(0.75 * 0.0201**2, rel=0.05, abs=0)
    n, _ = _spin((1.01, 0.0, 0.0), th, 6)
    assert abs(math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2) - 1.0) <= 2e-16 * 4


@pytest.mark.parametrize("angle", [1e-5, 1e-4, 1e-3, 1e-2])
def test_rotation_error_is_third_order(angle):
    """Against the exact rotation (Rodrigues): error <= |th|^3 (the Taylor remainder), and k2 against k1
    differs by round-off only (the two renormalisations agree to O(|th|^8))."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        n = normalize(tuple(rng.normal(size=3)))
        axis = rng.normal(size=3)
        th = tuple(axis / np.linalg.norm(axis) * angle)
        k = np.array(th) / angle
        nv = np.array(n)
        exact = nv * math.cos(angle) + np.cross(k, nv) * math.sin(angle) + k * (k @ nv) * (1 - math.cos(angle))
        new = np.array(rotate(n, th))
        old = np.array(rotate_k1(n, th))
        assert np.linalg.norm(new - exact) <= angle**3
        assert np.linalg.norm(new - old) <= 4e-16 + angle**8


def test_pair_forces_k2_against_k1_on_a_grid():
    """Pair level: the normal force, the sliding force and torques and the rolling torque evaluated on k2's
    and on k1's root and rotated pointers, over a grid of overlaps, rotations and pointer histories.
    Largest differences: <= 1e-13 F_c in the force, <= 1e-13 F_c r0 in the torques."""
    m = gf.JKRDominikTielens(material="ice")
    p = m.params()
    c = m.constants
    rng = np.random.default_rng(3)
    worst_f = worst_t = 0.0
    ts, t_break = _branch()
    for t in ts[::6]:
        xr = reference_root(t)
        delta = t * c.delta0
        d = 2.0 * c.r0 - delta
        n = (1.0, 0.0, 0.0)
        for angle in (1e-5, 1e-4, 1e-3):
            for _ in range(5):
                # pointer history: near -n / +n, displaced within the yield limits
                ni = normalize(tuple(np.array((-1.0, 0.0, 0.0)) + rng.normal(size=3) * 1e-3))
                nj = normalize(tuple(np.array((1.0, 0.0, 0.0)) + rng.normal(size=3) * 1e-3))
                thi = tuple(rng.normal(size=3) * angle)
                thj = tuple(rng.normal(size=3) * angle)
                x_start = xr * (1.0 + rng.normal() * 1e-7)
                f1 = m.normal_force(p, root_k1(p.inv_delta0, delta, x_start))
                f2 = m.normal_force(p, jkr_root(p, delta, x_start))
                worst_f = max(worst_f, abs(f2 - f1) / c.critical_force)
                a1, b1 = rotate_k1(ni, thi), rotate_k1(nj, thj)
                a2, b2 = rotate(ni, thi), rotate(nj, thj)
                fs1, tsi1, tsj1 = m.sliding_force(p, a1, b1, n, d)
                fs2, tsi2, tsj2 = m.sliding_force(p, a2, b2, n, d)
                tr1 = np.array(m.rolling_torque(p, a1, b1))
                tr2 = np.array(m.rolling_torque(p, a2, b2))
                worst_f = max(worst_f, np.max(np.abs(np.subtract(fs2, fs1))) / c.critical_force)
                dt_ = max(np.max(np.abs(np.subtract(tsi2, tsi1))), np.max(np.abs(np.subtract(tsj2, tsj1))),
                          np.max(np.abs(tr2 - tr1)))
                worst_t = max(worst_t, dt_ / (c.critical_force * c.r0))
    assert worst_f <= 1e-13, worst_f
    assert worst_t <= 1e-13, worst_t
