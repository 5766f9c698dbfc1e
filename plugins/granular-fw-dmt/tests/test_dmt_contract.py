"""granular-fw-dmt through the granular_fw ContactModel contract suite, plus DMT-specific checks."""

import math

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.testing.contracts import ContactModelContract
from granular_fw_dmt import DMTMindlin


class TestDMTMindlinContract(ContactModelContract):
    velocity_scale = 1.0
    bad_parameters = (
        (dict(damping_ratio=-1.0), "damping_ratio"),
        (dict(friction_coefficient=-0.2), "friction_coefficient"),
        (dict(friction_coefficient=float("inf")), "friction_coefficient"),
    )

    @pytest.fixture
    def model(self):
        return DMTMindlin(material="ice")

    @pytest.fixture
    def model_variant(self):
        return DMTMindlin(material=gf.material("ice", surface_energy=0.05), damping_ratio=0.2,
                          friction_coefficient=0.6)


def test_registered_through_entry_point():
    import importlib.metadata as md

    names = {ep.name: ep.value for ep in md.entry_points(group="granular_fw.contact_models")}
    if "dmt_mindlin" not in names:
        pytest.skip("granular-fw-dmt is not pip-installed (entry point missing)")
    assert names["dmt_mindlin"] == "granular_fw_dmt.model:DMTMindlin"
    gf.refresh()
    assert gf.get_class("contact_models", "dmt_mindlin") is DMTMindlin
    assert gf.available("contact_models")["dmt_mindlin"] == "granular-fw-dmt"


def test_composed_from_parts():
    from granular_fw.contact.parts import ViscousDamping
    from granular_fw_dmt.model import DMTNormal, MindlinCoulomb

    assert DMTMindlin.parts() == dict(normal=DMTNormal, damping=ViscousDamping, tangential=MindlinCoulomb)
    assert DMTMindlin.effects == ("normal", "damping", "tangential")
    assert DMTMindlin.history_fields == ("spring_x", "spring_y", "spring_z", "previous_overlap", "previous_rate")
    assert DMTMindlin.dissipation_channels == ("normal", "damping", "tangential")
    assert DMTMindlin.stored_channels == ("normal", "tangential")
    m = DMTMindlin(damping_ratio=0.1, friction_coefficient=0.4)
    assert m.params().k_tan == m.tangential_stiffness and m.params().mu == 0.4
    assert m.max_stable_dt() == 1.0 / max(math.sqrt(7 * m.tangential_stiffness / m.mass),
                                          math.sqrt(4 * m.normal_stiffness / m.mass))


def test_dmt_constants():
    m = DMTMindlin(material="ice")
    c = m.constants
    R = c.reduced_radius
    assert m.adhesion_force == pytest.approx(4 * math.pi * 0.1 * R)  # 2 pi w R, w = 2 gamma
    assert m.adhesion_force == pytest.approx(4 / 3 * c.critical_force)  # vs JKR 3 pi gamma R
    d = m.equilibrium_overlap
    assert 4 / 3 * c.reduced_youngs_modulus * math.sqrt(R) * d**1.5 == pytest.approx(m.adhesion_force)
    assert m.interaction_range() == pytest.approx(2 * c.r0 + d)


def test_force_is_energy_gradient_and_continuous_energy():
    m = DMTMindlin(material="ice")
    p = m.params()
    d_eq = m.equilibrium_overlap
    for delta in np.linspace(-0.9, 5, 23) * d_eq:
        h = 1e-6 * d_eq
        grad = (m.normal_energy(p, delta + h) - m.normal_energy(p, delta - h)) / (2 * h)
        assert grad == pytest.approx(m.normal_force(p, delta), rel=1e-6, abs=1e-12 * m.adhesion_force)
    assert m.normal_energy(p, 0.0) == 0.0  # no snap-in or snap-off loss in the continuum limit
    assert m.normal_force(p, d_eq) == pytest.approx(0.0, abs=1e-12 * m.adhesion_force)


def test_relaxed_pair_sits_at_equilibrium_overlap():
    m = DMTMindlin(material="ice", damping_ratio=0.5)
    r0 = m.radius
    sim = gf.Simulation([[0, 0, 0], [2 * r0, 0, 0]], model=m, contacts=[(0, 1)])
    sim.run(6000)
    delta = 2 * r0 - np.linalg.norm(sim.x[1] - sim.x[0])
    assert delta == pytest.approx(m.equilibrium_overlap, rel=1e-4)


def test_coulomb_limit_and_sliding_dissipation():
    """Two monomers at equilibrium spinning the same way (their surfaces slip at ~20 m/s): the
    tangential force sits on the Coulomb limit mu F_H, and sliding books energy."""
    from granular_fw.observe.ledger import EnergyLedger

    m = DMTMindlin(material="ice", damping_ratio=0.5, friction_coefficient=0.2)
    r0 = m.radius
    d = 2 * r0 - m.equilibrium_overlap
    led = EnergyLedger(every=10)
    sim = gf.Simulation([[0, 0, 0], [d, 0, 0]], spins=[[0, 0, 1e8], [0, 0, 1e8]], model=m,
                        contacts=[(0, 1)], observers=[led])
    p = m.params()
    ratios = []
    for _ in range(5):
        sim.run(10)
        dx = sim.x[0] - sim.x[1]
        n = dx / np.linalg.norm(dx)
        f = sim.fc[sim.touching != 0][0]
        ft = f - np.dot(f, n) * n
        load = m.hertz_load(p, 2 * r0 - np.linalg.norm(dx))
        ratios.append(np.linalg.norm(ft) / (m.friction_coefficient * load))
    assert max(ratios) <= 1 + 1e-9
    assert min(ratios) >= 1 - 1e-9  # sliding all the time
    a = led.as_arrays()
    assert a["dissipated_tangential"][-1] > 0
    assert np.all(np.diff(a["dissipated_tangential"]) > 0)
    assert led.closure_error() < 5e-3
