"""Bitwise comparison of two checkouts' trajectories on the benchmark scenes, one process per run.

    # from the repository root
    git worktree add /tmp/gf_base HEAD          # the reference, before the edits
    .venv/bin/python benchmarks/compare_engine.py --base /tmp/gf_base --new . --sizes 1024 4096 --threads 1 2

Each run imports ``granular_fw`` from one checkout only (``sys.path[0]``, checked), builds a scene of
``bench_engine.py`` (this folder's copy, for both) from the cached aggregate and runs ``--steps`` steps;
the positions, velocities and spins are then compared with ``np.array_equal``. Scenes:

* ``bench``: the benchmark scene (relaxed tree aggregate at phi = 0.1, thermal velocities and spins,
  2 % of the contacts pulled apart so that contacts break and form, box stretched along x, energy
  ledger and virial every 500 steps);
* ``rest``: the same aggregate stretched from rest at 1 m/s per face, without observers.

N = 1024 runs the serial build, N >= 2048 the threaded one (with each ``--threads``). Exit status 1 if
any pair differs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def worker(root, scene, n, threads, steps, out):
    sys.path.insert(0, os.path.abspath(root))
    sys.path.insert(1, HERE)
    import numba

    import granular_fw

    where = os.path.dirname(os.path.abspath(granular_fw.__file__))
    if os.path.realpath(where) != os.path.realpath(os.path.join(root, "granular_fw")):
        raise SystemExit(f"imported granular_fw from {where}, not from {root}")
    import bench_engine as b

    numba.set_num_threads(threads)
    if scene == "bench":
        agg = b.relaxed_aggregate(n, verbose=False)
        sim = b.make_sim(agg, threads=threads)
    elif scene == "rest":
        agg = dict(b.relaxed_aggregate(n, verbose=False))
        agg["v"] = np.zeros_like(agg["x"])
        agg["w"] = np.zeros_like(agg["x"])
        sim = b.make_sim(agg, threads=threads, observers=False, boundary_speed=1.0)
    else:
        raise SystemExit(f"unknown scene {scene!r}")
    sim.run(steps)
    np.savez(out, x=sim.x, v=sim.v, w=sim.w, contacts=sim.contacts(), rebuilds=int(sim.counters[1]),
             parallel=bool(sim.parallel), path=where)


def run(root, scene, n, threads, steps, tmp):
    out = os.path.join(tmp, f"{abs(hash((root, scene, n, threads)))}.npz")
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", root, scene, str(n), str(threads), str(steps), out]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    with np.load(out) as f:
        return {k: f[k] for k in f.files}


def main(argv=None):
    if argv is None and len(sys.argv) > 1 and sys.argv[1] == "--worker":
        root, scene, n, threads, steps, out = sys.argv[2:8]
        return worker(root, scene, int(n), int(threads), int(steps), out)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="reference checkout (e.g. a git worktree of HEAD)")
    ap.add_argument("--new", default=os.path.dirname(HERE), help="checkout under test (default: this one)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--scenes", nargs="+", default=["bench", "rest"])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--json", default=None, help="write the rows here")
    args = ap.parse_args(argv)
    rows = []
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for scene in args.scenes:
            for n in args.sizes:
                for t in (args.threads if n >= 2048 else [1]):
                    a = run(args.base, scene, n, t, args.steps, tmp)
                    b = run(args.new, scene, n, t, args.steps, tmp)
                    eq = {k: bool(np.array_equal(a[k], b[k])) for k in ("x", "v", "w", "contacts")}
                    diff = {k: float(np.max(np.abs(a[k] - b[k])) / max(float(np.max(np.abs(a[k]))), 1e-300))
                            for k in ("x", "v", "w")}
                    row = dict(scene=scene, N=n, threads=t, steps=args.steps, parallel=bool(b["parallel"]),
                               bitwise=all(eq.values()), equal=eq, max_rel_diff=diff,
                               rebuilds=(int(a["rebuilds"]), int(b["rebuilds"])), contacts=int(len(b["contacts"])))
                    rows.append(row)
                    ok &= row["bitwise"]
                    print(f"{scene:5s} N={n:6d} threads={t} ({'threaded' if row['parallel'] else 'serial'} build), "
                          f"{args.steps} steps: {'BITWISE EQUAL' if row['bitwise'] else 'DIFFER'} "
                          f"(x {eq['x']}, v {eq['v']}, w {eq['w']}, contacts {eq['contacts']}; max rel. diff x "
                          f"{diff['x']:.1e}, v {diff['v']:.1e}, w {diff['w']:.1e}; rebuilds {row['rebuilds']})", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(base=os.path.abspath(args.base), new=os.path.abspath(args.new), rows=rows), fh, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
