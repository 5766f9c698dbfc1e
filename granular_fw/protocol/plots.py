"""Plots of a tensile run (P_x against phi, the dissipation since the stretch began) and of a compression
(P against phi). Reference lines are drawn where the contact law gives them (``compressive_strength_prediction``,
``tensile_strength_prediction``; JKR-DT: T19 Eq. 9 and Eq. 33)."""

from __future__ import annotations

import numpy as np

from .analysis import coarsen_windows, stretch_series


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_results(cfg, vs, led, context, results, base, model=None) -> list:
    """``<base>_stress.png`` and ``<base>_dissipation.png``; returns their paths."""
    plt = _pyplot()
    model = cfg.model() if model is None else model
    idx = max(context["stage_steps"])
    r, sel, _ = stretch_series(vs, context, context["stretch"])
    phi, px = r["filling_factor"][sel], r["tensile_stress"][sel]
    files = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(phi, px, "o-", ms=3, label=f"simulation (N={cfg.n}, seed {cfg.seed}), {results['window_steps']}-step windows")
    pc, phic, kc = coarsen_windows(px, phi, r["window_steps"][sel], results["phi_init"])
    if kc > 1 and len(pc):
        ax.plot(phic, pc, "s-", ms=4, lw=1.5, label=f"windows merged to <= 10 % change of phi (x{kc})")
    grid = np.linspace(max(phi.min(), 1e-3), results["phi_init"], 50)
    comp = model.compressive_strength_prediction(grid)
    if comp is not None:
        ax.plot(grid, comp, "y-", label=r"compressive $E_{roll}\phi^3/r_0^3$ (Eq. 9)")
    if results.get("eq33_prediction_Pa") is not None:
        ax.axhline(results["eq33_prediction_Pa"], color="k", ls="--", lw=0.8, label=r"Eq. 33 at $\phi_{init}$")
    ax.set_xlabel(r"filling factor $\phi$")
    ax.set_ylabel(r"tensile stress $P_x$ [Pa]")
    ax.set_title(f"$v_b$ = {results['boundary_speed_m_s']:.3g} m/s = {results['boundary_speed_over_sound_speed']:.2f} "
                 f"$c_{{s,eff}}${'' if results['quasi_static'] else ' (NOT quasi-static)'}; compression face "
                 f"<= {results['compression_max_face_over_sound_speed']:.2f} $c_{{s,eff}}$ (cap {results['compression_speed_cap']:g})",
                 fontsize=7)
    ax.invert_xaxis()
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(base + "_stress.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    a = led.as_arrays()
    s0 = context["stage_steps"][idx]
    m = a["step"] >= s0
    fig, ax = plt.subplots(figsize=(5.5, 4))
    total = np.zeros(int(m.sum()))
    for ch in model.dissipation_channels:
        y = a["dissipated_" + ch][m] - a["dissipated_" + ch][m][0]
        total += y
        ax.plot(a["filling_factor"][m], y, label=ch)
    ax.plot(a["filling_factor"][m], total, "k", label="total")
    ax.axvline(results["phi_at_peak"], color="gray", lw=0.8)
    ax.set_xlabel(r"filling factor $\phi$")
    ax.set_ylabel("cumulative dissipation since stretch start [J]")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(base + "_dissipation.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return files


def plot_compression(cfg, records, png, model=None) -> str:
    """P(phi) of a compression, log-log, with the law's compressive strength (JKR-DT: Eq. 9 with T19's
    E_roll, and half of it, W07's E_roll)."""
    plt = _pyplot()
    model = cfg.model() if model is None else model
    r = records
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ok = r["pressure"] > 0
    ax.loglog(r["filling_factor"][ok], r["pressure"][ok], ".", label=f"simulation N={cfg.n}")
    g = np.logspace(np.log10(r["filling_factor"].min()), np.log10(r["filling_factor"].max()), 50)
    comp = model.compressive_strength_prediction(g)
    if comp is not None:
        ax.loglog(g, comp, "y-", label=r"Eq. 9, $E_{roll}$ of T19 Eq. 1")
        ax.loglog(g, 0.5 * np.asarray(comp), "y:", label=r"Eq. 9, $E_{roll}$ of W07 (half)")
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel("compressive pressure [Pa]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png
