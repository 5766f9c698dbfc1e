"""Fits of T19's laws to a sweep's table, with seed-bootstrap intervals.

* Eq. 25: P_max = P0 phi_init^a (log-log least squares);
* Eq. 31: P_max = P0 (gamma / 100 mJ m^-2)^g (r0 / 0.1 um)^b phi_init^a, the exponents of r0 and gamma
  (T19: b = -1, g = +1) by a joint log-linear least-squares fit over whichever of them vary;
* Eq. 33: C = mean of P_max / (F_c / r0^2 phi_init^1.8) (T19: 0.12);
* the effect of any other setting (N, v_b, k_n, xi_crit): C per value of that setting, and the slope
  d ln C / d ln x with its interval (``effect_slope``).

Intervals come from resampling the seeds with replacement (all runs of a drawn seed go in together, so
the correlation between runs that share an aggregate is kept), with a fixed numpy generator seed.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from .collect import check_kernels, format_cost, sweep_cost
from .grid import config_keys
from .rows import eq33_denominator, effective  # noqa: F401  (their home before issue 28)

# COARSE is the pinned estimator (protocol.analysis.ESTIMATOR: T19 section 2.5 read literally), FINE the other
FINE, COARSE = "tensile_strength_Pa", "tensile_strength_coarse_Pa"
REGRESSORS = ("phi_init", "radius", "surface_energy")
REFERENCE = {"phi_init": 1.0, "radius": 0.1e-6, "surface_energy": 0.1}  # Eq. 31's units
T19 = {"exp_phi_init": 1.8, "exp_radius": -1.0, "exp_surface_energy": 1.0, "C": 0.12, "P0": 6e5}
NOT_EFFECTS = {"seed", "phi_init", "radius", "surface_energy", "material", "threads", "initial_state", "frames"}


@attrs.frozen
class Estimate:
    """A fitted value with its seed-bootstrap standard deviation and percentile interval."""

    value: float
    std: float
    lo: float
    hi: float
    level: float
    n_seeds: int
    n_runs: int
    n_boot: int

    def __str__(self):
        return (f"{self.value:.4g} ± {self.std:.2g} [{self.lo:.4g}, {self.hi:.4g}] "
                f"({self.level:.0%}; {self.n_seeds} seeds, {self.n_runs} runs)")

    def contains(self, x) -> bool:
        return self.lo <= x <= self.hi


def bootstrap(rows, stat, n_boot=1000, seed=20190415, level=0.95) -> dict:
    """``stat(rows) -> {name: value}`` on the rows and on ``n_boot`` resamples of their seeds. Rows of two
    kernel versions are refused (``collect.KernelMixError``): two formulations, two different draws."""
    rows = list(rows)
    check_kernels(rows, "the runs of this fit")
    est = stat(rows)
    by_seed = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append(r)
    seeds = sorted(by_seed)
    rng = np.random.default_rng(seed)
    draws = {k: [] for k in est}
    for _ in range(n_boot):
        pick = rng.integers(0, len(seeds), len(seeds))
        try:
            v = stat([r for i in pick for r in by_seed[seeds[i]]])
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
            continue  # a resample that cannot be fitted (e.g. one value of a regressor)
        for k in est:
            draws[k].append(v.get(k, math.nan))
    out = {}
    for k, e in est.items():
        a = np.asarray(draws[k], float)
        a = a[np.isfinite(a)]
        lo, hi = np.quantile(a, [(1 - level) / 2, (1 + level) / 2]) if len(a) else (math.nan, math.nan)
        out[k] = Estimate(float(e), float(a.std(ddof=1)) if len(a) > 1 else math.nan, float(lo), float(hi), level,
                          len(seeds), len(rows), len(a))
    return out


def usable(rows, key=COARSE):
    """Successful runs with a finite, positive ``key``."""
    return [r for r in rows if r.get("status", "ok") == "ok" and isinstance(r.get(key), (int, float))
            and math.isfinite(r[key]) and r[key] > 0]


def varying(rows, keys=REGRESSORS):
    return [k for k in keys if len({effective(r, k) if k != "phi_init" else r["phi_init"] for r in rows}) > 1]


def power_law(rows, key=COARSE, regressors=None) -> dict:
    """log P = log P0 + sum_k a_k log(x_k / x_ref): {'P0': ..., 'exp_<k>': ...} over the varying regressors."""
    regressors = varying(rows) if regressors is None else list(regressors)
    if not regressors:
        raise ValueError("no regressor varies among these runs")
    y = np.log([r[key] for r in rows])
    x = np.column_stack([np.ones(len(rows))] + [np.log([effective(r, k) / REFERENCE[k] for r in rows])
                                                for k in regressors])
    if np.linalg.matrix_rank(x) < x.shape[1]:
        raise ValueError("degenerate design: a regressor takes one value")
    coef = np.linalg.lstsq(x, y, rcond=None)[0]
    return {"P0": float(np.exp(coef[0])), **{f"exp_{k}": float(c) for k, c in zip(regressors, coef[1:])}}


def coefficient_c(rows, key=COARSE) -> dict:
    if not rows:
        raise ValueError("no runs")
    return {"C": float(np.mean([r[key] / eq33_denominator(r) for r in rows]))}


def mean_of(rows, key) -> dict:
    vals = [r[key] for r in rows if isinstance(r.get(key), (int, float)) and math.isfinite(r[key])]
    if not vals:
        raise ValueError(f"no finite {key}")
    return {"mean": float(np.mean(vals))}


def fit_eq25(rows, key=COARSE, **kw) -> dict:
    rows = usable(rows, key)
    return bootstrap(rows, lambda rs: power_law(rs, key, ["phi_init"]), **kw)


def fit_eq31(rows, key=COARSE, **kw) -> dict:
    rows = usable(rows, key)
    regs = varying(rows)
    return bootstrap(rows, lambda rs: power_law(rs, key, regs), **kw)


def fit_c(rows, key=COARSE, **kw) -> dict:
    return bootstrap(usable(rows, key), lambda rs: coefficient_c(rs, key), **kw)["C"]


def by_level(rows, by, stat, **kw) -> dict:
    """{value of ``by``: bootstrap(stat) over the runs with that value}."""
    levels = sorted({r.get(by) for r in rows}, key=lambda v: (v is None, v if v is not None else 0))
    return {v: bootstrap([r for r in rows if r.get(by) == v], stat, **kw) for v in levels}


def effects(rows, key=COARSE, **kw) -> dict:
    """{setting: {value: C}} for every setting other than phi_init, r0, gamma and seed that varies."""
    rows = usable(rows, key)
    out = {}
    for k in config_keys():
        if k not in NOT_EFFECTS and len({r.get(k) for r in rows}) > 1:
            out[k] = {v: e["C"] for v, e in by_level(rows, k, lambda rs: coefficient_c(rs, key), **kw).items()}
    return out


def boundary_speed(row):
    """The row's v_b [m/s]: "auto" (None) as resolved, 0.2 c_s,eff of its measured phi; None if unknown."""
    v = row.get("boundary_speed_m_s") if row.get("boundary_speed") is None else row["boundary_speed"]
    return float(v) if v is not None else None


def _level(row, setting):
    """A setting's value as a number: v_b as resolved, a material default where the row leaves it unset;
    None where it has none."""
    if setting == "boundary_speed":
        return boundary_speed(row)
    try:
        v = effective(row, setting)
    except (AttributeError, TypeError, ValueError, KeyError):
        return None
    return v if isinstance(v, (int, float)) and math.isfinite(v) else None


def effect_slope(rows, setting, key=COARSE, **kw):
    """d ln C / d ln x of a positive numeric setting x (N, v_b, k_n, xi_crit), with its seed-bootstrap
    interval: least squares of ln(P_max / Eq. 33) on ln x. Where a compressed state serves several levels
    (v_b: one aggregate stretched at every speed), the comparison is paired, with one intercept per state;
    else (N, k_n, xi_crit: each level compresses its own state) one common intercept. Levels <= 0 (k_n = 0)
    are left out. T19's "no effect" reads as an interval that holds 0. None when < 2 levels are usable.

    Returns (Estimate, paired)."""
    level = {id(r): _level(r, setting) for r in usable(rows, key)}
    use = [r for r in usable(rows, key) if level[id(r)] is not None and level[id(r)] > 0]
    if len({level[id(r)] for r in use}) < 2:
        return None
    state = {id(r): r.get("state_hash") or id(r) for r in use}
    by_state = {}
    for r in use:
        by_state.setdefault(state[id(r)], set()).add(level[id(r)])
    paired = any(len(v) > 1 for v in by_state.values())
    code = {h: i for i, h in enumerate(by_state)}

    def stat(rs):  # a resample holds the same row objects: levels and states are looked up, not recomputed
        y = np.log([r[key] / eq33_denominator(r) for r in rs])
        x = np.log([level[id(r)] for r in rs])
        if paired:  # within-state: subtract each state's mean (one intercept per state)
            g = np.array([code[state[id(r)]] for r in rs])
            for h in np.unique(g):
                m = g == h
                y[m] -= y[m].mean()
                x[m] -= x[m].mean()
        else:
            y, x = y - y.mean(), x - x.mean()
        sxx = float(x @ x)
        if sxx <= 0:
            raise ValueError("one level")
        return {"slope": float(x @ y) / sxx}

    return bootstrap(use, stat, **kw)["slope"], paired


def _show(v):
    return "default" if v is None else f"{v:g}" if isinstance(v, float) else str(v)


def groups(rows) -> dict:
    """Rows split by every setting but phi_init, r0, gamma and seed: {label naming what differs: rows}."""
    keys = [k for k in config_keys() if k not in NOT_EFFECTS or k == "material"]
    parts = {}
    for r in rows:
        parts.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    differ = [i for i in range(len(keys)) if len({p[i] for p in parts}) > 1]
    return {", ".join(f"{keys[i]} = {_show(p[i])}" for i in differ) or "all runs": rs for p, rs in parts.items()}


def _fit_lines(rs, key, n_boot):
    regs = varying(rs)
    lines = []
    if "phi_init" in regs:  # Eq. 25 at each (r0, gamma)
        subs = {}
        for r in rs:
            subs.setdefault((effective(r, "radius"), effective(r, "surface_energy")), []).append(r)
        for (r0, g), sub in sorted(subs.items()):
            if len({r["phi_init"] for r in sub}) > 1:
                f = fit_eq25(sub, key, n_boot=n_boot)
                at = f" at r0 = {r0 * 1e6:g} um, gamma = {g * 1e3:g} mJ m^-2" if len(subs) > 1 else ""
                lines.append(f"  Eq. 25{at}: exponent a = {f['exp_phi_init']} (T19 1.8); P0 = {f['P0']} Pa "
                             "(T19 ~6e5 for ice, 0.1 um)")
    if set(regs) - {"phi_init"}:
        f = fit_eq31(rs, key, n_boot=n_boot)
        lines += [f"  Eq. 31, joint fit: exponent of {k} = {f['exp_' + k]} (T19 {T19['exp_' + k]:+g})" for k in regs]
    return lines


def report(rows, keys=(COARSE, FINE), n_boot=1000) -> str:
    """The fits as text (``granular-fw fit DIR``): per group of runs that share every setting but
    phi_init, r0, gamma and seed, Eqs. 25 and 31 where they vary and C of Eq. 33; then C per value of every
    other setting that varies, and phi_peak / phi_init per phi_init. The pinned estimator (``COARSE``,
    T19 section 2.5) is the headline, the short windows' maximum the other column. Runs of two kernel
    versions are never pooled: each version is reported on its own."""
    versions = sorted({r.get("kernel_version") or "k1" for r in rows if r.get("status", "ok") == "ok"})
    if len(versions) > 1:
        return "\n\n".join(f"=== kernel {v} (runs of other kernel versions are not pooled) ===\n"
                             + report([r for r in rows if (r.get("kernel_version") or "k1") == v], keys, n_boot)
                             for v in versions)
    lines = []
    ok = [r for r in rows if r.get("status", "ok") == "ok"]
    lines.append(f"{len(rows)} runs, {len(ok)} ok, {sum(r.get('status') == 'failed' for r in rows)} failed, "
                 f"{len({r.get('seed') for r in ok})} seeds; intervals: seed bootstrap, {n_boot} resamples, 95 %")
    lines.append(format_cost(sweep_cost(rows)))
    for key in keys:
        use = usable(rows, key)
        if not use:
            continue
        role = "pinned estimator, T19 section 2.5" if key == COARSE else "the other column" if key == FINE else ""
        lines.append(f"\n== P_max = {key}{f' ({role})' if role else ''} ==")
        for label, rs in groups(use).items():
            fits = _fit_lines(rs, key, n_boot)
            if fits or len(groups(use)) == 1:
                lines += [f"[{label}]"] + fits + [f"  Eq. 33: C = {fit_c(rs, key, n_boot=n_boot)} (T19 0.12)"]
        for k, levels in effects(use, key, n_boot=n_boot).items():
            lines.append(f"effect of {k} on C (T19: none within the error):")
            lines += [f"    {k} = {_show(v)}: C = {e}" for v, e in levels.items()]
            sl = effect_slope(use, k, key, n_boot=n_boot)
            if sl is not None:
                est, paired = sl
                lines.append(f"    d ln C / d ln {k} = {est}; {'holds' if est.contains(0.0) else 'excludes'} 0"
                             f" ({'paired by compressed state' if paired else 'unpaired'}{', levels > 0' if 0 in levels else ''})")
        peak = key.replace("tensile_strength", "phi_at_peak").replace("_Pa", "_over_phi_init")
        if any(peak in r for r in use):
            tr = by_level(use, "phi_init", lambda rs: mean_of(rs, peak), n_boot=n_boot)
            lines.append(f"phi_peak / phi_init ({peak}; T19 'about half'):")
            lines += [f"    phi_init = {v:g}: {e['mean']}" for v, e in tr.items()]
    return "\n".join(lines)
