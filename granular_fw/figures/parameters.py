"""T19's parameter figures from a sweep's rows: Figs. 4-8, 11, 12 and the 67P radius (T19 section 4.3).

Every line drawn is computed from ``granular_fw.physics``; points are seed means of the pinned estimator
with their 95 % confidence interval (``rows.py``). Registered in ``granular_fw.figures``.
"""

from __future__ import annotations

import math

import numpy as np

from .rows import (C_PHI_MAX, COARSE, FIG4_PANELS, _eq33, _errorbar, _has_curves, _material, _ok, _phi, ci_half,
                   control_rows, paired_ratios, seed_means)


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
    from ..physics import compressive_strength_eq9, tensile_strength_eq33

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
    from ..physics import tensile_strength_eq33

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
    from ..materials import material
    from ..physics import tensile_strength_eq33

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
    from ..sweep.fits import fit_c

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
