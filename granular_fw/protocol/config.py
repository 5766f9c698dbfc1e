"""``TensileConfig``: the settings of one tensile-strength run (``granular-fw tensile``), and what follows
from them before the first step: the contact law, v_b, the stress window, the relax length, the box edge.

Every time and speed scale comes from the contact law's protocol API (``ContactModel.collision_time``,
``network_sound_speed``), so any registered law runs the job (``contact_model``, ``--model``).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math

import attrs
import numpy as np

from ..materials import material as _material
from ..validate import check_mapping, check_physics, check_resources, strict_bool
from .scene import COMPRESSION_STARTS

#: keys added after runs were named by their digest: left out of it at these defaults, so a checkpoint of an
#: older run of the same settings still resumes
LATE_KEYS = {"contact_model": "jkr_dt", "model_options": {}, "spanning_speed_ratio": None, "stop_phi_change": None,
             "radius_sigma": 0.0, "radii_file": None, "compression_breaking_ratio": None}

#: the default stretching speed (``boundary_speed_ratio`` None): v_b = min(0.2 c_s,eff(phi_init), 0.3 v_break),
#: v_break = sqrt(2 E_break / m0) of the law. 0.2 c_s,eff: halving it to 0.1 leaves P_max unchanged (ice);
#: 0.3 v_break: every silicate series at <= 0.39 v_break converged in v_b, 0.63 v_break reads 7 % low
#: (docs/results.md, "Fig. 11"); both stay inside the run's own checks (0.3 c_s,eff, Stretch.BREAKING_SPEED_RATIO
#: = 0.5 v_break). Fiducial ice: 0.2 c_s,eff = 0.08 v_break, so v_b is 0.2 c_s,eff as before.
DEFAULT_SOUND_RATIO = 0.2
DEFAULT_BREAKING_RATIO = 0.3


def _in(lo, hi, what, unit="", open_lo=True):
    def check(instance, attribute, value):
        ok = (value > lo if open_lo else value >= lo) and value < hi and math.isfinite(value)
        if not ok:
            raise ValueError(f"{attribute.name} ({what}) must lie in {'(' if open_lo else '['}{lo}, {hi}) {unit}, got {value!r}")
    return check


def _pow2(instance, attribute, value):
    if not (isinstance(value, int) and value >= 16 and value & (value - 1) == 0):
        raise ValueError(f"n must be a power of two >= 16 (hierarchical BCCA), got {value!r}")


@functools.lru_cache(maxsize=16)
def _scales(cfg):
    """DistributionScales of ``cfg``'s BCCA (radii, 2 <R> over its contacts), once per settings."""
    from ..aggregates.radii import mean_radii
    from .polydisperse import DistributionScales
    from .scene import scene_aggregate

    agg = scene_aggregate(cfg)
    return DistributionScales(cfg, agg.radii, 2.0 * mean_radii(agg.radii, agg.contacts).contact_reduced)


def contact_model_class(name: str):
    """The contact law registered as ``name`` (``granular-fw plugins`` lists them)."""
    from ..registry import get_class

    try:
        return get_class("contact_models", name)
    except KeyError as err:
        raise ValueError(f"contact_model (--model): {err.args[0]}") from None


@attrs.frozen(kw_only=True)
class TensileConfig:
    """One tensile-strength run. SI units; defaults give the main job (~5-10 min on 2 cores)."""

    material: str = attrs.field(default="ice")
    # the contact law, by registry name: "jkr_dt" (T19's JKR + Dominik-Tielens, default), "dmt_mindlin", ...
    contact_model: str = attrs.field(default="jkr_dt")
    # the law's own fields other than material and k_n, e.g. {"friction_coefficient": 0.5} for dmt_mindlin
    model_options: dict = attrs.field(factory=dict, converter=dict, hash=False)
    radius: float = attrs.field(default=0.1e-6, converter=float, validator=_in(0, 1e-3, "monomer radius r0", "m"))
    # unequal monomers (issue 26): log-normal radii, sigma of ln r at median ``radius`` (0: equal monomers), or
    # a text file of radii (one per line, m); the BCCA draws / reads them (protocol/scene.py)
    radius_sigma: float = attrs.field(default=0.0, converter=float)
    radii_file: str | None = attrs.field(default=None)
    surface_energy: float | None = None
    critical_rolling_displacement: float | None = None
    # k_n of T19 Eq. 5: a field of JKR-DT; a law without it takes its own damping (model_options)
    damping_coefficient: float = attrs.field(default=0.01, converter=float, validator=_in(0, 10, "k_n", "", open_lo=False))
    n: int = attrs.field(default=1024, validator=_pow2)
    # T19's fiducial phi_init
    phi_init: float = attrs.field(default=0.1, converter=float, validator=_in(0, 0.6, "phi_init"))
    # v_b: None = boundary_speed_ratio x c_s,eff(phi_init) of the law (JKR-DT: T19 Eq. 10 of this material,
    # r0, gamma and xi_crit), or with that None too ("auto") min(0.2 c_s,eff, 0.3 v_break) (DEFAULT_*_RATIO)
    boundary_speed: float | None = attrs.field(
        default=None, converter=attrs.converters.optional(float), validator=attrs.validators.optional(_in(0, 100, "v_b", "m/s")))
    # a number: v_b = that x c_s,eff exactly, as in every run before issue 24 (which resolved the default to 0.2)
    boundary_speed_ratio: float | None = attrs.field(
        default=None, converter=attrs.converters.optional(float),
        validator=attrs.validators.optional(_in(0, 1, "v_b / c_s,eff")))
    # permit v_b >= c_s,eff; strictly a boolean: bool("false") is True (issue 29)
    allow_dynamic: bool = attrs.field(default=False, converter=strict_bool)
    compression_rate: float = attrs.field(default=1e-4, converter=float, validator=_in(0, 1e-2, "C_v"))
    # the compression face speed stays below max_speed_ratio x c_s,eff(phi) at the current phi
    max_speed_ratio: float = attrs.field(default=1.0, converter=float, validator=_in(0, 10, "beta"))
    # ... and below spanning_speed_ratio x c_s,eff(phi) once the network spans the box (None: beta
    # throughout): 0.3, the quasi-static bound of the stretch, so the default compression is static once
    # the network can carry stress (issue 11; +19 % steps for the main job, docs/tensile.md)
    spanning_speed_ratio: float | None = attrs.field(
        default=0.3, converter=attrs.converters.optional(float),
        validator=attrs.validators.optional(_in(0, 10, "beta_s (spanning_speed_ratio)")))
    # ... and, from the start, below this x the law's breaking speed v_break = sqrt(2 E_break / m0), lowered
    # while the kinetic energy per monomer exceeds E_break / 4 (Compress.steer; None: no such cap, the runs
    # before issue 24): static up to 0.31 v_break in every silicate compression measured (docs/tensile.md,
    # "Defaults from the law's own scales")
    compression_breaking_ratio: float | None = attrs.field(
        default=0.25, converter=attrs.converters.optional(float),
        validator=attrs.validators.optional(_in(0, 10, "compression_breaking_ratio (face speed / v_break)")))
    # "first_contact": start at the smallest cube where no periodic image interacts yet (scene.py)
    compression_start: str = attrs.field(default="first_contact")
    # steps at fixed box between compression and stretch; None: half a sound crossing L0 / (2 c_s,eff),
    # rounded up to whole stress windows, so the stretch starts from a settled state
    relax_steps: int | None = None
    window: int | None = None
    # the stretch's stop rule counts averaging windows of <= this change of phi (T19 section 2.5, the scale
    # P_max is taken on); None: stress windows, the rule of the runs before it (docs/tensile.md)
    stop_phi_change: float | None = attrs.field(
        default=0.1, converter=attrs.converters.optional(float),
        validator=attrs.validators.optional(_in(0, 1, "stop_phi_change (relative change of phi)")))
    seed: int = 1
    threads: int | None = None
    frames: int = 20
    initial_state: str | None = None  # a compressed state from ``run_compress(..., states_dir=...)``

    def __attrs_pre_init__(self, **kwargs):
        # every key against its annotated type, whatever the source (granular_fw/validate.py)
        check_mapping(kwargs, type(self), where=f"{type(self).__name__}")

    @material.validator
    def _m(self, attribute, value):
        _material(value)

    @contact_model.validator
    def _cm(self, attribute, value):
        contact_model_class(value)

    @radius_sigma.validator
    def _rs(self, attribute, value):
        from ..aggregates.radii import check_radius_sigma

        check_radius_sigma(value)
        if value > 0 and self.radii_file:
            raise ValueError("give radius_sigma (log-normal radii) or radii_file, not both")

    @radii_file.validator
    def _rf(self, attribute, value):
        if value is not None:  # read now: a bad file is refused before anything runs
            from ..aggregates.radii import read_radii_file

            read_radii_file(value, n=self.n)

    @compression_start.validator
    def _cs(self, attribute, value):
        if value not in COMPRESSION_STARTS:
            raise ValueError(f"compression_start must be one of {COMPRESSION_STARTS}, got {value!r}")

    def model(self):
        """The contact law of this run: ``contact_model`` with the material (and its overrides), k_n where
        the law has it, and ``model_options``."""
        cls = contact_model_class(self.contact_model)
        fields = attrs.fields_dict(cls) if attrs.has(cls) else {}
        over = {"radius": self.radius}
        if self.surface_energy is not None:
            over["surface_energy"] = self.surface_energy
        if self.critical_rolling_displacement is not None:
            over["critical_rolling_displacement"] = self.critical_rolling_displacement
        kw = {"material": _material(self.material, **over)} if "material" in fields else {}
        if "damping_coefficient" in fields:
            kw["damping_coefficient"] = self.damping_coefficient
        elif self.damping_coefficient != attrs.fields(TensileConfig).damping_coefficient.default:
            raise ValueError(f"damping_coefficient (k_n, T19 Eq. 5) is not a setting of {cls.__name__}; "
                             f"give its own fields in model_options: {sorted(f for f in fields if f != 'material')}")
        try:
            return cls(**kw, **self.model_options)
        except TypeError as err:
            raise ValueError(f"model_options {self.model_options} for {cls.__name__}: {err}") from None

    def sound_speed(self, phi_init: float | None = None) -> float:
        """c_s,eff(phi_init) of this run's law (``network_sound_speed``; JKR-DT: T19 Eq. 10) [m/s]."""
        return float(self.scale_model().network_sound_speed(self.phi_init if phi_init is None else phi_init))

    def resolved_boundary_speed(self, phi_init: float | None = None) -> float:
        """v_b [m/s]: the given one, boundary_speed_ratio x c_s,eff(phi_init), or with both None
        min(0.2 c_s,eff(phi_init), 0.3 v_break) of the law (v_break = sqrt(2 E_break / m0); c_s,eff alone
        for a law without a breaking energy)."""
        return self.boundary_speed_rule(phi_init)[0]

    def boundary_speed_rule(self, phi_init: float | None = None) -> tuple[float, str]:
        """(v_b [m/s], what set it: "given", "ratio", "sound speed" or "breaking speed")."""
        if self.boundary_speed is not None:
            return float(self.boundary_speed), "given"
        if self.boundary_speed_ratio is not None:
            return self.boundary_speed_ratio * self.sound_speed(phi_init), "ratio"
        model = self.scale_model()  # the law, or with unequal monomers the distribution's scales
        v = DEFAULT_SOUND_RATIO * float(model.network_sound_speed(self.phi_init if phi_init is None else phi_init))
        v_break = model.breaking_speed()
        if v_break is not None and DEFAULT_BREAKING_RATIO * v_break < v:
            return DEFAULT_BREAKING_RATIO * v_break, "breaking speed"
        return v, "sound speed"

    def stress_window(self, dt: float, phi_init: float | None = None) -> int:
        """Steps per averaging window: 10^4 (T19 Fig. 3 left) or fewer, so that phi changes by at most
        10 % within a window while stretching (T19 section 2.5)."""
        if self.window is not None:
            return int(self.window)
        n_phi = 0.1 * self.box_edge(phi_init) / (2.0 * self.resolved_boundary_speed(phi_init) * dt)
        return int(max(100, min(10_000, 100 * math.floor(n_phi / 100))))

    def relax_length(self, dt: float, window: int, phi_init: float | None = None) -> int:
        """Relax steps: the given number, or half a sound crossing L0 / (2 c_s,eff) in whole windows."""
        if self.relax_steps is not None:
            return int(self.relax_steps)
        n = self.box_edge(phi_init) / (2.0 * self.sound_speed(phi_init) * dt)
        return int(window * max(1, math.ceil(n / window)))

    def check(self, phi_init: float | None = None) -> float:
        """Refuse settings before the first step (v_b >= c_s,eff without allow_dynamic); warn when the
        stretch is not quasi-static. Returns v_b / c_s,eff."""
        from .stages import check_boundary_speed

        phi = self.phi_init if phi_init is None else phi_init
        # resources and the model's own validity before any build or prediction (granular_fw/validate.py)
        check_resources(threads=self.threads, window=self.window, relax_steps=self.relax_steps)
        check_physics(self)
        self.check_unequal_monomers()
        return check_boundary_speed(self.resolved_boundary_speed(phi), self.sound_speed(phi), phi, self.allow_dynamic)

    def check_unequal_monomers(self) -> dict:
        """With unequal monomers: the law's validity at the smallest and largest pair and the time step at
        the smallest (``checks.check_model_validity``, ``check_time_step``), refused as InputError."""
        r = self.scene_radii()
        if r is None:
            return {}
        from .. import checks
        from ..preflight import InputError

        model = self.model()
        # the box at phi_init (the smallest the run reaches) must exceed twice the cutoff of the largest pair,
        # as Simulation sets it (range x r_max / r0, skin 0.3 r_min): else the neighbour search stops mid-run
        cut = model.interaction_range() * max(1.0, float(r.max()) / model.radius) + 0.3 * float(r.min())
        if not self.box_edge() > 2.0 * cut:
            raise InputError(
                f"radius_sigma / radii_file: at phi_init = {self.phi_init:g} the box edge {self.box_edge():.4g} m of "
                f"n = {self.n} monomers is below twice the neighbour cutoff {cut:.4g} m of the largest pair (r_max = "
                f"{r.max():.4g} m): use more monomers (--n) or a lower phi_init")
        try:
            info = checks.check_model_validity(model, radii=r)
            if checks._jkr(model) is not None:
                small = checks.pair_model(model, float(r.min()))
                info.update(checks.check_time_step(self.time_step(), small))
        except ValueError as exc:
            raise InputError(f"radius_sigma / radii_file (radii {r.min():.4g} ... {r.max():.4g} m): {exc}") from None
        return info

    def box_edge(self, phi_init: float | None = None) -> float:
        """L = (V_monomers / phi)^(1/3) [m], V_monomers = sum_i (4/3) pi r_i^3 (``monomer_volume``)."""
        phi = self.phi_init if phi_init is None else phi_init
        return (self.monomer_volume() / phi) ** (1.0 / 3.0)

    # --- unequal monomers (issue 26; protocol/polydisperse.py says which radius sets which scale) -------------
    def scene_radii(self):
        """The radii [m] of this run's BCCA, or None for equal monomers (the aggregate is built once per
        process, protocol/scene.py)."""
        if not (self.radius_sigma > 0 or self.radii_file):
            return None
        from .scene import scene_aggregate

        agg = scene_aggregate(self)
        return np.asarray(agg.radii) if agg.polydisperse else None

    def monomer_volume(self, expected: bool = False) -> float:
        """sum_i (4/3) pi r_i^3 [m^3] of this run's monomers: n (4/3) pi r0^3 for equal ones, the BCCA's own
        radii otherwise, or with ``expected`` (no aggregate built) the log-normal expectation
        n (4/3) pi m^3 exp(9 sigma^2 / 2)."""
        if expected and self.radius_sigma > 0:
            from .polydisperse import expected_monomer_volume

            return expected_monomer_volume(self.n, self.radius, self.radius_sigma)
        r = None if expected else self.scene_radii()
        if r is None:
            return self.n * 4.0 / 3.0 * math.pi * self.radius**3
        return 4.0 / 3.0 * math.pi * float(np.sum(r * r * r))

    def scales(self):
        """The distribution's scales (``polydisperse.DistributionScales``) for unequal monomers, else None."""
        return _scales(self) if self.scene_radii() is not None else None

    def scale_model(self):
        """What the protocol's scales (t_c, c_s,eff, E_break, v_break) come from: the law, or the
        distribution's scales for unequal monomers."""
        s = self.scales()
        return self.model() if s is None else s

    def time_step(self) -> float:
        """dt [s]: the law's default step, or for unequal monomers that of the smallest pair."""
        s = self.scales()
        return self.model().default_dt() if s is None else s.time_step()

    def digest(self) -> str:
        d = attrs.asdict(self)
        d.pop("threads")
        for key, default in LATE_KEYS.items():
            if d[key] == default:
                d.pop(key)
        return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_toml(cls, path, **overrides):
        from ..preflight import load_toml

        data = load_toml(path, what="--config")
        data = check_mapping(data, cls, where=f"--config {path}")
        return cls.from_mapping({**data, **{k: v for k, v in overrides.items() if v is not None}})

    @classmethod
    def from_mapping(cls, data, where: str = ""):
        """A config from a mapping (TOML, grid, flags): unknown keys and wrong types are refused naming the
        key and ``where``; lengths may be strings ('0.1um', '8A')."""
        return cls(**check_mapping(dict(data), cls, where=where))
