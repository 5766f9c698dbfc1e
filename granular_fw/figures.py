"""``granular-fw figure NAME SOURCE -o OUT.png``: T19's figures from a sweep or from one run.

SOURCE is a sweep directory (or its ``table.json``) for the parameter figures, and a tensile run's H5MD
file for the curves of one run:

* ``fig3``  P_x against phi of one run, with Eq. 9 (T19 Fig. 3);
* ``fig4``  P_max / Eq. 33 against N, v_b and k_n (numerical parameters: no dependence expected);
* ``fig5``  P_max against phi_init with Eq. 25 / Eq. 33 and our fit;
* ``fig6`` / ``fig7`` / ``fig8``  P_max against r0, gamma, xi_crit with Eq. 31 (T19: r0^-1, gamma^+1, none);
* ``fig9``  cumulative dissipation per mechanism during the stretch of one run;
* ``fig10`` N(r < r_in) of one run's last frame with D = 2 and D = 3 slopes;
* ``fig11`` silicate P_max against phi_init with Eq. 33 for silicate;
* ``fig12`` ice P_max against phi_init with Eq. 33 at Gundlach et al. (2018)'s r0 = 1.27 / 2.38 / 3.49 um;
* ``67p``   the monomer radius that gives 67P's tensile strength (3-200 Pa at phi = 0.20, silicate,
  gamma = 20 mJ m^-2; T19 section 4.3) with our fitted C and its interval.

Every line drawn is computed here from ``granular_fw.physics``; points are seed means of the pinned
estimator (``tensile_strength_coarse_Pa``, T19 section 2.5; ``protocol.analysis.ESTIMATOR``) with their
95 % confidence interval (Student-t over the seeds, ``ci_half``) as the error bar.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

COARSE = "tensile_strength_coarse_Pa"  # the pinned estimator (protocol.analysis.ESTIMATOR)
RUN_FIGURES = ("fig3", "fig9", "fig10")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _ok(rows):
    return [r for r in rows if r.get("status", "ok") == "ok" and r.get(COARSE) is not None]


def _material(row):
    from .materials import material

    over = {"radius": float(row["radius"])}
    for key in ("surface_energy", "critical_rolling_displacement"):
        if row.get(key) is not None:
            over[key] = float(row[key])
    return material(row.get("material") or "ice", **over)


def _phi(row):
    return float(row.get("phi_init_measured") or row["phi_init"])


def _eq33(row):
    from .physics import tensile_strength_eq33

    return float(tensile_strength_eq33(_material(row), _phi(row)))


def seed_means(rows, key, value=lambda r: r[COARSE], where=None):
    """{level of ``key``: (mean, std, n)} of ``value`` over seeds."""
    groups = defaultdict(list)
    for r in _ok(rows):
        if where is None or where(r):
            groups[r.get(key)].append(value(r))
    out = {}
    for k, v in groups.items():
        if k is None:
            continue
        v = np.asarray(v, float)
        out[float(k) if not isinstance(k, str) else k] = (float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0, len(v))
    return dict(sorted(out.items()))


def ci_half(stat) -> float:
    """The 95 % CI half-width of a seed mean from (mean, s.d., n): t(0.975, n-1) s.d. / sqrt(n) (Student-t
    over the seeds, ``sweep.stats``); 0 for one seed (no scatter known: no bar drawn)."""
    from .sweep.stats import t_quantile

    _, sd, n = stat[:3]
    return float(t_quantile(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else 0.0


def _errorbar(ax, stats, scale=1.0, **kw):
    """Seed means with their 95 % confidence interval as the error bar."""
    x = np.array(list(stats)) * scale
    m = np.array([s[0] for s in stats.values()])
    e = np.array([ci_half(s) for s in stats.values()])
    ax.errorbar(x, m, yerr=e, fmt="o", capsize=3, **kw)
    return x, m


# Eq. 25 is fitted, and C taken for Fig. 12 and 67P, up to phi_init = 0.3: at 0.5 the stretch starts
# prestressed and its averaged peak falls to ~0.3 x Eq. 33 (docs/results.md, Fig. 5)
C_PHI_MAX = 0.31
# fig4's panels: the setting of each and the committed grid that varies it
FIG4_PANELS = (("n", "fig4_n", "N", 1.0), ("boundary_speed", "fig4_vb", "v_b [cm/s]", 100.0),
               ("damping_coefficient", "fig4_kn", "k_n", 1.0))
# the committed grid (grids/) each figure draws from when the sweep directory holds it
FIGURE_GRIDS = {"fig4": tuple(p[1] for p in FIG4_PANELS), "fig5": ("fig5_phi",), "fig6": ("fig6_r0",),
                "fig7": ("fig7_gamma",), "fig8": ("fig8_xi",), "fig11": ("fig11_silicate", "fig11_silicate_vb0.2", "fig11_silicate_vb0.025"),
                "fig12": ("fig5_phi",), "67p": ("fig5_phi",)}
_NOT_SETTINGS = ("seed", "threads", "initial_state", "frames")


def _canonical(row):
    """The row with the material's values filled in where it left gamma, xi_crit or v_b at the default, so
    that a run naming the fiducial value and one leaving it out are the same setting."""
    from .sweep.fits import boundary_speed, effective

    out = dict(row, radius=float(row["radius"]), surface_energy=effective(row, "surface_energy"),
               critical_rolling_displacement=effective(row, "critical_rolling_displacement"),
               boundary_speed=boundary_speed(row))
    if row.get("boundary_speed") is None and out["boundary_speed"] is not None:
        out["_boundary_speed_auto"] = True  # "auto": resolved per seed (control_rows makes it one level)
    return out


def _frozen(v):
    import json

    return json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v


def control_rows(rows, vary):
    """The finished runs of one control setting: group them by every setting other than ``vary`` and the
    seed, and keep the group with the most distinct levels of ``vary`` (then the most runs). A sweep
    directory holding several grids (or --quick's one grid) then gives each figure only the runs that
    differ in what the figure varies, never a mean over, e.g., two materials or two phi_init."""
    from .sweep.grid import config_keys

    vary = tuple(vary)
    keys = [k for k in config_keys() if k not in vary and k not in _NOT_SETTINGS]
    groups = defaultdict(list)
    for r in _ok(rows):
        c = _canonical(r)
        # "auto" v_b resolves per phi_init, so it is the control value "auto", not a number, unless varied
        key_row = dict(c, boundary_speed=r.get("boundary_speed")) if "boundary_speed" not in vary else c
        groups[tuple(_frozen(key_row.get(k)) for k in keys)].append(c)
    if not groups:
        return []
    best = max(groups.values(), key=lambda g: (len({tuple(r.get(k) for k in vary) for r in g}), len(g)))
    auto = [r for r in best if r.get("_boundary_speed_auto")]
    if "boundary_speed" in vary and auto:
        # "auto" resolves from each seed's measured phi (0.4356-0.4360 m/s): one level, at the seeds' mean
        mean = float(np.mean([r["boundary_speed"] for r in auto]))
        best = [dict(r, boundary_speed=mean) if r.get("_boundary_speed_auto") else r for r in best]
    return best


def paired_ratios(rows, key, reference, value=lambda r: r[COARSE]):
    """{level of ``key``: (mean, std, n)} of each run's ``value`` over that of the run of the same compressed
    state (``state_hash``) at ``reference``. v_b is not in the state hash, so fig4_vb stretches one aggregate
    at every speed: this ratio takes out the seed-to-seed scatter that the unpaired seed means carry."""
    ref = {}
    for r in _ok(rows):
        if r.get(key) == reference and r.get("state_hash"):
            ref[r["state_hash"]] = value(r)
    groups = defaultdict(list)
    for r in _ok(rows):
        h = r.get("state_hash")
        if h in ref and r.get(key) is not None and r.get(key) != reference:
            groups[float(r[key])].append(value(r) / ref[h])
    return {k: (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, len(v))
            for k, v in sorted(groups.items())}


def _has_curves(rows):
    return any(isinstance(r.get("stress_curve"), dict) for r in rows)


def _curve_panel(ax, rows, key, scale, unit):
    """T19 Figs. 4 and 8: P_x against phi during the stretch, one curve per level of ``key``: the mean over
    seeds of their averaging-window curves (<= 10 % phi each), on the phi range every seed covers."""
    levels = sorted({r.get(key) for r in rows if isinstance(r.get("stress_curve"), dict)},
                    key=lambda v: (v is None, v or 0.0))
    for k, level in enumerate(levels):
        curves = [r["stress_curve"] for r in rows if r.get(key) == level and isinstance(r.get("stress_curve"), dict)]
        curves = [c for c in curves if len(c.get("filling_factor_coarse", ())) > 1]
        if not curves:
            continue
        lo = max(min(c["filling_factor_coarse"]) for c in curves)
        hi = min(max(c["filling_factor_coarse"]) for c in curves)
        if hi <= lo:
            continue
        g = np.linspace(hi, lo, 40)
        # np.interp wants increasing x: the stretch lowers phi, so each curve is reversed
        m = np.mean([np.interp(g, c["filling_factor_coarse"][::-1], c["tensile_stress_coarse_Pa"][::-1])
                     for c in curves], axis=0)
        name = "default" if level is None else f"{level * scale:.3g} {unit}"
        ax.plot(g, m, "-", color=f"C{k}", label=f"{name} ({len(curves)} seeds)")
    ax.invert_xaxis()
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$P_x$ [Pa] (seed mean)")
    ax.legend(fontsize=6)


def fig4(rows, ax_set):
    """P_max / Eq. 33 against N, v_b and k_n (bottom; T19: no dependence); on top, where the runs carry
    their P_x(phi), T19's own panels: the curves for each value."""
    curves = _has_curves(rows)
    axes = ax_set(2, 3, (12, 7.2)) if curves else ax_set(1, 3, (12, 3.8))
    for col, (key, _grid, label, scale) in enumerate(FIG4_PANELS):
        sel = control_rows(rows, (key,))
        ax = axes[col + 3] if curves else axes[col]
        if curves:
            _curve_panel(axes[col], sel, key, scale, label.split(" [")[-1].rstrip("]") if "[" in label else "")
            axes[col].set_title(label, fontsize=8)
        st = seed_means(sel, key, value=lambda r: r[COARSE] / _eq33(r))
        if st:
            _errorbar(ax, st, scale, label="simulation (seed mean, 95 % CI)")
        auto = [r["boundary_speed"] for r in sel if r.get("_boundary_speed_auto")] if key == "boundary_speed" else []
        if auto and st.get(auto[0]):
            # the paired comparison the fitted slope uses: each seed's P_max over its own at "auto",
            # drawn at the auto mean x that ratio (offset right, open)
            pr = paired_ratios(sel, key, auto[0], value=lambda r: r[COARSE] / _eq33(r))
            if pr:
                base = st[auto[0]][0]
                x = np.array(list(pr)) * scale * 1.12
                ax.errorbar(x, [base * m for m, _, _ in pr.values()], yerr=[base * ci_half(v) for v in pr.values()],
                            fmt="s", mfc="none", color="C1", capsize=3, label="paired: auto mean x P/P(auto), same seed")
                ax.legend(fontsize=6)
        ax.axhline(1.0, color="k", ls="--", lw=0.8, label="Eq. 33 (C = 0.12)")
        ax.set_xlabel(label)
        if key != "damping_coefficient":
            ax.set_xscale("log")
            if key == "n" and st:  # N = 1024, 4096, ...: label the sizes run, not the decades
                ax.set_xticks([k * scale for k in st], [f"{k * scale:g}" for k in st])
                ax.minorticks_off()
        else:
            ax.set_xscale("symlog", linthresh=0.01)  # k_n = 0 on the same axis as 0.01-1
            ax.set_xlim(-0.002, 2.0)
        ax.set_ylabel(r"$P_{max}$ / Eq. 33")
        if col == 0:
            ax.legend(fontsize=7)


def _power_fit(x, m):
    """(slope, intercept) of log m against log x, or None for fewer than two levels."""
    if len(x) < 2:
        return None
    return np.polyfit(np.log(x), np.log(m), 1)


def _vs_phi(rows, ax, label="simulation", eq9=False):
    """P_max against phi_init: seed means, Eq. 33 (T19's C = 0.12), our power-law fit (Eq. 25's form)
    and, for Fig. 5, K13b's compressive strength (Eq. 9)."""
    from .physics import compressive_strength_eq9, tensile_strength_eq33

    rows = control_rows(rows, ("phi_init",))
    st = seed_means(rows, "phi_init")
    if not st:
        return
    x, m = _errorbar(ax, st, label=label + " (seed mean, 95 % CI)")
    mat = _material(rows[0])
    g = np.geomspace(min(x) / 1.5, max(x) * 1.5, 50)
    ax.loglog(g, tensile_strength_eq33(mat, g), "k--", lw=0.8, label="Eq. 33 (C = 0.12)")
    # fitted up to phi_init = 0.3 where the points reach that far: at 0.5 the peak comes early and low
    # (docs/results.md); a series that stops below 0.3 is fitted whole
    keep = x <= C_PHI_MAX
    fit = _power_fit(x[keep], m[keep])
    if fit is not None:
        a, lnp0 = fit
        ax.loglog(g, np.exp(lnp0) * g**a, "b-", lw=0.8,
                  label=rf"fit $\phi_{{init}} \leq$ {x[keep].max():g}: {np.exp(lnp0):.2g} Pa $\phi^{{{a:.2f}}}$")
    if eq9:
        ax.loglog(g, compressive_strength_eq9(mat, g), "y--", lw=0.8, label="Eq. 9 (compressive)")
    ax.set_xlabel(r"$\phi_{init}$")
    ax.set_ylabel(r"$P_{max}$ [Pa]")
    ax.legend(fontsize=7)


PEAK = "phi_at_peak_coarse_over_phi_init"


def fig5(rows, ax_set):
    """Left: T19 Fig. 5. Right: where the peak comes, phi_peak / phi_init against phi_init (T19: about half)."""
    left, right = ax_set(1, 2, (10, 4))
    _vs_phi(rows, left, eq9=True)
    sel = [r for r in control_rows(rows, ("phi_init",)) if r.get(PEAK) is not None]
    st = seed_means(sel, "phi_init", value=lambda r: r[PEAK])
    if st:
        _errorbar(right, st, label="simulation (seed mean, 95 % CI)")
    right.axhline(0.5, color="k", ls="--", lw=0.8, label="T19: about half")
    right.set_xscale("log")
    right.set_ylim(0, 1)
    right.set_xlabel(r"$\phi_{init}$")
    right.set_ylabel(r"$\phi_{peak} / \phi_{init}$")
    right.legend(fontsize=7)


def _vs_phi_by(rows, key, unit_scale, unit, exponent, ax_set):
    """T19 Figs. 6 and 7: P_max against phi_init, one series per level of ``key``, each with its own
    Eq. 31 / 33 line (dashed); right, P_max / Eq. 33 against the level with the fitted exponent of
    Eq. 31 (T19: ``exponent``)."""
    from .physics import tensile_strength_eq33

    left, right = ax_set(1, 2, (10, 4))
    rows = control_rows(rows, (key, "phi_init"))
    levels = sorted({r[key] for r in rows})
    for k, level in enumerate(levels):
        sel = [r for r in rows if r[key] == level]
        st = seed_means(sel, "phi_init")
        color = f"C{k}"
        x, _ = _errorbar(left, st, color=color, label=f"{level * unit_scale:g} {unit}")
        g = np.geomspace(min(x) / 1.3, max(x) * 1.3, 20)
        left.loglog(g, tensile_strength_eq33(_material(sel[0]), g), "--", color=color, lw=0.8)
    left.plot([], [], "k--", lw=0.8, label="Eq. 31 / 33 (C = 0.12)")
    left.set_xlabel(r"$\phi_{init}$")
    left.set_ylabel(r"$P_{max}$ [Pa]")
    left.legend(fontsize=7)
    for k, phi in enumerate(sorted({r["phi_init"] for r in rows})):
        sel = [r for r in rows if r["phi_init"] == phi]
        st = seed_means(sel, key, value=lambda r: r[COARSE] / _eq33(r))
        x, m = _errorbar(right, st, unit_scale, color=f"C{k + 3}", label=rf"$\phi_{{init}}$ = {phi:g}")
        # the fitted exponent of P_max against the level is Eq. 31's exponent plus that of the ratio
        fit = _power_fit(x, m)
        if fit is not None:
            g = np.geomspace(min(x) / 1.3, max(x) * 1.3, 20)
            right.plot(g, np.exp(fit[1]) * g ** fit[0], "-", color=f"C{k + 3}", lw=0.8,
                       label=f"P_max exponent {fit[0] + exponent:+.2f} (T19 {exponent:+g})")
    right.axhline(1.0, color="k", ls="--", lw=0.8)
    right.set_xscale("log")
    right.set_xlabel(f"{key.replace('_', ' ')} [{unit}]")
    right.set_ylabel(r"$P_{max}$ / Eq. 33")
    right.legend(fontsize=7)


def fig6(rows, ax_set):
    _vs_phi_by(rows, "radius", 1e6, "um", -1.0, ax_set)


def fig7(rows, ax_set):
    _vs_phi_by(rows, "surface_energy", 1e3, "mJ/m2", 1.0, ax_set)


def fig8(rows, ax_set):
    """P_max / Eq. 33 against xi_crit (Eq. 33 has no xi_crit); left, where the runs carry their P_x(phi),
    T19 Fig. 8's curves for each xi_crit."""
    key = "critical_rolling_displacement"
    sel = control_rows(rows, (key,))
    if _has_curves(sel):
        left, ax = ax_set(1, 2, (10, 4))
        _curve_panel(left, sel, key, 1e10, "A")
    else:
        ax = ax_set(1, 1, (5, 4))[0]
    st = seed_means(sel, key, value=lambda r: r[COARSE] / _eq33(r))
    if not st:
        return
    x, m = _errorbar(ax, st, 1e10, label="simulation (seed mean, 95 % CI)")
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="Eq. 31 / 33: no $\\xi_{crit}$")
    fit = _power_fit(x, m)
    if fit is not None:
        g = np.geomspace(min(x) / 1.3, max(x) * 1.3, 20)
        ax.plot(g, np.exp(fit[1]) * g ** fit[0], "r-", lw=0.8, label=rf"fit $\xi^{{{fit[0]:+.2f}}}$")
    ax.set_xscale("log")
    ax.set_xlabel(r"$\xi_{crit}$ [$\AA$]")
    ax.set_ylabel(r"$P_{max}$ / Eq. 33")
    ax.legend(fontsize=7)


def fig11(rows, ax_set):
    """T19 Fig. 11: silicate P_max against phi_init with Eq. 33. Where the rows hold several v_b / c_s,eff
    series (fig11_silicate at 0.05, fig11_silicate_vb0.2, fig11_silicate_vb0.025), the left panel draws the
    slowest of those with the most phi_init, and the right one P_max / Eq. 33 of each: how far the dense
    stretch is from quasi-static at each speed."""
    sil = [r for r in _ok(rows) if r.get("material") == "silicate"]
    if not sil:
        return
    ratios = sorted({float(r["boundary_speed_ratio"]) for r in sil
                     if r.get("boundary_speed") is None and r.get("boundary_speed_ratio") is not None})
    if len(ratios) < 2:
        _vs_phi(sil, ax_set(1, 1, (5, 4))[0], "silicate")
        return
    left, right = ax_set(1, 2, (10, 4))
    series = {q: [r for r in sil if r.get("boundary_speed") is None and r.get("boundary_speed_ratio") == q]
              for q in ratios}
    # T19's axes take the slowest series among those that span the most phi_init (a convergence check at
    # two phi_init, fig11_silicate_vb0.025, is drawn on the right only)
    n_phi = {q: len({r["phi_init"] for r in series[q]}) for q in ratios}
    main = min(q for q in ratios if n_phi[q] == max(n_phi.values()))
    _vs_phi(series[main], left, rf"silicate, $v_b$ = {main:g} $c_{{s,eff}}$")
    others = iter(range(1, len(ratios) + 1))
    for k, q in enumerate(ratios):
        st = seed_means(control_rows(series[q], ("phi_init",)), "phi_init", value=lambda r: r[COARSE] / _eq33(r))
        if st:
            x = np.array(list(st)) * (1.0 + 0.04 * k)  # side by side at each phi_init
            # the left panel's series keeps its colour (C0) on the right
            seeds = max(v[2] for v in st.values())
            right.errorbar(x, [v[0] for v in st.values()], yerr=[ci_half(v) for v in st.values()], fmt="o-", capsize=3,
                           color="C0" if q == main else f"C{next(others)}",
                           label=rf"$v_b$ = {q:g} $c_{{s,eff}}$ ({seeds} seeds)")
    right.axhline(1.0, color="k", ls="--", lw=0.8, label="Eq. 33 (C = 0.12)")
    right.set_xscale("log")
    right.set_ylim(0, None)
    right.set_xlabel(r"$\phi_{init}$")
    right.set_ylabel(r"$P_{max}$ / Eq. 33")
    right.legend(fontsize=7)


def fig12(rows, ax_set):
    """Ice: our P_max (r0 = 0.1 um) and Eq. 31 / 33 at Gundlach et al. (2018)'s r0 = 1.27 / 2.38 / 3.49 um,
    with T19's C (dashed) and ours scaled by 1/r0 (solid)."""
    from .materials import material
    from .physics import tensile_strength_eq33

    ax = ax_set(1, 1, (5, 4))[0]
    ice = [r for r in _ok(rows) if (r.get("material") or "ice") == "ice"]
    if not ice:
        return
    _vs_phi(ice, ax, "ice")
    sel = control_rows(ice, ("phi_init",))
    c = float(np.mean([r[COARSE] / _eq33(r) * 0.12 for r in sel if _phi(r) <= C_PHI_MAX]))
    g = np.geomspace(0.05, 0.6, 50)
    for k, r0 in enumerate((1.27e-6, 2.38e-6, 3.49e-6)):  # Gundlach et al. 2018's monomer radii
        mat = material("ice", radius=r0)
        ax.loglog(g, tensile_strength_eq33(mat, g), ":", color=f"C{k + 1}", label=f"Eq. 33, r0 = {r0 * 1e6:.2f} um")
        ax.loglog(g, tensile_strength_eq33(mat, g, coefficient=c), "-", color=f"C{k + 1}", lw=0.6)
    ax.plot([], [], "k-", lw=0.6, label=f"same with our mean C = {c:.3f}")
    ax.legend(fontsize=6)


def comet_67p_radius(c, p_range=(3.0, 200.0), phi=0.20, gamma=0.020):
    """r0 [m] with C F_c / r0^2 phi^1.8 = P, F_c = 3 pi gamma R, R = r0/2 (T19 section 4.3): returns
    (r0 at the largest P, r0 at the smallest P)."""
    r = [c * 3.0 * math.pi * gamma * phi**1.8 / (2.0 * p) for p in p_range]
    return min(r), max(r)


def fig_67p(rows, ax_set):
    from .sweep.fits import fit_c

    ax = ax_set(1, 1, (5, 4))[0]
    # C of the fiducial phi_init series, up to 0.3: the range where Eq. 25 holds here (docs/results.md)
    sel = [r for r in control_rows(rows, ("phi_init",)) if _phi(r) <= C_PHI_MAX]
    est = fit_c(sel, n_boot=300) if sel else None
    cs = {"T19 (C = 0.12)": 0.12}
    if est is not None:
        cs.update({f"ours C = {est.value:.3f}": est.value, "ours, interval low": est.lo, "ours, interval high": est.hi})
    for k, (name, c) in enumerate(cs.items()):
        lo, hi = comet_67p_radius(c)
        ax.plot([lo * 1e6, hi * 1e6], [k, k], lw=6)
        ax.text(hi * 1e6, k, f"  {lo * 1e6:.2g}-{hi * 1e6:.3g} um", va="center", fontsize=7)
    ax.set_yticks(range(len(cs)), list(cs), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel(r"monomer radius of 67P [$\mu$m] (3-200 Pa, $\phi$ = 0.20, silicate)")


def _run_curves(path):
    import h5py

    with h5py.File(path, "r") as h:
        o = h["observables"]
        res = dict(h["parameters"].attrs)
        px = o["tensile_stress/value"][()]
        st = o["tensile_stress/step"][()]
        phi = o["filling_factor/value"][()]
        energy = {k: o["energy"][k]["value"][()] for k in o["energy"]} if "energy" in o else {}
        e_step = o["energy/total/step"][()] if "energy" in o else np.zeros(0)
    start = int(res.get("result.steps", 0)) - int(res.get("result.stretch_steps", 0))
    return px, st, phi, energy, e_step, start, res


def fig3(path, ax_set):
    from .materials import material
    from .physics import compressive_strength_eq9

    px, st, phi, _, _, start, res = _run_curves(path)
    ax = ax_set(1, 1, (5.5, 4))[0]
    s = st > start
    ax.plot(phi[s], px[s], "o-", ms=3, label="P_x (stretch)")
    mat = material(str(res.get("config.material", "ice")), radius=float(res.get("config.radius", 1e-7)))
    g = np.linspace(max(phi[s].min(), 1e-3), phi[s].max(), 50)
    ax.plot(g, compressive_strength_eq9(mat, g), "y-", label="Eq. 9")
    # the headline: the pinned estimator's P_max (windows merged to <= 10 % change of phi, T19 section 2.5);
    # the short windows' maximum beside it
    pred = res.get("result.eq33_prediction_Pa")
    for key, phi_key, style, name in (("tensile_strength_coarse_Pa", "phi_at_peak_coarse_over_phi_init", "r*",
                                       "P_max (<= 10 % phi windows, T19 2.5)"),
                                      ("tensile_strength_Pa", "phi_at_peak_over_phi_init", "kx", "max of short windows")):
        p, f = res.get("result." + key), res.get("result." + phi_key)
        phi0 = res.get("result.phi_init", res.get("config.phi_init"))
        if p is not None and f is not None and phi0 is not None and math.isfinite(float(p)):
            ratio = f", {float(p) / float(pred):.2f} x Eq. 33" if pred is not None and float(pred) > 0 else ""
            ax.plot([float(f) * float(phi0)], [float(p)], style, ms=9 if style == "r*" else 6,
                    label=f"{name}: {float(p):.3g} Pa{ratio}")
    ax.invert_xaxis()
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$P_x$ [Pa]")
    ax.legend(fontsize=7)


def fig9(path, ax_set):
    """Cumulative dissipation per mechanism and their total against phi during the stretch (T19 Fig. 9:
    phi decreases to the right... read right to left in time), with the phi of the peak."""
    px, st, phi, energy, e_step, start, res = _run_curves(path)
    ax = ax_set(1, 1, (5.5, 4))[0]
    m = e_step >= start
    s = st >= start
    if not (m.any() and s.sum() > 1):
        return
    phi_e = np.interp(e_step[m], st[s], phi[s])  # phi at the ledger's steps
    total = np.zeros(int(m.sum()))
    for ch in ("normal", "sliding", "rolling", "twisting", "damping"):
        y = energy.get("dissipated_" + ch)
        if y is not None:
            d = y[m] - y[m][0]
            total += d
            ax.plot(phi_e, d, label=ch if d.max() > 0 else f"{ch} (none)")
    ax.plot(phi_e, total, "k-", lw=1.2, label="total")
    ratio, phi0 = res.get("result.phi_at_peak_coarse_over_phi_init"), res.get("result.phi_init")
    if ratio is not None and phi0 is not None:  # the peak of the averaging windows, P_max's
        ax.axvline(float(ratio) * float(phi0), color="0.6", lw=1, label=r"$\phi$ at $P_{max}$")
    ax.set_yscale("log", nonpositive="mask")  # a mechanism that never acts (sliding here) has no curve
    if total.max() > 0:
        ax.set_ylim(float(total.max()) * 1e-5, float(total.max()) * 3)
    ax.invert_xaxis()
    ax.set_xlabel(r"$\phi$ (the stretch runs from left to right)")
    ax.set_ylabel("dissipated energy since the stretch began [J]")
    ax.legend(fontsize=7)


FIG10_PHI = (1.0, 0.8, 0.6, 0.5, 0.4)  # T19 Fig. 10's snapshots, phi / phi_init (0.1, 0.08, 0.06, 0.05, 0.04)


def fig10(path, ax_set):
    """N(r < r_in) averaged over all monomers (periodic images counted) for the frames nearest T19's five
    snapshots of the stretch, with the D = 2 and D = 3 slopes of Eq. 32."""
    from .aggregates.analysis import neighbour_counts
    from .aggregates.io import read_h5md_box, read_h5md_frame

    agg, info = read_h5md_frame(path, -1)
    n_frames = int(info["n_frames"])
    r0 = agg.radius
    vol = len(agg.positions) * 4.0 / 3.0 * math.pi * r0**3
    frames = []
    for k in range(n_frames):
        box = read_h5md_box(path, k)
        if box is not None:
            frames.append((k, vol / float(np.prod(box)), box))
    res = _run_curves(path)[-1]
    phi0 = float(res.get("result.phi_init") or res.get("config.phi_init") or frames[0][1])
    ax = ax_set(1, 1, (5, 4))[0]
    picked = []
    for target in FIG10_PHI:  # the frame nearest each snapshot, each frame once
        k, phi, box = min(frames, key=lambda f: abs(f[1] - target * phi0))
        if k not in [p[0] for p in picked] and abs(phi / (target * phi0) - 1) < 0.1:
            picked.append((k, phi, box))
    first = None
    for k, phi, box in picked:
        a, _ = read_h5md_frame(path, k)
        r_in = np.geomspace(2 * r0, 0.45 * float(np.min(box)), 20)
        n_in = neighbour_counts(a.positions, r_in, box)
        ax.loglog(r_in / r0, n_in, "o-", ms=3, lw=0.6, label=rf"$\phi$ = {phi:.3g}")
        first = (r_in, n_in) if first is None else first
    if first is not None:
        r_in, n_in = first
        for d, ls in ((2, "--"), (3, ":")):
            ax.loglog(r_in / r0, n_in[0] * (r_in / r_in[0]) ** d, "k" + ls, lw=0.8, label=f"D = {d}")
    ax.set_xlabel(r"$r_{in} / r_0$")
    ax.set_ylabel(r"$N(r < r_{in})$")
    ax.legend(fontsize=7)


FIGURES = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9,
           "fig10": fig10, "fig11": fig11, "fig12": fig12, "67p": fig_67p}


def figure_rows(name: str, source: str, grids=None) -> list[dict]:
    """The rows figure ``name`` draws from: a sweep directory's runs of ``grids`` (default: the figure's
    committed grids, FIGURE_GRIDS, where the directory's manifest holds any of them; else all its runs),
    or a ``table.json``'s rows."""
    import os

    from .sweep.collect import collect_rows, load_table, read_json

    if not os.path.isdir(source):
        if grids:
            raise ValueError("--grid needs a sweep directory (a table.json has no manifest)")
        return load_table(source)
    swept = read_json(os.path.join(source, "manifest.json"), {"grids": {}})["grids"]
    if grids is None:
        grids = [g for g in FIGURE_GRIDS.get(name, ()) if g in swept] or None
    return collect_rows(os.path.abspath(source), grids=grids, curves=True)


def make_figure(name: str, source: str, out: str, grids=None) -> str:
    """Draw figure ``name`` from ``source`` (sweep directory / table.json, or a run's H5MD) into ``out``."""
    if name not in FIGURES:
        raise ValueError(f"figure must be one of {sorted(FIGURES)}, got {name!r}")
    plt = _plt()
    figs = []

    def ax_set(nr, nc, size):
        fig, axes = plt.subplots(nr, nc, figsize=size, squeeze=False)
        figs.append(fig)
        return list(axes.ravel())

    if name in RUN_FIGURES:
        FIGURES[name](source, ax_set)
    else:
        rows = figure_rows(name, source, grids)
        if not _ok(rows):
            raise ValueError(f"{source}: no finished runs to draw {name} from (run `granular-fw sweep` first)")
        FIGURES[name](rows, ax_set)
    fig = figs[0]
    from matplotlib.ticker import FuncFormatter

    def _two_five(v, _pos):  # label the 2x and 5x minor ticks of a log axis, plainly: 0.02, 0.05, 0.2, ...
        m = v / 10 ** np.floor(np.log10(v))
        return f"{v:g}" if np.isclose(m, 2) or np.isclose(m, 5) else ""

    for ax in fig.axes:  # matplotlib's default labels every minor tick of a short log axis, overlapping
        if ax.get_xscale() == "log":
            ax.xaxis.set_minor_formatter(FuncFormatter(_two_five))
    fig.suptitle(f"T19 {name}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# the file names `granular-fw figure all` writes (docs/img/ holds these)
FILE_NAMES = {"fig3": "fig3_px_phi", "fig4": "fig4_numerical", "fig5": "fig5_phi", "fig6": "fig6_r0",
              "fig7": "fig7_gamma", "fig8": "fig8_xi", "fig9": "fig9_dissipation", "fig10": "fig10_neighbours",
              "fig11": "fig11_silicate", "fig12": "fig12_ice", "67p": "67p_radius"}


def make_all(sweep_dir: str, out_dir: str, run: str | None = None, stream=None) -> dict:
    """Every figure the sources allow: the sweep figures from ``sweep_dir``, Figs. 3, 9, 10 from the run
    H5MD ``run``. A figure with no runs to draw is skipped and said so, not an error.
    Returns {name: path or the reason it was skipped}."""
    import os
    import sys

    stream = sys.stdout if stream is None else stream
    os.makedirs(out_dir, exist_ok=True)
    done = {}
    for name in FIGURES:
        source = run if name in RUN_FIGURES else sweep_dir
        if source is None:
            done[name] = "skipped: no run given (--run RUN.h5md)"
        else:
            try:
                done[name] = make_figure(name, source, os.path.join(out_dir, FILE_NAMES[name] + ".png"))
            except ValueError as exc:
                done[name] = f"skipped: {exc}"
        print(f"{name}: {done[name]}", file=stream)
    return done


def _figure_cli(a):
    if a.name == "all":
        make_all(a.source, a.out or "figures", a.run)
        return 0
    if a.run:
        raise ValueError("--run goes with `figure all`; for one figure give the run as SOURCE")
    print("wrote", make_figure(a.name, a.source, a.out or f"{a.name}.png", a.grid))
    return 0


def register(sub):
    sp = sub.add_parser("figure", help="draw a T19 figure (or all of them) from a sweep directory or a tensile run")
    sp.add_argument("name", help=", ".join(FIGURES) + ", or all (every figure into the folder -o)")
    sp.add_argument("source", help="sweep directory / table.json (fig4-8, 11, 12, 67p) or a run's .h5 (fig3, 9, 10)")
    sp.add_argument("-o", "--out", default=None, help="PNG path (default <name>.png); with all: a folder (default figures/)")
    sp.add_argument("--grid", action="append", help="draw from the runs of this grid of the sweep directory "
                    "(repeatable; default: the figure's own grid where the directory holds it, else every run)")
    sp.add_argument("--run", default=None, help="with all: the tensile run's H5MD for Figs. 3, 9, 10")
    sp.set_defaults(func=_figure_cli)
