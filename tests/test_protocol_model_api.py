"""Issue 10 item 5: the contact law's protocol API (t_c, c_s,eff, density, strength predictions), the
model-agnostic tensile pipeline, ``granular-fw tensile --model dmt_mindlin``, and the JKR-DT default run
unchanged by the split of protocol/tensile.py."""

import json
import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

import granular_fw as gf
from granular_fw.protocol.tensile import TensileConfig, run_tensile

granular_fw_dmt = pytest.importorskip("granular_fw_dmt")
DMT = granular_fw_dmt.DMTMindlin

# fiducial ice, T19 Table 1, written out here so the formulas below do not go through materials.derived
R0, RHO, GAMMA, E, NU, XI = 1e-7, 1000.0, 0.1, 7e9, 0.25, 8e-10
E_STAR = E / (2 * (1 - NU**2))
G_STAR = E / (2 * (1 + NU)) / (2 * (2 - NU))
R = R0 / 2
MASS = 4 / 3 * math.pi * R0**3 * RHO


# ------------------------------------------------------------------------------------------------ JKR-DT
def test_jkr_collision_time_is_t19_eq6():
    m = gf.JKRDominikTielens(material="ice")
    tc = 0.95 * R0 ** (7 / 6) * RHO**0.5 / (GAMMA ** (1 / 6) * E_STAR ** (1 / 3))
    assert m.collision_time() == pytest.approx(tc, rel=1e-12)
    assert m.collision_time() == pytest.approx(1.9365e-10, rel=5e-5)
    assert m.collision_time() == m.constants.collision_time  # bitwise: the old pipeline read this
    assert m.default_dt() == 0.1 * m.collision_time()


def test_jkr_eq6_is_one_over_the_equilibrium_frequency():
    """T19 Eq. 6's 0.95 is sqrt((4 pi / 3) / (2.4 (9 pi / 4)^(1/3))) = 0.9536: t_c = sqrt((m0/2) / k_eq),
    k_eq = 1.2 E* a0 the JKR stiffness at equilibrium (the docstring's claim, and the DMT plugin's t_c)."""
    m = gf.JKRDominikTielens(material="ice")
    a0 = (9 * math.pi * GAMMA * R**2 / E_STAR) ** (1 / 3)
    assert m.normal.stiffness(m) == pytest.approx(1.2 * E_STAR * a0, rel=1e-9)
    pref = math.sqrt((4 * math.pi / 3) / (2.4 * (9 * math.pi / 4) ** (1 / 3)))
    assert pref == pytest.approx(0.95364, abs=1e-5)
    assert math.sqrt(0.5 * MASS / m.normal.stiffness(m)) / m.collision_time() == pytest.approx(pref / 0.95, rel=1e-9)


def test_jkr_sound_speed_density_and_predictions():
    m = gf.JKRDominikTielens(material="ice")
    e_roll = 6 * math.pi**2 * GAMMA * R0 * XI
    for phi in (0.05, 0.1, 0.3):
        assert m.network_sound_speed(phi) == pytest.approx(math.sqrt(e_roll / (RHO * R0**3)) * phi, rel=1e-12)
        # T19 Eq. 33 (C = 0.12, F_c = 3 pi gamma R) and K13b / T19 Eq. 9
        assert m.tensile_strength_prediction(phi) == pytest.approx(0.12 * 3 * math.pi * GAMMA * R / R0**2 * phi**1.8,
                                                                   rel=1e-12)
        assert m.compressive_strength_prediction(phi) == pytest.approx(e_roll * phi**3 / R0**3, rel=1e-12)
    assert m.network_sound_speed(0.1) == pytest.approx(2.1766, rel=1e-4)  # T19: 2.2e3 cm/s phi
    assert float(m.tensile_strength_prediction(0.1)) == pytest.approx(8962.4, rel=1e-4)  # model_spec G.6: 8.96e3
    assert m.density == pytest.approx(RHO, rel=1e-12)
    assert gf.JKRDominikTielens(material="silicate").density == pytest.approx(2650.0, rel=1e-12)
    # arrays (the plots pass a grid)
    g = np.array([0.05, 0.1])
    assert np.allclose(m.compressive_strength_prediction(g), e_roll * g**3 / R0**3, rtol=1e-12)


def test_base_defaults():
    """A law from parts that gives no scales: t_c = 10 default_dt, no sound speed (named), no predictions."""
    import attrs

    from granular_fw.contact.compose import ComposedContactModel
    from granular_fw.contact.parts import JKRNormal

    @attrs.frozen(kw_only=True)
    class Bare(ComposedContactModel):
        name = "bare_jkr"
        normal = JKRNormal

    b = Bare(material="ice")
    assert b.collision_time() == pytest.approx(10 * b.default_dt(), rel=1e-15)
    assert b.tensile_strength_prediction(0.1) is None and b.compressive_strength_prediction(0.1) is None
    assert b.density == pytest.approx(RHO, rel=1e-12)
    with pytest.raises(NotImplementedError, match="network_sound_speed"):
        b.network_sound_speed(0.1)


# ------------------------------------------------------------------------------------------------ DMT
def _dmt_numbers(mu=0.3):
    f_a = 2 * math.pi * (2 * GAMMA) * R
    d_eq = (3 * math.pi * GAMMA * math.sqrt(R) / E_STAR) ** (2 / 3)
    a_eq = (3 * math.pi * GAMMA * R**2 / E_STAR) ** (1 / 3)
    k_t = 8 * G_STAR * a_eq
    return dict(f_a=f_a, d_eq=d_eq, a_eq=a_eq, k_eq=2 * E_STAR * a_eq, e_t=(mu * f_a) ** 2 / (2 * k_t),
                e_b=1.6 * f_a * d_eq)


def test_dmt_collision_time():
    """t_c = sqrt((m0/2) / k_eq), k_eq = 2 E* a_eq, a_eq = (3 pi gamma R^2 / E*)^(1/3): prefactor
    sqrt((4 pi / 3) / (4 (3 pi / 4)^(1/3))) = 0.8871 of r0^(7/6) rho^(1/2) gamma^(-1/6) E*^(-1/3)."""
    m = DMT(material="ice")
    d = _dmt_numbers()
    assert math.sqrt(R * d["d_eq"]) == pytest.approx(d["a_eq"], rel=1e-12)
    assert m.normal_stiffness == pytest.approx(d["k_eq"], rel=1e-12)
    tc = math.sqrt(0.5 * MASS / d["k_eq"])
    assert m.collision_time() == pytest.approx(tc, rel=1e-12)
    pref = math.sqrt((4 * math.pi / 3) / (4 * (3 * math.pi / 4) ** (1 / 3)))
    assert pref == pytest.approx(0.88711, abs=1e-5)
    assert m.collision_time() == pytest.approx(pref * R0 ** (7 / 6) * RHO**0.5 / (GAMMA ** (1 / 6) * E_STAR ** (1 / 3)),
                                               rel=1e-12)
    assert m.collision_time() == pytest.approx(1.8083e-10, rel=5e-5)
    assert m.default_dt() == pytest.approx(0.1 * tc, rel=1e-12)
    assert m.default_dt() < m.max_stable_dt()


def test_dmt_sound_speed_errs_slow():
    m = DMT(material="ice")
    d = _dmt_numbers()
    for phi in (0.1, 0.25):
        assert m.network_sound_speed(phi) == pytest.approx(math.sqrt(d["e_t"] / (RHO * R0**3)) * phi, rel=1e-12)
    assert m.network_sound_speed(1.0) == pytest.approx(1.7989, rel=1e-4)
    # the docstring's E_roll / 146, and E_t / E_b = mu^2 E* / (19.2 G*)
    assert 6 * math.pi**2 * GAMMA * R0 * XI / d["e_t"] == pytest.approx(146.4, rel=1e-3)
    assert d["e_t"] / d["e_b"] == pytest.approx(0.3**2 * E_STAR / (19.2 * G_STAR), rel=1e-12)
    # mu = 0 or a large mu: the breaking work is the softer barrier
    for mu in (0.0, 5.0):
        m2 = DMT(material="ice", friction_coefficient=mu)
        assert m2.network_sound_speed(1.0) == pytest.approx(math.sqrt(_dmt_numbers(mu)["e_b"] / (RHO * R0**3)), rel=1e-12)
    # slower than JKR-DT's c_s,eff for the same material: the conservative side
    for mat in ("ice", "silicate"):
        assert DMT(material=mat).network_sound_speed(0.1) < gf.JKRDominikTielens(material=mat).network_sound_speed(0.1)
    assert m.tensile_strength_prediction(0.1) is None and m.compressive_strength_prediction(0.1) is None
    assert m.density == pytest.approx(RHO, rel=1e-12)


# ------------------------------------------------------------------------------------------------ config
def test_config_picks_the_law():
    cfg = TensileConfig(contact_model="dmt_mindlin", model_options={"friction_coefficient": 0.5}, phi_init=0.2)
    m = cfg.model()
    assert isinstance(m, DMT) and m.friction_coefficient == 0.5
    assert cfg.sound_speed() == pytest.approx(math.sqrt(_dmt_numbers(0.5)["e_t"] / (RHO * R0**3)) * 0.2, rel=1e-12)
    assert cfg.resolved_boundary_speed() == pytest.approx(0.2 * cfg.sound_speed(), rel=1e-15)
    assert type(TensileConfig().model()) is gf.JKRDominikTielens
    with pytest.raises(ValueError, match="dmt_mindlin|jkr_dt"):
        TensileConfig(contact_model="no_such_law")
    with pytest.raises(ValueError, match="damping_coefficient"):
        TensileConfig(contact_model="dmt_mindlin", damping_coefficient=0.1).model()
    with pytest.raises(ValueError, match="model_options"):
        TensileConfig(contact_model="dmt_mindlin", model_options={"no_such_field": 1.0}).model()


def test_default_law_keeps_digests_and_sweep_hashes():
    """The new keys at their defaults leave the checkpoint digest and the sweep's run names as they were
    (values of the code before issue 10's split, commit 3da6412), so old checkpoints resume."""
    from granular_fw.sweep.grid import expand, run_hash, state_hash

    # the compression's spanning cap (default 0.3 since issue 11) and the stop rule on averaging windows
    # (stop_phi_change 0.1 since ce42f8b) change the run, hence its digest; with both off (None, the old
    # behaviour) digests and run names are the old ones
    # issue 24: v_b's default ratio 0.2 is now "auto" (None: min(0.2 c_s,eff, 0.3 v_break)) and the compression
    # has a breaking-speed cap (None: off); with both at the old behaviour the names are the old ones
    old = dict(spanning_speed_ratio=None, stop_phi_change=None, boundary_speed_ratio=0.2, compression_breaking_ratio=None)
    assert TensileConfig().digest() != "c51b420bdf73a59c"
    assert TensileConfig(spanning_speed_ratio=None).digest() != "c51b420bdf73a59c"
    assert TensileConfig(**old).digest() == "c51b420bdf73a59c"
    assert TensileConfig(n=64, seed=3, phi_init=0.2, **old).digest() == "ce8c5aceccec5b13"
    r = expand({"seeds": [1], "n": 64, "radius": 1e-7, "phi_init": 0.2, "spanning_speed_ratio": "none",
                "stop_phi_change": "none", "boundary_speed_ratio": 0.2, "compression_breaking_ratio": "none"})[0]
    assert (run_hash(r), state_hash(r)) == ("017d3d2cd3064cc0", "281bbc2fd9200964")
    # the stop rule is a stretch setting: the compressed state, and its hash, are the same under both rules
    r_new = expand({"seeds": [1], "n": 64, "radius": 1e-7, "phi_init": 0.2, "spanning_speed_ratio": "none",
                    "boundary_speed_ratio": 0.2, "compression_breaking_ratio": "none"})[0]
    assert run_hash(r_new) != run_hash(r) and state_hash(r_new) == state_hash(r)
    assert run_hash(expand({"seeds": [1], "n": 64, "radius": 1e-7, "phi_init": 0.2})[0]) != run_hash(r)
    d = expand({"seeds": [1], "n": 64, "radius": 1e-7, "phi_init": 0.2, "contact_model": "dmt_mindlin"})[0]
    assert run_hash(d) != run_hash(r) and state_hash(d) != state_hash(r)
    assert TensileConfig(contact_model="dmt_mindlin").digest() != TensileConfig().digest()


def test_protocol_abc_at_the_package_root():
    from granular_fw.protocol.base import Protocol
    from granular_fw.protocol.stages import Compress, Relax, Stretch

    assert gf.Protocol is Protocol
    for abc_name in ("ContactModel", "Boundary", "Integrator", "Observer", "Protocol"):
        assert abc_name in gf.__all__
    assert all(issubclass(c, gf.Protocol) for c in (Compress, Relax, Stretch))


# ------------------------------------------------------------------------------------------------ runs
SMALL = dict(n=32, phi_init=0.25, compression_rate=3e-4, boundary_speed=2.0, seed=4, window=1000)


def test_jkr_default_run_unchanged(tmp_path):
    """The JKR-DT pipeline after the split: its scales are the old formulas bitwise, and a tiny run gives
    the P_max, steps and contacts of the code before the split (commit 3da6412, compared bitwise by hand
    with a worktree of it; a change of the engine's arithmetic must update these numbers, saying why)."""
    from granular_fw.physics import sound_speed_eq10, tensile_strength_eq33

    # compression_breaking_ratio=None: without issue 24's breaking-speed cap, which binds here (phi_init = 0.25)
    res = run_tensile(TensileConfig(**SMALL, compression_breaking_ratio=None), out=str(tmp_path / "t.h5md"), plots=False)
    ice = gf.material("ice")
    assert res["sound_speed_m_s"] == pytest.approx(float(sound_speed_eq10(ice, res["phi_init"])), rel=1e-15)
    assert res["eq33_prediction_Pa"] == float(tensile_strength_eq33(ice, res["phi_init"]))
    assert res["ratio_to_eq33"] == res["tensile_strength_Pa"] / res["eq33_prediction_Pa"]
    assert res["contact_model"] == "jkr_dt"
    # the trajectory is that of 3da6412 bitwise (steps, contacts); P_max moved in the 14th digit
    # (58476.90659513437 before) when the stress windows became differences of running totals that are
    # never reset (observers own their windows, issue 10), instead of sums reset at every window
    # Kernel k2 (issue 24: one Chebyshev step for the JKR root, pointers renormalised without a root)
    # moved it in the 12th digit (58476.90659513383 in k1) with the same steps and contacts
    assert res["kernel_version"] == "k2"
    assert res["tensile_strength_Pa"] == 58476.90659532238
    assert res["tensile_strength_coarse_Pa"] == 58476.90659532238
    assert res["tensile_strength_Pa"] == pytest.approx(58476.90659513383, rel=1e-11)
    assert res["steps"] == 35400


def test_tensile_model_dmt_end_to_end(tmp_path):
    """``granular-fw tensile --model dmt_mindlin``: BCCA -> compression -> relax -> stretch -> result, with
    the default v_b from the law's c_s,eff; no Eq. 33 ratio anywhere (the law gives no prediction)."""
    out, js = tmp_path / "dmt.h5md", tmp_path / "dmt.json"
    args = [sys.executable, "-m", "granular_fw.cli", "tensile", "--model", "dmt_mindlin", "--n", "32",
            "--phi-init", "0.25", "--compression-rate", "3e-4", "--max-speed-ratio", "9", "--seed", "4",
            "--window", "2000", "--out", str(out), "--json", str(js)]
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "; ratio" not in p.stdout and "Eq. 33" not in p.stdout.replace("(no Eq. 33)", "")
    assert "no closed-form tensile strength" in p.stdout
    res = json.loads(js.read_text())
    m = DMT(material="ice")
    assert res["contact_model"] == "dmt_mindlin" and res["effects"] == "damping, normal, tangential"
    assert res["eq33_prediction_Pa"] is None and res["ratio_to_eq33"] is None
    assert res["compressive_strength_eq9_Pa"] is None
    assert math.isfinite(res["tensile_strength_Pa"]) and res["tensile_strength_Pa"] > 0
    assert 0.99 * 0.25 < res["phi_init"] < 1.05 * 0.25
    # v_b = 0.2 c_s,eff(phi_init) of the DMT law, c_s,eff measured at the stretch's start
    assert res["boundary_speed_m_s"] == pytest.approx(0.2 * m.network_sound_speed(0.25), rel=1e-12)
    assert res["sound_speed_m_s"] == pytest.approx(m.network_sound_speed(res["phi_init"]), rel=1e-12)
    assert res["quasi_static"] is True
    assert res["compression_max_face_over_sound_speed"] <= 9.0 * (1 + 1e-9)
    # relax: half a sound crossing L0 / (2 c_s,eff) in whole windows, at dt = 0.1 t_c of the DMT law
    l0 = (32 * 4 / 3 * math.pi * R0**3 / 0.25) ** (1 / 3)
    assert res["relax_steps"] == 2000 * math.ceil(l0 / (2 * m.network_sound_speed(0.25) * m.default_dt()) / 2000)
    with h5py.File(out) as h:
        got = h["parameters/results"]
        assert "tensile_strength_Pa" in got and "eq33_prediction_Pa" not in got
        assert h["parameters"].attrs["config.contact_model"] == "dmt_mindlin"
