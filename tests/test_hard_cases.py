"""Hard cases (issue 12, item 3): the model driven to its edges stays finite with its ledger closed, and
the user is told where the physics or the step leaves the model's validity (granular_fw.checks).

Every case, what happens and which test checks it: docs/hard_cases.md. Every scene here is JKR-DT with all
effects and an EnergyLedger, serial: one compiled variant serves the whole file (docs/performance.md,
LLVM abort with many variants). Tolerances are the measured values with a margin of 1.3-10x; each is
quoted next to its assertion.

Tests marked ``xfail(reason="needs the lead's hook ...")`` check the same refusals end to end through
``Simulation``; they pass once ``Simulation.__init__`` calls ``checks.check_scene``.
"""

from __future__ import annotations

import math
import os
import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import granular_fw as gf
from granular_fw import checks
from granular_fw.checks import ModelValidityWarning, NumericalResolutionWarning
from granular_fw.observe.ledger import EnergyLedger
from granular_fw.testing import strategies as gst

ICE = gf.JKRDominikTielens(material="ice", damping_coefficient=0.01)
SIL = gf.JKRDominikTielens(material="silicate", damping_coefficient=0.01)
MODELS = {"ice": ICE, "silicate": SIL}
HOOK = "needs the lead's hook: checks.check_scene(...) in Simulation.__init__"
# GF_HARD_EXAMPLES=200 for a deeper search (the default keeps the file under a minute)
FEW = settings(max_examples=int(os.environ.get("GF_HARD_EXAMPLES", "6")), deadline=None)

# ledger closure tolerances (EnergyLedger.closure_error: max |E_tot - E_tot(0)| / largest channel), measured
# at dt = 0.1 t_c over ice and silicate, 0.01 v_stick .. 100 m/s (docs/hard_cases.md)
TOL_STICK = 4e-3  # pair sticks: measured <= 2.74e-3 at 0.9 v_stick (Verlet's shadow-energy fluctuation, O(dt^2))
TOL_HEAD_ON = 8e-3  # head-on bounce: measured <= 6.2e-3 (silicate at 100 m/s)
TOL_OBLIQUE = 4e-2  # oblique bounce: measured <= 1.83e-2 at the presets, 2.55e-2 found by hypothesis (r0 = 1 mm,
# gamma = 1, E = 1e8, 1.8 v_stick, b = 0.6). First order in dt: the break of a sheared contact books the springs'
# energy at the new configuration (test_break_of_a_sheared_contact_books_its_last_state, xfail); ~8e-3 once fixed


def energy_unit(model):
    c = model.constants
    return c.critical_force * c.delta_c


def model_like(model, **changes):
    """The same material with other model fields (e.g. damping_coefficient)."""
    kw = dict(material=model.material, damping_coefficient=model.damping_coefficient)
    kw.update(changes)
    return gf.JKRDominikTielens(**kw)


def impact(model, v, b=0.0, dt=None, every=20, steps=None):
    """Two monomers approaching at relative speed v along x, impact parameter b (units of 2 r0), a gap of
    3 steps of approach. Runs 20 t_c + 2000 steps past contact. Returns (sim, ledger)."""
    c = model.constants
    r0 = c.r0
    step = model.default_dt() if dt is None else dt
    gap = max(3.0 * v * step, 1e-3 * c.delta_c)
    d = 2.0 * r0 + gap
    off = b * 2.0 * r0
    x = [[0.0, 0.0, 0.0], [math.sqrt(d * d - off * off), off, 0.0]]
    vel = [[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]]
    led = EnergyLedger(every=every)
    sim = gf.Simulation(x, vel, model=model, observers=[led], dt=dt)
    if steps is None:
        steps = int(round((20.0 * c.collision_time + gap / v) / sim.dt)) + 2000
    sim.run(steps)
    return sim, led


def run_cluster(cluster, model, steps, every=50, dt=None, boundary="open"):
    led = EnergyLedger(every=every)
    sim = gf.Simulation(cluster.positions, cluster.velocities, cluster.spins, model=model, contacts=cluster.contacts,
                        observers=[led], dt=dt, boundary=boundary)
    sim.run(steps)
    return sim, led


def assert_finite(sim):
    assert np.isfinite(sim.x).all() and np.isfinite(sim.v).all() and np.isfinite(sim.w).all()


def tree(model, n, seed, speed=0.0, spin=0.0):
    """A tree aggregate with seeded contacts at the JKR equilibrium 2 r0 - delta0 and Gaussian velocities."""
    c = model.constants
    rng = np.random.default_rng(seed)
    x, bonds = gst.random_tree(n, c.r0, rng, distance=2.0 * c.r0 - c.delta0)
    v = rng.normal(scale=speed, size=x.shape)
    v -= v.mean(axis=0)
    w = rng.normal(scale=spin, size=x.shape)
    return gst.Cluster(x, v, w, bonds, seed)


# ================================================================================== 1. impacts
@pytest.mark.parametrize("name", ["ice", "silicate"])
def test_sticking_velocity_from_the_model_and_by_scan(name):
    """v_stick = sqrt(3.742 F_c delta_c / m0) (checks.sticking_velocity: escape from U_N(0) to U_N(-delta_c)).
    Head-on, k_n = 0, at dt = 0.1 t_c the outcome is not monotonic in a band 0.967-1.03 v_stick (where
    contact and breaking fall within a step decides); the band shrinks with dt (0.987-1.010 at dt/2,
    0.992-1.008 at dt/4). k_n = 0.01 moves the band to 1.07-1.13 v_stick."""
    model = MODELS[name]
    vs = checks.sticking_velocity(model)
    assert vs == pytest.approx({"ice": 5.9545, "silicate": 0.110059}[name], rel=1e-4)

    def sticks(m, f, dt=None):
        return len(impact(m, f * vs, dt=dt)[0].contacts()) == 1

    undamped = model_like(model, damping_coefficient=0.0)
    assert all(sticks(undamped, f) for f in (0.5, 0.9, 0.95, 0.96))
    assert not any(sticks(undamped, f) for f in (1.04, 1.1, 1.5))
    fine = 0.25 * model.default_dt()
    assert sticks(undamped, 0.985, fine) and not sticks(undamped, 1.015, fine)
    assert all(sticks(model, f) for f in (0.9, 1.0, 1.06))
    assert not any(sticks(model, f) for f in (1.14, 1.3))


@pytest.mark.parametrize("b", [0.0, 0.5])
@pytest.mark.parametrize("name", ["ice", "silicate"])
def test_impacts_from_0p01_v_stick_to_100_m_per_s(name, b):
    """Head-on and oblique impacts across four decades of speed: finite, the ledger closed (tolerances by
    regime, module constants), sticking below v_stick and bouncing above it head-on."""
    model = MODELS[name]
    vs = checks.sticking_velocity(model)
    speeds = [f * vs for f in (0.01, 0.1, 0.5, 0.9, 1.2, 2.0)] + [10.0, 30.0, 100.0]
    worst = {}
    for v in speeds:
        sim, led = impact(model, v, b)
        assert_finite(sim)
        stuck = len(sim.contacts()) == 1
        if b == 0.0:
            assert stuck == (v < vs), v  # k_n = 0.01: v_stick = 1.074 of the k_n = 0 value
        tol = TOL_STICK if stuck else (TOL_HEAD_ON if b == 0.0 else TOL_OBLIQUE)
        err = led.closure_error()
        worst[v] = err
        assert err <= tol, (v, err)
        a = led.as_arrays()
        if v * model.default_dt() <= model.constants.delta_c:  # adhesion resolved (checks.ADHESION_STEP_LIMIT)
            for k in a:
                if k.startswith("dissipated_"):
                    assert a[k].min() >= -1e-3 * energy_unit(model), k  # no channel books energy gained
            assert np.ptp(a["total"]) <= 0.2 * energy_unit(model)  # measured <= 0.096 F_c delta_c (ice 30 m/s)


def test_oblique_impact_ledger_converges_with_dt():
    """The worst impact closure (ice, 10 m/s, b = 0.5: 1.83e-2) is a step error: 7.8e-3 at dt/2, 3.9e-3 at
    dt/4, first order (a sticking collision is second order: 8.6e-4 -> 2.2e-4)."""
    errs = [impact(ICE, 10.0, 0.5, dt=f * ICE.default_dt(), every=max(1, int(20 * f)))[1].closure_error()
            for f in (1.0, 0.5)]
    assert errs[1] <= 0.6 * errs[0]  # measured 0.43
    vs = checks.sticking_velocity(ICE)
    errs = [impact(ICE, 0.1 * vs, 0.0, dt=f * ICE.default_dt(), every=max(1, int(20 * f)))[1].closure_error()
            for f in (1.0, 0.5)]
    assert errs[1] <= 0.35 * errs[0]  # O(dt^2): 0.25


class _ContactCount(gf.Observer):
    every = 1

    def __init__(self):
        self.n = {}

    def observe(self, sim):
        self.n[sim.step] = len(sim.contacts())


def _ledger_jumps(model, v, b, dt):
    """The ledger total's jump [F_c delta_c] at the step a contact is made and at the step it breaks, for
    the impact of ``impact`` (every step recorded), and the closure error."""
    c = model.constants
    gap = max(3.0 * v * dt, 1e-3 * c.delta_c)
    d = 2.0 * c.r0 + gap
    off = b * 2.0 * c.r0
    led, cnt = EnergyLedger(every=1), _ContactCount()
    sim = gf.Simulation([[0.0, 0.0, 0.0], [math.sqrt(d * d - off * off), off, 0.0]],
                        [[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]], model=model, observers=[led, cnt], dt=dt)
    sim.run(int(round((20.0 * c.collision_time + gap / v) / dt)) + 2000)
    r = led.as_arrays()
    total = dict(zip(r["step"].tolist(), r["total"]))
    u = c.critical_force * c.delta_c
    n = cnt.n
    made = [s for s in sorted(n) if s > 0 and n.get(s - 1, 0) == 0 and n[s] > 0]
    broke = [s for s in sorted(n) if s > 0 and n.get(s - 1, 0) > 0 and n[s] == 0]
    jump = lambda s: (total[s] - total[s - 1]) / u  # noqa: E731
    return [jump(s) for s in made], [jump(s) for s in broke], led.closure_error()


def test_break_of_a_sheared_contact_books_its_last_state():
    """At the break of the oblique 10 m/s ice impact the springs' energy is booked for the last state
    (stored pointers, the normal of a step ago: r - dt dv), as the normal part books x_old. Before
    (this step's rotated pointers and new normal) the ledger jumped by +0.0384 F_c delta_c at dt = 0.1 t_c
    and +0.0197 at half of it (first order); now -0.0016 and -0.0004 (second order), and the oblique
    impact closes as the head-on one does (3.7e-3 and 1.3e-3 against 3.6e-3 and 1.3e-3)."""
    dt = ICE.default_dt()
    _, brk1, obl1 = _ledger_jumps(ICE, 10.0, 0.5, dt)
    _, brk2, obl2 = _ledger_jumps(ICE, 10.0, 0.5, 0.5 * dt)
    _, _, head1 = _ledger_jumps(ICE, 10.0, 0.0, dt)
    assert len(brk1) == 1 and len(brk2) == 1  # it sticks, then breaks once
    assert abs(brk1[0]) <= 5e-3
    assert abs(brk2[0]) <= 0.35 * abs(brk1[0])  # second order (first order would be 0.5)
    assert obl1 <= 1.2 * head1
    assert obl2 <= 0.5 * obl1


def test_creation_booking_is_first_order_in_dt():
    """What is left of an impact's closure error: the snap-in booked at the step the contact is made
    (-U_N less half a step's work of the new force) is O(dt), the contact being made at an unknown time
    inside the step: +0.0062 F_c delta_c at dt = 0.1 t_c and +0.0029 at half of it (head-on, 10 m/s).
    Recorded so that a change of order shows (docs/hard_cases.md)."""
    dt = ICE.default_dt()
    mk1, _, _ = _ledger_jumps(ICE, 10.0, 0.0, dt)
    mk2, _, _ = _ledger_jumps(ICE, 10.0, 0.0, 0.5 * dt)
    assert 0 < mk1[0] <= 0.01
    assert 0.35 * mk1[0] <= mk2[0] <= 0.6 * mk1[0]


@pytest.mark.parametrize("name", ["ice", "silicate"])
def test_peak_overlap_prediction_matches_the_run(name):
    """checks.peak_overlap (energy balance on the JKR curve, no damping) against the overlap an undamped
    head-on run reaches at dt = 0.025 t_c (so the sampled peak is within 0.1 % of the true one): 0.5 %."""
    model = model_like(MODELS[name], damping_coefficient=0.0)
    c = model.constants
    dt = 0.25 * model.default_dt()
    for v in (1.0, 30.0, 100.0):
        sim, _ = impact(model, v, dt=dt, steps=0)
        dmax = 0.0
        for _ in range(int(10 * c.collision_time / dt)):
            sim.run(1)
            dmax = max(dmax, 2 * c.r0 - float(np.linalg.norm(sim.x[1] - sim.x[0])))
        assert dmax == pytest.approx(checks.peak_overlap(model, v)["delta"], rel=5e-3), v


@pytest.mark.parametrize("name,v,warns", [
    ("ice", 10.0, False), ("ice", 30.0, True), ("ice", 100.0, True),
    ("silicate", 30.0, False), ("silicate", 100.0, True),
])
def test_impact_beyond_small_strain_warns(name, v, warns):
    """Peak overlap > 0.1 R (JKR / Hertz small-strain limit, a <~ 0.3 R): ModelValidityWarning.
    Peaks: ice 0.059 R at 10 m/s, 0.116 R at 30, 0.287 R at 100; silicate 0.071 R at 30, 0.186 R at 100."""
    model = MODELS[name]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        info = checks.check_impact_speed(model, v, model.default_dt())
    got = [w for w in rec if issubclass(w.category, ModelValidityWarning)]
    assert bool(got) == warns, [str(w.message) for w in rec]
    assert info["omega_dt"] <= 0.42  # the stiffened peak is resolved at the presets
    assert (info["strain"] > checks.STRAIN_LIMIT) == warns
    if warns:
        assert "small-strain limit" in str(got[0].message) and f"{v:.3g} m/s" in str(got[0].message)


@pytest.mark.parametrize("name,v,warns", [
    ("ice", 30.0, False), ("ice", 100.0, True), ("silicate", 0.5, False), ("silicate", 10.0, True),
])
def test_impact_crossing_the_adhesive_range_within_a_step_warns(name, v, warns):
    """v dt > delta_c: snap-in and pull-off fall inside one step and dissipated_normal is step error. The
    ledger's closure_error (relative to the kinetic energy) stays <= 1e-2, but its absolute error is
    0.08-0.1 F_c delta_c at ice 30 m/s (v dt = 0.69 delta_c), 1.0-1.8 at ice 100 m/s (2.3), 36-56 at
    silicate 10 m/s (12.4) and 4.8e3-6.6e3 at 100 m/s (124), where dissipated_normal ends at -134 (head-on)
    or +8.9e3 (b = 0.5) F_c delta_c instead of ~1-1.5."""
    model = MODELS[name]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        info = checks.check_impact_speed(model, v, model.default_dt())
    got = [w for w in rec if issubclass(w.category, NumericalResolutionWarning)]
    assert bool(got) == warns and (info["step_over_delta_c"] > 1) == warns
    if warns:
        assert "adhesive range delta_c" in str(got[0].message)
        sim, led = impact(model, v, 0.5)
        a = led.as_arrays()
        assert np.ptp(a["total"]) > 0.5 * energy_unit(model)  # the absolute error the warning is about
        assert led.closure_error() <= TOL_OBLIQUE  # ... which the relative closure does not show


STIFF = gf.JKRDominikTielens(material=gf.material("ice", radius=1e-3, surface_energy=1e-3, youngs_modulus=1e11),
                             damping_coefficient=0.01)


def test_stiff_grain_impact_outruns_the_default_step():
    """1 mm grains, gamma = 1e-3 J/m^2, E = 1e11 Pa: dt = 0.1 t_c is set by the adhesive t_c, but a fast
    impact is Hertzian and much stiffer. At omega_peak dt >= 2 (60 m/s) the pair leaves faster than it
    came (energy created; closure 0.51): check_impact_speed refuses it; above 0.5 it warns; halving dt
    restores the run."""
    v = 60.0
    info = checks.peak_overlap(STIFF, v)
    assert info["omega"] * STIFF.default_dt() == pytest.approx(2.03, rel=0.01)
    with pytest.raises(ValueError, match=r"omega dt = 2.03 .*needs omega dt < 2: use dt < "):
        checks.check_impact_speed(STIFF, v, STIFF.default_dt())
    sim, led = impact(STIFF, v, every=2)
    assert np.linalg.norm(sim.v[1] - sim.v[0]) > 1.5 * v  # measured 141 m/s out of a 60 m/s impact
    assert led.closure_error() > 0.2  # measured 0.51
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        checks.check_impact_speed(STIFF, v, 0.5 * STIFF.default_dt())  # omega dt = 1.02
    assert [w for w in rec if issubclass(w.category, NumericalResolutionWarning) and "poorly resolved" in str(w.message)]
    sim, led = impact(STIFF, v, dt=0.5 * STIFF.default_dt(), every=1)
    assert np.linalg.norm(sim.v[1] - sim.v[0]) == pytest.approx(v, rel=0.05)  # measured 61.4
    assert led.closure_error() < 0.2  # measured 0.10
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        info = checks.check_impact_speed(STIFF, 0.02, STIFF.default_dt())  # omega dt = 0.41 (0.1 m/s: 0.56)
    assert info["omega_dt"] < checks.OMEGA_DT_WARN
    assert not [w for w in rec if "poorly resolved" in str(w.message)]
    # (it still warns that 0.02 m/s = 815 v_stick crosses the adhesive range in a step: v > 7.3 v_stick)
    assert [w for w in rec if "adhesive range" in str(w.message)]
    # the initial-velocity check only warns (its speed is an upper bound)
    with pytest.warns(NumericalResolutionWarning, match=r"initial velocities"):
        checks.check_initial_velocities([[0.5 * v, 0, 0], [-0.5 * v, 0, 0]], STIFF, STIFF.default_dt())


@FEW
@given(st.data())
def test_random_impacts_stay_finite_and_closed(data):
    name = data.draw(st.sampled_from(["ice", "silicate"]))
    model = MODELS[name]
    cluster, v, b = data.draw(gst.impacts(model, min_factor=0.01, max_speed=100.0))
    c = model.constants
    sim, led = run_cluster(cluster, model, int(20 * c.collision_time / model.default_dt()) + 2000, every=20)
    assert_finite(sim)
    assert led.closure_error() <= TOL_OBLIQUE
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        info = checks.check_impact_speed(model, v, model.default_dt())
    assert any(issubclass(w.category, ModelValidityWarning) for w in rec) == (info["strain"] > checks.STRAIN_LIMIT)


# ================================================================================== 2. parameter extremes
CORNERS = [(r0, g, E) for r0 in (1e-8, 1e-3) for g in (1e-3, 1.0) for E in (1e8, 1e11)]


def corner_model(r0, g, E):
    return gf.JKRDominikTielens(material=gf.material("ice", radius=r0, surface_energy=g, youngs_modulus=E),
                                damping_coefficient=0.01)


@pytest.mark.parametrize("r0,g,E", CORNERS, ids=[f"r0={a:g}-gamma={b:g}-E={c:g}" for a, b, c in CORNERS])
def test_parameter_corners(r0, g, E):
    """The 8 corners of r0 in [10 nm, 1 mm], gamma in [1e-3, 1] J/m^2, E in [1e8, 1e11] Pa (ice's rho, nu,
    xi_crit). All stiffnesses and t_c scale alike, so dt = 0.1 t_c = 0.22 of the bound everywhere. Seven
    corners: collisions at 0.5 and 3 v_stick (head-on, b = 0.6) and an 8-monomer aggregate at 0.3 v_stick
    stay finite and close the ledger (measured <= 4.5e-3 head-on, 1.7e-2 oblique, 2.45e-3 aggregate). The
    corner r0 = 10 nm, gamma = 1, E = 1e8 has delta0 = 7.5 R: refused (run anyway, its ledger is open by
    0.6 and the aggregate collapses into 28 contacts)."""
    model = corner_model(r0, g, E)
    c = model.constants
    assert model.default_dt() / model.max_stable_dt() == pytest.approx(0.2228, rel=1e-3)
    if c.delta0 < c.reduced_radius and c.xi_roll_crit >= c.a0:
        # r0 = 10 nm, gamma = 1e-3, E = 1e11: a0 = 2.4 A, below ice's xi_crit = 8 A, refused (issue 29:
        # xi_crit < a0); the corner runs with xi_crit = a0 / 2 (xi only sets the rolling yield)
        with pytest.raises(ValueError, match=r"xi_crit \(--xi-crit\) = .* is outside its range"):
            checks.check_model_validity(model)
        model = gf.JKRDominikTielens(material=gf.material("ice", radius=r0, surface_energy=g, youngs_modulus=E,
                                                          critical_rolling_displacement=0.5 * c.a0),
                                     damping_coefficient=0.01)
        c = model.constants
    if c.delta0 >= c.reduced_radius:
        with pytest.raises(ValueError, match=r"equilibrium overlap delta0 = .* R .*JKR does not apply"):
            checks.check_model_validity(model)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        checks.check_model_validity(model)
    vs = checks.sticking_velocity(model)
    for f, b, tol in ((0.5, 0.0, TOL_STICK), (3.0, 0.0, TOL_HEAD_ON), (3.0, 0.6, TOL_OBLIQUE)):
        sim, led = impact(model, f * vs, b)
        assert_finite(sim)
        assert len(sim.contacts()) == (1 if f < 1 else 0)
        assert led.closure_error() <= tol, (f, b, led.closure_error())
    sim, led = run_cluster(tree(model, 8, 3, speed=0.3 * vs, spin=0.3 * vs / r0), model, 5000)
    assert_finite(sim)
    assert led.closure_error() <= 5e-3  # measured <= 2.45e-3
    assert len(sim.contacts()) <= 8  # no collapse (a tree of 8 has 7 bonds)


@FEW
@given(gst.extreme_materials(), st.floats(0.01, 3.0), st.sampled_from([0.0, 0.6]))
def test_random_materials_collide_finite_and_closed(mat, factor, b):
    model = gf.JKRDominikTielens(material=mat, damping_coefficient=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        checks.check_model_validity(model)
    sim, led = impact(model, factor * checks.sticking_velocity(model), b)
    assert_finite(sim)
    assert led.closure_error() <= TOL_OBLIQUE


@pytest.mark.parametrize("E,outcome", [(1e11, "ok"), (3e10, "warn"), (5e9, "warn"), (2e9, "error")])
def test_model_validity_bounds(E, outcome):
    """r0 = 10 nm, gamma = 1 J/m^2: delta0 = 0.075 R at E = 1e11 (inside), 0.17 R and 0.55 R at 3e10 and
    5e9 (warned: beyond 0.1 R), 1.01 R at 2e9 (refused: delta0 >= R). The collisions of these materials
    still close their ledgers up to delta0 = R (measured <= 1.7e-2); at 1.6 R an aggregate collapses."""
    model = corner_model(1e-8, 1.0, E)
    ratio = model.constants.delta0 / model.constants.reduced_radius
    assert ratio == pytest.approx({1e11: 0.0747, 3e10: 0.167, 5e9: 0.550, 2e9: 1.01}[E], rel=0.01)
    if outcome == "error":
        with pytest.raises(ValueError, match=r"delta0 = .* m is 1.01 R"):
            checks.check_model_validity(model)
    elif outcome == "warn":
        with pytest.warns(ModelValidityWarning, match=r"small-strain limit 0.1 R"):
            checks.check_model_validity(model)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            info = checks.check_model_validity(model)
        assert info["delta0_over_R"] == pytest.approx(ratio)


def test_simulation_refuses_an_invalid_material():
    with pytest.raises(ValueError, match=r"JKR does not apply"):
        gf.Simulation([[0, 0, 0], [1e-7, 0, 0]], model=corner_model(1e-8, 1.0, 1e8), observers=[EnergyLedger()])


# ================================================================================== 3. damping stability
def _pair_relaxes(model, dt=None):
    c = model.constants
    x = [[0, 0, 0], [2 * c.r0 - 1.2 * c.delta0, 0, 0]]
    led = EnergyLedger(every=10)
    with checks.disabled():  # past the bound on purpose
        sim = gf.Simulation(x, [[0.01, 0, 0], [-0.01, 0, 0]], model=model, contacts=[(0, 1)], observers=[led], dt=dt)
    sim.run(3000)
    return sim, led


def _ring(model, n=4, dt=None):
    """A periodic ring of n monomers along x at the JKR equilibrium, excited in its alternating mode (the
    highest damping eigenvalue, 2z = 4)."""
    c = model.constants
    s0 = 2 * c.r0 - c.delta0
    x = np.array([[(k - (n - 1) / 2) * s0, 0, 0] for k in range(n)])
    v = np.array([[(-1) ** k * 0.01, 0, 0] for k in range(n)])
    led = EnergyLedger(every=10)
    with checks.disabled():
        sim = gf.Simulation(x, v, model=model, boundary=gf.Periodic((n * s0, 10 * c.r0, 10 * c.r0)),
                            contacts=[(k, (k + 1) % n) for k in range(n)], observers=[led], dt=dt)
    sim.run(3000)
    return sim, led


def test_damping_bound_values():
    """k_n < (t_c/dt)(1/z - (omega_N dt)^2/4): at 0.1 t_c 9.975 (pair), 4.975 (ring, z = 2), 1.642 (z = 6);
    T19's strongest k_n = 1 is inside all three."""
    dt = ICE.default_dt()
    assert checks.damping_bound(ICE, dt, 1) == pytest.approx(9.9752, rel=1e-4)
    assert checks.damping_bound(ICE, dt, 2) == pytest.approx(4.9752, rel=1e-4)
    assert checks.damping_bound(ICE, dt, 6) == pytest.approx(1.6419, rel=1e-4)
    assert checks.damping_bound(SIL, SIL.default_dt(), 1) == pytest.approx(9.9752, rel=1e-4)  # dimensionless
    w = math.sqrt(1.2 * ICE.constants.critical_force / (ICE.constants.delta0 * 0.5 * ICE.mass))
    assert w * ICE.constants.collision_time == pytest.approx(0.99619, rel=1e-4)


@pytest.mark.parametrize("dt_factor", [1.0, 3.0])
@pytest.mark.parametrize("scene,z", [("pair", 1), ("ring", 2)])
def test_damping_bound_is_sharp_on_both_sides(scene, z, dt_factor):
    """3 % below the bound the scene relaxes (closure <= 1e-3, measured <= 3.6e-4); 3 % above, its
    highest mode grows by |1 - b| > 1 per step and the scene blows apart (closure ~0.99). Nothing refuses
    it today (check_damping does; hook test below). Checked at dt = 0.1 t_c and 0.3 t_c."""
    dt = dt_factor * ICE.default_dt()
    bound = checks.damping_bound(ICE, dt, z)
    runner = _pair_relaxes if scene == "pair" else _ring
    below, led_b = runner(model_like(ICE, damping_coefficient=0.97 * bound), dt=dt)
    assert_finite(below)
    assert len(below.contacts()) == (1 if z == 1 else 4)
    assert np.abs(below.v).max() < 0.01
    assert led_b.closure_error() <= 1e-3
    above, led_a = runner(model_like(ICE, damping_coefficient=1.03 * bound), dt=dt)
    assert np.abs(above.v).max() > 0.1  # an unstable mode has grown (measured 0.2-120 m/s)
    assert led_a.closure_error() > 0.3  # energy created: the ledger shows it


def test_check_damping_refuses_and_warns():
    dt = ICE.default_dt()
    for kn in (0.0, 0.01, 1.0, 1.6):  # T19's range
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            checks.check_damping(model_like(ICE, damping_coefficient=kn), dt)
    with pytest.warns(NumericalResolutionWarning, match=r"exceeds 1.642, the stability bound .* 6 contacts"):
        checks.check_damping(model_like(ICE, damping_coefficient=2.0), dt)
    with pytest.raises(ValueError, match=r"unstable for a contact pair; .* k_n < 9.975 at this dt"):
        checks.check_damping(model_like(ICE, damping_coefficient=10.0), dt)
    with pytest.raises(ValueError, match=r"k_n < 3.259 at this dt"):  # at 0.3 t_c the pair bound is 3.259
        checks.check_damping(model_like(ICE, damping_coefficient=3.4), 0.3 * ICE.constants.collision_time)
    # check_time_step runs it too
    with pytest.raises(ValueError, match=r"unstable for a contact pair"):
        checks.check_time_step(dt, model_like(ICE, damping_coefficient=12.0))


@FEW
@given(gst.damping_fractions(0.02, 0.95), st.sampled_from([0.5, 1.0, 2.0]))
def test_damping_below_the_bound_relaxes(frac, dt_factor):
    dt = dt_factor * ICE.default_dt()
    model = model_like(ICE, damping_coefficient=frac * checks.damping_bound(ICE, dt, 1))
    checks.check_damping(model, dt, coordination=1)  # no error
    sim, led = _pair_relaxes(model, dt)
    assert_finite(sim)
    assert len(sim.contacts()) == 1 and np.abs(sim.v).max() < 0.011
    assert led.closure_error() <= 2e-3


def test_simulation_refuses_unstable_damping():
    model = model_like(ICE, damping_coefficient=11.0)
    with pytest.raises(ValueError, match=r"unstable for a contact pair"):
        gf.Simulation([[0, 0, 0], [3 * ICE.radius, 0, 0]], model=model, observers=[EnergyLedger()])


def test_simulation_warns_on_damping_above_the_coordination_bound():
    with pytest.warns(NumericalResolutionWarning, match=r"6 contacts"):
        gf.Simulation([[0, 0, 0], [3 * ICE.radius, 0, 0]], model=model_like(ICE, damping_coefficient=3.0),
                      observers=[EnergyLedger()])


# ================================================================================== 4. long elastic runs
def drift_statistics(t, e, scale):
    """(max |E - E0| / scale, fitted slope of |E - E0| times the duration / max |E - E0|, mean |E - E0| of
    the last quarter / first quarter after the first 5 %)."""
    t = np.asarray(t, dtype=float)
    dev = np.abs(np.asarray(e, dtype=float) - e[0])
    mx = float(dev.max())
    if mx == 0.0:
        return 0.0, 0.0, 1.0
    slope = np.polyfit(t - t[0], dev, 1)[0]
    n = len(dev)
    a, q = n // 20, max((n - n // 20) // 4, 1)
    early = dev[a:a + q].mean()
    late = dev[-q:].mean()
    return mx / scale, float(slope * (t[-1] - t[0]) / mx), float(late / max(early, 1e-300))


def test_drift_statistics_detect_secular_growth():
    t = np.linspace(0, 1, 2001)
    osc = 1e-7 * np.sin(2 * np.pi * 137 * t)
    m, s, r = drift_statistics(t, 1.0 + osc, 1.0)
    assert m == pytest.approx(1e-7, rel=0.01) and abs(s) < 0.2 and r < 2
    m, s, r = drift_statistics(t, 1.0 + osc + 3e-7 * t, 1.0)  # a linear drift 3x the fluctuation
    assert s > 0.2 and r > 2


def _elastic(n, seed, steps, every):
    model = model_like(ICE, damping_coefficient=0.0)
    cl = tree(model, n, seed, speed=0.02, spin=2e5)
    sim, led = run_cluster(cl, model, steps, every=every)
    a = led.as_arrays()
    scale = max(np.max(np.abs(a[k])) for k in a if k.startswith(("kinetic", "stored")))
    return sim, a, scale, model, cl


def _assert_elastic(sim, a, scale, model, cl, max_rel):
    # nothing dissipated beyond the creation booking of the seeded contacts; no contact made or broken
    for k in a:
        if k.startswith("dissipated_"):
            assert np.all(a[k] == a[k][0]), k
    assert len(sim.contacts()) == len(cl.contacts)
    m, slope, ratio = drift_statistics(a["time"], a["total"], scale)
    assert m <= max_rel
    assert abs(slope) <= 0.2 and ratio <= 2.0, (slope, ratio)  # no secular growth
    h = sim.contact_history()
    for side in ("i", "j"):
        p = np.stack([h[f"pointer_{side}_{ax}"] for ax in "xyz"], axis=1)
        assert np.abs(np.linalg.norm(p, axis=1) - 1.0).max() <= 1e-13
    # the springs stayed elastic: sliding displacement below its yield
    c = model.constants
    ni = np.stack([h[f"pointer_i_{ax}"] for ax in "xyz"], axis=1)
    nj = np.stack([h[f"pointer_j_{ax}"] for ax in "xyz"], axis=1)
    r = sim.separations(np.stack([h["i"], h["j"]], axis=1))
    n = r / np.linalg.norm(r, axis=1)[:, None]
    dn = ni - nj
    zeta = c.r0 * (dn - (dn * n).sum(axis=1)[:, None] * n)
    assert np.linalg.norm(zeta, axis=1).max() < c.xi_slide_crit


def test_elastic_2e4_steps_no_secular_drift():
    """k_n = 0, small agitation, no yield and no make or break: 6 monomers, 2e4 steps. Measured: max
    |E - E0| = 2.6e-7 of the largest channel, slope x T = 0.2 % of it; pointer norms 1 to 1e-16."""
    sim, a, scale, model, cl = _elastic(6, 2, 20_000, 100)
    _assert_elastic(sim, a, scale, model, cl, 3e-6)


@pytest.mark.validation
def test_elastic_1e6_steps_no_secular_drift():
    """The same at 20 monomers over 1e6 steps (19 s of CPU). Measured: max |E - E0| = 1.9e-7, slope x T
    = -0.3 % of it, last / first quarter 1.0004, pointer norms 1 to 2e-16."""
    sim, a, scale, model, cl = _elastic(20, 7, 1_000_000, 1000)
    _assert_elastic(sim, a, scale, model, cl, 3e-6)


# ================================================================================== 5. moving boundaries
@pytest.mark.parametrize("vb", [0.5, 2.0, 5.0, 50.0])
def test_contact_straddling_a_moving_face_equals_the_open_pair(vb):
    """A contact across the moving x face of MovingPeriodic (images separating at 2 v_b) is the open pair
    whose partner moves 2 v_b faster: the same relative motion (1e-9 delta0; measured 1e-11), the same
    dissipation in every channel and the same absolute ledger error (1e-9 F_c delta_c; measured 1e-13),
    which stays below 1e-2 F_c delta_c (measured <= 3.8e-3) while the images move less than delta_c per
    step (v_b <= 22 m/s; checks.check_boundary_speed warns above) and reaches 3.4e-2 at v_b = 50 m/s."""
    c = ICE.constants
    L = 10 * c.r0
    d = 2 * c.r0 - 0.3 * c.delta0
    x = np.array([[0.5 * L - 0.5 * d, 0.1 * c.r0, 0], [0.5 * L + 0.5 * d - L, -0.1 * c.r0, 0]])
    v = np.array([[0.2, 0.1, 0], [-0.1, 0, 0.05]])
    led1, led2 = EnergyLedger(every=5), EnergyLedger(every=5)
    s1 = gf.Simulation(x, v, model=ICE, boundary=gf.MovingPeriodic((L, L, L), boundary_speed=vb), contacts=[(0, 1)],
                       observers=[led1])
    xo, vo = x.copy(), v.copy()
    xo[1, 0] += L
    vo[1, 0] += 2 * vb
    s2 = gf.Simulation(xo, vo, model=ICE, contacts=[(0, 1)], observers=[led2])
    for _ in range(6):
        s1.run(500)
        s2.run(500)
        # the same relative position up to whole images of the growing box (wraps remap velocities by dL/dt)
        diff = (s1.x[0] - s1.x[1]) - (s2.x[0] - s2.x[1])
        diff[0] -= s1.box[0] * np.round(diff[0] / s1.box[0])
        assert np.linalg.norm(diff) <= 1e-9 * c.delta0
    assert_finite(s1)
    a, b = led1.as_arrays(), led2.as_arrays()
    unit = energy_unit(ICE)
    for k in a:
        if k.startswith("dissipated_"):
            assert abs(a[k][-1] - b[k][-1]) <= 1e-9 * unit, k
    assert abs(np.ptp(a["total"]) - np.ptp(b["total"])) <= 1e-9 * unit
    assert a["boundary_work"][-1] != 0.0
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        info = checks.check_boundary_speed(s1.box[6:9], ICE, s1.dt)
    resolved = info["boundary_step_over_delta_c"] <= checks.ADHESION_STEP_LIMIT
    assert bool(rec) == (not resolved)
    # resolved (2 v_b dt <= delta_c: v_b <= 22 m/s): measured <= 3.8e-3 F_c delta_c; at 50 m/s (2.3 delta_c
    # per step) the contact breaks in its first step: 3.4e-2
    assert np.ptp(a["total"]) <= (1e-2 if resolved else 1e-1) * unit


@pytest.mark.parametrize("vb", [0.1, 1.0, 10.0, 100.0])
def test_periodic_ring_stretched_and_compressed_fast(vb):
    """A ring of 4 monomers closed through the x faces (every contact straddles a face in turn), stretched
    by MovingPeriodic at v_b and compressed by CompressingPeriodic at the same initial image speed
    (strain rates 5e-5 .. 5e-2 / t_c). Stretch: the ledger closes to 1e-2 (measured <= 5.0e-3). At 100 m/s
    the images move 4.6 delta_c per step: the face contacts break within a step with no work done
    (unresolved, booked consistently). Compression: closure 3e-4 (measured <= 1.4e-4) until the box edge
    reaches twice the cutoff, where the step refuses to go on (ValueError naming the cutoff)."""
    c = ICE.constants
    n = 4
    s0 = 2 * c.r0 - c.delta0
    L = n * s0
    x = np.array([[(k - (n - 1) / 2) * s0 + 0.5 * s0, 0, 0] for k in range(n)])  # one monomer on the face
    bonds = [(k, (k + 1) % n) for k in range(n)]
    led = EnergyLedger(every=10)
    s = gf.Simulation(x, model=ICE, boundary=gf.MovingPeriodic((L, 10 * c.r0, 10 * c.r0), boundary_speed=vb),
                      contacts=bonds, observers=[led])
    s.run(4000)
    assert_finite(s)
    assert led.closure_error() <= 1e-2
    assert len(s.contacts()) < n  # the ring opened
    led = EnergyLedger(every=10)
    s = gf.Simulation(x, model=ICE, boundary=gf.CompressingPeriodic((L, 10 * c.r0, 10 * c.r0), strain_rate=-2 * vb / L),
                      contacts=bonds, observers=[led])
    cutoff = s.rc
    steps_to_cutoff = math.log(2 * cutoff / L) / (-2 * vb / L) / s.dt
    if steps_to_cutoff > 4000:
        s.run(4000)
    else:
        with pytest.raises(ValueError, match=r"twice the neighbour cutoff"):
            s.run(4000)
        assert s.box[0] / (2 * cutoff) == pytest.approx(1.0, abs=0.01)  # refused on reaching it
    assert_finite(s)
    assert led.closure_error() <= 3e-4


# ================================================================================== 6. rotating free cluster
@pytest.mark.parametrize("surface_speed", [0.1, 5.0, 100.0])
def test_rotating_cluster_conserves_angular_momentum(surface_speed):
    """A 12-monomer tree turning rigidly: at 0.1 and 5 m/s it holds together; at 100 m/s the centrifugal
    force exceeds F_c and monomers fly off. Angular momentum (about the origin; total momentum zero) is
    kept to 1e-11 of sum |x m v| + I|omega| (measured 2e-15 .. 1.1e-12), momentum to 1e-12, the ledger
    to 5e-3 (measured <= 6e-5)."""
    model = ICE
    cl = tree(model, 12, 4)
    x = cl.positions - cl.positions.mean(axis=0)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    om = axis * surface_speed / np.sqrt((x * x).sum(axis=1)).max()
    v, w = np.cross(om, x), np.tile(om, (len(x), 1))
    sim, led = run_cluster(gst.Cluster(x, v, w, cl.contacts), model, 0, every=100)
    l0, p0 = sim.angular_momentum(), sim.linear_momentum()
    scale = model.mass * np.abs(np.cross(x, v)).sum() + model.moment_of_inertia * np.abs(w).sum()
    sim.run(20_000)
    assert_finite(sim)
    assert np.linalg.norm(sim.angular_momentum() - l0) <= 1e-11 * scale
    assert np.abs(sim.linear_momentum() - p0).max() <= 1e-12 * model.mass * np.abs(v).sum()
    assert led.closure_error() <= 5e-3
    if surface_speed >= 100:
        assert len(sim.contacts()) < len(cl.contacts)  # it came apart
    else:
        assert len(sim.contacts()) >= len(cl.contacts)


@FEW
@given(gst.rotating_clusters(ICE.radius, 3, 16, surface_speed=(0.01, 50.0),
                             bond_distance=2 * ICE.radius - ICE.constants.delta0))
def test_random_rotating_clusters(cl):
    sim, led = run_cluster(cl, ICE, 0, every=100)
    l0 = sim.angular_momentum()
    scale = ICE.mass * np.abs(np.cross(cl.positions, cl.velocities)).sum() + ICE.moment_of_inertia * np.abs(cl.spins).sum()
    sim.run(5000)
    assert_finite(sim)
    assert np.linalg.norm(sim.angular_momentum() - l0) <= 1e-11 * scale
    assert led.closure_error() <= 5e-3


# ================================================================================== 7. overlapping starts
def _named_pairs(message):
    return {tuple(sorted((int(a), int(b)))) for a, b in re.findall(r"particles (\d+) and (\d+)", message)}


def test_initial_positions_coincident_and_deep_are_named():
    r0 = ICE.radius
    x = np.array([[0, 0, 0], [10 * r0, 0, 0], [0, 0, 0], [10 * r0 + 1.7 * r0, 0, 0], [30 * r0, 0, 0]])
    with pytest.raises(ValueError) as exc:
        checks.check_initial_positions(x, ICE)
    msg = str(exc.value)
    assert _named_pairs(msg) == {(0, 2), (1, 3)}
    assert "particles 0 and 2 coincide" in msg and "particles 1 and 3 overlap by 0.3 r0" in msg
    assert "0.05 r0" in msg  # the limit is stated
    # the limit: 0.1 R = 0.05 r0 (ice: 4.9 delta0); equilibrium and 4 delta0 pass, 5.5 delta0 does not
    d0 = ICE.constants.delta0
    for ov, ok in ((0.0, True), (d0, True), (4 * d0, True), (5.5 * d0, False)):
        y = np.array([[0, 0, 0], [2 * r0 - ov, 0, 0]])
        if ok:
            assert checks.check_initial_positions(y, ICE)["deep_pairs"] == 0
        else:
            with pytest.raises(ValueError, match=r"particles 0 and 1 overlap"):
                checks.check_initial_positions(y, ICE)
    # a deep pair across a periodic face (minimum image), and the message names at most 10 pairs
    L = 20 * r0
    y = np.array([[0.5 * L - 0.2 * r0, 0, 0], [-0.5 * L + 0.2 * r0, 0, 0]])
    with pytest.raises(ValueError, match=r"particles 0 and 1 overlap by 1.6 r0"):
        checks.check_initial_positions(y, ICE, (L, L, L))
    assert checks.check_initial_positions(y, ICE, (np.inf, L, L))["deep_pairs"] == 0  # open along x
    many = np.zeros((12, 3))
    many[:, 0] = np.arange(12) * 0.1 * r0
    with pytest.raises(ValueError, match=r"66 such pairs in all, the 10 closest named"):
        checks.check_initial_positions(many, ICE)


@FEW
@given(gst.overlapping_starts(ICE.radius, 2, 30, min_overlap=0.06, max_overlap=2.0))
def test_random_overlapping_starts_name_exactly_the_planted_pairs(start):
    with pytest.raises(ValueError) as exc:
        checks.check_initial_positions(start.positions, ICE, start.box_lengths)
    assert _named_pairs(str(exc.value)) == set(start.bad_pairs)


def test_what_overlapping_starts_do_today():
    """Without the check (today, or inside checks.disabled()): a deep start runs and explodes apart (0.2 r0
    overlap: 75 m/s, ledger closed to 3.4e-3); coincident monomers stop with ZeroDivisionError from the pair
    kernel at the first step (no names)."""
    r0 = ICE.radius
    led = EnergyLedger(every=10)
    with checks.disabled():  # what the hook will refuse
        sim = gf.Simulation([[0, 0, 0], [1.8 * r0, 0, 0]], model=ICE, observers=[led])
    sim.run(2000)
    assert_finite(sim)
    assert np.abs(sim.v).max() > 30.0  # a violent start (measured 75 m/s)
    assert led.closure_error() <= 1e-2


def test_simulation_refuses_coincident_particles():
    r0 = ICE.radius
    with pytest.raises(ValueError, match=r"particles 0 and 2 coincide"):
        gf.Simulation([[0, 0, 0], [5 * r0, 0, 0], [0, 0, 0]], model=ICE, observers=[EnergyLedger()])


def test_simulation_refuses_deep_overlap():
    r0 = ICE.radius
    with pytest.raises(ValueError, match=r"particles 0 and 1 overlap by 0.5 r0"):
        gf.Simulation([[0, 0, 0], [1.5 * r0, 0, 0]], model=ICE, observers=[EnergyLedger()])


def test_simulation_warns_on_an_impact_beyond_small_strain():
    r0 = ICE.radius
    with pytest.warns(ModelValidityWarning, match=r"small-strain limit"):
        gf.Simulation([[0, 0, 0], [2.1 * r0, 0, 0]], [[50, 0, 0], [-50, 0, 0]], model=ICE, observers=[EnergyLedger()])


# ================================================================================== 8. time step
@pytest.mark.parametrize("model", [ICE, SIL, STIFF], ids=["ice", "silicate", "stiff-1mm"])
def test_dt_above_the_bound_is_refused_with_the_bound(model):
    """Integrator.check_dt refuses dt > max_stable_dt = 1/sqrt(7 k_s/m0) (0.449 t_c for ice) and states
    the bound; checks.check_time_step says the same and adds the bound in t_c."""
    bound = model.max_stable_dt()
    for dt in (1.01 * bound, 10 * bound, 0.0, -bound, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=re.escape(f"(0, {bound:.4g}] s")):
            gf.Simulation([[0, 0, 0]], model=model, dt=dt, observers=[EnergyLedger()])
        with pytest.raises(ValueError, match=re.escape(f"(0, {bound:.4g}] s = ")):
            checks.check_time_step(dt, model)
    gf.Simulation([[0, 0, 0]], model=model, dt=bound, observers=[EnergyLedger()])  # the bound itself is allowed
    assert checks.check_time_step(bound, model)["max_stable_dt"] == bound


def test_dt_just_below_the_bound_runs():
    """At 0.99 of the bound (0.444 t_c) a 12-monomer cluster at 0.5 m/s, 5e6 rad/s runs finite with the
    ledger closed to 1e-2 (measured 4.0e-3; 7.6e-4 at half the bound)."""
    dt = 0.99 * ICE.max_stable_dt()
    sim, led = run_cluster(tree(ICE, 12, 4, speed=0.5, spin=5e6), ICE, 2200, every=5, dt=dt)
    assert_finite(sim)
    assert led.closure_error() <= 1e-2


# ================================================================================== 9. the hook is quiet on ordinary scenes
@pytest.mark.parametrize("name", ["ice", "silicate"])
def test_check_scene_is_silent_on_ordinary_scenes(name):
    """What the lead's hook will see in normal use: hit-and-stick trees at 2 r0 and relaxed ones at
    2 r0 - delta0 with thermal velocities, T19's damping range, an impact at a few v_stick, periodic boxes,
    T19's stretch rate: no warning, no error."""
    base = MODELS[name]
    c = base.constants
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for kn in (0.0, 0.01, 1.0):
            model = model_like(base, damping_coefficient=kn)
            for dist in (2 * c.r0, 2 * c.r0 - c.delta0):
                x, _ = gst.random_tree(200, c.r0, rng, distance=dist)
                v = rng.normal(scale=0.1 * checks.sticking_velocity(model), size=x.shape)  # thermal
                info = checks.check_scene(x, v, model, model.default_dt())
                assert info["deep_pairs"] == 0
                L = 2 * (np.ptp(x, axis=0).max() + 10 * c.r0)
                checks.check_scene(x, v, model, model.default_dt(), (L, L, L))
        v = {"ice": 5.0, "silicate": 0.5}[name]  # relative speed, a few v_stick (silicate: v dt = 0.62 delta_c)
        checks.check_scene([[0, 0, 0], [2.1 * c.r0, 0, 0]], [[v / 2, 0, 0], [-v / 2, 0, 0]], base, base.default_dt())
        # T19's stretch: v_b = 0.5 m/s (ice: 0.023 delta_c per step)
        if name == "ice":
            checks.check_scene(x, v=np.zeros_like(x), model=base, dt=base.default_dt(), box_lengths=(L, L, L),
                               box_rates=(1.0, 0.0, 0.0))


def test_checks_can_be_disabled_for_a_block():
    x = [[0, 0, 0], [0, 0, 0]]
    with pytest.raises(ValueError, match="coincide"):
        checks.check_scene(x, None, ICE, ICE.default_dt())
    with checks.disabled():
        assert checks.check_scene(x, None, ICE, ICE.default_dt()) == {}
    with pytest.raises(ValueError, match="coincide"):
        checks.check_scene(x, None, ICE, ICE.default_dt())
