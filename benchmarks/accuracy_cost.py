"""What accuracy costs: the tensile pipeline's knobs varied one at a time around a baseline (issue 12).

Knobs: dt (units of t_c), v_b (ratio of c_s,eff(phi_init) and cm/s), N, the compression-rate cap beta, the
stress window and the neighbour skin. Errors against a converged reference of each knob on the same seeds:
P_max (windows merged to <= 10 % change of phi, T19 section 2.5, and 10^4-step windows), phi_peak/phi_init,
the energy-ledger closure; for two-monomer head-on collisions the restitution coefficient and the sticking
velocity against dt. Every run records wall time, CPU time, steps and particle-steps.

    python benchmarks/accuracy_cost.py plan                       # every run, done or not
    python benchmarks/accuracy_cost.py run --stage n256           # missing runs of a stage, one process, in order
    python benchmarks/accuracy_cost.py collisions
    python benchmarks/accuracy_cost.py summarize                  # table, Pareto plot, granular_fw/protocol/accuracy_study.json
    python benchmarks/accuracy_cost.py check                      # the presets on seeds 11-13 (not in the study)

Resumable: one JSON per run under benchmarks/results/accuracy_cost/ (written atomically), existing ones are
skipped. Run it single-threaded on one core, e.g.
``NUMBA_NUM_THREADS=1 nice -n 19 taskset -c 1 .venv/bin/python benchmarks/accuracy_cost.py run --stage n256``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results", "accuracy_cost")
IMG = os.path.join(ROOT, "docs", "img")
if not os.environ.get("PYTHONPATH"):  # PYTHONPATH may point at a frozen export of the package (docs/accuracy.md)
    sys.path.insert(0, ROOT)

# each knob: (setting it changes, baseline value, reference value = the converged end, values studied)
KNOBS = {
    "dt_over_tc": ("dt_over_tc", 0.1, 0.05, [0.02, 0.05, 0.1, 0.2, 0.3, 0.5]),  # 0.02 (seed 1) checks 0.05
    "vb_ratio": ("boundary_speed_ratio", 0.2, None, [0.1, 0.2, 0.3]),
    "vb_cm_s": ("boundary_speed", None, None, [3, 10, 30, 100]),
    "beta": ("max_speed_ratio", 1.0, 0.25, [0.25, 0.5, 1.0, 2.0]),
    "window": ("window", None, 10000, [2000, 5000, 10000, 20000]),
    "skin_r0": ("skin", 0.3, 0.3, [0.1, 0.2, 0.3, 0.5]),
    # dt x (1 + value): a perturbation far below any discretisation error; its P_max change is the
    # realisation floor of a same-seed comparison (the chaos of the network's breaking)
    "perturb": ("dt_over_tc", None, None, [1e-6]),
}
# the v_b reference is 10 cm/s (0.046 c_s,eff, T19's fiducial); 3 cm/s (seed 1) shows whether it has converged
VB_REFERENCE_CM_S = 10
SEEDS = [1, 2, 3]
CHECK_SEEDS = [11, 12, 13]


def _runs(stage):
    """(name, settings overrides, skin [r0] or None) of a stage, in the order they run."""
    out = []

    def add(knob, value, seeds, n=256, stage_name=stage):
        for s in seeds:
            over = {"n": n, "seed": s}
            skin = None
            if knob == "baseline":
                pass
            elif knob == "vb_cm_s":
                over["boundary_speed"] = value / 100.0
            elif knob == "skin_r0":
                skin = value
            elif knob == "perturb":
                over["dt_over_tc"] = 0.1 * (1.0 + value)
            elif knob == "preset":
                from granular_fw.protocol.presets import preset

                over = {**preset(value).settings(), "accuracy": value, "seed": s}
                n = over["n"]
            else:
                over[KNOBS[knob][0]] = value
            tag = "baseline" if knob == "baseline" else f"{knob}-{value:g}" if knob != "preset" else f"preset-{value}"
            out.append((f"{stage_name}__{tag}__n{n}__s{s}", knob, value, over, skin))

    if stage == "core":  # the study in priority order (what a short budget runs first); the same run names as n256
        add("baseline", None, SEEDS, stage_name="n256")
        add("dt_over_tc", 0.5, SEEDS, stage_name="n256")
        add("dt_over_tc", 0.2, SEEDS, stage_name="n256")
        add("vb_cm_s", 10, SEEDS, stage_name="n256")
        add("beta", 0.25, SEEDS, stage_name="n256")
        add("dt_over_tc", 0.05, SEEDS, stage_name="n256")
        add("vb_ratio", 0.3, SEEDS, stage_name="n256")
        add("beta", 2.0, SEEDS, stage_name="n256")
        add("window", 2000, SEEDS, stage_name="n256")
        add("skin_r0", 0.1, SEEDS, stage_name="n256")
        add("vb_cm_s", 100, SEEDS, stage_name="n256")
        add("vb_ratio", 0.1, SEEDS, stage_name="n256")
        add("dt_over_tc", 0.3, SEEDS, stage_name="n256")
        add("dt_over_tc", 0.02, [1], stage_name="n256")
    elif stage == "floor":
        add("perturb", 1e-6, SEEDS, stage_name="n256")
    elif stage == "n256":
        add("baseline", None, SEEDS)
        add("dt_over_tc", 0.5, SEEDS)
        for v in (0.2, 0.3, 0.05, 0.02):
            add("dt_over_tc", v, SEEDS)
        for v in (100, 30):
            add("vb_cm_s", v, SEEDS)
        for v in (0.1, 0.3):
            add("vb_ratio", v, SEEDS)
        add("vb_cm_s", 10, SEEDS)
        add("vb_cm_s", 3, [1])
        for v in (2.0, 0.5, 0.25):
            add("beta", v, SEEDS)
        for v in (2000, 5000, 20000):
            add("window", v, SEEDS)
        for v in (0.1, 0.2, 0.5):
            add("skin_r0", v, SEEDS)
    elif stage == "n256_seeds":
        add("baseline", None, [4, 5, 6, 7, 8], stage_name="n256")
    elif stage == "n256_more":
        add("vb_cm_s", 3, [2, 3], stage_name="n256")
    elif stage == "n1024":
        add("baseline", None, [1], n=1024)
        add("dt_over_tc", 0.2, [1], n=1024)
        add("baseline", None, [2, 3], n=1024)
    elif stage == "n1024_more":
        add("baseline", None, [4, 5], n=1024, stage_name="n1024")
        add("vb_ratio", 0.1, [1], n=1024, stage_name="n1024")
        add("beta", 0.5, [1], n=1024, stage_name="n1024")
    elif stage == "n256_dt":  # is dt = 0.02 t_c's -27 % on seeds 1-3 a dt effect or realisation noise?
        for v in (0.05, 0.02):
            add("dt_over_tc", v, [4, 5, 6], stage_name="n256")
    elif stage == "n4096":  # N as a knob beyond 1024: one seed is ~30 min of CPU
        add("baseline", None, [1], n=4096)
    elif stage == "presets":
        add("preset", "draft", [1, 2, 3, 4, 5])
    elif stage == "presets_paper":
        add("preset", "paper", [1], stage_name="presets")
    elif stage == "presets_more":
        add("preset", "paper", [2, 3], stage_name="presets")
    elif stage == "cal1024":
        pass
    elif stage == "check":
        for name in ("draft", "standard", "paper"):
            add("preset", name, CHECK_SEEDS)
    else:
        raise SystemExit(f"unknown stage {stage!r}")
    return out


STAGES = ["core", "floor", "cal1024", "presets_paper", "n256", "n256_seeds", "n256_more", "n1024", "n1024_more", "n256_dt", "n4096", "presets", "presets_more", "check"]


def atomic_write_json(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp_", suffix=".json")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1, default=_jsonable)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _machine():
    import numba

    return {"host": platform.node(), "python": platform.python_version(), "numba": numba.__version__,
            "cpu": platform.processor() or platform.machine(), "numba_threads": numba.config.NUMBA_NUM_THREADS,
            "affinity": sorted(os.sched_getaffinity(0)), "nice": os.nice(0)}


# ------------------------------------------------------------------------------------ tensile runs

_SKIN = [None]
_SIMS = []


def _install_hooks():
    """Skin knob and access to the run's Simulation (its EnergyLedger): the pipeline builds its Simulation
    through ``granular_fw.Simulation``; a subclass there sets the skin and remembers the instance."""
    import granular_fw

    base = granular_fw.Simulation
    if getattr(base, "_accuracy_hook", False):
        return

    class HookedSimulation(base):
        _accuracy_hook = True

        def __init__(self, *a, **kw):
            if _SKIN[0] is not None and kw.get("skin") is None:
                model = kw.get("model")
                kw["skin"] = _SKIN[0] * model.radius
            super().__init__(*a, **kw)
            _SIMS.append(self)

    granular_fw.Simulation = HookedSimulation


def run_one(name, knob, value, over, skin, force=False):
    import attrs

    from granular_fw.engine import builder
    from granular_fw.observe.ledger import EnergyLedger
    from granular_fw.protocol import presets
    from granular_fw.protocol.tensile import run_tensile

    path = os.path.join(RESULTS, name + ".json")
    if os.path.exists(path) and not force:
        return None
    _install_hooks()
    rec = {"name": name, "knob": knob, "value": value, "overrides": over, "skin_r0": skin if skin is not None else 0.3,
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "load_average": os.getloadavg(), "machine": _machine()}
    cfg = presets.config(over.pop("accuracy", None), threads=1, **over)
    rec["config"] = {a.name: getattr(cfg, a.name) for a in attrs.fields(type(cfg))}
    _SKIN[0] = skin
    _SIMS.clear()
    tmp = tempfile.mkdtemp(prefix="acc_")
    caught = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                st = presets.predict_steps(cfg, presets.load_study())
                rec["predicted"] = {k: st[k] for k in ("compression", "relax", "stretch_full", "window", "steps")}
                c0 = time.perf_counter()
                rec["calibration"] = presets.calibrate(cfg)
                rec["calibration_wall_s"] = time.perf_counter() - c0
            except (ValueError, FloatingPointError) as exc:
                rec.update(refused=True, error=f"{type(exc).__name__}: {exc}")
                atomic_write_json(path, rec)
                print(f"{name}: REFUSED {exc}", flush=True)
                return rec
            t0, c0 = time.perf_counter(), time.process_time()
            with open(os.path.join(tmp, "log.txt"), "w") as log:
                res = run_tensile(cfg, out=os.path.join(tmp, "run.h5md"), resume=False, log_stream=log, plots=False)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    except Exception as exc:  # a failed run is a result too (e.g. an unstable step)
        rec.update(failed=True, error=f"{type(exc).__name__}: {exc}",
                   warnings=list(dict.fromkeys(str(w.message) for w in caught))[:10])
        atomic_write_json(path, rec)
        print(f"{name}: FAILED {exc}", flush=True)
        return rec
    finally:
        _SKIN[0] = None
        shutil.rmtree(tmp, ignore_errors=True)
    sim = _SIMS[-1]
    led = next(o for o in sim.observers if isinstance(o, EnergyLedger))
    rec["results"] = {k: v for k, v in res.items() if isinstance(v, (bool, int, float, str))}
    rec["ledger_closure"] = led.closure_error()
    rec["wall_s"] = wall
    rec["cpu_s"] = cpu
    rec["steps"] = int(res["steps"])
    rec["particle_steps"] = int(res["particle_steps"])
    rec["compression_steps"] = int(res["steps"] - res["stretch_steps"] - res["relax_steps"])
    rec["ns_per_particle_step"] = wall / res["particle_steps"] * 1e9
    rec["cpu_ns_per_particle_step"] = cpu / res["particle_steps"] * 1e9
    rec["stretch_fraction"] = res["stretch_steps"] / rec["predicted"]["stretch_full"]
    rec["skin_m"] = float(sim.skin)
    rec["dt_s"] = float(sim.dt)
    rec["rebuilds"] = int(sim.counters[builder.C_REBUILDS])
    rec["warnings"] = list(dict.fromkeys(str(w.message) for w in caught))[:10]
    rec["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    atomic_write_json(path, rec)
    r = rec["results"]
    print(f"{name}: P_max {r['tensile_strength_coarse_Pa']:.4g} Pa (10^4: {r['tensile_strength_Pa']:.4g}) at "
          f"{r['phi_at_peak_coarse_over_phi_init']:.3f}; {rec['steps']} steps, {wall:.1f} s wall, {cpu:.1f} s CPU, "
          f"{rec['ns_per_particle_step']:.0f} ns/ps, closure {rec['ledger_closure']:.2e}", flush=True)
    return rec


def calibrate_only(seeds=(1, 2, 3), n=1024):
    """The calibration of the N = 1024 study seeds (no run): the cost per particle-step at N = 1024 is this
    times the run/calibration ratio measured at N = 256 (docs/accuracy.md)."""
    from granular_fw.protocol import presets

    for s in seeds:
        path = os.path.join(RESULTS, f"cal{n}__s{s}.json")
        if os.path.exists(path):
            continue
        cfg = presets.config("standard", n=n, seed=s, threads=1)
        rec = {"seed": s, "n": n, "calibration": presets.calibrate(cfg), "predicted": presets.predict_steps(cfg, {}),
               "machine": _machine(), "load_average": os.getloadavg(), "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        atomic_write_json(path, rec)
        print(f"calibration N = {n} seed {s}: {rec['calibration']}", flush=True)


def cmd_run(args):
    if args.stage == "cal1024":
        calibrate_only()
        return 0
    todo = [r for r in _runs(args.stage) if args.force or not os.path.exists(os.path.join(RESULTS, r[0] + ".json"))]
    print(f"stage {args.stage}: {len(todo)} runs to do", flush=True)
    t0 = time.perf_counter()
    for name, knob, value, over, skin in todo:
        if args.max_minutes and time.perf_counter() - t0 > 60 * args.max_minutes:
            print("time budget reached; rerun to continue", flush=True)
            break
        run_one(name, knob, value, dict(over), skin, force=args.force)
    return 0


def cmd_plan(args):
    for st in STAGES:
        runs = _runs(st)
        done = sum(os.path.exists(os.path.join(RESULTS, r[0] + ".json")) for r in runs)
        print(f"{st}: {done}/{len(runs)} done")
        if args.verbose:
            for r in runs:
                print("   ", "x" if os.path.exists(os.path.join(RESULTS, r[0] + ".json")) else " ", r[0])
    return 0


# ------------------------------------------------------------------------------------ collisions

def _head_on(model, v, dt, steps_after=None, every=20):
    """Two monomers at relative speed v head-on (as tests/test_hard_cases.py::impact). Returns (stuck,
    restitution, closure)."""
    import granular_fw as gf
    from granular_fw.observe.ledger import EnergyLedger

    c = model.constants
    r0 = c.r0
    gap = max(3.0 * v * dt, 1e-3 * c.delta_c)
    d = 2.0 * r0 + gap
    led = EnergyLedger(every=every)
    sim = gf.Simulation([[0.0, 0.0, 0.0], [d, 0.0, 0.0]], [[0.5 * v, 0, 0], [-0.5 * v, 0, 0]], model=model,
                        observers=[led], dt=dt)
    steps = int(round((20.0 * c.collision_time + gap / v) / dt)) + (2000 if steps_after is None else steps_after)
    sim.run(steps)
    stuck = len(sim.contacts()) == 1
    e = (sim.v[1, 0] - sim.v[0, 0]) / v  # separation speed / approach speed
    return stuck, float(e), led.closure_error()


def _stick_band(model, dt, vs, lo=0.85, hi=1.25, points=161):
    """Scan v/v_stick: the highest speed that sticks and the lowest that bounces (outcome is not monotonic
    in a narrow band, docs/hard_cases.md)."""
    fs = np.linspace(lo, hi, points)
    out = [(f, _head_on(model, f * vs, dt, every=10**6)[0]) for f in fs]
    stick = [f for f, s in out if s]
    bounce = [f for f, s in out if not s]
    return {"highest_sticking": max(stick) if stick else None, "lowest_bouncing": min(bounce) if bounce else None,
            "step": float(fs[1] - fs[0])}


def cmd_collisions(args):
    import granular_fw as gf
    from granular_fw import checks

    path = os.path.join(RESULTS, "collisions.json")
    if os.path.exists(path) and not args.force:
        print(f"{path} exists")
        return 0
    rows = []
    t_all = time.perf_counter()
    for kn in (0.01, 0.0):
        model = gf.JKRDominikTielens(material="ice", damping_coefficient=kn)
        tc = model.constants.collision_time
        vs = checks.sticking_velocity(gf.JKRDominikTielens(material="ice", damping_coefficient=0.0))
        for f in KNOBS["dt_over_tc"][3]:
            dt = f * tc
            row = {"k_n": kn, "dt_over_tc": f, "v_stick_model_m_s": vs}
            t0 = time.perf_counter()
            try:
                for mult in (2.0, 5.0):
                    stuck, e, clo = _head_on(model, mult * vs, dt)
                    row[f"restitution_{mult:g}vstick"] = e
                    row[f"closure_{mult:g}vstick"] = clo
                row.update(_stick_band(model, dt, vs))
                row["steps_per_collision"] = int(round(20.0 * tc / dt)) + 2000
            except (ValueError, FloatingPointError) as exc:
                row.update(refused=True, error=f"{type(exc).__name__}: {exc}")
            row["wall_s"] = time.perf_counter() - t0
            rows.append(row)
            print(row, flush=True)
    atomic_write_json(path, {"rows": rows, "machine": _machine(), "wall_s": time.perf_counter() - t_all,
                             "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                             "what": "head-on ice pair: restitution at 2 and 5 v_stick (v_stick of k_n = 0), the "
                                     "sticking band by a scan of 161 speeds in 0.85-1.25 v_stick"})
    return 0


# ------------------------------------------------------------------------------------ summary

MAIN_JOB_ROWS = {1: "default", 2: "seed_2", 3: "seed_3"}  # benchmarks/results/main_job_rows: standard's settings at N = 1024


def _main_job_rows():
    """The issue-8 main-job runs of seeds 1-3 (every default: the standard preset at N = 1024) as study runs.
    Their steps and P_max count; their wall times do not (4-8 jobs shared the cores), and they have no CPU
    time: the N = 1024 cost comes from calibrations (stage cal1024) times the N = 256 run/calibration ratio."""
    from granular_fw.protocol import presets

    out = []
    for seed, row in MAIN_JOB_ROWS.items():
        # the rows without the compression's spanning cap: the code of this study (before 2b472b1)
        path = os.path.join(HERE, "results", "main_job_rows", "no_spanning_cap", row + ".json")
        if not os.path.exists(path):
            continue
        with open(path) as fh:
            res = json.load(fh)
        cfg = presets.config("standard", seed=seed)
        full = presets.predict_steps(cfg, {})["stretch_full"]
        out.append({"name": f"n1024__baseline__n1024__s{seed}", "knob": "baseline", "value": None, "source": path,
                    "config": {"n": 1024, "seed": seed}, "results": res, "steps": res["steps"],
                    "particle_steps": res["particle_steps"], "wall_s": res["wall_time_s"], "cpu_s": None,
                    "ledger_closure": None, "stretch_fraction": res["stretch_steps"] / full,
                    "compression_steps": res["steps"] - res["stretch_steps"] - res["relax_steps"]})
    return out


def load_runs():
    out = []
    if not os.path.isdir(RESULTS):
        return out
    for f in sorted(os.listdir(RESULTS)):
        if f.endswith(".json") and "__" in f and not f.startswith("cal"):
            with open(os.path.join(RESULTS, f)) as fh:
                out.append(json.load(fh))
    have = {r["name"] for r in out}
    out += [r for r in _main_job_rows() if r["name"] not in have]
    return out


def load_calibrations(n=1024):
    out = []
    if os.path.isdir(RESULTS):
        for f in sorted(os.listdir(RESULTS)):
            if f.startswith(f"cal{n}__"):
                with open(os.path.join(RESULTS, f)) as fh:
                    out.append(json.load(fh))
    return out


def _ok(r):
    return "results" in r


def _key(r):
    """(n, seed) of a run."""
    return r["config"]["n"], r["config"]["seed"]


def _p(r, coarse=True):
    return r["results"]["tensile_strength_coarse_Pa" if coarse else "tensile_strength_Pa"]


def _phi(r, coarse=True):
    return r["results"]["phi_at_peak_coarse_over_phi_init" if coarse else "phi_at_peak_over_phi_init"]


def _knob_value(r):
    """The run's (knob, value), baselines counted as the baseline value of every knob."""
    return r["knob"], r["value"]


def _stat(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return None
    return {"rms": float(math.sqrt(np.mean(np.square(xs)))), "mean": float(np.mean(xs)), "n": len(xs),
            "max": float(np.max(np.abs(xs)))}


def summarize(runs, stage_prefix=("n256", "n1024", "n4096")):
    """Per knob and value: errors against the knob's reference on the same seeds, cost."""
    study = [r for r in runs if r["name"].split("__")[0] in stage_prefix]
    rows, base = [], {}
    for n in sorted({r["config"]["n"] for r in study}):
        rn, bn = _summarize_n([r for r in study if r["config"]["n"] == n])
        rows += rn
        base.update(bn)
    return rows, base


def _summarize_n(study):
    base = {}
    by = {}
    for r in study:
        k = _key(r)
        if r["knob"] == "baseline":
            base[k] = r
        by.setdefault((r["knob"], r["value"]), {})[k] = r

    def group(knob, value):
        """Runs of (knob, value), the baseline standing in for the knob's baseline value."""
        if knob == "vb_cm_s" or value is None:
            return by.get((knob, value), {})
        bval = KNOBS[knob][1]
        if bval is not None and math.isclose(value, bval):
            return base
        if knob == "window" and value == 10000:
            return base  # the automatic window is 10^4 at N = 256 and 1024 (checked in the table)
        return by.get((knob, value), {})

    def ref_group(knob):
        if knob == "perturb":
            return base
        if knob in ("vb_ratio", "vb_cm_s"):
            return by.get(("vb_cm_s", VB_REFERENCE_CM_S), {})
        return group(knob, KNOBS[knob][2])

    rows = []
    for knob, (_, bval, rval, values) in KNOBS.items():
        ref = ref_group(knob)
        for v in values:
            g = group(knob, v)
            if not g:
                continue
            errs, errs_f, dphi, walls, cpus, steps, pss, clos, refused = [], [], [], [], [], [], [], [], []
            for k, r in sorted(g.items()):
                if not _ok(r):
                    refused.append(r.get("error", "?"))
                    continue
                steps.append(r["steps"])
                pss.append(r["particle_steps"])
                if r.get("cpu_s") is not None:  # runs imported from main_job_rows have neither
                    walls.append(r["wall_s"])
                    cpus.append(r["cpu_s"])
                if r.get("ledger_closure") is not None:
                    clos.append(r["ledger_closure"])
                rr = ref.get(k)
                if rr is not None and _ok(rr):
                    errs.append(_p(r) / _p(rr) - 1.0)
                    errs_f.append(_p(r, False) / _p(rr, False) - 1.0)
                    dphi.append(_phi(r) - _phi(rr))
            n = sorted({kk[0] for kk in g})
            rows.append({
                "knob": knob, "value": v, "n": n[0] if len(n) == 1 else n, "seeds": len(g),
                "is_reference": (knob in ("vb_ratio", "vb_cm_s") and v == VB_REFERENCE_CM_S and knob == "vb_cm_s")
                or (rval is not None and knob not in ("vb_ratio", "vb_cm_s") and math.isclose(v, rval)),
                "is_baseline": bval is not None and math.isclose(v, bval) or (knob == "window" and v == 10000),
                "refused": refused, "pmax_err": _stat(errs), "pmax10k_err": _stat(errs_f), "phi_peak_err": _stat(dphi),
                "wall_s": float(np.median(walls)) if walls else None, "cpu_s": float(np.median(cpus)) if cpus else None,
                "steps": float(np.median(steps)) if steps else None,
                "particle_steps": float(np.median(pss)) if pss else None,
                "closure": float(np.max(clos)) if clos else None,
                "ratio_eq33": [float(g[k]["results"]["ratio_to_eq33"]) for k in sorted(g) if _ok(g[k])],
                "ratio_coarse_eq33": [float(_p(g[k]) / g[k]["results"]["eq33_prediction_Pa"]) for k in sorted(g) if _ok(g[k])],
            })
    return rows, base


def _ensemble(rs):
    vals = [_p(r) / r["results"]["eq33_prediction_Pa"] for r in rs if _ok(r)]
    if len(vals) < 2:
        return None
    from scipy import stats

    m, sd = float(np.mean(vals)), float(np.std(vals, ddof=1))
    t = float(stats.t.ppf(0.975, len(vals) - 1))
    half = t * sd * math.sqrt(1.0 + 1.0 / len(vals))
    return {"mean_over_eq33": m, "sd_over_eq33": sd, "sd_over_mean": sd / m, "values": vals,
            "band_over_eq33": [max(m - half, 0.0), m + half], "t": t,
            "seeds": [r["config"]["seed"] for r in rs if _ok(r)]}


def study_json(runs, rows, base):
    """The numbers the presets read (granular_fw/protocol/accuracy_study.json)."""
    study_runs = [r for r in runs if r["name"].split("__")[0] in ("n256", "n1024") and _ok(r)]
    cost, frac, baseline = {}, {}, {}
    for n in sorted({r["config"]["n"] for r in study_runs}):
        rs = [r for r in study_runs if r["config"]["n"] == n]
        fr = [r["stretch_fraction"] for r in rs]
        frac[str(n)] = {"median": float(np.median(fr)), "min": float(np.min(fr)), "max": float(np.max(fr)), "runs": len(fr)}
        bl = [r for r in rs if r["knob"] == "baseline"]
        e = _ensemble(bl)
        if e:
            baseline[str(n)] = e
        timed = [r for r in rs if r.get("cpu_s") is not None and "calibration" in r]
        if not timed:
            continue
        rs = timed
        # cost per particle-step over whole runs (the setup, the stage logic and the output included), in CPU
        # time (robust to other jobs on the core) and wall time, and the calibration's, as presets.calibrate
        ns = [r["wall_s"] / r["particle_steps"] * 1e9 for r in rs]
        cns = [r["cpu_s"] / r["particle_steps"] * 1e9 for r in rs]
        cal = [r["calibration"]["cpu_ns_per_particle_step"] for r in rs if "cpu_ns_per_particle_step" in r["calibration"]]
        ratio = [r["cpu_s"] / r["particle_steps"] * 1e9 / r["calibration"]["cpu_ns_per_particle_step"] for r in rs
                 if "cpu_ns_per_particle_step" in r["calibration"]]
        cost[str(n)] = {"cpu_ns_per_particle_step": float(np.median(cns)), "ns_per_particle_step": float(np.median(ns)),
                        "calibration_cpu_ns_per_particle_step": float(np.median(cal)) if cal else None,
                        "run_over_calibration": {"median": float(np.median(ratio)), "min": float(np.min(ratio)),
                                                 "max": float(np.max(ratio))} if ratio else None,
                        "cpu_ns_range": [float(np.min(cns)), float(np.max(cns))], "runs": len(rs)}
    for n in (1024,):
        cals = load_calibrations(n)
        if str(n) in cost or not cals or "256" not in cost or not cost["256"]["run_over_calibration"]:
            continue
        c = float(np.median([c["calibration"]["cpu_ns_per_particle_step"] for c in cals]))
        ratio = cost["256"]["run_over_calibration"]["median"]
        cost[str(n)] = {"cpu_ns_per_particle_step": c * ratio, "calibration_cpu_ns_per_particle_step": c,
                        "run_over_calibration": cost["256"]["run_over_calibration"], "runs": 0,
                        "note": f"no timed N = {n} run in the study: {len(cals)} calibrations x the N = 256 "
                                "run/calibration ratio"}
    return {"source": "benchmarks/accuracy_cost.py summarize (docs/accuracy.md)", "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "machine": next((r["machine"] for r in study_runs if "machine" in r), {}), "cost": cost, "stretch_fraction": frac,
            "baseline": baseline, "knob_errors": {f"{r['knob']}={r['value']:g}": r["pmax_err"] for r in rows if r["pmax_err"]},
            "presets": preset_entries(runs, rows)}


def _knob_error(rows, knob, value):
    for r in rows:
        if r["knob"] == knob and r["value"] is not None and math.isclose(r["value"], value) and r["pmax_err"]:
            return r["pmax_err"]["rms"]
    return None


def preset_entries(runs, rows):
    """Each preset: its P_max / Eq. 33 over the study seeds (its own runs; for a preset equal to the baseline
    at its N, the baseline runs) and the numerical error, the knobs' errors in quadrature."""
    from granular_fw.protocol.presets import PRESETS

    out = {}
    for name, p in PRESETS.items():
        own = [r for r in runs if r["name"].startswith("presets__") and r["knob"] == "preset" and r["value"] == name]
        same_as_base = (p.dt_over_tc == 0.1 and p.boundary_speed_ratio == 0.2 and p.max_speed_ratio == 1.0
                        and p.window is None and p.compression_rate == 1e-4)
        if same_as_base:
            own = [r for r in runs if r["name"].split("__")[0] in ("n256", "n1024") and r["knob"] == "baseline"
                   and r["config"]["n"] == p.n]
        e = _ensemble(own)
        parts = {}
        for knob, val in (("dt_over_tc", p.dt_over_tc), ("vb_ratio", p.boundary_speed_ratio), ("beta", p.max_speed_ratio)):
            parts[knob] = _knob_error(rows, knob, val)
        # every same-seed difference carries the realisation floor (what a skin change alone does): take it
        # out of each knob in quadrature, add it back once
        fl = [r["pmax_err"]["rms"] for r in rows if r["knob"] == "perturb" and r["n"] == 256 and r["pmax_err"]]
        floor = float(np.mean(fl)) if fl else 0.0
        known = [v for v in parts.values() if v is not None]
        sys_ = [math.sqrt(max(v * v - floor * floor, 0.0)) if v > 0 else 0.0 for v in known]
        ent = {"n": p.n, "settings": p.settings(), "knob_errors": parts, "floor": floor,
               "numerical_error": float(math.sqrt(floor * floor + sum(v * v for v in sys_))) if known else None,
               "numerical_error_from": "N = 256 same-seed errors of the preset's dt, v_b and beta against the references, "
                                       "the realisation floor (the change a dt x (1 + 1e-6) perturbation makes) taken out of each and added back once"}
        if e:
            ent.update(e)
        elif own:
            ent["note"] = "fewer than 2 study seeds"
        if not e:  # no ensemble of its own: the baseline at its N (stated)
            base = [r for r in runs if r["name"].split("__")[0] in ("n256", "n1024") and r["knob"] == "baseline"
                    and r["config"]["n"] == p.n]
            eb = _ensemble(base)
            if eb:
                shift = [(_p(r) / _p(b) - 1.0) for r in own for b in base if _ok(r) and _ok(b) and _key(r) == _key(b)]
                m = eb["mean_over_eq33"] * (1.0 + (float(np.mean(shift)) if shift else 0.0))
                half = (eb["band_over_eq33"][1] - eb["mean_over_eq33"])
                ne = ent["numerical_error"] or 0.0
                half = math.hypot(half, 2 * ne * m)
                ent.update({**eb, "mean_over_eq33": m, "band_over_eq33": [max(m - half, 0.0), m + half],
                            "band_from": "baseline ensemble at this N, shifted by the preset's measured shift on "
                                         f"seeds {[r['config']['seed'] for r in own if _ok(r)]} and widened by 2x its numerical error"})
        out[name] = ent
    return out


def accuracy_per_second(rows, n=256, ns=None):
    """For each knob: from the baseline value to each other value of it, the P_max error (rms over seeds,
    against the knob's reference) removed per second of cost change. The cost is the median particle-steps
    x the study's CPU ns per particle-step (deterministic: the CPU times of single runs scatter by +-20 %
    on the shared core). Sorted, best first; a change that is cheaper and more accurate is "free"."""
    out = []
    cps = [r["cpu_s"] / r["particle_steps"] for r in rows if r["n"] == n and r.get("cpu_s") and r["particle_steps"]]
    sec = ns * 1e-9 if ns is not None else (float(np.median(cps)) if cps else 1.3e-7)
    for knob in KNOBS:
        rs = [r for r in rows if r["knob"] == knob and r["n"] == n and r["pmax_err"] and r["particle_steps"]]
        base = [r for r in rs if r["is_baseline"]]
        if knob == "vb_cm_s":  # no baseline value in cm/s: start from the baseline's 0.2 c_s,eff row
            base = [r for r in rows if r["knob"] == "vb_ratio" and r["is_baseline"] and r["n"] == n and r["pmax_err"]]
        if not base:
            continue
        b = base[0]
        for r in rs:
            if r is b:
                continue
            gain = b["pmax_err"]["rms"] - r["pmax_err"]["rms"]
            extra = (r["particle_steps"] - b["particle_steps"]) * sec
            out.append({"knob": knob, "from": b["value"], "to": r["value"], "error_from": b["pmax_err"]["rms"],
                        "error_to": r["pmax_err"]["rms"], "bias_from": b["pmax_err"]["mean"], "bias_to": r["pmax_err"]["mean"],
                        "extra_s": extra, "free": extra <= 0 and gain > 0,
                        "error_removed_per_s": gain / extra if extra > 0 else (math.inf if gain > 0 else -math.inf)})
    return sorted(out, key=lambda d: -d["error_removed_per_s"])


def _fmt(x, f="{:.3g}"):
    return "" if x is None else f.format(x)


def table_md(rows):
    lines = ["| knob | value | N | seeds | P_max error (rms, mean) | P_max 10⁴-step error (rms) | φ_peak/φ_init error (rms) | "
             "ledger closure (max) | steps (median) | particle-steps | wall [s] | CPU [s] | note |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    seen_base = set()
    for r in rows:
        e, ef, ep = r["pmax_err"], r["pmax10k_err"], r["phi_peak_err"]
        if r["is_baseline"] and (r["is_reference"] or not e):  # the baseline once per N
            if r["n"] in seen_base:
                continue
            seen_base.add(r["n"])
            r = {**r, "knob": "baseline", "value": r["n"]}
            e = ef = ep = None
        note = []
        if r["is_reference"]:
            note.append("reference")
        if r["is_baseline"]:
            note.append("baseline")
        if r["refused"]:
            note.append("refused: " + r["refused"][0].split(":", 1)[1].strip()[:110])
        lines.append(
            f"| {r['knob']} | {r['value']:g} | {r['n']} | {r['seeds']} | "
            + (f"{100 * e['rms']:.1f} %, {100 * e['mean']:+.1f} %" if e else "")
            + f" | {_fmt(ef and 100 * ef['rms'], '{:.1f} %')} | {_fmt(ep and ep['rms'], '{:.3f}')} | {_fmt(r['closure'], '{:.1e}')} | "
            f"{_fmt(r['steps'], '{:,.0f}')} | {_fmt(r['particle_steps'], '{:.3g}')} | {_fmt(r['wall_s'], '{:.1f}')} | "
            f"{_fmt(r['cpu_s'], '{:.1f}')} | {'; '.join(note)} |")
    return "\n".join(lines)


def pareto_plot(rows, study, collisions, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    ax = axes[0]
    marks = {"dt_over_tc": "o-", "vb_ratio": "s-", "vb_cm_s": "D-", "beta": "^-", "window": "v-", "skin_r0": "x-",
             "perturb": "k+"}
    labels = {"dt_over_tc": "dt [t_c]", "vb_ratio": "v_b [c_s,eff]", "vb_cm_s": "v_b [cm/s]", "beta": "beta (compression cap)",
              "window": "window [steps]", "skin_r0": "skin [r0]", "perturb": "dt x (1 + 1e-6): the floor"}
    floor = []
    for knob in KNOBS:
        pts = [(r["cpu_s"], r["pmax_err"]["rms"], r["value"]) for r in rows if r["knob"] == knob and r["n"] == 256
               and r["pmax_err"] and r["cpu_s"] and not r["is_reference"]]
        if knob == "perturb":
            floor += [p[1] for p in pts]
        if not pts:
            continue
        pts.sort()
        ax.plot([p[0] for p in pts], [max(p[1], 1e-3) for p in pts], marks[knob], label=labels[knob], ms=5)
        for w, e, v in pts:
            ax.annotate(f"{v:g}", (w, max(e, 1e-3)), fontsize=6, xytext=(2, 2), textcoords="offset points")
    for n, e in study.get("baseline", {}).items():
        ax.plot([], [])
    if floor:
        ax.axhline(float(np.mean(floor)), color="gray", ls=":", lw=1, label="same-seed floor (dt x (1 + 1e-6))")
    for n, b in sorted(study.get("baseline", {}).items(), key=lambda kv: int(kv[0])):
        w = [r["cpu_s"] for r in rows if r["knob"] == "dt_over_tc" and r["value"] == 0.1 and r["n"] == int(n) and r["cpu_s"]]
        if w:
            ax.plot(w, [b["sd_over_mean"]], "k*", ms=10)
            ax.annotate(f"seed scatter N={n}", (w[0], b["sd_over_mean"]), fontsize=7, xytext=(4, -8), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per run on a free core [s] (CPU time, 1 thread, median over seeds)")
    ax.set_ylabel("P_max error vs the knob's reference, same seeds (rms)")
    ax.set_title("N = 256 knobs one at a time (P_max: windows with <= 10 % change of phi)", fontsize=8)
    ax.legend(fontsize=7)
    ax = axes[1]
    if collisions:
        rowsc = [c for c in collisions["rows"] if not c.get("refused")]
        for kn, mk, mk2 in ((0.01, "o-", "o:"), (0.0, "s--", "s-.")):
            rc = [c for c in rowsc if c["k_n"] == kn]
            ref = min(rc, key=lambda c: c["dt_over_tc"])
            xs = [c["wall_s"] for c in rc if c is not ref]
            e = [abs(c["restitution_2vstick"] / ref["restitution_2vstick"] - 1) for c in rc if c is not ref]
            ax.plot(xs, np.maximum(e, 1e-6), mk, label=f"restitution at 2 v_stick, k_n = {kn:g}")
            vs = [abs(0.5 * (c["highest_sticking"] + c["lowest_bouncing"]) / (0.5 * (ref["highest_sticking"] + ref["lowest_bouncing"])) - 1)
                  for c in rc if c is not ref]
            ax.plot(xs, np.maximum(vs, 1e-6), mk2, label=f"sticking velocity, k_n = {kn:g}")
            for c, x, y in zip([c for c in rc if c is not ref], xs, e):
                ax.annotate(f"{c['dt_over_tc']:g}", (x, max(y, 1e-6)), fontsize=6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the dt's 2 collisions + 161-speed scan [s]")
        ax.set_ylabel("error vs dt = 0.02 t_c")
        ax.set_title("two-monomer head-on collisions against dt [t_c]", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def cmd_summarize(args):
    from granular_fw.protocol import presets

    runs = load_runs()
    rows, base = summarize(runs)
    study = study_json(runs, rows, base)
    col = None
    cp = os.path.join(RESULTS, "collisions.json")
    if os.path.exists(cp):
        with open(cp) as fh:
            col = json.load(fh)
    study["collisions"] = col["rows"] if col else None
    if not args.no_write:
        tree = os.path.join(ROOT, "granular_fw", "protocol", "accuracy_study.json")
        if not args.keep_study:
            for p in dict.fromkeys([tree, presets.STUDY_PATH]):
                atomic_write_json(p, study)
        atomic_write_json(os.path.join(RESULTS, "summary.json"), {"rows": rows, "study": study})
        pareto_plot(rows, study, col, os.path.join(IMG, "accuracy_pareto.png"))
    print(table_md(rows))
    print()
    gains = accuracy_per_second(rows)
    study["accuracy_per_second"] = gains
    if not args.no_write:
        atomic_write_json(os.path.join(RESULTS, "summary.json"), {"rows": rows, "study": study})
    print("| knob | from | to | P_max error rms (mean) | cost change [s] | error removed per s |")
    print("|---|---|---|---|---|---|")
    for g in gains:
        per = "free (cheaper and better)" if g["free"] else f"{100 * g['error_removed_per_s']:+.2f} %/s"
        print(f"| {g['knob']} | {g['from']:g} | {g['to']:g} | {100 * g['error_from']:.1f} % ({100 * g['bias_from']:+.1f} %) -> "
              f"{100 * g['error_to']:.1f} % ({100 * g['bias_to']:+.1f} %) | {g['extra_s']:+.1f} | {per} |")
    print()
    print(json.dumps({k: study[k] for k in ("cost", "stretch_fraction", "baseline", "presets")}, indent=1, default=_jsonable))
    return 0


# ------------------------------------------------------------------------------------ preset check

def cmd_check(args):
    """Each preset on seeds 11-13 exactly as ``granular-fw tensile --accuracy NAME`` runs it: the prediction
    (calibrated on the spot), then the run; predicted against measured."""
    from granular_fw.protocol import presets
    from granular_fw.protocol.tensile import run_tensile

    path = os.path.join(RESULTS, "check", "check.json")
    done = {}
    if os.path.exists(path):
        with open(path) as fh:
            done = {(r["preset"], r["seed"]): r for r in json.load(fh)["rows"]}
    names = args.presets or list(presets.PRESETS)
    for name in names:
        for seed in CHECK_SEEDS:
            previous = None
            if (name, seed) in done:
                if not args.rerun:
                    continue
                # keep the earlier measurement beside the new one (a rerun on idle cores is not a retry until green)
                previous = {k: v for k, v in done[(name, seed)].items() if k != "previous"}
            cfg = presets.config(name, seed=seed, threads=1)
            t0 = time.perf_counter()
            pred = presets.predict(cfg, calibrate_now=True)
            t_pred = time.perf_counter() - t0
            print(presets.format_prediction(pred), flush=True)
            tmp = tempfile.mkdtemp(prefix="acc_check_")
            try:
                with warnings.catch_warnings(record=True) as caught, open(os.path.join(tmp, "log"), "w") as log:
                    warnings.simplefilter("always")
                    t1, c1 = time.perf_counter(), time.process_time()
                    res = run_tensile(cfg, out=os.path.join(tmp, "run.h5md"), resume=False, log_stream=log, plots=False)
                    wall, cpu = time.perf_counter() - t1, time.process_time() - c1
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            p = res["tensile_strength_coarse_Pa"]
            lo, hi = pred.get("pmax_band_Pa", [math.nan, math.nan])
            row = {"preset": name, "seed": seed, "predicted_wall_s": pred["wall_s"],
                   "predicted_wall_range_s": [pred["wall_low_s"], pred["wall_high_s"]], "measured_wall_s": wall,
                   "measured_cpu_s": cpu, "wall_ratio": wall / pred["wall_s"], "wall_within_30pct": abs(wall / pred["wall_s"] - 1) <= 0.3,
                   "prediction_and_calibration_s": t_pred, "predicted_steps": pred["steps"], "measured_steps": int(res["steps"]),
                   "predicted_compression_steps": pred["compression"],
                   "measured_compression_steps": int(res["steps"] - res["stretch_steps"] - res["relax_steps"]),
                   "calibration": pred.get("calibration"), "calibration_scale": pred["calibration_scale"],
                   "pmax_Pa": p, "pmax_band_Pa": [lo, hi], "pmax_in_band": bool(lo <= p <= hi),
                   "pmax_over_eq33": p / res["eq33_prediction_Pa"], "phi_peak_over_phi_init": res["phi_at_peak_coarse_over_phi_init"],
                   "pmax_10k_Pa": res["tensile_strength_Pa"], "stop_reason": res["stop_reason"],
                   "warnings": list(dict.fromkeys(str(w.message) for w in caught))[:5],
                   "load_average": os.getloadavg(), "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
            if previous is not None:
                row["previous"] = previous
            done[(name, seed)] = row
            atomic_write_json(path, {"rows": list(done.values()), "machine": _machine(),
                                     "what": "presets on seeds 11-13 (not in the study): predicted vs measured"})
            print(f"CHECK {name} seed {seed}: wall {wall:.1f} s vs predicted {pred['wall_s']:.1f} s "
                  f"(x{wall / pred['wall_s']:.2f}); P_max {p:.4g} Pa in [{lo:.4g}, {hi:.4g}]: {lo <= p <= hi}", flush=True)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("plan")
    sp.add_argument("-v", "--verbose", action="store_true")
    sp.set_defaults(func=cmd_plan)
    sp = sub.add_parser("run")
    sp.add_argument("--stage", required=True, choices=STAGES)
    sp.add_argument("--max-minutes", type=float, default=None, help="start no new run after this long")
    sp.add_argument("--force", action="store_true")
    sp.set_defaults(func=cmd_run)
    sp = sub.add_parser("collisions")
    sp.add_argument("--force", action="store_true")
    sp.set_defaults(func=cmd_collisions)
    sp = sub.add_parser("summarize")
    sp.add_argument("--no-write", action="store_true")
    sp.add_argument("--keep-study", action="store_true",
                    help="write the table, summary.json and the plot, but keep the presets' accuracy_study.json "
                         "(the numbers the preset check was made against)")
    sp.set_defaults(func=cmd_summarize)
    sp = sub.add_parser("check")
    sp.add_argument("--presets", nargs="*", help="default: all")
    sp.add_argument("--rerun", action="store_true", help="run the chosen presets again; the earlier row is kept under \"previous\"")
    sp.set_defaults(func=cmd_check)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
