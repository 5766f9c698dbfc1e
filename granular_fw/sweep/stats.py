"""Confidence intervals over independent realizations (seeds): the Student-t interval of a mean, the
percentile bootstrap of a mean, and the paired difference of two settings measured on the same seeds.

The t interval (the method every ensemble and every collected parameter point reports)::

    x_bar +- t_{1 - alpha/2, n - 1} s / sqrt(n),    s^2 = sum (x_i - x_bar)^2 / (n - 1)

exact for normally distributed seed values (Student 1908; e.g. Wasserman, *All of Statistics*, sec. 10.4);
for the skewed P_max / Eq. 33 of a few seeds the percentile bootstrap (Efron & Tibshirani 1993, ch. 13) is
given beside it. A paired difference d_i = y_i - x_i over seeds measured under both settings from the
same compressed state takes the t interval of the d_i: the realization scatter that both share cancels.
"""

from __future__ import annotations

import math

import numpy as np

LEVEL = 0.95
T_METHOD = "student-t on the seed values: mean +- t(0.975, n-1) s / sqrt(n)"
BOOT_METHOD = "percentile bootstrap of the mean over seeds"


def _finite(values) -> np.ndarray:
    a = np.asarray([v for v in values if v is not None], float)
    return a[np.isfinite(a)]


def t_quantile(p: float, dof: int) -> float:
    """The p quantile of Student's t with ``dof`` degrees of freedom (scipy.stats.t.ppf)."""
    from scipy.stats import t

    return float(t.ppf(p, dof))


def summary(values, level: float = LEVEL) -> dict:
    """{n, mean, sd, sem, ci: [lo, hi], half_width, rel_half_width, method} of the finite ``values``
    (Student-t interval; the interval is [nan, nan] below 2 values: no scatter is known)."""
    a = _finite(values)
    n = len(a)
    mean = float(a.mean()) if n else math.nan
    sd = float(a.std(ddof=1)) if n > 1 else math.nan
    sem = sd / math.sqrt(n) if n > 1 else math.nan
    half = t_quantile(0.5 + level / 2, n - 1) * sem if n > 1 else math.nan
    rel = half / abs(mean) if n > 1 and mean != 0 else math.nan
    return {"n": n, "mean": mean, "sd": sd, "sem": sem, "ci": [mean - half, mean + half], "half_width": half,
            "rel_half_width": rel, "level": level, "method": T_METHOD}


def t_interval(values, level: float = LEVEL) -> tuple[float, float]:
    """The Student-t interval of the mean of ``values`` (module docstring)."""
    lo, hi = summary(values, level)["ci"]
    return lo, hi


def bootstrap_interval(values, level: float = LEVEL, n_boot: int = 4000, seed: int = 20190415) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean: the (1 -+ level)/2 quantiles of the means of
    ``n_boot`` resamples with replacement (fixed generator seed: the same values give the same interval)."""
    a = _finite(values)
    if len(a) < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, len(a), (n_boot, len(a)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def paired(x: dict, y: dict, level: float = LEVEL) -> dict:
    """The paired difference y - x over the keys (seeds) both hold: summary() of d_i = y_i - x_i, plus
    the ratio of the means and the seeds used. ``x``, ``y``: {seed: value}."""
    common = sorted(k for k in set(x) & set(y) if x[k] is not None and y[k] is not None
                    and math.isfinite(x[k]) and math.isfinite(y[k]))
    d = [y[k] - x[k] for k in common]
    out = summary(d, level)
    out["seeds"] = common
    mx = float(np.mean([x[k] for k in common])) if common else math.nan
    out["ratio_of_means"] = float(np.mean([y[k] for k in common])) / mx if common and mx else math.nan
    out["method"] = "paired " + T_METHOD.replace("seed values", "per-seed differences")
    return out


def seeds_for(rel_sd: float, rel_half_width: float, level: float = LEVEL, n_max: int = 100_000) -> int:
    """The smallest n whose t interval half-width t(n-1) rel_sd / sqrt(n) is <= ``rel_half_width`` (both
    relative to the mean): the seed count a target precision needs at a given relative scatter."""
    if not (rel_sd > 0 and rel_half_width > 0):
        raise ValueError(f"rel_sd and rel_half_width must be > 0, got {rel_sd!r}, {rel_half_width!r}")
    for n in range(2, n_max + 1):
        if t_quantile(0.5 + level / 2, n - 1) * rel_sd / math.sqrt(n) <= rel_half_width:
            return n
    return n_max


def welch(x, y, level: float = LEVEL) -> dict:
    """mean(y) - mean(x) of two independent samples (two N, two ensembles) with Welch's interval:
    t(nu) sqrt(s_x^2/n_x + s_y^2/n_y), nu by the Welch-Satterthwaite formula (Welch 1947)."""
    a, b = _finite(x), _finite(y)
    if len(a) < 2 or len(b) < 2:
        return {"diff": math.nan, "ci": [math.nan, math.nan], "dof": math.nan}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    d = float(b.mean() - a.mean())
    se = math.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if va + vb > 0 else float(len(a) + len(b) - 2)
    half = t_quantile(0.5 + level / 2, dof) * se
    return {"diff": d, "ci": [d - half, d + half], "dof": float(dof)}
