"""Checks of a scene's physical inputs before the first step: refuse what cannot run, warn where the
model leaves its validity.

Each check either raises ``ValueError`` (the scene cannot give a meaningful answer: it names the
particles, the parameter and the bound) or warns (the run is possible, but outside the model's validity
or poorly resolved), and returns the numbers it compared, so a test or a user can read them. The bounds,
with the test that checks each on both sides, are in ``docs/hard_cases.md``.

* :func:`check_model_validity` -- JKR is a small-strain theory: warn when the equilibrium overlap
  delta0 exceeds ``strain_limit`` * R (``ModelValidityWarning``); refuse delta0 >= R (contact radius
  a0 >= sqrt(3) R: a contact larger than the monomer).
* :func:`check_impact_speed` -- the peak overlap of a head-on impact (energy balance on the JKR curve)
  against the same small-strain limit, and the step against the stiffest point of the impact
  (``omega_peak dt``; velocity Verlet is unstable at 2) and against the adhesive range (v dt vs delta_c).
* :func:`check_time_step` -- dt against ``model.max_stable_dt()`` (as the integrator does), then
  :func:`check_damping`: the explicit normal damping c = k_n m0 / t_c is stable for a contact pair only
  if c dt / m0 < 1 - (omega_N dt)^2 / 4 (refused above), and for a monomer with z contacts if
  c dt / m0 < 1/z - (omega_N dt)^2 / 4 (warned above, z = 6 by default).
* :func:`check_boundary_speed` -- moving periodic images against the same adhesive-range resolution.
* :func:`check_initial_positions` -- coincident or deeply overlapping monomers at the start (minimum
  image in periodic boxes), named by index.
* :func:`check_scene` -- all of the above, for ``Simulation.__init__``; ``with checks.disabled():``
  turns it off (to run a scene past a bound on purpose, e.g. to show what the bound prevents).

The energetics of a JKR-DT pair that the checks compare against (:func:`sticking_velocity`,
:func:`peak_overlap`) are in ``jkr_impact.py`` and re-exported here.

Derivation of the damping bound. The damping force at the force pass of step n+1 is c (delta_{n+1} -
delta_n) / dt = c v_{n+1/2} (the backward difference of the overlap is the half-step velocity), so a
normal mode with damping eigenvalue lambda c / m0 and stiffness eigenvalue lambda k / m0 obeys
x_{n+1} = x_n + (1 - b)(x_n - x_{n-1}) - h^2 x_n with b = lambda c dt / m0, h^2 = lambda k dt^2 / m0.
Its characteristic polynomial z^2 - (2 - b - h^2) z + (1 - b) has both roots in the unit circle iff
0 < b < 2 - h^2 / 2 (Jury). A contact pair has lambda = 2 (the relative coordinate, mu = m0 / 2); a
monomer with z contacts has lambda <= 2 z (Gershgorin), with equality for the alternating mode of a
periodic chain (z = 2). With k the JKR stiffness at equilibrium, 1.2 F_c / delta0 (omega_N^2 = 2 k / m0):
k_n < (t_c / dt) (1/z - (omega_N dt)^2 / 4). At dt = 0.1 t_c: 9.975 for a pair, 4.975 for a chain,
1.64 for z = 6 (T19's strongest k_n = 1 passes).
"""

from __future__ import annotations

import contextlib
import math
import warnings

import numpy as np

# the energetics of a JKR-DT pair (sticking velocity, peak of an impact) live in jkr_impact.py
from .jkr_impact import X_BREAK, X_TOUCH  # noqa: F401  (re-exported: the old import path)
from .jkr_impact import _jkr, _omega_n, peak_overlap, sticking_velocity
# unequal monomers (issue 26): which pair each check is made at
from .pair_checks import _at_pair, _check_unequal_positions, _unequal, pair_model

__all__ = [
    "ModelValidityWarning",
    "NumericalResolutionWarning",
    "STRAIN_LIMIT",
    "OMEGA_DT_WARN",
    "ADHESION_STEP_LIMIT",
    "DEFAULT_COORDINATION",
    "sticking_velocity",
    "peak_overlap",
    "damping_bound",
    "deep_overlap_limit",
    "close_pairs",
    "check_model_validity",
    "xi_crit_range",
    "check_impact_speed",
    "check_initial_velocities",
    "check_boundary_speed",
    "check_damping",
    "check_time_step",
    "check_initial_positions",
    "check_scene",
    "disabled",
    "pair_model",
]

#: small-strain limit of Hertz / JKR theory: overlap delta <= STRAIN_LIMIT * R (a <~ 0.3 R)
STRAIN_LIMIT = 0.1
#: omega dt at an impact's stiffest point above which the impact counts as poorly resolved
OMEGA_DT_WARN = 0.5
#: relative displacement per step, in delta_c, above which snap-in and pull-off are not resolved
ADHESION_STEP_LIMIT = 1.0
#: contacts per monomer assumed by the damping warning (a compressed aggregate at phi ~ 0.5)
DEFAULT_COORDINATION = 6
#: pairs named in an error message
MAX_NAMED = 10
#: the smallest xi_crit / r0 the rolling law resolves: the rolling displacement is R times a sum of unit
#: vectors, each rotated every step, so its round-off walks as eps sqrt(steps) R ~ 7e-13 R over 1e7 steps;
#: 1e-9 r0 keeps that below 1e-3 of the yield displacement
XI_MIN_OVER_R0 = 1e-9


class ModelValidityWarning(UserWarning):
    """The scene leaves the range where the contact model is physically valid."""


class NumericalResolutionWarning(UserWarning):
    """The time step does not resolve part of the scene's dynamics (or is near its stability limit)."""


# ----------------------------------------------------------------------------------------------- bounds
def damping_bound(model, dt, coordination=1) -> float:
    """Largest stable damping coefficient k_n at step ``dt`` for a monomer with ``coordination``
    contacts: (t_c / dt) (1/z - (omega_N dt)^2 / 4) (module docstring). z = 1 is the contact pair."""
    c = _jkr(model)
    if c is None:
        raise TypeError(f"damping_bound needs a JKR-DT model, got {type(model).__name__}")
    z = float(coordination)
    if not z >= 1:
        raise ValueError(f"coordination must be >= 1, got {coordination!r}")
    w = _omega_n(c) * dt
    return c.collision_time / dt * (1.0 / z - 0.25 * w * w)


def deep_overlap_limit(model, strain_limit=STRAIN_LIMIT) -> float:
    """Overlap [m] beyond which a starting pair counts as deeply overlapping: the small-strain limit
    ``strain_limit`` * R, or 2 delta0 where that is larger (a model already outside its validity at
    rest may still start at equilibrium)."""
    c = _jkr(model)
    lim = strain_limit * 0.5 * model.radius
    if c is not None:
        lim = max(lim, 2.0 * c.delta0)
    return lim


# ------------------------------------------------------------------------------------------ checks
def check_model_validity(model, strain_limit=STRAIN_LIMIT, radii=None) -> dict:
    """The material against the small-contact assumption of JKR: returns a0 / R and delta0 / R.

    Refused (ValueError): delta0 >= R, i.e. a0 >= sqrt(3) R -- the equilibrium contact is larger than
    the monomer and pairs pass through each other (measured: a pair at r0 = 10 nm, gamma = 1 J/m^2,
    E = 1e8 Pa, where delta0 = 7.5 R, ends with its ledger open by 0.6). Warned
    (ModelValidityWarning): delta0 > ``strain_limit`` * R, outside small-strain contact mechanics at
    rest. The presets are far inside: ice delta0 = 0.020 R, silicate 5.5e-4 R. Refused too: xi_crit outside
    :func:`xi_crit_range` (``--xi-crit 1`` -- one metre -- gave P_max = -67 Pa reported as a result). Non-JKR
    models pass.

    Unequal monomers (``radii`` [m], issue 26): both checks at the smallest pair (two monomers of r_min,
    R = r_min / 2: delta0 / R ~ R^(-2/3) and a0 ~ R^(2/3) are worst there) and at the largest (r_max: the
    round-off floor of xi_crit scales with R), the numbers returned under ``smallest_pair_`` and
    ``largest_pair_``.
    """
    c = _jkr(model)
    if c is None:
        return {}
    if _unequal(radii):
        r = np.asarray(radii, dtype=float)
        info = {}
        for label, rr in (("smallest", float(r.min())), ("largest", float(r.max()))):
            sub = _at_pair(f"the {label} pair (two monomers of r = {rr:.4g} m, R = {0.5 * rr:.4g} m)",
                           check_model_validity, pair_model(model, rr), strain_limit)
            info.update({f"{label}_pair_{k}": v for k, v in sub.items()})
        return info
    R = c.reduced_radius
    info = dict(a0_over_R=c.a0 / R, delta0_over_R=c.delta0 / R)
    m = model.material
    what = (f"r0 = {m.radius:.3g} m, gamma = {m.surface_energy:.3g} J/m^2, E = {m.youngs_modulus:.3g} Pa, "
            f"nu = {m.poisson_ratio:.3g}")
    if c.delta0 >= R:
        raise ValueError(
            f"{what}: the JKR equilibrium overlap delta0 = {c.delta0:.3g} m is {c.delta0 / R:.3g} R "
            f"(R = r0/2; contact radius a0 = {c.a0 / R:.3g} R): the contact is larger than the monomer and "
            f"JKR does not apply. Need delta0 < R, i.e. 9 pi gamma / (E* R) < 3^1.5 (larger r0 or E, smaller gamma)"
        )
    _check_rolling_displacement(c, what)
    if c.delta0 > strain_limit * R:
        warnings.warn(
            f"{what}: the JKR equilibrium overlap delta0 = {c.delta0 / R:.3g} R exceeds the small-strain "
            f"limit {strain_limit:g} R (a0 = {c.a0 / R:.3g} R): the contact law is outside its validity even at rest",
            ModelValidityWarning, stacklevel=2,
        )
    return info


def xi_crit_range(c) -> tuple[float, float]:
    """(lowest, highest) critical rolling displacement xi_crit [m] of the constants ``c``: from
    ``XI_MIN_OVER_R0`` r0 (round-off) to, exclusive, the equilibrium contact radius a0 (Dominik & Tielens
    1995: the contact rolls irreversibly once its leading edge has moved by xi_crit, a displacement within the
    contact area; one larger than the contact radius would move the whole contact before it yields, outside
    the law's picture of an edge that re-forms). T19 studied 2-32 A at r0 = 0.1 um (ice: a0 = 124 A)."""
    return XI_MIN_OVER_R0 * c.r0, c.a0


def _check_rolling_displacement(c, what):
    xi = getattr(c, "xi_roll_crit", None)
    if xi is None or not hasattr(c, "a0"):
        return
    lo, hi = xi_crit_range(c)
    if not (lo <= xi < hi):
        raise ValueError(
            f"{what}: critical_rolling_displacement xi_crit (--xi-crit) = {xi:.3g} m = {xi / c.a0:.3g} a0 is outside "
            f"its range [{lo:.3g}, {hi:.3g}) m for this material: from {XI_MIN_OVER_R0:g} r0 (below it the rolling "
            f"yield is lost in round-off) to the contact radius a0 = {c.a0:.3g} m (a rolling displacement larger "
            f"than the contact has no meaning in the Dominik-Tielens law); T19 studies 2-32 A at r0 = 0.1 um"
        )


def check_impact_speed(model, relative_speed, dt=None, strain_limit=STRAIN_LIMIT) -> dict:
    """A head-on impact at ``relative_speed`` [m/s] against the model's validity and the step.

    Warns ``ModelValidityWarning`` when the peak overlap (:func:`peak_overlap`, no damping) exceeds
    ``strain_limit`` * R (ice: above 27 m/s, silicate above 46 m/s at the presets). With ``dt``: warns
    ``NumericalResolutionWarning`` when omega_peak dt > ``OMEGA_DT_WARN`` = 0.5 at the stiffened
    Hertzian peak and raises ValueError when omega_peak dt >= 2 (velocity Verlet is unstable there).
    Measured on stiff 1 mm grains (gamma = 1e-3 J/m^2, E = 1e11 Pa) at dt = 0.1 t_c: ledger closure 1e-2
    at omega dt = 0.35, 3e-2 at 0.45, 0.1 at 0.7; at 2.03 the pair leaves at 2.3 times its impact
    speed. The presets stay below 0.42 up to 100 m/s. Also with ``dt``: warns when v dt > delta_c
    (``ADHESION_STEP_LIMIT``): the adhesive range is crossed within a step and the snap-in / snap-off
    booking of ``dissipated_normal`` becomes step error (ice above 43 m/s, silicate above 0.8 m/s;
    measured absolute ledger errors 0.1 F_c delta_c at v dt = 0.7 delta_c, 1-2 at 2.3, 36-56 at 12,
    5e3-7e3 at 124, while ``closure_error()`` -- relative to the kinetic energy -- stays <= 1e-2).
    Returns :func:`peak_overlap`'s numbers, ``omega_dt``, ``step_over_delta_c`` and the speed in units
    of :func:`sticking_velocity`.
    """
    c = _jkr(model)
    if c is None:
        return {}
    v = abs(float(relative_speed))
    if not math.isfinite(v):
        raise ValueError(f"impact speed must be finite, got {relative_speed!r}")
    info = peak_overlap(model, v)
    info["over_sticking_velocity"] = v / sticking_velocity(model)
    if info["strain"] > strain_limit:
        warnings.warn(
            f"an impact at {v:.3g} m/s ({info['over_sticking_velocity']:.3g} v_stick) compresses a contact to "
            f"delta = {info['strain']:.3g} R (a = {info['contact_radius'] / c.reduced_radius:.3g} R), beyond the "
            f"small-strain limit {strain_limit:g} R of JKR theory: the contact law (no plasticity, no "
            f"fragmentation) is outside its validity",
            ModelValidityWarning, stacklevel=2,
        )
    if dt is not None:
        wdt = info["omega"] * float(dt)
        info["omega_dt"] = wdt
        msg = (f"an impact at {v:.3g} m/s stiffens the contact to {info['stiffness']:.3g} N/m at its peak "
               f"(delta = {info['strain']:.3g} R): omega dt = {wdt:.3g} with dt = {float(dt):.3g} s")
        if wdt >= 2.0:
            raise ValueError(msg + f"; velocity Verlet needs omega dt < 2: use dt < {2.0 / info['omega']:.3g} s "
                             f"(1 step per {2.0 / info['omega'] / c.collision_time:.3g} t_c)")
        if wdt > OMEGA_DT_WARN:
            warnings.warn(msg + f" > {OMEGA_DT_WARN:g}: the impact is poorly resolved (energy error ~ (omega dt)^2 / 8); "
                          f"dt <= {OMEGA_DT_WARN / info['omega']:.3g} s resolves it",
                          NumericalResolutionWarning, stacklevel=2)
        info["step_over_delta_c"] = _adhesion_step(model, v, float(dt), "an impact", stacklevel=2)
    return info


def _adhesion_step(model, speed, dt, what, stacklevel=2):
    """speed * dt / delta_c, warned above ``ADHESION_STEP_LIMIT``."""
    c = _jkr(model)
    ratio = speed * dt / c.delta_c
    if ratio > ADHESION_STEP_LIMIT:
        warnings.warn(
            f"{what} at {speed:.3g} m/s shifts a contact by {ratio:.3g} delta_c per step (dt = {dt:.3g} s): the "
            f"adhesive range delta_c = {c.delta_c:.3g} m is crossed within a step, so snap-in and pull-off are not "
            f"resolved and the normal-dissipation booking is step error (silicate at 100 m/s: 124 delta_c per step, "
            f"8.9e3 F_c delta_c booked for a ~1.5 F_c delta_c loss); dt <= {ADHESION_STEP_LIMIT * c.delta_c / speed:.3g} s "
            f"resolves it",
            NumericalResolutionWarning, stacklevel=stacklevel + 1,
        )
    return ratio


def check_boundary_speed(box_rates, model, dt) -> dict:
    """Moving periodic images (``box_rates`` = dL/dt per axis [m/s], e.g. ``Simulation.boundary.motion(sim.box)["image_velocity"]``) pull a
    contact across a face apart at |dL/dt|: warned (``NumericalResolutionWarning``) when that moves it by
    more than delta_c in a step (ice: |dL/dt| > 44 m/s, i.e. v_b > 22 m/s; silicate: v_b > 0.4 m/s)."""
    if _jkr(model) is None or box_rates is None:
        return {}
    rate = float(np.max(np.abs(np.asarray(box_rates, dtype=float)), initial=0.0))
    if rate == 0.0:
        return {}
    return dict(boundary_step_over_delta_c=_adhesion_step(model, rate, float(dt), "moving periodic images"))


def check_initial_velocities(v, model, dt=None, strain_limit=STRAIN_LIMIT) -> dict:
    """:func:`check_impact_speed` at an upper bound of any pair's relative speed: the norm of the
    per-axis velocity ranges. An instability found there is only warned (``NumericalResolutionWarning``),
    since the two fastest monomers need not meet."""
    v = np.asarray(v, dtype=float)
    if _jkr(model) is None or v.ndim != 2 or v.shape[0] < 2:
        return {}
    vmax = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if vmax == 0.0:
        return {}
    try:
        info = check_impact_speed(model, vmax, dt, strain_limit)
    except ValueError as exc:
        warnings.warn(f"initial velocities (relative speeds up to {vmax:.3g} m/s): {exc}", NumericalResolutionWarning,
                      stacklevel=2)
        info = peak_overlap(model, vmax)
    info["relative_speed_bound"] = vmax
    return info


def check_damping(model, dt, coordination=DEFAULT_COORDINATION) -> dict:
    """The normal damping k_n against the stability bound of its explicit integration (module docstring).

    Raises ValueError when k_n >= :func:`damping_bound` (z = 1): even a lone contact pair is unstable
    (measured: at 1.01 times the bound a relaxed pair blows apart at ~100 m/s, the ledger open by 0.99;
    at 0.99 times it relaxes). Warns ``NumericalResolutionWarning`` when k_n >= the bound for a monomer
    with ``coordination`` contacts. Returns both bounds.
    """
    c = _jkr(model)
    if c is None:
        return {}
    kn = float(model.damping_coefficient)
    dt = float(dt)
    pair = damping_bound(model, dt, 1)
    multi = damping_bound(model, dt, coordination)
    info = dict(pair_bound=pair, coordination_bound=multi, c_dt_over_m=kn * dt / c.collision_time)
    where = (f"damping_coefficient k_n = {kn:.4g} at dt = {dt:.4g} s = {dt / c.collision_time:.3g} t_c "
             f"(c dt / m0 = k_n dt / t_c = {info['c_dt_over_m']:.3g})")
    if kn > 0 and kn >= pair:
        raise ValueError(
            f"{where}: the explicit normal damping is unstable for a contact pair; it needs "
            f"c dt / m0 < 1 - (omega_N dt)^2 / 4, i.e. k_n < {pair:.4g} at this dt (k_n < {multi:.4g} for a "
            f"monomer with {coordination:g} contacts); lower k_n or dt"
        )
    if kn > 0 and kn >= multi:
        warnings.warn(
            f"{where} exceeds {multi:.4g}, the stability bound of the explicit normal damping for a monomer "
            f"with {coordination:g} contacts (c dt / m0 < 1/z - (omega_N dt)^2 / 4; a pair is stable up to "
            f"k_n = {pair:.4g}): a compressed aggregate can go unstable",
            NumericalResolutionWarning, stacklevel=2,
        )
    return info


def check_time_step(dt, model, coordination=DEFAULT_COORDINATION) -> dict:
    """dt in (0, model.max_stable_dt()] (ValueError stating the bound, as ``Integrator.check_dt``), then
    :func:`check_damping`."""
    bound = model.max_stable_dt()
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a number [s], got {dt!r}") from None
    if not (math.isfinite(dt) and 0.0 < dt <= bound):
        c = _jkr(model)
        extra = f" = {bound / c.collision_time:.3g} t_c" if c is not None else ""
        raise ValueError(
            f"dt = {dt:.4g} s is outside the stable range (0, {bound:.4g}] s{extra} for {type(model).__name__} "
            f"(default {model.default_dt():.4g} s)"
        )
    info = dict(max_stable_dt=bound)
    info.update(check_damping(model, dt, coordination))
    return info


def _lengths(box_lengths):
    if box_lengths is None:
        return np.full(3, np.inf)
    L = np.array([np.inf if b is None else float(b) for b in np.broadcast_to(np.asarray(box_lengths, dtype=object), (3,))])
    L[~np.isfinite(L) | (L >= 1e299) | (L <= 0)] = np.inf
    return L


def close_pairs(x, distance, box_lengths=None):
    """(M, 2) index pairs i < j closer than ``distance`` [m], minimum image on the periodic axes
    (``box_lengths``: three edges, inf or None for an open axis), and their (M,) distances."""
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    L = _lengths(box_lengths)
    y = x.copy()
    size = np.empty(3)
    for a in range(3):
        if np.isfinite(L[a]):
            y[:, a] = np.mod(y[:, a], L[a])
            y[y[:, a] >= L[a], a] = 0.0  # mod rounding
            size[a] = L[a]
        else:
            y[:, a] -= y[:, a].min()
            # wide enough that the wrapped distance exceeds any query distance
            size[a] = 2.0 * (y[:, a].max() + distance) + 1.0 + 1e-9 * abs(y[:, a].max())
    pairs = cKDTree(y, boxsize=size).query_pairs(distance, output_type="ndarray").astype(np.int64)
    if len(pairs) == 0:
        return pairs.reshape(0, 2), np.zeros(0)
    pairs.sort(axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    for a in range(3):
        if np.isfinite(L[a]):
            d[:, a] -= L[a] * np.floor(d[:, a] / L[a] + 0.5)
    return pairs, np.linalg.norm(d, axis=1)


def check_initial_positions(x, model, box_lengths=None, max_overlap=None, radii=None) -> dict:
    """Refuse coincident or deeply overlapping monomers at the start (ValueError naming the pairs).

    ``max_overlap`` [m] defaults to :func:`deep_overlap_limit` (0.1 R, or 2 delta0 if larger: ice
    0.05 r0 = 4.9 delta0). Coincident monomers (centre distance < 1e-9 r0) have no contact normal (the
    step divides by zero); a deep overlap starts with a force far beyond the model's validity (a pair
    at 0.2 r0 overlap flies apart at 75 m/s). ``box_lengths``: the periodic edges (inf or None for an
    open axis), e.g. ``Simulation.box_lengths``. Returns the number of overlapping pairs and the deepest
    overlap.

    Unequal monomers (``radii`` [m]): the overlap of pair (i, j) is r_i + r_j - d_ij, and its limit that of
    its reduced radius R = r_i r_j / (r_i + r_j): 0.1 R or 2 delta0(R), delta0 ~ R^(1/3) (``max_overlap``,
    when given, holds for every pair).
    """
    x = np.asarray(x, dtype=float)
    if _unequal(radii):
        return _check_unequal_positions(x, model, box_lengths, max_overlap, np.asarray(radii, dtype=float))
    r0 = float(model.radius)
    lim = deep_overlap_limit(model) if max_overlap is None else float(max_overlap)
    pairs, d = close_pairs(x, 2.0 * r0 - lim, box_lengths)
    info = dict(deep_pairs=len(pairs), max_overlap=float(2.0 * r0 - d.min()) if len(d) else 0.0, limit=lim)
    if len(pairs) == 0:
        return info
    order = np.argsort(d, kind="stable")[:MAX_NAMED]
    parts = []
    for q in order:
        i, j = (int(t) for t in pairs[q])
        if d[q] < 1e-9 * r0:
            parts.append(f"particles {i} and {j} coincide (centre distance {d[q]:.3g} m)")
        else:
            parts.append(f"particles {i} and {j} overlap by {(2.0 * r0 - d[q]) / r0:.3g} r0 (centre distance {d[q] / r0:.4g} r0)")
    more = f"; {len(pairs)} such pairs in all, the {MAX_NAMED} closest named" if len(pairs) > MAX_NAMED else ""
    raise ValueError(
        "; ".join(parts) + more + f". Starting overlaps must stay below {lim / r0:.3g} r0 = {lim:.3g} m "
        f"(r0 = {r0:.3g} m): move the monomers apart (hit-and-stick contacts sit at 2 r0)"
    )


def check_scene(x, v, model, dt, box_lengths=None, box_rates=None, coordination=DEFAULT_COORDINATION,
                strain_limit=STRAIN_LIMIT, radii=None) -> dict:
    """Every check above, in order: material, time step and damping, positions, velocities, moving images.
    Meant for ``Simulation.__init__``: ``checks.check_scene(self.x, self.v, self.model, self.dt,
    self.box_lengths, image_velocity)``. Returns the merged numbers ({} inside :func:`disabled`).

    Unequal monomers (``radii`` [m], the scene's per-particle radii): the validity at the smallest and the
    largest pair, the overlaps per pair (:func:`check_initial_positions`), and the time step, damping,
    velocities and moving images at the smallest pair (two monomers of r_min: the shortest t_c, the stiffest
    mode per mass, the smallest delta_c), the JKR-DT constants there from :func:`pair_model`."""
    if not _ENABLED[0]:
        return {}
    info = {}
    if _unequal(radii):
        info.update(check_model_validity(model, strain_limit, radii=radii))
        small, label = model, "the reference pair"
        if _jkr(model) is not None:
            rmin = float(np.min(radii))
            small, label = pair_model(model, rmin), f"the smallest pair (two monomers of r = {rmin:.4g} m)"
        info.update(_at_pair(label, check_time_step, dt, small, coordination))
        info.update(check_initial_positions(x, model, box_lengths, radii=radii))
        info.update(_at_pair(label, check_initial_velocities, v, small, dt, strain_limit))
        info.update(_at_pair(label, check_boundary_speed, box_rates, small, dt))
        return info
    info.update(check_model_validity(model, strain_limit))
    info.update(check_time_step(dt, model, coordination))
    info.update(check_initial_positions(x, model, box_lengths))
    info.update(check_initial_velocities(v, model, dt, strain_limit))
    info.update(check_boundary_speed(box_rates, model, dt))
    return info


_ENABLED = [True]


@contextlib.contextmanager
def disabled():
    """Within this block :func:`check_scene` checks nothing (the individual checks still work)."""
    old = _ENABLED[0]
    _ENABLED[0] = False
    try:
        yield
    finally:
        _ENABLED[0] = old
