"""Physics validation runs behind docs/tensile.md (and tests/test_validation.py).

    python benchmarks/tensile_validation.py stretch --n 1024 --phi-init 0.2 --seeds 1 2 3
    python benchmarks/tensile_validation.py compress --n 1024 --seed 1 --rate 1e-5 --beta 0.25
    python benchmarks/tensile_validation.py figures

Results go to benchmarks/results/validation/*.json, figures to docs/img/tensile_*.png.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
RES = os.path.join(HERE, "results", "validation")
IMG = os.path.join(HERE, "..", "docs", "img")
STATES = os.path.join(HERE, "results", "states")  # compressed states (large; not committed)


def _state_dir(states_dir, n, seed, rate, beta):
    return os.path.join(states_dir or STATES, f"n{n}_s{seed}_cv{rate}_b{beta}")


def stretch(n, phi_init, seed, v_b=1.0, rate=1e-5, beta=0.25, out_dir=RES, threads=None, from_state=False,
            states_dir=None):
    from granular_fw.protocol.tensile import TensileConfig, read_state_info, run_tensile, state_path

    os.makedirs(out_dir, exist_ok=True)
    state = None
    if from_state:  # the state written by `compress --states` with the same n, seed, rate and beta
        state = state_path(_state_dir(states_dir, n, seed, rate, beta), phi_init)
    cfg = TensileConfig(n=n, phi_init=phi_init, seed=seed, boundary_speed=v_b, compression_rate=rate,
                        max_speed_ratio=beta, threads=threads, initial_state=state)
    tag = f"stretch_n{n}_phi{phi_init}_s{seed}_vb{v_b}" + (f"_cv{rate}_b{beta}" if from_state else "")
    res = run_tensile(cfg, out=os.path.join(out_dir, tag + ".h5"), plots=False)
    import h5py

    with h5py.File(os.path.join(out_dir, tag + ".h5")) as h:
        o = h["observables"]
        res["curve_step"] = o["tensile_stress/step"][()].tolist()
        res["curve_px"] = o["tensile_stress/value"][()].tolist()
        res["curve_phi"] = o["filling_factor/value"][()].tolist()
        res["energy"] = {k: o["energy"][k]["value"][()].tolist() for k in o["energy"]}
        res["energy_step"] = o["energy/total/step"][()].tolist()
    res["config"] = dict(n=n, phi_init=phi_init, seed=seed, v_b=v_b, rate=rate, beta=beta)
    if state is not None:
        info = read_state_info(state)
        res["config"]["initial_state"] = os.path.basename(os.path.dirname(state)) + "/" + os.path.basename(state)
        res["compression_steps"] = int(info["step"])
    with open(os.path.join(out_dir, tag + ".json"), "w") as fh:
        json.dump(res, fh)
    return res


def compress(n, seed, rate, beta, target=0.3, out_dir=RES, window=5000, states=(), states_dir=None):
    from granular_fw.protocol.tensile import TensileConfig, run_compress

    os.makedirs(out_dir, exist_ok=True)
    targets = sorted(set(states) | {target})
    cfg = TensileConfig(n=n, phi_init=max(targets), seed=seed, compression_rate=rate, max_speed_ratio=beta,
                        window=window)
    tag = f"compress_n{n}_s{seed}_cv{rate}_b{beta}"
    t0 = time.perf_counter()
    res = run_compress(cfg, targets, out=os.path.join(out_dir, tag + ".h5"),
                       states_dir=_state_dir(states_dir, n, seed, rate, beta) if states else None)
    r = res["records"]
    out = {"phi": r["filling_factor"].tolist(), "pressure": r["pressure"].tolist(), "steps": res["steps"],
           "wall_time_s": time.perf_counter() - t0, "config": dict(n=n, seed=seed, rate=rate, beta=beta)}
    with open(os.path.join(out_dir, tag + ".json"), "w") as fh:
        json.dump(out, fh)
    return out


RATE_EDGES = np.array([0.01, 0.02, 0.03, 0.05, 0.1, 0.2])


def binned_ratio(r, edges, blocks=4):
    """Per phi bin: mean of P / Eq. 9 over the windows in the bin, and a standard error from the spread
    of ``blocks`` consecutive sub-blocks (windows are correlated, so the naive error is too small)."""
    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9

    ice = gf.material("ice")
    phi, p = np.asarray(r["phi"]), np.asarray(r["pressure"])
    mean, err = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = np.flatnonzero((phi >= lo) & (phi < hi))
        if len(m) < blocks:
            mean.append(np.nan)
            err.append(np.nan)
            continue
        q = p[m] / compressive_strength_eq9(ice, phi[m])
        b = np.array([x.mean() for x in np.array_split(q, blocks)])
        mean.append(q.mean())
        err.append(b.std(ddof=1) / np.sqrt(blocks))
    return np.array(mean), np.array(err)


def _log_bins(lo, hi, per_decade):
    """Edges and centres of log-phi bins, ``per_decade`` per decade, over [lo, hi)."""
    e = np.logspace(np.log10(lo), np.log10(hi), int(round(per_decade * np.log10(hi / lo))) + 1)
    return e, np.sqrt(e[1:] * e[:-1])


def reduced_pressure(r, lo, hi, per_decade=20):
    """P / phi^3 in log-phi bins over [lo, hi): the bin mean of the window pressures divided by the bin
    centre cubed. NaN where a bin has no window."""
    phi, p = np.asarray(r["phi"]), np.asarray(r["pressure"])
    e, mid = _log_bins(lo, hi, per_decade)
    out = []
    for a, b, c in zip(e[:-1], e[1:], mid):
        m = (phi >= a) & (phi < b)
        out.append(np.mean(p[m]) / c**3 if m.any() else np.nan)
    return np.array(out)


def _ensemble_reduced(runs, lo, hi, per_decade):
    return np.nanmean([reduced_pressure(r, lo, hi, per_decade) for r in runs], axis=0)


def ensemble_checks(runs, lo=0.01, hi=0.1, per_decade=10):
    """Seed ensemble: the mean over runs of the bin-mean pressure in log-phi bins, then the slope of
    log P against log phi and the level against Eq. 9 (geometric mean of P / Eq. 9 over the bins)."""
    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9

    ice = gf.material("ice")
    mid = _log_bins(lo, hi, per_decade)[1]
    p = _ensemble_reduced(runs, lo, hi, per_decade) * mid**3
    ok = np.isfinite(p) & (p > 0)
    slope = float(np.polyfit(np.log(mid[ok]), np.log(p[ok]), 1)[0])
    level = float(np.exp(np.mean(np.log(p[ok] / compressive_strength_eq9(ice, mid[ok])))))
    return {"slope": slope, "level_over_eq9": level, "phi": mid.tolist(), "pressure": p.tolist(), "runs": len(runs)}


def _geometric_mean_ratio(a, b):
    """Geometric mean over bins of a / b and the standard error of that mean (bin-to-bin scatter)."""
    ok = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    if ok.sum() < 3:
        return np.nan, np.nan
    d = np.log(a[ok] / b[ok])
    return float(np.exp(d.mean())), float(np.exp(d.std(ddof=1) / np.sqrt(ok.sum())) - 1)


def rate_ratio(fast, slow, lo, hi, per_decade=20):
    """How much P(phi) changes between two compression rates over [lo, hi): the geometric mean over
    log-phi bins of P_fast / P_slow, and its standard error."""
    return _geometric_mean_ratio(reduced_pressure(fast, lo, hi, per_decade), reduced_pressure(slow, lo, hi, per_decade))


def ensemble_rate_ratio(fast_runs, slow_runs, lo, hi, per_decade=20):
    """rate_ratio on the seed-mean pressures of two ensembles (same seeds, two rates)."""
    return _geometric_mean_ratio(_ensemble_reduced(fast_runs, lo, hi, per_decade),
                                 _ensemble_reduced(slow_runs, lo, hi, per_decade))


def compression_checks(runs):
    """Slope of log P vs log phi over 0.01-0.1 and level against Eq. 9, per run."""
    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9

    ice = gf.material("ice")
    rows = []
    for r in runs:
        phi, p = np.asarray(r["phi"]), np.asarray(r["pressure"])
        m = (phi >= 0.01) & (phi <= 0.1) & (p > 0)
        slope = np.polyfit(np.log(phi[m]), np.log(p[m]), 1)[0] if m.sum() > 3 else np.nan
        ratio = np.exp(np.mean(np.log(p[m] / compressive_strength_eq9(ice, phi[m])))) if m.any() else np.nan
        bm, be = binned_ratio(r, RATE_EDGES)
        rows.append(dict(config=r["config"], slope=float(slope), level_over_eq9=float(ratio), steps=r["steps"],
                         wall_time_s=r["wall_time_s"], bin_edges=RATE_EDGES.tolist(),
                         bin_ratio_to_eq9=[round(float(x), 4) for x in bm], bin_error=[round(float(x), 4) for x in be]))
    return rows


RATE_RANGES = ((0.01, 0.03), (0.03, 0.1), (0.01, 0.1), (0.05, 0.3))


def rate_pairs(runs):
    """P_fast / P_slow for each halving of beta (same N and seed), over the RATE_RANGES."""
    out = []
    key = lambda r: (r["config"]["n"], r["config"]["seed"])
    for k in sorted({key(r) for r in runs}):
        grp = sorted((r for r in runs if key(r) == k), key=lambda r: -r["config"]["beta"])
        for f, sl in zip(grp[:-1], grp[1:]):
            row = {"n": k[0], "seed": k[1], "beta_fast": f["config"]["beta"], "beta_slow": sl["config"]["beta"]}
            for lo, hi in RATE_RANGES:
                row[f"{lo}-{hi}"] = [round(x, 4) for x in rate_ratio(f, sl, lo, hi)]
            out.append(row)
    return out


def _stretch_curve(r):
    """(phi, P_x) of the stretch part of a run (after the compression's last record)."""
    phi, px, steps = np.array(r["curve_phi"]), np.array(r["curve_px"]), np.array(r["curve_step"])
    s0 = r["steps"] - r["stretch_steps"] if "stretch_steps" in r else steps[np.argmax(phi)]
    sel = steps > s0
    return phi[sel], px[sel]


def _label(c):
    lab = f"N={c['n']}, $\\phi_{{init}}$={c['phi_init']:.3g}, seed {c['seed']}, $v_b$={c['v_b'] * 100:g} cm/s"
    return lab + f", $\\beta$={c['beta']:g}"


def figures():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9, tensile_strength_eq33

    ice = gf.material("ice")
    os.makedirs(IMG, exist_ok=True)
    st = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(RES, "stretch_*.json")))]
    if st:
        # every run on one scale, P_x / Eq. 33(phi_init) against phi / phi_init; a panel per phi_init
        from granular_fw.protocol.tensile import coarsen_windows

        groups = sorted({round(r["phi_init"], 2) for r in st})
        fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.4), sharey=True, squeeze=False)
        styles = {(0.25, 0.1): "-", (1.0, 1.0): "--", (1.0, 0.1): ":"}
        for ax, g in zip(axes[0], groups):
            for r in (r for r in st if round(r["phi_init"], 2) == g):
                c = r["config"]
                phi, px = _stretch_curve(r)
                col = f"C{c['seed'] - 1}"
                ls = styles.get((c["beta"], c["v_b"]), "-.")
                x, y = phi / r["phi_init"], px / r["eq33_prediction_Pa"]
                ax.plot(x, y, ls, color=col, lw=0.5, alpha=0.5)
                pm, phim, _ = coarsen_windows(px, phi, np.ones(len(px)), r["phi_init"])
                ax.plot(phim / r["phi_init"], pm / r["eq33_prediction_Pa"], ls, color=col, lw=2,
                        label=f"seed {c['seed']}, $v_b$ = {c['v_b'] * 100:g} cm/s, $\\beta$ = {c['beta']:g}")
            ax.axvspan(0.35, 0.65, color="0.92", zorder=0)
            ax.axhline(1.0, color="k", ls=":", lw=0.8)
            ax.invert_xaxis()
            ax.set_title(f"N = 1024, $\\phi_{{init}}$ = {g:g}", fontsize=9)
            ax.set_xlabel(r"$\phi / \phi_{init}$ (grey: 0.35-0.65, T19's peak near $\phi_{init}/2$)")
            ax.legend(fontsize=6, loc="lower center")
        axes[0][0].set_ylabel(r"$P_x$ / Eq. 33 $(0.12 F_c r_0^{-2} \phi_{init}^{1.8})$")
        fig.text(0.5, 0.005, "thin: 1e4-step windows; thick: merged to <= 10 % change of phi (T19 2.5, Fig. 3 right)",
                 ha="center", fontsize=7)
        fig.tight_layout(rect=(0, 0.03, 1, 1))
        fig.savefig(os.path.join(IMG, "tensile_px_phi.png"), dpi=130)
        plt.close(fig)
        # Fig. 9 analogue from the first slow run (or the first run)
        slow = [r for r in st if r["config"].get("initial_state")] or st
        r = slow[0]
        e = {k: np.array(v) for k, v in r["energy"].items()}
        estep = np.array(r["energy_step"])
        cstep, cphi = np.array(r["curve_step"]), np.array(r["curve_phi"])
        s0 = r["steps"] - r["stretch_steps"] if "stretch_steps" in r else cstep[np.argmax(cphi)]
        m = estep >= s0
        phi_e = np.interp(estep[m], cstep, cphi)
        fig, ax = plt.subplots(figsize=(6, 4.2))
        tot = 0
        for ch in ("normal", "sliding", "rolling", "twisting", "damping"):
            y = e["dissipated_" + ch][m] - e["dissipated_" + ch][m][0]
            tot = tot + y
            ax.plot(phi_e, np.where(y > 0, y, np.nan), label=ch)
        ax.plot(phi_e, tot, "k", label="total")
        ax.axvline(r["phi_at_peak"], color="gray", lw=0.8)
        ax.set_yscale("log")
        ax.invert_xaxis()
        ax.set_title(_label(r["config"] | {"phi_init": r["phi_init"]}), fontsize=7)
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel("energy dissipated since the stretch began [J]")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(IMG, "tensile_dissipation.png"), dpi=130)
        plt.close(fig)
    cp = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(RES, "compress_*.json")))]
    if cp:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
        for r in cp:
            phi, p = np.array(r["phi"]), np.array(r["pressure"])
            ok = p > 0
            c = r["config"]
            lab = f"N={c['n']}, seed {c['seed']}, C_v={c['rate']:g}, $\\beta$={c['beta']:g}"
            ax.loglog(phi[ok], p[ok], ".", ms=2, label=lab)
            m, e = binned_ratio(r, RATE_EDGES)
            mid = np.sqrt(RATE_EDGES[1:] * RATE_EDGES[:-1]) * (1 + 0.03 * (np.log2(c["beta"]) + 2))
            bx.errorbar(mid, m, e, marker="o", ms=3, capsize=2, lw=1, label=lab)
        g = np.logspace(-2.3, np.log10(0.3), 50)
        ax.loglog(g, compressive_strength_eq9(ice, g), "y-", label="Eq. 9, E_roll of T19 Eq. 1")
        ax.loglog(g, compressive_strength_eq9(ice, g, "w07"), "y:", label="Eq. 9, E_roll of W07 (half)")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel("compressive pressure [Pa] (5000-step windows)")
        ax.legend(fontsize=6)
        bx.axhline(1.0, color="y")
        bx.set_xscale("log")
        bx.set_xlabel(r"$\phi$ (bins)")
        bx.set_ylabel("P / Eq. 9 (bin mean, block-average error)")
        fig.tight_layout()
        fig.savefig(os.path.join(IMG, "compress_p_phi.png"), dpi=130)
        plt.close(fig)
    keys = ("phi_init", "tensile_strength_Pa", "phi_at_peak_over_phi_init", "tensile_strength_coarse_Pa",
            "phi_at_peak_coarse_over_phi_init", "eq33_prediction_Pa", "ratio_to_eq33", "steps", "stretch_steps",
            "particle_steps", "wall_time_s")
    summary = {"stretch": [{k: r[k] for k in keys if k in r} | {"config": r["config"]} for r in st],
               "compress": compression_checks(cp), "rate_pairs": rate_pairs(cp)}
    with open(os.path.join(RES, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    print(json.dumps(summary, indent=1))


def _coarse(r):
    """(coarse P_max, its phi / phi_init): windows merged to <= 10 % phi change (T19 Fig. 3 right);
    recomputed from the stored curve for runs that predate the field."""
    if "tensile_strength_coarse_Pa" in r:
        return r["tensile_strength_coarse_Pa"], r["phi_at_peak_coarse_over_phi_init"]
    from granular_fw.protocol.tensile import coarsen_windows

    phi, px = _stretch_curve(r)
    pm, phim, _ = coarsen_windows(px, phi, np.ones(len(px)), r["phi_init"])
    k = int(np.argmax(pm))
    return float(pm[k]), float(phim[k] / r["phi_init"])


def tables():
    """Markdown tables for docs/tensile.md from the result JSONs."""
    st = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(RES, "stretch_*.json")))]
    print("| N | phi_init | seed | v_b [cm/s] | compression (C_v, beta) | P_max [Pa] | / Eq. 33 | phi_peak/phi_init "
          "| coarse P_max / Eq. 33 | coarse phi_peak/phi_init | stretch steps | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(st, key=lambda r: (r["config"]["n"], round(r["phi_init"], 2), r["config"]["v_b"],
                                       -r["config"]["beta"], r["config"]["seed"])):
        c = r["config"]
        cp_, cphi = _coarse(r)
        cr = cp_ / r["eq33_prediction_Pa"]
        print(f"| {c['n']} | {r['phi_init']:.3f} | {c['seed']} | {c['v_b'] * 100:g} | {c['rate']:g}, {c['beta']:g} "
              f"| {r['tensile_strength_Pa']:.3g} | {r['ratio_to_eq33']:.2f} | {r['phi_at_peak_over_phi_init']:.3f} "
              f"| {cr:.2f} | {cphi:.3f} "
              f"| {r.get('stretch_steps', r['steps'] - r['curve_step'][int(np.argmax(r['curve_phi']))]):,} "
              f"| {r['wall_time_s']:.0f} |")
    cp = [json.load(open(f)) for f in sorted(glob.glob(os.path.join(RES, "compress_*.json")))]
    print()
    print("| seed | C_v | beta | slope 0.01-0.1 | level / Eq. 9 | " + " | ".join(
        f"{a:g}-{b:g}" for a, b in zip(RATE_EDGES[:-1], RATE_EDGES[1:])) + " | steps |")
    print("|---" * (6 + len(RATE_EDGES) - 1) + "|")
    for c in sorted(compression_checks(cp), key=lambda c: (c["config"]["seed"], -c["config"]["beta"])):
        cells = " | ".join("-" if not np.isfinite(m) else f"{m:.2f} ± {e:.2f}"
                           for m, e in zip(c["bin_ratio_to_eq9"], c["bin_error"]))
        print(f"| {c['config']['seed']} | {c['config']['rate']:g} | {c['config']['beta']:g} | {c['slope']:.2f} "
              f"| {c['level_over_eq9']:.2f} | {cells} | {c['steps']:,} |")
    print()
    print("| seed | beta: fast -> slow | " + " | ".join(f"{a:g}-{b:g}" for a, b in RATE_RANGES) + " |")
    print("|---" * (2 + len(RATE_RANGES)) + "|")
    for r in rate_pairs(cp):
        cells = " | ".join("-" if not np.isfinite(r[f"{a}-{b}"][0]) else f"{r[f'{a}-{b}'][0]:.2f} ± {r[f'{a}-{b}'][1]:.2f}"
                           for a, b in RATE_RANGES)
        print(f"| {r['seed']} | {r['beta_fast']:g} -> {r['beta_slow']:g} | {cells} |")


def main(argv=None):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("stretch")
    s.add_argument("--n", type=int, default=1024)
    s.add_argument("--phi-init", type=float, default=0.2)
    s.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    s.add_argument("--v-b", type=float, default=1.0)
    s.add_argument("--rate", type=float, default=1e-5)
    s.add_argument("--beta", type=float, default=0.25)
    s.add_argument("--from-state", action="store_true", help="stretch the state saved by `compress --states`")
    s.add_argument("--threads", type=int, default=None)
    c = sub.add_parser("compress")
    c.add_argument("--n", type=int, default=1024)
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--rate", type=float, default=1e-5)
    c.add_argument("--beta", type=float, default=0.25)
    c.add_argument("--target", type=float, default=0.3)
    c.add_argument("--states", type=float, nargs="*", default=(), help="save the full state at these phi")
    sub.add_parser("figures")
    sub.add_parser("tables")
    a = ap.parse_args(argv)
    if a.cmd == "stretch":
        for seed in a.seeds:
            r = stretch(a.n, a.phi_init, seed, a.v_b, a.rate, a.beta, threads=a.threads, from_state=a.from_state)
            print(seed, r["tensile_strength_Pa"], r["phi_at_peak_over_phi_init"], r["ratio_to_eq33"], r["wall_time_s"])
    elif a.cmd == "compress":
        r = compress(a.n, a.seed, a.rate, a.beta, a.target, states=a.states)
        print(compression_checks([r]))
    elif a.cmd == "tables":
        tables()
    else:
        figures()
    return 0


if __name__ == "__main__":
    sys.exit(main())
