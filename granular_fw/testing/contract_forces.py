"""The declaration and force checks of the ContactModel contract, from ``test_declarations`` to
``test_seeded_contact_rounding`` (see contracts.py for the whole list), and the force read-outs they use.

Separate from contracts.py, which holds the energy, history, compilation and validation checks with the
settings, fixtures and scene helpers: :class:`ForceChecks` is a base class of ``ContactModelContract``
(pytest runs a base class's tests first, so the order of the suite is unchanged). Subclass
``ContactModelContract``, not this; contracts.py re-exports ``gathered_forces`` and
``contact_torque_imbalance``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given

from .. import registry
from ..contact.base import ContactModel
from .strategies import Cluster, random_rotation, separated_pairs

__all__ = ["ForceChecks", "gathered_forces", "contact_torque_imbalance"]


def gathered_forces(sim):
    """Per-particle force and torque rebuilt from the per-contact rows: +fc on i, -fc on j."""
    sel = sim.touching != 0
    pi, pj = sim.pi[sel], sim.pj[sel]
    f = np.zeros_like(sim.f)
    t = np.zeros_like(sim.tau)
    np.add.at(f, pi, sim.fc[sel])
    np.add.at(f, pj, -sim.fc[sel])
    np.add.at(t, pi, sim.ti[sel])
    np.add.at(t, pj, sim.tj[sel])
    return f, t


def contact_torque_imbalance(sim):
    """max over contacts of |(x_i - x_j) x F + T_i + T_j| / (|x_i - x_j| |F| + |T_i| + |T_j|)."""
    sel = sim.touching != 0
    if not np.any(sel):
        return 0.0
    pairs = np.stack([sim.pi[sel], sim.pj[sel]], axis=1)
    r = sim.separations(pairs)
    fc, ti, tj = sim.fc[sel], sim.ti[sel], sim.tj[sel]
    net = np.cross(r, fc) + ti + tj
    scale = (np.linalg.norm(r, axis=1) * np.linalg.norm(fc, axis=1) + np.linalg.norm(ti, axis=1)
             + np.linalg.norm(tj, axis=1))
    scale = np.maximum(scale, 1e-300)
    return float(np.max(np.linalg.norm(net, axis=1) / scale))


def _assert_close(a, b, scale, tol, what):
    err = float(np.max(np.abs(np.asarray(a) - np.asarray(b)), initial=0.0))
    assert err <= tol * scale, f"{what}: max difference {err:.3e} exceeds {tol:g} x {scale:.3e}"


class ForceChecks:
    """The declaration, momentum, range and symmetry checks of ``ContactModelContract``. They use its
    settings (``velocity_scale``, ``pull_speed``, the tolerances) and helpers (``hypothesis_settings``,
    ``cluster_strategy``, ``simulate``), so they run only through a subclass of it."""

    # ------------------------------------------------------------------ static declarations
    def test_declarations(self, model):
        cls = type(model)
        assert isinstance(model, ContactModel), f"{cls.__name__} does not derive from ContactModel"
        assert "normal" in cls.effects, "effects must include 'normal'"
        assert len(set(cls.effects)) == len(cls.effects), f"duplicate effects {cls.effects}"
        for name in ("history_fields", "dissipation_channels", "stored_channels"):
            v = getattr(cls, name)
            assert len(set(v)) == len(v), f"duplicate names in {name}: {v}"
        assert model.radius > 0 and math.isfinite(model.radius)
        assert model.mass > 0 and math.isfinite(model.mass)
        assert model.moment_of_inertia > 0
        assert model.interaction_range() >= 2.0 * model.radius, "interaction_range() < 2 r0: contacts would never act"
        assert 0 < model.default_dt() <= model.max_stable_dt(), (
            f"default_dt {model.default_dt():.3g} s must lie in (0, max_stable_dt = {model.max_stable_dt():.3g} s]")
        values = model.param_values()
        bad = {k: v for k, v in values.items() if not (isinstance(v, float) and math.isfinite(v))}
        assert not bad, f"param_values must be finite floats (ints or NaN change numba types / break): {bad}"
        assert tuple(model.params()) == tuple(values.values())
        with pytest.raises(ValueError, match="normal"):
            model.check_effects([e for e in cls.effects if e != "normal"])
        if cls.name and cls.name in registry.available("contact_models"):
            assert registry.get_class("contact_models", cls.name) is cls, (
                f"registry name {cls.name!r} resolves to another class")

    # ------------------------------------------------------------------ momentum
    def test_newton_third_law(self, model):
        @self.hypothesis_settings()
        @given(self.cluster_strategy(model))
        def check(cluster):
            sim = self.simulate(model, cluster)
            p0 = sim.linear_momentum()
            pscale = model.mass * float(np.sum(np.linalg.norm(cluster.velocities, axis=1))) + 1e-300
            for _ in range(4):
                sim.run(50)
                f, t = gathered_forces(sim)
                fscale = float(np.max(np.abs(sim.fc), initial=0.0)) + 1e-300
                tscale = float(np.max(np.abs(np.concatenate([sim.ti, sim.tj])), initial=0.0)) + 1e-300
                _assert_close(sim.f, f, fscale, 1e-12, "per-particle force != +fc on i, -fc on j")
                _assert_close(sim.tau, t, tscale, 1e-12, "per-particle torque != ti on i + tj on j")
                assert np.all(np.isfinite(sim.fc)), "non-finite contact force"
                total = np.abs(sim.f.sum(axis=0)).max()
                assert total <= 1e-12 * fscale * sim.n, f"sum of forces {total:.3e} N is not zero"
                _assert_close(sim.linear_momentum(), p0, pscale, self.momentum_tolerance,
                              "total linear momentum drifted")

        check()

    def test_angular_momentum(self, model):
        @self.hypothesis_settings()
        @given(self.cluster_strategy(model))
        def check(cluster):
            sim = self.simulate(model, cluster)
            m, inertia = model.mass, model.moment_of_inertia
            lscale = float(np.sum(m * np.linalg.norm(cluster.positions, axis=1) * np.linalg.norm(cluster.velocities, axis=1)
                                  + inertia * np.linalg.norm(cluster.spins, axis=1))) + 1e-300
            l0 = sim.angular_momentum()
            worst = contact_torque_imbalance(sim)
            for _ in range(4):
                sim.run(500)
                worst = max(worst, contact_torque_imbalance(sim))
            assert worst <= 1e-9, (
                f"per-contact torque imbalance |r x F + T_i + T_j| / scale = {worst:.3e}: the torques do not "
                "balance the force couple (lever arm?)")
            drift = float(np.max(np.abs(sim.angular_momentum() - l0)))
            assert drift <= self.angular_momentum_tolerance * lscale, (
                f"angular momentum drift {drift / lscale:.3e} (relative) over 2000 steps")

        check()

    # ------------------------------------------------------------------ range
    def test_zero_force_beyond_range(self, model):
        r0, dt = model.radius, model.default_dt()
        reach = model.interaction_range()
        skin = 0.1 * r0  # the Simulation default: these pairs are in the neighbour list
        margin = 0.01 * r0
        steps = 20
        speed = 0.2 * margin / (steps * dt)

        @self.hypothesis_settings()
        @given(separated_pairs(r0, reach + margin, reach + 0.9 * skin, speed=speed))
        def check(cluster):
            sim = self.simulate(model, cluster)
            assert len(sim.pi) == 1, "the pair should be in the neighbour list (within range + skin)"
            for _ in range(4):
                assert len(sim.contacts()) == 0, "contact made beyond interaction_range()"
                assert np.all(sim.f == 0.0) and np.all(sim.tau == 0.0), (
                    f"force {sim.f[0]} N / torque {sim.tau[0]} N m between monomers farther apart than "
                    f"interaction_range() = {reach:.6g} m")
                sim.run(steps // 4)

        check()

    def test_contact_released_beyond_range(self, model):
        r0 = model.radius
        reach = model.interaction_range()
        v = self.pull_speed or 20.0 * self.velocity_scale
        rng = np.random.default_rng(1)
        for _ in range(3):
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            x = np.array([r0 * u, -r0 * u])
            vel = np.array([0.5 * v * u, -0.5 * v * u])
            cl = Cluster(x, vel, np.zeros((2, 3)), np.array([[0, 1]]))
            sim = self.simulate(model, cl)
            assert len(sim.contacts()) == 1, "a seeded contact at d = 2 r0 was not created"
            for _ in range(100000):
                sim.run(1)
                if np.linalg.norm(sim.x[0] - sim.x[1]) > reach:
                    break
            else:
                pytest.fail(f"the pair did not separate at {v} m/s; set a larger pull_speed")
            sim.run(2)
            assert len(sim.contacts()) == 0, f"contact still listed at d > interaction_range() = {reach:.6g} m"
            assert np.all(sim.f == 0.0) and np.all(sim.tau == 0.0), (
                f"force {sim.f[0]} N acts beyond interaction_range() = {reach:.6g} m")

    # ------------------------------------------------------------------ symmetry
    def test_swap_symmetry(self, model):
        @self.hypothesis_settings()
        @given(self.cluster_strategy(model, max_size=30))
        def check(cluster):
            rng = np.random.default_rng(cluster.seed)
            perm = rng.permutation(cluster.n)
            if cluster.n == 2 or rng.random() < 0.5:
                perm = np.arange(cluster.n)[::-1].copy()  # every pair swaps its roles i <-> j
            a = self.simulate(model, cluster, 300)
            b = self.simulate(model, cluster.permuted(perm), 300)
            fs = float(np.max(np.abs(a.f), initial=0.0)) + 1e-300
            ts = float(np.max(np.abs(a.tau), initial=0.0)) + 1e-300
            _assert_close(b.x, a.x[perm], model.radius, 1e-9, "positions after renumbering")
            _assert_close(b.f, a.f[perm], fs, 1e-7, "forces after renumbering")
            _assert_close(b.tau, a.tau[perm], ts, 1e-7, "torques after renumbering")
            ea, eb = a.energies(), b.energies()
            es = max(abs(v) for v in ea.values()) + 1e-300
            for key in ea:
                _assert_close(eb[key], ea[key], es, 1e-7, f"energy {key} after renumbering")

        check()

    def test_frame_invariance(self, model):
        @self.hypothesis_settings()
        @given(self.cluster_strategy(model, max_size=30))
        def check(cluster):
            rng = np.random.default_rng(cluster.seed + 1)
            q = random_rotation(rng)
            shift = rng.normal(size=3) * 10 * model.radius
            a = self.simulate(model, cluster, 300)
            b = self.simulate(model, cluster.transformed(q, shift), 300)
            fs = float(np.max(np.abs(a.f), initial=0.0)) + 1e-300
            ts = float(np.max(np.abs(a.tau), initial=0.0)) + 1e-300
            _assert_close(b.x, a.x @ q.T + shift, model.radius, 1e-8, "positions in the rotated frame")
            _assert_close(b.f, a.f @ q.T, fs, 1e-6, "forces in the rotated frame")
            _assert_close(b.tau, a.tau @ q.T, ts, 1e-6, "torques in the rotated frame")
            ea, eb = a.energies(), b.energies()
            es = max(abs(v) for v in ea.values()) + 1e-300
            for key in ea:
                _assert_close(eb[key], ea[key], es, 1e-6, f"energy {key} in the rotated frame")

        check()

    def test_seeded_contact_rounding(self, model):
        """A seeded contact at d = 2 r0 must not depend on whether d rounds to just below or just above
        2 r0 (hit-and-stick aggregates seed millions of such contacts)."""
        r0, v = model.radius, self.velocity_scale
        for vn, what in ((0.3 * v, "approaching"), (-0.3 * v, "separating")):
            out = []
            for eps in (-1e-13, 1e-13):
                x = np.array([[0.0, 0.0, 0.0], [2 * r0 * (1 + eps), 0.0, 0.0]])
                vel = np.array([[vn, 0.3 * v, 0.0], [-vn, 0.0, 0.0]])
                sim = self.simulate(model, Cluster(x, vel, np.zeros((2, 3)), np.array([[0, 1]])), 50, every=1)
                out.append(sim)
            a, b = out
            label = f"of a seeded, {what} contact at d = 2 r0 (1 -/+ 1e-13)"
            fs = float(np.max(np.abs(a.f), initial=0.0)) + 1e-300
            _assert_close(b.f, a.f, fs, 1e-6, "forces " + label)
            ra, rb = a.observers[0].as_arrays(), b.observers[0].as_arrays()
            es = max(float(np.max(np.abs(ra[k]))) for k in ra if k not in ("step", "time")) + 1e-300
            for key in ra:
                if key not in ("step", "time"):
                    _assert_close(rb[key], ra[key], es, 1e-6, f"ledger {key} " + label)
