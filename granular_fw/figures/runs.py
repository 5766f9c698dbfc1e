"""T19's figures of one tensile run, from its H5MD file: Fig. 3 (P_x against phi), Fig. 9 (dissipation per
mechanism during the stretch) and Fig. 10 (N(r < r_in) of the stretch's snapshots). Registered in
``granular_fw.figures``.
"""

from __future__ import annotations

import math

import numpy as np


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
    from ..materials import material
    from ..physics import compressive_strength_eq9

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
    from ..aggregates.analysis import neighbour_counts
    from ..aggregates.io import read_h5md_box, read_h5md_frame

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
