"""model_spec H4-H7: JKR special points, energies, dU/ddelta = F, the delta -> a inversion."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from granular_fw.contact.jkr_dt import X_BREAK, jkr_root, normal_energy, normal_force


@pytest.fixture(scope="module")
def pc(ice):
    return ice.params(), ice.constants


def F(p, delta):
    return normal_force(p, jkr_root(p, delta, 1.0))


def U(p, delta):
    return normal_energy(p, jkr_root(p, delta, 1.0))


def test_h4_special_points(pc):
    p, c = pc
    fc = c.critical_force
    assert abs(F(p, c.delta0)) / fc < 1e-9  # F(a0) = 0
    assert F(p, 0.0) / fc == pytest.approx(-8 / 9, abs=1e-9)
    assert F(p, -c.delta_c) / fc == pytest.approx(-5 / 9, abs=1e-9)
    u = 2 ** (-2 / 3)  # maximum attraction: delta/delta0 = 3u^2 - 2u^(1/2) = -0.396850
    dmin = (3 * u**2 - 2 * u**0.5) * c.delta0
    assert dmin / c.delta0 == pytest.approx(-0.396850, abs=1e-6)
    assert F(p, dmin) / fc == pytest.approx(-1.0, abs=1e-9)
    # it is the minimum: neighbours are less attractive
    grid = np.linspace(-c.delta_c, 0.2 * c.delta0, 4001)
    fmin = min(F(p, d) for d in grid)
    assert fmin / fc == pytest.approx(-1.0, abs=1e-6)
    assert 6 / 5 * fc / c.delta0 == pytest.approx(55.4, rel=1e-3)  # stiffness at equilibrium, B.1


def test_h5_energies(pc):
    p, c = pc
    e = c.critical_force * c.delta_c
    assert U(p, c.delta0) / e == pytest.approx(-1.453696, abs=1e-6)
    assert U(p, 0.0) / e == pytest.approx(-0.846614, abs=1e-6)
    assert U(p, -c.delta_c) / e == pytest.approx(4 / 45, abs=1e-6)
    assert (U(p, -c.delta_c) - U(p, c.delta0)) / e == pytest.approx(1.542585, abs=1e-6)
    # cycle loss: snap-in -U(0) plus snap-off U(-delta_c)
    assert (-U(p, 0.0) + U(p, -c.delta_c)) / e == pytest.approx(0.935503, abs=1e-6)
    assert c.breaking_energy / e == pytest.approx(1.542585, abs=1e-6)


def test_h6_force_is_energy_gradient(pc):
    p, c = pc
    for delta in np.concatenate([-c.delta_c * (1 - np.logspace(-3, -1, 5)), np.linspace(-0.9 * c.delta_c, 10 * c.delta0, 57)]):
        # the branch has a square-root end at -delta_c: keep the stencil inside it
        h = min(1e-5 * c.delta0, 1e-2 * (delta + c.delta_c))
        fd = (8 * (U(p, delta + h) - U(p, delta - h)) - (U(p, delta + 2 * h) - U(p, delta - 2 * h))) / (12 * h)
        assert fd == pytest.approx(F(p, delta), rel=1e-6, abs=1e-6 * c.critical_force)


@given(st.floats(-1.0, 20.0), st.floats(0.0, 3.0))
def test_h7_inversion(pc, t, warm):
    p, c = pc
    delta = t * c.delta0
    if delta < -c.delta_c:
        delta = -c.delta_c
    x = jkr_root(p, delta, warm)
    assert x >= X_BREAK  # stable branch u >= 6^(-2/3)
    resid = c.delta0 * (3 * x**4 - 2 * x) - delta
    assert abs(resid) <= 1e-12 * max(abs(delta), c.delta0)
    # same root from any warm start
    assert x == pytest.approx(jkr_root(p, delta, 1.0), rel=1e-9 if delta > -0.99 * c.delta_c else 1e-5)
