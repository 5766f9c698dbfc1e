"""Accuracy presets of the tensile pipeline: ``draft``, ``standard``, ``paper`` (issue 12, docs/accuracy.md).

A preset picks the time step (in units of t_c), the stretch speed v_b (as a ratio of c_s,eff(phi_init)), N,
the stress window and the compression-rate cap beta from the accuracy-cost study
(``benchmarks/accuracy_cost.py``). Before a run it says what it will cost and how accurate it is, both from
the study's numbers (``accuracy_study.json`` next to this module, written by ``accuracy_cost.py
summarize``):

* **wall time** = predicted steps x N x (ns per particle-step). The steps: the compression integrated
  from the run's own starting cube (its BCCA and first-contact edge are built, as the run builds them) under
  the stage's rate law, the relaxation and the stretch window arithmetic exactly as the pipeline does them,
  and the stretch as the study's median fraction of the stretch to 0.35 phi_init (the stop rule ends most
  runs earlier). The cost per particle-step is the study's CPU time per particle-step over whole runs at
  the nearest N (setup, stage logic and output included), rescaled by an on-the-spot calibration: the run's
  own scene is built and stepped for ~5e6 particle-steps; the ratio of its CPU ns per particle-step to the
  same calibration during the study rescales the study's number to this machine's speed, and its wall/CPU
  ratio (the share of a core the process gets now, > 1 on a busy machine) turns CPU time into wall time.
  The calibration also compiles the kernels that the run then reuses, so its compile is not predicted.
* **P_max band** = Eq. 33 x (the preset's mean P_max / Eq. 33 over the study seeds) x (1 +/- a 95 %
  prediction interval, t-distribution over those seeds): seed-to-seed scatter at that N, which dominates,
  plus the settings' own error. The numerical error against the converged settings on the same seeds
  (the knobs' errors added in quadrature) is printed next to it.

API::

    from granular_fw.protocol import presets
    cfg = presets.config("draft", seed=4)             # an AccuracyConfig (a TensileConfig)
    print(presets.format_prediction(presets.predict(cfg, calibrate=True)))
    res = run_tensile(cfg)

``AccuracyConfig`` adds the time step (``dt_over_tc``) and the preset's name to ``TensileConfig``; its
``model()`` returns the JKR-DT model with that step as its default, so every part of the pipeline (windows,
relaxation, stages) uses it.
"""

from __future__ import annotations

import json
import math
import os
import time

import attrs

from ..contact.jkr_dt import JKRDominikTielens
from .stages import Compress
from .tensile import TensileConfig

STUDY_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "accuracy_study.json")
DEFAULT_DT_OVER_TC = 0.1  # JKRDominikTielens.default_dt


_STEPPED: dict = {}


def stepped_model_class(cls):
    """A subclass of the contact law ``cls`` whose default time step is ``dt_scale`` x that of ``cls``
    (kernels, parts and stability bound are ``cls``'s; one class per law, so one compiled kernel)."""
    if cls not in _STEPPED:
        def default_dt(self, _base=cls.default_dt):
            return self.dt_scale * _base(self)

        ns = {"__annotations__": {"dt_scale": "float"}, "__module__": __name__, "default_dt": default_dt,
              "dt_scale": attrs.field(default=1.0, converter=float),
              "__doc__": f"{cls.__name__} with its default time step scaled by dt_scale."}
        _STEPPED[cls] = attrs.frozen(kw_only=True)(type(f"Stepped{cls.__name__}", (cls,), ns))
    return _STEPPED[cls]


SteppedJKR = stepped_model_class(JKRDominikTielens)


def _positive(instance, attribute, value):
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"{attribute.name} (time step in units of t_c) must be > 0, got {value!r}")


@attrs.frozen(kw_only=True)
class AccuracyConfig(TensileConfig):
    """A TensileConfig with the time step as a setting (``dt_over_tc``, default 0.1 t_c as JKR-DT) and the
    name of the accuracy preset it came from (``accuracy``, None for none). The engine refuses a step above
    the model's stable bound (0.449 t_c for ice) when the run starts."""

    dt_over_tc: float = attrs.field(default=DEFAULT_DT_OVER_TC, converter=float, validator=_positive)
    accuracy: str | None = attrs.field(default=None)

    @accuracy.validator
    def _acc(self, attribute, value):
        if value is not None and value not in PRESETS:
            raise ValueError(unknown_preset_message(value))

    def model(self):
        base = super().model()
        if self.dt_over_tc == DEFAULT_DT_OVER_TC:  # the default step: the plain model (same compiled kernels)
            return base
        cls = type(base)
        kw = {f.alias: getattr(base, f.name) for f in attrs.fields(cls) if f.init}
        # a law's default step is 0.1 t_c (JKR-DT; model_spec A.4): dt_over_tc scales it
        return stepped_model_class(cls)(**kw, dt_scale=round(self.dt_over_tc / DEFAULT_DT_OVER_TC, 12))

    @classmethod
    def from_preset(cls, name, **overrides):
        return config(name, **overrides)


@attrs.frozen(kw_only=True)
class Preset:
    name: str
    n: int
    dt_over_tc: float
    boundary_speed_ratio: float
    max_speed_ratio: float
    compression_rate: float = 1e-4
    window: int | None = None  # None: the pipeline's rule (10^4 steps or fewer, phi changing <= 10 %)
    purpose: str = ""

    def settings(self) -> dict:
        return {"n": self.n, "dt_over_tc": self.dt_over_tc, "boundary_speed_ratio": self.boundary_speed_ratio,
                "max_speed_ratio": self.max_speed_ratio, "compression_rate": self.compression_rate,
                "window": self.window}


# chosen from the study (docs/accuracy.md, "The presets"); the prediction numbers are in accuracy_study.json
PRESETS = {
    # beta = 0.25: at N = 256 the constant C_v binds over most of the compression, so the cap costs +18 % steps
    # and removes the +37 % bias of beta = 1 (the largest systematic error of the study); dt = 0.2 t_c and
    # v_b = 0.3 c_s,eff halve the cost with no systematic shift beyond the realisation floor (docs/accuracy.md)
    "draft": Preset(name="draft", n=256, dt_over_tc=0.2, boundary_speed_ratio=0.3, max_speed_ratio=0.25,
                    purpose="seconds: a trend, a smoke test, a parameter scan at N = 256"),
    "standard": Preset(name="standard", n=1024, dt_over_tc=0.1, boundary_speed_ratio=0.2, max_speed_ratio=1.0,
                       purpose="minutes: the main job's defaults (N = 1024)"),
    # the references of the study at N = 1024: v_b = 0.1 c_s,eff and beta = 0.25 (T19-like quasi-static
    # protocol); for T19's fiducial N = 16384 add n=16384
    "paper": Preset(name="paper", n=1024, dt_over_tc=0.1, boundary_speed_ratio=0.1, max_speed_ratio=0.25,
                    purpose="the study's converged settings at N = 1024 (tens of minutes)"),
}


#: the 95 % CI half-width of mean P_max / Eq. 33 each preset aims at with ``--seeds`` (issue 25 item 6; the
#: seed count follows from the study's seed scatter, ``ensemble.predict_ensemble``; docs/precision.md)
CI_TARGETS = {"draft": 0.20, "standard": 0.10, "paper": 0.05}


def names() -> list[str]:
    return list(PRESETS)


def unknown_preset_message(name) -> str:
    return f"unknown accuracy preset {name!r}; allowed: {', '.join(PRESETS)}"


def preset(name) -> Preset:
    if name not in PRESETS:
        raise ValueError(unknown_preset_message(name))
    return PRESETS[name]


def config(name=None, **overrides) -> AccuracyConfig:
    """The preset's settings, then ``overrides`` (any TensileConfig key, or ``dt_over_tc``); ``name`` None
    gives an AccuracyConfig without a preset. ``None`` overrides are ignored (unset CLI flags)."""
    over = {k: v for k, v in overrides.items() if v is not None}
    if "accuracy" in over:
        if name is not None and over["accuracy"] != name:
            raise ValueError(f"two accuracy presets given: {name!r} and {over['accuracy']!r}")
        name = over.pop("accuracy")
    base = dict(preset(name).settings(), accuracy=name) if name is not None else {}
    return AccuracyConfig.from_mapping({**base, **over})


def config_from(name, toml_path=None, given=None) -> AccuracyConfig:
    """For the CLI: the preset, then the TOML file's keys (if any), then the flags given."""
    data = {}
    if toml_path:
        from ..preflight import load_toml

        from ..validate import check_mapping

        # types checked here, where the file is known (issue 29)
        data = check_mapping(dict(load_toml(toml_path, what="--config")), AccuracyConfig, where=f"--config {toml_path}")
    return config(name, **{**data, **(given or {})})


# ------------------------------------------------------------------------------------------------ study

def load_study(path=None) -> dict:
    """The study's summary (``accuracy_study.json``); {} when it has not been written yet."""
    path = STUDY_PATH if path is None else path
    if not os.path.isfile(path):
        return {}
    with open(path) as fh:
        return json.load(fh)


def _nearest(table: dict, n: int):
    """The entry of ``table`` (keys: str(N)) at the N nearest to ``n`` in log N, and that N."""
    if not table:
        return None, None
    keys = sorted(int(k) for k in table)
    k = min(keys, key=lambda m: abs(math.log(m / n)))
    return table[str(k)], k


# ------------------------------------------------------------------------------------------ prediction

def start_filling_factor(cfg) -> float:
    """phi of the cube the compression starts from, built exactly as ``scene.build_simulation`` builds it
    (sum_i (4/3) pi r_i^3 / L^3 with unequal monomers)."""
    from ..physics import filling_factor
    from .scene import start_cube

    agg, _, edge = start_cube(cfg)
    return float(filling_factor(cfg.n, cfg.radius, edge**3, radii=agg.radii if agg.polydisperse else None))


def compression_steps(cfg, phi_start: float, grid: int = 100) -> int:
    """Steps of the Compress stage from ``phi_start`` to phi_init: dlnL/dt = -min(C_v/t_c,
    2 beta c_s,eff(phi)/L), the rate re-set every ``grid`` steps as the stage does."""
    from ..validate import MAX_STEPS, check_steps

    model = cfg.scale_model()  # the law, or the distribution's scales (protocol/polydisperse.py)
    dt = cfg.time_step()
    v0 = cfg.monomer_volume()
    phi, steps = float(phi_start), 0
    inputs = (f"compression_rate = {cfg.compression_rate:g}, dt = {dt:.3g} s = {dt / model.collision_time():.3g} t_c, "
              f"phi {phi_start:.3g} -> {cfg.phi_init:g}, max_speed_ratio = {cfg.max_speed_ratio:g}, "
              f"r0 = {cfg.radius:.3g} m, gamma = {cfg.surface_energy}, n = {cfg.n}")
    if phi < cfg.phi_init:  # the fastest the law allows, C_v / t_c, bounds the steps from below
        check_steps(math.log(cfg.phi_init / phi) / (3.0 * cfg.compression_rate / model.collision_time() * dt),
                    "the compression (at its fastest rate, C_v / t_c)", inputs)
    # the breaking-speed face cap at throttle 1 (issue 24; the stage may lower it where the kinetic energy rises)
    cap = Compress.breaking_face_cap(model, cfg.compression_breaking_ratio)
    while phi < cfg.phi_init:
        beta = Compress.speed_ratio_at(phi, cfg.n, cfg.max_speed_ratio, cfg.spanning_speed_ratio)
        rate = Compress.strain_rate_law(model, phi, (v0 / phi) ** (1.0 / 3.0), cfg.compression_rate, beta, cap)
        phi *= math.exp(3.0 * rate * grid * dt)
        steps += grid
        if steps > MAX_STEPS:  # every loop has a bound: an absurd prediction is an error naming its inputs
            check_steps(steps, f"the compression (reached phi = {phi:.3g} of {cfg.phi_init:g})", inputs)
    return steps


def predict_steps(cfg, study=None) -> dict:
    """Predicted steps of a run: compression (exact for this seed), relaxation (exact), stretch (the study's
    median fraction of the stretch to 0.35 phi_init, with its range)."""
    study = load_study() if study is None else study
    dt = cfg.time_step()
    window = cfg.stress_window(dt)
    relax = cfg.relax_length(dt, window)
    comp = 0 if cfg.initial_state else compression_steps(cfg, start_filling_factor(cfg))
    full = cfg.box_edge() * (1.0 / 0.35 - 1.0) / (2.0 * cfg.resolved_boundary_speed() * dt)
    full = window * math.ceil(full / window)
    frac, _ = _nearest(study.get("stretch_fraction", {}), cfg.n)
    frac = frac or {"median": 1.0, "min": 0.5, "max": 1.0}
    mid = comp + relax + frac["median"] * full
    return {"compression": comp, "relax": relax, "stretch_full": full, "stretch_fraction": frac,
            "window": window, "steps": mid, "steps_low": comp + relax + frac["min"] * full,
            "steps_high": comp + relax + frac["max"] * full}


def calibrate(cfg, particle_steps: float = 5e6) -> dict:
    """Speed of this run's scene on this machine, now: build it (as the run will), step ~``particle_steps``
    after a short warm-up (the warm-up compiles the kernels; the run in the same process reuses them).
    Returns setup and compile time, and ns per particle-step in wall-clock and in CPU time (their ratio is
    the share of a core the process gets now)."""
    from ..observe.ledger import EnergyLedger
    from ..observe.virial import VirialStress
    from .scene import build_simulation

    window = cfg.stress_window(cfg.time_step())
    t0 = time.perf_counter()
    sim = build_simulation(cfg, [VirialStress(every=window), EnergyLedger(every=window)])
    t1 = time.perf_counter()
    sim.run(100)
    t2 = time.perf_counter()
    # three timed chunks, and the median one: a single ~1 s timing taken just after another run in the same
    # process read 1.25x the others once (standard seed 12 of the preset check)
    chunk = max(200, int(particle_steps / cfg.n / 3))
    chunks = []
    for _ in range(3):
        w, c = time.perf_counter(), time.process_time()
        sim.run(chunk)
        chunks.append((time.process_time() - c, time.perf_counter() - w))
    sim.close()
    cpu, wall = sorted(chunks)[1]
    ps = chunk * cfg.n
    return {"setup_s": t1 - t0, "warmup_s": t2 - t1, "steps": 3 * chunk, "ns_per_particle_step": wall / ps * 1e9,
            "cpu_ns_per_particle_step": cpu / ps * 1e9,
            "chunk_cpu_ns_per_particle_step": [c / ps * 1e9 for c, _ in chunks]}


def predict(cfg, calibrate_now: bool | dict = False, study=None) -> dict:
    """Predicted wall time and P_max band of a run of ``cfg`` (see the module docstring). ``calibrate_now``:
    True to measure this machine's speed now (``calibrate``), or the dict of an earlier calibration."""
    study = load_study() if study is None else study
    st = predict_steps(cfg, study)
    cost, n_cost = _nearest(study.get("cost", {}), cfg.n)
    out = {"n": cfg.n, "seed": cfg.seed, "accuracy": getattr(cfg, "accuracy", None), **st,
           "particle_steps": st["steps"] * cfg.n, "cost_n": n_cost}
    if cost is None:
        ns = 250.0  # no study: the engine's 1-thread figure (docs/performance.md)
        out["cost_source"] = "no study: 250 ns per particle-step (docs/performance.md)"
    else:
        ns = cost["cpu_ns_per_particle_step"]
        out["cost_source"] = f"study, N = {n_cost}: {ns:.0f} ns CPU per particle-step over whole runs"
        if cfg.scene_radii() is not None and not calibrate_now:  # the calibration steps this run's own kernel
            out["cost_source"] += " of equal monomers (the polydisperse kernel's cost is measured only by calibrating)"
    speed = share = 1.0
    cal = calibrate(cfg) if calibrate_now is True else (calibrate_now or None)
    if cal is not None:
        out["calibration"] = cal
        if cost is not None and cost.get("calibration_cpu_ns_per_particle_step"):
            speed = cal["cpu_ns_per_particle_step"] / cost["calibration_cpu_ns_per_particle_step"]
        share = max(1.0, cal["ns_per_particle_step"] / max(cal["cpu_ns_per_particle_step"], 1e-9))
    out["calibration_scale"] = speed  # this machine's CPU speed against the study's (> 1: slower)
    out["contention"] = share  # wall / CPU during the calibration (1: a free core)
    out["ns_per_particle_step"] = ns * speed * share
    for key, steps in (("wall_s", st["steps"]), ("wall_low_s", st["steps_low"]), ("wall_high_s", st["steps_high"])):
        out[key] = steps * cfg.n * out["ns_per_particle_step"] * 1e-9
    out.update(pmax_band(cfg, study))
    return out


def pmax_band(cfg, study=None) -> dict:
    """The expected P_max of ``cfg``: Eq. 33 x the study's mean ratio for its preset (or the baseline at the
    nearest N) with the 95 % prediction interval over the study's seeds, and the numerical error."""
    study = load_study() if study is None else study
    eq33 = cfg.model().tensile_strength_prediction(cfg.phi_init)
    if eq33 is None:
        return {"eq33_Pa": None, "band_source": "this contact law has no Eq. 33: no P_max band"}
    eq33 = float(eq33)
    if cfg.scene_radii() is not None:  # the study ran equal monomers: its ratios say nothing of unequal ones
        return {"eq33_Pa": eq33, "band_source": "the accuracy study has equal monomers only, no band for unequal ones; "
                "Eq. 33 at the median radius"}
    name = getattr(cfg, "accuracy", None)
    entry = study.get("presets", {}).get(name) if name else None
    source = f"preset {name!r}"
    if entry is not None and entry.get("n") != cfg.n:
        entry = None  # the preset with another N: fall back to the baseline at that N
    if entry is None:
        entry, n_b = _nearest(study.get("baseline", {}), cfg.n)
        source = f"baseline settings at N = {n_b}" if entry else "no study"
    if not entry:
        return {"eq33_Pa": eq33, "band_source": source}
    lo, hi = entry["band_over_eq33"]
    return {"eq33_Pa": eq33, "band_source": source, "pmax_mean_over_eq33": entry["mean_over_eq33"],
            "pmax_band_over_eq33": [lo, hi], "pmax_band_Pa": [lo * eq33, hi * eq33],
            "band_seeds": entry["seeds"], "numerical_error": entry.get("numerical_error"),
            "seed_scatter": entry.get("sd_over_mean")}


def format_prediction(p: dict) -> str:
    def s(x):
        return f"{x:.3g}"

    frac = p["stretch_fraction"]
    lines = [
        f"[accuracy {p.get('accuracy') or '-'}] predicted {s(p['steps'])} steps (compression {s(p['compression'])} "
        f"for this seed, relax {s(p['relax'])}, stretch {frac['median']:.2f} [{frac['min']:.2f}-{frac['max']:.2f}] of "
        f"{s(p['stretch_full'])} to 0.35 phi_init), {s(p['particle_steps'])} particle-steps",
        f"  wall time: predicted {p['wall_s']:.0f} s [{p['wall_low_s']:.0f}-{p['wall_high_s']:.0f} s] at "
        f"{p['ns_per_particle_step']:.0f} ns per particle-step ({p['cost_source']}"
        + (f"; calibrated now: CPU speed x {p['calibration_scale']:.2f} of the study's, core share 1/"
           f"{p['contention']:.2f}, compile {p['calibration']['warmup_s']:.1f} s)"
           if "calibration" in p else "; not calibrated on this machine)"),
    ]
    if "pmax_band_Pa" in p:
        lo, hi = p["pmax_band_Pa"]
        ne = p.get("numerical_error")
        lines.append(
            f"  P_max expected in [{lo:.3g}, {hi:.3g}] Pa = [{p['pmax_band_over_eq33'][0]:.2f}, "
            f"{p['pmax_band_over_eq33'][1]:.2f}] x Eq. 33 ({p['eq33_Pa']:.3g} Pa): 95 % prediction interval over "
            f"{len(p['band_seeds'])} study seeds ({p['band_source']}; seed scatter "
            f"{100 * p['seed_scatter']:.0f} %)"
            + (f"; numerical error against the converged settings, same seeds: {100 * ne:.0f} %" if ne is not None else ""))
    else:
        lines.append(f"  P_max: no band ({p['band_source']})"
                     + (f"; Eq. 33 gives {p['eq33_Pa']:.3g} Pa" if p.get("eq33_Pa") is not None else ""))
    return "\n".join(lines)


def announce(cfg, calibrate_now=True, stream=None) -> dict:
    """Print the prediction (for the CLI); returns it."""
    import sys

    p = predict(cfg, calibrate_now=calibrate_now)
    print(format_prediction(p), file=stream or sys.stdout, flush=True)
    return p


__all__ = ["AccuracyConfig", "PRESETS", "Preset", "SteppedJKR", "announce", "stepped_model_class", "calibrate", "config", "config_from",
           "format_prediction", "load_study", "names", "predict", "predict_steps", "pmax_band", "preset"]
