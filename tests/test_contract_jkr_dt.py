"""jkr_dt through the ContactModel contract suite (granular_fw.testing.contracts)."""

import pytest

import granular_fw as gf
from granular_fw.testing.contracts import ContactModelContract


class TestJKRDTContract(ContactModelContract):
    velocity_scale = 1.0  # ice: sticking below ~ a few m/s; 20 m/s pulls a fresh contact apart
    bad_parameters = (
        (dict(damping_coefficient=-0.1), "damping_coefficient"),
        (dict(damping_coefficient=float("inf")), "damping_coefficient"),
        (dict(twist_shear="double"), "twist_shear"),
    )

    @pytest.fixture
    def model(self):
        return gf.JKRDominikTielens(material="ice")

    @pytest.fixture
    def model_variant(self):
        return gf.JKRDominikTielens(material=gf.material("ice", surface_energy=0.2), damping_coefficient=0.05)
