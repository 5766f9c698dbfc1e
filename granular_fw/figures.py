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

Every line drawn is computed here from ``granular_fw.physics``; points are seed means with the seed
standard deviation.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

COARSE = "tensile_strength_coarse_Pa"
SWEEP_FIGURES = ("fig4", "fig5", "fig6", "fig7", "fig8", "fig11", "fig12", "67p")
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


def _errorbar(ax, stats, scale=1.0, **kw):
    x = np.array(list(stats)) * scale
    m = np.array([s[0] for s in stats.values()])
    e = np.array([s[1] for s in stats.values()])
    ax.errorbar(x, m, yerr=e, fmt="o", capsize=3, **kw)
    return x, m


def fig4(rows, ax_set):
    axes = ax_set(1, 3, (12, 3.8))
    for ax, key, label, scale in zip(axes, ("n", "boundary_speed", "damping_coefficient"),
                                     ("N", "v_b [cm/s]", "k_n"), (1, 100, 1)):
        st = seed_means(rows, key, value=lambda r: r[COARSE] / _eq33(r))
        if st:
            _errorbar(ax, st, scale)
        ax.axhline(1.0, color="k", ls="--", lw=0.8, label="Eq. 33 (C = 0.12)")
        ax.set_xlabel(label)
        if key != "damping_coefficient":
            ax.set_xscale("log")
        ax.set_ylabel(r"$P_{max}$ / Eq. 33")
    axes[0].legend(fontsize=7)


def _vs_phi(rows, ax, material_rows=None, label="simulation"):
    from .physics import tensile_strength_eq33

    st = seed_means(rows if material_rows is None else material_rows, "phi_init")
    if not st:
        return
    x, m = _errorbar(ax, st, label=label + " (seed mean, std)")
    row = _ok(rows if material_rows is None else material_rows)[0]
    g = np.geomspace(min(x) / 1.5, max(x) * 1.5, 50)
    ax.loglog(g, tensile_strength_eq33(_material(row), g), "k--", lw=0.8, label="Eq. 33 (C = 0.12)")
    a, lnp0 = np.polyfit(np.log(x), np.log(m), 1) if len(x) > 1 else (math.nan, math.nan)
    if math.isfinite(a):
        ax.loglog(g, np.exp(lnp0) * g**a, "r-", lw=0.8, label=rf"fit: $\phi^{{{a:.2f}}}$")
    ax.set_xlabel(r"$\phi_{init}$")
    ax.set_ylabel(r"$P_{max}$ [Pa]")
    ax.legend(fontsize=7)


def fig5(rows, ax_set):
    _vs_phi(rows, ax_set(1, 1, (5, 4))[0])


def _vs_param(rows, key, unit_scale, xlabel, exponent, ax_set):
    ax = ax_set(1, 1, (5, 4))[0]
    st = seed_means(rows, key)
    if not st:
        return
    x, m = _errorbar(ax, st, unit_scale, label="simulation (seed mean, std)")
    ref = _ok(rows)[0]
    g = np.geomspace(min(x) / 1.5, max(x) * 1.5, 50)
    x0 = np.array(list(st))[0] * unit_scale
    pred0 = float(np.mean([_eq33(r) for r in _ok(rows) if r.get(key) == ref.get(key)]))
    ax.loglog(g, pred0 * (g / (float(ref[key]) * unit_scale)) ** exponent, "k--", lw=0.8,
              label=f"Eq. 31 slope {exponent:+g}")
    if len(x) > 1:
        b, c = np.polyfit(np.log(x), np.log(m), 1)
        ax.loglog(g, np.exp(c) * g**b, "r-", lw=0.8, label=f"fit slope {b:+.2f}")
    del x0
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$P_{max}$ [Pa]")
    ax.legend(fontsize=7)


def fig6(rows, ax_set):
    _vs_param(rows, "radius", 1e6, r"$r_0$ [$\mu$m]", -1.0, ax_set)


def fig7(rows, ax_set):
    rows = [dict(r, surface_energy=r.get("surface_energy") or _material(r).surface_energy) for r in rows]
    _vs_param(rows, "surface_energy", 1e3, r"$\gamma$ [mJ m$^{-2}$]", 1.0, ax_set)


def fig8(rows, ax_set):
    rows = [dict(r, critical_rolling_displacement=r.get("critical_rolling_displacement")
                 or _material(r).critical_rolling_displacement) for r in rows]
    _vs_param(rows, "critical_rolling_displacement", 1e10, r"$\xi_{crit}$ [$\AA$]", 0.0, ax_set)


def fig11(rows, ax_set):
    sil = [r for r in _ok(rows) if r.get("material") == "silicate"]
    _vs_phi(rows, ax_set(1, 1, (5, 4))[0], sil, "silicate")


def fig12(rows, ax_set):
    from .materials import material
    from .physics import tensile_strength_eq33

    ax = ax_set(1, 1, (5, 4))[0]
    ice = [r for r in _ok(rows) if (r.get("material") or "ice") == "ice"]
    if ice:
        _vs_phi(rows, ax, ice, "ice")
    g = np.geomspace(0.05, 0.6, 50)
    for r0 in (1.27e-6, 2.38e-6, 3.49e-6):  # Gundlach et al. 2018's monomer radii
        ax.loglog(g, tensile_strength_eq33(material("ice", radius=r0), g), ":", label=f"Eq. 33, r0 = {r0 * 1e6:.2f} um")
    ax.legend(fontsize=7)


def comet_67p_radius(c, p_range=(3.0, 200.0), phi=0.20, gamma=0.020):
    """r0 [m] with C F_c / r0^2 phi^1.8 = P, F_c = 3 pi gamma R, R = r0/2 (T19 section 4.3): returns
    (r0 at the largest P, r0 at the smallest P)."""
    r = [c * 3.0 * math.pi * gamma * phi**1.8 / (2.0 * p) for p in p_range]
    return min(r), max(r)


def fig_67p(rows, ax_set):
    from .sweep.fits import fit_c

    ax = ax_set(1, 1, (5, 4))[0]
    est = fit_c(_ok(rows), n_boot=300) if _ok(rows) else None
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
    ax.invert_xaxis()
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$P_x$ [Pa]")
    ax.legend(fontsize=7)


def fig9(path, ax_set):
    _, _, _, energy, e_step, start, _ = _run_curves(path)
    ax = ax_set(1, 1, (5.5, 4))[0]
    m = e_step >= start
    for ch in ("normal", "sliding", "rolling", "twisting", "damping"):
        y = energy.get("dissipated_" + ch)
        if y is not None and m.any():
            ax.plot(e_step[m] - start, y[m] - y[m][0], label=ch)
    ax.set_yscale("symlog", linthresh=1e-22)
    ax.set_xlabel("steps since the stretch started")
    ax.set_ylabel("dissipated energy [J]")
    ax.legend(fontsize=7)


def fig10(path, ax_set):
    from .aggregates.analysis import neighbour_counts
    from .aggregates.io import read_h5md_box, read_h5md_frame

    agg, _ = read_h5md_frame(path, -1)
    box = read_h5md_box(path, -1)
    r0 = agg.radius
    r_in = np.geomspace(2 * r0, 0.45 * float(np.min(box)) if box is not None else 30 * r0, 20)
    n_in = neighbour_counts(agg.positions, r_in, box)
    ax = ax_set(1, 1, (5, 4))[0]
    ax.loglog(r_in / r0, n_in, "o", label="simulation (last frame)")
    for d, ls in ((2, "--"), (3, ":")):
        ax.loglog(r_in / r0, n_in[0] * (r_in / r_in[0]) ** d, "k" + ls, lw=0.8, label=f"D = {d}")
    ax.set_xlabel(r"$r_{in} / r_0$")
    ax.set_ylabel(r"$N(r < r_{in})$")
    ax.legend(fontsize=7)


FIGURES = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9,
           "fig10": fig10, "fig11": fig11, "fig12": fig12, "67p": fig_67p}


def make_figure(name: str, source: str, out: str) -> str:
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
        from .sweep.collect import load_table

        rows = load_table(source)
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


def register(sub):
    sp = sub.add_parser("figure", help="draw a T19 figure from a sweep directory or a tensile run")
    sp.add_argument("name", help=", ".join(FIGURES))
    sp.add_argument("source", help="sweep directory / table.json (fig4-8, 11, 12, 67p) or a run's .h5 (fig3, 9, 10)")
    sp.add_argument("-o", "--out", default=None, help="PNG path (default <name>.png)")
    sp.set_defaults(func=lambda a: print("wrote", make_figure(a.name, a.source, a.out or f"{a.name}.png")) or 0)
