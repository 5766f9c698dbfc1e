"""Unequal monomers in the tensile protocol (issue 26): which radius of the distribution sets which scale.

The contact law keeps the constants of its reference radius r0 = ``TensileConfig.radius`` (the median of a
log-normal; the given radius with a radii file); the kernel evaluates each pair at its own reduced radius
R = r_i r_j / (r_i + r_j). A JKR-DT pair's scales depend on the pair through R and the reduced mass
mu = m_i m_j / (m_i + m_j) only (F_c = 3 pi gamma R; delta_c = a0^2 / (2 6^(1/3) R), a0 = (9 pi gamma R^2 /
E*)^(1/3); t_c ~ sqrt(mu / k_eq), k_eq = 1.2 E* a0), and an equal pair of radius r has R = r/2, mu = m/2: so
the scale of a pair is the law's at the equal-sphere radius 2R, with its mass. The protocol takes:

* **phi, the box edge**: phi = sum_i (4/3) pi r_i^3 / V (T19 Eq. 24, one volume per monomer), so phi_init is
  the monomers' volume fraction whatever their sizes (``monomer_volume``; before the aggregate exists, the
  log-normal expectation n (4/3) pi m^3 exp(9 sigma^2 / 2)).
* **dt**: 0.1 t_c of the smallest pair, two monomers of r_min (``time_step``; t_c ~ sqrt(mu / k_eq) with
  k_eq ~ R^(2/3): mu / R^(2/3) is smallest there), passed to the Simulation so that the windows and the relax
  length are counted in the steps the run takes.
* **t_c of the compression rate C_v / t_c, c_s,eff(phi) (T19 Eq. 10) and the E_break of the compression's
  kinetic check**: the law's at r_c = 2 <R>, the mean reduced radius over the contacts of the run's BCCA
  (``contact_radius``). These describe the network, not one contact: its mean contact. Fixed by the seed
  (the BCCA's contacts), so a resumed or restored run decides on the same numbers.
* **v_break = sqrt(E_break(R) / mu) of the default v_b (``0.3 v_break``), the compression's face cap once
  spanning and the stretch's breaking-speed warning**: the weakest pair in speed, the two largest monomers.
  v^2 = E_break(R) / mu is homogeneous of degree -5/3 in the radii (E_break ~ F_c delta_c ~ R^(4/3), mu ~ r^3)
  and at a fixed larger radius r_b falls as the smaller r_a grows towards r_b (g(t) = t^(-5/3) (1 + t^3) /
  (1 + t)^(4/3), t = r_a / r_b <= 1, decreasing): no pair breaks at a lower speed. For equal monomers it is
  sqrt(2 E_break / m0), ``ContactModel.breaking_speed``.
* **the kinetic energy per monomer** of that check: sum_i (m_i v_i^2 + I_i w_i^2) / 2 / N with each monomer's
  own mass m_i and I_i = (2/5) m_i r_i^2 (``kinetic_energy_per_monomer``).

T19's closed forms are stated at each candidate mean radius r of the run (``mean_radius_predictions``): Eq. 33,
0.12 F_c(r) / r^2 phi^1.8 with F_c = 3 pi gamma r / 2, and Eq. 31, 6e5 Pa (gamma / 0.1 J m^-2) (r / 0.1 um)^-1
phi^1.8, for the number mean, <r^2>/<r>, <r^3>/<r^2>, the harmonic mean and 2 <R> over contacts
(``aggregates.radii.mean_radii``). Equal monomers: every function here gives back the law's own scale.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

#: T19 Eq. 31: P_max = EQ31_P0 (gamma / 0.1 J m^-2) (r0 / 0.1 um)^-1 phi_init^1.8
EQ31_P0 = 6.0e5
#: the mean radii every polydisperse run states, in order, with their Eq. 33 and Eq. 31
MEAN_RADIUS_KEYS = ("median", "number_mean", "r2_over_r1", "r3_over_r2", "harmonic", "contact_reduced_x2")
MEAN_RADIUS_LABELS = {"median": "median r0 (the law's reference)", "number_mean": "number mean <r>",
                      "r2_over_r1": "<r^2>/<r>", "r3_over_r2": "<r^3>/<r^2> (Sauter)",
                      "harmonic": "harmonic 1/<1/r>", "contact_reduced_x2": "2 <R> over contacts"}


def expected_monomer_volume(n: int, median: float, sigma: float) -> float:
    """E[sum_i (4/3) pi r_i^3] = n (4/3) pi m^3 exp(9 sigma^2 / 2) of n log-normal radii of median m
    (E[r^3] = m^3 exp(9 sigma^2 / 2), aggregates/radii.py Eq. 1) [m^3]."""
    return n * 4.0 / 3.0 * math.pi * median**3 * math.exp(4.5 * sigma * sigma)


def law_at_radius(cfg, radius: float):
    """The contact law of ``cfg`` with reference radius ``radius`` [m] (its scales are those of an equal pair
    of that radius). Refused for a law whose radius does not follow ``cfg.radius`` (no ``material``)."""
    r = float(radius)
    if r == cfg.radius:
        return cfg.model()
    law = attrs.evolve(cfg, radius=r, radius_sigma=0.0, radii_file=None).model()
    if not math.isclose(float(law.radius), r, rel_tol=1e-12):
        raise ValueError(f"contact_model {cfg.contact_model!r} does not take its monomer radius from the settings "
                         f"(radius {law.radius:.4g} m at radius = {r:.4g} m): its scales cannot follow unequal monomers")
    return law


def _sphere_mass(law, r):
    return law.density * 4.0 / 3.0 * math.pi * r**3


class DistributionScales:
    """The protocol's scales of a run of unequal monomers (module docstring), with the methods of the
    ``ContactModel`` protocol API that the stages call (``collision_time``, ``network_sound_speed``,
    ``contact_breaking_energy``, ``breaking_speed``), so a stage takes it in place of the law.

    ``radii``: the monomers' radii [m]; ``contact_radius``: r_c = 2 <R> over the BCCA's contacts [m]."""

    def __init__(self, cfg, radii, contact_radius: float):
        self.cfg = cfg
        self.radii = np.asarray(radii, dtype=np.float64)
        self.contact_radius = float(contact_radius)
        if not (self.radii.size >= 2 and math.isfinite(self.contact_radius) and self.contact_radius > 0):
            raise ValueError("DistributionScales needs >= 2 radii and a contact radius > 0 m "
                             f"(got {self.radii.size} radii, r_c = {contact_radius!r})")
        # the law at r_c: t_c, c_s,eff and E_break of the network
        self.network_law = law_at_radius(cfg, self.contact_radius)
        self._v_break = self._breaking_speed()

    def __repr__(self):
        ra, rb = self.weakest_pair
        return (f"DistributionScales(r_c = {self.contact_radius:.4g} m, r_min = {self.smallest_radius:.4g} m, "
                f"weakest pair {ra:.4g} + {rb:.4g} m)")

    @property
    def weakest_pair(self) -> tuple[float, float]:
        """(r_a, r_b) [m]: the two largest monomers, the pair with the lowest breaking speed."""
        r = np.sort(self.radii)
        return float(r[-2]), float(r[-1])

    @property
    def smallest_radius(self) -> float:
        return float(np.min(self.radii))

    def collision_time(self) -> float:
        return float(self.network_law.collision_time())

    def network_sound_speed(self, phi):
        return self.network_law.network_sound_speed(phi)

    def contact_breaking_energy(self):
        return self.network_law.contact_breaking_energy()

    def breaking_speed(self):
        """sqrt(E_break(R) / mu) of the two largest monomers [m/s] (None: the law gives no E_break)."""
        return self._v_break

    def _breaking_speed(self):
        ra, rb = self.weakest_pair
        R = ra * rb / (ra + rb)
        law = law_at_radius(self.cfg, 2.0 * R)
        e = law.contact_breaking_energy()
        if not e:
            return None
        ma, mb = _sphere_mass(law, ra), _sphere_mass(law, rb)
        return math.sqrt(e * (ma + mb) / (ma * mb))

    def time_step(self) -> float:
        """The law's default step at the smallest pair (two monomers of r_min): 0.1 t_c(r_min) for JKR-DT; the
        reference radius's where every monomer is larger (as ``Simulation``: its bound is the law's there)."""
        return float(law_at_radius(self.cfg, min(self.smallest_radius, float(self.cfg.radius))).default_dt())

    def describe(self) -> dict:
        ra, rb = self.weakest_pair
        return {"dt_pair_radius_m": self.smallest_radius, "network_radius_m": self.contact_radius,
                "breaking_pair_radii_m": [ra, rb]}


def kinetic_energy_per_monomer(sim) -> float:
    """(1/N) sum_i (m_i v_i^2 + I_i w_i^2) / 2 [J], each monomer with its own mass m_i and I_i = (2/5) m_i
    r_i^2 where the scene has unequal monomers (``sim.polydisperse``); the law's m0, I0 otherwise (exactly
    the sum of ``sim.kinetic_energies()``)."""
    if not getattr(sim, "polydisperse", False):
        return sum(sim.kinetic_energies().values()) / sim.n
    m = np.asarray(sim.masses, float)
    r = np.asarray(sim.radii, float)
    v2 = np.sum(np.asarray(sim.v) ** 2, axis=1)
    w2 = np.sum(np.asarray(sim.w) ** 2, axis=1)
    return float(0.5 * np.sum(m * v2 + 0.4 * m * r * r * w2) / sim.n)


def mean_radius_set(radii, contacts, median: float) -> dict:
    """{key: radius [m]} for MEAN_RADIUS_KEYS: the reference, the four moments of ``radii`` and 2 <R> over
    ``contacts`` (nan without contacts)."""
    from ..aggregates.radii import mean_radii

    m = mean_radii(radii, contacts)
    return {"median": float(median), "number_mean": m.number_mean, "r2_over_r1": m.r2_over_r1,
            "r3_over_r2": m.r3_over_r2, "harmonic": m.harmonic, "contact_reduced_x2": 2.0 * m.contact_reduced}


def eq31(surface_energy: float, radius: float, phi) -> float:
    """T19 Eq. 31: 6e5 Pa (gamma / 0.1 J m^-2) (r0 / 0.1 um)^-1 phi^1.8."""
    return float(EQ31_P0 * (surface_energy / 0.1) / (radius / 0.1e-6) * float(phi) ** 1.8)


def mean_radius_predictions(cfg, radii_by_key: dict, phi: float) -> tuple[dict, dict]:
    """({key: Eq. 33 [Pa]}, {key: Eq. 31 [Pa]}) at ``phi`` for each mean radius: the law's
    ``tensile_strength_prediction`` at that radius (JKR-DT: T19 Eq. 33) and Eq. 31 with the law's gamma.
    None where the law has no prediction (or no surface energy), or the radius is not finite."""
    eq33, e31 = {}, {}
    for key, r in radii_by_key.items():
        if r is None or not math.isfinite(r):
            eq33[key] = e31[key] = None
            continue
        law = law_at_radius(cfg, r)
        p = law.tensile_strength_prediction(phi)
        eq33[key] = None if p is None else float(p)
        gamma = getattr(getattr(law, "material", None), "surface_energy", None)
        e31[key] = None if gamma is None else eq31(gamma, r, phi)
    return eq33, e31


def format_mean_radii(radii_by_key: dict, eq33: dict, eq31_: dict, phi: float, pmax=None) -> str:
    """The table of a run's mean radii, each with Eq. 33 and Eq. 31 at ``phi`` (and P_max over Eq. 33)."""
    lines = [f"{'mean radius':<34}{'r [um]':>9}{'Eq. 33 [Pa]':>13}{'Eq. 31 [Pa]':>13}"
             + (f"{'P_max/Eq.33':>13}" if pmax is not None else "") + f"   (phi = {phi:.4g})"]

    def num(x, fmt):
        return f"{x:{fmt}}" if x is not None and math.isfinite(x) else "-"
    for key in MEAN_RADIUS_KEYS:
        if key not in radii_by_key:
            continue
        r, a, b = radii_by_key[key], eq33.get(key), eq31_.get(key)
        ratio = pmax / a if pmax is not None and a else None
        lines.append(f"  {MEAN_RADIUS_LABELS[key]:<32}{num(r * 1e6 if r is not None else None, '9.4f')}"
                     f"{num(a, '13.4g')}{num(b, '13.4g')}" + (f"{num(ratio, '13.3f')}" if pmax is not None else ""))
    return "\n".join(lines)


def results_entries(cfg, sim, stretch, pmax) -> dict:
    """The results of a run of unequal monomers (``analysis.results`` adds them): every mean radius of the run
    (2 <R> over the contacts when the stretch started), T19 Eq. 33 and Eq. 31 at phi_init for each, P_max
    (``pmax``, the pinned estimator) over each Eq. 33, and the radii the scales came from."""
    radii = np.asarray(sim.radii, dtype=float)
    by_key = mean_radius_set(radii, None, cfg.radius)
    by_key["contact_reduced_x2"] = float(stretch.contact_radius_start)
    eq33, e31 = mean_radius_predictions(cfg, by_key, stretch.phi_init)
    ok = pmax is not None and math.isfinite(pmax)
    out = {"polydisperse": True, "radius_sigma": float(cfg.radius_sigma), "radii_file": cfg.radii_file,
           "radius_min_m": float(radii.min()), "radius_max_m": float(radii.max()), "dt_s": float(sim.dt),
           "mean_radii_m": by_key, "eq33_by_mean_radius_Pa": eq33, "eq31_by_mean_radius_Pa": e31,
           "ratio_coarse_to_eq33_by_mean_radius": {k: (pmax / v if ok and v else None) for k, v in eq33.items()}}
    # the same as scalars, for the sweep's table (granular-fw collect keeps scalar results only)
    for k in MEAN_RADIUS_KEYS:
        out[f"mean_radius_{k}_m"] = by_key[k]
        out[f"ratio_coarse_to_eq33_{k}"] = out["ratio_coarse_to_eq33_by_mean_radius"][k]
    s = cfg.scales()
    if s is not None:
        out["scale_radii_m"] = s.describe()
    return out


def nested_result_units(results: dict) -> dict:
    """{key: {child: unit}} for every dict-valued result whose name ends in a unit suffix (``mean_radii_m``,
    ``eq33_by_mean_radius_Pa``): its entries carry that unit in the H5MD file (observe/h5md.py)."""
    from ..observe.h5md import _unit_for

    return {k: {c: _unit_for(k) for c in v} for k, v in results.items() if isinstance(v, dict) and _unit_for(k)}


def format_scales(cfg) -> str:
    """Which radius set each protocol scale of this run (unequal monomers), before it starts."""
    s = cfg.scales()
    r = s.radii
    ra, rb = s.weakest_pair
    v_b, why = cfg.boundary_speed_rule()
    vbr = s.breaking_speed()
    return (f"unequal monomers: {r.size} radii {r.min():.4g} ... {r.max():.4g} m (reference r0 = {cfg.radius:.4g} m); "
            f"phi from sum (4/3) pi r_i^3, box edge {cfg.box_edge():.4g} m at phi_init; dt = {cfg.time_step():.4g} s "
            f"(smallest pair, r = {s.smallest_radius:.4g} m); t_c = {s.collision_time():.4g} s, c_s,eff and E_break at "
            f"r_c = 2 <R> over the BCCA's contacts = {s.contact_radius:.4g} m; v_break = "
            + (f"{vbr:.4g} m/s" if vbr is not None else "none")
            + f" (weakest pair {ra:.4g} + {rb:.4g} m); v_b = {v_b:.4g} m/s set by {why}")
