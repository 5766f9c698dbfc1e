"""Ensemble-level accuracy of a kernel reformulation: paired seeds, old kernel against new (issue 24).

A round-off change of the per-contact arithmetic draws a new realization of every seed, so two
formulations are compared as ensembles, paired by seed: same BCCA, same protocol, different round-off.

    # runs the main job (fiducial defaults, N = 1024) for seeds 1..K in two checkouts, one run at a time
    python benchmarks/kernel_ensemble.py run --old ../gf_k1 --new ../gf_k2 --seeds 10 --out ens/
    # the table: per seed, and the mean paired difference with its 95 % t-interval
    python benchmarks/kernel_ensemble.py table ens/ --json benchmarks/results/kernel_k1_k2_ensemble.json

``run`` is resumable (a finished seed's JSON is kept). Each checkout must be a git worktree of this
repository (``git worktree add ../gf_k1 <commit>``)."""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys

KEYS = (("tensile_strength_coarse_Pa", "eq33_prediction_Pa", "P_max / Eq. 33 (pinned: merged windows)"),
        ("tensile_strength_Pa", "eq33_prediction_Pa", "P_max / Eq. 33 (10^4-step windows)"),
        ("phi_at_peak_coarse_over_phi_init", None, "phi_peak / phi_init (merged windows)"),
        ("ledger_closure", None, "ledger closure"))


def t95(n):
    from scipy import stats

    return float(stats.t.ppf(0.975, n - 1))


def run(args):
    for s in range(1, args.seeds + 1):
        for tag, root in (("old", args.old), ("new", args.new)):
            out = os.path.join(args.out, tag, f"s{s}")
            os.makedirs(os.path.dirname(out), exist_ok=True)
            if os.path.exists(out + ".json"):
                continue
            code = ("import sys; sys.argv = ['granular-fw', 'tensile', '--seed', %r, '--threads', '1', '--out', %r, "
                    "'--json', %r]; from granular_fw.cli import main; sys.exit(main())") % (str(s), out + ".h5md",
                                                                                          out + ".json.tmp")
            env = dict(os.environ, PYTHONPATH=os.path.abspath(root), NUMBA_NUM_THREADS="1")
            with open(out + ".log", "w") as log:
                subprocess.run([sys.executable, "-c", code], cwd=root, env=env, stdout=log, stderr=log, check=True)
            os.replace(out + ".json.tmp", out + ".json")


def ledger_closure(h5md_path):
    """max_t |E_total(t) - E_total(0)| over the energy that moved (dissipated + |boundary work| at the end),
    from the run's H5MD energy observables."""
    import h5py
    import numpy as np

    if not os.path.exists(h5md_path):
        return None
    with h5py.File(h5md_path, "r") as f:
        g = f["observables/energy"]
        ch = {k: np.asarray(g[k]["value"]) for k in g}
    work = ch.pop("boundary_work", 0.0)
    total = sum(ch.values()) - work
    moved = sum(ch[k][-1] for k in ch if k.startswith("dissipated")) + abs(np.ravel(work)[-1])
    return float(np.max(np.abs(total - total[0])) / moved)


def table(args):
    rows = []
    for path in sorted(glob.glob(os.path.join(args.dir, "old", "s*.json")),
                       key=lambda p: int(os.path.basename(p)[1:-5])):
        seed = int(os.path.basename(path)[1:-5])
        new = os.path.join(args.dir, "new" if os.path.isdir(os.path.join(args.dir, "new")) else "k2", f"s{seed}.json")
        if not os.path.exists(new):
            continue
        a, b = json.load(open(path)), json.load(open(new))
        for d, p in ((a, path), (b, new)):
            if "ledger_closure" not in d:
                d["ledger_closure"] = ledger_closure(p[:-5] + ".h5md")
        rows.append((seed, a, b))
    out = {"seeds": [r[0] for r in rows], "quantities": {}}
    for key, norm, label in KEYS:
        def val(d):
            v = d.get(key)
            if v is None:
                return None
            return v / d[norm] if norm else v
        pairs = [(val(a), val(b)) for _, a, b in rows if val(a) is not None and val(b) is not None]
        if len(pairs) < 2:
            continue
        n = len(pairs)
        diffs = [b - a for a, b in pairs]
        mean = lambda xs: sum(xs) / len(xs)
        sd = lambda xs: math.sqrt(sum((x - mean(xs)) ** 2 for x in xs) / (len(xs) - 1))
        md, sdd = mean(diffs), sd(diffs)
        half = t95(n) * sdd / math.sqrt(n)
        q = dict(label=label, n=n, old_mean=mean([a for a, _ in pairs]), old_sd=sd([a for a, _ in pairs]),
                 new_mean=mean([b for _, b in pairs]), new_sd=sd([b for _, b in pairs]),
                 paired_difference=md, ci95=[md - half, md + half], holds_zero=(md - half) <= 0.0 <= (md + half),
                 per_seed=[[s, a, b] for (s, _, _), (a, b) in zip(rows, pairs)])
        out["quantities"][key] = q
        print(f"{label}: old {q['old_mean']:.4g} +- {q['old_sd']:.2g} (s.d.), new {q['new_mean']:.4g} +- "
              f"{q['new_sd']:.2g}; paired new - old {md:+.4g} [{md - half:+.4g}, {md + half:+.4g}] (95 % t, n = {n}): "
              f"{'holds 0' if q['holds_zero'] else 'EXCLUDES 0'}")
    if args.json:
        with open(args.json + ".tmp", "w") as fh:
            json.dump(out, fh, indent=1)
        os.replace(args.json + ".tmp", args.json)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--old", required=True)
    r.add_argument("--new", required=True)
    r.add_argument("--seeds", type=int, default=10)
    r.add_argument("--out", required=True)
    t = sub.add_parser("table")
    t.add_argument("dir")
    t.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    return run(a) if a.cmd == "run" else table(a)


if __name__ == "__main__":
    main()
