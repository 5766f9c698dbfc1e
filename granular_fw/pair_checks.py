"""The scene checks of ``checks.py`` for unequal monomers (issue 26): which pair each check is made at.

A JKR-DT pair depends on its two radii through the reduced radius R = r_i r_j / (r_i + r_j) and the reduced
mass only, and an equal pair of radius r has R = r/2: so a check at "the pair of radius r" is the check of
the law whose reference radius is r (:func:`pair_model`). delta0 / R ~ R^(-2/3), a0 ~ R^(2/3), delta_c ~
R^(1/3) and t_c are all worst at the smallest pair (two monomers of r_min); the round-off floor of xi_crit
(~ R) at the largest.
"""

from __future__ import annotations

import warnings

import numpy as np


def _unequal(radii) -> bool:
    if radii is None:
        return False
    r = np.asarray(radii, dtype=float).ravel()
    return r.size > 1 and bool(np.any(r != r[0]))


def pair_model(model, radius):
    """The JKR-DT ``model`` at reference radius ``radius`` [m]: the constants of an equal pair of that radius,
    i.e. of any pair of reduced radius R = radius / 2 (a JKR pair depends on R and its reduced mass only)."""
    import attrs

    if float(radius) == float(model.radius):
        return model
    return attrs.evolve(model, material=model.material.evolve(radius=float(radius)))


def _at_pair(label, check, *args, **kw):
    """``check(*args)`` with its errors and warnings prefixed by ``label`` (which pair of the scene)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out = check(*args, **kw)
        except ValueError as exc:
            raise ValueError(f"{label}: {exc}") from None
    for w in caught:
        warnings.warn(f"{label}: {w.message}", w.category, stacklevel=3)
    return out


def _check_unequal_positions(x, model, box_lengths, max_overlap, r):
    """``checks.check_initial_positions`` for per-particle radii ``r`` [m] (see there)."""
    ck = _checks()
    if r.shape != (x.shape[0],):
        raise ValueError(f"radii must hold one radius per particle, {x.shape[0]}, got shape {r.shape}")
    pairs, d = ck.close_pairs(x, 2.0 * float(r.max()), box_lengths)
    ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
    R = ri * rj / (ri + rj)
    if max_overlap is not None:
        lim = np.full(len(R), float(max_overlap))
    else:
        c = ck._jkr(model)
        lim = ck.STRAIN_LIMIT * R
        if c is not None:  # delta0 = a0^2 / (3 R), a0 ~ R^(2/3): delta0 ~ R^(1/3)
            lim = np.maximum(lim, 2.0 * c.delta0 * np.cbrt(R / c.reduced_radius))
    over = ri + rj - d
    bad = over > lim
    info = dict(deep_pairs=int(bad.sum()), max_overlap=max(0.0, float(over.max())) if len(over) else 0.0,
                limit=float(lim.min()) if len(lim) else 0.0)
    if not bad.any():
        return info
    idx = np.flatnonzero(bad)
    order = idx[np.argsort(-(over[idx] / lim[idx]), kind="stable")][:ck.MAX_NAMED]
    parts = []
    for q in order:
        i, j = (int(t) for t in pairs[q])
        if d[q] < 1e-9 * min(ri[q], rj[q]):
            parts.append(f"particles {i} and {j} coincide (centre distance {d[q]:.3g} m)")
        else:
            parts.append(f"particles {i} and {j} (r = {ri[q]:.3g}, {rj[q]:.3g} m) overlap by {over[q]:.3g} m = "
                         f"{over[q] / R[q]:.3g} R (limit {lim[q] / R[q]:.3g} R, R = r_i r_j / (r_i + r_j) = {R[q]:.3g} m)")
    more = (f"; {int(bad.sum())} such pairs in all, the {ck.MAX_NAMED} deepest named"
            if bad.sum() > ck.MAX_NAMED else "")
    raise ValueError(
        "; ".join(parts) + more + ". Starting overlaps r_i + r_j - d must stay below 0.1 R or 2 delta0(R) of each "
        "pair: move the monomers apart (hit-and-stick contacts sit at d = r_i + r_j)"
    )


def _checks():
    from . import checks  # checks imports this module: its constants are read at call time

    return checks
