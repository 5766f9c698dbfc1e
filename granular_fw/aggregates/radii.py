"""Monomer radius distributions: log-normal draws, radii files, the mean radii of a distribution, and phi.

A log-normal radius ln r ~ Normal(ln m, sigma^2) with median m has the moments (e.g. Aitchison & Brown 1957,
'The Lognormal Distribution', Ch. 2)::

    E[r^k] = m^k exp(k^2 sigma^2 / 2),                                                            (1)

so its mean is m exp(sigma^2/2) and its variance m^2 exp(sigma^2) (exp(sigma^2) - 1). Inverting these for a
given mean mu and standard deviation s (Gundlach et al. 2018's ice: mu = 2.38 um, s = 1.11 um)::

    sigma^2 = ln(1 + s^2 / mu^2),   m = mu exp(-sigma^2 / 2).                                     (2)

The mean radii that T19 Eq. 31/33 could take for a polydisperse aggregate (issue 26) follow from (1)::

    number mean <r>          = m exp(sigma^2 / 2)
    <r^2>/<r>                = m exp(3 sigma^2 / 2)
    <r^3>/<r^2>              = m exp(5 sigma^2 / 2)      (the Sauter mean)
    harmonic 1/<1/r>         = m exp(-sigma^2 / 2)

and, over the contacts of an aggregate, the mean reduced radius <R> with R = r_i r_j / (r_i + r_j)
(= r0/2 for equal spheres, T19 Eq. 2).
"""

from __future__ import annotations

import math
import os
from typing import Optional

import attrs
import numpy as np

__all__ = [
    "GUNDLACH_2018_MEAN",
    "GUNDLACH_2018_SD",
    "MAX_RADIUS_SIGMA",
    "MeanRadii",
    "check_radius_sigma",
    "filling_factor_of",
    "lognormal_from_mean_sd",
    "lognormal_mean_radii",
    "lognormal_mean_sd",
    "lognormal_moment",
    "lognormal_radii",
    "mean_radii",
    "mass_weights",
    "monomer_radii",
    "read_radii_file",
    "reduced_radii",
]

#: Gundlach et al. (2018), water-ice aggregates: monomer radius 2.38 +/- 1.11 um (mean and s.d.; T19 Sec. 4.2)
GUNDLACH_2018_MEAN = 2.38e-6
GUNDLACH_2018_SD = 1.11e-6

#: largest sigma of ln r accepted: at 1.5 the 1-in-10^4 radius is exp(2 x 3.7 x 1.5) ~ 7e4 times the smallest,
#: far beyond any measured dust or ice (Gundlach's is 0.44) and beyond what one time step can resolve
MAX_RADIUS_SIGMA = 1.5


def check_radius_sigma(sigma) -> float:
    """sigma of ln r as a float in [0, MAX_RADIUS_SIGMA]; ValueError naming ``radius_sigma`` otherwise."""
    try:
        s = float(sigma)
    except (TypeError, ValueError):
        raise ValueError(f"radius_sigma (sigma of ln r) must be a number in [0, {MAX_RADIUS_SIGMA}], got {sigma!r}") from None
    if not (math.isfinite(s) and 0.0 <= s <= MAX_RADIUS_SIGMA):
        raise ValueError(f"radius_sigma (sigma of ln r) must lie in [0, {MAX_RADIUS_SIGMA}], got {sigma!r}")
    return s


def lognormal_radii(n: int, median: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` radii r = median exp(sigma z), z standard normal drawn from ``rng`` (Eq. 1's distribution)."""
    sigma = check_radius_sigma(sigma)
    if not (math.isfinite(median) and median > 0):
        raise ValueError(f"median radius must be a finite length > 0 m, got {median!r}")
    return median * np.exp(sigma * rng.standard_normal(int(n)))


def read_radii_file(path, n: Optional[int] = None) -> np.ndarray:
    """Radii (m) from a text file, one per line: a bare number in metres or a length such as ``2.3um``.

    Blank lines and ``#`` comments are skipped. Every radius must be finite and > 0; with ``n`` the file must
    hold exactly ``n`` radii. Errors name the file and the line.
    """
    from ..preflight import InputError
    from .lengths import parse_length

    name = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.readlines()
    except FileNotFoundError:
        raise InputError(f"radii_file {name!r}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"radii_file {name!r} cannot be read as text ({exc})") from None
    out = []
    for lineno, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            r = parse_length(text)
        except ValueError:
            raise InputError(f"radii_file {name!r} line {lineno}: {text!r} is not a radius "
                             "(one per line, metres or e.g. '2.3um')") from None
        if not r > 0:
            raise InputError(f"radii_file {name!r} line {lineno}: radius must be > 0 m, got {text!r}")
        out.append(r)
    if not out:
        raise InputError(f"radii_file {name!r} holds no radii (one per line, metres)")
    if n is not None and len(out) != int(n):
        raise InputError(f"radii_file {name!r} holds {len(out)} radii; the aggregate needs exactly n = {n}")
    return np.asarray(out, dtype=np.float64)


def mass_weights(radii) -> np.ndarray:
    """Relative monomer masses m_i proportional to r_i^3 (one material density)."""
    r = np.asarray(radii, dtype=np.float64)
    return r * r * r


def filling_factor_of(radii, volume: float) -> float:
    """phi = sum_i (4/3) pi r_i^3 / V (T19 Eq. 24 with one volume per monomer)."""
    if not (math.isfinite(volume) and volume > 0):
        raise ValueError(f"volume must be a finite volume > 0 m^3, got {volume!r}")
    return float(4.0 / 3.0 * math.pi * np.sum(mass_weights(radii)) / volume)


def reduced_radii(radii, pairs) -> np.ndarray:
    """R = r_i r_j / (r_i + r_j) of each pair (i, j) (T19 Eq. 2 for unequal spheres; r0/2 when equal)."""
    r = np.asarray(radii, dtype=np.float64)
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ri, rj = r[p[:, 0]], r[p[:, 1]]
    return ri * rj / (ri + rj)


@attrs.frozen
class MeanRadii:
    """The candidate mean radii of a distribution (m). ``contact_reduced`` is the mean of R over the
    contacts when they were given (nan otherwise); ``2 contact_reduced`` is its equal-sphere radius."""

    number_mean: float
    r2_over_r1: float
    r3_over_r2: float
    harmonic: float
    contact_reduced: float = math.nan

    def as_dict(self) -> dict:
        return attrs.asdict(self)


def mean_radii(radii, contacts=None) -> MeanRadii:
    """<r>, <r^2>/<r>, <r^3>/<r^2>, 1/<1/r> of ``radii``, and <R> over ``contacts`` (M, 2) when given."""
    r = np.asarray(radii, dtype=np.float64).ravel()
    if r.size == 0 or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("radii must be a non-empty array of finite lengths > 0 m")
    m1, m2, m3 = r.mean(), np.mean(r * r), np.mean(r * r * r)
    rc = math.nan
    if contacts is not None and len(np.asarray(contacts).reshape(-1, 2)):
        rc = float(reduced_radii(r, contacts).mean())
    return MeanRadii(number_mean=float(m1), r2_over_r1=float(m2 / m1), r3_over_r2=float(m3 / m2),
                     harmonic=float(1.0 / np.mean(1.0 / r)), contact_reduced=rc)


def lognormal_moment(median: float, sigma: float, k: float) -> float:
    """E[r^k] = m^k exp(k^2 sigma^2 / 2) of a log-normal with median m (Eq. 1)."""
    return median**k * math.exp(0.5 * k * k * sigma * sigma)


def lognormal_mean_radii(median: float, sigma: float) -> MeanRadii:
    """The analytic mean radii of a log-normal (module docstring); ``contact_reduced`` stays nan (it
    depends on which monomers touch, not on the distribution alone)."""
    mom = [lognormal_moment(median, sigma, k) for k in (-1, 1, 2, 3)]
    return MeanRadii(number_mean=mom[1], r2_over_r1=mom[2] / mom[1], r3_over_r2=mom[3] / mom[2], harmonic=1.0 / mom[0])


def lognormal_from_mean_sd(mean: float, sd: float):
    """(median, sigma of ln r) of the log-normal with this mean and standard deviation (Eq. 2)."""
    if not (math.isfinite(mean) and mean > 0):
        raise ValueError(f"mean radius must be a finite length > 0 m, got {mean!r}")
    if not (math.isfinite(sd) and sd >= 0):
        raise ValueError(f"radius standard deviation must be a finite length >= 0 m, got {sd!r}")
    s2 = math.log1p((sd / mean) ** 2)
    return mean * math.exp(-0.5 * s2), math.sqrt(s2)


def lognormal_mean_sd(median: float, sigma: float):
    """(mean, standard deviation) of the log-normal with this median and sigma of ln r (Eq. 1)."""
    mean = median * math.exp(0.5 * sigma * sigma)
    return mean, mean * math.sqrt(math.expm1(sigma * sigma))


def monomer_radii(n: int, radius, sigma: float, radii, rng: np.random.Generator):
    """(reference radius r_ref [m], radii / r_ref or None) of the ``n`` monomers of a generator.

    ``radii`` (n,) given: those (``radius`` None: r_ref = their median); else ``sigma`` > 0: log-normal draws
    of median ``radius`` from ``rng``; else None (equal spheres of ``radius``, nothing drawn, so the
    generator's stream is the one of the monodisperse algorithm). All-equal radii also give None.
    """
    sigma = check_radius_sigma(sigma)
    if radii is not None:
        if sigma > 0:
            raise ValueError("give radius_sigma (log-normal radii) or radii (e.g. a radii_file), not both")
        r = np.asarray(radii, dtype=np.float64).ravel()
        if r.shape != (n,):
            raise ValueError(f"radii must hold one radius per monomer, n = {n}, got {r.size}")
        if not (np.all(np.isfinite(r)) and np.all(r > 0)):
            raise ValueError("radii must be finite lengths > 0 m")
        ref = float(np.median(r)) if radius is None else float(radius)
        rel = r / ref
    elif radius is None:
        raise ValueError("radius (the median monomer radius, m) is needed without radii")
    elif sigma > 0:
        ref = float(radius)
        rel = lognormal_radii(n, 1.0, sigma, rng)
    else:
        return float(radius), None
    return ref, (None if np.all(rel == 1.0) else rel)
