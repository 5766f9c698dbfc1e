"""The tensile pipeline's starting scene: one BCCA in a compressing periodic cube.

The compression of Kataoka et al. (2013b) starts from a cube in which no monomer's periodic image
interacts (model_spec F.3). Until the first image comes within the interaction range, the box edge does
nothing to the aggregate: the phase from the isolated cube down to that edge only spends steps (about
half the compression at N = 1024, T19's phi < 0.01). ``compression_start="first_contact"`` (default)
starts at the smallest such edge, found by bisection; ``"isolated"`` keeps the loose cube
(ptp + 2 r0 + 2 range).
"""

from __future__ import annotations

import numpy as np

COMPRESSION_STARTS = ("first_contact", "isolated")


def _touches_an_image(x, edge, reach, direct) -> bool:
    from scipy.spatial import cKDTree

    pairs = cKDTree(np.mod(x, edge), boxsize=edge).query_pairs(reach)
    return bool(pairs - direct)


def first_contact_edge(positions, reach: float, edge: float, rel_tol: float = 1e-4) -> float:
    """The smallest cubic edge L <= ``edge`` (to ``rel_tol``) at which no monomer lies within ``reach`` of
    another monomer's periodic image, other than the pairs already within reach inside the aggregate.
    ``edge`` must be such a cube (checked). Bisection over L with a periodic k-d tree."""
    from scipy.spatial import cKDTree

    x = np.asarray(positions, float)
    direct = cKDTree(x).query_pairs(reach)
    if _touches_an_image(x, edge, reach, direct):
        raise ValueError(f"edge {edge:.4g} m already brings periodic images within {reach:.4g} m")
    lo, hi = 2.0 * reach, float(edge)
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if _touches_an_image(x, mid, reach, direct):
            lo = mid
        else:
            hi = mid
    return hi


def start_cube(cfg, model=None):
    """(the BCCA of ``cfg``, its positions, the edge of the cube the compression starts from)."""
    from ..aggregates import generate_bcca

    model = cfg.model() if model is None else model
    agg = generate_bcca(cfg.n, cfg.radius, seed=cfg.seed, material=cfg.material)
    x = np.array(agg.positions)
    reach = model.interaction_range()
    edge = float(np.ptp(x, axis=0).max()) + 2.0 * cfg.radius + 2.0 * reach
    if cfg.compression_start == "first_contact":
        # a hair above the touching edge; the margin keeps the cell list's skin from mattering
        edge = first_contact_edge(x, reach, edge) * (1.0 + 1e-3)
    return agg, x, edge


def build_simulation(cfg, observers):
    """The BCCA of ``cfg`` (n, radius, seed, material), centred in a compressing periodic cube."""
    from .. import Simulation
    from ..boundary.periodic import CompressingPeriodic

    model = cfg.model()
    agg, x, edge = start_cube(cfg, model)
    boundary = CompressingPeriodic((edge, edge, edge))
    return Simulation(x, model=model, boundary=boundary, contacts=agg.contacts, observers=observers,
                      threads=cfg.threads)
