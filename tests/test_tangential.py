"""model_spec H14-H18: sliding, rolling and twisting springs and their yields, by kinematics applied
directly to the pair kernel (no integrator)."""

import math

import numpy as np
import pytest

from kernel_harness import PairHarness


@pytest.fixture
def setup(ice):
    c = ice.constants
    d = 2 * c.r0 - c.delta0
    h = PairHarness(ice, ("normal", "sliding", "rolling", "twisting"))
    h((d, 0, 0), force_create=True)  # i at +x: n_c = +x, n_i = -x, n_j = +x
    assert np.allclose(h.ni, [-1, 0, 0]) and np.allclose(h.nj, [1, 0, 0])
    return h, c, d


def zeta_xi(h, c, n):
    dn = h.ni - h.nj
    zeta = c.r0 * (dn - np.dot(dn, n) * n)
    xi = c.reduced_radius * (h.ni + h.nj)
    return zeta, xi


def test_h14_counter_rotation_is_pure_rolling(setup):
    h, c, d = setup
    th = 1e-3
    f, ti, tj = h((d, 0, 0), th_i=(0, 0, th), th_j=(0, 0, -th))
    zeta, xi = zeta_xi(h, c, np.array([1.0, 0, 0]))
    assert np.linalg.norm(xi) == pytest.approx(c.r0 * math.sin(th), rel=1e-6)  # 2 R theta = r0 theta
    assert np.linalg.norm(zeta) < 1e-6 * c.r0 * th
    expected = -c.k_roll * c.reduced_radius**2 * 2 * math.sin(th) * math.cos(th)
    assert ti[2] == pytest.approx(expected, rel=1e-6)  # T_r,i = -2 k_r R^2 theta z
    assert ti[2] == pytest.approx(-2 * c.k_roll * c.reduced_radius**2 * th, rel=1e-6)
    assert np.allclose(tj, -ti, rtol=1e-6, atol=0)
    assert np.linalg.norm(f[1:]) < 1e-9 * c.critical_force  # no sliding force


def test_h14_single_and_co_rotation(ice):
    c = ice.constants
    d = 2 * c.r0 - c.delta0
    th = 1e-3
    n = np.array([1.0, 0, 0])
    h = PairHarness(ice)
    h((d, 0, 0), force_create=True)
    h((d, 0, 0), th_i=(0, 0, th))
    zeta, xi = zeta_xi(h, c, n)
    assert np.linalg.norm(xi) == pytest.approx(c.reduced_radius * th, rel=1e-6)
    assert np.linalg.norm(zeta) == pytest.approx(c.r0 * th, rel=1e-6)
    h = PairHarness(ice)
    h((d, 0, 0), force_create=True)
    h((d, 0, 0), th_i=(0, 0, th), th_j=(0, 0, th))
    zeta, xi = zeta_xi(h, c, n)
    assert np.linalg.norm(zeta) == pytest.approx(2 * c.r0 * th, rel=1e-6)
    assert np.linalg.norm(xi) < 1e-6 * c.r0 * th


def test_h15_sliding_spring(setup):
    h, c, d = setup
    s = 1e-10
    f, ti, tj = h((d, s, 0))
    dist = math.hypot(d, s)
    n = np.array([d, s, 0]) / dist
    zeta, xi = zeta_xi(h, c, n)
    assert np.linalg.norm(zeta) == pytest.approx(2 * c.r0 * s / dist, rel=1e-3)
    assert np.linalg.norm(zeta) == pytest.approx(s, rel=1e-2)
    assert np.linalg.norm(xi) < 1e-9 * s
    lam = -np.dot(h.ni - h.nj, n) * c.r0 / dist
    f_s = f - np.dot(f, n) * n  # tangential part of the force on i
    assert np.allclose(f_s, -c.k_slide * lam * (zeta - np.dot(zeta, n) * n), rtol=1e-3, atol=1e-6 * c.critical_force)
    assert f[1] < 0  # restoring


def test_h16_twisting(setup):
    h, c, d = setup
    omega = 1e6  # relative spin about n_c [rad/s]
    steps = 200
    for _ in range(steps):
        f, ti, tj = h((d, 0, 0), th_i=(omega * h.dt, 0, 0))
    phi = h.hist[0, h.model.history_fields.index("twist_angle")]
    assert phi == pytest.approx(omega * steps * h.dt, rel=1e-6)
    assert ti[0] == pytest.approx(-c.k_twist * phi, rel=1e-6)
    assert tj[0] == pytest.approx(c.k_twist * phi, rel=1e-6)


def test_h17_yields(ice):
    c = ice.constants
    d = 2 * c.r0 - c.delta0
    # sliding: push i tangentially to 5 xi_s in small increments
    h = PairHarness(ice)
    h((d, 0, 0), force_create=True)
    for s in np.linspace(0, 5 * c.xi_slide_crit, 200)[1:]:
        f, ti, tj = h((d, s, 0))
    n = np.array([d, s, 0]) / math.hypot(d, s)
    zeta, xi = zeta_xi(h, c, n)
    assert np.linalg.norm(zeta) == pytest.approx(c.xi_slide_crit, rel=1e-6)
    lam = -np.dot(h.ni - h.nj, n) * c.r0 / math.hypot(d, s)
    ft = f - np.dot(f, n) * n
    assert np.linalg.norm(ft) == pytest.approx(c.k_slide * lam * c.xi_slide_crit, rel=1e-6)
    assert h.dissipated("sliding") > 0
    # rolling: counter-rotate to 5 xi_crit
    h = PairHarness(ice)
    h((d, 0, 0), force_create=True)
    dth = 5 * c.xi_roll_crit / c.r0 / 200
    for _ in range(200):
        f, ti, tj = h((d, 0, 0), th_i=(0, 0, dth), th_j=(0, 0, -dth))
    zeta, xi = zeta_xi(h, c, np.array([1.0, 0, 0]))
    assert np.linalg.norm(xi) == pytest.approx(c.xi_roll_crit, rel=1e-6)
    assert np.linalg.norm(ti) == pytest.approx(4 * c.critical_force * c.xi_roll_crit, rel=1e-3)
    assert h.dissipated("rolling") > 0
    # twisting: both signs clipped
    for sign in (1, -1):
        h = PairHarness(ice)
        h((d, 0, 0), force_create=True)
        for _ in range(100):
            f, ti, tj = h((d, 0, 0), th_i=(sign * 3 * c.phi_twist_crit / 100, 0, 0))
        assert ti[0] == pytest.approx(-sign * c.k_twist * c.phi_twist_crit, rel=1e-12)
        assert h.dissipated("twisting") > 0


def test_h18_quarter_roll_costs_t19_rolling_energy(ice):
    """Roll i without slip a quarter turn around a fixed j: the centre sweeps 90 degrees, the body of i
    turns 180. Dissipation k_r xi_c (pi r0/2 - xi_c) = 4.713e-16 J ~ 6 pi^2 gamma r0 xi_c (T19 Eq. 1),
    twice W07's 6 pi^2 gamma R xi_c: the factor 2 of model_spec I.3."""
    c = ice.constants
    d = 2 * c.r0
    h = PairHarness(ice)
    h((d, 0, 0), force_create=True)
    m = 4000
    dtheta = 0.5 * math.pi / m
    for k in range(1, m + 1):
        a = k * dtheta
        h((d * math.cos(a), d * math.sin(a), 0), th_i=(0, 0, 2 * dtheta))
    e = h.dissipated("rolling")
    assert e == pytest.approx(4.713e-16, rel=0.01)
    assert e == pytest.approx(c.rolling_energy, rel=0.01)
    assert e == pytest.approx(2 * c.rolling_energy_w07, rel=0.01)
    assert h.dissipated("sliding") < 1e-3 * e  # no slip
