"""The main job with default flags, changing one physical parameter per row (issue 8's table).

    python benchmarks/main_job_rows.py run [--workers 2] [--rows NAME ...]
    python benchmarks/main_job_rows.py table
    python benchmarks/main_job_rows.py compression --rows seed_4 prespan_uncapped_seed_4   # P(phi) of the compression

Each row is ``granular-fw tensile`` with its defaults except the named setting (N = 1024, seed 1). The rows
were run before the stop rule moved to averaging windows (ce42f8b), i.e. with ``stop_phi_change = None``;
rerunning a row now uses the current rule (the ``*_stop_groups`` rows compare the two). Results
go to benchmarks/results/main_job_rows/<row>.json (small, committed); the H5MD files and checkpoints
stay in benchmarks/results/main_job_rows/runs/ (ignored), so a killed run resumes where it stopped.
A row passes when P_max (<= 10 % phi windows) is within 1.5x of Eq. 33 and the peak lies in
[0.35, 0.75] phi_init.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "results", "main_job_rows")

# row name -> the one setting that differs from the defaults (TensileConfig keys, SI)
ROWS = {
    "default": {},
    "gamma_50mJ": {"surface_energy": 0.05},
    "gamma_25mJ": {"surface_energy": 0.025},
    "xi_2A": {"critical_rolling_displacement": 2e-10},
    "xi_32A": {"critical_rolling_displacement": 32e-10},
    "r0_0.3um": {"radius": 0.3e-6},
    "r0_0.9um": {"radius": 0.9e-6},
    "silicate_0.6um": {"material": "silicate", "radius": 0.6e-6},
    # the measured check behind the default v_b = 0.2 c_s,eff: half of it gives the same P_max
    "vb_ratio_0.1": {"boundary_speed_ratio": 0.1},
    # the fast-forwarded compression start against the loose isolated cube: the same P_max
    "isolated_start": {"compression_start": "isolated"},
    # silicate's low P_max: is it the stretch speed or the compression rate?
    "silicate_vb_ratio_0.1": {"material": "silicate", "radius": 0.6e-6, "boundary_speed_ratio": 0.1},
    "silicate_beta_0.25": {"material": "silicate", "radius": 0.6e-6, "max_speed_ratio": 0.25},
    "seed_2": {"seed": 2},
    "seed_3": {"seed": 3},
    "isolated_start_seed_2": {"compression_start": "isolated", "seed": 2},
    "isolated_start_seed_3": {"compression_start": "isolated", "seed": 3},
    # gamma = 50 mJ m^-2 and silicate: seed scatter or a real shortfall?
    "gamma_50mJ_seed_2": {"surface_energy": 0.05, "seed": 2},
    "gamma_50mJ_seed_3": {"surface_energy": 0.05, "seed": 3},
    "silicate_seed_2": {"material": "silicate", "radius": 0.6e-6, "seed": 2},
    "silicate_seed_3": {"material": "silicate", "radius": 0.6e-6, "seed": 3},
    # silicate's kinetic energy during the stretch is 10x ice's (relative to the work done): is the
    # shortfall the weak normal damping k_n = 0.01?
    "xi_2A_seed_2": {"critical_rolling_displacement": 2e-10, "seed": 2},
    "xi_2A_seed_3": {"critical_rolling_displacement": 2e-10, "seed": 3},
    "xi_32A_seed_2": {"critical_rolling_displacement": 32e-10, "seed": 2},
    "xi_32A_seed_3": {"critical_rolling_displacement": 32e-10, "seed": 3},
    # is the xi_crit trend at N = 1024 a finite-size effect (a handful of load-bearing chains)?
    "xi_32A_n4096": {"critical_rolling_displacement": 32e-10, "n": 4096},
    "xi_2A_n4096": {"critical_rolling_displacement": 2e-10, "n": 4096},
    # or a rate effect of v_b = 0.2 c_s,eff (c_s,eff ~ xi^1/2)? T19's own 10 cm/s for both
    "xi_32A_vb_10cm": {"critical_rolling_displacement": 32e-10, "boundary_speed": 0.1},
    "xi_2A_vb_10cm": {"critical_rolling_displacement": 2e-10, "boundary_speed": 0.1},
    "gamma_25mJ_seed_2": {"surface_energy": 0.025, "seed": 2},
    "gamma_25mJ_seed_3": {"surface_energy": 0.025, "seed": 3},
    "r0_0.3um_seed_2": {"radius": 0.3e-6, "seed": 2},
    "r0_0.3um_seed_3": {"radius": 0.3e-6, "seed": 3},
    # the stop rule on averaging windows (stop_phi_change = 0.1, ce42f8b) against the rows above, run with
    # the rule of 3 stress windows: seed 3 was stopped in a sawtooth dip at 0.42 phi_init
    "r0_0.9um_stop_groups": {"radius": 0.9e-6, "stop_phi_change": 0.1},
    "r0_0.9um_seed_2_stop_groups": {"radius": 0.9e-6, "seed": 2, "stop_phi_change": 0.1},
    "r0_0.9um_seed_3_stop_groups": {"radius": 0.9e-6, "seed": 3, "stop_phi_change": 0.1},
    "seed_2_stop_groups": {"seed": 2, "stop_phi_change": 0.1},
    "r0_0.9um_seed_2": {"radius": 0.9e-6, "seed": 2},
    "r0_0.9um_seed_3": {"radius": 0.9e-6, "seed": 3},
    # T19 stretched at v_b = 10 cm/s throughout: 0.41 c_s,eff at r0 = 0.9 um, 0.64 c_s,eff for silicate
    "r0_0.9um_vb_10cm": {"radius": 0.9e-6, "boundary_speed": 0.1},
    "silicate_vb_10cm": {"material": "silicate", "radius": 0.6e-6, "boundary_speed": 0.1},
    "silicate_kn_0.1": {"material": "silicate", "radius": 0.6e-6, "damping_coefficient": 0.1},
    # r0 = 0.9 um is the one row below 1/1.5 on its 3-seed mean: more seeds, and N = 4096 for the
    # finite-size question (at N = 1024 the stress is a sawtooth of single chains)
    "r0_0.9um_seed_4": {"radius": 0.9e-6, "seed": 4},
    "r0_0.9um_seed_5": {"radius": 0.9e-6, "seed": 5},
    "r0_0.9um_n4096": {"radius": 0.9e-6, "n": 4096},
    # issue 11: no face-speed cap before the network spans the box (beta = 9, near C_v / t_c there; 0.3
    # c_s,eff once it spans): ~60 % of the default compression's steps are spent before spanning
    "prespan_uncapped": {"max_speed_ratio": 9.0},
    "prespan_uncapped_seed_2": {"max_speed_ratio": 9.0, "seed": 2},
    "prespan_uncapped_seed_3": {"max_speed_ratio": 9.0, "seed": 3},
    "prespan_uncapped_seed_4": {"max_speed_ratio": 9.0, "seed": 4},
    "prespan_uncapped_seed_5": {"max_speed_ratio": 9.0, "seed": 5},
    # is P_max / (F_c / r0^2) a function of xi_crit / r0? r0 = 0.9 um rises late and peaks at ~0.55 x Eq. 33; T19's
    # Eq. 33 has no xi_crit. Same xi_crit / r0 as r0 = 0.9 um at r0 = 0.1 um, and the fiducial xi_crit / r0 at 0.9 um
    "xi_0.89A": {"critical_rolling_displacement": 8e-10 / 9},
    "xi_0.89A_seed_2": {"critical_rolling_displacement": 8e-10 / 9, "seed": 2},
    "xi_0.89A_seed_3": {"critical_rolling_displacement": 8e-10 / 9, "seed": 3},
    "r0_0.9um_xi_72A": {"radius": 0.9e-6, "critical_rolling_displacement": 72e-10},
    "r0_0.9um_xi_72A_seed_2": {"radius": 0.9e-6, "critical_rolling_displacement": 72e-10, "seed": 2},
    "r0_0.9um_xi_72A_seed_3": {"radius": 0.9e-6, "critical_rolling_displacement": 72e-10, "seed": 3},
    "xi_0.89A_seed_4": {"critical_rolling_displacement": 8e-10 / 9, "seed": 4},
    "xi_0.89A_seed_5": {"critical_rolling_displacement": 8e-10 / 9, "seed": 5},
    "r0_0.9um_xi_72A_seed_4": {"radius": 0.9e-6, "critical_rolling_displacement": 72e-10, "seed": 4},
    "r0_0.9um_xi_72A_seed_5": {"radius": 0.9e-6, "critical_rolling_displacement": 72e-10, "seed": 5},
    "seed_4": {"seed": 4},
    "seed_5": {"seed": 5},
}

# issue 8's rows and the row names that run each at seeds 1, 2, 3 (the current defaults)
ISSUE_ROWS = {
    "ice r0 = 0.1 um (default)": ["default", "seed_2", "seed_3", "seed_4", "seed_5"],
    "ice r0 = 0.1 um, no face-speed cap before spanning": ["prespan_uncapped", "prespan_uncapped_seed_2",
                                                           "prespan_uncapped_seed_3", "prespan_uncapped_seed_4",
                                                           "prespan_uncapped_seed_5"],
    "ice r0 = 0.3 um": ["r0_0.3um", "r0_0.3um_seed_2", "r0_0.3um_seed_3"],
    "ice r0 = 0.9 um": ["r0_0.9um", "r0_0.9um_seed_2", "r0_0.9um_seed_3"],
    "ice r0 = 0.9 um, stop on averaging windows": ["r0_0.9um_stop_groups", "r0_0.9um_seed_2_stop_groups",
                                                   "r0_0.9um_seed_3_stop_groups", "r0_0.9um_seed_4",
                                                   "r0_0.9um_seed_5"],
    "gamma = 50 mJ m^-2": ["gamma_50mJ", "gamma_50mJ_seed_2", "gamma_50mJ_seed_3"],
    "gamma = 25 mJ m^-2": ["gamma_25mJ", "gamma_25mJ_seed_2", "gamma_25mJ_seed_3"],
    "xi_crit = 2 A": ["xi_2A", "xi_2A_seed_2", "xi_2A_seed_3"],
    "xi_crit = 32 A": ["xi_32A", "xi_32A_seed_2", "xi_32A_seed_3"],
    "silicate r0 = 0.6 um": ["silicate_0.6um", "silicate_seed_2", "silicate_seed_3"],
    # not issue 8 rows: the xi_crit / r0 check of the r0 = 0.9 um shortfall
    "ice r0 = 0.1 um, xi_crit = 0.89 A (xi_crit / r0 of r0 = 0.9 um)": ["xi_0.89A", "xi_0.89A_seed_2", "xi_0.89A_seed_3",
                                                                          "xi_0.89A_seed_4", "xi_0.89A_seed_5"],
    "ice r0 = 0.9 um, xi_crit = 72 A (the fiducial xi_crit / r0)": ["r0_0.9um_xi_72A", "r0_0.9um_xi_72A_seed_2",
                                                                  "r0_0.9um_xi_72A_seed_3", "r0_0.9um_xi_72A_seed_4",
                                                                  "r0_0.9um_xi_72A_seed_5"],
}

# issue 8's eight rows, each over seeds 1-3 (the validation test's parameters; a row passes on its mean)
ISSUE8_GROUPS = {label: ISSUE_ROWS[label][:3] for label in (
    "ice r0 = 0.1 um (default)", "gamma = 50 mJ m^-2", "gamma = 25 mJ m^-2", "xi_crit = 2 A", "xi_crit = 32 A",
    "ice r0 = 0.3 um", "ice r0 = 0.9 um", "silicate r0 = 0.6 um")}

PASS_RATIO = 1.5
PEAK_RANGE = (0.35, 0.75)


def passes(res) -> bool:
    r = res["tensile_strength_coarse_Pa"] / res["eq33_prediction_Pa"]
    return (1 / PASS_RATIO <= r <= PASS_RATIO
            and PEAK_RANGE[0] <= res["phi_at_peak_coarse_over_phi_init"] <= PEAK_RANGE[1])


def run_row(name: str) -> dict:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import warnings

    from granular_fw.protocol.tensile import TensileConfig, run_tensile

    os.makedirs(os.path.join(OUT, "runs"), exist_ok=True)
    cfg = TensileConfig(**ROWS[name])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with open(os.path.join(OUT, "runs", name + ".log"), "a") as log:
            res = run_tensile(cfg, out=os.path.join(OUT, "runs", name + ".h5"), checkpoint_every=100_000,
                              plots=False, log_stream=log)
    res["row"] = name
    res["setting"] = ROWS[name]
    res["warnings"] = sorted({str(w.message) for w in caught})
    res["passes"] = passes(res)
    tmp = os.path.join(OUT, name + ".json.tmp")
    with open(tmp, "w") as fh:
        json.dump(res, fh, indent=1)
    os.replace(tmp, os.path.join(OUT, name + ".json"))
    return res


def table(out=OUT) -> str:
    lines = ["| row | P_max [Pa] | Eq. 33 [Pa] | ratio | peak φ/φ_init | v_b [m/s] | v_b/c_s,eff | quasi-static | "
             "window | steps | wall [s] | passes |", "|" + "---|" * 12]
    for name in ROWS:
        p = os.path.join(out, name + ".json")
        if not os.path.exists(p):
            continue
        r = json.load(open(p))
        lines.append(
            f"| {name} | {r['tensile_strength_coarse_Pa']:.4g} | {r['eq33_prediction_Pa']:.4g} | "
            f"{r['tensile_strength_coarse_Pa'] / r['eq33_prediction_Pa']:.2f} | {r['phi_at_peak_coarse_over_phi_init']:.2f} | "
            f"{r['boundary_speed_m_s']:.3g} | {r['boundary_speed_over_sound_speed']:.2f} | {r['quasi_static']} | "
            f"{r['window_steps']} | {r['steps']:,} | {r['wall_time_s']:.0f} | {'yes' if r['passes'] else 'NO'} |")
    return "\n".join(lines)


def _ratio(r):
    return r["tensile_strength_coarse_Pa"] / r["eq33_prediction_Pa"]


def summary(out=OUT) -> str:
    """Issue 8's rows over the seeds run: each seed's ratio to Eq. 33, their mean and s.d.; a row passes
    on its mean (T19's own value of a parameter set is the mean over seeds) and on every seed's peak."""
    import statistics

    lines = ["| row | seeds | ratio to Eq. 33 per seed | mean | s.d. | peak phi/phi_init | every seed passes | "
             "mean passes | stress windows per averaging window | mean ratio on the stress windows |",
             "|" + "---|" * 10]
    for label, names in ISSUE_ROWS.items():
        rs = [json.load(open(os.path.join(out, n + ".json"))) for n in names
              if os.path.exists(os.path.join(out, n + ".json"))]
        if not rs:
            continue
        q = [_ratio(r) for r in rs]
        peaks = [r["phi_at_peak_coarse_over_phi_init"] for r in rs]
        mean = statistics.fmean(q)
        sd = statistics.stdev(q) if len(q) > 1 else float("nan")
        peak_ok = all(PEAK_RANGE[0] <= p <= PEAK_RANGE[1] for p in peaks)
        ok = 1 / PASS_RATIO <= mean <= PASS_RATIO and peak_ok
        lines.append(f"| {label} | {len(rs)} | {' / '.join(f'{x:.2f}' for x in q)} | {mean:.2f} | "
                     f"{'' if sd != sd else f'{sd:.2f}'} | {' / '.join(f'{p:.2f}' for p in peaks)} | "
                     f"{'yes' if all(r['passes'] for r in rs) else 'NO'} | {'yes' if ok else 'NO'} | "
                     f"{' / '.join(sorted({str(r['coarse_window_steps'] // r['window_steps']) for r in rs}))} | "
                     f"{statistics.fmean(r['ratio_to_eq33'] for r in rs):.2f} |")
    return "\n".join(lines)


def compression_pressure(names, phis=(0.03, 0.04, 0.05, 0.07, 0.09), out=OUT) -> str:
    """P (the isotropic virial pressure, full 1e4-step windows) of the compression at the filling factors
    ``phis``, log-interpolated, from each row's H5MD file in ``out``/runs (kept locally, not committed)."""
    import h5py
    import numpy as np

    lines = ["| row | " + " | ".join(f"P at phi = {x:g} [Pa]" for x in phis) + " |", "|" + "---|" * (len(phis) + 1)]
    for name in names:
        path = os.path.join(out, "runs", name + ".h5")
        if not os.path.exists(path):
            continue
        with h5py.File(path, "r") as f:
            phi = f["observables/filling_factor/value"][:]
            pres = f["observables/pressure/value"][:]
            win = f["observables/window_steps/value"][:]
        k = int(np.argmax(phi)) + 1  # the compression: up to the first maximum of phi
        ok = (win[:k] == win[:k].max()) & (pres[:k] > 0)
        vals = np.exp(np.interp(np.log(phis), np.log(phi[:k][ok]), np.log(pres[:k][ok]), left=np.nan, right=np.nan))
        lines.append(f"| {name} | " + " | ".join("" if v != v else f"{v:.3g}" for v in vals) + " |")
    return "\n".join(lines)


def _xi_over_r0(res) -> float:
    """xi_crit / r0 of a row's run, from its recorded settings (the material's xi_crit unless overridden)."""
    from granular_fw.materials import material

    st = res["setting"]
    xi = st.get("critical_rolling_displacement", material(st.get("material", "ice")).critical_rolling_displacement)
    return xi / st.get("radius", material(st.get("material", "ice")).radius)


def _stretch_series(name, out=OUT):
    """(the row's JSON, phi / phi_init, P_x) of the stretch's 1e4-step windows, from the row's H5MD file in
    ``out``/runs (kept locally, not committed), or None where the file is missing or is not the JSON's run."""
    import h5py
    import numpy as np

    path, js = os.path.join(out, "runs", name + ".h5"), os.path.join(out, name + ".json")
    if not (os.path.exists(path) and os.path.exists(js)):
        return None
    with open(js) as fh:
        res = json.load(fh)
    with h5py.File(path, "r") as f:
        o = f["observables"]
        steps, px, phi = (o[k][:] for k in ("tensile_stress/step", "tensile_stress/value", "filling_factor/value"))
    m = steps > res["steps"] - res["stretch_steps"]  # the stretch is the last stage
    if not np.isclose(px[m].max(), res["tensile_strength_Pa"], rtol=1e-9, atol=0):
        print(f"{name}: its H5MD file is not the run of its JSON (peak {px[m].max():.6g} against "
              f"{res['tensile_strength_Pa']:.6g} Pa); left out", file=sys.stderr)
        return None
    return res, phi[m] / res["phi_init"], px[m]


def stretch_curves(groups, edges=tuple(round(0.3 + 0.05 * i, 2) for i in range(15)), out=OUT) -> str:
    """The stretch's P_x / Eq. 33 against phi / phi_init (the mean of the 1e4-step windows in each bin of
    phi / phi_init, then the mean over a group's seeds): the shape of the stress-strain curve, which the
    single number P_max hides."""
    import numpy as np

    centres = [0.5 * (a + b) for a, b in zip(edges[:-1], edges[1:])]
    lines = ["| rows (seeds) | " + " | ".join(f"{c:.3g}" for c in centres) + " | max |",
             "|" + "---|" * (len(centres) + 2)]
    for label, names in groups.items():
        curves = []
        for series in filter(None, (_stretch_series(n, out) for n in names)):
            res, x, px = series
            idx = np.digitize(x, edges) - 1
            curves.append([px[idx == i].mean() / res["eq33_prediction_Pa"] if (idx == i).any() else np.nan
                           for i in range(len(centres))])
        if not curves:
            continue
        with np.errstate(all="ignore"):
            mean = np.nanmean(np.array(curves), axis=0)
        lines.append(f"| {label} ({len(curves)}) | " + " | ".join("" if v != v else f"{v:.2f}" for v in mean)
                     + f" | {np.nanmax(mean):.2f} |")
    return "\n".join(lines)


def plot_curves(groups, path, out=OUT):
    """Two panels: P_x / Eq. 33 and P_x / Eq. 9 against phi / phi_init, one line per run (10^4-step windows,
    smoothed over 5 windows), coloured by xi_crit / r0: the breaking and the rolling scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("viridis")
    lo, hi = np.log(8e-4), np.log(4e-2)
    for label, names in groups.items():
        for k, series in enumerate(filter(None, (_stretch_series(n, out) for n in names))):
            res, x, px = series
            c = cmap((np.log(_xi_over_r0(res)) - lo) / (hi - lo))
            sm = np.convolve(px, np.ones(5) / 5, mode="same")
            for ax, scale in zip(axes, (res["eq33_prediction_Pa"], res["compressive_strength_eq9_Pa"])):
                ax.plot(x, sm / scale, color=c, lw=0.8, alpha=0.8, label=label if k == 0 and ax is axes[0] else None)
    for ax, name in zip(axes, ("Eq. 33 (breaking, ~ F_c / r0^2)", "Eq. 9 (rolling, ~ E_roll / r0^3)")):
        ax.set_xlabel("phi / phi_init")
        ax.set_ylabel(f"P_x / {name.split(' (')[0]}")
        ax.set_title(f"stress against {name}", fontsize=9)
        ax.invert_xaxis()
    axes[1].set_yscale("log")
    axes[1].set_ylim(0.1, None)
    sc = plt.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.LogNorm(vmin=np.exp(lo), vmax=np.exp(hi)))
    fig.colorbar(sc, ax=axes, label="xi_crit / r0")
    axes[0].legend(fontsize=6, loc="upper left")
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def dissipation_shares(names, segments=((0.75, 0.9), (0.4, 0.6)), out=OUT) -> str:
    """Which mechanism dissipates the work of the stretch, in two ranges of phi / phi_init (before the
    peak, and around it): each channel's share of the energy dissipated there, from the ledger series of
    the rows' H5MD files (T19 Fig. 9's channels)."""
    import h5py
    import numpy as np

    chans = ("rolling", "twisting", "sliding", "normal", "damping")
    head = " | ".join(f"{c} {lo:g}-{hi:g}" for lo, hi in segments for c in chans)
    lines = [f"| row | {head} |", "|" + "---|" * (1 + len(chans) * len(segments))]
    for name in names:
        series = _stretch_series(name, out)
        if series is None:
            continue
        res = series[0]
        with h5py.File(os.path.join(out, "runs", name + ".h5"), "r") as f:
            e = f["observables/energy"]
            st = e["total/step"][:]
            x = np.interp(st, f["observables/filling_factor/step"][:], f["observables/filling_factor/value"][:]) / res["phi_init"]
            d = {c: e[f"dissipated_{c}/value"][:] for c in chans}
        cells = []
        for lo, hi in segments:
            sel = np.flatnonzero((st > res["steps"] - res["stretch_steps"]) & (x >= lo) & (x <= hi))
            inc = {c: (d[c][sel[-1]] - d[c][sel[0]]) if len(sel) > 1 else np.nan for c in chans}
            tot = sum(inc.values())
            cells += [f"{inc[c] / tot:.2f}" if tot > 0 else "" for c in chans]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# groups that repeat another's runs under an earlier rule or another compression: kept out of the fit
FIT_EXCLUDE = ("ice r0 = 0.9 um", "ice r0 = 0.1 um, no face-speed cap before spanning")


def stress_scales(groups, early=(0.75, 0.9), out=OUT, fit_exclude=FIT_EXCLUDE) -> str:
    """The two stress scales of a stretch, per row group: the early stress (the mean P_x while phi / phi_init
    is in ``early``, i.e. before any contact breaks in numbers) against the rolling scale, K13b's compressive
    strength (T19 Eq. 9, ~ E_roll / r0^3), and the peak against the breaking scale, Eq. 33 (~ F_c / r0^2).
    The two scales differ by E_roll / (F_c r0) ~ xi_crit / r0."""
    import statistics

    import numpy as np

    lines = ["| rows | seeds | xi_crit / r0 | early P_x / Eq. 9 | early P_x / Eq. 33 | P_max / Eq. 33 |",
             "|---|---|---|---|---|---|"]
    fit = []

    def ms(v):
        return f"{statistics.fmean(v):.2f}" + (f" ± {statistics.stdev(v):.2f}" if len(v) > 1 else "")

    for label, names in groups.items():
        e9, e33, pk, xr = [], [], [], set()
        for series in filter(None, (_stretch_series(n, out) for n in names)):
            res, x, px = series
            sel = (x > early[0]) & (x < early[1])
            if not sel.any():
                continue
            xr.add(f"{_xi_over_r0(res):.2g}")
            e9.append(float(np.mean(px[sel])) / res["compressive_strength_eq9_Pa"])
            e33.append(float(np.mean(px[sel])) / res["eq33_prediction_Pa"])
            pk.append(res["tensile_strength_coarse_Pa"] / res["eq33_prediction_Pa"])
        if e9:
            lines.append(f"| {label} | {len(e9)} | {' / '.join(sorted(xr))} | {ms(e9)} | {ms(e33)} | {ms(pk)} |")
            if label not in fit_exclude and len(xr) == 1:
                fit.append((float(next(iter(xr))), statistics.fmean(pk), len(pk)))
    if len(fit) >= 3:
        # P_max / Eq. 33 = A (xi/r0 / 8e-3)^b over the group means, weighted by their seeds
        x = np.log([f[0] / 8e-3 for f in fit])
        y = np.log([f[1] for f in fit])
        w = np.array([f[2] for f in fit], float)
        a_mat = np.vstack([x, np.ones_like(x)]).T
        beta = np.linalg.solve(a_mat.T @ (w[:, None] * a_mat), a_mat.T @ (w * y))
        r = y - a_mat @ beta
        cov = np.linalg.inv(a_mat.T @ (w[:, None] * a_mat)) * float(r @ (w * r)) / (len(y) - 2)
        lines += ["", f"P_max / Eq. 33 = {np.exp(beta[1]):.2f} (xi_crit/r0 / 8e-3)^({beta[0]:.2f} +- "
                      f"{np.sqrt(cov[0, 0]):.2f}) over {len(fit)} groups (weighted by seeds)"]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--rows", nargs="*", default=list(ROWS))
    c = sub.add_parser("compression", help="P(phi) of the compression from the rows' H5MD files")
    c.add_argument("--rows", nargs="*", default=list(ROWS))
    cv = sub.add_parser("curves", help="P_x / Eq. 33 against phi / phi_init of issue 8's row groups, from their H5MD files")
    cv.add_argument("--plot", metavar="PNG", help="also draw every run against Eq. 33 and Eq. 9")
    sub.add_parser("scales", help="the early stress against Eq. 9 and the peak against Eq. 33, per row group")
    ds = sub.add_parser("dissipation", help="each dissipation channel's share before and around the peak")
    ds.add_argument("--rows", nargs="*", default=["default", "seed_2", "r0_0.9um", "r0_0.9um_seed_2", "r0_0.9um_xi_72A",
                                                  "xi_0.89A", "xi_2A", "xi_32A", "r0_0.3um", "silicate_0.6um"])
    t = sub.add_parser("table")
    t.add_argument("--results", default=OUT, help="folder of row JSONs (default: the current defaults' rows; "
                   "no_spanning_cap/ holds the rows run before the compression's spanning cap)")
    args = ap.parse_args(argv)
    if args.cmd == "compression":
        print(compression_pressure(args.rows))
        return 0
    if args.cmd == "curves":
        print(stretch_curves(ISSUE_ROWS))
        if args.plot:
            groups = {k: v for k, v in ISSUE_ROWS.items() if "face-speed" not in k and "stop on" not in k}
            plot_curves(groups, args.plot)
        return 0
    if args.cmd == "dissipation":
        print(dissipation_shares(args.rows))
        return 0
    if args.cmd == "scales":
        print(stress_scales(ISSUE_ROWS))
        return 0
    if args.cmd == "table":
        print(table(args.results))
        print()
        print(summary(args.results))
        return 0
    todo = [n for n in args.rows if not os.path.exists(os.path.join(OUT, n + ".json"))]
    with ProcessPoolExecutor(args.workers) as ex:
        for name, fut in [(n, ex.submit(run_row, n)) for n in todo]:
            try:
                res = fut.result()
                print(f"{name}: {res['tensile_strength_coarse_Pa'] / res['eq33_prediction_Pa']:.3f} x Eq. 33, peak "
                      f"{res['phi_at_peak_coarse_over_phi_init']:.2f}, {res['wall_time_s']:.0f} s", flush=True)
            except Exception as exc:  # a failed row is reported, the others go on
                print(f"{name}: FAILED {type(exc).__name__}: {exc}", flush=True)
    print(table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
