"""Issue 24 item 4: the protocol's scales (t_c, dt, c_s,eff, E_break, predictions) of a law come from its own
parts, and the defaults that follow from them (v_b, the compression's face cap) stay inside the run's own
checks for every material, radius and phi_init."""

import math
import warnings

import attrs
import numpy as np
import pytest
from numba import njit

import granular_fw as gf
from granular_fw.contact import scales
from granular_fw.contact._vec import add, cross, dot, scale
from granular_fw.contact.base import MissingScaleError
from granular_fw.contact.compose import ComposedContactModel, NormalPart, compose
from granular_fw.contact.parts import DTRolling, DTSliding, DTTwisting, Eq5Damping, JKRNormal, ViscousDamping
from granular_fw.protocol.config import DEFAULT_BREAKING_RATIO, DEFAULT_SOUND_RATIO
from granular_fw.protocol.stages import Compress, Stretch
from granular_fw.protocol.tensile import TensileConfig
from granular_fw.registry import register

JKR = gf.JKRDominikTielens


# ------------------------------------------------------------------ the measurements against closed forms
def test_measured_scales_of_jkr_dt_are_t19s():
    """Measured on JKR-DT's own roles: E_roll = T19 Eq. 1, E_break = 1.5426 F_c delta_c (W07), F_pull = F_c."""
    for mat in ("ice", "silicate"):
        m = JKR(material=mat)
        c = m.constants
        assert ComposedContactModel.rolling_barrier_energy(m) == pytest.approx(
            6 * math.pi**2 * m.material.surface_energy * c.r0 * c.xi_roll_crit, rel=1e-12, abs=0)
        e, f = scales.pull_off(m)
        assert e == pytest.approx(1.5425853 * c.critical_force * c.delta_c, rel=1e-5, abs=0)  # trapezoid, sqrt at the break
        assert f == pytest.approx(c.critical_force, rel=1e-7, abs=0)
        # and the generic t_c, sqrt((m0/2) / k_eq), is Eq. 6 with 0.9536 for its 0.95
        assert ComposedContactModel.collision_time(m) / m.collision_time() == pytest.approx(0.95364 / 0.95, rel=1e-5, abs=0)


# ------------------------------------------------------------------ a Hertz law composed from parts
dmt = pytest.importorskip("granular_fw_dmt")
from granular_fw_dmt.model import DMTNormal, MindlinCoulomb  # noqa: E402

HertzDT = compose(DMTNormal, ViscousDamping, MindlinCoulomb, DTRolling, DTTwisting, name="hertz_dt_test")


def test_hertz_law_from_parts_derives_its_own_tc_and_dt():
    """Hertz + DMT adhesion composed with DT rolling: t_c = sqrt((m0/2) / k_eq), k_eq = 2 E* a_eq, written out
    here (before issue 24 it silently took the material's JKR t_c and 0.1 of it as dt)."""
    m = HertzDT(material="ice")
    mat = m.material
    R = mat.radius / 2
    e_star = mat.youngs_modulus / (2 * (1 - mat.poisson_ratio**2))
    a_eq = (3 * math.pi * mat.surface_energy * R**2 / e_star) ** (1 / 3)
    mass = 4 / 3 * math.pi * mat.radius**3 * mat.density
    tc = math.sqrt(0.5 * mass / (2 * e_star * a_eq))
    assert m.collision_time() == pytest.approx(tc, rel=1e-12, abs=0)
    assert m.default_dt() == pytest.approx(0.1 * tc, rel=1e-12, abs=0)
    assert abs(m.collision_time() / m.constants.collision_time - 1) > 0.05  # not the JKR t_c (0.93 of it)
    assert m.default_dt() < m.max_stable_dt()
    # its breaking energy, measured along its normal part, is DMT's (8/5) F_a delta_eq; its c_s,eff the DT rolling's
    f_a = 4 * math.pi * mat.surface_energy * R
    d_eq = a_eq**2 / R
    assert m.contact_breaking_energy() == pytest.approx(1.6 * f_a * d_eq, rel=1e-6, abs=0)
    assert m.breaking_speed() == pytest.approx(math.sqrt(2 * 1.6 * f_a * d_eq / mass), rel=1e-6, abs=0)
    assert m.network_sound_speed(0.1) == pytest.approx(JKR(material="ice").network_sound_speed(0.1), rel=1e-12, abs=0)
    # the DMT plugin's closed form is the same measurement
    p = dmt.DMTMindlin(material="ice")
    assert p.contact_breaking_energy() == pytest.approx(scales.pull_off(p)[0], rel=1e-6, abs=0)
    assert p.collision_time() == pytest.approx(ComposedContactModel.collision_time(p), rel=1e-14, abs=0)


def test_a_normal_part_without_stiffness_names_the_method():
    class Unknown(NormalPart):
        history = ()
        names = {"detaches": "u_detaches"}
        normal_force = staticmethod(njit(lambda p, delta: 0.0))
        normal_energy = staticmethod(njit(lambda p, delta: 0.0))
        u_detaches = staticmethod(njit(lambda p, delta: delta < 0.0))

        @classmethod
        def interaction_range(cls, model):
            return 2.0 * model.radius

    law = compose(Unknown, name="unknown_test")(material="ice")
    with pytest.raises(MissingScaleError, match=r"Unknown\.stiffness\(model\)"):
        law.collision_time()
    with pytest.raises(ValueError, match="stiffness"):  # a ValueError: the CLI reports it, no traceback
        law.default_dt()
    with pytest.raises(MissingScaleError, match=r"network_sound_speed\(phi\)"):
        law.network_sound_speed(0.1)  # no rolling part
    assert law.contact_breaking_energy() is None and law.breaking_speed() is None  # no attraction


# ------------------------------------------------------------------ a JKR subclass with 10x softer rolling
class SoftRolling(DTRolling):
    """DT rolling with k_r / 10."""

    @classmethod
    def param_values(cls, model):
        return {**DTRolling.param_values(model), "k_r": 0.1 * model.constants.k_roll}


@attrs.frozen(kw_only=True)
class SoftRollJKR(JKR):
    name = "soft_roll_part_test"
    rolling = SoftRolling


@njit
def _soft_torque(p, ni, nj):
    return scale(-0.1 * p.k_r * p.reduced_radius**2, cross(ni, nj))


@njit
def _soft_energy(p, ni, nj):
    s = add(ni, nj)
    return 0.05 * p.k_r * p.reduced_radius**2 * dot(s, s)


@attrs.frozen(kw_only=True)
class SoftTorqueJKR(JKR):
    """The other way to soften it: the rolling_torque role (and its energy) overridden on the law."""

    name = "soft_roll_role_test"
    rolling_torque = staticmethod(_soft_torque)
    rolling_energy = staticmethod(_soft_energy)


register("contact_models", "soft_roll_part_test", SoftRollJKR, clobber=True)
register("contact_models", "soft_roll_role_test", SoftTorqueJKR, clobber=True)


@pytest.mark.parametrize("cls", [SoftRollJKR, SoftTorqueJKR])
def test_softer_rolling_gets_its_own_sound_speed_and_v_b(cls):
    parent, soft = JKR(material="ice"), cls(material="ice")
    assert not cls.shipped("rolling") and cls.shipped("normal") and JKR.shipped("rolling")
    assert soft.rolling_barrier_energy() == pytest.approx(0.1 * parent.rolling_barrier_energy(), rel=1e-12, abs=0)
    for phi in (0.1, 0.3):
        assert soft.network_sound_speed(phi) == pytest.approx(parent.network_sound_speed(phi) / math.sqrt(10), rel=1e-12, abs=0)
        assert soft.compressive_strength_prediction(phi) == pytest.approx(
            0.1 * parent.compressive_strength_prediction(phi), rel=1e-12, abs=0)
        assert soft.tensile_strength_prediction(phi) == parent.tensile_strength_prediction(phi)  # F_c unchanged
    # the normal part is T19's: t_c, dt, E_break are the closed forms, bitwise
    assert (soft.collision_time(), soft.default_dt(), soft.contact_breaking_energy()) == (
        parent.collision_time(), parent.default_dt(), parent.contact_breaking_energy())
    # the default v_b scales with its own c_s,eff: 0.2 of it, not 0.2 sqrt(10) = 0.63 (and no warning)
    cfg, ref = TensileConfig(contact_model=cls.name), TensileConfig()
    assert cfg.resolved_boundary_speed() == pytest.approx(ref.resolved_boundary_speed() / math.sqrt(10), rel=1e-12, abs=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cfg.check() == pytest.approx(DEFAULT_SOUND_RATIO, rel=1e-12, abs=0)
    # the parent's v_b on the soft law is 0.63 c_s,eff: not quasi-static, and it says so
    with pytest.warns(UserWarning, match="not quasi-static"):
        assert TensileConfig(contact_model=cls.name, boundary_speed=ref.resolved_boundary_speed()).check() == \
            pytest.approx(0.2 * math.sqrt(10), rel=1e-12, abs=0)


def test_quasi_static_needs_both_checks():
    st = Stretch(boundary_speed=1.0)
    st.speed_ratio, st.breaking_speed_ratio = 0.2, math.nan
    assert st.quasi_static  # no breaking energy: only c_s,eff
    st.breaking_speed_ratio = 0.4
    assert st.quasi_static
    st.breaking_speed_ratio = 0.6  # the run warns above 0.5 v_break
    assert not st.quasi_static
    st.speed_ratio, st.breaking_speed_ratio = 0.31, 0.1
    assert not st.quasi_static


# ------------------------------------------------------------------ a plugin law without network_sound_speed
@attrs.frozen(kw_only=True)
class NoSoundLaw(gf.ContactModel):
    name = "no_sound_test"
    material: object = attrs.field(default="ice", converter=lambda v: gf.material(v) if isinstance(v, str) else v)

    @property
    def radius(self):
        return self.material.radius

    @property
    def mass(self):
        return 4 / 3 * math.pi * self.radius**3 * self.material.density

    def interaction_range(self):
        return 2.0 * self.radius

    def default_dt(self):
        return 1e-11

    def max_stable_dt(self):
        return 1e-10

    def param_values(self):
        return {"r0": self.radius}

    def build_pair_kernel(self, effects, ledger=True):
        raise AssertionError("the run must stop before it builds a kernel")

    def build_energy_kernel(self, effects):
        raise AssertionError("the run must stop before it builds a kernel")


register("contact_models", "no_sound_test", NoSoundLaw, clobber=True)


def test_plugin_law_without_sound_speed_gets_a_clear_error(tmp_path, capsys):
    from granular_fw.cli import main

    with pytest.raises(MissingScaleError, match=r"NoSoundLaw gives no network_sound_speed\(phi\)"):
        TensileConfig(contact_model="no_sound_test").check()
    assert NoSoundLaw().collision_time() == pytest.approx(1e-10, rel=1e-15, abs=0)  # 10 default_dt, the base's rule
    rc = main(["tensile", "--model", "no_sound_test", "--n", "32", "--out", str(tmp_path / "x.h5")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "network_sound_speed(phi)" in err and "Write network_sound_speed" in err
    assert "internal error" not in err and "Traceback" not in err


# ------------------------------------------------------------------ the defaults stay inside the run's checks
CASES = [(mat, r0, phi) for mat, r0 in (("ice", 0.1e-6), ("ice", 0.9e-6), ("silicate", 0.1e-6), ("silicate", 0.6e-6))
         for phi in (0.1, 0.2, 0.3, 0.4, 0.5)]


@pytest.mark.parametrize("mat,r0,phi", CASES)
def test_default_speeds_satisfy_the_runs_own_checks(mat, r0, phi):
    """v_b = min(0.2 c_s,eff, 0.3 v_break): below 0.3 c_s,eff (check_boundary_speed) and 0.5 v_break
    (Stretch.BREAKING_SPEED_RATIO), no warning. The compression face once spanning: below 0.3 c_s,eff (the
    face check) and 0.25 v_break, where the affine kinetic energy per monomer, m0 v_f^2 / 2, is 1/16 E_break
    (the kinetic check fires at 1; the throttle only lowers the face further)."""
    cfg = TensileConfig(material=mat, radius=r0, phi_init=phi)
    m = cfg.model()
    cs, vb = m.network_sound_speed(phi), m.breaking_speed()
    v = cfg.resolved_boundary_speed()
    assert v == pytest.approx(min(DEFAULT_SOUND_RATIO * cs, DEFAULT_BREAKING_RATIO * vb), rel=1e-15, abs=0)
    assert v <= 0.3 * cs and v <= Stretch.BREAKING_SPEED_RATIO * vb
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cfg.check()
    edge = cfg.box_edge()
    beta = Compress.cap(cfg.max_speed_ratio, cfg.spanning_speed_ratio, True)
    cap = Compress.breaking_face_cap(m, cfg.compression_breaking_ratio)  # at throttle 1, its largest
    for p in np.linspace(0.02, phi, 7):
        L = edge * (phi / p) ** (1 / 3)
        face = 0.5 * L * Compress.strain_rate_law(m, p, L, cfg.compression_rate, beta, cap)
        assert face <= 0.3 * m.network_sound_speed(p) * (1 + 1e-12)
        assert face <= 0.25 * vb * (1 + 1e-12)
        assert 0.5 * m.mass * face**2 <= m.contact_breaking_energy() / 16 * (1 + 1e-9)


def test_fiducial_ice_defaults_unchanged():
    """At the fiducial point the new rules do not bind: v_b is 0.2 c_s,eff bitwise and the compression's rate
    law is the same float at every phi up to phi_init (the trajectory of the main job is unchanged)."""
    cfg = TensileConfig()
    m = cfg.model()
    assert cfg.resolved_boundary_speed() == 0.2 * float(m.network_sound_speed(0.1))
    assert cfg.boundary_speed_rule()[1] == "sound speed"
    cap = Compress.breaking_face_cap(m, cfg.compression_breaking_ratio)
    for p in np.geomspace(0.005, 0.1, 40):
        L = cfg.box_edge() * (0.1 / p) ** (1 / 3)
        for spans in (False, True):
            beta = Compress.cap(cfg.max_speed_ratio, cfg.spanning_speed_ratio, spans)
            assert Compress.strain_rate_law(m, p, L, cfg.compression_rate, beta, cap) == \
                Compress.strain_rate_law(m, p, L, cfg.compression_rate, beta)
    # ... where ice reaches 0.25 v_break: phi = 0.25 v_break / (0.3 x 21.77 m/s) = 0.207
    vb = m.breaking_speed()
    assert 0.25 * vb / (0.3 * m.network_sound_speed(1.0)) == pytest.approx(0.207, abs=1e-3)


def test_the_throttle_steers_by_the_kinetic_energy():
    """x 0.8 per update above KINETIC_TARGET, / 0.95 below half of it, held in [THROTTLE_MIN, 1]; off without
    kappa; carried by the stage's state (a resumed run steers from where it was)."""
    st = Compress(targets=0.1, breaking_speed_ratio=0.25)
    st.steer(0.2)  # in the dead band: unchanged
    assert st.throttle == 1.0
    for _ in range(3):
        st.steer(2.0)
    assert st.throttle == pytest.approx(0.8**3, rel=1e-15, abs=0) and st.min_throttle == st.throttle
    st.steer(0.1)
    assert st.throttle == pytest.approx(0.8**3 / 0.95, rel=1e-15, abs=0)
    for _ in range(200):
        st.steer(5.0)
    assert st.throttle == Compress.THROTTLE_MIN
    for _ in range(500):
        st.steer(0.0)
    assert st.throttle == 1.0 and st.min_throttle == Compress.THROTTLE_MIN
    st.steer(2.0)
    again = Compress(targets=0.1, breaking_speed_ratio=0.25)
    again.load_state_dict(st.state_dict())
    assert (again.throttle, again.min_throttle) == (st.throttle, st.min_throttle)
    off = Compress(targets=0.1)
    off.steer(9.0)
    assert off.throttle == 1.0


def test_dense_silicate_runs_static_with_no_warning(tmp_path):
    """The acceptance item at N = 64: silicate (r0 = 0.1 um, T19 Table 1 otherwise) at phi_init = 0.4 with every
    default: no warning from any check, the kinetic energy per monomer below E_break, quasi-static."""
    from granular_fw.protocol.pipeline import run_tensile

    import h5py

    cfg = TensileConfig(material="silicate", n=64, phi_init=0.4, seed=2)
    with warnings.catch_warnings(record=True) as seen:
        res = run_tensile(cfg, out=str(tmp_path / "s.h5md"), plots=False)
    assert not [w for w in seen if issubclass(w.category, UserWarning)], [str(w.message) for w in seen]
    assert res["quasi_static"] is True
    assert res["boundary_speed_over_breaking_speed"] == pytest.approx(DEFAULT_BREAKING_RATIO, rel=1e-12, abs=0)
    assert 0 < res["compression_max_kinetic_over_breaking_spanning"] < Compress.STATIC_KINETIC_RATIO
    assert res["compression_min_throttle"] < 1.0  # the kinetic energy did steer the face here
    assert math.isfinite(res["tensile_strength_Pa"]) and res["tensile_strength_Pa"] > 0
    # killed late in the compression, with the throttle engaged, and resumed: the same run bitwise
    comp = res["steps"] - res["stretch_steps"] - res["relax_steps"]
    out = str(tmp_path / "r.h5md")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cut = run_tensile(cfg, out=out, plots=False, checkpoint_every=1000, max_steps=int(0.9 * comp))
        assert "interrupted_at_step" in cut
        with h5py.File(out + ".ckpt") as h:
            import json

            assert json.loads(h["extra"].attrs["stages"])[0]["throttle"] < 1.0
        again = run_tensile(cfg, out=out, plots=False, checkpoint_every=1000)
    assert (again["tensile_strength_Pa"], again["steps"], again["compression_min_throttle"]) == (
        res["tensile_strength_Pa"], res["steps"], res["compression_min_throttle"])
