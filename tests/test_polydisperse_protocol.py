"""Unequal monomers through the tensile protocol (issue 26): phi and the box from sum r_i^3, which radius sets
which scale (protocol/polydisperse.py), the scene checks per pair (pair_checks.py), and every mean radius with
its T19 Eq. 33 and Eq. 31 in the results, the printout and ``granular-fw material``."""

from __future__ import annotations

import json
import math
import types

import numpy as np
import pytest

import granular_fw as gf
from granular_fw import checks
from granular_fw.aggregates import generate_bcca
from granular_fw.aggregates.radii import lognormal_radii, reduced_radii
from granular_fw.materials import derived, material
from granular_fw.protocol import polydisperse as poly
from granular_fw.protocol.config import TensileConfig
from granular_fw.protocol.stages import Compress, Stretch, _law

ICE = material("ice")
GAMMA = ICE.surface_energy


def _jkr_break_speed(ra, rb, m=ICE):
    """sqrt(E_break / mu) of a JKR pair, from the closed forms at R (hand: W07's 1.5425853 F_c delta_c)."""
    R = ra * rb / (ra + rb)
    e_star = m.youngs_modulus / (2.0 * (1.0 - m.poisson_ratio**2))
    a0 = (9.0 * math.pi * m.surface_energy * R * R / e_star) ** (1.0 / 3.0)
    e = 1.5425853 * (3.0 * math.pi * m.surface_energy * R) * (a0 * a0 / (2.0 * 6.0 ** (1.0 / 3.0) * R))
    ma, mb = (4.0 / 3.0 * math.pi * r**3 * m.density for r in (ra, rb))
    return math.sqrt(e * (ma + mb) / (ma * mb))


# ------------------------------------------------------------------------------------------- phi, box
def test_box_edge_and_phi_from_sum_of_cubes():
    cfg = TensileConfig(n=64, radius_sigma=0.4, seed=3, phi_init=0.1)
    r = generate_bcca(64, 1e-7, seed=3, radius_sigma=0.4).radii  # independent of the config's cached one
    v = 4.0 / 3.0 * math.pi * np.sum(r**3)
    assert cfg.monomer_volume() == pytest.approx(v, rel=1e-14, abs=0)
    edge = cfg.box_edge()
    assert edge == pytest.approx((v / 0.1) ** (1.0 / 3.0), rel=1e-14, abs=0)
    # phi at that edge, the monomers' volume fraction (not N (4/3) pi r0^3 / V)
    assert gf.physics.filling_factor(64, 1e-7, edge**3, radii=r) == pytest.approx(0.1, rel=1e-13, abs=0)
    assert abs(gf.physics.filling_factor(64, 1e-7, edge**3) - 0.1) > 0.01


def test_box_edge_monodisperse_bitwise_unchanged():
    for n, r0, phi in ((64, 1e-7, 0.1), (1024, 0.6e-6, 0.37), (256, 3.3e-8, 0.02)):
        cfg = TensileConfig(n=n, radius=r0, phi_init=phi)
        assert cfg.scene_radii() is None and cfg.scales() is None
        assert cfg.box_edge() == (n * 4.0 / 3.0 * math.pi * r0**3 / phi) ** (1.0 / 3.0)  # the old formula, bit for bit
        assert cfg.time_step() == cfg.model().default_dt()
        assert cfg.scale_model() == cfg.model()


def test_expected_monomer_volume_is_the_lognormal_moment():
    n, m, s = 4096, 1e-7, 0.4
    assert poly.expected_monomer_volume(n, m, s) == pytest.approx(n * 4 / 3 * math.pi * m**3 * math.exp(4.5 * s * s),
                                                                  rel=1e-14, abs=0)
    # against 2e5 draws: E[r^3] = m^3 exp(9 s^2 / 2), standard error ~ 0.3 %
    r = lognormal_radii(200_000, m, s, np.random.default_rng(5))
    assert np.mean(r**3) * n * 4 / 3 * math.pi == pytest.approx(poly.expected_monomer_volume(n, m, s), rel=0.02, abs=0)
    cfg = TensileConfig(n=n, radius_sigma=s)
    assert cfg.monomer_volume(expected=True) == poly.expected_monomer_volume(n, m, s)


def test_start_filling_factor_uses_the_radii():
    from granular_fw.protocol.presets import start_filling_factor
    from granular_fw.protocol.scene import start_cube

    cfg = TensileConfig(n=64, radius_sigma=0.4, seed=2)
    agg, _, edge = start_cube(cfg)
    assert start_filling_factor(cfg) == pytest.approx(4 / 3 * math.pi * np.sum(agg.radii**3) / edge**3, rel=1e-13, abs=0)


# ------------------------------------------------------------------------------------------ the scales
def test_distribution_scales_against_closed_forms():
    cfg = TensileConfig(n=256, radius_sigma=0.4, seed=4)
    s = cfg.scales()
    agg = generate_bcca(256, 1e-7, seed=4, radius_sigma=0.4)
    rc = 2.0 * np.mean(reduced_radii(agg.radii, agg.contacts))
    assert s.contact_radius == pytest.approx(rc, rel=1e-14, abs=0)
    # t_c (T19 Eq. 6 ~ r^(7/6)) and c_s,eff (Eq. 10 ~ 1/r) at r_c
    d0 = derived(ICE)
    assert s.collision_time() == pytest.approx(d0.collision_time * (rc / 1e-7) ** (7 / 6), rel=1e-12, abs=0)
    assert s.network_sound_speed(0.1) == pytest.approx(21.7656 * 0.1 * 1e-7 / rc, rel=1e-4, abs=0)
    assert cfg.sound_speed() == pytest.approx(s.network_sound_speed(0.1), rel=1e-14, abs=0)
    # E_break ~ F_c delta_c ~ R^(4/3) at r_c
    assert s.contact_breaking_energy() == pytest.approx(d0.breaking_energy * (rc / 1e-7) ** (4 / 3), rel=1e-12, abs=0)
    # v_break: the two largest monomers, sqrt(E_break(R) / mu) by hand
    r = np.sort(agg.radii)
    assert s.weakest_pair == (r[-2], r[-1])
    assert s.breaking_speed() == pytest.approx(_jkr_break_speed(r[-2], r[-1]), rel=1e-6, abs=0)
    # dt: 0.1 t_c of two monomers of r_min
    assert cfg.time_step() == pytest.approx(0.1 * d0.collision_time * (r[0] / 1e-7) ** (7 / 6), rel=1e-12, abs=0)


def test_breaking_speed_of_equal_pair_is_the_law_s():
    law = gf.JKRDominikTielens(material="ice")
    assert _jkr_break_speed(1e-7, 1e-7) == pytest.approx(law.breaking_speed(), rel=1e-6, abs=0)


def test_weakest_pair_is_the_two_largest():
    """No pair of a sample breaks at a lower speed than its two largest monomers (module docstring)."""
    r = lognormal_radii(40, 1e-7, 0.6, np.random.default_rng(8))
    v = [(_jkr_break_speed(r[i], r[j]), i, j) for i in range(40) for j in range(i + 1, 40)]
    _, i, j = min(v)
    assert sorted((r[i], r[j])) == sorted(np.sort(r)[-2:])


def test_default_boundary_speed_from_the_distribution():
    cfg = TensileConfig(n=256, radius_sigma=0.6, seed=1)
    s = cfg.scales()
    v, why = cfg.boundary_speed_rule()
    assert v == pytest.approx(min(0.2 * s.network_sound_speed(0.1), 0.3 * s.breaking_speed()), rel=1e-14, abs=0)
    assert why in ("sound speed", "breaking speed")
    mono = TensileConfig(n=256)
    # the largest monomers break at a lower speed than the median pair
    assert s.breaking_speed() < mono.model().breaking_speed()


def test_stages_take_the_scales():
    cfg = TensileConfig(n=64, radius_sigma=0.4, seed=1)
    s = cfg.scales()
    sim = types.SimpleNamespace(model=cfg.model())
    assert _law(Compress(targets=0.1, scales=s), sim) is s
    assert _law(Stretch(boundary_speed=0.1, scales=s), sim) is s
    assert _law(Compress(targets=0.1), sim) is sim.model
    edge = cfg.box_edge()
    r = Compress.strain_rate_law(s, 0.05, edge, 1e-4, 1.0)
    assert r == pytest.approx(min(1e-4 / s.collision_time(), 2.0 * float(s.network_sound_speed(0.05)) / edge), rel=1e-14, abs=0)


def test_kinetic_energy_per_monomer_uses_each_mass():
    rng = np.random.default_rng(3)
    r = 1e-7 * np.exp(0.4 * rng.standard_normal(16))
    m = 1000.0 * 4 / 3 * math.pi * r**3
    v, w = rng.normal(size=(16, 3)), 1e7 * rng.normal(size=(16, 3))
    sim = types.SimpleNamespace(polydisperse=True, radii=r, masses=m, v=v, w=w, n=16)
    hand = sum(0.5 * m[i] * v[i] @ v[i] + 0.5 * 0.4 * m[i] * r[i] ** 2 * w[i] @ w[i] for i in range(16)) / 16
    assert poly.kinetic_energy_per_monomer(sim) == pytest.approx(hand, rel=1e-13, abs=0)
    mono = types.SimpleNamespace(polydisperse=False, n=4, kinetic_energies=lambda: {"a": 2.0, "b": 6.0})
    assert poly.kinetic_energy_per_monomer(mono) == 2.0


# ------------------------------------------------------------------------------------- Eq. 33 / Eq. 31
def test_mean_radius_eq33_and_eq31_by_hand():
    cfg = TensileConfig(n=64, radius_sigma=0.4)
    radii = {"median": 1e-7, "number_mean": 1.0833e-7, "harmonic": 0.9231e-7, "contact_reduced_x2": 1.05e-7}
    eq33, eq31 = poly.mean_radius_predictions(cfg, radii, 0.1)
    for k, r in radii.items():
        f_c = 3.0 * math.pi * GAMMA * (r / 2.0)  # T19 Eq. 3 with R = r/2
        assert eq33[k] == pytest.approx(0.12 * f_c / r**2 * 0.1**1.8, rel=1e-12, abs=0)
        assert eq31[k] == pytest.approx(6e5 * (GAMMA / 0.1) * (0.1e-6 / r) * 0.1**1.8, rel=1e-12, abs=0)
    assert eq33["median"] == pytest.approx(8.96e3, rel=1e-3, abs=0)  # model_spec G.6 at phi = 0.1
    # materials (the material command) gives the same numbers
    from granular_fw.materials import mean_radius_strengths

    a, b = mean_radius_strengths(ICE, radii, 0.1)
    assert a == pytest.approx(eq33, rel=1e-12, abs=0) and b == pytest.approx(eq31, rel=1e-12, abs=0)


def test_results_entries_keys_and_ratios():
    cfg = TensileConfig(n=64, radius_sigma=0.4, seed=1)
    agg = generate_bcca(64, 1e-7, seed=1, radius_sigma=0.4)
    sim = types.SimpleNamespace(radii=agg.radii, dt=1e-12)
    stretch = types.SimpleNamespace(phi_init=0.1, contact_radius_start=1.07e-7)
    res = poly.results_entries(cfg, sim, stretch, 5000.0)
    assert set(res["mean_radii_m"]) == set(poly.MEAN_RADIUS_KEYS)
    assert res["mean_radii_m"]["number_mean"] == pytest.approx(np.mean(agg.radii), rel=1e-14, abs=0)
    assert res["mean_radii_m"]["r3_over_r2"] == pytest.approx(np.sum(agg.radii**3) / np.sum(agg.radii**2), rel=1e-13, abs=0)
    assert res["mean_radii_m"]["contact_reduced_x2"] == 1.07e-7
    for k in poly.MEAN_RADIUS_KEYS:
        assert res["ratio_coarse_to_eq33_by_mean_radius"][k] == pytest.approx(5000.0 / res["eq33_by_mean_radius_Pa"][k])
        assert res[f"ratio_coarse_to_eq33_{k}"] == res["ratio_coarse_to_eq33_by_mean_radius"][k]  # the table's scalars
        assert res[f"mean_radius_{k}_m"] == res["mean_radii_m"][k]
    assert res["radius_min_m"] == agg.radii.min() and res["scale_radii_m"]["network_radius_m"] > 0
    json.dumps(res)  # the JSON output carries it
    units = poly.nested_result_units(res)
    assert units["mean_radii_m"]["median"] == "m" and units["eq33_by_mean_radius_Pa"]["harmonic"] == "Pa"
    text = poly.format_mean_radii(res["mean_radii_m"], res["eq33_by_mean_radius_Pa"], res["eq31_by_mean_radius_Pa"],
                                  0.1, pmax=5000.0)
    for label in poly.MEAN_RADIUS_LABELS.values():
        assert label in text


def test_material_command_states_every_mean_radius(capsys):
    from granular_fw.cli import main

    assert main(["material", "ice", "--radius-sigma", "0.4", "--n", "64"]) == 0
    out = capsys.readouterr().out
    for label in poly.MEAN_RADIUS_LABELS.values():
        assert label in out
    # the log-normal number mean m exp(sigma^2 / 2) = 0.1083 um with Eq. 33 = 8962 Pa / 1.0833
    row = next(line for line in out.splitlines() if line.strip().startswith("number mean"))
    assert f"{0.1 * math.exp(0.08):.4f}" in row and f"{8962.2 / math.exp(0.08):.4g}"[:3] in row
    assert main(["material", "ice", "--radius-sigma", "3"]) != 0
    cap = capsys.readouterr()
    assert "radius_sigma" in cap.err and "[0, 1.5]" in cap.err and "r0" not in cap.out


# ---------------------------------------------------------------------------------------------- checks
def test_initial_overlap_against_ri_plus_rj():
    m = gf.JKRDominikTielens(material="ice")
    r0 = m.radius
    radii = np.array([0.3 * r0, r0])
    R = 0.3 * r0 * r0 / (1.3 * r0)
    ok = np.array([[0, 0, 0], [1.3 * r0 - 0.05 * R, 0, 0]])  # 0.05 R < 0.1 R: a legal start
    assert checks.check_initial_positions(ok, m, radii=radii)["deep_pairs"] == 0
    deep = np.array([[0, 0, 0], [1.3 * r0 - 0.2 * R, 0, 0]])
    with pytest.raises(ValueError, match=r"particles 0 and 1 .* overlap by .* 0\.2 R"):
        checks.check_initial_positions(deep, m, radii=radii)
    # the same distance is no overlap at all for two monomers of r0 against 2 r0: only r_i + r_j tells
    assert checks.check_initial_positions(deep * np.array([1, 0, 0]) + [[0, 0, 0], [0.75 * r0, 0, 0]], m,
                                          radii=[r0, r0])["deep_pairs"] == 0


def test_validity_checked_at_the_smallest_and_largest_pair():
    m = gf.JKRDominikTielens(material="ice")
    r0 = m.radius
    info = checks.check_model_validity(m, radii=[0.3 * r0, r0, 3 * r0])
    c = derived(ICE)
    # delta0 / R ~ R^(-2/3): larger at the smallest pair
    assert info["smallest_pair_delta0_over_R"] == pytest.approx(c.delta0 / c.reduced_radius * 0.3 ** (-2 / 3), rel=1e-12, abs=0)
    assert info["largest_pair_delta0_over_R"] == pytest.approx(c.delta0 / c.reduced_radius * 3 ** (-2 / 3), rel=1e-12, abs=0)
    # xi_crit = 60 A: below a0 = 124 A of the reference pair, above a0 (0.1)^(2/3) = 27 A of a 0.1 r0 pair
    wide = gf.JKRDominikTielens(material=material("ice", critical_rolling_displacement=6e-9))
    checks.check_model_validity(wide)
    with pytest.raises(ValueError, match="smallest pair .*critical_rolling_displacement"):
        checks.check_model_validity(wide, radii=[0.1 * r0, r0])
    # and the time step at the smallest pair
    with pytest.raises(ValueError, match="smallest pair .*dt"):
        checks.check_scene(np.array([[0, 0, 0], [5 * r0, 0, 0]]), np.zeros((2, 3)), m, m.default_dt(),
                           radii=[0.1 * r0, r0])


def test_config_refuses_an_invalid_smallest_pair():
    from granular_fw.preflight import InputError

    cfg = TensileConfig(n=64, radius_sigma=1.2, seed=1, critical_rolling_displacement=4e-9)
    TensileConfig(n=64, critical_rolling_displacement=4e-9).check()
    with pytest.raises(InputError, match="radius_sigma .*smallest pair"):
        cfg.check()


# ------------------------------------------------------------------------------------------ end to end
def test_tensile_end_to_end_reports_every_mean_radius(tmp_path, capsys):
    from granular_fw.cli import main

    out = tmp_path / "p.h5md"
    js = tmp_path / "p.json"
    assert main(["tensile", "--n", "32", "--radius-sigma", "0.4", "--accuracy", "draft", "--no-calibration",
                 "--out", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    res = json.loads(js.read_text())
    assert res["polydisperse"] is True
    for k in poly.MEAN_RADIUS_KEYS:
        assert res["eq33_by_mean_radius_Pa"][k] > 0
        assert poly.MEAN_RADIUS_LABELS[k] in text
    import h5py

    with h5py.File(out, "r") as h:
        rad = h["particles/all/radius"][()]
        g = h["parameters/results/eq33_by_mean_radius_Pa"]
        assert g["median"].attrs["unit"] == "Pa"
        assert h["parameters/results/mean_radii_m/harmonic"].attrs["unit"] == "m"
    assert np.ptp(rad) > 0


def test_config_refuses_a_box_below_twice_the_largest_pair_cutoff():
    """N = 32, sigma = 0.4 at phi_init = 0.25: the box (1.01 um) is below twice the cutoff of the largest pair
    (2 x 0.51 um); without the check the neighbour search stopped mid-compression with a bare ValueError."""
    from granular_fw.preflight import InputError

    with pytest.raises(InputError, match="below twice the neighbour cutoff .* largest pair"):
        TensileConfig(n=32, phi_init=0.25, boundary_speed=0.5, seed=4, radius_sigma=0.4).check()
    TensileConfig(n=32, phi_init=0.25, boundary_speed=0.5, seed=4).check()  # equal monomers: no such check
    TensileConfig(n=32, phi_init=0.15, boundary_speed=0.3, seed=4, radius_sigma=0.4).check()


def test_material_command_with_a_radii_file(tmp_path, capsys):
    from granular_fw.cli import main

    r = generate_bcca(16, 1e-7, seed=2, radius_sigma=0.3).radii
    f = tmp_path / "r.txt"
    f.write_text("".join(f"{float(x)!r}\n" for x in r))
    assert main(["material", "ice", "--radii-file", str(f), "--n", "16", "--phi", "0.2"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.strip().startswith("<r^3>/<r^2>"))
    sauter = np.sum(r**3) / np.sum(r**2)
    assert f"{sauter * 1e6:.4f}" in row
    assert f"{0.12 * 3 * math.pi * GAMMA / 2 / sauter * 0.2**1.8:.4g}" in row  # Eq. 33 at phi = 0.2, by hand
    assert "log-normal" not in out  # no expectation without sigma


def test_a_compressed_state_of_other_radii_is_refused(tmp_path):
    """A state compressed with sigma = 0.4 is not stretched as sigma = 0 (or 0.2), and the reverse."""
    import h5py

    from granular_fw.protocol.pipeline import _state_config, read_state_info

    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as h:
        g = h.create_group("extra")
        g.attrs["kind"] = "compressed_state"
        g.attrs["config"] = json.dumps(_state_config(TensileConfig(n=64, radius_sigma=0.4)))
    read_state_info(str(path), TensileConfig(n=64, radius_sigma=0.4))
    for other in (TensileConfig(n=64), TensileConfig(n=64, radius_sigma=0.2)):
        with pytest.raises(ValueError, match="radius_sigma: 0.4 vs"):
            read_state_info(str(path), other)
    # a state written before the key existed is a monodisperse one
    with h5py.File(path, "a") as h:
        cfg = _state_config(TensileConfig(n=64))
        del cfg["radius_sigma"], cfg["radii_file"]
        h["extra"].attrs["config"] = json.dumps(cfg)
    read_state_info(str(path), TensileConfig(n=64))
    with pytest.raises(ValueError, match="radius_sigma: 0.0 vs 0.4"):
        read_state_info(str(path), TensileConfig(n=64, radius_sigma=0.4))
