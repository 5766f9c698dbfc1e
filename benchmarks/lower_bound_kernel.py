"""Lower bound for the engine's step: the same per-contact physics on a fixed contact list.

    # from the repository root
    PYTHONPATH=. .venv/bin/python benchmarks/lower_bound_kernel.py --sizes 1024 16384 --threads 1 2

What the kernel does per step, compiled with prange, on the touching contacts of the benchmark scene
(``scenes.py``, as ``bench_engine.py``: relaxed tree aggregate at phi = 0.1, ice, all five effects, thermal velocities and
spins, but no contacts pulled apart, so that none breaks):

* velocity Verlet first half per particle (kick, drift, rotation vector w dt);
* per contact: minimum image, rotation of both body-fixed pointers, the JKR root and normal force,
  the damping force from the backward-difference overlap rate, the sliding and rolling pointer
  corrections, the sliding force, the rolling torque, the twisting torque with its clip, and the
  history stores; the force and the two torques go to per-contact rows;
* a gather of the rows per particle through a CSR incidence list (deterministic: the result does not
  depend on the thread count), then the second half kick.

Every contact law sub-kernel is the model's own (``JKRDominikTielens.jkr_root`` and the others, and
``granular_fw.contact.vec.rotate``): nothing of the physics is copied here. Left out against the
engine: the neighbour list (no search, no rebuilds, no non-touching pairs), making and breaking, the
ledger and the virial, the moving box and the wrapping, the reference counting of numba's calls. What
remains is what any step of this physics must do, so the engine's distance to it is its overhead.

The engine runs beside it in the same process on the same aggregate (its benchmark scene, observers
and box stretch included), and the two are timed in interleaved blocks, so a shared machine slows
both alike. 1 thread: CPU time of the process; more threads: wall time.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numba
import numpy as np
from numba import njit, prange

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

CHUNK = 512


def _kernels():
    """The model's sub-kernels, as the engine's pair kernel calls them."""
    import granular_fw as gf
    from granular_fw.contact.vec import rotate

    M = gf.JKRDominikTielens
    return (M.jkr_root, M.normal_force, M.sliding_yield, M.sliding_force, M.rolling_yield, M.rolling_torque,
            M.twisting_yield, rotate)


def build_step():
    jkr_root, normal_force, sliding_yield, sliding_force, rolling_yield, rolling_torque, twisting_yield, rotate = \
        _kernels()

    @njit(parallel=True, error_model="numpy")
    def run(nsteps, p, dt, inv_m, inv_I, x, v, w, f, tau, rot, box, ci, cj, hist, fc, ti, tj, inc_start, inc):
        n = x.shape[0]
        m = ci.shape[0]
        h = 0.5 * dt
        for _ in range(nsteps):
            for i in prange(n):
                for a in range(3):
                    v[i, a] += h * f[i, a] * inv_m
                    w[i, a] += h * tau[i, a] * inv_I
                    x[i, a] += v[i, a] * dt
                    rot[i, a] = w[i, a] * dt
            for c in prange((m + CHUNK - 1) // CHUNK):
                for k in range(c * CHUNK, min(m, (c + 1) * CHUNK)):
                    i = ci[k]
                    j = cj[k]
                    dx = x[i, 0] - x[j, 0]
                    dy = x[i, 1] - x[j, 1]
                    dz = x[i, 2] - x[j, 2]
                    dx -= box[0] * np.floor(dx * box[3] + 0.5)
                    dy -= box[1] * np.floor(dy * box[4] + 0.5)
                    dz -= box[2] * np.floor(dz * box[5] + 0.5)
                    d = math.sqrt(dx * dx + dy * dy + dz * dz)
                    nc = (dx / d, dy / d, dz / d)
                    delta = 2.0 * p.r0 - d
                    ni = rotate((hist[k, 0], hist[k, 1], hist[k, 2]), (rot[i, 0], rot[i, 1], rot[i, 2]))
                    nj = rotate((hist[k, 3], hist[k, 4], hist[k, 5]), (rot[j, 0], rot[j, 1], rot[j, 2]))
                    xr = jkr_root(p, delta, hist[k, 8])
                    rate = (delta - hist[k, 7]) / dt
                    fn = normal_force(p, xr) + p.damping * rate
                    mi, mj, ex = sliding_yield(p, ni, nj, nc)
                    if ex > 0.0:
                        ni = mi
                        nj = mj
                    mi, mj, ex = rolling_yield(p, ni, nj)
                    if ex > 0.0:
                        ni = mi
                        nj = mj
                    fs, tsi, tsj = sliding_force(p, ni, nj, nc, d)
                    tr = rolling_torque(p, ni, nj)
                    phi = twisting_yield(p, hist[k, 6] + (rot[i, 0] - rot[j, 0]) * nc[0]
                                         + (rot[i, 1] - rot[j, 1]) * nc[1] + (rot[i, 2] - rot[j, 2]) * nc[2])
                    kt = p.k_t * phi
                    for a in range(3):
                        fc[k, a] = fn * nc[a] + fs[a]
                        ti[k, a] = tsi[a] + tr[a] - kt * nc[a]
                        tj[k, a] = tsj[a] - tr[a] + kt * nc[a]
                    hist[k, 0] = ni[0]
                    hist[k, 1] = ni[1]
                    hist[k, 2] = ni[2]
                    hist[k, 3] = nj[0]
                    hist[k, 4] = nj[1]
                    hist[k, 5] = nj[2]
                    hist[k, 6] = phi
                    hist[k, 7] = delta
                    hist[k, 8] = xr
                    hist[k, 9] = rate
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
                for a in range(3):
                    v[i, a] += h * f[i, a] * inv_m
                    w[i, a] += h * tau[i, a] * inv_I

    return run


class LowerBound:
    """The fixed-contact-list state taken from a primed engine scene (its touching pairs and history)."""

    def __init__(self, sim):
        from granular_fw.engine.neighbor import incidence

        sel = np.flatnonzero(sim.touching != 0)
        self.n = sim.n
        self.ci = sim.pi[sel].copy()
        self.cj = sim.pj[sel].copy()
        self.hist = np.ascontiguousarray(sim.hist[sel])
        self.fc = np.ascontiguousarray(sim.fc[sel])
        self.ti = np.ascontiguousarray(sim.ti[sel])
        self.tj = np.ascontiguousarray(sim.tj[sel])
        self.x, self.v, self.w = sim.x.copy(), sim.v.copy(), sim.w.copy()
        self.f, self.tau = sim.f.copy(), sim.tau.copy()
        self.rot = np.zeros_like(self.x)
        self.box = sim.box.copy()
        self.box[6:] = 0.0  # a fixed box
        self.inc_start, self.inc = incidence(self.ci, self.cj, self.n)
        m = sim.model
        self.p, self.dt, self.inv_m, self.inv_I = sim._params, sim.dt, 1.0 / m.mass, 1.0 / m.moment_of_inertia
        self.step = build_step()

    @property
    def contacts(self):
        return self.ci.shape[0]

    def run(self, nsteps):
        self.step(nsteps, self.p, self.dt, self.inv_m, self.inv_I, self.x, self.v, self.w, self.f, self.tau,
                  self.rot, self.box, self.ci, self.cj, self.hist, self.fc, self.ti, self.tj, self.inc_start,
                  self.inc)


def compare(n, *, threads=1, steps=1000, block=100, warmup=20, log=print):
    """ns per contact-step and per particle-step of the lower bound and of the engine (benchmark scene)."""
    import scenes as b  # the benchmark scene (not bench_engine, which imports this module)

    numba.set_num_threads(threads)
    clock = time.process_time if threads == 1 else time.perf_counter
    # no contacts pulled apart: on a fixed list a broken contact would stay and cost 100 Newton iterations
    agg = b.relaxed_aggregate(n, pull_fraction=0.0)
    engine = b.make_sim(agg, threads=threads)
    engine.run(warmup)
    lb = LowerBound(engine)
    lb.run(1)  # compile
    t = {"lower bound": 0.0, "engine": 0.0}
    best = {"lower bound": math.inf, "engine": math.inf}
    done = 0
    pairs = []
    while done < steps:
        k = min(block, steps - done)
        for name, s in (("lower bound", lb), ("engine", engine)):
            t0 = clock()
            s.run(k)
            dt = clock() - t0
            t[name] += dt
            best[name] = min(best[name], dt / k)
        pairs.append(engine.pi.shape[0])
        done += k
    contacts = lb.contacts
    out = dict(N=n, threads=threads, steps=steps, contacts=contacts, pairs_mean=float(np.mean(pairs)),
               engine_touching_end=int(np.count_nonzero(engine.touching)), clock="cpu" if threads == 1 else "wall")
    for name in t:
        out[name] = dict(ns_per_particle_step=t[name] / (n * steps) * 1e9,
                         ns_per_contact_step=t[name] / (contacts * steps) * 1e9,
                         best_block_ns_per_particle_step=best[name] / n * 1e9)
    out["engine_over_lower_bound"] = t["engine"] / t["lower bound"]
    log(f"N={n:6d} threads={threads}: lower bound {out['lower bound']['ns_per_contact_step']:6.1f} ns per "
        f"contact-step ({out['lower bound']['ns_per_particle_step']:6.1f} per particle-step), engine "
        f"{out['engine']['ns_per_contact_step']:6.1f} per contact-step ({out['engine']['ns_per_particle_step']:6.1f} "
        f"per particle-step, {out['pairs_mean'] / n:.2f} pairs and {contacts / n:.2f} contacts per particle): "
        f"engine / lower bound = {out['engine_over_lower_bound']:.2f} ({out['clock']} time)", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 16384])
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--block", type=int, default=100, help="steps per interleaved block")
    args = ap.parse_args(argv)
    rows = []
    for n in args.sizes:
        for t in args.threads:
            rows.append(compare(n, threads=t, steps=args.steps, block=args.block))
    return rows


if __name__ == "__main__":
    main()
