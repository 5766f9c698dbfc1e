"""Generators (BCCA, BPCA) and structure analysis. Independent checks use scipy (cKDTree, csgraph)."""

import math
import os
import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from granular_fw.aggregates import (
    BCCA,
    coordination_distribution,
    coordination_numbers,
    fit_fractal_dimension,
    fractal_fit,
    generate_bcca,
    generate_bpca,
    mass_radius_dimension,
    minimum_image_shifts,
    neighbour_counts,
    network_images,
    percolates,
    power_law_slope,
    radius_of_gyration,
    spanning_axes,
    subcluster_radii_of_gyration,
    unwrap_positions,
)

R0 = 1e-7  # 0.1 um, the paper's fiducial monomer

# The pure-Python CI job (NUMBA_DISABLE_JIT=1) runs the same kernels ~100x slower: smaller aggregates there,
# and the ensemble-statistics tests only with JIT.
NOJIT = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
N_BCCA = 512 if NOJIT else 4096
N_BPCA = 300 if NOJIT else 2000
needs_jit = pytest.mark.skipif(NOJIT, reason="ensemble statistics are too slow without the JIT")


@pytest.fixture(scope="module")
def bcca():
    return generate_bcca(N_BCCA, R0, seed=11, material="ice")


@pytest.fixture(scope="module")
def bpca():
    return generate_bpca(N_BPCA, R0, seed=5)


@pytest.fixture(scope="module")
def ensemble():
    # >= 10 seeds as the issue asks; 100 make the fit precise (D scatter ~0.06 for 10 seeds, ~0.02 for 100)
    return [generate_bcca(4096, 1.0, seed=s) for s in range(100)]


def _generated(request, which):
    return request.getfixturevalue(which)


# ------------------------------------------------------------------------------------------------------------
# Structure of the generated aggregates
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["bcca", "bpca"])
def test_tree_and_connected(request, which):
    agg = _generated(request, which)
    n = agg.n
    assert agg.contacts.shape == (n - 1, 2)
    assert len({tuple(sorted(p)) for p in agg.contacts.tolist()}) == n - 1  # no duplicate bonds
    assert np.all(agg.contacts[:, 0] != agg.contacts[:, 1])
    g = coo_matrix((np.ones(n - 1), (agg.contacts[:, 0], agg.contacts[:, 1])), shape=(n, n))
    ncomp, _ = connected_components(g, directed=False)
    assert ncomp == 1  # connected with N-1 edges <=> tree


@pytest.mark.parametrize("which", ["bcca", "bpca"])
def test_no_overlap(request, which):
    agg = _generated(request, which)
    tree = cKDTree(agg.positions)
    close = tree.query_pairs(2 * R0 * (1 - 1e-12), output_type="ndarray")
    assert len(close) == 0


@pytest.mark.parametrize("which", ["bcca", "bpca"])
def test_contacts_at_touch_distance(request, which):
    agg = _generated(request, which)
    x = agg.positions
    d = np.linalg.norm(x[agg.contacts[:, 0]] - x[agg.contacts[:, 1]], axis=1)
    assert np.max(np.abs(d - 2 * R0)) / (2 * R0) < 1e-12
    # and the contact list is exactly the set of touching pairs (hit-and-stick makes one touch per merge)
    touching = cKDTree(x).query_pairs(2 * R0 * (1 + 1e-9), output_type="set")
    assert touching == {tuple(sorted(p)) for p in agg.contacts.tolist()}


@needs_jit
def test_large_bcca_contacts_round_off():
    agg = generate_bcca(16384, R0, seed=3)
    x = agg.positions
    d = np.linalg.norm(x[agg.contacts[:, 0]] - x[agg.contacts[:, 1]], axis=1)
    assert np.max(np.abs(d - 2 * R0)) / (2 * R0) < 1e-12
    assert len(cKDTree(x).query_pairs(2 * R0 * (1 - 1e-12), output_type="ndarray")) == 0


def test_centred_si_and_metadata(bcca):
    agg = bcca
    assert agg.positions.dtype == np.float64 and agg.positions.shape == (N_BCCA, 3)
    rg = radius_of_gyration(agg.positions)
    assert np.linalg.norm(agg.positions.mean(axis=0)) < 1e-12 * rg
    assert agg.radius == R0 and agg.seed == 11 and agg.method == "bcca" and agg.material == "ice"
    assert not agg.positions.flags.writeable  # frozen container, frozen arrays
    # lengths scale with r0 (the kernel works in units of r0)
    a1 = generate_bcca(256, 1e-7, seed=2)
    a2 = generate_bcca(256, 3e-7, seed=2)
    np.testing.assert_allclose(a2.positions, 3 * a1.positions, rtol=1e-13, atol=1e-13 * 3e-7)


@pytest.mark.parametrize("gen,n", [(generate_bcca, 512), (generate_bpca, 300)])
def test_seed_reproducibility(gen, n):
    a = gen(n, R0, seed=42)
    b = gen(n, R0, seed=42)
    c = gen(n, R0, seed=43)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.contacts, b.contacts)
    assert not np.allclose(a.positions, c.positions)


def test_seed_none_is_recorded():
    a = generate_bcca(64, R0, seed=None)
    assert isinstance(a.seed, int)
    assert np.array_equal(generate_bcca(64, R0, seed=a.seed).positions, a.positions)


def test_bcca_order_encodes_hierarchy(bcca):
    """Aligned blocks of 2**l monomers are the level-l sub-clusters; contacts come level by level."""
    agg = bcca
    n = agg.n
    i, j = agg.contacts[:, 0], agg.contacts[:, 1]
    for level in range(n.bit_length() - 1):
        m = 1 << level
        inside = (i // m) == (j // m)
        assert inside.sum() == n - n // m  # each of the n/m blocks holds its own spanning tree of m-1 bonds
        start, stop = n - n // m, n - n // (2 * m)
        lvl_i, lvl_j = i[start:stop], j[start:stop]
        assert np.all(lvl_i // (2 * m) == lvl_j // (2 * m)) and np.all(lvl_i // m != lvl_j // m)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n=1000, radius=R0), r"\bn\b.*power of two"),
        (dict(n=1, radius=R0), r"\bn\b"),
        (dict(n=0, radius=R0), r"\bn\b"),
        (dict(n=1024, radius=0.0), "radius"),
        (dict(n=1024, radius=-1e-7), "radius"),
        (dict(n=1024, radius=float("nan")), "radius"),
        (dict(n=1024, radius="abc"), "length"),
    ],
)
def test_bcca_bad_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BCCA(**kwargs)


def test_bad_seed_and_bpca_inputs():
    with pytest.raises(ValueError, match="seed"):
        generate_bcca(64, R0, seed=-1)
    with pytest.raises(ValueError, match=r"\bn\b"):
        generate_bpca(0, R0, seed=1)
    with pytest.raises(ValueError, match="radius"):
        generate_bpca(10, 0.0, seed=1)
    with pytest.raises(TypeError, match=r"\bn\b"):
        generate_bcca(64.0, R0, seed=1)


def test_radius_string_accepted():
    assert generate_bcca(8, "0.1um", seed=1).radius == pytest.approx(1e-7, rel=1e-15)


@needs_jit
def test_bcca_time_budget():
    """Issue target N = 16384 in <= 5 s on one core (measured ~0.05 s; see benchmarks/bench_aggregates.py)."""
    generate_bcca(64, R0, seed=0)  # compiled already by the fixtures, but keep the test self-contained
    t = time.perf_counter()
    generate_bcca(16384, R0, seed=1)
    assert time.perf_counter() - t < 5.0


@needs_jit
def test_bpca_structure(bpca):
    agg = bpca
    # particle i sticks to an earlier monomer
    assert np.all(agg.contacts[:, 1] == np.arange(1, agg.n)) and np.all(agg.contacts[:, 0] < agg.contacts[:, 1])
    D, _ = mass_radius_dimension(agg.positions, agg.radius)
    assert 2.6 < D < 3.2  # BPCA is compact, D -> 3 (Mukai et al. 1992)
    rg = radius_of_gyration(agg.positions)
    phi = agg.n / (math.sqrt(5 / 3) * rg / agg.radius) ** 3  # filling factor inside R_c
    assert 0.10 < phi < 0.20  # literature ~0.15


# ------------------------------------------------------------------------------------------------------------
# Fractal dimension
# ------------------------------------------------------------------------------------------------------------


def test_radius_of_gyration_analytic():
    # two points at +-a: R_g = a; regular tetrahedron of edge s: R_g = s sqrt(3/8)
    assert radius_of_gyration([[1.0, 0, 0], [-1.0, 0, 0]]) == pytest.approx(1.0)
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    assert radius_of_gyration(tet) == pytest.approx(math.sqrt(8) * math.sqrt(3 / 8))


def test_subcluster_rg_matches_direct(bcca):
    rg = subcluster_radii_of_gyration(bcca.positions, [2, 64, N_BCCA])
    assert np.allclose(rg[2], R0)  # a dimer at contact: R_g = r0
    assert rg[N_BCCA][0] == pytest.approx(radius_of_gyration(bcca.positions))
    block = bcca.positions[64:128]
    assert rg[64][1] == pytest.approx(radius_of_gyration(block))


def test_fit_recovers_exact_power_law():
    sizes = np.array([16, 32, 64, 128])
    D, k0 = 1.9, 1.07
    logs = [np.log((s / k0) ** (1 / D)) + np.array([-0.1, 0.1]) for s in sizes]  # symmetric scatter
    fit = fit_fractal_dimension(sizes, logs)
    assert fit.D == pytest.approx(D, rel=1e-12) and fit.k0 == pytest.approx(k0, rel=1e-12)
    assert fit.D_err < 1e-10 and np.allclose(fit.local_D, D)


@needs_jit
def test_bcca_fractal_dimension_ensemble(ensemble):
    """D from ln N against <ln R_g/r0> over sizes 256 ... 4096, 100 seeds (issue: D in [1.85, 2.05])."""
    fit = fractal_fit(ensemble, n_min=256, n_max=4096, n_bootstrap=100)
    print(fit)  # reported: k0 and the errors
    assert 1.85 <= fit.D <= 2.05
    assert 0.8 <= fit.k0 <= 1.4  # literature 1.0-1.15 at D ~ 1.9
    assert fit.D_boot_err < 0.05 and math.isfinite(fit.k0_err)
    assert list(fit.sizes) == [256, 512, 1024, 2048, 4096] and fit.n_aggregates == 100


@needs_jit
def test_bcca_local_dimension_rises(ensemble):
    fit = fractal_fit(ensemble, n_min=16, n_max=4096)
    local = dict(zip(fit.sizes[:-1].tolist(), fit.local_D))
    assert 1.75 <= local[16] <= 1.90  # issue: ~1.81 for 16 -> 32
    big = np.mean([local[m] for m in (256, 512, 1024, 2048)])
    assert local[16] < big and 1.85 <= big <= 2.0  # issue: 1.91-1.97 for >= 256


@needs_jit
def test_fractal_fit_from_independent_sizes():
    aggs = [generate_bcca(n, 1.0, seed=s) for n in (64, 128, 256) for s in range(30)]
    fit = fractal_fit(aggs, n_min=64, n_max=256)
    # size 64: 30 whole aggregates + 2 x 30 halves + 4 x 30 quarters; 128: 30 + 60; 256: 30
    assert fit.n_samples.tolist() == [210, 90, 30]
    assert 1.6 < fit.D < 2.2


# ------------------------------------------------------------------------------------------------------------
# N(r < r_in)
# ------------------------------------------------------------------------------------------------------------


def test_neighbour_counts_small_r_exact(bcca):
    x = bcca.positions / R0
    n = bcca.n
    c = neighbour_counts(x, [1.0, 2.0 * (1 + 1e-9)])
    assert c[0] == 1.0  # only the monomer itself
    assert c[1] == pytest.approx(1 + 2 * (n - 1) / n, rel=1e-12)  # itself plus its contacts (tree)


@needs_jit
def test_neighbour_count_slope_bcca(bcca):
    """T19 Fig. 10 / Eq. 32: N(r<r_in) ~ r_in^D with D ~ 1.9 for a BCCA; slope over 4-16 r0 within [1.6, 2.3]."""
    r = np.geomspace(4.0, 16.0, 12)
    slope = power_law_slope(r, neighbour_counts(bcca.positions / R0, r))
    assert 1.6 <= slope <= 2.3


def test_neighbour_counts_periodic_lattice():
    # simple cubic, spacing 1, K = 3 per side: shells 1 (6), sqrt2 (12), sqrt3 (8), 2 (6, two images away)
    K = 3
    g = np.stack(np.meshgrid(*[np.arange(K)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    c = neighbour_counts(g, [0.5, 1.01, 1.42, 1.74, 2.01], box_lengths=[K, K, K])
    assert c.tolist() == [1, 7, 19, 27, 33]
    # r_in larger than the box: K = 2 needs images two boxes away
    g2 = np.stack(np.meshgrid(*[np.arange(2)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    assert neighbour_counts(g2 + 0.3, [2.01, 2.25], box_lengths=[2, 2, 2]).tolist() == [33, 57]
    # an open axis: a periodic line along x only
    line = np.zeros((4, 3))
    line[:, 0] = np.arange(4)
    assert neighbour_counts(line, [1.5, 2.5], box_lengths=[4, np.inf, np.inf]).tolist() == [3, 5]


# ------------------------------------------------------------------------------------------------------------
# Coordination
# ------------------------------------------------------------------------------------------------------------


def test_coordination(bcca):
    n = bcca.n
    z = coordination_numbers(n, bcca.contacts)
    assert z.sum() == 2 * (n - 1) and z.min() >= 1
    vals, frac = coordination_distribution(n, bcca.contacts)
    assert frac.sum() == pytest.approx(1.0) and np.dot(vals, frac) == pytest.approx(2 * (n - 1) / n)
    vals, frac = coordination_distribution(5, [[0, 1], [0, 2], [0, 3], [0, 4]])  # a star
    assert vals.tolist() == [1, 4] and frac.tolist() == [0.8, 0.2]


# ------------------------------------------------------------------------------------------------------------
# Percolation (model_spec F.6)
# ------------------------------------------------------------------------------------------------------------


def _chain_x(m=8, a=2.0):
    x = np.zeros((m, 3))
    x[:, 0] = a * np.arange(m) + 0.5
    pairs = np.array([(k, (k + 1) % m) for k in range(m)])
    return x, pairs, np.array([a * m, 50.0, 50.0])


def _sc_lattice(k=4, a=2.0):
    idx = np.arange(k**3).reshape(k, k, k)
    g = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3) * a
    pairs = np.concatenate([np.stack([idx.ravel(), np.roll(idx, -1, axis=ax).ravel()], 1) for ax in range(3)])
    return g.astype(float), pairs, np.full(3, a * k)


def test_percolation_chain_spans_x_only():
    x, pairs, box = _chain_x()
    assert spanning_axes(x, pairs, box) == (True, False, False)
    assert percolates(x, pairs, box, axes=(0,)) and not percolates(x, pairs, box)
    # one bond cut: an open chain that spans nothing
    assert spanning_axes(x, pairs[:-1], box) == (False, False, False)
    # wrapped coordinates give the same answer (shifts come from the minimum image)
    xw = x.copy()
    xw[:, 0] = np.mod(xw[:, 0] + 5.0, box[0])
    assert spanning_axes(xw, pairs, box) == (True, False, False)


def test_percolation_isolated_cluster_spans_nothing():
    agg = generate_bcca(1024, 1.0, seed=4)
    ext = np.ptp(agg.positions, axis=0).max() + 4.0
    assert spanning_axes(agg.positions, agg.contacts, np.full(3, ext)) == (False, False, False)
    # add the contacts of a small loop inside the cluster: still no winding
    assert not percolates(agg.positions, np.vstack([agg.contacts, [[0, 2]]]), np.full(3, ext), axes=(0,))


def test_percolation_simple_cubic_spans_all():
    g, pairs, box = _sc_lattice()
    assert spanning_axes(g, pairs, box) == (True, True, True)
    assert percolates(g, pairs, box)
    # only the bonds along x and y: a stack of xy sheets
    m = len(pairs) // 3
    assert spanning_axes(g, pairs[: 2 * m], box) == (True, True, False)


def test_percolation_explicit_shifts_and_open_axes():
    x, pairs, box = _chain_x()
    shifts = minimum_image_shifts(x, pairs, box)
    assert shifts[:-1].tolist() == [[0, 0, 0]] * (len(pairs) - 1) and shifts[-1].tolist() == [1, 0, 0]
    assert spanning_axes(x, pairs, box, shifts=shifts) == (True, False, False)
    # explicit shifts override the geometry: the same bonds declared without image crossing
    assert spanning_axes(x, pairs, box, shifts=np.zeros_like(shifts)) == (False, False, False)
    # a diagonal winding (1, 1, 0) spans x and y
    s = np.zeros_like(shifts)
    s[-1] = [1, 1, 0]
    assert spanning_axes(x, pairs, box, shifts=s) == (True, True, False)
    # x open: nothing can wrap
    assert spanning_axes(x, pairs, [np.inf, 50.0, 50.0]) == (False, False, False)
    with pytest.raises(ValueError, match="shift"):
        network_images(len(x), pairs, shifts[:-1])


def test_unwrap_positions_chain():
    x, pairs, box = _chain_x()
    xw = x.copy()
    xw[:, 0] = np.mod(xw[:, 0] + 7.0, box[0])
    u = unwrap_positions(xw, pairs[:-1], box)  # open chain: unwrap along the bonds
    assert np.allclose(np.diff(u[:, 0]), 2.0)
    img, span = network_images(len(x), pairs, minimum_image_shifts(xw, pairs, box))
    assert span.tolist() == [True, False, False] and img.dtype == np.int64
