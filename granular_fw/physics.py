"""Closed-form laws the simulations are compared with (SI).

* Tensile strength, T19 Eq. 33:       P_max = C F_c / r0^2 phi^1.8, C = 0.12
* ... and T19 Eq. 31:                 P_max = 6e5 Pa (gamma / 100 mJ m^-2) (r0 / 0.1 um)^-1 phi^1.8
* Compressive strength, K13b / T19 Eq. 9: P_comp = E_roll phi^3 / r0^3 (E_roll = 6 pi^2 gamma r0 xi_crit,
  T19 Eq. 1; W07's value is half of it, model_spec I.3: pass ``rolling_energy="w07"`` for that line)
* Effective sound speed, T19 Eq. 10:  c_s,eff = sqrt(E_roll / (rho r0^3)) phi (2.2e3 cm/s phi, fiducial ice)
"""

from __future__ import annotations

import numpy as np

from .materials import Material, derived


def tensile_strength_eq33(material: Material, phi, coefficient: float = 0.12):
    d = derived(material)
    return coefficient * d.critical_force / d.r0**2 * np.asarray(phi, dtype=float) ** 1.8


def compressive_strength_eq9(material: Material, phi, rolling_energy: str = "t19"):
    d = derived(material)
    if rolling_energy not in ("t19", "w07"):
        raise ValueError(f"rolling_energy must be 't19' or 'w07', got {rolling_energy!r}")
    e = d.rolling_energy if rolling_energy == "t19" else d.rolling_energy_w07
    return e * np.asarray(phi, dtype=float) ** 3 / d.r0**3


def sound_speed_eq10(material: Material, phi):
    return derived(material).sound_speed_coefficient * np.asarray(phi, dtype=float)


def filling_factor(n: int, radius: float, volume: float, radii=None) -> float:
    """phi = N (4/3) pi r0^3 / V (T19 Eq. 24); with per-monomer ``radii`` [m], sum_i (4/3) pi r_i^3 / V."""
    if radii is not None:
        r = np.asarray(radii, dtype=float)
        return 4.0 / 3.0 * np.pi * float(np.sum(r * r * r)) / volume
    return n * 4.0 / 3.0 * np.pi * radius**3 / volume


def tensile_strength_eq31(surface_energy: float, radius: float, phi):
    """T19 Eq. 31: P_max = 6e5 Pa (gamma / 100 mJ m^-2) (r0 / 0.1 um)^-1 phi^1.8 (their fit to the runs; Eq. 33
    with C = 0.127)."""
    return 6.0e5 * (surface_energy / 0.1) / (radius / 0.1e-6) * np.asarray(phi, dtype=float) ** 1.8
