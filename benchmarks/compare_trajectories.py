"""Bitwise trajectory comparison: a previous checkout (a git worktree) against this one.

    git worktree add /tmp/gf_old HEAD                         # from the repository root: the previous code
    python benchmarks/compare_trajectories.py --old /tmp/gf_old [--steps 2000] [--only jkr_bcca dmt_pair]
    python benchmarks/compare_trajectories.py --old /tmp/gf_old --bench --n 1024   # + CPU time per step

Each scene runs in two fresh processes, one importing ``granular_fw`` (and ``granular_fw_dmt``) from the
old tree, one from this tree, from the same initial state; positions, velocities, spins, contact flags,
the history array, the per-contact rows and the energy-ledger records are then compared with
``np.array_equal`` (every bit, NaN-free). One difference is by design: with neither sliding nor rolling
on, the new code no longer turns the (then unused) contact pointers, so those history columns stay 0.
Scenes: a BCCA of 256 monomers (``generate_bcca``, its tree contacts seeded) in a periodic box with
random velocities (6 m/s rms: it breaks up, fragments collide and stick) and spins, serial and threaded;
the same with some effects only; a two-monomer oblique, spinning collision; for JKR-DT and DMT.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
NEW = os.path.dirname(HERE)

SCENES = {
    "jkr_bcca": dict(model="jkr", scene="bcca"),
    "jkr_bcca_threads": dict(model="jkr", scene="bcca", parallel=True),
    "jkr_bcca_normal_damping_sliding": dict(model="jkr", scene="bcca", effects=("normal", "damping", "sliding")),
    "jkr_bcca_normal_rolling_twisting": dict(model="jkr", scene="bcca", effects=("normal", "rolling", "twisting")),
    "jkr_bcca_normal_damping_twisting": dict(model="jkr", scene="bcca", effects=("normal", "damping", "twisting")),
    "jkr_pair": dict(model="jkr", scene="pair"),
    "dmt_bcca": dict(model="dmt", scene="bcca"),
    "dmt_pair": dict(model="dmt", scene="pair"),
}


def initial_state(scene, r0, n=256, seed=3):
    rng = np.random.default_rng(seed)
    if scene == "pair":  # the contract suite's oblique, spinning collision, at 1 m/s
        x = np.array([[-1.01 * r0 * 0.9165, -0.4 * 1.01 * r0, 0.0], [1.01 * r0 * 0.9165, 0.4 * 1.01 * r0, 0.0]])
        v = np.array([[0.5, 0.0, 0.1], [-0.5, 0.0, -0.1]])
        w = np.array([[0.0, 0.2, 1.0], [0.3, -0.5, 0.0]]) / r0
        return x, v, w, None, None
    from granular_fw.aggregates import generate_bcca

    agg = generate_bcca(n, r0, seed=seed)
    x = np.array(agg.positions)
    edge = float(np.max(x.max(axis=0) - x.min(axis=0))) + 2.5 * r0
    v = rng.normal(size=x.shape) * 6.0  # m/s: the tree breaks up, fragments collide and stick
    v -= v.mean(axis=0)
    w = rng.normal(size=x.shape) * 2e7  # rad/s
    return x, v, w, np.array(agg.contacts), edge


def child(root, name, out):
    """Run one scene with the package found under ``root``; write the arrays to ``out`` (.npz)."""
    sys.path.insert(0, os.path.join(root, "plugins", "granular-fw-dmt"))
    sys.path.insert(0, root)
    import granular_fw as gf
    from granular_fw.observe.ledger import EnergyLedger

    assert os.path.realpath(gf.__file__).startswith(os.path.realpath(root)), gf.__file__
    spec = SCENES[name]
    if spec["model"] == "jkr":
        model = gf.JKRDominikTielens(material="ice")
    else:
        import granular_fw_dmt

        assert os.path.realpath(granular_fw_dmt.__file__).startswith(os.path.realpath(root))
        model = granular_fw_dmt.DMTMindlin(material="ice")
    state = np.load(out + ".in.npz", allow_pickle=False)
    kw = dict(model=model, observers=[EnergyLedger(every=10)], effects=spec.get("effects"))
    if "edge" in state:
        kw.update(boundary=gf.Periodic(lengths=float(state["edge"])), contacts=state["contacts"])
    if "parallel" in spec:
        kw.update(parallel=spec["parallel"], threads=2)
    sim = gf.Simulation(state["x"], state["v"], state["w"], **kw)
    sim.run(1)  # compile
    left, cpu = int(state["steps"]) - 1, float("inf")
    for chunk in (left // 4, left // 4, left // 4, left - 3 * (left // 4)):  # chunked runs are bitwise the same
        t0 = time.process_time()
        sim.run(chunk)
        cpu = min(cpu, (time.process_time() - t0) / max(chunk, 1))
    led = sim.observers[0].as_arrays()
    arrays = dict(x=sim.x, v=sim.v, w=sim.w, touching=sim.touching, hist=sim.hist, fc=sim.fc, ti=sim.ti,
                  tj=sim.tj, pi=sim.pi, pj=sim.pj, diss_total=sim.diss_total)
    arrays.update({"ledger_" + k: np.asarray(val) for k, val in led.items()})
    np.savez(out, **arrays)
    with open(out + ".json", "w") as fh:
        json.dump(dict(history_fields=list(model.history_fields), effects=sorted(sim.effects), cpu=cpu,
                       steps=int(state["steps"]), n=sim.n), fh)


def run_child(root, name, base, env):
    subprocess.run([sys.executable, __file__, "--child", root, name, base], check=True, env=env)
    with open(base + ".json") as fh:
        meta = json.load(fh)
    return dict(np.load(base + ".npz")), meta


def compare(name, old, new, mo):
    rows, ok = [], True
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a is None or b is None:
            rows.append((key, "missing in " + ("old" if a is None else "new")))
            ok = False
            continue
        if key == "hist":
            for c, field in enumerate(mo["history_fields"]):
                unused = field.startswith("pointer_") and not {"sliding", "rolling"} & set(mo["effects"])
                same = a.shape == b.shape and np.array_equal(a[:, c], b[:, c])
                verdict = "equal" if same else ("not kept (effect off)" if unused else "DIFFERENT")
                rows.append((f"hist[{field}]", verdict))
                ok &= same or unused
            continue
        same = a.shape == b.shape and np.array_equal(a, b)
        if not same and a.shape == b.shape and a.dtype.kind == "f":
            rows.append((key, f"DIFFERENT (max |diff| {np.max(np.abs(a - b)):.3e})"))
        else:
            rows.append((key, "equal" if same else "DIFFERENT"))
        ok &= same
    return ok, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", nargs=3, metavar=("ROOT", "SCENE", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--old", default="/tmp/gf_old", help="root of the previous checkout (a git worktree)")
    ap.add_argument("--new", default=NEW, help="root of the checkout under test (default: this one)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--n", type=int, default=256, help="monomers of the BCCA scenes (a power of 2)")
    ap.add_argument("--only", nargs="*", default=None, choices=sorted(SCENES))
    ap.add_argument("--bench", action="store_true", help="also report CPU time per particle-step")
    args = ap.parse_args()
    if args.child:
        return child(*args.child)
    sys.path.insert(0, args.new)
    from granular_fw.materials import material

    r0 = material("ice").radius
    env = dict(os.environ, PYTHONPATH="")
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only or SCENES:
            x, v, w, contacts, edge = initial_state(SCENES[name]["scene"], r0, args.n)
            res = {}
            for label, root in (("old", args.old), ("new", args.new)):
                base = os.path.join(tmp, f"{name}_{label}")
                extra = {} if edge is None else dict(contacts=contacts, edge=edge)
                np.savez(base + ".in.npz", x=x, v=v, w=w, steps=args.steps, **extra)
                res[label] = run_child(root, name, base, env)
            ok, rows = compare(name, res["old"][0], res["new"][0], res["new"][1])
            all_ok &= ok
            meta = res["new"][1]
            arr = res["new"][0]
            sel = arr["touching"] != 0
            final = set(zip(arr["pi"][sel].tolist(), arr["pj"][sel].tolist()))
            seeded = set() if contacts is None else {tuple(sorted(c)) for c in contacts.tolist()}
            print(f"\n== {name}: N = {meta['n']}, {args.steps} steps, effects {','.join(meta['effects'])}; "
                  f"{len(seeded)} contacts seeded, {len(seeded - final)} of them broken, {len(final - seeded)} "
                  f"made and standing at the end: {'BITWISE EQUAL' if ok else 'DIFFERENT'}")
            for key, verdict in rows:
                print(f"   {key:<32} {verdict}")
            if args.bench:
                per = {k: res[k][1]["cpu"] / meta["n"] * 1e9 for k in ("old", "new")}
                print(f"   CPU time per particle-step: old {per['old']:.1f} ns, new {per['new']:.1f} ns "
                      f"({100 * (per['new'] / per['old'] - 1):+.1f} %; best of 4 chunks each)")
    print("\nALL SCENES BITWISE EQUAL" if all_ok else "\nSOME SCENES DIFFER")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
