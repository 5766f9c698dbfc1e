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

import numpy as np

# the figures' parts (issue 28): rows.py (seed means, control rows), parameters.py (the sweep figures),
# runs.py (one run's figures); every name is re-exported here, the module they lived in before
from .parameters import (  # noqa: F401
    PEAK,
    _curve_panel,
    _power_fit,
    _vs_phi,
    _vs_phi_by,
    comet_67p_radius,
    fig4,
    fig5,
    fig6,
    fig7,
    fig8,
    fig11,
    fig12,
    fig_67p,
)
from .rows import (  # noqa: F401
    _NOT_SETTINGS,
    C_PHI_MAX,
    COARSE,
    FIG4_PANELS,
    FIGURE_GRIDS,
    _canonical,
    _eq33,
    _errorbar,
    _frozen,
    _has_curves,
    _material,
    _ok,
    _phi,
    ci_half,
    control_rows,
    paired_ratios,
    seed_means,
)
from .runs import FIG10_PHI, _run_curves, fig3, fig9, fig10  # noqa: F401

RUN_FIGURES = ("fig3", "fig9", "fig10")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


FIGURES = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9,
           "fig10": fig10, "fig11": fig11, "fig12": fig12, "67p": fig_67p}


def figure_rows(name: str, source: str, grids=None) -> list[dict]:
    """The rows figure ``name`` draws from: a sweep directory's runs of ``grids`` (default: the figure's
    committed grids, FIGURE_GRIDS, where the directory's manifest holds any of them; else all its runs),
    or a ``table.json``'s rows."""
    import os

    from ..sweep.collect import collect_rows, load_table, read_json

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
