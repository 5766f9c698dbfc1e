"""Issue 12: a scene compiles only the effects it needs, says which, and leaving out an effect that
contributes nothing changes nothing, bitwise."""

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger

ALL = ("normal", "damping", "sliding", "rolling", "twisting")


def _scene(model, effects, steps=3000):
    r0 = model.radius
    rng = np.random.default_rng(5)
    # a short chain hit obliquely by a fourth monomer, with spins: every effect acts
    x = np.array([[0, 0, 0], [2 * r0, 0, 0], [4 * r0, 0, 0], [2 * r0, 2.3 * r0, 0.4 * r0]], float)
    v = np.zeros((4, 3))
    v[3] = (0.1, -1.0, 0.0)
    w = rng.normal(0, 1e6, (4, 3))
    sim = gf.Simulation(x, velocities=v, spins=w, model=model, effects=effects, contacts=[(0, 1), (1, 2)],
                        observers=[EnergyLedger(every=500)])
    sim.run(steps)
    return sim


def test_null_damping_left_out_changes_nothing():
    """k_n = 0: compiling the damping term (which then adds 0 c rate) or leaving it out gives bitwise the
    same trajectory."""
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.0)
    a = _scene(model, ALL)
    b = _scene(model, tuple(e for e in ALL if e != "damping"))
    for name in ("x", "v", "w"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.energies()["dissipated_damping"] == 0.0


def test_damping_does_change_the_trajectory():
    """The control: with k_n > 0 the same comparison differs, so the test above can fail."""
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.1)
    a = _scene(model, ALL)
    b = _scene(model, tuple(e for e in ALL if e != "damping"))
    assert not np.array_equal(a.x, b.x)


def test_scene_chooses_and_describes_its_effects():
    r0 = 1e-7
    x = [[0, 0, 0], [2.1 * r0, 0, 0]]
    sim = gf.Simulation(x, model=gf.JKRDominikTielens(material="ice", damping_coefficient=0.0))
    d = sim.describe()
    assert "damping" not in sim.effects and d["effects_left_out"] == ["damping"]
    assert d["effects"] == sorted(set(ALL) - {"damping"})
    assert d["channels"] == []
    sim = gf.Simulation(x, model=gf.JKRDominikTielens(material="ice"), observers=[EnergyLedger(every=10)])
    assert set(sim.effects) == set(ALL) and sim.describe()["channels"] == ["ledger"]
    # an explicit choice wins, and an unknown effect is refused by name
    sim = gf.Simulation(x, model=gf.JKRDominikTielens(material="ice", damping_coefficient=0.0), effects=ALL)
    assert "damping" in sim.effects
    with pytest.raises(ValueError, match="adhesion"):
        gf.Simulation(x, effects=("normal", "adhesion"))
