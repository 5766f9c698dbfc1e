"""The constants of one pair of unequal spheres (polydisperse scenes; docs/polydisperse.md).

Every JKR quantity depends on the pair through its reduced radius R = r_i r_j/(r_i + r_j) (T19 Eq. 2
with r_i = r_j = r0 gives R = r0/2) and, for damping, its reduced mass mu = m_i m_j/(m_i + m_j). The law's
runtime parameters ``p`` are those of the reference radius r0 (``model.radius``, R_ref = r0/2,
mu_ref = m0/2); each part declares how its parameters scale (``Part.pair_scaling``: value x
(R/R_ref)^a (mu/mu_ref)^b), and ``build_pair_params`` writes the one kernel that makes the pair's
parameters from them: one division, one cube root and one square root per pair. In the pair's
parameters ``r0`` is 2R (the radius of the monodisperse pair with the same R, which is what a role that
reads ``p.r0`` for an R-only quantity needs) and ``contact_distance_sq`` is (r_i + r_j)^2; a role whose
kinematics needs each sphere's own radius has an unequal-sphere form (``Part.pair_roles``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GEOMETRY = {"r0": "2.0 * R", "contact_distance_sq": "(ri + rj) * (ri + rj)"}


def _power(base3, base, n):
    """Expression for base^n / 3 as products of s = base3 (= base^3) and base, n an integer."""
    if n == 0:
        return ""
    k = abs(n)
    terms = [base3] * (k // 3) + [base] * (k % 3)
    prod = " * ".join(terms)
    return f" * ({prod})" if n > 0 else f" / ({prod})"


def _exponent(value, denominator, name, what):
    n = value * denominator
    if abs(n - round(n)) > 1e-9:
        raise TypeError(f"pair_scaling of {name!r}: the {what} exponent {value!r} must be a multiple of 1/{denominator}")
    return int(round(n))


def build_pair_params(law, params_type):
    """``pair_params(p, ri, rj)`` -> the parameters of the pair (``params_type``, the law's NamedTuple)."""
    scaling = {}
    for part in law.parts().values():
        scaling.update(part.pair_scaling)
    exprs = []
    for name in params_type._fields:
        if name in _GEOMETRY:
            exprs.append(_GEOMETRY[name])
            continue
        a, b = scaling.get(name, (0, 0))
        n3 = _exponent(a, 3, name, "reduced-radius")
        n2 = _exponent(b, 2, name, "reduced-mass")
        exprs.append(f"p.{name}" + _power("s", "c", n3) + _power("smu", "h", n2))
    src = (
        "def pair_params(p, ri, rj):\n"
        "    R = ri * rj / (ri + rj)\n"
        "    s = 2.0 * R / p.r0\n"                      # R / R_ref
        "    c = np.cbrt(s)\n"
        "    ri3 = ri * ri * ri\n"
        "    rj3 = rj * rj * rj\n"
        "    smu = 2.0 * ri3 * rj3 / ((ri3 + rj3) * (p.r0 * p.r0 * p.r0))\n"  # mu / mu_ref, one density
        "    h = math.sqrt(smu)\n"
        f"    return P({', '.join(exprs)})\n"
    )
    glb = {"np": np, "math": math, "P": params_type, "__name__": __name__}
    exec(compile(src, f"<pair_params {law.__name__}>", "exec"), glb)
    fn = glb["pair_params"]
    fn.__qualname__ = fn.__name__ = f"pair_params_{law.__name__}"
    fn.__doc__ = src  # the generated code, for whoever reads the kernel
    return njit(inline="always")(fn)


def check_radii(radii, r0, ratio=None):
    """Per-particle radii [m] as a float array, refused unless finite, > 0 and (``ratio``) within
    [r0/ratio, r0 ratio] of the reference radius."""
    r = np.ascontiguousarray(np.asarray(radii, dtype=np.float64).reshape(-1))
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("radii must be finite lengths > 0 [m]")
    if ratio is not None:
        lo, hi = r0 / ratio, r0 * ratio
        if r.min() < lo or r.max() > hi:
            raise ValueError(f"radii must lie within a factor {ratio:g} of the model radius {r0:.4g} m, i.e. in "
                             f"[{lo:.4g}, {hi:.4g}] m; got [{r.min():.4g}, {r.max():.4g}] m")
    return r
