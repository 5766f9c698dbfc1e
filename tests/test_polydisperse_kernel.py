"""The polydisperse kernel (issue 26): per-pair constants at the reduced radius R = r_i r_j/(r_i + r_j) and
reduced mass, unequal-sphere contact geometry, per-particle masses; the monodisperse kernel unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import granular_fw as gf
from granular_fw.materials import material
from granular_fw.observe.ledger import EnergyLedger

ICE = material("ice")


def model(**kw):
    return gf.JKRDominikTielens(material="ice", **kw)


def jkr_pair(R):
    """a0 = (9 pi gamma R^2 / E*)^(1/3), delta0 = a0^2/(3R), F_c = 3 pi gamma R (T19 Eqs. 1-4)."""
    m = model()
    e_star = m.constants.reduced_youngs_modulus
    g = ICE.surface_energy
    a0 = (9.0 * math.pi * g * R * R / e_star) ** (1.0 / 3.0)
    return a0, a0 * a0 / (3.0 * R), 3.0 * math.pi * g * R


@pytest.mark.parametrize("ratio", [0.5, 2.5])
def test_unequal_spheres_settle_at_the_reduced_radius_overlap(ratio):
    """Two unequal spheres in contact at rest settle at delta0 = a0^2/(3R), R reduced (damped, 20k steps)."""
    m = model(damping_coefficient=0.05)
    r0 = m.radius
    ri, rj = 0.8 * r0, 0.8 * r0 * ratio
    R = ri * rj / (ri + rj)
    a0, d0, fc = jkr_pair(R)
    sim = gf.Simulation([[0, 0, 0], [ri + rj, 0, 0]], model=m, radii=[ri, rj], contacts=[[0, 1]])
    assert sim.polydisperse
    sim.run(20_000)
    d = np.linalg.norm(sim.separations(np.array([[0, 1]]))[0])
    assert (ri + rj - d) / d0 == pytest.approx(1.0, abs=1e-9)
    # and not at the monodisperse pair's overlap (R = r0/2): the test can tell them apart
    assert abs(jkr_pair(0.5 * r0)[1] / d0 - 1.0) > 0.01


def test_pull_off_force_is_three_pi_gamma_R():
    """At delta = -2^(-4/3) delta0 (u^(3/2) = 1/2) the JKR force is its most attractive, -F_c = -3 pi gamma R."""
    m = model(damping_coefficient=0.0)
    r0 = m.radius
    ri, rj = 0.5 * r0, 1.7 * r0
    R = ri * rj / (ri + rj)
    a0, d0, fc = jkr_pair(R)
    delta = -(2.0 ** (-4.0 / 3.0)) * d0
    sim = gf.Simulation([[0, 0, 0], [ri + rj - delta, 0, 0]], model=m, radii=[ri, rj], contacts=[[0, 1]],
                        effects={"normal"})
    sim.prime()
    assert sim.f[0, 0] == pytest.approx(fc, rel=1e-9, abs=0)  # sphere 0 pulled towards +x
    assert sim.f[1, 0] == pytest.approx(-fc, rel=1e-9, abs=0)
    assert abs(fc / (3.0 * math.pi * ICE.surface_energy * 0.5 * r0) - 1.0) > 0.1


def _collision(m, radii, v_rel, dt, steps):
    r = np.asarray(radii, dtype=float)
    x = [[0.0, 0, 0], [r.sum() + 1e-3 * r.min(), 0, 0]]
    mass = r**3
    v0 = v_rel * mass[1] / mass.sum()
    v1 = -v_rel * mass[0] / mass.sum()
    kw = dict(radii=radii) if radii is not None and len(set(radii)) > 1 else {}
    sim = gf.Simulation(x, velocities=[[v0, 0, 0], [v1, 0, 0]], model=m, dt=dt, effects={"normal", "damping"},
                        observers=[EnergyLedger(every=steps)], **kw)
    sim.run(steps)
    return sim


@pytest.mark.parametrize("v_rel", [0.05, 2.0, 8.0])
def test_collision_depends_on_reduced_radius_and_mass_only(v_rel):
    """A head-on collision of unequal spheres (damping on) follows the relative motion of the monodisperse
    pair with radius 2R and density chosen so that m0 = 2 mu: same final relative velocity, so the same
    sticking velocity (it uses the reduced mass), same contact state. Below v_stick they stick, above they
    bounce, in both scenes."""
    ri, rj = 0.06e-6, 0.15e-6
    R = ri * rj / (ri + rj)
    mi, mj = (ICE.density * 4.0 / 3.0 * math.pi * r**3 for r in (ri, rj))
    mu = mi * mj / (mi + mj)
    rho_eq = 2.0 * mu / (4.0 / 3.0 * math.pi * (2.0 * R) ** 3)
    poly_model = gf.JKRDominikTielens(material=ICE.evolve(radius=0.1e-6), damping_coefficient=0.01)
    mono_model = gf.JKRDominikTielens(material=ICE.evolve(radius=2.0 * R, density=rho_eq), damping_coefficient=0.01)
    dt = 0.5 * min(poly_model.default_dt() * (ri / 0.1e-6) ** (7 / 6), mono_model.default_dt())
    steps = 6000
    poly = _collision(poly_model, [ri, rj], v_rel, dt, steps)
    r_eq = 2.0 * R
    mono = gf.Simulation([[0.0, 0, 0], [2 * r_eq + 1e-3 * ri, 0, 0]],
                         velocities=[[0.5 * v_rel, 0, 0], [-0.5 * v_rel, 0, 0]], model=mono_model, dt=dt,
                         effects={"normal", "damping"})
    mono.run(steps)
    vp = poly.v[0, 0] - poly.v[1, 0]
    vm = mono.v[0, 0] - mono.v[1, 0]
    assert abs(vp) > 0.0
    assert vp == pytest.approx(vm, rel=1e-6, abs=1e-9 * v_rel)
    assert len(poly.contacts()) == len(mono.contacts())
    # the ledger of the polydisperse scene closes as the equivalent pair's does (the same O(dt^2) residual
    # of velocity Verlet's snap-in), to <= 1e-3 of the energy that moved
    e = poly.energies()
    e0 = 0.5 * (mi * (v_rel * mj / (mi + mj)) ** 2 + mj * (v_rel * mi / (mi + mj)) ** 2)
    moved = e0 + abs(e["stored_normal"]) + e["dissipated_normal"] + e["dissipated_damping"]
    assert abs(e["total"] - e0) <= 1e-3 * moved
    mono_led = gf.Simulation([[0.0, 0, 0], [2 * r_eq + 1e-3 * ri, 0, 0]],
                             velocities=[[0.5 * v_rel, 0, 0], [-0.5 * v_rel, 0, 0]], model=mono_model, dt=dt,
                             effects={"normal", "damping"}, observers=[EnergyLedger(every=steps)])
    mono_led.run(steps)
    em = mono_led.energies()
    for key in ("stored_normal", "dissipated_normal", "dissipated_damping"):
        assert e[key] == pytest.approx(em[key], rel=1e-6, abs=1e-9 * moved)


def test_sticking_velocity_uses_the_reduced_mass():
    """Undamped, a head-on pair sticks below v_stick = sqrt(2 x 0.935503 F_c delta_c / mu) (model_spec's
    hysteresis loss per make/break cycle, with F_c, delta_c at R and mu = m_i m_j/(m_i + m_j)): 0.95 v_stick
    sticks, 1.05 v_stick bounces. With the monodisperse mu = m0/2 the threshold would be 41 % off."""
    m = gf.JKRDominikTielens(material=ICE.evolve(radius=0.1e-6), damping_coefficient=0.0)
    ri, rj = 0.06e-6, 0.15e-6
    R = ri * rj / (ri + rj)
    a0, d0, fc = jkr_pair(R)
    delta_c = a0 * a0 / (2.0 * 6.0 ** (1.0 / 3.0) * R)
    mi, mj = (ICE.density * 4.0 / 3.0 * math.pi * r**3 for r in (ri, rj))
    mu = mi * mj / (mi + mj)
    v_stick = math.sqrt(2.0 * 0.935503 * fc * delta_c / mu)
    assert abs(v_stick / math.sqrt(2.0 * 0.935503 * fc * delta_c / (0.5 * m.mass)) - 1.0) > 0.3
    dt = 0.5 * m.default_dt() * (0.6 ** (7 / 6))
    slow = _collision(m, [ri, rj], 0.95 * v_stick, dt, 8000)
    fast = _collision(m, [ri, rj], 1.05 * v_stick, dt, 8000)
    assert len(slow.contacts()) == 1
    assert len(fast.contacts()) == 0


def test_rolling_yield_torque_of_a_small_sphere_on_a_large_one():
    """At the rolling yield the torque is k_r R xi_crit = 4 F_c xi_crit with R reduced (to the small-angle factor
    cos(phi/2)), so the energy to roll a quarter turn is E_roll = (pi/2) 4 F_c xi_crit = 6 pi^2 gamma R xi_crit
    (W07 with R = r_i r_j/(r_i + r_j))."""
    m = model(damping_coefficient=0.0)
    r0 = m.radius
    ri, rj = 0.3 * r0, 3.0 * r0
    R = ri * rj / (ri + rj)
    sim = gf.Simulation([[0, 0, 0], [ri + rj, 0, 0]], model=m, radii=[ri, rj], contacts=[[0, 1]],
                        effects={"normal", "rolling"})
    sim.prime()
    cols = m.history_fields
    k = int(np.flatnonzero(sim.touching)[0])
    # pointers turned in opposite senses about z just past the yield, |xi| = R |n_i + n_j| = 1.001 xi_crit (a
    # large excess would leave |xi| off xi_crit by the second order of the correction, (Delta/r_i)^2)
    a = math.asin(1.001 * ICE.critical_rolling_displacement / (2.0 * R))
    sim.hist[k, cols.index("pointer_i_x"):cols.index("pointer_i_x") + 3] = (-math.cos(a), math.sin(a), 0.0)
    sim.hist[k, cols.index("pointer_j_x"):cols.index("pointer_j_x") + 3] = (math.cos(a), math.sin(a), 0.0)
    sim.run(1)
    torque = np.linalg.norm(sim.tau[0])
    xi = ICE.critical_rolling_displacement
    fc = 3.0 * math.pi * ICE.surface_energy * R
    # on the yield surface R |n_i + n_j| = 2R sin(phi/2) = xi_crit, and |T| = k_r R^2 |n_i x n_j| =
    # k_r R xi_crit cos(phi/2) exactly: 4 F_c xi_crit is its small-angle limit (here 1 - cos = 1.1e-4)
    half = math.asin(xi / (2.0 * R))
    assert torque == pytest.approx(4.0 * fc * xi * math.cos(half), rel=1e-6, abs=0)
    assert torque == pytest.approx(4.0 * fc * xi, rel=2e-4, abs=0)
    assert abs(torque / (4.0 * 3.0 * math.pi * ICE.surface_energy * 0.5 * m.radius * xi) - 1.0) > 0.1  # not at r0/2
    e_roll = 0.5 * math.pi * torque
    assert e_roll == pytest.approx(6.0 * math.pi**2 * ICE.surface_energy * R * xi, rel=2e-4, abs=0)


def test_equal_radii_compile_the_monodisperse_kernel_bitwise():
    """radii all equal to model.radius: not polydisperse, and the trajectory is bitwise that of no radii."""
    m = model()
    r0 = m.radius
    rng = np.random.default_rng(0)
    x = np.array([[0, 0, 0], [2 * r0, 0, 0], [4 * r0, 0.1 * r0, 0]])
    v = rng.normal(size=(3, 3)) * 0.3
    a = gf.Simulation(x, velocities=v, model=m, contacts=[[0, 1], [1, 2]])
    b = gf.Simulation(x, velocities=v, model=m, contacts=[[0, 1], [1, 2]], radii=np.full(3, r0))
    assert not b.polydisperse
    a.run(3000)
    b.run(3000)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)


def test_radii_are_validated():
    m = model()
    r0 = m.radius
    with pytest.raises(ValueError, match="radii must have shape"):
        gf.Simulation([[0, 0, 0], [3 * r0, 0, 0]], model=m, radii=[r0])
    with pytest.raises(ValueError, match="finite lengths > 0"):
        gf.Simulation([[0, 0, 0], [3 * r0, 0, 0]], model=m, radii=[r0, -r0])
    with pytest.raises(ValueError, match="within a factor"):
        gf.Simulation([[0, 0, 0], [30 * r0, 0, 0]], model=m, radii=[r0, 25 * r0])
    with pytest.raises(ValueError, match="overlap"):
        gf.Simulation([[0, 0, 0], [1.2 * r0, 0, 0]], model=m, radii=[0.5 * r0, 1.0 * r0])


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), sigma=st.floats(0.1, 0.6))
def test_random_polydisperse_scene_conserves_momentum_and_closes_the_ledger(seed, sigma):
    """A free chain of log-normal monomers, random velocities and spins, all effects, yields firing: linear
    and angular momentum conserved to round-off, the energy ledger closes to 1e-3 of the kinetic and stored
    energy (the monodisperse scene closes to ~3e-4 at dt = 0.1 t_c). With each contact point taking half of
    a sliding slip (instead of dn_i = -dn_j = -Delta/(r_i + r_j)) the slip loads the rolling spring and
    this closure fails by 2-15 % (docs/polydisperse.md)."""
    m = model()
    r0 = m.radius
    rng = np.random.default_rng(seed)
    n = 6
    r = np.clip(r0 * np.exp(rng.normal(0.0, sigma, n)), 0.3 * r0, 3.0 * r0)
    x = np.zeros((n, 3))
    for i in range(1, n):  # each touching the last, in a random direction, clear of the others
        while True:
            u = rng.normal(size=3)
            xi = x[i - 1] + u / np.linalg.norm(u) * (r[i - 1] + r[i])
            if all(np.linalg.norm(xi - x[k]) > 1.05 * (r[k] + r[i]) for k in range(i - 1)):
                break
        x[i] = xi
    pairs = [[i - 1, i] for i in range(1, n)]
    v = rng.normal(size=(n, 3)) * 0.5
    w = rng.normal(size=(n, 3)) * 0.5 / r0
    sim = gf.Simulation(x, velocities=v, spins=w, model=m, radii=r, contacts=pairs,
                        observers=[EnergyLedger(every=500)])
    sim.prime()
    p0, l0 = sim.linear_momentum(), sim.angular_momentum()
    e0 = sim.energies()
    scale_e = sum(abs(val) for k, val in e0.items() if k.startswith(("kinetic", "stored")))
    sim.run(4000)
    pscale = np.sum(sim.masses) * 0.5
    assert np.allclose(sim.linear_momentum(), p0, rtol=0, atol=1e-12 * pscale)
    lscale = pscale * n * r0 + np.sum(sim.moments_of_inertia) * 0.5 / r0
    assert np.allclose(sim.angular_momentum(), l0, rtol=0, atol=1e-9 * lscale)
    e1 = sim.energies()
    assert abs(e1["total"] - e0["total"]) <= 1e-3 * scale_e


def test_an_overridden_role_without_an_unequal_sphere_form_refuses_polydisperse():
    """A law that overrides a role whose part has an unequal-sphere form (here the sliding force) would have
    its override silently ignored by the polydisperse kernel: it is refused instead, naming the role; the
    monodisperse scene runs the override."""
    import attrs
    from numba import njit

    from granular_fw.contact.parts.dt import sliding_force

    @njit
    def softer(p, ni, nj, n, d):
        f, a, b = sliding_force(p, ni, nj, n, d)
        return (0.5 * f[0], 0.5 * f[1], 0.5 * f[2]), a, b

    @attrs.frozen(kw_only=True)
    class Softer(gf.JKRDominikTielens):
        sliding_force = staticmethod(softer)

    m = Softer(material="ice")
    r0 = m.radius
    gf.Simulation([[0, 0, 0], [2 * r0, 0, 0]], model=m, contacts=[[0, 1]]).run(10)
    sim = gf.Simulation([[0, 0, 0], [1.6 * r0, 0, 0]], model=m, radii=[0.6 * r0, r0], contacts=[[0, 1]])
    with pytest.raises(TypeError, match="overrides the 'force' role of DTSliding"):
        sim.run(1)


def test_every_pair_constant_equals_the_equivalent_monodisperse_pair():
    """Each part's declared scaling, checked at once: the pair constants of radii r_i, r_j (pairs.py) equal
    the constants the law computes for equal monomers of radius 2R and of the density giving m0 = 2 mu
    (a0, delta0, delta_c, F_c, U_N's scale, k_s, xi_s, k_r, xi_r, R, k_t, phi_t and the Eq. 5 damping)."""
    from numba import njit

    from granular_fw.contact.pairs import build_pair_params

    m = model(damping_coefficient=0.03)
    r0 = m.radius
    make = build_pair_params(type(m), type(m.params()))

    @njit
    def at(p, ri, rj):
        return make(p, ri, rj)

    for ri, rj in ((0.3 * r0, 3.0 * r0), (0.7 * r0, 0.7 * r0), (2.0 * r0, 1.3 * r0)):
        R = ri * rj / (ri + rj)
        mi, mj = (ICE.density * 4.0 / 3.0 * math.pi * r**3 for r in (ri, rj))
        rho = 2.0 * mi * mj / (mi + mj) / (4.0 / 3.0 * math.pi * (2.0 * R) ** 3)
        eq = gf.JKRDominikTielens(material=ICE.evolve(radius=2.0 * R, density=rho), damping_coefficient=0.03).params()
        got = at(m.params(), ri, rj)
        for name in eq._fields:
            want = (ri + rj) ** 2 if name == "contact_distance_sq" else getattr(eq, name)
            assert getattr(got, name) == pytest.approx(want, rel=1e-12, abs=0), name
