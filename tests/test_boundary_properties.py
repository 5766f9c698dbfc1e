"""Issue 13: invariants under periodic, compressing and moving boundaries, as hypothesis properties on
small scenes: momentum conservation in a periodic box, Galilean invariance of the forces, the
CompressingPeriodic remap, and bitwise restart under compressing and moving boundaries."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import granular_fw as gf

R0 = 1e-7
L = 12 * R0


def _ring(rng, n=6):
    """A closed ring of n monomers plus a free one, with random velocities and spins."""
    ang = 2 * np.pi * np.arange(n) / n
    rad = 2 * R0 / (2 * np.sin(np.pi / n))
    x = np.c_[rad * np.cos(ang), rad * np.sin(ang), np.zeros(n)]
    x = np.vstack([x, [[0.0, 0.0, 4.5 * R0]]])
    v = rng.normal(0, 0.3, x.shape)
    w = rng.normal(0, 3e6, x.shape)
    return x, v, w, [(i, (i + 1) % n) for i in range(n)]


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_momentum_conserved_in_a_periodic_box(seed):
    rng = np.random.default_rng(seed)
    x, v, w, c = _ring(rng)
    v -= v.mean(axis=0) - rng.normal(0, 0.2, 3)  # some net drift, crossing the faces
    sim = gf.Simulation(x, velocities=v, spins=w, boundary=gf.Periodic((L, L, L)), contacts=c)
    p0 = sim.linear_momentum()
    sim.run(3000)
    scale = sim.model.mass * np.abs(v).max() * len(x)
    assert np.allclose(sim.linear_momentum(), p0, rtol=0, atol=1e-12 * scale)


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 10_000), boost=st.tuples(*[st.floats(-3, 3)] * 3))
def test_forces_are_galilean_invariant(seed, boost):
    """A uniform velocity added to every monomer leaves every relative motion, so every force, the same
    (to round-off: positions differ by V t)."""
    rng = np.random.default_rng(seed)
    x, v, w, c = _ring(rng)
    a = gf.Simulation(x, velocities=v, spins=w, boundary=gf.Periodic((L, L, L)), contacts=c)
    b = gf.Simulation(x, velocities=v + np.asarray(boost), spins=w, boundary=gf.Periodic((L, L, L)), contacts=c)
    a.run(400)
    b.run(400)
    fs = np.abs(a.f).max()
    assert np.allclose(a.f, b.f, rtol=0, atol=1e-6 * fs)
    assert np.allclose(a.w, b.w, rtol=1e-6, atol=1e-6 * np.abs(w).max())


def test_compressing_box_remap():
    """A monomer wrapping across a face of a box compressing at rate s (dL/dt = s L) comes back with its
    velocity remapped by the image velocity s L (K13b), so its velocity relative to the moving face is kept."""
    s = -1e7  # 1/s
    box = gf.CompressingPeriodic((L, L, L), strain_rate=s)
    x = np.array([[0.5 * L - 1e-12, 0.0, 0.0]])
    sim = gf.Simulation(x, velocities=[[2.0, 0.0, 0.0]], boundary=box)
    sim.run(1)
    assert sim.x[0, 0] < 0  # it wrapped
    edge = sim.box_lengths[0]
    assert sim.v[0, 0] == pytest.approx(2.0 - s * edge, rel=1e-3)


@pytest.mark.parametrize("which", ["compressing", "moving"])
def test_restart_is_bitwise_under_moving_boundaries(which, tmp_path):
    rng = np.random.default_rng(3)
    x, v, w, c = _ring(rng)
    box = (gf.CompressingPeriodic((L, L, L), strain_rate=-2e6) if which == "compressing"
           else gf.MovingPeriodic((L, L, L), boundary_speed=0.5))

    def make():
        return gf.Simulation(x, velocities=v, spins=w, boundary=box, contacts=c)

    ref = make().run(2000)
    cut = make().run(700)
    cut.checkpoint(tmp_path / "c.h5")
    res = make()
    res.restore(tmp_path / "c.h5")
    res.run(1300)
    for name in ("x", "v", "w", "box"):
        assert np.array_equal(getattr(ref, name), getattr(res, name)), name


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), vb=st.floats(0.05, 2.0))
def test_momentum_across_the_moving_faces(seed, vb):
    """Moving x faces (T19 Eq. 12) remap only v_x of a wrapping monomer: the y and z momenta stay
    conserved, and the x momentum changes only by 2 v_b m per wrap, signed by the face crossed."""
    rng = np.random.default_rng(seed)
    x, v, w, c = _ring(rng)
    v[:, 0] += 20.0  # drift across the x faces: every monomer wraps within the run
    sim = gf.Simulation(x, velocities=v, spins=w, boundary=gf.MovingPeriodic((L, L, L), boundary_speed=vb),
                        contacts=c)
    p0 = sim.linear_momentum()
    scale = sim.model.mass * np.abs(v).max() * len(x)
    sim.run(2000)
    p = sim.linear_momentum()
    assert np.allclose(p[1:], p0[1:], rtol=0, atol=1e-12 * scale)
    jumps = (p[0] - p0[0]) / (2 * vb * sim.model.mass)
    assert abs(jumps - round(jumps)) < 1e-6 and round(jumps) != 0


# --- the Boundary owns space (issue 10): minimum image, edges, volume and motion in one place -------
@settings(max_examples=50, deadline=None)
@given(d=st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3),
       edges=st.lists(st.floats(1.0, 7.0), min_size=3, max_size=3))
def test_minimum_image_is_the_nearest_image(d, edges):
    box = gf.Periodic(tuple(e * R0 for e in edges)).initial_box(np.zeros((1, 3)))
    L = np.array(edges) * R0
    d = np.array(d) * R0
    m = gf.Periodic.minimum_image(box, d)
    # in the half-open cell [-L/2, L/2) (up to rounding at the face), and an image of d
    assert np.all(np.abs(m) <= 0.5 * L * (1 + 1e-12))
    k = (d - m) / L
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_open_axes_keep_the_separation_and_have_no_volume():
    box = gf.Open().initial_box(np.zeros((1, 3)))
    d = np.array([[3.0, -7.0, 1e3]]) * R0
    assert np.array_equal(gf.Open.minimum_image(box, d), d)
    assert np.all(np.isinf(gf.Open.edges(box))) and gf.Open.periodic_axes(box) == (False, False, False)
    with pytest.raises(ValueError, match="fully periodic"):
        gf.Open.volume(box)


def test_motion_set_stop_and_restore_drive_the_box():
    """A protocol moves the box only through the boundary: dL/dt = speed + strain_rate L per step."""
    x = np.array([[0.0, 0.0, 0.0]])
    sim = gf.Simulation(x, model=gf.JKRDominikTielens(), boundary=gf.Periodic((L, L, L)))
    b = sim.boundary
    b.set_motion(sim.box, speed=(2e-2, 0.0, 0.0), strain_rate=(0.0, -1e5, 0.0))
    e0 = b.edges(sim.box).copy()
    sim.run(10)
    e1 = b.edges(sim.box)
    # x: constant speed; y: exponential shrink at the strain rate; z: fixed
    assert e1[0] == pytest.approx(e0[0] + 10 * 2e-2 * sim.dt, rel=1e-12)
    assert e1[1] == pytest.approx(e0[1] * (1 - 1e5 * sim.dt) ** 10, rel=1e-12)
    assert e1[2] == e0[2]
    assert b.volume(sim.box) == pytest.approx(np.prod(e1), rel=1e-15)
    m = b.motion(sim.box)
    assert m["image_velocity"][0] == pytest.approx(2e-2) and m["image_velocity"][1] < 0
    b.stop(sim.box)
    sim.run(5)
    assert np.array_equal(b.edges(sim.box), e1)
    b.restore_motion(sim.box, m)
    assert np.array_equal(b.motion(sim.box)["strain_rate"], m["strain_rate"])
