"""The tensile pipeline's starting scene: one BCCA in a compressing periodic cube.

The compression of Kataoka et al. (2013b) starts from a cube in which no monomer's periodic image
interacts (model_spec F.3). Until the first image comes within the interaction range, the box edge does
nothing to the aggregate: the phase from the isolated cube down to that edge only spends steps (about
half the compression at N = 1024, T19's phi < 0.01). ``compression_start="first_contact"`` (default)
starts at the smallest such edge, found by bisection; ``"isolated"`` keeps the loose cube
(ptp + 2 r0 + 2 range).

Unequal monomers (issue 26, ``radius_sigma`` or ``radii_file``): the BCCA gets its radii here, and a pair
(i, j) interacts up to r_i + r_j + (range - 2 r0) (s_max / r0) with s_max the largest radius: the equal-sphere
reach beyond touching scaled up by the largest radius, an upper bound for delta_c ~ R^(1/3).
"""

from __future__ import annotations

import functools

import numpy as np

COMPRESSION_STARTS = ("first_contact", "isolated")


def _touches_an_image(x, edge, reach, direct, pair_reach=None) -> bool:
    from scipy.spatial import cKDTree

    pairs = cKDTree(np.mod(x, edge), boxsize=edge).query_pairs(reach)
    new = pairs - direct
    if pair_reach is None or not new:
        return bool(new)
    # unequal monomers: ``reach`` is the largest pair reach; keep the candidates within their own one
    p = np.array(sorted(new), dtype=np.int64)
    d = x[p[:, 1]] - x[p[:, 0]]
    d -= edge * np.rint(d / edge)
    return bool(np.any(np.linalg.norm(d, axis=1) <= pair_reach(p[:, 0], p[:, 1])))


def _direct_pairs(x, reach, pair_reach):
    from scipy.spatial import cKDTree

    direct = cKDTree(x).query_pairs(reach)
    if pair_reach is None or not direct:
        return direct
    p = np.array(sorted(direct), dtype=np.int64)
    keep = np.linalg.norm(x[p[:, 1]] - x[p[:, 0]], axis=1) <= pair_reach(p[:, 0], p[:, 1])
    return {tuple(q) for q in p[keep].tolist()}


def first_contact_edge(positions, reach: float, edge: float, rel_tol: float = 1e-4, radii=None,
                       extra: float = 0.0) -> float:
    """The smallest cubic edge L <= ``edge`` (to ``rel_tol``) at which no monomer lies within ``reach`` of
    another monomer's periodic image, other than the pairs already within reach inside the aggregate.
    ``edge`` must be such a cube (checked). Bisection over L with a periodic k-d tree.

    With per-monomer ``radii`` (m) the reach of pair (i, j) is r_i + r_j + ``extra`` (``reach`` is then
    ignored and replaced by the largest one, 2 r_max + extra)."""
    x = np.asarray(positions, float)
    pair_reach = None
    if radii is not None:
        r = np.asarray(radii, float)
        reach = 2.0 * float(r.max()) + float(extra)

        def pair_reach(i, j):
            return r[i] + r[j] + extra
    direct = _direct_pairs(x, reach, pair_reach)
    if _touches_an_image(x, edge, reach, direct, pair_reach):
        raise ValueError(f"edge {edge:.4g} m already brings periodic images within {reach:.4g} m")
    lo, hi = 2.0 * reach, float(edge)
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if _touches_an_image(x, mid, reach, direct, pair_reach):
            lo = mid
        else:
            hi = mid
    return hi


def scene_aggregate(cfg):
    """The BCCA of ``cfg``: n, radius (the median with unequal monomers), seed, material, and the radii of
    ``radius_sigma`` (log-normal, drawn from the seed) or ``radii_file`` (one radius per line, m).

    The same settings give the same aggregate bit for bit, so it is built once per process and shared
    (read-only arrays): the box edge, the polydisperse scales and the scene all read this one."""
    import os

    sigma = float(getattr(cfg, "radius_sigma", 0.0) or 0.0)
    radii_file = getattr(cfg, "radii_file", None)
    stamp = None
    if radii_file:
        try:
            st = os.stat(radii_file)
            stamp = (os.path.abspath(radii_file), st.st_mtime_ns, st.st_size)
        except OSError:
            stamp = (radii_file, None, None)  # read_radii_file names the problem
    return _aggregate(int(cfg.n), float(cfg.radius), int(cfg.seed), cfg.material, sigma, radii_file, stamp)


@functools.lru_cache(maxsize=8)
def _aggregate(n, radius, seed, material, sigma, radii_file, stamp):
    from ..aggregates import generate_bcca

    radii = None
    if radii_file:
        from ..aggregates.radii import read_radii_file

        radii = read_radii_file(radii_file, n=n)
    return generate_bcca(n, radius, seed=seed, material=material, radius_sigma=sigma, radii=radii)


def start_cube(cfg, model=None):
    """(the BCCA of ``cfg``, its positions, the edge of the cube the compression starts from)."""
    model = cfg.model() if model is None else model
    agg = scene_aggregate(cfg)
    x = np.array(agg.positions)
    reach = model.interaction_range()
    if agg.polydisperse:
        r_max = float(agg.radii.max())
        extra = (reach - 2.0 * cfg.radius) * max(1.0, r_max / cfg.radius)  # see the module docstring
        edge = float(np.ptp(x, axis=0).max()) + 2.0 * r_max + 2.0 * (2.0 * r_max + extra)
        if cfg.compression_start == "first_contact":
            edge = first_contact_edge(x, reach, edge, radii=agg.radii, extra=extra) * (1.0 + 1e-3)
        return agg, x, edge
    edge = float(np.ptp(x, axis=0).max()) + 2.0 * cfg.radius + 2.0 * reach
    if cfg.compression_start == "first_contact":
        # a hair above the touching edge; the margin keeps the cell list's skin from mattering
        edge = first_contact_edge(x, reach, edge) * (1.0 + 1e-3)
    return agg, x, edge


def build_simulation(cfg, observers):
    """The BCCA of ``cfg`` (n, radius, seed, material, radius_sigma or radii_file), centred in a compressing
    periodic cube."""
    from .. import Simulation
    from ..boundary.periodic import CompressingPeriodic

    model = cfg.model()
    agg, x, edge = start_cube(cfg, model)
    kw = {}
    if agg.polydisperse:  # each monomer's radius; dt of the smallest pair (protocol/polydisperse.py)
        kw = {"radii": np.array(agg.radii), "dt": cfg.time_step()}
    boundary = CompressingPeriodic((edge, edge, edge))
    return Simulation(x, model=model, boundary=boundary, contacts=agg.contacts, observers=observers,
                      threads=cfg.threads, **kw)
