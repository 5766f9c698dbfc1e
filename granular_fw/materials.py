"""Monomer materials and the constants derived from them.

Everything is SI. The presets are Table 1 of Tatsuuma, Kataoka & Tanaka (2019, ApJ 874, 159).
Derived quantities follow Wada et al. (2007) as summarised in ``docs/model.md``:

* reduced radius            R = r0 / 2
* reduced Young modulus     E* = E / [2 (1 - nu^2)]                                   (T19 Eq. 7)
* shear modulus             G = E / [2 (1 + nu)]
* reduced shear modulus     G* = G / [2 (2 - nu)]
* equilibrium contact radius a0 = (9 pi gamma R^2 / E*)^(1/3)
* equilibrium overlap       delta0 = a0^2 / (3 R)
* critical pull-off         delta_c = a0^2 / (2 6^(1/3) R)
* pull-off force            F_c = 3 pi gamma R                                        (T19 Eq. 3)
* collision time            t_c = 0.95 r0^(7/6) rho^(1/2) / (gamma^(1/6) E*^(1/3))    (T19 Eq. 6)
* sliding spring            k_s = 8 G* a0
* rolling spring            k_r = 4 F_c / R
* twisting spring           k_t = (16/3) G_t a0^3, G_t = G/2 by default
* rolling energy            E_roll = 6 pi^2 gamma r0 xi_crit                           (T19 Eq. 1)
* sound-speed coefficient   c_s / phi = sqrt(E_roll / (rho r0^3))                      (T19 Eq. 10)
"""

from __future__ import annotations

import math

import attrs

__all__ = ["Material", "DerivedConstants", "PRESETS", "material", "derived"]


def _positive(name_unit):
    def check(instance, attribute, value):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(
                f"{attribute.name} must be a finite number > 0 ({name_unit}), got {value!r}"
            )

    return check


def _poisson(instance, attribute, value):
    if not (isinstance(value, (int, float)) and -1.0 < value < 0.5):
        raise ValueError(f"poisson_ratio must lie in the open range (-1, 0.5), got {value!r}")


@attrs.frozen(kw_only=True)
class Material:
    """Monomer material (SI units).

    Parameters
    ----------
    radius : monomer radius r0 [m]
    density : material density rho0 [kg m^-3]
    surface_energy : surface energy per surface gamma [J m^-2] (work of adhesion is 2 gamma)
    youngs_modulus : E [Pa]
    poisson_ratio : nu, in (-1, 0.5)
    critical_rolling_displacement : xi_crit [m]
    """

    name: str = "custom"
    radius: float = attrs.field(converter=float, validator=_positive("m"))
    density: float = attrs.field(converter=float, validator=_positive("kg m^-3"))
    surface_energy: float = attrs.field(converter=float, validator=_positive("J m^-2"))
    youngs_modulus: float = attrs.field(converter=float, validator=_positive("Pa"))
    poisson_ratio: float = attrs.field(converter=float, validator=_poisson)
    critical_rolling_displacement: float = attrs.field(converter=float, validator=_positive("m"))

    def evolve(self, **changes) -> "Material":
        """A copy with some fields overridden (validated)."""
        unknown = set(changes) - {a.name for a in attrs.fields(Material)}
        if unknown:
            raise TypeError(
                f"unknown material field(s) {sorted(unknown)}; "
                f"allowed: {[a.name for a in attrs.fields(Material)]}"
            )
        return attrs.evolve(self, **changes)

    @property
    def derived(self) -> "DerivedConstants":
        return derived(self)


PRESETS = {
    "ice": dict(
        name="ice",
        radius=0.1e-6,
        density=1000.0,
        surface_energy=0.100,
        youngs_modulus=7.0e9,
        poisson_ratio=0.25,
        critical_rolling_displacement=8e-10,
    ),
    "silicate": dict(
        name="silicate",
        radius=0.6e-6,
        density=2650.0,
        surface_energy=0.020,
        youngs_modulus=54e9,
        poisson_ratio=0.17,
        critical_rolling_displacement=20e-10,
    ),
}


def material(name: str = "ice", **overrides) -> Material:
    """A named preset (``ice`` or ``silicate``, T19 Table 1) with optional overrides."""
    key = name.lower()
    if key not in PRESETS:
        raise ValueError(f"unknown material {name!r}; available presets: {sorted(PRESETS)}")
    return Material(**PRESETS[key]).evolve(**overrides) if overrides else Material(**PRESETS[key])


TWIST_SHEAR = {"half": 0.5, "full": 1.0, "reduced": None}


@attrs.frozen
class DerivedConstants:
    """Constants derived from a :class:`Material` (see module docstring for the formulas)."""

    r0: float
    reduced_radius: float
    mass: float
    moment_of_inertia: float
    reduced_youngs_modulus: float
    shear_modulus: float
    reduced_shear_modulus: float
    a0: float
    delta0: float
    delta_c: float
    critical_force: float
    collision_time: float
    k_slide: float
    k_roll: float
    k_twist: float
    xi_slide_crit: float
    phi_twist_crit: float
    xi_roll_crit: float
    rolling_energy: float
    rolling_energy_w07: float
    breaking_energy: float
    sound_speed_coefficient: float

    def as_dict(self) -> dict:
        return attrs.asdict(self)


def derived(m: Material, twist_shear: str = "half") -> DerivedConstants:
    """Derived constants for material ``m``.

    ``twist_shear`` picks G_t in k_t = (16/3) G_t a0^3: ``half`` (G/2, default, model_spec I.5),
    ``full`` (G) or ``reduced`` (G*).
    """
    if twist_shear not in TWIST_SHEAR:
        raise ValueError(f"twist_shear must be one of {sorted(TWIST_SHEAR)}, got {twist_shear!r}")
    r0 = m.radius
    R = 0.5 * r0
    nu = m.poisson_ratio
    gamma = m.surface_energy
    mass = 4.0 / 3.0 * math.pi * r0**3 * m.density
    inertia = 0.4 * mass * r0**2
    e_star = m.youngs_modulus / (2.0 * (1.0 - nu * nu))
    g = m.youngs_modulus / (2.0 * (1.0 + nu))
    g_star = g / (2.0 * (2.0 - nu))
    a0 = (9.0 * math.pi * gamma * R * R / e_star) ** (1.0 / 3.0)
    delta0 = a0 * a0 / (3.0 * R)
    delta_c = a0 * a0 / (2.0 * 6.0 ** (1.0 / 3.0) * R)
    f_c = 3.0 * math.pi * gamma * R
    t_c = 0.95 * r0 ** (7.0 / 6.0) * m.density**0.5 / (gamma ** (1.0 / 6.0) * e_star ** (1.0 / 3.0))
    g_t = g_star if twist_shear == "reduced" else TWIST_SHEAR[twist_shear] * g
    xi = m.critical_rolling_displacement
    e_roll = 6.0 * math.pi**2 * gamma * r0 * xi
    return DerivedConstants(
        r0=r0,
        reduced_radius=R,
        mass=mass,
        moment_of_inertia=inertia,
        reduced_youngs_modulus=e_star,
        shear_modulus=g,
        reduced_shear_modulus=g_star,
        a0=a0,
        delta0=delta0,
        delta_c=delta_c,
        critical_force=f_c,
        collision_time=t_c,
        k_slide=8.0 * g_star * a0,
        k_roll=4.0 * f_c / R,
        k_twist=16.0 / 3.0 * g_t * a0**3,
        xi_slide_crit=(2.0 - nu) * a0 / (16.0 * math.pi),
        phi_twist_crit=1.0 / (16.0 * math.pi),
        xi_roll_crit=xi,
        rolling_energy=e_roll,
        rolling_energy_w07=6.0 * math.pi**2 * gamma * R * xi,
        breaking_energy=1.5425853 * f_c * delta_c,
        sound_speed_coefficient=math.sqrt(e_roll / (m.density * r0**3)),
    )


# (SI unit, cgs unit, factor SI->cgs) for printing
UNITS = {
    "r0": ("m", "cm", 1e2),
    "reduced_radius": ("m", "cm", 1e2),
    "mass": ("kg", "g", 1e3),
    "moment_of_inertia": ("kg m^2", "g cm^2", 1e7),
    "reduced_youngs_modulus": ("Pa", "Ba", 10.0),
    "shear_modulus": ("Pa", "Ba", 10.0),
    "reduced_shear_modulus": ("Pa", "Ba", 10.0),
    "a0": ("m", "cm", 1e2),
    "delta0": ("m", "cm", 1e2),
    "delta_c": ("m", "cm", 1e2),
    "critical_force": ("N", "dyn", 1e5),
    "collision_time": ("s", "s", 1.0),
    "k_slide": ("N m^-1", "dyn cm^-1", 1e3),
    "k_roll": ("N m^-1", "dyn cm^-1", 1e3),
    "k_twist": ("N m", "dyn cm", 1e7),
    "xi_slide_crit": ("m", "cm", 1e2),
    "phi_twist_crit": ("rad", "rad", 1.0),
    "xi_roll_crit": ("m", "cm", 1e2),
    "rolling_energy": ("J", "erg", 1e7),
    "rolling_energy_w07": ("J", "erg", 1e7),
    "breaking_energy": ("J", "erg", 1e7),
    "sound_speed_coefficient": ("m s^-1", "cm s^-1", 1e2),
}


def format_table(m: Material) -> str:
    d = derived(m)
    lines = [f"material {m.name}: " + ", ".join(f"{a.name}={getattr(m, a.name)!r}" for a in attrs.fields(Material) if a.name != "name")]
    lines.append(f"{'quantity':<26}{'SI':>14} {'unit':<10}{'cgs':>14} unit")
    for k, v in d.as_dict().items():
        si, cgs, fac = UNITS[k]
        lines.append(f"{k:<26}{v:>14.5e} {si:<10}{v * fac:>14.5e} {cgs}")
    lines.append(f"{'time step 0.1 t_c':<26}{0.1 * d.collision_time:>14.5e} s")
    return "\n".join(lines)


def mean_radius_strengths(m: Material, radii_by_name: dict, phi: float) -> tuple[dict, dict]:
    """({name: T19 Eq. 33 [Pa]}, {name: T19 Eq. 31 [Pa]}) at ``phi`` for monomers of each radius [m] of
    ``radii_by_name`` (the mean radii of a distribution; None or nan radii give None)."""
    from .physics import tensile_strength_eq31, tensile_strength_eq33

    eq33, eq31 = {}, {}
    for name, r in radii_by_name.items():
        ok = r is not None and math.isfinite(r) and r > 0
        eq33[name] = float(tensile_strength_eq33(m.evolve(radius=r), phi)) if ok else None
        eq31[name] = float(tensile_strength_eq31(m.surface_energy, r, phi)) if ok else None
    return eq33, eq31
