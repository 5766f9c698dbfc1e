"""Engine benchmark: full JKR-DT steps on relaxed random aggregates at phi = 0.1, against LAMMPS.

    cd /work/main
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --sizes 1024 4096 16384 65536 --steps 2000 \
        --threads 1 2 --lammps                       # the table of docs/performance.md
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --quick             # smoke test (N = 1024, 4096)
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --profile 16384     # where the time goes
    PYTHONPATH=. .venv/bin/python benchmarks/bench_engine.py --accuracy          # ledger closure vs dt

What one "step" is here (ours): velocity Verlet with all five effects (normal, damping, sliding, rolling,
twisting), EnergyLedger and VirialStress attached (so the ledger and the virial are compiled in and
evaluated every step), a MovingPeriodic box stretched slowly along x (image velocities, wrap remaps),
neighbour-list rebuilds when the skin is used up, and contacts made and broken (small random velocities and
spins). Compile time is excluded: every configuration runs ``--warmup`` steps first, then ``--steps`` timed
steps. ns per particle-step = wall / (N * steps).

LAMMPS (``--lammps``): the same aggregate, velocities, spins, dt, skin and box stretch, run with
``pair_style granular`` (see ``lammps_jkr.py``), serial and on 2 MPI ranks (``--ranks``), warm-up run
then timed run; its "Loop time" is used.

Aggregates: random tree growth with the periodic minimum image, then relaxed with the engine (damping
0.1, seeded contacts), cached in ``benchmarks/.cache/`` (ignored by git through its own ``.gitignore``).
Results go to ``benchmarks/results/<date>.json``.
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
import time
import types

import numba
import numpy as np
from numba import njit, prange

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
CACHE_DIR = os.path.join(HERE, ".cache")
RESULTS_DIR = os.path.join(HERE, "results")
CACHE_VERSION = 3

TARGETS = {"ns_1thread_N16384": 120.0, "ns_2threads_N16384": 65.0, "ratio_65536_vs_1024": 1.3}
REFERENCE = {"lammps_serial_N16384": 430.0, "lammps_2ranks_N16384": 230.0,
             "numba_lower_bound_1thread": 110.0, "numba_lower_bound_2threads": 55.0}

BOUNDARY_SPEED = 0.05   # [m/s] each x face moves outward: dL/dt = 2 v_b (LAMMPS: fix deform x vel 2 v_b remap v)
V_THERMAL = 0.5         # [m/s] std of each velocity component; spins with I w^2 = m v^2
PULL_FRACTION = 0.02    # this fraction of the contacts is pulled apart ...
V_PULL = 5.0            # [m/s] ... each monomer at this speed along the contact normal (breaks, then new contacts)
OBS_EVERY = 500         # observer cadence [steps] in the timed runs


# ------------------------------------------------------------------------------------------------
# numba #9769 workaround
#
# granular_fw/engine/builder.py (advance) re-allocates part_d / part_v with np.zeros inside
# ``if need:`` after a neighbour rebuild. Under @njit(parallel=True) numba 0.68 drops a re-assignment of
# an np.zeros result made inside a branch (numba issue #9769, open): the arrays keep the size they had on
# entry (1 row when the call primes an empty list), and the pair pass and the chunk reset then write
# past their end (heap corruption: "corrupted size vs. prev_size" / abort at exit, garbage in the
# ledger and the virial). Routing builder's np.zeros through a plain @njit helper keeps numba from
# turning it into a parfor and restores the intended semantics; the values computed are identical.
# ------------------------------------------------------------------------------------------------
@njit
def _zeros(shape, dtype=np.float64):
    a = np.empty(shape, dtype)
    a.fill(0)
    return a


WORKAROUND = {"applied": False, "reason": ""}


def engine_has_9769_pattern() -> bool:
    import inspect

    from granular_fw.engine import builder

    src = inspect.getsource(builder)
    if "if need:" not in src:
        return False
    return "part_d = np.zeros((max(nch, 1), ND))" in src.split("if need:", 1)[1]


def apply_workaround(enable: bool = True):
    from granular_fw.engine import builder

    if not enable:
        WORKAROUND.update(applied=False, reason="disabled by --no-workaround")
        return
    if not engine_has_9769_pattern():
        WORKAROUND.update(applied=False, reason="engine no longer re-allocates with np.zeros in a branch")
        return
    if isinstance(builder.np, types.ModuleType) and builder.np.__name__ == "np_9769_shim":
        return
    shim = types.ModuleType("np_9769_shim")
    for k in dir(np):
        if not k.startswith("__"):
            setattr(shim, k, getattr(np, k))
    shim.zeros = _zeros
    builder.np = shim
    WORKAROUND.update(applied=True, reason="numba #9769: np.zeros re-assigned in a branch under parallel=True "
                                          "keeps the old shape; builder's np.zeros routed through @njit helper")


# ------------------------------------------------------------------------------------------------
# aggregates
# ------------------------------------------------------------------------------------------------
def box_edge(n: int, r0: float, phi: float) -> float:
    """L = (N (4/3) pi r0^3 / phi)^(1/3)."""
    return (n * 4.0 / 3.0 * math.pi * r0**3 / phi) ** (1.0 / 3.0)


@njit(cache=True)
def _grow_tree(n, L, r0, max_degree, max_fail, seed, r_loc, k_start):
    np.random.seed(seed)
    d0 = 2.0 * r0
    nc = max(int(L / d0), 3)
    cs = L / nc
    head = -np.ones(nc * nc * nc, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    x = np.zeros((n, 3))
    deg = np.zeros(n, dtype=np.int64)
    fails = np.zeros(n, dtype=np.int64)
    active = np.empty(n, dtype=np.int64)   # monomers that may still get a child
    nact = 0
    pairs = np.empty((n - 1, 2), dtype=np.int64)
    # first monomer at a random point
    for a in range(3):
        x[0, a] = (np.random.random() - 0.5) * L
    c0 = int((x[0, 0] + 0.5 * L) / cs) % nc
    c1 = int((x[0, 1] + 0.5 * L) / cs) % nc
    c2 = int((x[0, 2] + 0.5 * L) / cs) % nc
    head[c0 + nc * (c1 + nc * c2)] = 0
    active[0] = 0
    nact = 1
    m = 1
    tol2 = (d0 * (1.0 - 1e-9)) ** 2
    rl2 = r_loc * r_loc
    span = int(math.ceil(r_loc / cs))
    kmax = k_start
    attempts = 0
    while m < n:
        attempts += 1
        if nact == 0:
            # every site is saturated at this local density: allow one more neighbour, reactivate
            kmax += 1
            if kmax > 60:
                return x[:m], pairs[: m - 1], attempts, kmax
            for i in range(m):
                fails[i] = 0
                if deg[i] < max_degree:
                    active[nact] = i
                    nact += 1
            continue
        s = np.random.randint(nact)
        p = active[s]
        # random direction
        z = 2.0 * np.random.random() - 1.0
        ph = 2.0 * math.pi * np.random.random()
        rr = math.sqrt(1.0 - z * z)
        y = np.empty(3)
        y[0] = x[p, 0] + d0 * rr * math.cos(ph)
        y[1] = x[p, 1] + d0 * rr * math.sin(ph)
        y[2] = x[p, 2] + d0 * z
        for a in range(3):
            y[a] -= L * math.floor(y[a] / L + 0.5)
        cc0 = int((y[0] + 0.5 * L) / cs) % nc
        cc1 = int((y[1] + 0.5 * L) / cs) % nc
        cc2 = int((y[2] + 0.5 * L) / cs) % nc
        ok = True
        cnt = 0
        for o2 in range(-span, span + 1):
            if not ok:
                break
            for o1 in range(-span, span + 1):
                if not ok:
                    break
                for o0 in range(-span, span + 1):
                    key = ((cc0 + o0) % nc) + nc * (((cc1 + o1) % nc) + nc * ((cc2 + o2) % nc))
                    j = head[key]
                    while j >= 0:
                        if j != p:
                            r2 = 0.0
                            for a in range(3):
                                d = y[a] - x[j, a]
                                d -= L * math.floor(d / L + 0.5)
                                r2 += d * d
                            if r2 < tol2:
                                ok = False
                                break
                            if r2 < rl2:
                                cnt += 1
                                if cnt > kmax:
                                    ok = False
                                    break
                        j = nxt[j]
                    if not ok:
                        break
        if not ok:
            fails[p] += 1
            if fails[p] >= max_fail:
                nact -= 1
                active[s] = active[nact]
            continue
        for a in range(3):
            x[m, a] = y[a]
        key = cc0 + nc * (cc1 + nc * cc2)
        nxt[m] = head[key]
        head[key] = m
        pairs[m - 1, 0] = p
        pairs[m - 1, 1] = m
        deg[p] += 1
        deg[m] = 1
        if deg[p] >= max_degree:
            nact -= 1
            active[s] = active[nact]
        active[nact] = m
        nact += 1
        m += 1
    return x, pairs, attempts, kmax


def grow_tree(n: int, r0: float = 0.1e-6, phi: float = 0.1, max_degree: int = 3, seed: int = 1,
              r_loc: float = 5.0, k_start: int = 4, max_fail: int = 20):
    """(positions (n, 3) [m], contact pairs (n-1, 2), box edge L [m])."""
    L = box_edge(n, r0, phi)
    x, pairs, _, _ = _grow_tree(n, L, r0, max_degree, max_fail, seed, r_loc * r0, k_start)
    if x.shape[0] < n:
        raise RuntimeError(f"tree growth stalled at {x.shape[0]} of {n} monomers")
    return x.copy(), pairs.copy(), L


def homogeneity(x, L, cells=4):
    """Relative std of monomer counts in cells^3 sub-cubes, divided by the Poisson value 1/sqrt(mean)."""
    idx = np.floor((x / L + 0.5) * cells).astype(int) % cells
    counts = np.bincount(idx[:, 0] + cells * (idx[:, 1] + cells * idx[:, 2]), minlength=cells**3)
    mean = counts.mean()
    return float(counts.std() / mean * math.sqrt(mean))




def _ensure_cache_dir():
    os.makedirs(CACHE_DIR, exist_ok=True)
    gi = os.path.join(CACHE_DIR, ".gitignore")
    if not os.path.exists(gi):
        with open(gi, "w") as fh:
            fh.write("# generated benchmark aggregates: never committed\n*\n")


def relaxed_aggregate(n: int, *, phi: float = 0.1, seed: int = 1, relax_steps: int = 3000,
                      damping: float = 0.1, v_thermal: float = V_THERMAL, pull_fraction: float = PULL_FRACTION,
                      v_pull: float = V_PULL, verbose=True, use_cache=True):
    """A relaxed tree aggregate with small random velocities and spins (dict of arrays, SI).

    Tree growth (``grow_tree``), then ``relax_steps`` engine steps with JKRDominikTielens(ice,
    damping_coefficient=``damping``) from the seeded tree contacts in a fixed periodic box, so every
    contact sits near the JKR equilibrium overlap. Then velocities ~ N(0, v_thermal) per component (net
    momentum removed), plus, for a fraction ``pull_fraction`` of the contacts, +-``v_pull`` along the
    contact normal on its two monomers (those contacts break, the monomers fly and make new contacts;
    random kicks of 5-10 m/s only make monomers roll), and spins with I w^2 = m v^2 are drawn. Keys: x, v, w, pairs (touching pairs after
    relaxation), L, r0, phi, seed, relax_steps, t_grow, t_relax, homogeneity.
    """
    import granular_fw as gf

    _ensure_cache_dir()
    path = os.path.join(CACHE_DIR, f"tree_N{n}_phi{phi:g}_s{seed}_r{relax_steps}_v{v_thermal:g}_p{pull_fraction:g}x"
                                   f"{v_pull:g}_c{CACHE_VERSION}.npz")
    relaxed = os.path.join(CACHE_DIR, f"relaxed_N{n}_phi{phi:g}_s{seed}_r{relax_steps}_d{damping:g}_c{CACHE_VERSION}.npz")
    if use_cache and os.path.exists(path):
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=damping)
    r0 = model.radius
    if use_cache and os.path.exists(relaxed):
        with np.load(relaxed) as f:
            xr, touching, L, t_grow, t_relax = f["x"], f["pairs"], float(f["L"]), float(f["t_grow"]), float(f["t_relax"])
    else:
        t0 = time.perf_counter()
        x, pairs, L = grow_tree(n, r0, phi, seed=seed)
        t_grow = time.perf_counter() - t0
        t0 = time.perf_counter()
        sim = gf.Simulation(x, model=model, boundary=gf.Periodic((L, L, L)), contacts=pairs)
        sim.run(relax_steps)
        t_relax = time.perf_counter() - t0
        xr, touching = sim.x.copy(), sim.contacts()
        np.savez(relaxed[:-4] + ".tmp.npz", x=xr, pairs=touching, L=L, t_grow=t_grow, t_relax=t_relax)
        os.replace(relaxed[:-4] + ".tmp.npz", relaxed)
    rng = np.random.default_rng(seed + 1000)
    v = rng.normal(0.0, v_thermal, size=(n, 3))
    # pull a few contacts apart (monomers used once): they break, fly and make new contacts
    used = np.zeros(n, dtype=bool)
    pulled = []
    for q in np.flatnonzero(rng.random(len(touching)) < pull_fraction):
        i, j = touching[q]
        if not (used[i] or used[j]):
            used[i] = used[j] = True
            pulled.append((i, j))
    if pulled:
        pp = np.array(pulled)
        d = xr[pp[:, 0]] - xr[pp[:, 1]]
        d -= L * np.floor(d / L + 0.5)
        d /= np.linalg.norm(d, axis=1)[:, None]
        v[pp[:, 0]] += v_pull * d
        v[pp[:, 1]] -= v_pull * d
    v -= v.mean(axis=0)
    w_sigma = v_thermal * math.sqrt(model.mass / model.moment_of_inertia)
    w = rng.normal(0.0, w_sigma, size=(n, 3))
    out = dict(x=xr, v=v, w=w, pairs=touching, L=np.float64(L), r0=np.float64(r0),
               phi=np.float64(phi), seed=np.int64(seed), relax_steps=np.int64(relax_steps),
               t_grow=np.float64(t_grow), t_relax=np.float64(t_relax), pulled=np.int64(len(pulled)),
               homogeneity=np.float64(homogeneity(xr, L)))
    if verbose:
        print(f"  aggregate N={n}: L = {L / r0:.2f} r0, grown in {t_grow:.2f} s, relaxed {relax_steps} steps in "
              f"{t_relax:.1f} s (incl. compile), {len(touching)} contacts ({2 * len(touching) / n:.2f} per particle), "
              f"homogeneity {out['homogeneity']:.2f} (1 = Poisson)", flush=True)
    tmp = path[:-4] + ".tmp.npz"
    np.savez(tmp, **out)
    os.replace(tmp, path)
    return out


# ------------------------------------------------------------------------------------------------
# our engine
# ------------------------------------------------------------------------------------------------
def make_model(damping=0.01):
    import granular_fw as gf

    return gf.JKRDominikTielens(material="ice", damping_coefficient=damping)


def make_sim(agg, *, threads, observers=True, effects=None, dt=None, every=OBS_EVERY, order=None,
             boundary_speed=BOUNDARY_SPEED, model=None, skin=None, seed_contacts=True):
    """The benchmark scene: MovingPeriodic box (x faces at +-v_b), all effects, ledger + virial.

    The relaxed contacts are seeded (``contacts=``): a contact that the engine creates itself in its first
    force evaluation gets previous overlap 0, i.e. a damping rate delta/dt on the first step (a spurious
    dissipation ~ c delta0^2 / dt per contact, 1.2e-14 J at N = 1024 and dt = 0.1 t_c; see
    docs/performance.md). ``seed_contacts=False`` shows it."""
    import granular_fw as gf
    from granular_fw.observe.ledger import EnergyLedger
    from granular_fw.observe.virial import VirialStress

    model = model or make_model()
    L = float(agg["L"])
    x, v, w = agg["x"], agg["v"], agg["w"]
    pairs = agg["pairs"] if seed_contacts else None
    if order is not None:
        x, v, w = x[order], v[order], w[order]
        if pairs is not None:
            inv = np.empty_like(order)
            inv[order] = np.arange(order.shape[0])
            pairs = inv[pairs]
    obs = [EnergyLedger(every=every), VirialStress(every=every)] if observers else []
    return gf.Simulation(x, velocities=v, spins=w, model=model,
                         boundary=gf.MovingPeriodic((L, L, L), boundary_speed=boundary_speed, axis=0),
                         observers=obs, effects=effects, dt=dt, threads=threads, skin=skin, contacts=pairs)


def contact_set(sim):
    c = sim.contacts()
    return set(map(tuple, c.tolist()))


def bench_ours(agg, *, threads, steps, warmup, observers=True, effects=None, order=None, segments=True, skin=None):
    sim = make_sim(agg, threads=threads, observers=observers, effects=effects, order=order, skin=skin)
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
# profile: the parts of one step, timed by calling compiled copies of the engine's loops
# ------------------------------------------------------------------------------------------------
def _profile_kernels(pair, first_half, second_half, wrap, nd, virial, ledger, chunk):
    from granular_fw.engine.neighbor import minimum_image

    VIRIAL = bool(virial)
    LEDGER = bool(ledger)
    ND = max(nd, 1)
    CHUNK = chunk

    @njit(parallel=True)
    def pair_pass(reps, p, x, v, rot, box, pi, pj, touching, hist, fc, ti, tj, dt):
        npair = pi.shape[0]
        nch = (npair + CHUNK - 1) // CHUNK
        part_d = np.empty((max(nch, 1), ND))
        part_v = np.empty((max(nch, 1), 12))
        part_d[:] = 0.0
        part_v[:] = 0.0
        for r in range(reps):
            for c in prange(nch):
                for k in range(c * CHUNK, min(npair, (c + 1) * CHUNK)):
                    i = pi[k]
                    j = pj[k]
                    dx, m0 = minimum_image(x[i, 0] - x[j, 0], box[0], box[3])
                    dy, m1 = minimum_image(x[i, 1] - x[j, 1], box[1], box[4])
                    dz, m2 = minimum_image(x[i, 2] - x[j, 2], box[2], box[5])
                    dvx = v[i, 0] - v[j, 0] - m0 * box[6]
                    dvy = v[i, 1] - v[j, 1] - m1 * box[7]
                    dvz = v[i, 2] - v[j, 2] - m2 * box[8]
                    t = pair(p, k, touching[k], hist, dx, dy, dz, dvx, dvy, dvz,
                             rot[i, 0], rot[i, 1], rot[i, 2], rot[j, 0], rot[j, 1], rot[j, 2],
                             dt, fc, ti, tj, part_d, c)
                    touching[k] = t
                    if t != 0:
                        if VIRIAL:
                            part_v[c, 0] += dx * fc[k, 0]
                            part_v[c, 1] += dx * fc[k, 1]
                            part_v[c, 2] += dx * fc[k, 2]
                            part_v[c, 3] += dy * fc[k, 0]
                            part_v[c, 4] += dy * fc[k, 1]
                            part_v[c, 5] += dy * fc[k, 2]
                            part_v[c, 6] += dz * fc[k, 0]
                            part_v[c, 7] += dz * fc[k, 1]
                            part_v[c, 8] += dz * fc[k, 2]
                        if LEDGER:
                            part_v[c, 9] += m0 * fc[k, 0]
                            part_v[c, 10] += m1 * fc[k, 1]
                            part_v[c, 11] += m2 * fc[k, 2]
        return part_d.sum() + part_v.sum()

    @njit(parallel=True)
    def geometry_pass(reps, x, box, pi, pj, out):
        # the pair loop's memory traffic and minimum image only (no contact law)
        npair = pi.shape[0]
        nch = (npair + CHUNK - 1) // CHUNK
        for r in range(reps):
            for c in prange(nch):
                for k in range(c * CHUNK, min(npair, (c + 1) * CHUNK)):
                    i = pi[k]
                    j = pj[k]
                    dx, m0 = minimum_image(x[i, 0] - x[j, 0], box[0], box[3])
                    dy, m1 = minimum_image(x[i, 1] - x[j, 1], box[1], box[4])
                    dz, m2 = minimum_image(x[i, 2] - x[j, 2], box[2], box[5])
                    out[k, 0] = dx
                    out[k, 1] = dy
                    out[k, 2] = dz

    @njit(parallel=True)
    def gather_pass(reps, n, inc_start, inc, touching, fc, ti, tj, f, tau):
        for r in range(reps):
            for i in prange(n):
                fx = 0.0
                fy = 0.0
                fz = 0.0
                tx = 0.0
                ty = 0.0
                tz = 0.0
                for e in range(inc_start[i], inc_start[i + 1]):
                    code = inc[e]
                    k = code >> 1
                    if touching[k] != 0:
                        if code & 1 == 0:
                            fx += fc[k, 0]
                            fy += fc[k, 1]
                            fz += fc[k, 2]
                            tx += ti[k, 0]
                            ty += ti[k, 1]
                            tz += ti[k, 2]
                        else:
                            fx -= fc[k, 0]
                            fy -= fc[k, 1]
                            fz -= fc[k, 2]
                            tx += tj[k, 0]
                            ty += tj[k, 1]
                            tz += tj[k, 2]
                f[i, 0] = fx
                f[i, 1] = fy
                f[i, 2] = fz
                tau[i, 0] = tx
                tau[i, 1] = ty
                tau[i, 2] = tz

    @njit(parallel=True)
    def integrate_pass(reps, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt, box):
        n = x.shape[0]
        npc = (n + CHUNK - 1) // CHUNK
        part_n = np.zeros((npc, 10))
        for r in range(reps):
            for c in prange(npc):
                dk = 0.0
                dmax = 0.0
                for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
                    first_half(i, x, v, w, f, tau, rot, disp, inv_m, inv_I, 0.0)
                    dk += wrap(i, x, v, box)
                    d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
                    if d2 > dmax:
                        dmax = d2
                part_n[c, 0] = dk
                part_n[c, 1] = dmax
            for c in prange(npc):
                k00 = 0.0
                k01 = 0.0
                for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
                    second_half(i, v, w, f, tau, inv_m, inv_I, 0.0)
                    k00 += v[i, 0] * v[i, 0]
                    k01 += v[i, 0] * v[i, 1]
                part_n[c, 2] = k00
                part_n[c, 3] = k01
        return part_n.sum()

    return pair_pass, geometry_pass, gather_pass, integrate_pass


@njit
def _root_iterations(inv_delta0, delta, x_prev):
    """Newton iterations of jkr_dt.jkr_root from the stored root (same stopping rule)."""
    X_BREAK = 6.0 ** (-1.0 / 3.0)
    out = np.zeros(delta.shape[0], dtype=np.int64)
    for q in range(delta.shape[0]):
        t = delta[q] * inv_delta0
        x = x_prev[q]
        if x <= X_BREAK * 1.0001:
            x = 1.0 + max(t, 0.0)
        it = 0
        for _ in range(100):
            it += 1
            x2 = x * x
            g = 3.0 * x2 * x2 - 2.0 * x - t
            gp = 12.0 * x2 * x - 2.0
            step = g / gp
            x -= step
            if abs(step) <= 1e-15 * x:
                break
        out[q] = it
    return out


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


@njit
def _jkr_root_early_exit(p, delta, x):
    """jkr_dt.jkr_root with the stopping rule |step| <= 1e-8 x: Newton converges quadratically (error
    after a step ~ 2 step^2), so that step already leaves ~1e-16; the engine's rule |step| <= 1e-15 x
    needs one more iteration to confirm, and never stops where round-off keeps |step| above 1e-15 x."""
    X_BREAK = 6.0 ** (-1.0 / 3.0)
    t = delta * p.inv_delta0
    if x <= X_BREAK * 1.0001:
        x = 1.0 + max(t, 0.0)
    for _ in range(100):
        x2 = x * x
        g = 3.0 * x2 * x2 - 2.0 * x - t
        gp = 12.0 * x2 * x - 2.0
        step = g / gp
        x -= step
        if abs(step) <= 1e-8 * x:
            break
    return max(x, X_BREAK)


def _variant_models():
    """What-if contact-law variants (subclasses: no engine file is touched)."""
    import attrs

    import granular_fw as gf

    @attrs.frozen(kw_only=True)
    class EarlyExitRoot(gf.JKRDominikTielens):
        jkr_root = staticmethod(_jkr_root_early_exit)

    return {"jkr_root stop at |step| <= 1e-8 x": EarlyExitRoot}


def kernel_scan(s, *, log=print, rounds=30):
    """Per-pair cost of the pair pass (1 thread, CPU time) for effect subsets, ledger/virial on and off,
    and contact-law variants, at the state of Simulation ``s``. All variants are compiled first, then
    timed in interleaved rounds (fresh copies of the state for every call); the minimum per variant is
    kept, so load from other jobs on the machine affects every variant alike."""
    from granular_fw.boundary.periodic import wrap
    from granular_fw.engine import builder
    from granular_fw.integrate.verlet import first_half, second_half

    numba.set_num_threads(1)
    _use_cpu_clock(1)
    npair = s.pi.shape[0]
    p = s._params
    args = lambda: (s.x, s.v, s.rot, s.box, s.pi, s.pj, s.touching.copy(), s.hist.copy(), s.fc.copy(),
                    s.ti.copy(), s.tj.copy())
    variants = {}

    def add(key, model, effects, ledger, virial):
        pair = model.build_pair_kernel(frozenset(effects), ledger)
        pp = _profile_kernels(pair, first_half, second_half, wrap, len(model.dissipation_channels), virial, ledger,
                              builder.CHUNK)[0]
        t0 = time.perf_counter()
        pp(1, p, *args(), s.dt)
        variants[key] = (pp, [])
        log(f"  compiled pair pass '{key}' in {time.perf_counter() - t0:.1f} s")

    base = s.model
    full = ("normal", "damping", "sliding", "rolling", "twisting")
    for eff in (("normal",), ("normal", "damping"), ("normal", "damping", "sliding"),
                ("normal", "damping", "sliding", "rolling"), full):
        for ledger, virial in ((True, True), (False, False)):
            add("+".join(eff) + (", ledger+virial" if ledger else ", no ledger/virial"), base, eff, ledger, virial)
    for label, cls in _variant_models().items():
        m = cls(material=base.material, damping_coefficient=base.damping_coefficient)
        add("all effects, ledger+virial, " + label, m, full, True, True)
    for _ in range(rounds):
        for key, (pp, ts) in variants.items():
            a = args()
            t0 = _clock()
            pp(1, p, *a, s.dt)
            ts.append(_clock() - t0)
    rows = {}
    for key, (pp, ts) in variants.items():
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


def profile(agg, *, threads=(1, 2), steps=1000, warmup=200, effects_scan=True, sort_scan=True, log=print):
    """Break one step into its parts at the benchmark state; returns a dict of ns per particle-step.

    1-thread figures use the process CPU time (other jobs on the machine inflate wall time), 2-thread
    figures wall time."""
    from granular_fw.boundary.periodic import wrap
    from granular_fw.engine import builder, neighbor
    from granular_fw.integrate.verlet import first_half, second_half

    n = agg["x"].shape[0]
    res = {"N": n, "threads": {}}
    base = make_sim(agg, threads=threads[0])
    base.run(warmup)
    model = base.model
    pair = model.build_pair_kernel(base.effects, True)
    pair_pass, geometry_pass, gather_pass, integrate_pass = _profile_kernels(
        pair, first_half, second_half, wrap, len(model.dissipation_channels), True, True, builder.CHUNK)
    npair = base.pi.shape[0]
    ntouch = int(np.count_nonzero(base.touching))
    res["pairs"] = npair
    res["touching"] = ntouch
    res["pairs_per_particle"] = npair / n
    res["contacts_per_particle"] = 2 * ntouch / n
    # Newton iterations of the JKR root: one step's new overlaps against the stored roots
    sel = base.touching != 0
    x_prev = base.hist[sel, 8].copy()
    pi_s, pj_s = base.pi[sel], base.pj[sel]
    base.run(1)
    d = base.separations(np.stack([pi_s, pj_s], 1))
    delta = 2 * model.radius - np.sqrt((d * d).sum(1))
    its = _root_iterations(model.params().inv_delta0, delta, x_prev)
    res["jkr_newton_iterations"] = {"mean": float(its.mean()), "max": int(its.max()),
                                    "hist": np.bincount(its).tolist()}
    log(f"  N={n}: {npair} pairs ({npair / n:.2f} per particle), {ntouch} touching; JKR root Newton iterations per "
        f"contact-step: mean {its.mean():.2f}, max {its.max()}, counts by iterations {dict(enumerate(np.bincount(its).tolist()))}")
    # how many contacts sit on a yield surface (pointer corrections fire there every step)
    res["at_yield"] = at_yield(base)
    log(f"  fraction of contacts at the yield limit: {res['at_yield']}")
    p = base._params
    reps = max(int(2e7 // max(npair, 1)), 5)
    nreps = max(int(2e7 // n), 5)
    for th in threads:
        numba.set_num_threads(th)
        clock = _use_cpu_clock(th)
        s = make_sim(agg, threads=th)
        s.run(warmup)
        args = lambda: (s.x.copy(), s.v.copy(), s.rot.copy(), s.box.copy(), s.pi, s.pj, s.touching.copy(),
                        s.hist.copy(), s.fc.copy(), s.ti.copy(), s.tj.copy())
        a = args()
        pair_pass(1, p, *a, s.dt)  # compile
        tp = []
        for _ in range(max(int(3e6 // max(npair, 1)), 15)):
            a = args()  # fresh state each call: the pass updates history and flags in place
            t0 = _clock()
            pair_pass(1, p, *a, s.dt)
            tp.append(_clock() - t0)
        t_pair = float(np.min(tp))
        out3 = np.empty((npair, 3))
        geometry_pass(1, s.x, s.box, s.pi, s.pj, out3)
        t_geom = _timeit(lambda: geometry_pass(reps, s.x, s.box, s.pi, s.pj, out3)) / reps
        f = np.empty((n, 3))
        tau = np.empty((n, 3))
        gather_pass(1, n, s.inc_start, s.inc, s.touching, s.fc, s.ti, s.tj, f, tau)
        t_gather = _timeit(lambda: gather_pass(reps, n, s.inc_start, s.inc, s.touching, s.fc, s.ti, s.tj, f, tau)) / reps
        xi, vi, wi = s.x.copy(), s.v.copy(), s.w.copy()
        rot, disp = np.zeros((n, 3)), np.zeros((n, 3))
        m = s.model
        integrate_pass(1, xi, vi, wi, s.f, s.tau, rot, disp, 1 / m.mass, 1 / m.moment_of_inertia, s.dt, s.box)
        t_int = _timeit(lambda: integrate_pass(nreps, xi, vi, wi, s.f, s.tau, rot, disp, 1 / m.mass,
                                               1 / m.moment_of_inertia, s.dt, s.box)) / nreps
        # neighbour rebuild: build_pairs + transfer + incidence (what the engine's rebuild() does)
        rc = s.rc

        def rebuild():
            npi, npj, nst = neighbor.build_pairs(s.x, s.box, rc)
            mm = npi.shape[0]
            nt = np.zeros(mm, dtype=np.int8)
            nh = np.zeros((mm, s.hist.shape[1]))
            old = np.empty((s.pi.shape[0], 9))
            rows = np.zeros((mm, 9))
            neighbor.transfer(npi, npj, s.pj, s.pstart, s.touching, s.hist, nt, nh, old, rows)
            neighbor.incidence(npi, npj, n)

        rebuild()
        res.setdefault("neighbour_whatif", {})[th] = neighbour_whatif(s, log=log)
        t_build = _timeit(lambda: neighbor.build_pairs(s.x, s.box, rc), 5)
        t_reb = _timeit(rebuild, 5)
        # the whole step, as the benchmark runs it, and without observers (no ledger, no virial compiled
        # in), interleaved in 200-step blocks
        s2 = make_sim(agg, threads=th, observers=False)
        s2.run(warmup)
        both = interleaved({"obs": s, "noobs": s2}, steps=steps, clock=clock)
        nreb = both["obs"]["rebuilds"]
        ns = lambda t: t / n * 1e9
        row = dict(clock=clock, full_step=both["obs"]["ns"], full_step_no_observers=both["noobs"]["ns"],
                   full_step_best_block=both["obs"]["best_block"], pair_pass=ns(t_pair),
                   pair_geometry_only=ns(t_geom), gather_pass=ns(t_gather), integrate_halves=ns(t_int),
                   rebuild_once=ns(t_reb), build_pairs_once=ns(t_build), rebuilds_per_step=nreb / steps,
                   rebuild_amortised=ns(t_reb) * nreb / steps)
        tf = engine_direct(s, nsteps=0, phase=2, calls=15)
        tsn = engine_direct(s, nsteps=100, phase=0, calls=3)
        row["engine_force_evaluation"] = None if tf is None else ns(tf)
        row["engine_step_without_rebuilds"] = None if tsn is None else ns(tsn / 100)
        row["sum_of_parts"] = row["pair_pass"] + row["gather_pass"] + row["integrate_halves"] + row["rebuild_amortised"]
        row["unaccounted"] = row["full_step"] - row["sum_of_parts"]
        row["pair_pass_per_pair_ns"] = t_pair / npair * 1e9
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
        sims = {
            "generation order": make_sim(agg, threads=th),
            "cell-sorted (2.2 r0 cells)": make_sim(agg, threads=th, order=spatial_order(agg["x"], L, 2.2 * r0)),
            "random permutation": make_sim(agg, threads=th, order=np.random.default_rng(0).permutation(n)),
        }
        for sk in (0.05, 0.2, 0.3, 0.5):
            sims[f"skin {sk} r0"] = make_sim(agg, threads=th, skin=sk * r0)
        for sim in sims.values():
            sim.run(warmup)
        rows = interleaved(sims, steps=steps, clock=clock)
        rows["skin 0.1 r0"] = rows["generation order"]
        for k, v in rows.items():
            log(f"  {k}, {th} thread(s): {v['ns']:.1f} ns ({clock} time; best 200-step block {v['best_block']:.1f}), "
                f"{v['rebuilds']} rebuilds in {steps} steps, {v['pairs']} pairs")
        res["scan_threads"] = th
        res["scan"] = rows
    return res


def engine_direct(s, *, nsteps, phase, skin=None, calls=5):
    """Time the engine's own compiled ``advance`` called directly on a copy of the state of ``s``:
    phase 2 = one force evaluation (pair pass + gather + reductions), phase 0 with a huge skin =
    ``nsteps`` full steps that never stop for a rebuild. Returns seconds per call (minimum), or None
    where the engine's private signature differs from the one this was written for (329d375)."""
    m = s.model
    best = None
    for _ in range(calls):
        args = [int(nsteps), int(phase), s.dt, s._params, s.x.copy(), s.v.copy(), s.w.copy(), s.f.copy(),
                s.tau.copy(), s.rot.copy(), s.disp.copy(), 1.0 / m.mass, 1.0 / m.moment_of_inertia, m.mass,
                s.box.copy(), s.box_ref.copy(), 1e300 if skin is None else skin, s.pi, s.pj, s.touching.copy(),
                s.hist.copy(), s.fc.copy(), s.ti.copy(), s.tj.copy(), s.inc_start, s.inc, s.diss_total.copy(),
                s.work.copy(), s.accum.copy(), s.counters.copy()]
        try:
            t0 = _clock()
            s._advance(*args)
            t = _clock() - t0
        except (TypeError, AttributeError):
            return None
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
# what-if: the neighbour search with a dense cell table (periodic boxes), to compare with build_pairs
# ------------------------------------------------------------------------------------------------
@njit(cache=True)
def _dense_cells(x, box, rc):
    n = x.shape[0]
    nc = np.empty(3, dtype=np.int64)
    size = np.empty(3)
    for a in range(3):
        nc[a] = max(int(box[a] / rc), 1)
        size[a] = box[a] / nc[a]
    ncells = nc[0] * nc[1] * nc[2]
    cells = np.empty((n, 3), dtype=np.int64)
    cstart = np.zeros(ncells + 1, dtype=np.int64)
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        for a in range(3):
            c = int(np.floor((x[i, a] + 0.5 * box[a]) / size[a])) % nc[a]
            cells[i, a] = c
        keys[i] = cells[i, 0] + nc[0] * (cells[i, 1] + nc[1] * cells[i, 2])
        cstart[keys[i] + 1] += 1
    for k in range(ncells):
        cstart[k + 1] += cstart[k]
    cursor = cstart[:ncells].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[cursor[keys[i]]] = i
        cursor[keys[i]] += 1
    return nc, cells, order, cstart


@njit(parallel=True, cache=True)
def _scan_dense(x, box, rc, nc, cells, order, cstart, count, start, out_j, fill):
    n = x.shape[0]
    rc2 = rc * rc
    for i in prange(n):
        c = 0
        base = start[i] if fill else 0
        for oz in range(-1, 2):
            cz = (cells[i, 2] + oz) % nc[2]
            for oy in range(-1, 2):
                cy = (cells[i, 1] + oy) % nc[1]
                for ox in range(-1, 2):
                    cx = (cells[i, 0] + ox) % nc[0]
                    key = cx + nc[0] * (cy + nc[1] * cz)
                    for s in range(cstart[key], cstart[key + 1]):
                        j = order[s]
                        if j <= i:
                            continue
                        r2 = 0.0
                        for a in range(3):
                            d = x[i, a] - x[j, a]
                            d -= box[a] * np.floor(d * box[3 + a] + 0.5)
                            r2 += d * d
                        if r2 < rc2:
                            if fill:
                                out_j[base + c] = j
                            c += 1
        if fill:
            for a in range(base + 1, base + c):
                v = out_j[a]
                b = a - 1
                while b >= base and out_j[b] > v:
                    out_j[b + 1] = out_j[b]
                    b -= 1
                out_j[b + 1] = v
        else:
            count[i] = c


@njit(cache=True)
def build_pairs_dense(x, box, rc):
    """Same list as neighbor.build_pairs for a periodic box with >= 3 cells per edge (dense cell table)."""
    n = x.shape[0]
    nc, cells, order, cstart = _dense_cells(x, box, rc)
    count = np.zeros(n, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int32)
    _scan_dense(x, box, rc, nc, cells, order, cstart, count, start, dummy, False)
    for i in range(n):
        start[i + 1] = start[i] + count[i]
    pj = np.empty(start[n], dtype=np.int32)
    _scan_dense(x, box, rc, nc, cells, order, cstart, count, start, pj, True)
    pi = np.empty(start[n], dtype=np.int32)
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            pi[k] = i
    return pi, pj, start


def neighbour_whatif(s, *, log=print, reps=7):
    """Engine build_pairs vs the dense-cell-table variant on the state of ``s`` (same thread count)."""
    from granular_fw.engine import neighbor

    a = neighbor.build_pairs(s.x, s.box, s.rc)
    b = build_pairs_dense(s.x, s.box, s.rc)
    same = all(np.array_equal(u, w) for u, w in zip(a, b))
    t_engine = _timeit(lambda: neighbor.build_pairs(s.x, s.box, s.rc), reps)
    t_dense = _timeit(lambda: build_pairs_dense(s.x, s.box, s.rc), reps)
    n = s.n
    out = dict(engine_build_pairs=t_engine / n * 1e9, dense_build_pairs=t_dense / n * 1e9, identical_lists=same)
    log(f"  neighbour search what-if: build_pairs {t_engine * 1e3:.1f} ms, dense cell table {t_dense * 1e3:.1f} ms "
        f"(identical list: {same})")
    return out


# ------------------------------------------------------------------------------------------------
# sub-kernel micro-benchmarks (the pieces of the JKR-DT pair kernel on the contacts of a real state)
# ------------------------------------------------------------------------------------------------
def subkernel_costs(s, *, reps=200, log=print):
    """ns per contact of each JKR-DT sub-kernel, called in a tight loop over the touching contacts of
    ``s`` (1 thread, CPU time, minimum of 5). Inputs: the stored history, the current geometry and
    rotation vectors of the next step, so the root solve and the yields see the changes of one step."""
    from granular_fw.contact import jkr_dt
    from granular_fw.contact._vec import rotate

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
    early = _jkr_root_early_exit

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
    def k_root_early(reps, p, d, hist, thi, thj):
        acc = 0.0
        for r in range(reps):
            for q in range(d.shape[0]):
                dd = math.sqrt(d[q, 0] ** 2 + d[q, 1] ** 2 + d[q, 2] ** 2)
                x = early(p, 2.0 * p.r0 - dd, hist[q, 8])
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
               "jkr_root + normal_force (stop at |step| <= 1e-8 x)": k_root_early,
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
    process, 1 thread, CPU time, interleaved in 100-step blocks (the 1.3x target of issue 2)."""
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
        log(f"  ratio N={hi} / N={lo}, {label}: {r:.2f} (target <= 1.3)")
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
def bench_lammps(agg, *, steps, warmup, nranks, newton="off", log=print):
    import lammps_jkr

    model = make_model()
    skin = 0.1 * model.radius  # Simulation's default skin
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
    out = []
    r16 = results.get(16384)
    if r16:
        for t, target in ((1, TARGETS["ns_1thread_N16384"]), (2, TARGETS["ns_2threads_N16384"])):
            o = r16["ours"].get(t)
            if o:
                ns = o["ns_per_particle_step"]
                out.append(f"N=16384, {t} thread(s): {ns:.0f} ns/particle-step, target <= {target:.0f}: "
                           f"{'MET' if ns <= target else f'missed by {ns / target:.2f}x'}")
    if 65536 in results and 1024 in results:
        for t in threads:
            a, b = results[1024]["ours"].get(t), results[65536]["ours"].get(t)
            if a and b:
                ratio = b["ns_per_particle_step"] / a["ns_per_particle_step"]
                out.append(f"cost ratio N=65536 / N=1024, {t} thread(s): {ratio:.2f} (target <= 1.3: "
                           f"{'MET' if ratio <= 1.3 else 'missed'})")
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
    ap.add_argument("--quick", action="store_true", help="smoke test: N = 1024, 4096, 300 steps")
    ap.add_argument("--profile", type=int, nargs="*", default=None, metavar="N",
                    help="profile the step at these sizes (default 16384) instead of the table")
    ap.add_argument("--no-scans", action="store_true", help="profile without the effects / ordering scans")
    ap.add_argument("--accuracy", action="store_true", help="ledger closure and wall time vs dt at N=1024")
    ap.add_argument("--scaling", action="store_true",
                    help="N=65536 vs N=1024 cost, generation order vs cell-sorted (1 thread, CPU time, interleaved)")
    ap.add_argument("--accuracy-time", type=float, default=1000.0, help="physical time of each accuracy run [t_c]")
    ap.add_argument("--no-workaround", action="store_true", help="run the engine without the numba #9769 workaround")
    ap.add_argument("--omp-wait", choices=["default", "passive", "active"], default="default",
                    help="set OMP_WAIT_POLICY before numba starts its OpenMP threads (passive: no spinning "
                         "at barriers; much faster with 2 threads on a shared machine)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/<date>.json)")
    ap.add_argument("--no-json", action="store_true")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes = [1024, 4096]
        args.steps = min(args.steps, 300)
    if args.omp_wait != "default":
        os.environ["OMP_WAIT_POLICY"] = args.omp_wait.upper()  # read when the OpenMP runtime starts
    apply_workaround(not args.no_workaround)
    info = machine_info()
    info["OMP_WAIT_POLICY"] = os.environ.get("OMP_WAIT_POLICY")
    print(f"# granular_fw engine benchmark  ({info.get('cpu')}, {info['cores']} cores, numba {info['numba']}, "
          f"threading layer {info['threading_layer']}, load average {info['loadavg'][0]:.2f})")
    if WORKAROUND["applied"]:
        print(f"# NOTE: {WORKAROUND['reason']}")
    model = make_model()
    print(f"# ice r0 = {model.radius:g} m, dt = {model.default_dt():.4g} s (0.1 t_c), phi = 0.1, v_thermal = "
          f"{V_THERMAL} m/s, box stretch dL/dt = {2 * BOUNDARY_SPEED} m/s along x, skin 0.1 r0, observers every {OBS_EVERY}")
    record = dict(date=datetime.datetime.now().isoformat(timespec="seconds"), argv=sys.argv, machine=info,
                  workaround=dict(WORKAROUND), targets=TARGETS, reference=REFERENCE,
                  settings=dict(steps=args.steps, warmup=args.warmup, threads=args.threads, ranks=args.ranks,
                                v_thermal=V_THERMAL, boundary_speed=BOUNDARY_SPEED, obs_every=OBS_EVERY,
                                dt=model.default_dt(), newton=args.newton))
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
            ts = list(finals)
            if len(ts) > 1:
                r["bitwise_identical_across_threads"] = all(np.array_equal(finals[ts[0]], finals[t]) for t in ts[1:])
            for k in ranks:
                try:
                    reps = [bench_lammps(agg, steps=args.steps, warmup=args.warmup, nranks=k, newton=args.newton)
                            for _ in range(args.repeats)]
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
