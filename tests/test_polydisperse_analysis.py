"""Issue 26: the analysis, files and interfaces of aggregates with per-monomer radii, and the mean radii.

Analytic checks: log-normal moments E[r^k] = m^k exp(k^2 sigma^2 / 2), the mean-sd <-> median-sigma
conversion (Gundlach et al. 2018's 2.38 +/- 1.11 um), the two-sphere mass-weighted R_g, reduced radii, phi.
"""

import math

import h5py
import numpy as np
import pytest

from granular_fw.aggregates import (
    Aggregate,
    contact_pairs,
    coordination_numbers,
    export,
    generate_bcca,
    neighbour_counts,
    radius_of_gyration,
    read_h5md,
    subcluster_radii_of_gyration,
    write_h5md,
)
from granular_fw.aggregates.cli import main as agg_main
from granular_fw.aggregates.radii import (
    GUNDLACH_2018_MEAN,
    GUNDLACH_2018_SD,
    filling_factor_of,
    lognormal_from_mean_sd,
    lognormal_mean_radii,
    lognormal_mean_sd,
    lognormal_moment,
    mean_radii,
    reduced_radii,
)
from granular_fw.physics import filling_factor

R0 = 1e-7


# ------------------------------------------------------------------------------------------------------------
# Mean radii and the log-normal
# ------------------------------------------------------------------------------------------------------------


def test_mean_radii_exact_small_sample():
    r = np.array([1.0, 2.0, 4.0])
    mr = mean_radii(r, contacts=[[0, 1], [1, 2]])
    assert mr.number_mean == pytest.approx(7 / 3, rel=1e-15, abs=0)
    assert mr.r2_over_r1 == pytest.approx(21 / 7, rel=1e-15, abs=0)
    assert mr.r3_over_r2 == pytest.approx(73 / 21, rel=1e-15, abs=0)
    assert mr.harmonic == pytest.approx(3 / 1.75, rel=1e-15, abs=0)
    assert mr.contact_reduced == pytest.approx((2 / 3 + 8 / 6) / 2, rel=1e-15, abs=0)
    assert math.isnan(mean_radii(r).contact_reduced)
    with pytest.raises(ValueError, match="radii"):
        mean_radii([1.0, -1.0])


def test_equal_radii_reduce_to_r0():
    mr = mean_radii(np.full(10, R0), contacts=[[0, 1], [2, 3]])
    for v in (mr.number_mean, mr.r2_over_r1, mr.r3_over_r2, mr.harmonic):
        assert v == pytest.approx(R0, rel=1e-15, abs=0)
    assert mr.contact_reduced == pytest.approx(R0 / 2, rel=1e-15, abs=0)  # T19 Eq. 2: R = r0 / 2


@pytest.mark.parametrize("sigma", [0.2, 0.4, 0.6])
def test_mean_radii_match_lognormal_moments(sigma):
    """Sample means of 10^6 draws against E[r^k] = m^k exp(k^2 sigma^2/2); tolerance 6 standard errors of
    each estimator (delta method: relative s.e. of a sample moment <r^k> is sqrt(exp(k^2 s^2) - 1)/sqrt(n))."""
    m, n = 2e-6, 1_000_000
    r = m * np.exp(sigma * np.random.default_rng(0).standard_normal(n))
    got = mean_radii(r)
    exp_ = lognormal_mean_radii(m, sigma)
    assert exp_.number_mean == pytest.approx(m * math.exp(sigma**2 / 2), rel=1e-14, abs=0)
    assert exp_.r2_over_r1 == pytest.approx(m * math.exp(1.5 * sigma**2), rel=1e-14, abs=0)
    assert exp_.r3_over_r2 == pytest.approx(m * math.exp(2.5 * sigma**2), rel=1e-14, abs=0)
    assert exp_.harmonic == pytest.approx(m * math.exp(-sigma**2 / 2), rel=1e-14, abs=0)

    def se(k):
        return math.sqrt(math.expm1(k * k * sigma * sigma) / n)

    assert got.number_mean == pytest.approx(exp_.number_mean, rel=6 * se(1))
    assert got.harmonic == pytest.approx(exp_.harmonic, rel=6 * se(1))
    assert got.r2_over_r1 == pytest.approx(exp_.r2_over_r1, rel=6 * (se(2) + se(1)))
    assert got.r3_over_r2 == pytest.approx(exp_.r3_over_r2, rel=6 * (se(3) + se(2)))
    for k in (-1, 1, 2, 3):
        assert np.mean(r**k) == pytest.approx(lognormal_moment(m, sigma, k), rel=6 * se(k))


def test_gundlach_lognormal_parameters():
    """Mean 2.38 um, s.d. 1.11 um -> sigma^2 = ln(1 + (1.11/2.38)^2), median = mean exp(-sigma^2/2)."""
    med, sig = lognormal_from_mean_sd(GUNDLACH_2018_MEAN, GUNDLACH_2018_SD)
    s2 = math.log(1 + (1.11 / 2.38) ** 2)
    assert sig == pytest.approx(math.sqrt(s2), rel=1e-14, abs=0) and sig == pytest.approx(0.4436, abs=1e-4)
    assert med == pytest.approx(2.38e-6 / math.sqrt(1 + (1.11 / 2.38) ** 2), rel=1e-14, abs=0)
    assert med == pytest.approx(2.157e-6, abs=1e-9)
    mean, sd = lognormal_mean_sd(med, sig)  # round trip
    assert mean == pytest.approx(GUNDLACH_2018_MEAN, rel=1e-14, abs=0) and sd == pytest.approx(GUNDLACH_2018_SD, rel=1e-13, abs=0)
    # and a sample of that distribution has that mean and s.d.
    r = med * np.exp(sig * np.random.default_rng(3).standard_normal(400_000))
    assert r.mean() == pytest.approx(2.38e-6, rel=5e-3, abs=0) and r.std() == pytest.approx(1.11e-6, rel=1e-2, abs=0)
    assert lognormal_from_mean_sd(1.0, 0.0) == (1.0, 0.0)
    with pytest.raises(ValueError, match="mean radius"):
        lognormal_from_mean_sd(-1.0, 0.1)
    with pytest.raises(ValueError, match="standard deviation"):
        lognormal_from_mean_sd(1.0, float("nan"))


def test_reduced_radii_and_phi():
    r = np.array([1.0, 3.0, 3.0])
    np.testing.assert_allclose(reduced_radii(r, [[0, 1], [1, 2]]), [0.75, 1.5], rtol=1e-15)
    assert filling_factor_of(r, 100.0) == pytest.approx(4 / 3 * math.pi * 55 / 100, rel=1e-15, abs=0)
    assert filling_factor_of(np.full(7, R0), 1e-18) == pytest.approx(filling_factor(7, R0, 1e-18), rel=1e-14, abs=0)
    with pytest.raises(ValueError, match="volume"):
        filling_factor_of(r, 0.0)


# ------------------------------------------------------------------------------------------------------------
# Analysis with per-particle radii
# ------------------------------------------------------------------------------------------------------------


def test_mass_weighted_rg_two_spheres():
    """R_g^2 = m1 m2 d^2 / (m1 + m2)^2 for two point masses m ~ r^3 at distance d."""
    x = np.array([[0.0, 0, 0], [3.0, 0, 0]])
    r = np.array([1.0, 2.0])
    m1, m2 = 1.0, 8.0
    assert radius_of_gyration(x, r) == pytest.approx(math.sqrt(m1 * m2 * 9 / (m1 + m2) ** 2), rel=1e-14, abs=0)
    assert radius_of_gyration(x, np.ones(2)) == pytest.approx(radius_of_gyration(x), rel=1e-15, abs=0)


def test_subcluster_rg_weighted_matches_direct():
    agg = generate_bcca(256, R0, seed=2, radius_sigma=0.4)
    rg = subcluster_radii_of_gyration(agg.positions, radii=agg.radii)
    for m in (4, 64, 256):
        direct = [radius_of_gyration(agg.positions[b:b + m], agg.radii[b:b + m]) for b in range(0, 256, m)]
        np.testing.assert_allclose(rg[m], direct, rtol=1e-12)


def test_neighbour_counts_mass_weighted():
    """Two monomers r = 1 and 2 at distance 5: below 5 each counts itself, mean (1 + 8) / 2 / <r^3> = 1;
    above, every monomer sees both, N = (1 + 8)/<r^3> = 2. Between, a periodic image at L = 8 adds nothing
    for r_in < 3 (the image at 8 - 5 = 3)."""
    x = np.array([[0.0, 0, 0], [5.0, 0, 0]])
    r = np.array([1.0, 2.0])
    got = neighbour_counts(x, [1.0, 6.0], radii=r)
    np.testing.assert_allclose(got, [1.0, 2.0], rtol=1e-14)
    box = np.array([8.0, np.inf, np.inf])
    per = neighbour_counts(x, [2.9, 3.1], box_lengths=box, radii=r)
    np.testing.assert_allclose(per, [1.0, 2.0], rtol=1e-14)
    # equal radii: the unweighted count
    agg = generate_bcca(256, 1.0, seed=1)
    rr = np.geomspace(1, 20, 7)
    np.testing.assert_allclose(neighbour_counts(agg.positions, rr, radii=np.ones(256)),
                               neighbour_counts(agg.positions, rr), rtol=1e-13)


def test_contact_pairs_and_coordination():
    x = np.array([[0.0, 0, 0], [3.0, 0, 0], [3.0, 1.0 + 1e-3, 0.0], [10.0, 0, 0]])
    r = np.array([1.0, 2.0, 1e-3 / 2, 0.5])
    # 0-1 touch exactly (d = 3 = 1 + 2); 1-2 at 1 + 1e-3 > 2 + 5e-4? no: d = 1.001 < 2.0005: overlap, counted
    got = {tuple(p) for p in contact_pairs(x, r).tolist()}
    assert got == {(0, 1), (1, 2)}
    assert {tuple(p) for p in contact_pairs(x, r, tolerance=10.0).tolist()} >= {(0, 3), (1, 3)}
    # a BCCA: the geometric contacts at a tolerance of 1e-9 r0 are its stored tree contacts
    agg = generate_bcca(512, R0, seed=8, radius_sigma=0.5)
    geo = contact_pairs(agg.positions, agg.radii, tolerance=1e-9 * R0)
    assert {tuple(p) for p in geo.tolist()} == {tuple(p) for p in agg.contacts.tolist()}
    z = coordination_numbers(agg.n, geo)
    assert z.sum() == 2 * (agg.n - 1)
    with pytest.raises(ValueError, match="tolerance"):
        contact_pairs(x, r, tolerance=-1.0)
    with pytest.raises(ValueError, match="radii"):
        contact_pairs(x, r[:2])


def test_contact_pairs_periodic_minimum_image():
    x = np.array([[-4.5, 0, 0], [4.0, 0, 0]])
    r = np.array([0.4, 0.6])  # minimum image distance 9.5 - 8.5 = 1.0 = r_0 + r_1
    box = np.array([9.5, 20.0, 20.0])
    assert contact_pairs(x, r, box, tolerance=1e-9).tolist() == [[0, 1]]
    assert contact_pairs(x, r * 0.99, box, tolerance=1e-9).tolist() == []


# ------------------------------------------------------------------------------------------------------------
# Files: H5MD, exports
# ------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def poly():
    return generate_bcca(128, R0, seed=6, radius_sigma=0.4, material="ice")


def test_h5md_round_trip_radii(poly, tmp_path):
    path = write_h5md(poly, tmp_path / "a.h5")
    with h5py.File(path, "r") as f:
        ds = f["particles/all/radius"]
        assert ds.attrs["unit"] == "nm"  # the file's one length unit, as positions
        np.testing.assert_allclose(ds[()], poly.radii * 1e9, rtol=1e-15)
        assert f["parameters"].attrs["polydisperse"] == 1 and f["parameters"].attrs["radius_m"] == R0
    back = read_h5md(path)
    np.testing.assert_allclose(back.radii, poly.radii, rtol=1e-15)
    assert back.radius == R0 and back.polydisperse
    np.testing.assert_array_equal(back.contacts, poly.contacts)


def test_h5md_radii_in_metres_read(tmp_path, poly):
    """A file whose radius dataset is in m (unit attribute "m") and has no radius_m: radii converted, the
    reference radius is their median."""
    path = write_h5md(poly, tmp_path / "a.h5")
    with h5py.File(path, "r+") as f:
        del f["particles/all/radius"]
        f["particles/all/radius"] = poly.radii
        f["particles/all/radius"].attrs["unit"] = "m"
        del f["parameters"].attrs["radius_m"]
    back = read_h5md(path)
    np.testing.assert_allclose(back.radii, poly.radii, rtol=1e-15)
    assert back.radius == pytest.approx(np.median(poly.radii), rel=1e-15, abs=0)


def test_exports_carry_radii(poly, tmp_path):
    xyz = export(poly, tmp_path / "a.xyz")
    rows = xyz.read_text().splitlines()[2:]
    np.testing.assert_allclose([float(r.split()[4]) for r in rows], poly.radii * 1e10, rtol=1e-14)
    dump = export(poly, tmp_path / "a.dump")
    rows = dump.read_text().splitlines()[9:]
    np.testing.assert_allclose([float(r.split()[5]) for r in rows], poly.radii * 1e9, rtol=1e-14)
    vtk = export(poly, tmp_path / "a.vtkhdf")
    with h5py.File(vtk, "r") as f:
        np.testing.assert_allclose(f["VTKHDF/PointData/radius"][()], poly.radii * 1e9, rtol=1e-15)
    vtp = export(poly, tmp_path / "a.vtp").read_text()
    block = vtp.split('Name="radius" format="ascii">\n')[1].split("</DataArray>")[0]
    np.testing.assert_allclose(np.array(block.split(), float), poly.radii * 1e9, rtol=1e-14)


def test_render_draws_each_radius(tmp_path):
    """Two spheres r and 3r side by side: the rendered big one covers ~9 times the pixels of the small one."""
    pytest.importorskip("matplotlib")
    from granular_fw.aggregates.render import _zbuffer

    px, py, pz = np.array([20.0, 60.0]), np.array([40.0, 40.0]), np.zeros(2)
    depth, _ = _zbuffer(px, py, pz, np.array([5.0, 15.0]), 100, 80)
    hit = np.isfinite(depth)
    small, big = hit[:, :35].sum(), hit[:, 40:].sum()
    assert big / small == pytest.approx(9.0, rel=0.05, abs=0)
    agg = generate_bcca(64, R0, seed=1, radius_sigma=0.5)
    from granular_fw.aggregates.render import render_aggregate

    out = tmp_path / "p.png"
    render_aggregate(agg, out, size_px=200, dpi=50)
    assert out.stat().st_size > 1000


def test_equal_radii_aggregate_unchanged_api():
    a = Aggregate(positions=np.zeros((2, 3)) + [[0, 0, 0], [2e-7, 0, 0]], radius=R0, contacts=[[0, 1]])
    assert a.radii is None and not a.polydisperse
    np.testing.assert_array_equal(a.monomer_radii, [R0, R0])
    with pytest.raises(ValueError, match="radii must have shape"):
        Aggregate(positions=np.zeros((2, 3)), radius=R0, contacts=[], radii=[R0])


# ------------------------------------------------------------------------------------------------------------
# Command line and the tensile configuration
# ------------------------------------------------------------------------------------------------------------


def test_cli_bcca_radius_sigma_and_file(tmp_path, capsys):
    out = tmp_path / "p.h5"
    assert agg_main(["bcca", "--n", "64", "--seed", "2", "--radius", "0.1um", "--radius-sigma", "0.4",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "<r^3>/<r^2>" in text and "contacts' <R>" in text
    agg = read_h5md(out)
    ref = generate_bcca(64, R0, seed=2, radius_sigma=0.4)
    np.testing.assert_allclose(agg.radii, ref.radii, rtol=1e-15)  # through nm in the file
    assert agg_main(["analyze", str(out), "--plot", str(tmp_path / "n.png")]) == 0
    assert "mass-weighted" in capsys.readouterr().out
    f = tmp_path / "r.txt"
    f.write_text("\n".join(["1e-7", "2e-7"] * 32) + "\n")
    assert agg_main(["bcca", "--n", "64", "--seed", "2", "--radii-file", str(f), "--out", str(tmp_path / "f.h5")]) == 0
    back = read_h5md(tmp_path / "f.h5")
    assert sorted(back.radii.tolist()) == sorted([1e-7, 2e-7] * 32)
    assert back.radius == pytest.approx(1.5e-7)  # the median of 32 x 1e-7 and 32 x 2e-7
    assert agg_main(["bcca", "--n", "32", "--radii-file", str(f), "--out", str(tmp_path / "g.h5")]) == 2
    assert "needs exactly n = 32" in capsys.readouterr().err
    assert agg_main(["bcca", "--n", "32", "--radius-sigma", "2", "--out", str(tmp_path / "g.h5")]) == 2
    assert "radius_sigma" in capsys.readouterr().err


def test_tensile_config_radius_fields(tmp_path):
    from granular_fw.protocol.config import TensileConfig

    base = TensileConfig(n=16)
    assert TensileConfig(n=16, radius_sigma=0.0).digest() == base.digest()  # old run names unchanged
    assert TensileConfig(n=16, radius_sigma=0.4).digest() != base.digest()
    with pytest.raises(ValueError, match="radius_sigma"):
        TensileConfig(n=16, radius_sigma=-0.2)
    f = tmp_path / "r.txt"
    f.write_text("1e-7\n" * 8)
    with pytest.raises(ValueError, match="needs exactly n = 16"):
        TensileConfig(n=16, radii_file=str(f))
    with pytest.raises(ValueError, match="not both"):
        TensileConfig(n=16, radius_sigma=0.3, radii_file=str(f))
    toml = tmp_path / "c.toml"
    toml.write_text("n = 16\nradius_sigma = 0.4\n")
    assert TensileConfig.from_toml(toml).radius_sigma == 0.4


def test_scene_passes_radii(tmp_path):
    from granular_fw.protocol import scene
    from granular_fw.protocol.config import TensileConfig

    cfg = TensileConfig(n=64, radius_sigma=0.4, seed=3)
    agg, x, edge = scene.start_cube(cfg)
    np.testing.assert_array_equal(agg.radii, generate_bcca(64, cfg.radius, seed=3, radius_sigma=0.4).radii)
    # the start cube: no periodic image within r_i + r_j + extra of another monomer, at the found edge
    assert edge > np.ptp(x, axis=0).max()
    sim = scene.build_simulation(cfg, [])  # each monomer's radius, and the smallest pair's dt
    assert sim.polydisperse and np.array_equal(sim.radii, agg.radii) and sim.dt == cfg.time_step()
    assert sim.filling_factor() == pytest.approx(4 / 3 * np.pi * np.sum(agg.radii**3) / edge**3, rel=1e-12, abs=0)
    # a radii file of equal radii is a monodisperse scene: the same start cube as no file
    f = tmp_path / "r.txt"
    f.write_text(f"{cfg.radius!r}\n" * 64)
    a1, x1, e1 = scene.start_cube(TensileConfig(n=64, seed=3, radii_file=str(f)))
    a0, x0, e0 = scene.start_cube(TensileConfig(n=64, seed=3))
    assert a1.radii is None and e1 == e0 and np.array_equal(x1, x0)
