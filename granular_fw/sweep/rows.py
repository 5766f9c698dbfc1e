"""What one row of a sweep's table measures against: a regressor's effective value and Eq. 33's denominator.

Below both ``collect.py`` (the per-point ratio to Eq. 33) and ``fits.py`` (the fits), which re-exports them.
"""

from __future__ import annotations


def effective(row, key):
    """A regressor's value for a row: the measured phi_init, the material's gamma when not overridden."""
    if key == "phi_init":
        return row.get("phi_init_measured") or row["phi_init"]
    v = row.get(key)
    if v is None:
        from ..materials import material

        v = getattr(material(row.get("material", "ice")), key)
    return float(v)


def eq33_denominator(row) -> float:
    """F_c / r0^2 phi_init^1.8 of the row's material (phi_init as measured)."""
    if row.get("eq33_prediction_Pa"):
        return row["eq33_prediction_Pa"] / 0.12
    from ..materials import material
    from ..physics import tensile_strength_eq33

    over = {k: row[k] for k in ("radius", "surface_energy", "critical_rolling_displacement") if row.get(k)}
    return float(tensile_strength_eq33(material(row.get("material", "ice"), **over), effective(row, "phi_init"), 1.0))
