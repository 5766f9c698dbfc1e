"""The tensile-strength pipeline of T19: BCCA -> static compression -> stretching -> virial stress.

``run_tensile(TensileConfig(...))`` is what ``granular-fw tensile`` runs. Killed at any moment, it
resumes from its last checkpoint (``<out>.ckpt``) to the bitwise-same result at the same thread count.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import warnings

import attrs
import numpy as np

from .. import JKRDominikTielens
from ..materials import material as _material
from ..observe.h5md import H5MDWriter
from ..observe.ledger import EnergyLedger
from ..observe.log import ThermoLog
from ..observe.virial import VirialStress
from ..physics import compressive_strength_eq9, tensile_strength_eq33
from .scene import COMPRESSION_STARTS, build_simulation
from .stages import Compress, Relax, Stretch, run_stages


def _in(lo, hi, what, unit="", open_lo=True):
    def check(instance, attribute, value):
        ok = (value > lo if open_lo else value >= lo) and value < hi and math.isfinite(value)
        if not ok:
            raise ValueError(f"{attribute.name} ({what}) must lie in {'(' if open_lo else '['}{lo}, {hi}) {unit}, got {value!r}")
    return check


def _pow2(instance, attribute, value):
    if not (isinstance(value, int) and value >= 16 and value & (value - 1) == 0):
        raise ValueError(f"n must be a power of two >= 16 (hierarchical BCCA), got {value!r}")


@attrs.frozen(kw_only=True)
class TensileConfig:
    """One tensile-strength run. SI units; defaults give the main job (~5-10 min on 2 cores)."""

    material: str = attrs.field(default="ice")
    radius: float = attrs.field(default=0.1e-6, converter=float, validator=_in(0, 1e-3, "monomer radius r0", "m"))
    surface_energy: float | None = None
    critical_rolling_displacement: float | None = None
    damping_coefficient: float = attrs.field(default=0.01, converter=float, validator=_in(0, 10, "k_n", "", open_lo=False))
    n: int = attrs.field(default=1024, validator=_pow2)
    # T19's fiducial phi_init
    phi_init: float = attrs.field(default=0.1, converter=float, validator=_in(0, 0.6, "phi_init"))
    # v_b: None = boundary_speed_ratio x c_s,eff(phi_init) of this material, r0, gamma and xi_crit (T19
    # Eq. 10); 0.2 gives the same P_max as 0.1 (docs/tensile.md, "Defaults that follow the physics")
    boundary_speed: float | None = attrs.field(
        default=None, converter=attrs.converters.optional(float), validator=attrs.validators.optional(_in(0, 100, "v_b", "m/s")))
    boundary_speed_ratio: float = attrs.field(default=0.2, converter=float, validator=_in(0, 1, "v_b / c_s,eff"))
    allow_dynamic: bool = attrs.field(default=False, converter=bool)  # permit v_b >= c_s,eff
    compression_rate: float = attrs.field(default=1e-4, converter=float, validator=_in(0, 1e-2, "C_v"))
    # the compression face speed stays below max_speed_ratio x c_s,eff(phi) at the current phi
    max_speed_ratio: float = attrs.field(default=1.0, converter=float, validator=_in(0, 10, "beta"))
    # "first_contact": start at the smallest cube where no periodic image interacts yet (scene.py)
    compression_start: str = attrs.field(default="first_contact")
    # steps at fixed box between compression and stretch; None: half a sound crossing L0 / (2 c_s,eff),
    # rounded up to whole stress windows, so the stretch starts from a settled state
    relax_steps: int | None = None
    window: int | None = None
    seed: int = 1
    threads: int | None = None
    frames: int = 20
    initial_state: str | None = None  # a compressed state from ``run_compress(..., states_dir=...)``

    @material.validator
    def _m(self, attribute, value):
        _material(value)

    @compression_start.validator
    def _cs(self, attribute, value):
        if value not in COMPRESSION_STARTS:
            raise ValueError(f"compression_start must be one of {COMPRESSION_STARTS}, got {value!r}")

    def model(self) -> JKRDominikTielens:
        over = {"radius": self.radius}
        if self.surface_energy is not None:
            over["surface_energy"] = self.surface_energy
        if self.critical_rolling_displacement is not None:
            over["critical_rolling_displacement"] = self.critical_rolling_displacement
        return JKRDominikTielens(material=_material(self.material, **over), damping_coefficient=self.damping_coefficient)

    def sound_speed(self, phi_init: float | None = None) -> float:
        """c_s,eff(phi_init) of this run's material (T19 Eq. 10) [m/s]."""
        from ..physics import sound_speed_eq10

        return float(sound_speed_eq10(self.model().material, self.phi_init if phi_init is None else phi_init))

    def resolved_boundary_speed(self, phi_init: float | None = None) -> float:
        """v_b [m/s]: the given one, or boundary_speed_ratio x c_s,eff(phi_init)."""
        if self.boundary_speed is not None:
            return float(self.boundary_speed)
        return self.boundary_speed_ratio * self.sound_speed(phi_init)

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
        if self.relax_steps is not None and not (isinstance(self.relax_steps, int) and self.relax_steps >= 0):
            raise ValueError(f"relax_steps must be an integer >= 0 (or None for auto), got {self.relax_steps!r}")
        if self.window is not None and not (isinstance(self.window, int) and self.window >= 1):
            raise ValueError(f"window must be an integer >= 1 [steps] (or None for auto), got {self.window!r}")
        return check_boundary_speed(self.resolved_boundary_speed(phi), self.sound_speed(phi), phi, self.allow_dynamic)

    def box_edge(self, phi_init: float | None = None) -> float:
        phi = self.phi_init if phi_init is None else phi_init
        return (self.n * 4.0 / 3.0 * math.pi * self.radius**3 / phi) ** (1.0 / 3.0)

    def digest(self) -> str:
        d = attrs.asdict(self)
        d.pop("threads")
        return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_toml(cls, path, **overrides):
        from ..preflight import load_toml

        data = load_toml(path, what="--config")
        return cls.from_mapping({**data, **{k: v for k, v in overrides.items() if v is not None}})

    @classmethod
    def from_mapping(cls, data):
        names = {a.name for a in attrs.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown configuration key(s) {unknown}; allowed: {sorted(names)}")
        return cls(**data)


# the settings a compressed state must share with the run that stretches it
_STATE_KEYS = ("material", "radius", "surface_energy", "critical_rolling_displacement", "damping_coefficient", "n")


def _state_config(cfg: TensileConfig) -> dict:
    d = attrs.asdict(cfg)
    return {k: d[k] for k in _STATE_KEYS}


def write_state(sim, cfg: TensileConfig, path: str, phi_target: float) -> None:
    """Save a compressed state (positions, velocities, spins, contacts with their history, box) that
    ``TensileConfig(initial_state=path)`` stretches without compressing again. The box is saved at rest,
    as the compression stage leaves it when it finishes."""
    rates = sim.box[6:15].copy()
    sim.box[6:15] = 0.0
    try:
        sim.checkpoint(path, observers=False, extra={
            "kind": "compressed_state", "phi_target": float(phi_target), "phi": float(sim.filling_factor()),
            "config": json.dumps(_state_config(cfg)), "seed": int(cfg.seed),
            "compression_rate": float(cfg.compression_rate), "max_speed_ratio": float(cfg.max_speed_ratio),
            "compression_start": cfg.compression_start, "step": int(sim.step)})
    finally:
        sim.box[6:15] = rates


def read_state_info(path: str, cfg: TensileConfig | None = None) -> dict:
    """The metadata of a compressed state; with ``cfg``, refuse a state made with other settings."""
    import h5py

    if not os.path.isfile(path):
        raise FileNotFoundError(f"initial_state: no such file {path!r}")
    with h5py.File(path, "r") as h:
        extra = dict(h["extra"].attrs) if "extra" in h else {}
    if extra.get("kind") != "compressed_state":
        raise ValueError(f"initial_state {path!r} is not a compressed state (write one with "
                         "`granular-fw compress --states DIR`)")
    if cfg is not None:
        have = json.loads(extra["config"])
        want = _state_config(cfg)
        bad = {k: (have.get(k), want[k]) for k in _STATE_KEYS if have.get(k) != want[k]}
        if bad:
            raise ValueError("initial_state was compressed with other settings (state, run): "
                             + ", ".join(f"{k}: {a!r} vs {b!r}" for k, (a, b) in bad.items()))
    return extra


def run_tensile(cfg: TensileConfig, out: str = "tensile.h5md", checkpoint_every: int | None = None,
                resume: bool = True, log_stream=None, plots: bool = True, max_steps: int | None = None) -> dict:
    """Run (or resume) the pipeline; returns the results dictionary (also written to ``out``)."""
    out = os.fspath(out)
    ckpt = out + ".ckpt"
    model = cfg.model()
    dt = model.default_dt()
    state = read_state_info(cfg.initial_state, cfg) if cfg.initial_state else None
    if state is not None:  # the run is that of the state: its seed, target and compression settings
        cfg = attrs.evolve(cfg, seed=int(state["seed"]), phi_init=float(state["phi_target"]),
                           compression_rate=float(state["compression_rate"]),
                           max_speed_ratio=float(state["max_speed_ratio"]),
                           compression_start=str(state.get("compression_start", "isolated")))
    phi_s = None if state is None else float(state["phi"])
    cfg.check(phi_s)  # refuses v_b >= c_s,eff before any step
    window = cfg.stress_window(dt, phi_s)
    v_b = cfg.resolved_boundary_speed(phi_s)
    vs = VirialStress(every=window)
    led = EnergyLedger(every=window)
    frame_every = max(window, 100_000)
    writer = H5MDWriter(out, every=frame_every, energies=False, stress=False, flush_every=10**9,
                        parameters={"config." + k: ("" if v is None else v) for k, v in attrs.asdict(cfg).items()})
    log = ThermoLog(every=window, stream=log_stream, label="tensile")
    sim = build_simulation(cfg, [vs, led, writer, log])
    scene = sim.describe()
    writer.parameters.update({"scene." + k: (", ".join(v) if isinstance(v, list) else "" if v is None else v)
                              for k, v in scene.items()})
    print(f"[tensile] compiled effects: {', '.join(scene['effects'])}"
          + (f" (left out, contributing nothing: {', '.join(scene['effects_left_out'])})" if scene["effects_left_out"] else "")
          + f"; channels: {', '.join(scene['channels'])}; dt = {scene['dt_s']:.4g} s; window {window} steps",
          file=log_stream or sys.stderr, flush=True)
    stages = []
    if state is None:
        stages.append(Compress(targets=(cfg.phi_init,), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio))
    else:
        sim.restore(cfg.initial_state)
        sim.take_window()  # discard the compression's partial stress window
    relax = cfg.relax_length(dt, window, phi_s)
    if relax:
        stages.append(Relax(steps=relax, grid=window))
    stretch = Stretch(boundary_speed=v_b, grid=window, allow_dynamic=cfg.allow_dynamic)
    stages.append(stretch)
    context = {"virial": vs, "stage_steps": {}, "stretch": stretch}
    first, resumed = 0, False
    if resume and os.path.exists(ckpt):
        from ..preflight import check_h5_file

        check_h5_file(ckpt, f"checkpoint {ckpt!r} (use --fresh to ignore it)", kind="checkpoint")
        extra = sim.restore(ckpt)
        if extra.get("digest") != cfg.digest():
            raise ValueError(f"checkpoint {ckpt} belongs to a different configuration; remove it or change --out")
        first, resumed = int(extra["stage"]), True
        for st, state in zip(stages, json.loads(extra["stages"])):
            st.load_state_dict(state)
        context["stage_steps"] = {int(k): v for k, v in json.loads(extra["stage_steps"]).items()}
    wall0 = time.perf_counter()

    def on_stage_start(sim, idx):
        context["stage_steps"][idx] = sim.step
        writer.mark_stage(type(stages[idx]).__name__.lower(), sim.step, sim.time)
        # each stage's windows start with it: no partial window straddles two stages
        vs.restart_windows(sim)
        led.restart_windows(sim)

    context["on_stage_start"] = on_stage_start

    def status(sim):
        st = stages[context.get("stage_index", first)]
        return st.progress(sim) if hasattr(st, "progress") else (st.name, None)

    log.status = status

    def checkpoint(sim, idx):
        _write_observables(writer, vs, led)
        writer.flush()
        sim.checkpoint(ckpt, extra={"stage": idx, "digest": cfg.digest(),
                                    "stages": json.dumps([s.state_dict() for s in stages]),
                                    "stage_steps": json.dumps(context["stage_steps"])})
        if max_steps is not None and sim.step >= max_steps:
            raise _Interrupted()

    log.total = None
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        try:
            run_stages(sim, stages, context, checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                       first_stage=first, resumed=resumed)
        except _Interrupted:
            return {"interrupted_at_step": sim.step}
    wall = time.perf_counter() - wall0
    results = _results(cfg, sim, vs, led, stages, context, wall)
    writer.observe(sim)
    _write_observables(writer, vs, led)
    writer.parameters.update({"result." + k: v for k, v in results.items() if isinstance(v, (int, float, str))})
    writer.set_results({k: v for k, v in results.items() if k != "plots"})
    writer.flush()
    sim.close()
    if plots:
        base = os.path.splitext(out)[0]
        results["plots"] = plot_results(cfg, vs, led, context, results, base)
    if os.path.exists(ckpt):
        os.remove(ckpt)
    return results


class _Interrupted(Exception):
    pass


def _write_observables(writer, vs, led):
    r = vs.as_arrays()
    if len(r.get("step", [])):
        obs = writer.extra_observables
        obs.clear()
        for key, unit in (("tensile_stress", "Pa"), ("pressure", "Pa"), ("filling_factor", ""),
                          ("pressure_tensor", "Pa"), ("window_steps", "")):
            obs[key] = {"step": list(r["step"]), "time": list(r["time"]), "value": list(r[key]), "unit": unit}
    a = led.as_arrays()
    if len(a.get("step", [])):
        for key, vals in a.items():
            if key in ("step", "time", "filling_factor"):
                continue
            writer.extra_observables["energy/" + key] = {"step": list(a["step"]), "time": list(a["time"]),
                                                         "value": list(vals), "unit": "J"}


def _stretch_slice(vs, context, idx_stretch):
    r = vs.as_arrays()
    s0 = context["stage_steps"].get(idx_stretch)
    sel = r["step"] > s0 if s0 is not None else np.zeros(len(r["step"]), bool)
    return r, sel


def coarsen_windows(px, phi, counts, phi_start, max_phi_change=0.1):
    """Merge consecutive stress windows into the longest fixed-size groups within which phi changes by at
    most ``max_phi_change`` (relative), as T19 Fig. 3 (right) does with 2e5-step windows. Returns
    (group means of P_x weighted by steps, group mean phi, windows per group)."""
    px, phi, counts = (np.asarray(a, float) for a in (px, phi, counts))
    if len(px) == 0:
        return px, phi, 0
    edges = np.concatenate([[phi_start], phi])
    k = 1
    while k < len(px) and abs(edges[k + 1] - edges[0]) / edges[0] <= max_phi_change:
        k += 1
    m = len(px) // k
    if m == 0:
        return px[:0], phi[:0], k
    w = counts[:m * k].reshape(m, k)
    pm = (px[:m * k].reshape(m, k) * w).sum(1) / w.sum(1)
    return pm, phi[:m * k].reshape(m, k).mean(1), k


def _stretch_series(vs, context, stretch):
    """The stretch's windows: (records, selection of its full windows past the start transient)."""
    r, sel = _stretch_slice(vs, context, max(context["stage_steps"]))
    full = sel & (r["window_steps"] == stretch.grid)
    return r, full, full & (r["filling_factor"] <= stretch.transient_phi_ratio * stretch.phi_init)


def _results(cfg, sim, vs, led, stages, context, wall):
    stretch = stages[-1]
    idx = max(context["stage_steps"])
    r, full, counting = _stretch_series(vs, context, stretch)
    if not counting.any():
        raise RuntimeError(f"the stretch ended ({stretch.stop_reason}) before any full stress window below "
                           f"{stretch.transient_phi_ratio} phi_init: no tensile strength measured")
    px = r["tensile_stress"][counting]
    phi = r["filling_factor"][counting]
    k = int(np.argmax(px))
    pmax = float(px[k])
    mat = cfg.model().material
    pred = float(tensile_strength_eq33(mat, stretch.phi_init))
    pc, phic, kc = coarsen_windows(r["tensile_stress"][full], r["filling_factor"][full], r["window_steps"][full],
                                   stretch.phi_init)
    okc = phic <= stretch.transient_phi_ratio * stretch.phi_init
    kk = int(np.flatnonzero(okc)[np.argmax(pc[okc])]) if okc.any() else -1
    window = int(stretch.grid)
    comp = next((s for s in stages if isinstance(s, Compress)), None)
    relax = next((s for s in stages if isinstance(s, Relax)), None)
    return {
        "phi_init": float(stretch.phi_init),
        "tensile_strength_Pa": pmax,
        "phi_at_peak": float(phi[k]),
        "phi_at_peak_over_phi_init": float(phi[k] / stretch.phi_init),
        "eq33_prediction_Pa": pred,
        "ratio_to_eq33": pmax / pred,
        "compressive_strength_eq9_Pa": float(compressive_strength_eq9(mat, stretch.phi_init)),
        # the same with windows merged up to a 10 % change of phi (T19 Fig. 3 right)
        "tensile_strength_coarse_Pa": float(pc[kk]) if kk >= 0 else math.nan,
        "phi_at_peak_coarse_over_phi_init": float(phic[kk] / stretch.phi_init) if kk >= 0 else math.nan,
        "coarse_window_steps": int(kc * window),
        "window_steps": window,
        # what was run: the stretch speed against c_s,eff (T19 Eq. 10), the compression against its cap
        "boundary_speed_m_s": float(stretch.boundary_speed),
        "sound_speed_m_s": float(stretch.boundary_speed / stretch.speed_ratio),
        "boundary_speed_over_sound_speed": float(stretch.speed_ratio),
        "quasi_static": bool(stretch.quasi_static),
        "stop_reason": stretch.stop_reason,
        "compression_rate_Cv": float(cfg.compression_rate),
        "compression_speed_cap": float(cfg.max_speed_ratio),
        "compression_max_face_over_sound_speed": float(comp.max_face_ratio) if comp is not None else math.nan,
        "relax_steps": int(relax.steps) if relax is not None else 0,
        "steps": int(sim.step),
        "stretch_steps": int(sim.step - context["stage_steps"][idx]),
        "particle_steps": int(sim.step) * sim.n,
        "wall_time_s": wall,
        "contacts_end": int(len(sim.contacts())),
        "effects": ", ".join(sorted(sim.effects)),
    }


def plot_results(cfg, vs, led, context, results, base):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mat = cfg.model().material
    idx = max(context["stage_steps"])
    r, sel, _ = _stretch_series(vs, context, context["stretch"])
    phi, px = r["filling_factor"][sel], r["tensile_stress"][sel]
    files = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(phi, px, "o-", ms=3, label=f"simulation (N={cfg.n}, seed {cfg.seed}), {results['window_steps']}-step windows")
    pc, phic, kc = coarsen_windows(px, phi, r["window_steps"][sel], results["phi_init"])
    if kc > 1 and len(pc):
        ax.plot(phic, pc, "s-", ms=4, lw=1.5, label=f"windows merged to <= 10 % change of phi (x{kc})")
    grid = np.linspace(max(phi.min(), 1e-3), results["phi_init"], 50)
    ax.plot(grid, compressive_strength_eq9(mat, grid), "y-", label=r"compressive $E_{roll}\phi^3/r_0^3$ (Eq. 9)")
    ax.axhline(results["eq33_prediction_Pa"], color="k", ls="--", lw=0.8, label=r"Eq. 33 at $\phi_{init}$")
    ax.set_xlabel(r"filling factor $\phi$")
    ax.set_ylabel(r"tensile stress $P_x$ [Pa]")
    ax.set_title(f"$v_b$ = {results['boundary_speed_m_s']:.3g} m/s = {results['boundary_speed_over_sound_speed']:.2f} "
                 f"$c_{{s,eff}}${'' if results['quasi_static'] else ' (NOT quasi-static)'}; compression face "
                 f"<= {results['compression_max_face_over_sound_speed']:.2f} $c_{{s,eff}}$ (cap {results['compression_speed_cap']:g})",
                 fontsize=7)
    ax.invert_xaxis()
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(base + "_stress.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    a = led.as_arrays()
    s0 = context["stage_steps"][idx]
    m = a["step"] >= s0
    fig, ax = plt.subplots(figsize=(5.5, 4))
    total = np.zeros(int(m.sum()))
    for ch in ("normal", "sliding", "rolling", "twisting", "damping"):
        y = a["dissipated_" + ch][m] - a["dissipated_" + ch][m][0]
        total += y
        ax.plot(a["filling_factor"][m], y, label=ch)
    ax.plot(a["filling_factor"][m], total, "k", label="total")
    ax.axvline(results["phi_at_peak"], color="gray", lw=0.8)
    ax.set_xlabel(r"filling factor $\phi$")
    ax.set_ylabel("cumulative dissipation since stretch start [J]")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(base + "_dissipation.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return files


def state_path(states_dir: str, phi: float) -> str:
    return os.path.join(states_dir, f"state_phi{phi:g}.h5")


def run_compress(cfg: TensileConfig, targets, out="compress.h5", log_stream=None, states_dir=None) -> dict:
    """Compression only: P(phi) with Eq. 9 overlaid (``granular-fw compress``). With ``states_dir``,
    the full state at each target is saved there (``state_phi<target>.h5``) for
    ``TensileConfig(initial_state=...)``: one compression serves a whole phi_init sweep."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window = cfg.window or 5000
    vs = VirialStress(every=window)
    led = EnergyLedger(every=window)
    log = ThermoLog(every=window, stream=log_stream, label="compress")
    writer = H5MDWriter(out, every=10**9, energies=False, flush_every=10**9)
    sim = build_simulation(cfg, [vs, led, writer, log])
    stage = Compress(targets=tuple(targets), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio)
    context = {"virial": vs}
    states = {}
    if states_dir is not None:
        os.makedirs(states_dir, exist_ok=True)

        def snapshot(sim, phi):
            states[phi] = state_path(states_dir, phi)
            write_state(sim, cfg, states[phi], phi)

        context["snapshot"] = snapshot
    t0 = time.perf_counter()
    run_stages(sim, [stage], context)
    wall = time.perf_counter() - t0
    _write_observables(writer, vs, led)
    writer.flush()
    r = vs.as_arrays()
    if len(r.get("pressure", [])) == 0:  # shorter than one stress window: nothing to plot
        return {"records": r, "plot": None, "wall_time_s": wall, "steps": sim.step, "states": states}
    mat = cfg.model().material
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ok = r["pressure"] > 0
    ax.loglog(r["filling_factor"][ok], r["pressure"][ok], ".", label=f"simulation N={cfg.n}")
    g = np.logspace(np.log10(r["filling_factor"].min()), np.log10(r["filling_factor"].max()), 50)
    ax.loglog(g, compressive_strength_eq9(mat, g), "y-", label=r"Eq. 9, $E_{roll}$ of T19 Eq. 1")
    ax.loglog(g, compressive_strength_eq9(mat, g, "w07"), "y:", label=r"Eq. 9, $E_{roll}$ of W07 (half)")
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel("compressive pressure [Pa]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    png = os.path.splitext(out)[0] + "_pressure.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return {"records": r, "plot": png, "wall_time_s": wall, "steps": sim.step, "states": states}
