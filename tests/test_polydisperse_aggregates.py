"""Issue 26: BCCA and BPCA of unequal monomers (log-normal radii or a radii file).

Checks: the monodisperse aggregates are bit for bit those of the code before per-monomer radii (digests taken
from it), every contact sits at d = r_i + r_j and no pair overlaps (independent k-d tree check), the radii are
the seed's log-normal draws, bad radii files and parameters are refused by name, and the fractal dimension of
a polydisperse BCCA stays ~ 2 (the monodisperse band of tests/test_aggregates.py).
"""

import hashlib
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from granular_fw.aggregates import BCCA, fractal_fit, generate_bcca, generate_bpca, mass_radius_dimension
from granular_fw.aggregates.radii import read_radii_file
from granular_fw.preflight import InputError

R0 = 1e-7
NOJIT = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
needs_jit = pytest.mark.skipif(NOJIT, reason="ensemble statistics are too slow without the JIT")


def _digest(agg):
    data = np.ascontiguousarray(agg.positions).tobytes() + np.ascontiguousarray(agg.contacts).tobytes()
    return hashlib.sha256(data).hexdigest()[:16]


# sha256 of positions + contacts from the generators before issue 26 (commit 24fb387), r0 = 1e-7 m.
# BCCA N = 1024 differs between the JIT and the pure-Python run (libm vs LLVM round-off), so both are pinned.
BEFORE = {
    ("bcca", 2, 0): "21ffe33e45904d13",
    ("bcca", 256, 3): "e61b8dc59163e456",
    ("bcca", 1024, 7): "35d1d98a50254fbf" if NOJIT else "8afdacc2b4a909a0",
    ("bpca", 1, 0): "9d908ecfb6b256de",
    ("bpca", 300, 5): "8cf494004401f42c",
}


@pytest.mark.parametrize("key", sorted(BEFORE))
def test_monodisperse_bitwise_unchanged(key):
    method, n, seed = key
    gen = generate_bcca if method == "bcca" else generate_bpca
    agg = gen(n, R0, seed=seed)
    assert _digest(agg) == BEFORE[key]
    assert agg.radii is None and not agg.polydisperse
    # sigma = 0 explicitly, and a radii list of equal values, are the same aggregate
    assert _digest(gen(n, R0, seed=seed, radius_sigma=0.0)) == BEFORE[key]
    assert _digest(gen(n, None, seed=seed, radii=np.full(n, R0))) == BEFORE[key]


@pytest.mark.parametrize("method", ["bcca", "bpca"])
def test_equal_radii_through_the_unequal_path_scale(method):
    """Radii all 2 r_ref (not 1, so the per-pair kernel path runs with sep = 4) give the monodisperse aggregate
    of radius 2 r_ref: the per-pair geometry reduces to the equal-sphere one."""
    gen = generate_bcca if method == "bcca" else generate_bpca
    n = 256
    a = gen(n, R0, seed=4, radii=np.full(n, 2 * R0))
    assert a.radii is not None and not a.polydisperse
    b = gen(n, 2 * R0, seed=4)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-9 * np.abs(b.positions).max())
    np.testing.assert_array_equal(a.contacts, b.contacts)


def _check_structure(agg):
    x, r, c = agg.positions, agg.radii, agg.contacts
    n = agg.n
    assert c.shape == (n - 1, 2)
    g = coo_matrix((np.ones(len(c)), (c[:, 0], c[:, 1])), shape=(n, n))
    assert connected_components(g, directed=False)[0] == 1
    d = np.linalg.norm(x[c[:, 1]] - x[c[:, 0]], axis=1)
    np.testing.assert_allclose(d, r[c[:, 0]] + r[c[:, 1]], rtol=1e-12)  # touching: d = r_i + r_j
    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    dd = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    assert np.all(dd >= (r[pairs[:, 0]] + r[pairs[:, 1]]) * (1 - 1e-12))  # no overlap anywhere
    w = r**3
    com = (w[:, None] * x).sum(axis=0) / w.sum()
    assert np.all(np.abs(com) < 1e-12 * np.abs(x).max())  # centred on the centre of mass (masses r^3)


@pytest.mark.parametrize("method,n", [("bcca", 1024), ("bpca", 700)])
@pytest.mark.parametrize("sigma", [0.2, 0.6])
def test_lognormal_structure_and_draws(method, n, sigma):
    gen = generate_bcca if method == "bcca" else generate_bpca
    agg = gen(n, R0, seed=9, radius_sigma=sigma)
    assert agg.polydisperse and agg.radius == R0
    _check_structure(agg)
    # the radii are the seed's first standard-normal draws, r = r_med exp(sigma z) (order: the hierarchy's)
    z = np.random.default_rng(9).standard_normal(n)
    np.testing.assert_allclose(np.sort(agg.radii), np.sort(R0 * np.exp(sigma * z)), rtol=1e-15)
    assert _digest(gen(n, R0, seed=9, radius_sigma=sigma)) == _digest(agg)  # same seed, same aggregate
    assert _digest(gen(n, R0, seed=10, radius_sigma=sigma)) != _digest(agg)


@pytest.mark.parametrize("method", ["bcca", "bpca"])
def test_extreme_radius_ratio(method):
    """Radii 1 and 10 (a factor 10 between neighbours): touching stays exact, nothing overlaps."""
    gen = generate_bcca if method == "bcca" else generate_bpca
    n = 512
    radii = np.where(np.arange(n) % 3 == 0, 10 * R0, R0)
    agg = gen(n, None, seed=2, radii=radii)
    assert agg.radius == R0  # the median
    _check_structure(agg)
    np.testing.assert_array_equal(np.sort(agg.radii), np.sort(radii))


@settings(max_examples=30, deadline=None)
@given(k=st.integers(1, 6), seed=st.integers(0, 2**32 - 1), bpca=st.booleans(),
       logr=st.lists(st.floats(-3.0, 3.0), min_size=64, max_size=64))
def test_random_radii_touch_and_never_overlap(k, seed, bpca, logr):
    """Any radii (ratios up to e^6 ~ 400 between monomers), any seed: a connected tree, every contact at
    r_i + r_j, no overlapping pair."""
    n = 1 << k
    radii = R0 * np.exp(np.asarray(logr[:n]))
    gen = generate_bpca if bpca else generate_bcca
    agg = gen(n, None, seed=seed, radii=radii)
    if agg.radii is None:  # all equal: the monodisperse aggregate
        assert np.all(radii == radii[0])
        return
    _check_structure(agg)


def test_bcca_hierarchy_with_radii():
    """Aligned blocks of 2**l monomers stay the level-l sub-clusters: contacts of level l join two
    neighbouring blocks of 2**l (model_spec E ordering, bcca.py)."""
    agg = generate_bcca(256, R0, seed=5, radius_sigma=0.4)
    n, c = agg.n, agg.contacts
    for level in range(8):
        m = 1 << level
        rows = c[n - n // m: n - n // (2 * m)]
        assert np.all(rows[:, 0] // (2 * m) == rows[:, 1] // (2 * m))
        assert np.all(rows[:, 0] // m != rows[:, 1] // m)


def test_radii_file(tmp_path):
    n = 64
    rng = np.random.default_rng(1)
    radii = R0 * np.exp(0.3 * rng.standard_normal(n))
    f = tmp_path / "r.txt"
    lines = ["# monomer radii, m", ""] + [f"{v:.17g}" for v in radii[:-1]] + [f"{radii[-1] * 1e6:.17g}um  # last in um"]
    f.write_text("\n".join(lines) + "\n")
    back = read_radii_file(f, n=n)
    np.testing.assert_allclose(back, radii, rtol=1e-15)
    agg = generate_bcca(n, None, seed=3, radii=back)
    _check_structure(agg)
    assert agg.radius == pytest.approx(np.median(radii), rel=1e-15)


@pytest.mark.parametrize("text,match", [
    ("1e-7\nabc\n", "line 2: 'abc' is not a radius"),
    ("1e-7\n-1e-7\n", "line 2: radius must be > 0"),
    ("1e-7\n0\n", "line 2: radius must be > 0"),
    ("1e-7\nnan\n", "line 2"),
    ("1e-7\ninf\n", "line 2"),
    ("# nothing\n\n", "holds no radii"),
    ("1e-7\n1e-7\n1e-7\n", "holds 3 radii; the aggregate needs exactly n = 4"),
])
def test_bad_radii_files(tmp_path, text, match):
    f = tmp_path / "r.txt"
    f.write_text(text)
    with pytest.raises(InputError, match=match):
        read_radii_file(f, n=4)


def test_missing_and_binary_radii_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_radii_file(tmp_path / "none.txt")
    b = tmp_path / "b.txt"
    b.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match="cannot be read as text|is not a radius"):
        read_radii_file(b)


@pytest.mark.parametrize("kwargs,match", [
    (dict(radius_sigma=-0.1), "radius_sigma"),
    (dict(radius_sigma=1.6), r"radius_sigma .* \[0, 1.5\]"),
    (dict(radius_sigma=float("nan")), "radius_sigma"),
    (dict(radius_sigma="x"), "radius_sigma"),
    (dict(radius_sigma=0.3, radii=np.full(16, R0)), "not both"),
    (dict(radii=np.full(8, R0)), "one radius per monomer, n = 16"),
    (dict(radii=np.r_[np.full(15, R0), -R0]), "radii must be finite lengths > 0"),
])
def test_bad_radius_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BCCA(n=16, radius=R0, **kwargs).generate(1)


def test_radius_needed_without_radii():
    with pytest.raises(ValueError, match="radius"):
        generate_bcca(16, None, seed=1)


@needs_jit
def test_polydisperse_bcca_fractal_dimension():
    """sigma = 0.4, N = 1024, 24 seeds: D over sub-cluster sizes 64 ... 1024 in [1.78, 2.05] (measured 1.85 +/-
    0.04; at these sizes D is a little below the monodisperse one, the gap closing with N, next test), and within
    3 combined bootstrap standard errors of the monodisperse D of the same seeds (1.90 +/- 0.03)."""
    poly = [generate_bcca(1024, 1.0, seed=s, radius_sigma=0.4) for s in range(24)]
    mono = [generate_bcca(1024, 1.0, seed=s) for s in range(24)]
    fp = fractal_fit(poly, n_min=64, n_max=1024, n_bootstrap=200, seed=1)
    fm = fractal_fit(mono, n_min=64, n_max=1024, n_bootstrap=200, seed=1)
    print("sigma 0.4:", fp, "\nsigma 0:  ", fm)
    assert 1.78 <= fp.D <= 2.05
    assert fp.D_boot_err < 0.06
    assert abs(fp.D - fm.D) < 3 * math.hypot(fp.D_boot_err, fm.D_boot_err)


@needs_jit
def test_polydisperse_bcca_fractal_dimension_large():
    """sigma = 0.4, N = 4096, 48 seeds, sizes 256 ... 4096: the monodisperse test's band [1.85, 2.05]
    (measured 1.90 +/- 0.02; monodisperse, same seeds, 1.91 +/- 0.02)."""
    poly = [generate_bcca(4096, 1.0, seed=s, radius_sigma=0.4) for s in range(48)]
    fit = fractal_fit(poly, n_min=256, n_max=4096, n_bootstrap=200, seed=1)
    print(fit)
    assert 1.85 <= fit.D <= 2.05 and fit.D_boot_err < 0.04
    assert list(fit.sizes) == [256, 512, 1024, 2048, 4096]


@needs_jit
def test_polydisperse_bpca_is_compact():
    agg = generate_bpca(3000, 1.0, seed=5, radius_sigma=0.4)
    D, _ = mass_radius_dimension(agg.positions, 1.0, radii=agg.radii)
    assert 2.6 < D < 3.2  # as the monodisperse BPCA (Mukai et al. 1992)
