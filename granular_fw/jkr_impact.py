"""The head-on impact of a JKR-DT pair from its energy curve U_N(x), x = sqrt(a/a0) (docs/model.md): the
sticking velocity, the peak overlap and stiffness of an impact, and the pair's normal frequency omega_N at
equilibrium, for the checks in checks.py.

Separate from checks.py, which compares a scene against these numbers and warns or refuses (it re-exports
``sticking_velocity`` and ``peak_overlap``): this is the energetics of one pair, with no scene and no warnings.
"""

from __future__ import annotations

import math

__all__ = ["sticking_velocity", "peak_overlap"]

#: sqrt(a/a0) at delta = 0 on the stable branch: 3x^4 - 2x = 0
X_TOUCH = (2.0 / 3.0) ** (1.0 / 3.0)
#: sqrt(a/a0) at the breaking point delta = -delta_c
X_BREAK = 6.0 ** (-1.0 / 3.0)


# ------------------------------------------------------------------------------------------ JKR helpers
def _jkr(model):
    """The JKR-DT constants of ``model``, or None for a model that is not JKR-DT."""
    from .contact.jkr_dt import JKRDominikTielens

    return model.constants if isinstance(model, JKRDominikTielens) else None


def _u_energy(c, x):
    """U_N [J] at sqrt(a/a0) = x (zero when separated), docs/model.md."""
    u = x * x
    return 4.0 * 6.0 ** (1.0 / 3.0) * c.critical_force * c.delta_c * (0.8 * u**5 - (4.0 / 3.0) * u**3.5 + u * u / 3.0)


def _overlap(c, x):
    return c.delta0 * (3.0 * x**4 - 2.0 * x)


def _stiffness(c, x):
    """dF_N / d delta [N/m] at x: 4 F_c (6x^5 - 3x^2) / (delta0 (12 x^3 - 2))."""
    return 4.0 * c.critical_force * (6.0 * x**5 - 3.0 * x * x) / (c.delta0 * (12.0 * x**3 - 2.0))


def _omega_n(c):
    """omega_N = sqrt(1.2 F_c / (delta0 mu)), mu = m0 / 2: the pair's normal frequency at equilibrium."""
    return math.sqrt(2.0 * _stiffness(c, 1.0) / c.mass)


def sticking_velocity(model) -> float:
    """Relative speed [m/s] below which a head-on pair sticks, for k_n = 0, from the model's energetics.

    The contact is made at delta = 0, where U_N = -0.846614 F_c delta_c (the snap-in energy is
    dissipated, so the kinetic energy is unchanged); it breaks at delta = -delta_c, U_N = +4/45 F_c
    delta_c. Escape needs (1/4) m0 v^2 >= (4/45 + 0.846614) F_c delta_c:
    v_stick = sqrt(3.74223 F_c delta_c / m0) (ice 5.95 m/s, silicate 0.110 m/s). Damping raises it
    (k_n = 0.01: +7 %); ``tests/test_hard_cases.py`` measures it by bisection.
    """
    c = _jkr(model)
    if c is None:
        raise TypeError(f"sticking_velocity needs a JKR-DT model, got {type(model).__name__}")
    de = _u_energy(c, X_BREAK) - _u_energy(c, X_TOUCH)  # = (4/45 + 0.846614) F_c delta_c
    return math.sqrt(4.0 * de / c.mass)


def peak_overlap(model, relative_speed) -> dict:
    """Peak of a head-on impact at ``relative_speed`` [m/s] without damping (an upper bound).

    Energy balance on the JKR curve: U_N(x_max) = U_N(x at delta = 0) + m0 v^2 / 4. Returns
    ``delta`` [m], ``strain`` = delta / R, ``contact_radius`` a [m], ``stiffness`` dF/d delta [N/m] and
    ``omega`` = sqrt(2 k / m0) [rad/s] at the peak.
    """
    c = _jkr(model)
    if c is None:
        raise TypeError(f"peak_overlap needs a JKR-DT model, got {type(model).__name__}")
    v = abs(float(relative_speed))
    target = _u_energy(c, X_TOUCH) + 0.25 * c.mass * v * v
    lo, hi = 1.0, 2.0  # U_N increases for x > 1 (the equilibrium)
    while _u_energy(c, hi) < target:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _u_energy(c, mid) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-14 * hi:
            break
    x = 0.5 * (lo + hi)
    k = _stiffness(c, x)
    delta = _overlap(c, x)
    return dict(delta=delta, strain=delta / c.reduced_radius, contact_radius=c.a0 * x * x, stiffness=k,
                omega=math.sqrt(2.0 * k / c.mass), x=x)
