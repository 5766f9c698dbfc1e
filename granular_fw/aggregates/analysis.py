"""Structure analysis of aggregates and contact networks.

* radius of gyration, R_g^2 = <|x - x_cm|^2> over monomer centres (model_spec E); for unequal monomers
  mass-weighted, R_g^2 = sum m_i |x_i - x_cm|^2 / sum m_i with m_i ~ r_i^3 (one density);
* fractal dimension D and prefactor k0 of N = k0 (R_g/r0)^D, fitted as ln N = ln k0 + D <ln(R_g/r0)>_N, i.e.
  ln N regressed on the mean of ln(R_g/r0) over all clusters of size N (Mukai et al. 1992; Okuzumi et al. 2009).
  Regressing one point per cluster with R_g on the abscissa would put the scatter of R_g into the slope and
  bias D low (the issue quotes 1.74 against 1.89-1.94);
* N(r < r_in), the number of monomers within r_in of a monomer averaged over all monomers, periodic images
  included when a box is given (Tatsuuma et al. 2019, Eq. 32 and Fig. 10);
* coordination numbers and their distribution; geometric contacts d_ij <= r_i + r_j + tolerance;
* percolation of a periodic contact network by image shifts (model_spec F.6), in percolation.py and
  re-exported here.
"""

from __future__ import annotations

import math
from typing import Dict, Iterable, Optional, Sequence, Tuple, Union

import attrs
import numpy as np

from .bcca import Aggregate
from .contacts import contact_pairs
from .percolation import (
    _box_array,
    minimum_image_shifts,
    network_images,
    percolates,
    spanning_axes,
    unwrap_positions,
)

__all__ = [
    "radius_of_gyration",
    "subcluster_radii_of_gyration",
    "cluster_size_samples",
    "FractalFit",
    "fit_fractal_dimension",
    "fractal_fit",
    "mass_radius_dimension",
    "neighbour_counts",
    "power_law_slope",
    "coordination_numbers",
    "coordination_distribution",
    "contact_pairs",
    "minimum_image_shifts",
    "network_images",
    "spanning_axes",
    "percolates",
    "unwrap_positions",
]

ArrayLike = Union[np.ndarray, Sequence]


# --------------------------------------------------------------------------------------------------------------
# Radius of gyration and fractal dimension
# --------------------------------------------------------------------------------------------------------------


def _masses(radii, n: int) -> Optional[np.ndarray]:
    """Relative masses r_i^3 (None for equal monomers)."""
    if radii is None:
        return None
    r = np.asarray(radii, dtype=np.float64).ravel()
    if r.shape != (n,) or not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise ValueError(f"radii must be N = {n} finite lengths > 0, got shape {r.shape}")
    return r * r * r


def radius_of_gyration(positions: ArrayLike, radii: Optional[ArrayLike] = None) -> float:
    """R_g = sqrt(<|x - x_cm|^2>) of the monomer centres (same unit as ``positions``); with ``radii`` the
    mass-weighted R_g^2 = sum m_i |x_i - x_cm|^2 / sum m_i, m_i ~ r_i^3, x_cm the centre of mass."""
    x = np.asarray(positions, dtype=np.float64)
    w = _masses(radii, len(x))
    if w is None:
        d = x - x.mean(axis=0)
        return float(np.sqrt(np.einsum("ij,ij->", d, d) / len(x)))
    d = x - (w[:, None] * x).sum(axis=0) / w.sum()
    return float(np.sqrt(np.einsum("i,ij,ij->", w, d, d) / w.sum()))


def subcluster_radii_of_gyration(positions: ArrayLike, sizes: Optional[Iterable[int]] = None,
                                 radii: Optional[ArrayLike] = None) -> Dict[int, np.ndarray]:
    """R_g of every aligned block of ``m`` monomers, for each ``m`` in ``sizes`` (powers of two); with
    ``radii`` mass-weighted as :func:`radius_of_gyration`.

    For a BCCA from :func:`generate_bcca` the aligned blocks of 2**l monomers are exactly the level-l
    sub-clusters, each an independent BCCA of 2**l monomers, so this yields the whole hierarchy at once.
    Default sizes: 2, 4, ..., N.
    """
    x = np.asarray(positions, dtype=np.float64)
    w = _masses(radii, len(x))
    n = len(x)
    if n < 1 or n & (n - 1):
        raise ValueError(f"sub-cluster levels need N = 2**k monomers, got N={n}")
    if sizes is None:
        sizes = [1 << level for level in range(1, n.bit_length())]
    out = {}
    for m in sizes:
        m = int(m)
        if m < 1 or m > n or m & (m - 1):
            raise ValueError(f"sub-cluster size must be a power of two in [1, {n}], got {m}")
        b = x.reshape(n // m, m, 3)
        if w is None:
            d = b - b.mean(axis=1, keepdims=True)
            out[m] = np.sqrt(np.einsum("bij,bij->b", d, d) / m)
        else:
            wb = w.reshape(n // m, m)
            ws = wb.sum(axis=1)
            d = b - (np.einsum("bi,bij->bj", wb, b) / ws[:, None])[:, None, :]
            out[m] = np.sqrt(np.einsum("bi,bij,bij->b", wb, d, d) / ws)
    return out


def cluster_size_samples(agg: Aggregate, hierarchy: bool = True) -> Dict[int, np.ndarray]:
    """ln(R_g/r0) samples by cluster size N: the whole aggregate, plus every sub-cluster when the
    aggregate is hierarchical (BCCA order) and ``hierarchy`` is true. Unequal monomers: the mass-weighted
    R_g over the median radius r0, N the number of monomers."""
    if hierarchy and agg.hierarchical:
        rg = subcluster_radii_of_gyration(agg.positions, radii=agg.radii)
    else:
        rg = {agg.n: np.array([radius_of_gyration(agg.positions, agg.radii)])}
    return {m: np.log(v / agg.radius) for m, v in rg.items()}


@attrs.frozen(eq=False)
class FractalFit:
    """Result of the fit ln N = ln k0 + D <ln(R_g/r0)>.

    ``D_err`` and ``k0_err`` are ordinary least-squares standard errors from the residuals of the fit over
    the sizes (k0_err = k0 * se(ln k0)); ``D_boot_err``/``k0_boot_err`` are bootstrap standard errors over the
    aggregates (seeds) when requested, nan otherwise. ``local_D[j]`` is the slope between sizes j and j+1.
    """

    D: float
    D_err: float
    k0: float
    k0_err: float
    sizes: np.ndarray
    mean_log_rg: np.ndarray
    sem_log_rg: np.ndarray
    n_samples: np.ndarray
    local_D: np.ndarray
    n_aggregates: int = 0
    weighted: bool = False
    D_boot_err: float = math.nan
    k0_boot_err: float = math.nan

    @property
    def n_min(self) -> int:
        return int(self.sizes[0])

    @property
    def n_max(self) -> int:
        return int(self.sizes[-1])

    def __str__(self) -> str:
        err = self.D_err if math.isnan(self.D_boot_err) else self.D_boot_err
        kerr = self.k0_err if math.isnan(self.k0_boot_err) else self.k0_boot_err
        how = ("WLS" if self.weighted else "OLS") if math.isnan(self.D_boot_err) else "bootstrap over aggregates"
        return (
            f"D = {self.D:.3f} +/- {err:.3f}, k0 = {self.k0:.3f} +/- {kerr:.3f} ({how} errors; "
            f"N = {self.n_min} ... {self.n_max}, {len(self.sizes)} sizes"
            + (f", {self.n_aggregates} aggregates" if self.n_aggregates else "")
            + ")"
        )


def fit_fractal_dimension(sizes: ArrayLike, log_rg_samples: Sequence[ArrayLike], weighted: bool = False) -> FractalFit:
    """Fit N = k0 (R_g/r0)^D from samples of ln(R_g/r0) at each cluster size.

    Parameters
    ----------
    sizes : (L,) cluster sizes N_j (L >= 2, increasing).
    log_rg_samples : L arrays; entry j holds ln(R_g/r0) of every cluster of size N_j (all seeds, all
        sub-clusters).

    weighted : weight size j by its number of clusters n_j (the precision of x_j if every cluster scatters
        alike). Default False: ordinary least squares, one point per size, as in the literature. Weighting
        helps a single aggregate, whose top levels hold only 1, 2, 4 clusters.

    The regression is ln N_j = ln k0 + D x_j with x_j = mean ln(R_g/r0) at N_j.
    """
    sizes = np.asarray(sizes, dtype=np.float64)
    if sizes.ndim != 1 or len(sizes) < 2 or len(log_rg_samples) != len(sizes):
        raise ValueError("need at least two sizes and one sample array per size")
    order = np.argsort(sizes)
    sizes = sizes[order]
    samples = [np.asarray(log_rg_samples[j], dtype=np.float64).ravel() for j in order]
    if any(len(s) == 0 for s in samples):
        raise ValueError("every size needs at least one sample")
    x = np.array([s.mean() for s in samples])
    sem = np.array([s.std(ddof=1) / math.sqrt(len(s)) if len(s) > 1 else math.nan for s in samples])
    y = np.log(sizes)
    counts = np.array([len(s) for s in samples])
    D, lnk0, D_err, lnk0_err = _ols(x, y, counts if weighted else None)
    local = np.diff(y) / np.diff(x)
    k0 = math.exp(lnk0)
    return FractalFit(
        D=D,
        D_err=D_err,
        k0=k0,
        k0_err=k0 * lnk0_err,
        sizes=sizes.astype(np.int64),
        mean_log_rg=x,
        sem_log_rg=sem,
        n_samples=counts,
        weighted=weighted,
        local_D=local,
    )


def _ols(x: np.ndarray, y: np.ndarray, w: Optional[np.ndarray] = None) -> Tuple[float, float, float, float]:
    """Slope b, intercept a and their standard errors of y = a + b x by (weighted) least squares.

    Weights w_j are relative (inverse variances up to a common factor, estimated from the residuals:
    s^2 = sum w r^2 / (n - 2)); nan errors for two points.
    """
    n = len(x)
    w = np.ones(n) if w is None else np.asarray(w, dtype=np.float64)
    sw = w.sum()
    xm = float((w * x).sum() / sw)
    ym = float((w * y).sum() / sw)
    sxx = float((w * (x - xm) ** 2).sum())
    b = float((w * (x - xm) * (y - ym)).sum() / sxx)
    a = ym - b * xm
    if n > 2:
        s2 = float((w * (y - a - b * x) ** 2).sum() / (n - 2))
        return b, a, math.sqrt(s2 / sxx), math.sqrt(s2 * (1.0 / sw + xm * xm / sxx))
    return b, a, math.nan, math.nan


def fractal_fit(
    aggregates: Union[Aggregate, Sequence[Aggregate]],
    n_min: int = 256,
    n_max: Optional[int] = None,
    n_bootstrap: int = 0,
    seed: int = 0,
    weighted: bool = False,
) -> FractalFit:
    """D and k0 of an ensemble of aggregates, pooling every cluster of each size N in [n_min, n_max].

    Hierarchical aggregates (BCCA) contribute all their sub-clusters (levels); others contribute their
    whole-aggregate R_g at their own N, so an ensemble of independent aggregates of several N also works.
    ``n_bootstrap > 0`` adds bootstrap errors from resampling the aggregates (seeds) with replacement, which
    include the seed-to-seed scatter that the OLS residuals miss. ``weighted``: see
    :func:`fit_fractal_dimension`.
    """
    if isinstance(aggregates, Aggregate):
        aggregates = [aggregates]
    per_agg = [cluster_size_samples(a) for a in aggregates]
    all_sizes = sorted({m for d in per_agg for m in d})
    hi = all_sizes[-1] if n_max is None else n_max
    sizes = [m for m in all_sizes if n_min <= m <= hi]
    if len(sizes) < 2:
        raise ValueError(f"need clusters of at least two sizes in [{n_min}, {hi}], have {all_sizes}")

    def pooled(idx):
        return [np.concatenate([per_agg[i][m] for i in idx if m in per_agg[i]] or [np.empty(0)]) for m in sizes]

    idx = np.arange(len(per_agg))
    fit = fit_fractal_dimension(sizes, pooled(idx), weighted)
    fit = attrs.evolve(fit, n_aggregates=len(per_agg))
    if n_bootstrap > 0 and len(per_agg) > 1:
        rng = np.random.default_rng(seed)
        ds, ks = [], []
        for _ in range(n_bootstrap):
            samp = pooled(rng.integers(0, len(per_agg), len(per_agg)))
            if any(len(s) == 0 for s in samp):
                continue
            f = fit_fractal_dimension(sizes, samp, weighted)
            ds.append(f.D)
            ks.append(f.k0)
        fit = attrs.evolve(fit, D_boot_err=float(np.std(ds, ddof=1)), k0_boot_err=float(np.std(ks, ddof=1)))
    return fit


def mass_radius_dimension(
    positions: ArrayLike, radius: float, r_min: Optional[float] = None, r_max: Optional[float] = None,
    radii: Optional[ArrayLike] = None,
) -> Tuple[float, float]:
    """Mass-radius dimension around the centre of mass: slope of ln N(<r) against ln r.

    N(<r) counts monomer centres within r of the centre of mass; the fit runs over r in [r_min, r_max],
    default [4 r0, R_g]. Returns (D, prefactor) with N(<r) = prefactor (r/r0)^D. Used for aggregates
    without a stored hierarchy (e.g. BPCA), where the sub-cluster method does not apply. With ``radii``,
    N(<r) is the mass within r in units of the mean monomer mass, sum_{|x_i - x_cm| < r} r_i^3 / <r^3>,
    around the centre of mass, and R_g is mass-weighted.
    """
    x = np.asarray(positions, dtype=np.float64)
    w = _masses(radii, len(x))
    centre = x.mean(axis=0) if w is None else (w[:, None] * x).sum(axis=0) / w.sum()
    dist = np.linalg.norm(x - centre, axis=1) / radius
    order = np.argsort(dist)
    d = dist[order]
    lo = 4.0 if r_min is None else r_min / radius
    hi = radius_of_gyration(x, radii) / radius if r_max is None else r_max / radius
    if not hi > lo:
        raise ValueError(f"mass-radius range is empty: r_min = {lo} r0, r_max = {hi} r0")
    r = np.geomspace(lo, hi, 16)
    counts = np.searchsorted(d, r, side="left").astype(np.float64)
    if w is not None:
        cum = np.concatenate([[0.0], np.cumsum(w[order] / w.mean())])
        counts = cum[counts.astype(np.int64)]
    ok = counts > 0
    if ok.sum() < 2:
        raise ValueError("too few monomers inside the mass-radius range")
    D, lnk, _, _ = _ols(np.log(r[ok]), np.log(counts[ok]))
    return D, math.exp(lnk)


# --------------------------------------------------------------------------------------------------------------
# N(r < r_in) (T19 Fig. 10)
# --------------------------------------------------------------------------------------------------------------


def neighbour_counts(
    positions: ArrayLike, r_in: ArrayLike, box_lengths: Optional[ArrayLike] = None, max_points: int = 50_000_000,
    radii: Optional[ArrayLike] = None,
) -> np.ndarray:
    """Mean number of monomers with centre distance < r_in around a monomer, for each r_in.

    N(r < r_in) = (1/N) sum_i #{j, image k : |x_j + k L - x_i| < r_in}, the monomer i itself included
    (so N -> 1 for r_in -> 0+). With ``box_lengths`` (3,) (np.inf = open axis), all periodic images within
    r_in count, as in Tatsuuma et al. 2019 Sec. 3.4: a dual-tree pair count (scipy cKDTree) between the monomers
    and enough tiled images, ceil(r_in/L) per side. With ``radii`` each neighbour j counts with its mass in
    units of the mean monomer mass, r_j^3 / <r^3> (so still N -> 1 for r_in -> 0+, and N(r < r_in) is the
    mass around a monomer as T19 Eq. 32 means it).
    """
    from scipy.spatial import cKDTree

    x = np.asarray(positions, dtype=np.float64)
    r = np.atleast_1d(np.asarray(r_in, dtype=np.float64))
    n = len(x)
    w = _masses(radii, n)
    if w is not None:
        w = w / w.mean()
    # strict '<': cKDTree counts d <= r
    rq = np.nextafter(r, 0.0)
    if box_lengths is None:
        tree = cKDTree(x)
        if w is not None:
            return np.asarray(tree.count_neighbors(tree, rq, weights=(None, w)), dtype=np.float64) / n
        return tree.count_neighbors(tree, rq).astype(np.float64) / n
    box = _box_array(box_lengths)
    periodic = np.isfinite(box)
    xw = x.copy()
    xw[:, periodic] = np.mod(xw[:, periodic], box[periodic])
    reach = np.where(periodic, np.ceil(r.max() / np.where(periodic, box, 1.0)), 0).astype(int)
    if np.prod(2 * reach + 1) * n > max_points:
        raise ValueError(f"r_in up to {r.max():.3g} needs {np.prod(2 * reach + 1)} images per monomer; too many")
    shifts = np.stack(
        np.meshgrid(*[np.arange(-k, k + 1) for k in reach], indexing="ij"), axis=-1
    ).reshape(-1, 3) * np.where(periodic, box, 0.0)
    tiled = (xw[None, :, :] + shifts[:, None, :]).reshape(-1, 3)
    if w is not None:
        wt = np.tile(w, len(shifts))
        return np.asarray(cKDTree(xw).count_neighbors(cKDTree(tiled), rq, weights=(None, wt)), dtype=np.float64) / n
    return cKDTree(xw).count_neighbors(cKDTree(tiled), rq).astype(np.float64) / n


def power_law_slope(x: ArrayLike, y: ArrayLike, x_min: float = -np.inf, x_max: float = np.inf) -> float:
    """Least-squares slope of ln y against ln x over x_min <= x <= x_max."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    sel = (x >= x_min) & (x <= x_max) & (x > 0) & (y > 0)
    if sel.sum() < 2:
        raise ValueError("need at least two points in range for a slope")
    return _ols(np.log(x[sel]), np.log(y[sel]))[0]


# --------------------------------------------------------------------------------------------------------------
# Coordination
# --------------------------------------------------------------------------------------------------------------


def coordination_numbers(n: int, contacts: ArrayLike) -> np.ndarray:
    """Number of contacts of each of the ``n`` monomers."""
    c = np.asarray(contacts, dtype=np.int64).reshape(-1, 2)
    return np.bincount(c.ravel(), minlength=n)


def coordination_distribution(n: int, contacts: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """(z, fraction): the coordination numbers present and the fraction of monomers with each.
    A tree of N monomers has mean z = 2(N - 1)/N."""
    counts = np.bincount(coordination_numbers(n, contacts))
    z = np.nonzero(counts)[0]
    return z, counts[z] / float(n)
