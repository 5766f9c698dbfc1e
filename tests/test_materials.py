"""model_spec H1-H3: derived constants, the t_c identity, the time step."""

import math
import subprocess
import sys

import pytest

import granular_fw as gf
from granular_fw.materials import derived, material

# model_spec A.3, computed independently there (derived_numbers.py)
ICE = dict(reduced_radius=5.000e-8, mass=4.1888e-18, moment_of_inertia=1.6755e-32, reduced_youngs_modulus=3.7333e9,
           shear_modulus=2.800e9, reduced_shear_modulus=8.000e8, a0=1.2371e-8, delta0=1.0203e-9, delta_c=8.4225e-10,
           critical_force=4.7124e-8, collision_time=1.9365e-10, k_slide=79.18, k_roll=3.7699, k_twist=1.4137e-14,
           xi_slide_crit=4.307e-10, phi_twist_crit=0.019894, rolling_energy=4.737e-16, rolling_energy_w07=2.369e-16,
           breaking_energy=6.123e-17)
SILICATE = dict(reduced_radius=3.000e-7, mass=2.3977e-15, moment_of_inertia=3.4526e-28, reduced_youngs_modulus=2.7804e10,
                shear_modulus=2.3077e10, reduced_shear_modulus=6.3052e9, a0=1.2233e-8, delta0=1.6627e-10,
                delta_c=1.3725e-10, critical_force=5.6549e-8, collision_time=1.7073e-9, k_slide=617.0,
                k_roll=0.75398, k_twist=1.1264e-13, xi_slide_crit=4.454e-10, phi_twist_crit=0.019894,
                rolling_energy=1.421e-15, rolling_energy_w07=7.106e-16, breaking_energy=1.197e-17)


@pytest.mark.parametrize("name,table", [("ice", ICE), ("silicate", SILICATE)])
def test_h1_derived_constants(name, table):
    d = derived(material(name)).as_dict()
    for key, ref in table.items():
        # model_spec H1: 1e-4 relative (the table's 4-5 significant figures)
        assert d[key] == pytest.approx(ref, rel=1e-4), key


def test_h1_against_paper():
    d = derived(material("ice"))
    # T19 quotes F_c ~ 4.7e-8 N, E_roll ~ 4.7e-16 J, c_s coefficient 2.2e3 cm/s (2 significant figures)
    assert round(d.critical_force, 9) == pytest.approx(4.7e-8)
    assert float(f"{d.rolling_energy:.2g}") == pytest.approx(4.7e-16)
    assert float(f"{d.sound_speed_coefficient * 100:.2g}") == pytest.approx(2.2e3)


def test_k_twist_alternatives():
    base = derived(material("ice"), "half").k_twist
    assert derived(material("ice"), "full").k_twist == pytest.approx(2 * base)
    assert derived(material("ice"), "reduced").k_twist == pytest.approx(8.078e-15, rel=1e-3)


@pytest.mark.parametrize("name", ["ice", "silicate"])
def test_h2_tc_identity(name):
    d = derived(material(name))
    alt = math.sqrt(d.mass * d.delta_c / (2 * d.critical_force))
    assert d.collision_time == pytest.approx(alt, rel=2e-3)


def test_h3_time_step(ice):
    dt = ice.default_dt()
    assert dt == pytest.approx(1.94e-11, rel=3e-3)
    assert dt == pytest.approx(1.9e-11, rel=0.03)  # T19 section 2.5
    # T19's "0.7 t_c" would be unstable: refused with the bound in the message
    with pytest.raises(ValueError, match=r"stable range"):
        gf.Simulation([[0, 0, 0]], model=ice, dt=0.7 * ice.constants.collision_time)
    assert ice.max_stable_dt() < 0.7 * ice.constants.collision_time


@pytest.mark.parametrize("field,value,msg", [
    ("radius", 0.0, "radius"), ("radius", -1e-7, "radius"), ("poisson_ratio", 0.5, "poisson_ratio"),
    ("poisson_ratio", -1.0, "poisson_ratio"), ("density", float("nan"), "density"),
    ("youngs_modulus", 0, "youngs_modulus"), ("surface_energy", -0.1, "surface_energy"),
    ("critical_rolling_displacement", 0.0, "critical_rolling_displacement"),
])
def test_bad_material_refused(field, value, msg):
    with pytest.raises(ValueError, match=msg):
        material("ice", **{field: value})


def test_unknown_preset_and_field():
    with pytest.raises(ValueError, match="ice"):
        material("granite")
    with pytest.raises(TypeError, match="allowed"):
        material("ice").evolve(colour=3)


def test_override_keeps_other_fields():
    m = material("ice", radius=0.3e-6)
    assert m.radius == 0.3e-6 and m.surface_energy == 0.1
    assert derived(m).collision_time == pytest.approx(6.977e-10, rel=1e-3)  # model_spec A.3 scaling
    assert derived(material("ice", surface_energy=0.05)).collision_time == pytest.approx(2.174e-10, rel=1e-3)


def test_material_cli():
    out = subprocess.run([sys.executable, "-m", "granular_fw.cli", "material", "ice"], capture_output=True, text=True,
                         check=True).stdout
    for key in ("a0", "delta0", "delta_c", "critical_force", "collision_time", "k_slide", "k_roll", "k_twist",
                "rolling_energy", "sound_speed_coefficient", "dyn", "erg"):
        assert key in out
    assert "4.71239e-08 N" in out and "4.71239e-03 dyn" in out


def test_rolling_over_breaking_scale_is_4_pi_xi_over_r0():
    """docs/tensile.md "Two stress scales": E_roll / (F_c r0) = 6 pi^2 gamma r0 xi / (3 pi gamma (r0/2) r0)
    = 4 pi xi_crit / r0, for any material, radius and xi_crit (E_roll as the model defines it, T19 Eq. 1
    with r0; F_c = 3 pi gamma R)."""
    import math

    from granular_fw.materials import derived, material

    for name, r0, xi in (("ice", 1e-7, 8e-10), ("ice", 9e-7, 8e-10), ("silicate", 6e-7, 2e-9), ("ice", 1e-7, 32e-10)):
        c = derived(material(name, radius=r0, critical_rolling_displacement=xi))
        assert c.rolling_energy / (c.critical_force * r0) == pytest.approx(4 * math.pi * xi / r0, rel=1e-12)
