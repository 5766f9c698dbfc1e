"""Hypothesis properties of the engine + JKR-DT on random small clusters (2-50 monomers in contact)."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger
from conftest import random_tree

MODEL = gf.JKRDominikTielens(material="ice", damping_coefficient=0.01)
R0 = MODEL.radius
DELTA0 = MODEL.constants.delta0


def cluster(n, seed, vscale=0.2, wscale=2e6, gap=DELTA0):
    x, bonds = random_tree(n, seed, R0, gap=gap)
    rng = np.random.default_rng(seed + 1000)
    return x, rng.normal(scale=vscale, size=x.shape), rng.normal(scale=wscale, size=x.shape), bonds


clusters = st.tuples(st.integers(2, 50), st.integers(0, 10_000))


def pair_rows(sim):
    sel = sim.touching != 0
    return sim.pi[sel], sim.pj[sel], sim.fc[sel], sim.ti[sel], sim.tj[sel]


@given(clusters)
def test_newton_third_law_and_momenta(c):
    n, seed = c
    x, v, w, bonds = cluster(n, seed)
    sim = gf.Simulation(x, v, w, model=MODEL, contacts=bonds)
    p0 = sim.linear_momentum()
    l0 = sim.angular_momentum()
    sim.run(300)
    # per contact: force on j is -force on i (by construction); torques balance the moment of the pair force
    i, j, f, ti, tj = pair_rows(sim)
    r = sim.separations(np.stack([i, j], 1))
    moment = np.cross(r, f) + ti + tj
    scale_t = np.abs(np.cross(r, f)).max(initial=0) + np.abs(ti).max(initial=0) + 1e-300
    assert np.all(np.abs(moment) <= 1e-9 * scale_t)
    assert np.allclose(sim.f.sum(axis=0), 0.0, atol=1e-12 * np.abs(sim.f).sum() + 1e-300)
    scale_p = MODEL.mass * np.abs(v).sum()
    assert np.all(np.abs(sim.linear_momentum() - p0) <= 1e-12 * scale_p)
    scale_l = MODEL.mass * np.abs(np.cross(x, v)).sum() + MODEL.moment_of_inertia * np.abs(w).sum()
    assert np.linalg.norm(sim.angular_momentum() - l0) <= 1e-8 * scale_l


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@given(clusters, st.floats(-1e-5, 1e-5), st.integers(0, 99))
def test_invariance_translation_rotation_image(c, shift, rseed):
    n, seed = c
    x, v, w, bonds = cluster(n, seed)

    def run(x, v, w, boundary="open"):
        sim = gf.Simulation(x, v, w, model=MODEL, contacts=bonds, boundary=boundary, observers=[EnergyLedger(every=50)])
        sim.run(50)
        e = sim.energies()
        return sim, e

    s0, e0 = run(x, v, w)
    fscale = MODEL.constants.critical_force
    # translation
    s1, e1 = run(x + shift, v, w)
    assert np.allclose(s1.f, s0.f, rtol=0, atol=1e-6 * fscale)
    assert e1["total"] == pytest.approx(e0["total"], rel=1e-6, abs=1e-6 * abs(e0["stored_normal"]))
    # rotation (forces, torques rotate; energies unchanged)
    q = _rotation(rseed)
    s2, e2 = run(x @ q.T, v @ q.T, w @ q.T)
    assert np.allclose(s2.f, s0.f @ q.T, rtol=0, atol=1e-6 * fscale)
    assert np.allclose(s2.tau, s0.tau @ q.T, rtol=0, atol=1e-6 * fscale * R0)
    assert e2["total"] == pytest.approx(e0["total"], rel=1e-6, abs=1e-6 * abs(e0["stored_normal"]))
    # periodic image shift: a big periodic box, the cluster moved by whole box lengths per particle
    L = 4 * (np.ptp(x, axis=0).max() + 10 * R0)
    box = gf.Periodic((L, L, L))
    s3, e3 = run(x, v, w, box)
    kshift = np.random.default_rng(rseed).integers(-2, 3, size=x.shape) * L
    s4, e4 = run(x + kshift, v, w, box)
    assert np.allclose(s4.f, s3.f, rtol=0, atol=1e-6 * fscale)
    assert np.allclose(s3.f, s0.f, rtol=0, atol=1e-6 * fscale)
    assert e4["total"] == pytest.approx(e3["total"], rel=1e-6, abs=1e-6 * abs(e0["stored_normal"]))


def _drift(dt_factor, x, v, w, bonds):
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.0)
    led = EnergyLedger(every=int(20 / dt_factor))
    sim = gf.Simulation(x, v, w, model=model, contacts=bonds, observers=[led], dt=dt_factor * model.default_dt())
    sim.run(int(2000 / dt_factor))
    a = led.as_arrays()
    assert sum(a[k][-1] for k in a if k.startswith("dissipated") and k != "dissipated_normal") == 0.0  # elastic
    return np.max(np.abs(a["total"] - a["total"][0]))


@given(st.integers(3, 20), st.integers(0, 1000))
def test_energy_conserved_to_order_dt2_without_dissipation(n, seed):
    # small amplitude: no yield, no make or break: an elastic, conservative cluster
    x, v, w, bonds = cluster(n, seed, vscale=0.01, wscale=1e4)
    d1 = _drift(1.0, x, v, w, bonds)
    d2 = _drift(0.5, x, v, w, bonds)
    assert 3.0 <= d1 / d2 <= 5.5


@given(clusters)
def test_ledger_closes_with_all_dissipation(c):
    n, seed = c
    x, v, w, bonds = cluster(n, seed, vscale=1.0, wscale=2e7)
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.3)
    led = EnergyLedger(every=100)
    sim = gf.Simulation(x, v, w, model=model, contacts=bonds, observers=[led])
    sim.run(3000)
    a = led.as_arrays()
    scale = sum(abs(a[k][-1]) for k in a if k.startswith(("kinetic", "stored", "dissipated")))
    assert a["dissipated_damping"][-1] > 0
    for k in a:
        if k.startswith("dissipated"):
            assert np.all(np.diff(a[k]) >= -1e-30), k
    assert np.max(np.abs(a["total"] - a["total"][0])) <= 2e-3 * scale


@given(clusters)
def test_history_survives_rebuilds(c):
    n, seed = c
    x, v, w, bonds = cluster(n, seed, vscale=2.0, wscale=2e7)
    runs = []
    for skin in (0.002 * R0, 2.0 * R0):
        sim = gf.Simulation(x, v, w, model=MODEL, contacts=bonds, skin=skin)
        sim.run(1500)
        runs.append(sim)
    small, big = runs
    assert small.counters[1] > 5 * big.counters[1]  # many more rebuilds with the tiny skin
    assert np.allclose(small.x, big.x, rtol=0, atol=1e-12 * R0)
    assert np.allclose(small.w, big.w, rtol=1e-9, atol=1e-9 * np.abs(big.w).max())
    hs, hb = small.contact_history(), big.contact_history()
    assert np.array_equal(hs["i"], hb["i"]) and np.array_equal(hs["j"], hb["j"])
    for k in hs:
        assert np.allclose(hs[k], hb[k], rtol=1e-9, atol=1e-12), k


def test_stretched_contact_history_survives_rebuild():
    """A contact stretched to 2 r0 < d < 2 r0 + delta_c keeps its pointers across a rebuild."""
    c = MODEL.constants
    x = np.array([[0, 0, 0], [2 * c.r0 + 0.5 * c.delta_c, 0, 0]])
    sim = gf.Simulation(x, None, [[0, 0, 1e6], [0, 0, 0]], model=MODEL, contacts=[(0, 1)], skin=1e-3 * c.r0)
    sim.run(200)
    assert sim.counters[1] >= 1 and len(sim.contacts()) == 1
    ni = sim.contact_history()["pointer_i_x"]
    assert np.all(np.abs(ni + 1) > 0)  # pointers exist (not reset to the creation state)
    h = sim.contact_history()
    pointer = np.array([h["pointer_i_x"][0], h["pointer_i_y"][0], h["pointer_i_z"][0]])
    assert abs(pointer[1]) > 1e-6  # rotated by the spin, not re-created along n_c


@given(st.floats(-0.49, 0.49), st.floats(-0.49, 0.49))
def test_straddling_contact_equals_unwrapped(fy, fz):
    c = MODEL.constants
    L = 20 * c.r0
    d = 2 * c.r0 - 0.3 * c.delta0
    dirn = np.array([1.0, 0.3, -0.2])
    dirn /= np.linalg.norm(dirn)
    v = [[0.3, -0.1, 0.2], [-0.2, 0.1, 0.0]]
    w = [[1e6, 0, 2e6], [0, -1e6, 0]]
    centre = np.array([0.0, fy * L, fz * L])
    inside = np.array([centre, centre + d * dirn])
    straddle = inside + np.array([0.5 * L - 0.5 * d * dirn[0], 0, 0])  # across the +x face
    out = []
    for xs in (inside, straddle):
        sim = gf.Simulation(xs, v, w, model=MODEL, boundary=gf.Periodic((L, L, L)), contacts=[(0, 1)])
        sim.run(100)
        out.append(sim)
    assert np.allclose(out[0].f, out[1].f, rtol=1e-7, atol=1e-9 * c.critical_force)
    assert np.allclose(out[0].tau, out[1].tau, rtol=1e-7, atol=1e-9 * c.critical_force * c.r0)
