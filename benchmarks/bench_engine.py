"""Engine benchmark: full JKR-DT steps on relaxed random aggregates at phi = 0.1, against LAMMPS.

    # from the repository root
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --sizes 1024 4096 16384 65536 --steps 2000 \
        --threads 1 2 --lammps                       # the table of docs/performance.md
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --quick             # smoke test (N = 1024, 4096)
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --profile 16384     # where the time goes
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --accuracy          # ledger closure vs dt
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --sizes 16384 --threads 1 --lower-bound  # vs the
        # fixed-contact-list kernel of lower_bound_kernel.py, in the same run

What one "step" is here (ours): velocity Verlet with all five effects (normal, damping, sliding, rolling,
twisting), EnergyLedger and VirialStress attached (so the ledger and the virial are compiled in and
evaluated every step), a MovingPeriodic box stretched slowly along x (image velocities, wrap remaps),
neighbour-list rebuilds when the skin is used up, and contacts made and broken (small random velocities and
spins). Compile time is excluded: every configuration runs ``--warmup`` steps first, then ``--steps`` timed
steps. ns per particle-step = wall / (N * steps).

LAMMPS (``--lammps``): the same aggregate, velocities, spins, dt, skin (the engine's default unless
``--lammps-skin``) and box stretch, run with
``pair_style granular`` (see ``lammps_jkr.py``), serial and on 2 MPI ranks (``--ranks``), warm-up run
then timed run; its "Loop time" is used.

Aggregates: random tree growth with the periodic minimum image, then relaxed with the engine (damping
0.1, seeded contacts), cached in ``benchmarks/.cache/`` (ignored by git through its own ``.gitignore``).
Results go to ``benchmarks/results/<date>.json``.

Nothing of the engine is copied here: the profile times the engine's own compiled loop bodies
(``granular_fw.engine.builder.build_passes``) and rebuild, and the contact law's own sub-kernels.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import functools
import time

import numba
import numpy as np
from numba import njit, prange

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
RESULTS_DIR = os.path.join(HERE, "results")

# issue 11: ours / LAMMPS at N = 16384 (1 thread vs 1 rank, 2 threads vs 2 ranks), N = 1024 and
# N = 65536 each within 1.2x of N = 16384 per particle-step, within 1.5x of the lower-bound kernel
TARGETS = {"ours_over_lammps_N16384": 0.33, "flat_in_N_vs_16384": 1.2, "over_lower_bound": 1.5}

# the scene (aggregates, model, Simulation) lives in scenes.py; re-exported here, its home before issue 28
from scenes import (  # noqa: E402,F401
    BOUNDARY_SPEED,
    CACHE_DIR,
    CACHE_VERSION,
    OBS_EVERY,
    PULL_FRACTION,
    V_PULL,
    V_THERMAL,
    _ensure_cache_dir,
    _grow_tree,
    box_edge,
    contact_set,
    grow_tree,
    homogeneity,
    make_model,
    make_sim,
    relaxed_aggregate,
)


# ------------------------------------------------------------------------------------------------
# our engine
# ------------------------------------------------------------------------------------------------
def bench_ours(agg, *, threads, steps, warmup, observers=True, effects=None, order=None, segments=True, skin=None,
               polydisperse=False):
    sim = make_sim(agg, threads=threads, observers=observers, effects=effects, order=order, skin=skin,
                   polydisperse=polydisperse)
    t0 = time.perf_counter()
    sim.run(warmup)
    t_warm = time.perf_counter() - t0
    c0 = contact_set(sim)
    reb0 = int(sim.counters[1])
    seg = []
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    if segments:
        # observers split the run at multiples of OBS_EVERY anyway; time each OBS_EVERY block
        done = 0
        while done < steps:
            k = min(OBS_EVERY - (sim.step % OBS_EVERY), steps - done)
            ts = time.perf_counter()
            sim.run(k)
            seg.append((k, time.perf_counter() - ts))
            done += k
    else:
        sim.run(steps)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    c1 = contact_set(sim)
    n = sim.n
    out = dict(N=n, threads=threads, steps=steps, warmup=warmup, wall=wall, warmup_wall=t_warm,
               ns_per_particle_step=wall / (n * steps) * 1e9, cpu=cpu,
               cpu_ns_per_particle_step=cpu / (n * steps) * 1e9,
               best_segment_ns=min(t / (n * k) * 1e9 for k, t in seg) if seg else None,
               rebuilds=int(sim.counters[1]) - reb0, pairs=int(sim.pi.shape[0]),
               contacts_start=len(c0), contacts_end=len(c1), contacts_made=len(c1 - c0),
               contacts_broken=len(c0 - c1), ekin_end=float(0.5 * sim.model.mass * np.sum(sim.v**2)))
    if observers:
        e = sim.energies()
        out["ledger_closure"] = sim.observers[0].closure_error()
        out["energies_end"] = {k: float(v) for k, v in e.items()}
    out["_final_x"] = sim.x.copy()
    return out


def spatial_order(x, L, cell):
    """Particle order sorted by cell index (x fastest) on a grid of edge ``cell``."""
    nc = max(int(L / cell), 1)
    idx = np.floor((x / L + 0.5) * nc).astype(np.int64) % nc
    key = idx[:, 2] * nc * nc + idx[:, 1] * nc + idx[:, 0]
    return np.argsort(key, kind="stable")


def locality(agg):
    """Mean |i - j| / N over the contact pairs (0 = neighbours adjacent in memory, ~1/3 = random)."""
    p = agg["pairs"]
    return float(np.mean(np.abs(p[:, 0] - p[:, 1])) / agg["x"].shape[0])


# ------------------------------------------------------------------------------------------------
# profile: the parts of one step, timed by calling the engine's own compiled loop bodies
# ------------------------------------------------------------------------------------------------
def engine_passes(s, effects=None, ledger=None, virial=None):
    """The engine's compiled loop bodies for scene ``s`` (``builder.build_passes`` with the kernels
    ``Simulation._build`` uses; the same objects when nothing is overridden), optionally for other
    effects or channels."""
    from granular_fw import simulation
    from granular_fw.engine import builder

    fh, sh = s.integrator.build_kernels()
    _, wr = s.boundary.build_kernels()
    eff = s.effects if effects is None else s.model.check_effects(effects)
    led = s.ledger_on if ledger is None else bool(ledger)
    vir = s.virial_on if virial is None else bool(virial)
    pair = simulation._pair_kernel(s.model, eff, led)
    return builder.build_passes(pair, fh, sh, wr, len(s.model.dissipation_channels), vir, led,
                                s.model.uses_relative_velocity)


@functools.cache
def _pair_driver(pair_chunk, nd):
    """``reps`` pair passes of the engine's ``pair_chunk`` over all chunks, in a parallel region."""
    from granular_fw.engine.builder import CHUNK

    @njit(parallel=True)
    def drive(reps, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt):
        nch = (pi.shape[0] + CHUNK - 1) // CHUNK
        part_d = np.zeros((max(nch, 1), nd))
        part_v = np.zeros((max(nch, 1), 12))
        rad = np.zeros(1)  # the monodisperse kernel reads no radii
        for r in range(reps):
            for c in prange(nch):
                pair_chunk(c, False, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt, part_d, part_v, rad)
        return part_d.sum() + part_v.sum()

    return drive


@functools.cache
def _particle_driver(chunk_fn):
    """``reps`` passes of one of the engine's particle-pass bodies over all particles."""
    from granular_fw.engine.builder import CHUNK

    @njit(parallel=True)
    def drive(reps, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching, fc, ti, tj):
        npc = (x.shape[0] + CHUNK - 1) // CHUNK
        part_n = np.zeros((npc, 10))
        for r in range(reps):
            for c in prange(npc):
                chunk_fn(c, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box, inc_start, inc, touching, fc, ti, tj,
                         part_n)
        return part_n.sum()

    return drive


def time_pair_pass(s, passes, *, calls=15):
    """Seconds per pair pass (fastest of ``calls``; fresh copies of the per-pair state for each)."""
    drive = _pair_driver(passes.pair_chunk, max(len(s.model.dissipation_channels), 1))
    args = lambda: (s._params, s.x, s.v, s.rot, s.box, s.pi, s.pj, s.touching.copy(), s.hist.copy(), s.fc.copy(),
                    s.ti.copy(), s.tj.copy(), s.dt)
    drive(1, *args())  # compile
    best = math.inf
    for _ in range(calls):
        a = args()
        t0 = _clock()
        drive(1, *a)
        best = min(best, _clock() - t0)
    return best


def time_particle_pass(s, chunk_fn, *, reps=20, calls=5):
    """Seconds per pass of a particle-pass body over all particles (fastest of ``calls``)."""
    drive = _particle_driver(chunk_fn)
    m = s.model
    args = lambda: (s.x.copy(), s.v.copy(), s.w.copy(), s.f.copy(), s.tau.copy(), s.rot.copy(), s.disp.copy(),
                    1.0 / m.mass, 1.0 / m.moment_of_inertia, s.dt, s.box.copy(), s.inc_start, s.inc, s.touching,
                    s.fc, s.ti, s.tj)
    drive(1, *args())
    best = math.inf
    for _ in range(calls):
        a = args()
        t0 = _clock()
        drive(reps, *a)
        best = min(best, (_clock() - t0) / reps)
    return best


_CLOCK = [time.perf_counter]


def _clock():
    return _CLOCK[0]()


def _use_cpu_clock(threads):
    """1 thread: CPU time of this process (robust when other jobs share the cores); else wall time."""
    _CLOCK[0] = time.process_time if threads == 1 else time.perf_counter
    return "cpu" if threads == 1 else "wall"


def _timeit(fn, reps_outer=3):
    best = float("inf")
    for _ in range(reps_outer):
        t0 = _clock()
        fn()
        best = min(best, _clock() - t0)
    return best


def kernel_scan(s, *, log=print, rounds=30):
    """Per-pair cost of the engine's pair pass (1 thread, CPU time) for effect subsets, ledger/virial on
    and off, at the state of Simulation ``s``. All variants are compiled first, then timed in
    interleaved rounds (fresh copies of the state for every call); the minimum per variant is kept, so
    load from other jobs on the machine affects every variant alike."""
    numba.set_num_threads(1)
    _use_cpu_clock(1)
    npair = s.pi.shape[0]
    nd = max(len(s.model.dissipation_channels), 1)
    args = lambda: (s._params, s.x, s.v, s.rot, s.box, s.pi, s.pj, s.touching.copy(), s.hist.copy(), s.fc.copy(),
                    s.ti.copy(), s.tj.copy(), s.dt)
    variants = {}
    full = tuple(s.model.effects)
    for k in range(1, len(full) + 1):
        eff = full[:k]
        for ledger, virial in ((True, True), (False, False)):
            key = "+".join(eff) + (", ledger+virial" if ledger else ", no ledger/virial")
            t0 = time.perf_counter()
            drive = _pair_driver(engine_passes(s, eff, ledger, virial).pair_chunk, nd)
            drive(1, *args())
            variants[key] = (drive, [])
            log(f"  compiled pair pass '{key}' in {time.perf_counter() - t0:.1f} s")
    for _ in range(rounds):
        for key, (drive, ts) in variants.items():
            a = args()
            t0 = _clock()
            drive(1, *a)
            ts.append(_clock() - t0)
    rows = {}
    for key, (drive, ts) in variants.items():
        rows[key] = dict(min=min(ts) / npair * 1e9, median=float(np.median(ts)) / npair * 1e9)
        log(f"  pair pass {key}: {rows[key]['min']:.1f} ns per pair (median {rows[key]['median']:.1f})")
    return rows


def interleaved(sims: dict, *, steps, block=200, log=print, clock="cpu"):
    """Run several warmed-up scenes in interleaved blocks; ns per particle-step per scene (sum of blocks)."""
    tot = {k: 0.0 for k in sims}
    blocks = {k: [] for k in sims}
    reb0 = {k: int(v.counters[1]) for k, v in sims.items()}
    done = 0
    while done < steps:
        b = min(block, steps - done)
        for k, sim in sims.items():
            t0 = _clock()
            sim.run(b)
            dt = _clock() - t0
            tot[k] += dt
            blocks[k].append(dt / (sim.n * b) * 1e9)
        done += b
    out = {}
    for k, sim in sims.items():
        out[k] = dict(ns=tot[k] / (sim.n * steps) * 1e9, best_block=min(blocks[k]),
                      rebuilds=int(sim.counters[1]) - reb0[k], pairs=int(sim.pi.shape[0]), clock=clock)
    return out


def profile(agg, *, threads=(1, 2), steps=1000, warmup=200, effects_scan=True, sort_scan=True, lower_bound=True,
            log=print):
    """Break one step into its parts at the benchmark state; returns a dict of ns per particle-step.

    The parts are the engine's own compiled loop bodies (``builder.build_passes``) and its rebuild,
    called alone. 1-thread figures use the process CPU time (other jobs on the machine inflate wall
    time), 2-thread figures wall time."""
    n = agg["x"].shape[0]
    res = {"N": n, "threads": {}}
    base = make_sim(agg, threads=threads[0])
    base.run(warmup)
    npair = base.pi.shape[0]
    ntouch = int(np.count_nonzero(base.touching))
    res["pairs"] = npair
    res["touching"] = ntouch
    res["pairs_per_particle"] = npair / n
    res["contacts_per_particle"] = 2 * ntouch / n
    log(f"  N={n}: {npair} pairs ({npair / n:.2f} per particle), {ntouch} touching")
    # how many contacts sit on a yield surface (pointer corrections fire there every step)
    res["at_yield"] = at_yield(base)
    log(f"  fraction of contacts at the yield limit: {res['at_yield']}")
    for th in threads:
        numba.set_num_threads(th)
        clock = _use_cpu_clock(th)
        s = make_sim(agg, threads=th)
        s.run(warmup)
        passes = engine_passes(s)
        t_pair = time_pair_pass(s, passes, calls=max(int(3e6 // max(npair, 1)), 15))
        reps = max(int(2e6 // n), 5)
        t_part = time_particle_pass(s, passes.gather_second_first, reps=reps)
        t_gather = time_particle_pass(s, passes.gather_only, reps=reps)
        args = lambda: (s.x, s.box, s.rc, s.pi, s.pj, s.pstart, s.touching, s.hist, s.fc, s.ti, s.tj)
        t_reb = _timeit(lambda: s._rebuild_fn(*args()), 5)
        # the whole step, as the benchmark runs it, and without observers (no ledger, no virial compiled
        # in), interleaved in 200-step blocks
        s2 = make_sim(agg, threads=th, observers=False)
        s2.run(warmup)
        both = interleaved({"obs": s, "noobs": s2}, steps=steps, clock=clock)
        nreb = both["obs"]["rebuilds"]
        ns = lambda t: t / n * 1e9
        row = dict(clock=clock, full_step=both["obs"]["ns"], full_step_no_observers=both["noobs"]["ns"],
                   full_step_best_block=both["obs"]["best_block"], pair_pass=ns(t_pair),
                   particle_pass=ns(t_part), of_which_gather=ns(t_gather), rebuild_once=ns(t_reb),
                   rebuilds_per_step=nreb / steps, rebuild_amortised=ns(t_reb) * nreb / steps)
        tf = engine_direct(s, nsteps=0, phase=2, calls=15)
        tsn = engine_direct(s, nsteps=100, phase=0, calls=3)
        row["engine_force_evaluation"] = ns(tf)
        row["engine_step_without_rebuilds"] = ns(tsn / 100)
        row["sum_of_parts"] = row["pair_pass"] + row["particle_pass"] + row["rebuild_amortised"]
        row["unaccounted"] = row["full_step"] - row["sum_of_parts"]
        row["pair_pass_per_pair_ns"] = t_pair / npair * 1e9
        if lower_bound:
            import lower_bound_kernel

            lb = lower_bound_kernel.compare(n, threads=th, steps=steps, log=log)
            row["lower_bound_ns_per_contact_step"] = lb["lower bound"]["ns_per_contact_step"]
            row["engine_over_lower_bound_no_pulls"] = lb["engine_over_lower_bound"]
        res["threads"][th] = row
        log(f"  profile N={n} threads={th} ({clock} time): " + ", ".join(
            f"{k} {v:.3g}" for k, v in row.items() if isinstance(v, float)))
        _use_cpu_clock(th)
    _use_cpu_clock(1)
    if effects_scan:
        ks = make_sim(agg, threads=1)
        ks.run(warmup)
        res["subkernels"] = subkernel_costs(ks, reps=max(int(2e7 // n), 20), log=log)
        res["kernel_scan"] = kernel_scan(ks, log=log, rounds=max(30, int(2e6 // n)))
    if sort_scan:
        th = threads[0]
        clock = _use_cpu_clock(th)
        L, r0 = float(agg["L"]), float(agg["r0"])
        default_skin = base.skin / r0
        sims = {
            "generation order": make_sim(agg, threads=th),
            "cell-sorted (2.2 r0 cells)": make_sim(agg, threads=th, order=spatial_order(agg["x"], L, 2.2 * r0)),
            "random permutation": make_sim(agg, threads=th, order=np.random.default_rng(0).permutation(n)),
        }
        for sk in (0.1, 0.2, 0.5):
            sims[f"skin {sk} r0"] = make_sim(agg, threads=th, skin=sk * r0)
        for sim in sims.values():
            sim.run(warmup)
        rows = interleaved(sims, steps=steps, clock=clock)
        rows[f"skin {default_skin:g} r0 (default)"] = rows["generation order"]
        for k, v in rows.items():
            log(f"  {k}, {th} thread(s): {v['ns']:.1f} ns ({clock} time; best 200-step block {v['best_block']:.1f}), "
                f"{v['rebuilds']} rebuilds in {steps} steps, {v['pairs']} pairs")
        res["scan_threads"] = th
        res["scan"] = rows
    return res


def engine_direct(s, *, nsteps, phase, skin=None, calls=5):
    """Time the engine's own compiled ``advance`` called directly on a copy of the state of ``s``:
    phase 2 = one force evaluation (pair pass + gather + reductions), phase 0 with a huge skin =
    ``nsteps`` full steps that never stop for a rebuild. Returns seconds per call (minimum)."""
    m = s.model
    best = None
    for _ in range(calls):
        args = [int(nsteps), int(phase), s.dt, s._params, s.x.copy(), s.v.copy(), s.w.copy(), s.f.copy(),
                s.tau.copy(), s.rot.copy(), s.disp.copy(), 1.0 / m.mass, 1.0 / m.moment_of_inertia, m.mass,
                s.box.copy(), s.box_ref.copy(), 1e300 if skin is None else skin, s.pi, s.pj, s.touching.copy(),
                s.hist.copy(), s.fc.copy(), s.ti.copy(), s.tj.copy(), s.inc_start, s.inc, s.diss_total.copy(),
                s.work.copy(), s.accum.copy(), s.counters.copy(), s._rad_arg]
        t0 = _clock()
        s._advance(*args)
        t = _clock() - t0
        best = t if best is None else min(best, t)
    return best


def at_yield(s):
    """Fractions of touching contacts on the sliding / rolling / twisting yield limit."""
    c = s.model.constants
    sel = s.touching != 0
    h = s.hist[sel]
    d = s.separations(np.stack([s.pi[sel], s.pj[sel]], 1))
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    ni, nj = h[:, 0:3], h[:, 3:6]
    dn = ni - nj
    zeta = c.r0 * (dn - (dn * nrm).sum(1)[:, None] * nrm)
    xi = c.reduced_radius * (ni + nj)
    tol = 1.0 - 1e-6
    return dict(sliding=float(np.mean(np.linalg.norm(zeta, axis=1) / c.xi_slide_crit > tol)),
                rolling=float(np.mean(np.linalg.norm(xi, axis=1) / c.xi_roll_crit > tol)),
                twisting=float(np.mean(np.abs(h[:, 6]) / c.phi_twist_crit > tol)))


# ------------------------------------------------------------------------------------------------
# sub-kernel micro-benchmarks (the pieces of the JKR-DT pair kernel on the contacts of a real state)
# ------------------------------------------------------------------------------------------------
def subkernel_costs(s, *, reps=200, log=print):
    """ns per contact of each JKR-DT sub-kernel, called in a tight loop over the touching contacts of
    ``s`` (1 thread, CPU time, minimum of 5). Inputs: the stored history, the current geometry and
    rotation vectors of the next step, so the root solve and the yields see the changes of one step."""
    from granular_fw.contact.vec import rotate

    m = s.model
    p = s._params
    sel = np.flatnonzero(s.touching != 0)
    pi, pj = s.pi[sel].copy(), s.pj[sel].copy()
    hist = s.hist[sel].copy()  # history as stored at the end of a step ...
    s.run(1)                   # ... and the geometry / rotations one step later, as the next pair pass sees them
    d = s.separations(np.stack([pi, pj], 1))
    thi, thj = s.rot[pi].copy(), s.rot[pj].copy()
    jkr_root, normal_force = m.jkr_root, m.normal_force
    sliding_yield, sliding_force = m.sliding_yield, m.sliding_force
    rolling_yield, rolling_torque = m.rolling_yield, m.rolling_torque

    @njit
    def k_geom(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                d2 = d[q, 0] ** 2 + d[q, 1] ** 2 + d[q, 2] ** 2
                dd = math.sqrt(d2)
                acc += (2.0 * p.r0 - dd) + d[q, 0] / dd + d[q, 1] / dd + d[q, 2] / dd
        return acc

    @njit
    def k_root(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                dd = math.sqrt(d[q, 0] ** 2 + d[q, 1] ** 2 + d[q, 2] ** 2)
                x = jkr_root(p, 2.0 * p.r0 - dd, hist[q, 8])
                acc += normal_force(p, x)
        return acc

    @njit
    def k_rotate(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                ni = rotate((hist[q, 0], hist[q, 1], hist[q, 2]), (thi[q, 0], thi[q, 1], thi[q, 2]))
                nj = rotate((hist[q, 3], hist[q, 4], hist[q, 5]), (thj[q, 0], thj[q, 1], thj[q, 2]))
                acc += ni[0] + nj[1]
        return acc

    @njit
    def k_sliding(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                dd = math.sqrt(d[q, 0] ** 2 + d[q, 1] ** 2 + d[q, 2] ** 2)
                n = (d[q, 0] / dd, d[q, 1] / dd, d[q, 2] / dd)
                ni = (hist[q, 0], hist[q, 1], hist[q, 2])
                nj = (hist[q, 3], hist[q, 4], hist[q, 5])
                mi, mj, fired = sliding_yield(p, ni, nj, n)
                f, ti, tj = sliding_force(p, mi, mj, n, dd)
                acc += f[0] + ti[1] + tj[2]
        return acc

    @njit
    def k_rolling(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                ni = (hist[q, 0], hist[q, 1], hist[q, 2])
                nj = (hist[q, 3], hist[q, 4], hist[q, 5])
                mi, mj, fired = rolling_yield(p, ni, nj)
                t = rolling_torque(p, mi, mj)
                acc += t[0] + t[1] + t[2]
        return acc

    kernels = {"geometry (sqrt, normal)": k_geom, "jkr_root + normal_force (engine rule)": k_root,
               "rotate both pointers": k_rotate, "sliding_yield + sliding_force": k_sliding,
               "rolling_yield + rolling_torque": k_rolling}
    numba.set_num_threads(1)
    _use_cpu_clock(1)
    for k in kernels.values():
        k(1, p, d, hist, thi, thj)
    res = {name: [] for name in kernels}
    for _ in range(5):
        for name, k in kernels.items():
            t0 = _clock()
            k(reps, p, d, hist, thi, thj)
            res[name].append(_clock() - t0)
    out = {name: min(v) / (reps * len(sel)) * 1e9 for name, v in res.items()}
    for name, v in out.items():
        log(f"  sub-kernel {name}: {v:.1f} ns per contact")
    return out


def scaling_check(sizes=(1024, 65536), *, steps=1000, warmup=20, log=print):
    """Cost per particle-step at the smallest and largest size, generation order and cell-sorted, one
    process, 1 thread, CPU time, interleaved in 100-step blocks (issue 11: within 1.2x)."""
    _use_cpu_clock(1)
    sims = {}
    for n in sizes:
        agg = relaxed_aggregate(n)
        L, r0 = float(agg["L"]), float(agg["r0"])
        sims[f"N={n} generation order"] = make_sim(agg, threads=1)
        sims[f"N={n} cell-sorted"] = make_sim(agg, threads=1, order=spatial_order(agg["x"], L, 2.2 * r0))
    for sim in sims.values():
        sim.run(warmup)
    rows = interleaved(sims, steps=steps, block=100, clock="cpu")
    for k, v in rows.items():
        log(f"  {k}: {v['ns']:.1f} ns per particle-step (cpu; best 100-step block {v['best_block']:.1f}), "
            f"{v['rebuilds']} rebuilds")
    lo, hi = min(sizes), max(sizes)
    for label in ("generation order", "cell-sorted"):
        r = rows[f"N={hi} {label}"]["ns"] / rows[f"N={lo} {label}"]["ns"]
        rows[f"ratio {label}"] = r
        log(f"  ratio N={hi} / N={lo}, {label}: {r:.2f} (target <= {TARGETS['flat_in_N_vs_16384']})")
    return rows


# ------------------------------------------------------------------------------------------------
# accuracy vs cost
# ------------------------------------------------------------------------------------------------
def accuracy_vs_cost(agg, *, fractions=(0.05, 0.1, 0.2, 0.4), t_total_tc=1000.0, threads=1, log=print):
    """Ledger closure error and wall time vs dt (fractions of t_c) over the same physical time."""
    model = make_model()
    tc = model.constants.collision_time
    n = agg["x"].shape[0]
    rows = []
    for fr in fractions:
        dt = fr * tc
        steps = int(round(t_total_tc / fr))
        every = max(steps // 20, 1)
        s = make_sim(agg, threads=threads, dt=dt, every=every)
        s.run(every)  # compile (first fraction) and prime
        t0 = time.perf_counter()
        c0 = time.process_time()
        ok = True
        try:
            s.run(steps - every)
        except FloatingPointError as e:
            ok = False
            log(f"  dt = {fr} t_c: {e}")
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        led = s.observers[0]
        a = led.as_arrays()
        tot = a["total"]
        ek0 = a["kinetic_translational"][0] + a["kinetic_rotational"][0]
        row = dict(dt_over_tc=fr, dt=dt, steps=steps, wall=wall, cpu=cpu,
                   ns_per_particle_step=wall / (n * (steps - every)) * 1e9,
                   kinetic_end=float(a["kinetic_translational"][-1] + a["kinetic_rotational"][-1]),
                   dissipated_end=float(sum(a[k][-1] for k in a if k.startswith("dissipated_"))),
                   rebuilds=int(s.counters[1]),
                   channels_end={k: float(v[-1]) for k, v in a.items() if k not in ("step", "time")},
                   closure_error=led.closure_error(), drift_over_initial_kinetic=float(np.max(np.abs(tot - tot[0])) / ek0),
                   finite=ok, contacts_end=int(np.count_nonzero(s.touching)))
        rows.append(row)
        log(f"  dt = {fr:.2f} t_c: {steps} steps, wall {wall:.2f} s (cpu {cpu:.2f} s), closure error "
            f"{row['closure_error']:.2e}, |dE|/K0 {row['drift_over_initial_kinetic']:.2e}, K_end {row['kinetic_end']:.3e} J, "
            f"dissipated {row['dissipated_end']:.3e} J, {row['contacts_end']} contacts")
    return rows


# ------------------------------------------------------------------------------------------------
# LAMMPS
# ------------------------------------------------------------------------------------------------
def bench_lammps(agg, *, steps, warmup, nranks, newton="off", skin=None, log=print):
    """LAMMPS on the same aggregate; ``skin`` [m] defaults to the engine's (Simulation's default)."""
    import lammps_jkr

    model = make_model()
    if skin is None:
        skin = make_sim(agg, threads=None, observers=False).skin
    out = lammps_jkr.run_lammps(agg, model=model, steps=steps, warmup=warmup, dt=model.default_dt(), skin=skin,
                                dLdt=2.0 * BOUNDARY_SPEED, nranks=nranks, newton=newton)
    return out


def lammps_available():
    import lammps_jkr

    lmp, mpirun = lammps_jkr.executables()
    return lmp is not None, mpirun is not None


# ------------------------------------------------------------------------------------------------
# reporting
# ------------------------------------------------------------------------------------------------
def machine_info():
    info = dict(platform=platform.platform(), python=platform.python_version(), numba=numba.__version__,
                numpy=np.__version__, threading_layer=None, cpu=None, cores=os.cpu_count(),
                loadavg=os.getloadavg())
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        info["threading_layer"] = numba.threading_layer()
    except ValueError:
        info["threading_layer"] = numba.config.THREADING_LAYER
    try:
        import granular_fw

        info["granular_fw"] = granular_fw.__version__
        info["engine_path"] = os.path.dirname(os.path.abspath(granular_fw.__file__))
        info["git"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True,
                                     text=True).stdout.strip()
        info["git_dirty_engine"] = bool(subprocess.run(
            ["git", "status", "--porcelain", "granular_fw"], cwd=HERE, capture_output=True, text=True).stdout.strip())
    except Exception:  # noqa: BLE001
        pass
    return info


def fmt(v, spec=".0f"):
    return "-" if v is None else format(v, spec)


def table(results, threads, ranks):
    cpu = 1 in threads and 1 in ranks
    cols = ["N", "contacts/p", "rebuilds", "made/broken"] + [f"ours {t}T" for t in threads] \
        + [f"LAMMPS {r}R" for r in ranks] + [f"ours{t}T/LMP{r}R" for t in threads for r in ranks if t == r or len(ranks) == 1] \
        + (["ours 1T cpu", "LMP 1R cpu", "ratio cpu"] if cpu else [])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for n, r in sorted(results.items()):
        ours = {t: r["ours"].get(t) for t in threads}
        lmp = {k: r.get("lammps", {}).get(k) for k in ranks}
        first = next((o for o in ours.values() if o), None)
        row = [str(n),
               fmt(first and 2 * first["contacts_end"] / n, ".2f"),
               fmt(first and first["rebuilds"], "d"),
               f"{first['contacts_made']}/{first['contacts_broken']}" if first else "-"]
        row += [fmt(o and o["ns_per_particle_step"]) for o in ours.values()]
        row += [fmt(l and l["ns_per_particle_step"]) for l in lmp.values()]
        for t in threads:
            for k in ranks:
                if t == k or len(ranks) == 1:
                    o, l = ours.get(t), lmp.get(k)
                    row.append(fmt(o and l and o["ns_per_particle_step"] / l["ns_per_particle_step"], ".2f"))
        if cpu:
            o, l = ours.get(1), lmp.get(1)
            oc = o and o.get("cpu_ns_per_particle_step")
            lc = l and l.get("cpu_ns_per_particle_step")
            row += [fmt(oc), fmt(lc), fmt(oc and lc and oc / lc, ".2f")]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def verdict(results, threads):
    """The issue-11 targets that this run can judge."""
    out = []
    r16 = results.get(16384)
    target = TARGETS["ours_over_lammps_N16384"]
    if r16:
        for t in threads:
            o, l = r16["ours"].get(t), r16.get("lammps", {}).get(t)
            if o and l:
                ratio = o["ns_per_particle_step"] / l["ns_per_particle_step"]
                out.append(f"N=16384, {t} thread(s) / {t} rank(s): ours / LAMMPS = {ratio:.2f}, target <= {target}: "
                           f"{'MET' if ratio <= target else f'missed by {ratio / target:.2f}x'}")
        flat = TARGETS["flat_in_N_vs_16384"]
        for n in (1024, 65536):
            for t in threads:
                a, b = results.get(n, {}).get("ours", {}).get(t), r16["ours"].get(t)
                if a and b:
                    ratio = a["ns_per_particle_step"] / b["ns_per_particle_step"]
                    out.append(f"cost per particle-step N={n} / N=16384, {t} thread(s): {ratio:.2f} (target <= {flat}: "
                               f"{'MET' if ratio <= flat else 'missed'})")
    for n, r in sorted(results.items()):
        for t, lb in r.get("lower_bound", {}).items():
            ratio = lb["engine_over_lower_bound"]
            out.append(f"N={n}, {t} thread(s): engine / lower-bound kernel = {ratio:.2f} (target <= "
                       f"{TARGETS['over_lower_bound']}: {'MET' if ratio <= TARGETS['over_lower_bound'] else 'missed'})")
    return out


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items() if not str(k).startswith("_")}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return o


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 16384, 65536])
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per configuration")
    ap.add_argument("--warmup", type=int, default=20, help="untimed steps first (compile, prime)")
    ap.add_argument("--repeats", type=int, default=1, help="repeat each timing, keep the fastest (noisy shared box)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--lammps", action="store_true", help="also run LAMMPS on the same aggregates")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2], help="LAMMPS MPI ranks")
    ap.add_argument("--newton", default="off", choices=["on", "off"], help="LAMMPS newton setting")
    ap.add_argument("--lammps-skin", type=float, default=None,
                    help="LAMMPS neighbour skin [r0] (default: the engine's, Simulation's default)")
    ap.add_argument("--lower-bound", action="store_true",
                    help="also run the fixed-contact-list lower-bound kernel (lower_bound_kernel.py) beside the engine")
    ap.add_argument("--quick", action="store_true", help="smoke test: N = 1024, 4096, 300 steps")
    ap.add_argument("--profile", type=int, nargs="*", default=None, metavar="N",
                    help="profile the step at these sizes (default 16384) instead of the table")
    ap.add_argument("--no-scans", action="store_true", help="profile without the effects / ordering scans")
    ap.add_argument("--accuracy", action="store_true", help="ledger closure and wall time vs dt at N=1024")
    ap.add_argument("--scaling", action="store_true",
                    help="N=65536 vs N=1024 cost, generation order vs cell-sorted (1 thread, CPU time, interleaved)")
    ap.add_argument("--accuracy-time", type=float, default=1000.0, help="physical time of each accuracy run [t_c]")
    ap.add_argument("--omp-wait", choices=["default", "passive", "active"], default="default",
                    help="set OMP_WAIT_POLICY before numba starts its OpenMP threads (passive: no spinning "
                         "at barriers; much faster with 2 threads on a shared machine)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/<date>.json)")
    ap.add_argument("--no-json", action="store_true")
    ap.add_argument("--polydisperse", action="store_true",
                    help="also time the polydisperse kernel on the same scene (radii r0 (1 + 1e-9 u))")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes = [1024, 4096]
        args.steps = min(args.steps, 300)
    if args.omp_wait != "default":
        os.environ["OMP_WAIT_POLICY"] = args.omp_wait.upper()  # read when the OpenMP runtime starts
    info = machine_info()
    info["OMP_WAIT_POLICY"] = os.environ.get("OMP_WAIT_POLICY")
    print(f"# granular_fw engine benchmark  ({info.get('cpu')}, {info['cores']} cores, numba {info['numba']}, "
          f"threading layer {info['threading_layer']}, load average {info['loadavg'][0]:.2f})")
    model = make_model()
    import granular_fw as gf

    skin_r0 = gf.Simulation(np.zeros((1, 3)), model=model).skin / model.radius
    lammps_skin = None if args.lammps_skin is None else args.lammps_skin * model.radius
    print(f"# ice r0 = {model.radius:g} m, dt = {model.default_dt():.4g} s (0.1 t_c), phi = 0.1, v_thermal = "
          f"{V_THERMAL} m/s, box stretch dL/dt = {2 * BOUNDARY_SPEED} m/s along x, skin {skin_r0:g} r0 (LAMMPS "
          f"{skin_r0 if args.lammps_skin is None else args.lammps_skin:g} r0), observers every {OBS_EVERY}")
    record = dict(date=datetime.datetime.now().isoformat(timespec="seconds"), argv=sys.argv, machine=info,
                  targets=TARGETS,
                  settings=dict(steps=args.steps, warmup=args.warmup, threads=args.threads, ranks=args.ranks,
                                v_thermal=V_THERMAL, boundary_speed=BOUNDARY_SPEED, obs_every=OBS_EVERY,
                                dt=model.default_dt(), newton=args.newton, skin_r0=skin_r0,
                                lammps_skin_r0=skin_r0 if args.lammps_skin is None else args.lammps_skin))
    if args.scaling:
        print("# scaling: smallest vs largest size, 1 thread, CPU time, interleaved")
        record["scaling"] = scaling_check((min(args.sizes), max(args.sizes)), steps=min(args.steps, 1000),
                                          warmup=args.warmup)
    elif args.accuracy:
        agg = relaxed_aggregate(1024)
        print("# accuracy vs cost, N = 1024, 1 thread, same physical time for every dt")
        record["accuracy"] = accuracy_vs_cost(agg, t_total_tc=args.accuracy_time)
    elif args.profile is not None:
        record["profile"] = {}
        for n in (args.profile or [16384]):
            agg = relaxed_aggregate(n)
            print(f"# profile N = {n}")
            record["profile"][n] = profile(agg, threads=tuple(args.threads), steps=min(args.steps, 1000),
                                           warmup=args.warmup, effects_scan=not args.no_scans,
                                           sort_scan=not args.no_scans)
    else:
        have_lmp, have_mpi = lammps_available() if args.lammps else (False, False)
        if args.lammps and not have_lmp:
            print("# LAMMPS: no lmp executable (pip install lammps mpich into the venv); skipped")
        ranks = [r for r in args.ranks if r == 1 or have_mpi] if have_lmp else []
        if have_lmp and len(ranks) < len(args.ranks):
            print("# LAMMPS: no mpirun; only serial runs")
        results = {}
        for n in args.sizes:
            agg = relaxed_aggregate(n)
            r = dict(N=n, L=float(agg["L"]), homogeneity=float(agg["homogeneity"]), contacts_initial=len(agg["pairs"]),
                     locality=locality(agg), ours={}, lammps={})
            finals = {}
            for t in args.threads:
                reps = [bench_ours(agg, threads=t, steps=args.steps, warmup=args.warmup) for _ in range(args.repeats)]
                o = min(reps, key=lambda q: q["ns_per_particle_step"])
                o["repeats_ns"] = [q["ns_per_particle_step"] for q in reps]
                finals[t] = o["_final_x"]
                r["ours"][t] = o
                print(f"  ours    N={n:6d} threads={t}: {o['ns_per_particle_step']:7.1f} ns/particle-step "
                      f"(best {OBS_EVERY}-step block {o['best_segment_ns']:.1f}), wall {o['wall']:.2f} s, "
                      f"{o['rebuilds']} rebuilds, contacts {o['contacts_start']} -> {o['contacts_end']} "
                      f"(+{o['contacts_made']} / -{o['contacts_broken']}), ledger closure {o['ledger_closure']:.1e}",
                      flush=True)
            if args.polydisperse:
                r["ours_polydisperse"] = {}
                for t in args.threads:
                    reps = [bench_ours(agg, threads=t, steps=args.steps, warmup=args.warmup, polydisperse=True)
                            for _ in range(args.repeats)]
                    o = min(reps, key=lambda q: q["ns_per_particle_step"])
                    o.pop("_final_x", None)
                    r["ours_polydisperse"][t] = o
                    print(f"  ours polydisperse N={n:6d} threads={t}: {o['ns_per_particle_step']:7.1f} ns/particle-step "
                          f"({o['ns_per_particle_step'] / r['ours'][t]['ns_per_particle_step']:.2f}x monodisperse), "
                          f"ledger closure {o['ledger_closure']:.1e}", flush=True)
            ts = list(finals)
            if len(ts) > 1:
                r["bitwise_identical_across_threads"] = all(np.array_equal(finals[ts[0]], finals[t]) for t in ts[1:])
            for k in ranks:
                try:
                    reps = [bench_lammps(agg, steps=args.steps, warmup=args.warmup, nranks=k, newton=args.newton,
                                         skin=lammps_skin) for _ in range(args.repeats)]
                    l = min(reps, key=lambda q: q["ns_per_particle_step"])
                    l["repeats_ns"] = [q["ns_per_particle_step"] for q in reps]
                except Exception as e:  # noqa: BLE001
                    print(f"  LAMMPS  N={n:6d} ranks={k}: FAILED {e}")
                    r["lammps"][k] = None
                    continue
                r["lammps"][k] = l
                print(f"  LAMMPS  N={n:6d} ranks={k}:   {l['ns_per_particle_step']:7.1f} ns/particle-step, loop "
                      f"{l['loop_time']:.2f} s, {l['neighbor_builds']} neighbour builds, neighbours/atom "
                      f"{l['neighs_per_atom']}, contacts {l.get('contacts_start')} -> {l.get('contacts_end')}, "
                      f"Pair {l['pair_percent']}% Neigh {l['neigh_percent']}%", flush=True)
            if args.lower_bound:
                import lower_bound_kernel

                r["lower_bound"] = {t: lower_bound_kernel.compare(n, threads=t, steps=args.steps, warmup=args.warmup)
                                    for t in args.threads}
            results[n] = r
        print()
        print(table(results, args.threads, ranks))
        print()
        for line in verdict(results, args.threads):
            print("# " + line)
        record["results"] = results
        record["verdict"] = verdict(results, args.threads)
    if not args.no_json:
        os.makedirs(RESULTS_DIR, exist_ok=True)
        stamp = datetime.datetime.now().strftime("%Y-%m-%dT%H%M%S")
        kind = ("scaling" if args.scaling else "accuracy" if args.accuracy else "profile" if args.profile is not None
                else "quick" if args.quick else "bench")
        path = args.out or os.path.join(RESULTS_DIR, f"{stamp}_{kind}.json")
        with open(path, "w") as fh:
            json.dump(_clean(record), fh, indent=1)
        print(f"# wrote {os.path.relpath(path)}")
    return record


if __name__ == "__main__":
    main()
