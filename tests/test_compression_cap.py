"""The compression's sound-speed cap once the network spans the box (issue 11: a quasi-static default
compression). Before the aggregate spans the box the shrinking cube only brings periodic images
closer, so the face may move fast; from the first spanning update on, the face stays below
beta_s c_s,eff(phi), and the run raises no 'not static' warning."""

import warnings

import numpy as np
import pytest

from granular_fw.aggregates import percolates
from granular_fw.protocol.scene import build_simulation
from granular_fw.protocol.stages import Compress, PhysicsWarning, run_stages
from granular_fw.protocol.tensile import TensileConfig

CFG = dict(n=256, phi_init=0.12, seed=2, window=1000)


def _compress(spanning=0.3, **over):
    """Compress a scene of CFG (with ``over``) to its phi_init: (sim, stage, PhysicsWarnings raised)."""
    cfg = TensileConfig(**{**CFG, **over}, spanning_speed_ratio=spanning)
    sim = build_simulation(cfg, [])
    stage = Compress(targets=(cfg.phi_init,), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio,
                     spanning_speed_ratio=cfg.spanning_speed_ratio)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_stages(sim, [stage], {})
    return sim, stage, [w for w in caught if issubclass(w.category, PhysicsWarning)]


@pytest.fixture(scope="module")
def capped():
    return _compress(0.3)


@pytest.fixture(scope="module")
def uncapped():
    return _compress(None)


def test_fast_face_after_spanning_warns(uncapped):
    sim, stage, caught = uncapped
    assert stage.spanning_phi > 0  # found by the warning's own check
    assert stage.max_face_ratio_spanning > 0.3
    assert any("not static" in str(w.message) for w in caught)


def test_spanning_cap_holds_and_is_silent(capped, uncapped):
    sim, stage, caught = capped
    assert 0 < stage.spanning_phi < CFG["phi_init"]
    assert percolates(sim.x, sim.contacts(), sim.box[0:3].copy())
    # the cap binds: the face reaches 0.3 c_s,eff but never exceeds it (up to the last bits)
    assert 0.25 < stage.max_face_ratio_spanning <= 0.3 * (1 + 1e-9)
    assert not any("not static" in str(w.message) for w in caught)
    # the same fast start as without the cap (the same beta before spanning), then a slower finish
    assert stage.max_face_ratio == pytest.approx(uncapped[1].max_face_ratio, rel=1e-12)
    assert sim.step > uncapped[0].step


def test_spanning_cap_state_round_trip(capped):
    stage = capped[1]
    other = Compress(targets=stage.targets, spanning_speed_ratio=0.3)
    other.load_state_dict(stage.state_dict())
    assert other.spanning_phi == stage.spanning_phi
    assert other.max_face_ratio_spanning == stage.max_face_ratio_spanning


def test_spanning_cap_is_validated():
    with pytest.raises(ValueError, match="spanning_speed_ratio"):
        TensileConfig(spanning_speed_ratio=-0.1)
    assert TensileConfig(spanning_speed_ratio=None).spanning_speed_ratio is None
    assert np.isclose(TensileConfig(spanning_speed_ratio=0.3).spanning_speed_ratio, 0.3)
    with pytest.raises(ValueError, match="spanning_speed_ratio"):  # strict types (issue 29): no quoted numbers
        TensileConfig(spanning_speed_ratio="0.3")


def test_predicted_steps_left_match_the_run():
    """The progress line's ETA rests on ``Compress.steps_left``: at the start it predicts the steps the
    stage then takes (the spanning switch at the estimated phi: within 15 % at N = 256), agrees with the
    step-by-step integration of ``presets.compression_steps`` (2 %), and reaches 0 at the target."""
    from granular_fw.protocol.presets import compression_steps

    cfg = TensileConfig(**CFG)
    sim = build_simulation(cfg, [])
    stage = Compress(targets=(cfg.phi_init,), rate=cfg.compression_rate, max_speed_ratio=cfg.max_speed_ratio,
                     spanning_speed_ratio=cfg.spanning_speed_ratio)
    stage.start_step = sim.step
    predicted = stage.steps_left(sim)
    assert predicted == pytest.approx(compression_steps(cfg, sim.filling_factor()), rel=0.02)
    run_stages(sim, [stage], {})
    assert predicted == pytest.approx(sim.step, rel=0.15)
    assert stage.steps_left(sim) == 0.0
    text, frac = stage.progress(sim)
    assert frac == 1.0 and text.startswith("compress:")


def test_kinetic_ratio_is_kinetic_energy_per_monomer_over_the_breaking_energy(capped):
    """(m/2 sum v^2 + I/2 sum omega^2) / N / E_break, by hand on the compressed scene; the same kinetic
    channels as the full ledger; a law without a breaking energy is not measured."""
    from types import SimpleNamespace

    sim = capped[0]
    v0, w0 = sim.v.copy(), sim.w.copy()  # the module's scene: put its state back afterwards
    try:
        rng = np.random.default_rng(3)
        sim.v[:] = rng.normal(size=sim.v.shape)
        sim.w[:] = rng.normal(size=sim.w.shape) * 1e7
        m = sim.model
        ke = 0.5 * m.mass * (sim.v**2).sum() + 0.5 * m.moment_of_inertia * (sim.w**2).sum()
        assert Compress(targets=(0.1,))._kinetic_ratio(sim) == pytest.approx(
            ke / sim.n / m.contact_breaking_energy(), rel=1e-12)
        led = sim.energies()
        assert sim.kinetic_energies() == {k: led[k] for k in ("kinetic_translational", "kinetic_rotational")}
    finally:
        sim.v[:], sim.w[:] = v0, w0
    none = SimpleNamespace(model=SimpleNamespace(contact_breaking_energy=lambda: None))
    assert Compress(targets=(0.1,))._kinetic_ratio(none) is None


def test_ice_compression_is_static_by_the_kinetic_bound(capped):
    """The default ice compression keeps the kinetic energy per monomer of the spanning network far below
    a contact's breaking energy (measured 0.02-0.04 at N = 1024) and says nothing."""
    assert Compress.STATIC_KINETIC_RATIO == 1.0
    sim, stage, caught = capped
    assert sim.model.contact_breaking_energy() == pytest.approx(1.5425853 * sim.model.constants.critical_force
                                                                * sim.model.constants.delta_c, rel=1e-12)
    assert 0 < stage.max_kinetic_ratio_spanning < Compress.STATIC_KINETIC_RATIO
    assert not any("kinetic energy" in str(w.message) for w in caught)


def test_silicate_compression_is_not_static_and_says_so():
    """Silicate (r0 = 0.6 um) under the same caps: c_s,eff's energy scale E_roll is 183 F_c delta_c, so the
    admitted kinetic energy breaks contacts (docs/results.md, Fig. 11); the stage records it and warns."""
    sim, stage, caught = _compress(phi_init=0.2, material="silicate", radius=0.6e-6)
    assert stage.max_kinetic_ratio_spanning > Compress.STATIC_KINETIC_RATIO
    assert any("kinetic energy per monomer" in str(w.message) for w in caught)
    other = Compress(targets=stage.targets)
    other.load_state_dict(stage.state_dict())
    assert other.max_kinetic_ratio_spanning == stage.max_kinetic_ratio_spanning
