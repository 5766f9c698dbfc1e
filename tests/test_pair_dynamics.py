"""model_spec H8-H11 (pull-off, relaxed pair, oscillation, damping) and H19-H20 (conservation)."""

import math

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger
from conftest import random_tree
from kernel_harness import PairHarness


def test_h8_quasi_static_pull_off():
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.1)
    c = model.constants
    h = PairHarness(model, ("normal", "damping"))
    d = 2 * c.r0 - c.delta0
    h((d, 0, 0), force_create=True)
    step = 1e-6 * c.delta_c
    fmin, d_break = 0.0, None
    while True:
        d += step
        f, _, _ = h((d, 0, 0), dv=(step / h.dt, 0, 0))
        if h.touching == 0:
            d_break = d
            break
        fmin = min(fmin, f[0])
    assert -fmin == pytest.approx(c.critical_force, rel=1e-3)  # max tensile force F_c
    assert d_break == pytest.approx(2 * c.r0 + c.delta_c, abs=1e-3 * c.delta_c)


def pair_sim(model, gap, v_rel=0.0, observers=()):
    r0 = model.radius
    x = [[0, 0, 0], [2 * r0 - gap, 0, 0]]
    v = [[-0.5 * v_rel, 0, 0], [0.5 * v_rel, 0, 0]]
    return gf.Simulation(x, v, model=model, contacts=[(0, 1)], observers=observers)


def test_h9_relaxed_pair_separation():
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.5)
    c = model.constants
    sim = pair_sim(model, 0.0)
    sim.run(20000)
    d = np.linalg.norm(sim.x[1] - sim.x[0])
    assert (2 * c.r0 - d) == pytest.approx(c.delta0, rel=1e-4)


def _overlaps(model, gap, steps):
    sim = pair_sim(model, gap)
    out = np.empty(steps)
    for k in range(steps):
        sim.run(1)
        out[k] = 2 * model.radius - np.linalg.norm(sim.x[1] - sim.x[0])
    return sim, out


def test_h10_small_oscillation_period():
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.0)
    c = model.constants
    sim, delta = _overlaps(model, c.delta0 * 1.002, 1300)
    y = delta - c.delta0
    up = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    # sub-step crossing times by linear interpolation
    tc = (up + (-y[up]) / (y[up + 1] - y[up])) * sim.dt
    period = np.mean(np.diff(tc))
    assert period == pytest.approx(2 * math.pi * c.collision_time / 0.9953, rel=0.01)
    mu = 0.5 * c.mass
    assert 2 * math.pi / period == pytest.approx(math.sqrt(1.2 * c.critical_force / (c.delta0 * mu)), rel=0.01)


@pytest.mark.parametrize("k_n", [0.01, 0.03, 0.1])
def test_h11_damping_decrement(k_n):
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=k_n)
    c = model.constants
    sim, delta = _overlaps(model, c.delta0 * 1.01, 700)
    y = delta - c.delta0
    peaks = [k for k in range(1, len(y) - 1) if y[k] > y[k - 1] and y[k] >= y[k + 1] and y[k] > 0]
    # parabolic peak heights
    amp = []
    for k in peaks:
        a, b, cc = y[k - 1], y[k], y[k + 1]
        amp.append(b + 0.125 * (a - cc) ** 2 / (2 * b - a - cc))
    ratio = np.exp(np.mean(np.diff(np.log(amp))))
    zeta = 1.004 * k_n
    expected = math.exp(-2 * math.pi * zeta / math.sqrt(1 - zeta**2))
    assert math.log(ratio) == pytest.approx(math.log(expected), rel=0.03)


def test_h19_free_cluster_momenta(ice):
    rng = np.random.default_rng(5)
    r0 = ice.radius
    x, bonds = random_tree(20, 1, r0, gap=ice.constants.delta0)
    v = rng.normal(scale=0.05, size=x.shape)
    w = rng.normal(scale=5e5, size=x.shape)
    sim = gf.Simulation(x, v, w, model=ice, contacts=bonds)
    p0, l0 = sim.linear_momentum(), sim.angular_momentum()
    scale_p = ice.mass * np.abs(v).sum()
    scale_l = ice.mass * np.abs(np.cross(x, v)).sum() + ice.moment_of_inertia * np.abs(w).sum()
    sim.run(10000)
    assert np.all(np.abs(sim.linear_momentum() - p0) <= 1e-12 * scale_p)
    assert np.linalg.norm(sim.angular_momentum() - l0) <= 1e-6 * scale_l
    assert len(sim.contacts()) >= len(bonds) - 2  # still a cluster


def _h20_scene(dt_factor):
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.0)
    r0 = model.radius
    x, bonds = random_tree(12, 3, r0, gap=model.constants.delta0)
    rng = np.random.default_rng(0)
    v = rng.normal(scale=0.3, size=x.shape)
    x = np.vstack([x, x.mean(axis=0) + [12 * r0, 0.4 * r0, 0]])
    v = np.vstack([v, [-8.0, 0, 0]])  # a projectile at 8 m/s
    w = rng.normal(scale=5e6, size=x.shape)
    led = EnergyLedger(every=int(round(500 / dt_factor)))
    sim = gf.Simulation(x, v, w, model=model, contacts=bonds, observers=[led], dt=dt_factor * model.default_dt())
    sim.run(int(round(100_000 / dt_factor)))
    return led.as_arrays()


def test_h20_energy_balance_with_yields_and_breaking():
    """k_n = 0: every loss is a yield, a snap-in or a snap-off; E_tot is constant to 1e-3 over 1e5
    steps, and the error is Verlet's O(dt^2) (it drops ~4x when dt halves)."""
    a = _h20_scene(1.0)
    for ch in ("normal", "sliding", "rolling"):
        assert a["dissipated_" + ch][-1] > 0, ch  # the scene exercises yields and breaking
    assert np.all(np.diff(a["dissipated_normal"]) >= 0)
    # relative to the energy the ledger carries: kinetic + |stored| + dissipated at the end
    scale = sum(abs(a[k][-1]) for k in a if k.startswith(("kinetic", "stored", "dissipated")))
    drift = np.max(np.abs(a["total"] - a["total"][0]))
    assert drift <= 1e-3 * scale
    b = _h20_scene(0.5)
    drift_half = np.max(np.abs(b["total"] - b["total"][0]))
    assert 3.0 <= drift / drift_half <= 5.5


def test_unseeded_overlapping_start_equals_seeded_start():
    """A pair that overlaps at t = 0 without ``contacts=`` is created at the first force pass. With no
    relative velocity its previous overlap is its current one: no damping rate delta/dt, no kick, no
    booked damping loss, so the run is bitwise the seeded run (ledger included)."""
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.1)
    c = model.constants
    x = [[0, 0, 0], [2 * c.r0 - 0.5 * c.delta0, 0, 0]]
    runs = []
    for contacts in ([(0, 1)], None):
        led = EnergyLedger(every=50)
        sim = gf.Simulation(x, model=model, contacts=contacts, observers=[led]).run(2000)
        runs.append((sim, led.as_arrays()))
    (a, la), (b, lb) = runs
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    assert lb["dissipated_damping"][0] == 0.0
    for k in la:
        assert np.array_equal(la[k], lb[k]), k


def test_unseeded_start_damping_rate_is_the_normal_velocity():
    """Created at t = 0 at equilibrium, separating at v_rel: the initial force pass has no step behind it, so the
    rate is 0 as for a seeded contact (it was delta/dt, 52 m/s here: a spurious kick). After one step
    the backward difference of Eq. 5's d delta/dt is the real normal velocity, -v_rel."""
    from granular_fw.contact.jkr_dt import H_RATE

    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.1)
    c = model.constants
    v_rel = 0.3
    x = [[0, 0, 0], [2 * c.r0 - c.delta0, 0, 0]]  # at the JKR equilibrium: no force yet
    v = [[-0.5 * v_rel, 0, 0], [0.5 * v_rel, 0, 0]]
    sim = gf.Simulation(x, v, model=model)
    sim.prime()
    assert sim.hist[sim.touching == 1][0, H_RATE] == 0.0
    sim.run(1)
    assert sim.hist[sim.touching == 1][0, H_RATE] == pytest.approx(-v_rel, rel=1e-3)
