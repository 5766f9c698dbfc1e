"""The tensile-strength pipeline of T19: BCCA -> static compression -> relax -> stretching -> virial stress.

``run_tensile(TensileConfig(...))`` is what ``granular-fw tensile`` runs. Killed at any moment, it
resumes from its last checkpoint (``<out>.ckpt``) to the bitwise-same result at the same thread count.
Nothing here knows the contact law: its time step, t_c and c_s,eff come from the model's protocol API
(``ContactModel.collision_time``, ``network_sound_speed``), so any registered law runs the job.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import warnings

import attrs

from .. import interrupt
from ..observe.h5md import H5MDWriter
from ..observe.ledger import EnergyLedger
from ..observe.log import ThermoLog
from ..observe.virial import VirialStress
from ..engine import KERNEL_VERSION
from .analysis import results as _results
from .config import TensileConfig
from .plots import plot_compression, plot_results
from .polydisperse import nested_result_units
from .scene import build_simulation
from .stages import Compress, Relax, Stretch, run_stages

# the settings a compressed state must share with the run that stretches it (with the value an older state,
# written before the key existed, stands for)
_STATE_KEYS = ("material", "radius", "surface_energy", "critical_rolling_displacement", "damping_coefficient", "n",
               "contact_model", "model_options", "radius_sigma", "radii_file")
_STATE_DEFAULTS = {"contact_model": "jkr_dt", "model_options": {}, "radius_sigma": 0.0, "radii_file": None}


def _state_config(cfg: TensileConfig) -> dict:
    d = attrs.asdict(cfg)
    return {k: d[k] for k in _STATE_KEYS}


def write_state(sim, cfg: TensileConfig, path: str, phi_target: float) -> None:
    """Save a compressed state (positions, velocities, spins, contacts with their history, box) that
    ``TensileConfig(initial_state=path)`` stretches without compressing again. The box is saved at rest,
    as the compression stage leaves it when it finishes."""
    motion = sim.boundary.motion(sim.box)
    sim.boundary.stop(sim.box)
    try:
        sim.checkpoint(path, observers=False, extra={
            "kind": "compressed_state", "phi_target": float(phi_target), "phi": float(sim.filling_factor()),
            "config": json.dumps(_state_config(cfg)), "seed": int(cfg.seed),
            "compression_rate": float(cfg.compression_rate), "max_speed_ratio": float(cfg.max_speed_ratio),
            "spanning_speed_ratio": -1.0 if cfg.spanning_speed_ratio is None else float(cfg.spanning_speed_ratio),
            "compression_breaking_ratio": (-1.0 if cfg.compression_breaking_ratio is None
                                           else float(cfg.compression_breaking_ratio)),
            "compression_start": cfg.compression_start, "step": int(sim.step)})
    finally:
        sim.boundary.restore_motion(sim.box, motion)


def _optional_ratio(value):
    """A cap stored in HDF5 attributes (-1: none)."""
    value = float(value)
    return None if value < 0 else value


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
        bad = {k: (have.get(k, _STATE_DEFAULTS.get(k)), want[k]) for k in _STATE_KEYS
               if have.get(k, _STATE_DEFAULTS.get(k)) != want[k]}
        if bad:
            raise ValueError("initial_state was compressed with other settings (state, run): "
                             + ", ".join(f"{k}: {a!r} vs {b!r}" for k, (a, b) in bad.items()))
    return extra


def state_path(states_dir: str, phi: float) -> str:
    return os.path.join(states_dir, f"state_phi{phi:g}.h5")


class _Interrupted(Exception):
    pass


class CheckpointMismatchError(ValueError):
    """A checkpoint written by a run of other settings (or targets, or output place) than this one."""


def _restore_checkpoint(sim, ckpt: str, digest: str, what: str = "checkpoint") -> dict:
    """Load ``ckpt`` into ``sim`` and return its extra attributes; refuse a corrupt file or one whose
    ``digest`` is not this run's (CheckpointMismatchError: the caller may delete it and start again)."""
    from ..preflight import check_h5_file

    check_h5_file(ckpt, f"{what} {ckpt!r} (use --fresh to ignore it)", kind="checkpoint")
    extra = sim.restore(ckpt)
    if extra.get("digest") != digest:
        raise CheckpointMismatchError(f"checkpoint {ckpt} belongs to a different configuration; remove it or change --out")
    return extra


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


def _announce(sim, window, stream):
    scene = sim.describe()
    print(f"[tensile] compiled effects: {', '.join(scene['effects'])}"
          + (f" (left out, contributing nothing: {', '.join(scene['effects_left_out'])})" if scene["effects_left_out"] else "")
          + f"; channels: {', '.join(scene['channels'])}; dt = {scene['dt_s']:.4g} s; window {window} steps",
          file=stream or sys.stderr, flush=True)
    return scene


def run_tensile(cfg: TensileConfig, out: str = "tensile.h5md", checkpoint_every: int | None = None,
                resume: bool = True, log_stream=None, plots: bool = True, max_steps: int | None = None) -> dict:
    """Run (or resume) the pipeline; returns the results dictionary (also written to ``out``)."""
    from ..validate import check_resources

    check_resources(checkpoint_every=checkpoint_every)  # before any build (issue 29)
    out = os.fspath(out)
    ckpt = out + ".ckpt"
    dt = cfg.time_step()  # the law's default step (unequal monomers: the smallest pair's)
    state = read_state_info(cfg.initial_state, cfg) if cfg.initial_state else None
    if state is not None:  # the run is that of the state: its seed, target and compression settings
        cfg = attrs.evolve(cfg, seed=int(state["seed"]), phi_init=float(state["phi_target"]),
                           compression_rate=float(state["compression_rate"]),
                           max_speed_ratio=float(state["max_speed_ratio"]),
                           spanning_speed_ratio=_optional_ratio(state.get("spanning_speed_ratio", -1.0)),
                           # a state written before issue 24 was compressed without the breaking-speed cap
                           compression_breaking_ratio=_optional_ratio(state.get("compression_breaking_ratio", -1.0)),
                           compression_start=str(state.get("compression_start", "isolated")))
    phi_s = None if state is None else float(state["phi"])
    cfg.check(phi_s)  # refuses v_b >= c_s,eff before any step
    window = cfg.stress_window(dt, phi_s)
    v_b = cfg.resolved_boundary_speed(phi_s)
    vs = VirialStress(every=window)
    led = EnergyLedger(every=window)
    frame_every = max(window, 100_000)
    writer = H5MDWriter(out, every=frame_every, energies=False, stress=False, flush_every=10**9,
                        parameters={"config." + k: ("" if v is None else json.dumps(v) if isinstance(v, dict) else v)
                                    for k, v in attrs.asdict(cfg).items()})
    log = ThermoLog(every=window, stream=log_stream, label="tensile")
    sim = build_simulation(cfg, [vs, led, writer, log])
    scene = _announce(sim, window, log_stream)
    writer.parameters.update({"scene." + k: (", ".join(v) if isinstance(v, list) else "" if v is None else v)
                              for k, v in scene.items()})
    stages = []
    if state is None:
        stages.append(Compress(targets=(cfg.phi_init,), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio,
                               spanning_speed_ratio=cfg.spanning_speed_ratio,
                               breaking_speed_ratio=cfg.compression_breaking_ratio, scales=cfg.scales()))
    else:
        sim.restore(cfg.initial_state)
        vs.start_window(sim)  # the restored totals belong to the compression
    relax = cfg.relax_length(dt, window, phi_s)
    if relax:
        stages.append(Relax(steps=relax, grid=window))
    stretch = Stretch(boundary_speed=v_b, grid=window, allow_dynamic=cfg.allow_dynamic,
                      stop_phi_change=cfg.stop_phi_change, scales=cfg.scales())
    stages.append(stretch)
    context = {"virial": vs, "stage_steps": {}, "stretch": stretch}
    first, resumed = 0, False
    wall_before = 0.0  # the wall time of the segments before a resume: the run's cost is their sum
    if resume and os.path.exists(ckpt):
        extra = _restore_checkpoint(sim, ckpt, cfg.digest())
        first, resumed = int(extra["stage"]), True
        wall_before = float(extra.get("wall_s", 0.0))
        for st, st_state in zip(stages, json.loads(extra["stages"])):
            st.load_state_dict(st_state)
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
                                    "stage_steps": json.dumps(context["stage_steps"]),
                                    "wall_s": wall_before + time.perf_counter() - wall0})
        if max_steps is not None and sim.step >= max_steps:
            raise _Interrupted()

    log.total = None
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        try:
            # SIGINT / SIGTERM stop at a chunk's end with a checkpoint (granular_fw/interrupt.py, issue 29)
            with interrupt.deferred():
                run_stages(sim, stages, context, checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                           first_stage=first, resumed=resumed,
                           on_chunk=interrupt.chunk_hook(checkpoint if checkpoint_every else None, ckpt))
        except _Interrupted:
            return {"interrupted_at_step": sim.step}
    wall = wall_before + time.perf_counter() - wall0
    results = _results(cfg, sim, stages, context, wall)
    results["kernel_version"] = KERNEL_VERSION  # records of two formulations are never pooled (issue 24)
    writer.observe(sim)
    _write_observables(writer, vs, led)
    writer.parameters.update({"result." + k: v for k, v in results.items() if isinstance(v, (int, float, str))})
    writer.set_results({k: v for k, v in results.items() if k != "plots"}, units=nested_result_units(results))
    writer.flush()
    sim.close()
    if plots:
        results["plots"] = plot_results(cfg, vs, led, context, results, os.path.splitext(out)[0], model=sim.model)
    if os.path.exists(ckpt):
        os.remove(ckpt)
    return results


def run_compress(cfg: TensileConfig, targets, out="compress.h5", log_stream=None, states_dir=None,
                 checkpoint_every: int | None = None, resume: bool = True, max_steps: int | None = None) -> dict:
    """Compression only: P(phi) with the law's compressive strength overlaid (``granular-fw compress``).
    With ``states_dir``, the full state at each target is saved there (``state_phi<target>.h5``) for
    ``TensileConfig(initial_state=...)``: one compression serves a whole phi_init sweep.

    With ``checkpoint_every``, the full scene (observers and the stage's own state included) is written
    to ``<out>.ckpt`` every that many steps, and a later call with the same settings and targets resumes
    from it to the bitwise-same states (an N = 4096 compression is 1.5-3e6 steps: a killed sweep keeps
    them). ``max_steps`` stops at the first checkpoint past it (tests)."""
    from ..validate import check_physics, check_resources

    check_resources(checkpoint_every=checkpoint_every, threads=cfg.threads)  # before any build (issue 29)
    check_physics(cfg)
    window = cfg.window or 5000
    vs = VirialStress(every=window)
    led = EnergyLedger(every=window)
    log = ThermoLog(every=window, stream=log_stream, label="compress")
    writer = H5MDWriter(out, every=10**9, energies=False, flush_every=10**9)
    sim = build_simulation(cfg, [vs, led, writer, log])
    stage = Compress(targets=tuple(targets), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio,
                     spanning_speed_ratio=cfg.spanning_speed_ratio, breaking_speed_ratio=cfg.compression_breaking_ratio,
                     scales=cfg.scales())
    context = {"virial": vs}
    states = {}
    # how static the compression was up to each target, under the names of a run's own results
    # (analysis.results): what a run stretched from that state inherits
    at_targets = {}

    def snapshot(sim, phi):
        at_targets[phi] = {"state_contacts_per_monomer": len(sim.contacts()) / sim.n,
                           "compression_max_kinetic_over_breaking_spanning": float(stage.max_kinetic_ratio_spanning),
                           "compression_max_face_over_sound_speed_spanning": float(stage.max_face_ratio_spanning)}
        if states_dir is not None:
            states[phi] = state_path(states_dir, phi)
            write_state(sim, cfg, states[phi], phi)

    if states_dir is not None:
        os.makedirs(states_dir, exist_ok=True)
    context["snapshot"] = snapshot
    ckpt = os.fspath(out) + ".ckpt"
    # what a checkpoint must match: the settings, the targets and where the states go
    digest = hashlib.sha1(json.dumps([cfg.digest(), sorted(float(t) for t in targets),
                                      None if states_dir is None else os.path.abspath(states_dir)]).encode()).hexdigest()[:16]
    resumed, wall_before = False, 0.0
    if resume and os.path.exists(ckpt):
        extra = _restore_checkpoint(sim, ckpt, digest, "compression checkpoint")
        stage.load_state_dict(json.loads(extra["stage"]))
        at_targets.update({float(k): v for k, v in json.loads(extra["at_targets"]).items()})
        states.update({float(k): v for k, v in json.loads(extra["states"]).items()})
        resumed, wall_before = True, float(extra.get("wall_s", 0.0))
    t0 = time.perf_counter()

    def checkpoint(sim, idx):
        sim.checkpoint(ckpt, extra={"digest": digest, "stage": json.dumps(stage.state_dict()),
                                    "at_targets": json.dumps({repr(k): v for k, v in at_targets.items()}),
                                    "states": json.dumps({repr(k): v for k, v in states.items()}),
                                    "wall_s": wall_before + time.perf_counter() - t0})
        if max_steps is not None and sim.step >= max_steps:
            raise _Interrupted()

    try:
        with interrupt.deferred():
            run_stages(sim, [stage], context, checkpoint=checkpoint, checkpoint_every=checkpoint_every, resumed=resumed,
                       on_chunk=interrupt.chunk_hook(checkpoint if checkpoint_every else None, ckpt))
    except _Interrupted:
        sim.close()
        return {"interrupted_at_step": sim.step}
    wall = wall_before + time.perf_counter() - t0
    _write_observables(writer, vs, led)
    writer.flush()
    r = vs.as_arrays()
    res = {"records": r, "plot": None, "wall_time_s": wall, "steps": sim.step, "states": states,
           "at_targets": at_targets}
    if len(r.get("pressure", [])):  # shorter than one stress window: nothing to plot
        res["plot"] = plot_compression(cfg, r, os.path.splitext(out)[0] + "_pressure.png", model=sim.model)
    if os.path.exists(ckpt):
        os.remove(ckpt)
    return res
