"""The rows a figure draws: finished runs, seed means with their 95 % interval, the runs of one control
setting and paired ratios (``granular_fw.figures``; its home before issue 28 re-exports every name)."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

COARSE = "tensile_strength_coarse_Pa"  # the pinned estimator (protocol.analysis.ESTIMATOR)


def _ok(rows):
    return [r for r in rows if r.get("status", "ok") == "ok" and r.get(COARSE) is not None]


def _material(row):
    from ..materials import material

    over = {"radius": float(row["radius"])}
    for key in ("surface_energy", "critical_rolling_displacement"):
        if row.get(key) is not None:
            over[key] = float(row[key])
    return material(row.get("material") or "ice", **over)


def _phi(row):
    return float(row.get("phi_init_measured") or row["phi_init"])


def _eq33(row):
    from ..physics import tensile_strength_eq33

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
    from ..sweep.stats import t_quantile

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
    from ..sweep.fits import boundary_speed, effective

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
    from ..sweep.grid import config_keys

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
