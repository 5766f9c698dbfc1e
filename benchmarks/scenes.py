"""The benchmark scene: relaxed random tree aggregates at phi = 0.1 and the engine run on them.

Shared by ``bench_engine.py``, ``lower_bound_kernel.py``, ``compare_engine.py`` and ``serial_vs_threaded.py``
(moved here from ``bench_engine.py`` in issue 28, which re-exports every name, so that the lower-bound
kernel and the benchmark no longer import each other).

Aggregates: random tree growth with the periodic minimum image, then relaxed with the engine (damping
0.1, seeded contacts), cached in ``benchmarks/.cache/`` (ignored by git through its own ``.gitignore``).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
from numba import njit

HERE = os.path.dirname(os.path.abspath(__file__))
CACHE_DIR = os.path.join(HERE, ".cache")
CACHE_VERSION = 3

BOUNDARY_SPEED = 0.05   # [m/s] each x face moves outward: dL/dt = 2 v_b (LAMMPS: fix deform x vel 2 v_b remap v)
V_THERMAL = 0.5         # [m/s] std of each velocity component; spins with I w^2 = m v^2
PULL_FRACTION = 0.02    # this fraction of the contacts is pulled apart ...
V_PULL = 5.0            # [m/s] ... each monomer at this speed along the contact normal (breaks, then new contacts)
OBS_EVERY = 500         # observer cadence [steps] in the timed runs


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
# the engine's scene
# ------------------------------------------------------------------------------------------------
def make_model(damping=0.01):
    import granular_fw as gf

    return gf.JKRDominikTielens(material="ice", damping_coefficient=damping)


def make_sim(agg, *, threads, observers=True, effects=None, dt=None, every=OBS_EVERY, order=None,
             boundary_speed=BOUNDARY_SPEED, model=None, skin=None, seed_contacts=True, polydisperse=False):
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
    kw = {}
    if polydisperse:
        # the polydisperse kernel on the same geometry: radii r0 (1 + 1e-9 u), so only the cost differs
        # (passed only then: compare_engine.py runs this scene on checkouts from before radii existed)
        kw["radii"] = model.radius * (1.0 + 1e-9 * np.random.default_rng(0).random(x.shape[0]))
        dt = model.default_dt() if dt is None else dt
    return gf.Simulation(x, velocities=v, spins=w, model=model,
                         boundary=gf.MovingPeriodic((L, L, L), boundary_speed=boundary_speed, axis=0),
                         observers=obs, effects=effects, dt=dt, threads=threads, skin=skin, contacts=pairs, **kw)


def contact_set(sim):
    c = sim.contacts()
    return set(map(tuple, c.tolist()))
