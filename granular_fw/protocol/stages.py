"""Compress, Stretch and Relax stages (Kataoka et al. 2013b compression; T19 section 2.4 stretching)."""

from __future__ import annotations

import math
import warnings
from typing import ClassVar

import attrs
import numpy as np

from .base import Protocol


class PhysicsWarning(UserWarning):
    """A setting that makes the run non-static (too fast for the sound speed)."""


class PercolationError(RuntimeError):
    """The network does not span the box along the stretching axis."""


def _pos_int(instance, attribute, value):
    if not (isinstance(value, int) and value >= 1):
        raise ValueError(f"{attribute.name} must be an integer >= 1, got {value!r}")


def _set_rates(sim, speed=(0.0, 0.0, 0.0), strain=(0.0, 0.0, 0.0)):
    sim.boundary.set_motion(sim.box, speed=speed, strain_rate=strain)


def _edges(sim):
    return sim.boundary.edges(sim.box)


def _law(stage, sim):
    """What a stage's scales come from: its ``scales`` (unequal monomers), else the scene's law."""
    return sim.model if stage.scales is None else stage.scales


@attrs.define
class Compress(Protocol):
    """Static isotropic compression: all three periodic edges shrink at the strain rate
    dL/dt = -min(C_v / t_c, 2 beta c_s,eff(phi) / L) L, t_c and c_s,eff the contact law's
    (``collision_time``, ``network_sound_speed``) (Kataoka et al. 2013b use a constant C_v; the
    optional sound-speed cap keeps the face speed |dL/dt|/2 below beta c_s,eff). ``spanning_speed_ratio``
    beta_s lowers the cap to min(beta, beta_s) once the contact network spans the box along all three
    axes: c_s,eff is the sound speed of a spanning network, so only then can the faces outrun the
    network's response; before it the shrinking box only brings periodic images closer. ``breaking_speed_ratio``
    kappa also holds the face below throttle x kappa v_break, v_break = sqrt(2 E_break / m0) of the law
    (``ContactModel.breaking_speed``): the kinetic criterion below (kinetic energy per monomer <= E_break) made a
    cap, since a face at v_f drives ~m0 v_f^2 / 2 per monomer of affine motion. Where the network releases
    energy faster than that (dense silicate: ~4x less kinetic energy per 3x slower face above phi = 0.3), the
    measured kinetic energy steers ``throttle`` (``steer``): x 0.8 at an update above ``KINETIC_TARGET``,
    / 0.95 below half of it, within [``THROTTLE_MIN``, 1]. At every target
    filling factor the full state is snapshotted (``context["snapshot"](sim, phi)``), so one compression
    serves a whole phi_init sweep. Stops at the largest target."""

    name: ClassVar[str] = "compress"
    targets: tuple = attrs.field(converter=lambda t: tuple(sorted(float(x) for x in np.atleast_1d(t))))
    rate: float = attrs.field(default=1e-5, converter=float)  # C_v
    max_speed_ratio: float | None = 1.0  # beta; None: constant C_v
    spanning_speed_ratio: float | None = None  # beta_s, the cap once the network spans; None: beta throughout
    breaking_speed_ratio: float | None = None  # kappa: face <= kappa v_break once the network spans; None: no such cap
    grid: int = attrs.field(default=100, validator=_pos_int)
    reached: list = attrs.field(factory=list)
    start_step: int = 0
    #: the largest face speed |dL/dt|/2 over c_s,eff(phi) seen at any update (the cap is max_speed_ratio)
    max_face_ratio: float = 0.0
    _phi_start: float = attrs.field(default=0.0, alias="_phi_start")
    #: the filling factor at which the network was first seen spanning the box (0: not yet)
    spanning_phi: float = 0.0
    #: the largest face speed over c_s,eff(phi) at an update where the network spans the box
    max_face_ratio_spanning: float = 0.0
    #: the largest kinetic energy per monomer over the law's contact breaking energy at an update where
    #: the network spans the box (0: not measured; the law gives no breaking energy)
    max_kinetic_ratio_spanning: float = 0.0
    #: the fraction of kappa v_break in force (steered by the kinetic energy), and the smallest one used
    throttle: float = 1.0
    min_throttle: float = 1.0

    #: the kinetic energy per monomer over E_break the breaking-speed cap steers below: a quarter of the
    #: static threshold, since single updates reach 2-3x the median (silicate, N = 256, phi 0.4-0.5)
    KINETIC_TARGET: ClassVar[float] = 0.25
    THROTTLE_MIN: ClassVar[float] = 1.0 / 64
    #: where t_c, c_s,eff, E_break and v_break come from: None, the law (sim.model); for unequal monomers the
    #: distribution's scales (``TensileConfig.scales()``, protocol/polydisperse.py says which radius sets which)
    scales: object = attrs.field(default=None, eq=False, repr=False)

    @targets.validator
    def _t(self, attribute, value):
        if not value or not all(0 < x < 0.74 for x in value):
            raise ValueError(f"targets (filling factors) must lie in (0, 0.74), got {value!r}")

    @rate.validator
    def _r(self, attribute, value):
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"compression rate C_v must be > 0, got {value!r}")

    @staticmethod
    def strain_rate_law(model, phi, edge, rate, beta, face_cap=None):
        """|dln L/dt| = min(C_v / t_c, 2 beta c_s,eff(phi) / L, 2 face_cap / L): K13b's constant rate C_v,
        with the face speed capped at beta c_s,eff (T19 Eq. 10; beta None: no cap) and at ``face_cap`` [m/s]
        (None: none). The stage, its ETA and the presets' step prediction all use this one law."""
        r = rate / model.collision_time()
        if beta is not None:
            r = min(r, 2.0 * beta * float(model.network_sound_speed(phi)) / edge)
        if face_cap is not None:
            r = min(r, 2.0 * face_cap / edge)
        return r

    @staticmethod
    def breaking_face_cap(model, breaking_speed_ratio):
        """kappa v_break [m/s] (None without kappa, or for a law without a breaking energy)."""
        if breaking_speed_ratio is None:
            return None
        v_break = model.breaking_speed()
        return None if v_break is None else breaking_speed_ratio * v_break

    def _strain_rate(self, sim):
        spans = self.spanning_phi > 0
        beta = self.cap(self.max_speed_ratio, self.spanning_speed_ratio, spans)
        cap = self.breaking_face_cap(_law(self, sim), self.breaking_speed_ratio)
        return self.strain_rate_law(_law(self, sim), sim.filling_factor(), _edges(sim)[0], self.rate, beta,
                                    None if cap is None else self.throttle * cap)

    def steer(self, kinetic_ratio):
        """The throttle on kappa v_break from the kinetic energy per monomer over E_break at this update
        (deterministic: decided on the stage grid from the state, so a resumed run steers the same)."""
        if self.breaking_speed_ratio is None:
            return
        if kinetic_ratio > self.KINETIC_TARGET:
            self.throttle = max(self.THROTTLE_MIN, 0.8 * self.throttle)
        elif kinetic_ratio < 0.5 * self.KINETIC_TARGET:
            self.throttle = min(1.0, self.throttle / 0.95)
        self.min_throttle = min(self.min_throttle, self.throttle)

    @staticmethod
    def spanning_phi_estimate(n: int) -> float:
        """The filling factor at which a compressed BCCA of ``n`` monomers first spans the box, for step
        predictions: 0.022 (N/1024)^-0.7, fitted to the first spanning updates measured at N = 256
        (0.058, seed 2) and N = 1024 (0.017-0.027, seeds 1-3)."""
        return 0.022 * (n / 1024) ** -0.7

    @staticmethod
    def cap(max_speed_ratio, spanning_speed_ratio, spanning: bool):
        """The face-speed cap in force: beta, or min(beta, beta_s) once the network spans (None: no cap)."""
        if spanning_speed_ratio is None or not spanning:
            return max_speed_ratio
        return spanning_speed_ratio if max_speed_ratio is None else min(max_speed_ratio, spanning_speed_ratio)

    @staticmethod
    def speed_ratio_at(phi, n, max_speed_ratio, spanning_speed_ratio):
        """The face-speed cap beta in force at ``phi`` (predictions; the stage itself detects spanning)."""
        return Compress.cap(max_speed_ratio, spanning_speed_ratio, phi >= Compress.spanning_phi_estimate(n))

    def _check_spanning(self, sim):
        """Record the first update at which the contact network spans the box (a graph search,
        ~0.5 ms at N = 1024; run on the stage grid only until it first succeeds)."""
        if self.spanning_phi > 0:
            return True
        from ..aggregates import percolates

        if percolates(sim.x, sim.contacts(), _edges(sim)):
            self.spanning_phi = float(sim.filling_factor())
            return True
        return False

    def start(self, sim, context):
        if not all(sim.periodic):
            raise ValueError("Compress needs a fully periodic box (boundary='compressing_periodic' or 'periodic')")
        self.start_step = sim.step
        self._phi_start = sim.filling_factor()
        if sim.filling_factor() >= self.targets[-1]:
            raise ValueError(f"the box is already at phi = {sim.filling_factor():.4g} >= target {self.targets[-1]}")
        self.update(sim, context)

    #: kinetic energy per monomer, over the contact breaking energy, above which a spanning network is
    #: not compressed statically: a monomer then carries the energy to break a contact (N = 1024 at the
    #: defaults: ice 0.02-0.04, ~0.15 at xi_crit = 32 A without losing contacts; silicate 0.5 at phi = 0.1,
    #: 1.7 at 0.2, 9 at 0.4, where its states lose a third of their contacts; docs/results.md "Fig. 11"; at
    #: C_v <= 2.5e-6 silicate reads 0.34-0.36 at N = 256, a floor the rolling avalanches set whatever the rate)
    STATIC_KINETIC_RATIO: ClassVar[float] = 1.0

    def _kinetic_ratio(self, sim):
        """Kinetic energy per monomer (translation and rotation, each monomer's own mass and inertia) over the
        law's contact breaking energy (unequal monomers: at the network's radius), or None where it gives none."""
        from .polydisperse import kinetic_energy_per_monomer

        e_break = _law(self, sim).contact_breaking_energy()
        if not e_break:
            return None
        return kinetic_energy_per_monomer(sim) / e_break  # each monomer with its own mass

    def update(self, sim, context):
        spans = self._check_spanning(sim) if (self.spanning_speed_ratio is not None
                                              or sim.step % (10 * self.grid) == 0) else self.spanning_phi > 0
        if spans:
            k = self._kinetic_ratio(sim)
            if k is not None:
                self.steer(k)
                self.max_kinetic_ratio_spanning = max(self.max_kinetic_ratio_spanning, k)
                if k > self.STATIC_KINETIC_RATIO and not context.get("_warned_kinetic"):
                    context["_warned_kinetic"] = True
                    warnings.warn(
                        f"compression: the kinetic energy per monomer is {k:.2g} x the contact breaking energy at "
                        f"phi = {sim.filling_factor():.3g} with a spanning network (above "
                        f"{self.STATIC_KINETIC_RATIO:g}): the compression is not static and breaks contacts "
                        f"(lower the face cap in units of the breaking speed, --compression-breaking-ratio, "
                        f"{self.breaking_speed_ratio} here, or the rate C_v: silicate is static from C_v = 5e-6 down, "
                        f"docs/results.md 'Fig. 11')",
                        PhysicsWarning, stacklevel=2)
        r = -self._strain_rate(sim)
        _set_rates(sim, strain=(r, r, r))
        cs = float(_law(self, sim).network_sound_speed(sim.filling_factor()))
        face = 0.5 * abs(r) * _edges(sim)[0]
        self.max_face_ratio = max(self.max_face_ratio, face / cs)
        if self.spanning_phi > 0:
            self.max_face_ratio_spanning = max(self.max_face_ratio_spanning, face / cs)
        # c_s,eff describes a network that spans the box; before the aggregate touches its images
        # there is nothing to propagate sound across, so only then is a fast face a problem
        # (the relative margin: a face at exactly a 0.3 cap differs from 0.3 c_s,eff in the last bits)
        if face > 0.3 * cs * (1.0 + 1e-9) and not context.get("_warned_compress"):
            if self._check_spanning(sim):
                context["_warned_compress"] = True
                warnings.warn(
                    f"compression face speed {face:.3g} m/s exceeds 0.3 c_s,eff = {0.3 * cs:.3g} m/s at phi = "
                    f"{sim.filling_factor():.3g} with a spanning network: the compression is not static "
                    f"(lower the rate C_v, the cap max_speed_ratio or spanning_speed_ratio)", PhysicsWarning, stacklevel=2)

    def steps_left(self, sim, points: int = 400) -> float:
        """Predicted steps from the current phi to the last target under the stage's own rate law,
        integrated in ln phi (dln phi/dt = 3 x strain rate) on ``points`` nodes; before the network spans,
        the cap switches at ``spanning_phi_estimate``. Cheap enough to call at every progress line."""
        phi, t = sim.filling_factor(), self.targets[-1]
        if phi >= t:
            return 0.0
        v = sim.volume * phi  # the monomers' volume: L(phi) = (v / phi)^(1/3)
        spans = self.spanning_phi > 0
        span_at = self.spanning_phi_estimate(sim.n)
        h = math.log(t / phi) / points
        total = 0.0
        for q in range(points):
            p = phi * math.exp((q + 0.5) * h)
            now = spans or p >= span_at
            beta = self.cap(self.max_speed_ratio, self.spanning_speed_ratio, now)
            cap = self.breaking_face_cap(_law(self, sim), self.breaking_speed_ratio)
            cap = None if cap is None else self.throttle * cap
            total += h / (3.0 * self.strain_rate_law(_law(self, sim), p, (v / p) ** (1.0 / 3.0), self.rate, beta, cap))
        return total / sim.dt

    def progress(self, sim):
        """('compress: phi now -> target', fraction of the stage's steps done): the steps left are
        predicted (``steps_left``), so the ETA follows the rate law, which slows the start (the
        face-speed cap follows c_s,eff ~ phi) far more than a fraction of ln phi would say."""
        phi, t = sim.filling_factor(), self.targets[-1]
        done = sim.step - self.start_step
        left = self.steps_left(sim)
        frac = done / (done + left) if done + left > 0 else None
        return f"compress: phi {phi:.4g} -> {t:g}", frac

    def done(self, sim, context):
        phi = sim.filling_factor()
        for t in self.targets:
            if phi >= t and t not in self.reached:
                self.reached.append(t)
                snap = context.get("snapshot")
                if snap is not None:
                    snap(sim, t)
        return phi >= self.targets[-1]

    def finish(self, sim, context):
        sim.boundary.stop(sim.box)

    def state_dict(self):
        return {"reached": list(self.reached), "start_step": self.start_step, "max_face_ratio": self.max_face_ratio,
                "phi_start": self._phi_start, "spanning_phi": self.spanning_phi,
                "max_face_ratio_spanning": self.max_face_ratio_spanning,
                "max_kinetic_ratio_spanning": self.max_kinetic_ratio_spanning,
                "throttle": self.throttle, "min_throttle": self.min_throttle}

    def load_state_dict(self, state):
        self.reached = list(state.get("reached", []))
        self.start_step = int(state.get("start_step", 0))
        self.max_face_ratio = float(state.get("max_face_ratio", 0.0))
        self._phi_start = float(state.get("phi_start", 0.0))
        self.spanning_phi = float(state.get("spanning_phi", 0.0))
        self.max_face_ratio_spanning = float(state.get("max_face_ratio_spanning", 0.0))
        self.max_kinetic_ratio_spanning = float(state.get("max_kinetic_ratio_spanning", 0.0))
        self.throttle = float(state.get("throttle", 1.0))
        self.min_throttle = float(state.get("min_throttle", 1.0))


@attrs.define
class Relax(Protocol):
    """Hold the box fixed for ``steps`` steps (damping removes excess kinetic energy)."""

    name: ClassVar[str] = "relax"
    steps: int = attrs.field(default=10_000, validator=_pos_int)
    grid: int = attrs.field(default=100, validator=_pos_int)
    start_step: int = 0

    def start(self, sim, context):
        self.start_step = sim.step
        sim.boundary.stop(sim.box)

    def done(self, sim, context):
        return sim.step - self.start_step >= self.steps

    def progress(self, sim):
        return f"relax: step {sim.step - self.start_step} of {self.steps}", (sim.step - self.start_step) / self.steps

    def state_dict(self):
        return {"start_step": self.start_step}

    def load_state_dict(self, state):
        self.start_step = int(state.get("start_step", 0))


def windows_per_group(phi_start, phi_ends, max_phi_change=0.1) -> int:
    """How many consecutive stress windows make one averaging window of T19 section 2.5: the most whose
    phi stays within ``max_phi_change`` (relative) of ``phi_start`` (``phi_ends``: phi at the end of each
    window, from the stretch's start); at least 1. The analysis merges windows into groups of this size
    for P_max (``coarsen_windows``), and the stop rule waits for this many times ``stop_windows``."""
    k = 1
    while k < len(phi_ends) and abs(phi_ends[k] - phi_start) / phi_start <= max_phi_change:
        k += 1
    return k


def stop_window_count(phi, counts, grid, phi_init, stop_windows=3, max_phi_change=None) -> int:
    """The stress windows the stop rule waits for: ``stop_windows``, or that many averaging windows of
    ``windows_per_group`` full windows each when ``max_phi_change`` is given."""
    if max_phi_change is None:
        return stop_windows
    full = np.asarray(counts) == grid
    return stop_windows * windows_per_group(phi_init, np.asarray(phi, float)[full], max_phi_change)


def stretch_stop(px, phi, counts, grid, phi_init, stop_stress_ratio=0.2, stop_windows=3,
                 transient_phi_ratio=0.9, decision_phi_ratio=0.8, smooth=3, max_phi_change=None):
    """The stop rule of :class:`Stretch` on the window series of the stretch so far (pure, for tests).

    Only full windows (``counts == grid``) that end at phi <= ``transient_phi_ratio`` phi_init count: a
    partial window or the start transient never enters. The reference peak is the largest median of
    ``smooth`` consecutive counting windows, so one noisy window cannot set it. The run stops once the
    last ``stop_windows`` counting windows all lie below ``stop_stress_ratio`` x that peak, and never
    before phi <= ``decision_phi_ratio`` phi_init. With ``max_phi_change`` (Stretch's default 0.1) the
    count is ``stop_windows`` averaging windows of T19 section 2.5 (``windows_per_group`` stress windows
    each), the scale P_max is measured on: a dip shorter than that (one load-bearing chain breaking and the
    next one loading, at large r0 / xi_crit) does not end the run. Returns (stop, reference peak)."""
    px, phi, counts = (np.asarray(a, float) for a in (px, phi, counts))
    ok = (counts == grid) & (phi <= transient_phi_ratio * phi_init)
    p = px[ok]
    n_stop = stop_window_count(phi, counts, grid, phi_init, stop_windows, max_phi_change)
    if len(p) < max(smooth, n_stop) or not len(phi) or phi[-1] > decision_phi_ratio * phi_init:
        return False, math.nan
    med = np.median(np.lib.stride_tricks.sliding_window_view(p, smooth), axis=1)
    peak = float(med.max())
    if not peak > 0:
        return False, peak
    return bool(np.all(p[-n_stop:] < stop_stress_ratio * peak)), peak


@attrs.define
class Stretch(Protocol):
    """One-direction stretching by moving periodic boundaries (T19 section 2.4): the x faces move out at
    ``boundary_speed`` v_b, L_x = L0 + 2 v_b t (Eq. 11), y and z fixed. Decisions every ``grid`` steps
    counted from the stage's first step, which should equal the stress window (the virial observer's
    windows start with the stage). Stops at phi <= ``stop_phi_ratio`` phi_init, or by
    :func:`stretch_stop` once P_x has fallen well below its peak.

    v_b >= c_s,eff(phi_init) (the law's ``network_sound_speed``; T19 Eq. 10 for JKR-DT) is refused unless
    ``allow_dynamic``; above ``quasi_static_ratio`` c_s,eff it warns and ``quasi_static`` is False."""

    name: ClassVar[str] = "stretch"
    boundary_speed: float = attrs.field(default=0.1, converter=float)
    grid: int = attrs.field(default=10_000, validator=_pos_int)
    stop_phi_ratio: float = 0.35
    stop_stress_ratio: float = 0.2
    stop_windows: int = 3
    # the stop rule counts averaging windows of <= 10 % phi change (None: stress windows, the rule before)
    stop_phi_change: float | None = 0.1
    transient_phi_ratio: float = 0.9
    decision_phi_ratio: float = 0.8
    quasi_static_ratio: float = 0.3
    allow_dynamic: bool = False
    check_percolation: bool = True
    phi_init: float = math.nan
    start_step: int = 0
    peak: float = -math.inf
    peak_phi: float = math.nan
    speed_ratio: float = math.nan
    #: v_b over the breaking speed sqrt(2 E_break / m) (nan: the law gives no breaking energy)
    breaking_speed_ratio: float = math.nan
    stop_reason: str = ""
    #: unequal monomers: 2 <R> over the contacts when the stretch starts [m] (nan: equal monomers)
    contact_radius_start: float = math.nan
    #: as Compress.scales
    scales: object = attrs.field(default=None, eq=False, repr=False)

    #: v_b over sqrt(2 E_break / m) above which the stretch warns: dense silicate (N = 1024, 5 seeds) reads
    #: 0.48 / 0.27 / 0.08 x Eq. 33 at phi_init = 0.3 / 0.4 / 0.5 with v_b = 0.95 / 1.26 / 1.58 x that speed, and
    #: 1.8-6.7x more at a quarter of it, where halving v_b again changes nothing (paired 0.99, 1.03 at 0.4,
    #: 0.5); at phi_init = 0.2, 0.63 x reads 7 % below a quarter of it (docs/results.md, "Fig. 11"). The ice
    #: defaults stretch at 0.08 x (phi_init = 0.1) to 0.4 x (0.5).
    BREAKING_SPEED_RATIO: ClassVar[float] = 0.5

    @boundary_speed.validator
    def _v(self, attribute, value):
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"boundary_speed v_b must be > 0 [m/s], got {value!r}")

    @property
    def quasi_static(self) -> bool:
        """v_b <= 0.3 c_s,eff and, where the law gives a breaking energy, v_b <= 0.5 v_break: a stretch that
        either check warns about is not called quasi-static."""
        fast_break = self.breaking_speed_ratio > self.BREAKING_SPEED_RATIO  # False for nan (no E_break)
        return bool(self.speed_ratio <= self.quasi_static_ratio and not fast_break)

    def start(self, sim, context):
        from ..aggregates import percolates

        if not all(sim.periodic):
            raise ValueError("Stretch needs a fully periodic box")
        if self.check_percolation and not percolates(sim.x, sim.contacts(), _edges(sim), axes=(0,)):
            raise PercolationError(
                "the contact network does not span the periodic box along x: stretching would only pull "
                "a free cluster apart and measure no tensile strength. Compress to a higher phi_init or use "
                "more monomers so the aggregate touches its periodic images.")
        self.phi_init = sim.filling_factor()
        if getattr(sim, "polydisperse", False):  # the contacts that carry the tension (a candidate mean radius)
            from ..aggregates.radii import reduced_radii

            c = sim.contacts()
            self.contact_radius_start = 2.0 * float(np.mean(reduced_radii(sim.radii, c))) if len(c) else math.nan
        cs = float(_law(self, sim).network_sound_speed(self.phi_init))
        self.speed_ratio = self.boundary_speed / cs
        check_boundary_speed(self.boundary_speed, cs, self.phi_init, self.allow_dynamic, self.quasi_static_ratio)
        self._check_breaking_speed(sim)
        self.start_step = sim.step
        _set_rates(sim, speed=(2.0 * self.boundary_speed, 0.0, 0.0))

    def _check_breaking_speed(self, sim):
        """c_s,eff (T19 Eq. 10) is set by the rolling energy; a contact pulled apart moves on the scale
        sqrt(2 E_break / m). Where E_roll >> F_c delta_c (silicate: 183, ice: 12) v_b = 0.2 c_s,eff can
        reach that scale, and the stretch then breaks contacts faster than the network can share the load."""
        v_break = _law(self, sim).breaking_speed()
        if v_break is None:
            return
        self.breaking_speed_ratio = self.boundary_speed / v_break
        if self.breaking_speed_ratio > self.BREAKING_SPEED_RATIO:
            warnings.warn(
                f"v_b = {self.boundary_speed:.4g} m/s is {self.breaking_speed_ratio:.2g} x the breaking speed "
                f"sqrt(2 E_break / m) = {v_break:.3g} m/s (above {self.BREAKING_SPEED_RATIO:g}): the stretch may not be "
                f"quasi-static although v_b <= 0.3 c_s,eff (dense silicate reads 1.8-7x low at 0.95-1.6 x that speed); "
                f"check P_max at a lower v_b (--v-b-ratio 0.05; docs/results.md 'Fig. 11')", PhysicsWarning, stacklevel=2)

    def progress(self, sim):
        """('stretch: phi now -> stop', fraction of the way to the phi stop in ln phi)."""
        phi, stop = sim.filling_factor(), self.stop_phi_ratio * self.phi_init
        frac = math.log(self.phi_init / phi) / math.log(1.0 / self.stop_phi_ratio)
        peak = f", peak {self.peak:.4g} Pa" if self.peak > -math.inf else ""
        return f"stretch: phi {phi:.4g} -> {stop:.4g} (or once P_x falls){peak}", frac

    def done(self, sim, context):
        vs = context.get("virial")
        phi = sim.filling_factor()
        if vs is not None and vs.records.get("step") and vs.records["step"][-1] == sim.step and sim.step > self.start_step:
            r = vs.records
            k0 = int(np.searchsorted(np.asarray(r["step"]), self.start_step, side="right"))
            px, ph, cnt = r["tensile_stress"][k0:], r["filling_factor"][k0:], r["window_steps"][k0:]
            if cnt[-1] == self.grid and ph[-1] <= self.transient_phi_ratio * self.phi_init and px[-1] > self.peak:
                self.peak, self.peak_phi = float(px[-1]), float(ph[-1])
            stop, _ = stretch_stop(px, ph, cnt, self.grid, self.phi_init, self.stop_stress_ratio,
                                   self.stop_windows, self.transient_phi_ratio, self.decision_phi_ratio,
                                   max_phi_change=self.stop_phi_change)
            if stop:
                if self.stop_phi_change is None:
                    self.stop_reason = (f"P_x stayed below {self.stop_stress_ratio} x its peak for "
                                        f"{self.stop_windows} windows")
                else:
                    n = stop_window_count(ph, cnt, self.grid, self.phi_init, self.stop_windows, self.stop_phi_change)
                    self.stop_reason = (f"P_x stayed below {self.stop_stress_ratio} x its peak for "
                                        f"{self.stop_windows} averaging windows ({n} windows)")
                return True
        if phi <= self.stop_phi_ratio * self.phi_init:
            self.stop_reason = f"phi reached {self.stop_phi_ratio} phi_init"
            return True
        return False

    def finish(self, sim, context):
        sim.boundary.stop(sim.box)

    def state_dict(self):
        return {"phi_init": self.phi_init, "start_step": self.start_step, "peak": self.peak,
                "peak_phi": self.peak_phi, "speed_ratio": self.speed_ratio, "stop_reason": self.stop_reason,
                "breaking_speed_ratio": self.breaking_speed_ratio, "contact_radius_start": self.contact_radius_start}

    def load_state_dict(self, state):
        for k in ("phi_init", "peak", "peak_phi"):
            setattr(self, k, float(state[k]))
        self.speed_ratio = float(state.get("speed_ratio", math.nan))
        self.breaking_speed_ratio = float(state.get("breaking_speed_ratio", math.nan))
        self.contact_radius_start = float(state.get("contact_radius_start", math.nan))
        self.stop_reason = str(state.get("stop_reason", ""))
        self.start_step = int(state["start_step"])


class DynamicStretchError(ValueError):
    """v_b at or above the effective sound speed: the run would measure inertia, not strength."""


def check_boundary_speed(v_b, sound_speed, phi, allow_dynamic=False, quasi_static_ratio=0.3):
    """Refuse v_b >= c_s,eff unless ``allow_dynamic``; warn above ``quasi_static_ratio`` c_s,eff.
    Returns v_b / c_s,eff."""
    ratio = v_b / sound_speed
    if ratio >= 1.0 and not allow_dynamic:
        raise DynamicStretchError(
            f"boundary_speed v_b = {v_b:.4g} m/s is at or above the effective sound speed c_s,eff = "
            f"{sound_speed:.4g} m/s at phi_init = {phi:.4g} (the contact law's; T19 Eq. 10 for JKR-DT): the "
            f"stretch would measure inertia, not strength. Allowed: v_b < c_s,eff (quasi-static below "
            f"{quasi_static_ratio} c_s,eff = {quasi_static_ratio * sound_speed:.4g} m/s), or pass allow_dynamic (--allow-dynamic)")
    if ratio > quasi_static_ratio:
        warnings.warn(
            f"v_b = {v_b:.4g} m/s = {ratio:.3g} c_s,eff exceeds {quasi_static_ratio} c_s,eff = "
            f"{quasi_static_ratio * sound_speed:.4g} m/s at phi = {phi:.4g} (the contact law's; T19 Eq. 10 for "
            f"JKR-DT): stretching is not quasi-static (results carry quasi_static = false)", PhysicsWarning, stacklevel=3)
    return ratio


def run_stages(sim, stages, context=None, checkpoint=None, checkpoint_every=None, first_stage=0, resumed=False,
               on_chunk=None):
    """Run ``stages`` in order on ``sim``. Decisions at each stage's grid; optional checkpoints every
    ``checkpoint_every`` steps via ``checkpoint(sim, stage_index)``."""
    context = {} if context is None else context
    sim.prime()
    # the stages are operations of the scene (HOOMD's updaters): listed with the running one, for describe()
    sim.operations.stages = list(stages)
    for idx in range(first_stage, len(stages)):
        st = stages[idx]
        sim.operations.stage_index = idx
        context["stage_index"] = idx
        if not (resumed and idx == first_stage):
            st.start(sim, context)
            if "on_stage_start" in context:
                context["on_stage_start"](sim, idx)
        while True:
            # decisions on the stage's own grid, counted from its first step: identical after a resume
            off = (sim.step - getattr(st, "start_step", 0)) % st.grid
            if off == 0:
                st.update(sim, context)
                if st.done(sim, context):
                    break
            k = st.grid - off
            if checkpoint_every:
                k = min(k, checkpoint_every - sim.step % checkpoint_every)
            sim.run(k)
            if on_chunk is not None:
                on_chunk(sim, idx)
            if checkpoint_every and sim.step % checkpoint_every == 0 and checkpoint is not None:
                checkpoint(sim, idx)
        st.finish(sim, context)
    return context
