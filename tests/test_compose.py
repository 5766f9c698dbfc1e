"""Contact laws composed from parts (granular_fw.contact.compose): what the composer derives from the
parts, the combinations it refuses, sub-kernel overrides, the size rules, and the two shipped examples
(a new part, examples/parts/linear_sticky.py; a law from existing parts, examples/jkr_coulomb_law.py)
through the ContactModelContract suite."""

import importlib.util
import pathlib
import sys

import attrs
import numpy as np
import pytest
from numba import njit

import granular_fw as gf
from granular_fw.contact.compose import (ComposedContactModel, RollingPart, TangentialPart, TwistingPart, compose)
from granular_fw.contact.parts import DTRolling, DTSliding, DTTwisting, Eq5Damping, JKRNormal
from granular_fw.testing.contracts import ContactModelContract

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_example(rel):
    """Import an example file as a module, once per process (a second import would be a new class)."""
    name = "example_" + pathlib.Path(rel).stem
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / rel)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


sticky = load_example("examples/parts/linear_sticky.py")
StickyDT = compose(sticky.LinearSticky, Eq5Damping, DTSliding, DTRolling, DTTwisting, name="sticky_dt")
coulomb = load_example("examples/jkr_coulomb_law.py") if importlib.util.find_spec("granular_fw_dmt") else None


def non_blank(path):
    return sum(1 for line in pathlib.Path(path).read_text().splitlines() if line.strip())


# ---------------------------------------------------------------- declarations
def test_jkr_dt_declarations_come_from_its_parts():
    J = gf.JKRDominikTielens
    assert J.parts() == dict(normal=JKRNormal, damping=Eq5Damping, tangential=DTSliding, rolling=DTRolling,
                             twisting=DTTwisting)
    assert J.effects == ("normal", "damping", "sliding", "rolling", "twisting")
    assert J.history_fields == (
        "pointer_i_x", "pointer_i_y", "pointer_i_z", "pointer_j_x", "pointer_j_y", "pointer_j_z",
        "twist_angle", "previous_overlap", "sqrt_contact_radius_ratio", "previous_overlap_rate")
    assert J.dissipation_channels == ("normal", "damping", "sliding", "rolling", "twisting")
    assert J.stored_channels == ("normal", "sliding", "rolling", "twisting")
    assert [f.name for f in attrs.fields(J) if f.init] == ["material", "damping_coefficient", "twist_shear"]
    m = J(material="ice", damping_coefficient=0.02, twist_shear="full")
    assert m.constants == gf.derived(gf.material("ice"), "full")  # derived_options reach the constants
    assert m.params().damping == 0.02 * m.constants.mass / m.constants.collision_time
    assert "twist_shear='full'" in m.describe() and "tangential=DTSliding" in m.describe()
    assert J.jkr_root is J.kernel("normal", "state") and J.twisting_torque is DTTwisting.twisting_torque


def test_a_new_part_composes_with_the_rest():
    assert StickyDT.history_fields[-3:] == ("twist_angle", "previous_overlap", "previous_overlap_rate")
    assert "sqrt_contact_radius_ratio" not in StickyDT.history_fields  # the part keeps no state
    assert [f.name for f in attrs.fields(StickyDT) if f.init] == [
        "material", "sticky_range", "damping_coefficient", "twist_shear"]
    m = StickyDT(material="ice", sticky_range=0.5)
    assert m.interaction_range() == 2 * m.radius + 0.5 * m.constants.delta_c
    assert compose(sticky.LinearSticky, Eq5Damping, DTSliding, DTRolling, DTTwisting, name="sticky_dt") is StickyDT
    with pytest.raises(ValueError, match="sticky_range"):
        StickyDT(sticky_range=-1.0)


def test_subclass_overrides_one_sub_kernel_and_a_new_slot_resets_them():
    @njit
    def torque(p, ni, nj):
        return (0.0, 0.0, 0.0)

    class Soft(gf.JKRDominikTielens):
        rolling_torque = staticmethod(torque)

    assert Soft.kernel("rolling", "torque") is torque
    assert gf.JKRDominikTielens.kernel("rolling", "torque") is DTRolling.rolling_torque
    assert Soft.kernel("rolling", "yield") is DTRolling.rolling_yield

    @attrs.frozen(kw_only=True)
    class StickyJKR(gf.JKRDominikTielens):
        normal = sticky.LinearSticky

    # the inherited JKR normal_force must not shadow the new part's
    assert StickyJKR.kernel("normal", "force") is sticky.normal_force is StickyJKR.normal_force
    assert StickyJKR.kernel("normal", "state") is not JKRNormal.jkr_root
    assert StickyJKR(sticky_range=0.3).sticky_range == 0.3


# ---------------------------------------------------------------- refused combinations
@njit
def _stub(*args):
    return 0.0


class _Spring(TangentialPart):
    effect = "tangential"
    history = ("s_x", "s_y", "s_z")
    tangential_spring = staticmethod(_stub)
    tangential_energy = staticmethod(_stub)


def test_bad_combinations_are_refused_at_class_creation():
    with pytest.raises(TypeError, match="is not a TangentialPart"):
        compose(JKRNormal, tangential=DTRolling)

    class HistRolling(RollingPart):
        effect = "rolling"
        history = ("h",)

    with pytest.raises(TypeError, match="shared pointers only"):
        compose(JKRNormal, rolling=HistRolling)
    with pytest.raises(TypeError, match="friction_load"):  # a Coulomb-type part needs a load to scale with
        compose(sticky.LinearSticky, tangential=_Spring)
    compose(JKRNormal, tangential=_Spring)  # JKR has one

    class Twist(TwistingPart):
        effect = "twisting"
        history = ("previous_overlap",)

    with pytest.raises(TypeError, match="duplicate history_fields"):
        compose(JKRNormal, twisting=Twist)

    class NoYield(TwistingPart):
        effect = "twisting"
        history = ("phi",)

    with pytest.raises(TypeError, match="'yield' role"):
        compose(JKRNormal, twisting=NoYield)


def test_undecorated_law_with_new_fields_and_parameter_clash():
    class Bare(ComposedContactModel):  # no @attrs.frozen: its parts' fields cannot exist
        normal = JKRNormal
        damping = Eq5Damping

    with pytest.raises(TypeError, match="decorate Bare"):
        Bare(material="ice")

    class Clash(Eq5Damping):
        @classmethod
        def param_values(cls, model):
            return dict(r0=1.0)

    with pytest.raises(ValueError, match="r0"):
        compose(JKRNormal, Clash)().param_values()


# ---------------------------------------------------------------- size
def test_line_counts():
    assert len((ROOT / "examples/parts/linear_sticky.py").read_text().splitlines()) < 60
    assert len((ROOT / "examples/jkr_coulomb_law.py").read_text().splitlines()) < 60
    plugin = ROOT / "plugins/granular-fw-dmt/granular_fw_dmt"
    assert sum(non_blank(f) for f in plugin.glob("*.py")) <= 200
    for f in (ROOT / "granular_fw/contact").rglob("*.py"):
        assert non_blank(f) <= 400, f


# ---------------------------------------------------------------- the examples through the contract
class TestStickyDTContract(ContactModelContract):
    """The new part (examples/parts/linear_sticky.py) with the JKR-DT damping, sliding, rolling, twisting."""

    bad_parameters = ((dict(sticky_range=-0.5), "sticky_range"),
                      (dict(damping_coefficient=-0.1), "damping_coefficient"))
    # the stuck pair rings harmonically about delta = 0 at JKR's stiffest point (no adhesive pre-load to
    # sit in): Verlet's shadow energy is 5.3e-3 of the scale at 0.1 t_c; the dt^2 check still applies
    closure_tolerance = 1e-2

    @pytest.fixture
    def model(self):
        return StickyDT(material="ice")


@pytest.mark.skipif(coulomb is None, reason="granular-fw-dmt is not installed")
class TestJKRCoulombContract(ContactModelContract):
    """The law assembled from existing parts (examples/jkr_coulomb_law.py)."""

    bad_parameters = ((dict(friction_coefficient=-0.2), "friction_coefficient"),)

    @pytest.fixture
    def model(self):
        return coulomb.JKRCoulomb(material="ice")

    def test_example_collision(self, model):
        sim = coulomb.collide(model, steps=1500, speed=3.0)  # fast enough to slide on the Coulomb limit
        e = sim.energies()
        assert e["dissipated_tangential"] > 0 and e["dissipated_normal"] > 0
        assert sim.observers[0].closure_error() < 5e-3
        dx = sim.x[0] - sim.x[1]
        n = dx / np.linalg.norm(dx)
        if len(sim.contacts()):
            f = sim.fc[sim.touching != 0][0]
            p = model.params()
            load = model.jkr_friction_load(p, 0.0, model.jkr_root(p, 2 * model.radius - np.linalg.norm(dx), 1.0))
            assert np.linalg.norm(f - np.dot(f, n) * n) <= (1 + 1e-6) * model.friction_coefficient * load
