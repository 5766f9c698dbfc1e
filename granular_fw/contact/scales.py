"""The protocol's scales of a law composed from parts, measured from the law's own roles.

The tensile protocol (``granular_fw.protocol``) needs four numbers from a contact law: the collision time
t_c, the network sound speed c_s,eff(phi), the work to break a contact E_break and (optionally) closed-form
strengths. JKR-DT has them in closed form (T19 Eqs. 6, 10, 33, 9; W07). A law built from other parts, or a
JKR-DT subclass with one role overridden, must not inherit those: here they follow from the roles the
compiled kernel itself calls (``ComposedContactModel.kernel``), evaluated at a single static contact:

* ``pull_off``: the contact is made at its equilibrium overlap delta_eq (the smallest delta >= 0 with
  F_N >= 0, on the loading branch from the fresh state) and pulled apart quasi-statically along its
  ``state`` role until it breaks (``detaches``; ``must_detach`` for a mid-point-rule part, whose contact
  may hold to there). E_break = -int_{delta_break}^{delta_eq} F_N d delta (trapezoid on 4000 steps, the
  break point bisected), F_pull = -min F_N. JKR: 1.5426 F_c delta_c and F_c (W07); DMT: (8/5) F_a delta_eq
  and F_a (tests/test_protocol_model_api.py).
* ``rolling_barrier``: E_roll = (pi/2) r0 F_roll, the work of the rolling yield force over a quarter of the
  monomer's circumference. F_roll is read from the ``torque`` role at the yield displacement xi_crit, which
  is bisected on the ``yield`` role (the smallest rolling displacement that moves the pointers). For the
  W07 spring (k_r = 4 F_c / R = 12 pi gamma, yield at xi_crit) this is 6 pi^2 gamma r0 xi_crit, T19 Eq. 1.

Results are cached per law instance (laws are frozen and hashable).
"""

from __future__ import annotations

import functools
import math

#: steps of the quasi-static pull-off path (trapezoid; the break point itself is bisected)
PULL_STEPS = 4000


def _call(fn, *args):
    return fn(*args)


@functools.lru_cache(maxsize=256)
def pull_off(model) -> tuple[float, float] | None:
    """(E_break [J], F_pull [N]) of one contact of ``model`` pulled apart from equilibrium, or None where the
    normal part has no attraction (E_break = 0: the contact breaks where it is made)."""
    cls = type(model)
    part = cls.normal
    p = model.params()
    state, force = cls.kernel("normal", "state"), cls.kernel("normal", "force")
    breaks = cls.kernel("normal", "must_detach" if part.midpoint_rule else "detaches")
    reach = part.interaction_range(model) - 2.0 * model.radius  # how far past touching a contact holds
    if not (math.isfinite(reach) and reach > 0.0):
        return None
    # equilibrium: scan the loading branch from delta = 0 in steps of reach / 50 (a JKR contact is in
    # equilibrium at 1.21 delta_c, a DMT one at delta_eq = reach), then bisect the sign change of F_N
    x = _call(state, p, 0.0, part.fresh_state)
    lo, x_lo, f_lo = 0.0, x, _call(force, p, x)
    if f_lo >= 0.0:
        d_eq, x_eq = 0.0, x
    else:
        h = reach / 50.0
        for _ in range(100_000):
            hi = lo + h
            x_hi = _call(state, p, hi, x_lo)
            if _call(force, p, x_hi) >= 0.0:
                break
            lo, x_lo = hi, x_hi
        else:
            return None  # attraction at every overlap: no equilibrium
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            x_mid = _call(state, p, mid, x_lo)
            if _call(force, p, x_mid) >= 0.0:
                hi = mid
            else:
                lo, x_lo = mid, x_mid
        d_eq, x_eq = hi, _call(state, p, hi, x_lo)
    # the break point: bisect ``breaks`` between delta_eq and the end of the interaction range
    if _call(breaks, p, d_eq):
        return None
    a, b = d_eq, -reach * (1.0 + 1e-6)
    if not _call(breaks, p, b):
        b = -2.0 * reach
        if not _call(breaks, p, b):
            raise ValueError(f"{cls.__name__}: its normal part's contact never breaks within twice its "
                             f"interaction range ({reach:.3g} m past touching): no breaking energy")
    for _ in range(200):
        mid = 0.5 * (a + b)
        if _call(breaks, p, mid):
            b = mid
        else:
            a = mid
    d_break = a  # the last overlap at which the contact still holds
    # unload quasi-statically along the state role from delta_eq to the break
    h = (d_eq - d_break) / PULL_STEPS
    x, f_old = x_eq, _call(force, p, x_eq)
    work, f_min = 0.0, min(f_old, 0.0)
    for k in range(1, PULL_STEPS + 1):
        d = d_eq - k * h if k < PULL_STEPS else d_break
        x = _call(state, p, d, x)
        f = _call(force, p, x)
        work -= 0.5 * (f + f_old) * h  # pulling (d decreasing) against an attraction (F_N < 0) costs work
        f_min, f_old = min(f_min, f), f
    if not (work > 0.0 and math.isfinite(work)):
        return None
    return float(work), float(-f_min)


def _pointers(theta):
    """A rolling pair: both pointers tilted by theta the same way, xi = R (n_i + n_j) = (0, 2 R sin theta, 0)."""
    c, s = math.cos(theta), math.sin(theta)
    return (-c, s, 0.0), (c, s, 0.0)


@functools.lru_cache(maxsize=256)
def rolling_barrier(model) -> float | None:
    """E_roll = (pi/2) r0 F_roll [J] of the law's rolling part (see the module docstring), or None where it
    has no rolling part or its rolling never yields (below a half turn)."""
    cls = type(model)
    if cls.rolling is None:
        return None
    p = model.params()
    yld, torque = cls.kernel("rolling", "yield"), cls.kernel("rolling", "torque")
    R = 0.5 * model.radius

    def yields(theta):
        ni, nj = _pointers(theta)
        mi, mj, _ = _call(yld, p, ni, nj)
        return tuple(mi) != ni or tuple(mj) != nj

    lo, hi = 0.0, 0.5
    while not yields(hi):
        if hi > 1.5:
            return None
        hi *= 1.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if yields(mid):
            hi = mid
        else:
            lo = mid
    theta_c = lo  # the largest tilt the spring still holds
    ni, nj = _pointers(theta_c)
    t = _call(torque, p, ni, nj)
    # |T| = F_roll R cos(theta) for the W07 spring (|n_i x n_j| = sin 2 theta, xi = 2 R sin theta)
    f_roll = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2) / (R * math.cos(theta_c))
    e = 0.5 * math.pi * model.radius * f_roll
    return float(e) if e > 0.0 and math.isfinite(e) else None
