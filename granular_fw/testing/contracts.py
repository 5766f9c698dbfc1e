"""The contract every ContactModel must honour, as a pytest class to subclass.

A plugin author writes (pandas ``BaseExtensionTests`` style)::

    import pytest
    from granular_fw.testing.contracts import ContactModelContract

    class TestMyModel(ContactModelContract):
        velocity_scale = 1.0                      # typical impact speed [m/s] of the model's regime
        bad_parameters = [(dict(friction=-1.0), "friction")]

        @pytest.fixture(scope="class")
        def model(self):
            return MyModel(material="ice")

and ``pytest`` runs every check below against the model through the real engine (open boundary,
velocity Verlet, all of ``model.effects`` compiled in, the energy ledger on). All scenes share one
compiled step, so the suite costs one numba compile of the model (about 20 s) plus a few seconds.

Checks (each can fail; the assertion message says what broke):

* ``test_declarations``: ClassVars and scales are consistent (channels, history, dt bounds, params).
* ``test_newton_third_law``: per-contact forces act equal and opposite (the gathered per-particle
  forces equal +fc on i and -fc on j), sum to zero, and total linear momentum is conserved to
  round-off on random clusters.
* ``test_angular_momentum``: per contact (x_i - x_j) x F + T_i + T_j = 0, and the orbital plus spin
  angular momentum of a free cluster drifts by <= ``angular_momentum_tolerance`` over 2000 steps.
* ``test_zero_force_beyond_range`` and ``test_contact_released_beyond_range``: no force between
  pairs farther apart than ``interaction_range()``, whether they never touched or were pulled apart.
* ``test_swap_symmetry`` and ``test_frame_invariance``: renumbering the particles permutes the
  forces; a rigid rotation plus translation of the scene rotates them.
* ``test_seeded_contact_rounding``: a contact seeded at d = 2 r0 behaves the same whether d rounds to
  just below or just above 2 r0.
* ``test_dissipation_monotone_collisions`` / ``_clusters`` / ``_head_on``: every dissipation channel is
  >= 0 and never decreases, checked every step (random approach velocities, impact parameters, spins;
  random clusters; head-on collisions at ``head_on_speeds`` x ``velocity_scale`` from several gaps).
* ``test_ledger_closure``: on an oblique, spinning two-body collision with every effect on, the
  ledger closes to ``closure_tolerance`` and the error falls at least ``closure_order_ratio`` times
  when dt halves (it is Verlet's O(dt^2) shadow error, not a bookkeeping leak); random collisions
  close too.
* ``test_history_across_rebuilds``: a tiny skin (rebuild every few steps) and a huge skin (no
  rebuild) give the same trajectory and contact history (to 1e-12, in practice bitwise).
* ``test_one_compile_per_effect_set``: a second scene, and a scene with other parameter *values*,
  reuse the compiled pair kernel and step (no new numba signature).
* ``test_bad_parameters``: NaN in any float field, and every entry of ``bad_parameters``, raise
  ValueError naming the field.
* ``test_relative_velocity_declared``: a model that declares ``uses_relative_velocity = False``
  must not read dv (the engine passes zeros then); one that declares ``True`` must read it.

The checks from ``test_declarations`` to ``test_seeded_contact_rounding`` are in contract_forces.py
(``ForceChecks``, a base class of ContactModelContract); the rest are here.
"""

from __future__ import annotations

import math
import os
from typing import ClassVar

import attrs
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from ..engine import builder
from ..observe.base import Observer
from ..observe.ledger import EnergyLedger
from ..simulation import Simulation, _energy_pass, _pair_kernel
from .contract_forces import ForceChecks, _assert_close, contact_torque_imbalance, gathered_forces
from .strategies import Cluster, clusters, two_body_collisions

__all__ = ["ContactModelContract", "DissipationProbe", "simulate", "gathered_forces", "contact_torque_imbalance"]


class DissipationProbe(Observer):
    """Records the cumulative dissipation per channel (``sim.diss_total``) every ``every`` steps,
    without the stored-energy pass an EnergyLedger observation costs."""

    name: ClassVar[str] = "dissipation_probe"
    channels: ClassVar[frozenset] = frozenset({"ledger"})

    def __init__(self, every=1):
        self.every = int(every)
        self.steps = []
        self.values = []

    def observe(self, sim):
        self.steps.append(sim.step)
        self.values.append(sim.diss_total.copy())


def simulate(model, cluster: Cluster, steps: int = 0, *, every: int | None = None, probe_every=None, **kwargs):
    """A Simulation of ``cluster`` with ``model`` and an EnergyLedger (``sim.observers[0]``), run for
    ``steps``. ``every`` is the ledger period (default: at the start and after ``steps``, or only at the
    start when ``steps`` is 0; ``sim.energies()`` is always available). ``probe_every`` adds a
    :class:`DissipationProbe` as ``sim.observers[1]``."""
    observers = [EnergyLedger(every=every if every is not None else (int(steps) if steps else 10**12))]
    if probe_every is not None:
        observers.append(DissipationProbe(probe_every))
    contacts = cluster.contacts if len(cluster.contacts) else None
    sim = Simulation(cluster.positions, cluster.velocities, cluster.spins, model=model,
                     observers=observers, contacts=contacts, **kwargs)
    sim.prime()
    if steps:
        sim.run(steps)
    return sim


def _dissipation(records, model):
    return {c: np.asarray(records["dissipated_" + c]) for c in model.dissipation_channels}


class ContactModelContract(ForceChecks):
    """Subclass as ``TestSomething(ContactModelContract)`` and override the ``model`` fixture.

    Class attributes a subclass may override:

    ``velocity_scale``               typical relative impact speed [m/s] for the scenes (default 1)
    ``pull_speed``                   separation speed [m/s] that surely breaks a fresh contact
    ``max_examples``                 hypothesis examples per property (default 10, or $GF_CONTRACT_EXAMPLES)
    ``max_cluster_size``             largest random cluster (default 50)
    ``closure_tolerance``            relative ledger closure at the default dt (default 5e-3)
    ``closure_order_ratio``          least closure(dt) / closure(dt/2) (default 2.5: ~O(dt^2))
    ``angular_momentum_tolerance``   relative drift over 2000 steps (default 1e-6)
    ``bad_parameters``               [(constructor kwargs, field name), ...] that must be refused
    """

    velocity_scale: ClassVar[float] = 1.0
    pull_speed: ClassVar[float | None] = None
    max_examples: ClassVar[int] = int(os.environ.get("GF_CONTRACT_EXAMPLES", "10"))
    max_cluster_size: ClassVar[int] = 50
    closure_tolerance: ClassVar[float] = 5e-3
    closure_order_ratio: ClassVar[float] = 2.5
    angular_momentum_tolerance: ClassVar[float] = 1e-6
    momentum_tolerance: ClassVar[float] = 1e-11
    bad_parameters: ClassVar[tuple] = ()
    derandomize: ClassVar[bool] = True
    #: relative speeds of ``test_dissipation_head_on``, in units of ``velocity_scale``
    head_on_speeds: ClassVar[tuple] = (0.25, 1.0, 2.5, 5.0)
    #: their starting gaps [r0]: where within a step the contact is made and broken
    head_on_gaps: ClassVar[tuple] = (0.002, 0.0131, 0.0377)

    # ------------------------------------------------------------------ fixtures
    @pytest.fixture
    def model(self):
        pytest.fail(f"{type(self).__name__} must override the `model` fixture of ContactModelContract")

    @pytest.fixture
    def model_variant(self, model):
        """The same model class with other parameter values (default: the first float field x 1.5)."""
        if attrs.has(type(model)):
            for f in attrs.fields(type(model)):
                value = getattr(model, f.name)
                if isinstance(value, float) and f.init:
                    return attrs.evolve(model, **{f.name: value * 1.5 if value else 0.5})
        pytest.skip("no float attrs field to vary: override the `model_variant` fixture")

    # ------------------------------------------------------------------ helpers
    def hypothesis_settings(self, **overrides):
        kw = dict(deadline=None, max_examples=self.max_examples, derandomize=self.derandomize,
                  database=None, suppress_health_check=[HealthCheck.too_slow,
                                                        HealthCheck.function_scoped_fixture])
        kw.update(overrides)
        return settings(**kw)

    def cluster_strategy(self, model, max_size=None, **kw):
        return clusters(model.radius, min_size=2, max_size=max_size or self.max_cluster_size,
                        speed=self.velocity_scale, **kw)

    def collision_strategy(self, model, **kw):
        return two_body_collisions(model.radius, speed=self.velocity_scale, **kw)

    def oblique_collision(self, model) -> Cluster:
        """A fixed oblique, spinning collision (impact parameter 0.4 x 2 r0, speed ``velocity_scale``)."""
        r0, v = model.radius, self.velocity_scale
        x = np.array([[-1.01 * r0 * 0.9165, -0.4 * 1.01 * r0, 0.0], [1.01 * r0 * 0.9165, 0.4 * 1.01 * r0, 0.0]])
        vel = np.array([[0.5 * v, 0.0, 0.1 * v], [-0.5 * v, 0.0, -0.1 * v]])
        w = np.array([[0.0, 0.2, 1.0], [0.3, -0.5, 0.0]]) * (v / r0)
        return Cluster(x, vel, w, np.zeros((0, 2), dtype=np.int64))

    simulate = staticmethod(simulate)

    # ------------------------------------------------------------------ energy
    def _check_monotone(self, model, sim):
        probe = sim.observers[1]
        d = np.array(probe.values)[:, : len(model.dissipation_channels)]
        e = sim.energies()
        scale = max(abs(v) for v in e.values()) + 1e-300
        for q, c in enumerate(model.dissipation_channels):
            assert np.min(d[:, q]) >= -1e-10 * scale, f"dissipated_{c} went negative: {np.min(d[:, q]):.3e} J"
            if len(d) > 1:
                steps = np.diff(d[:, q])
                k = int(np.argmin(steps))
                assert steps[k] >= -1e-10 * scale, (
                    f"dissipated_{c} decreased by {-steps[k]:.3e} J (energy scale {scale:.3e} J) between "
                    f"steps {probe.steps[k]} and {probe.steps[k + 1]}")

    def test_dissipation_monotone_collisions(self, model):
        @self.hypothesis_settings()
        @given(self.collision_strategy(model))
        def check(cluster):
            sim = self.simulate(model, cluster, 1500, probe_every=1)
            self._check_monotone(model, sim)

        check()

    def head_on_collision(self, model, speed, gap) -> Cluster:
        """Two monomers ``gap`` r0 apart along x approaching head-on at relative speed ``speed`` [m/s]."""
        r0 = model.radius
        x = np.array([[-r0 * (1.0 + 0.5 * gap), 0.0, 0.0], [r0 * (1.0 + 0.5 * gap), 0.0, 0.0]])
        v = np.array([[0.5 * speed, 0.0, 0.0], [-0.5 * speed, 0.0, 0.0]])
        return Cluster(x, v, np.zeros((2, 3)), np.zeros((0, 2), dtype=np.int64))

    def test_dissipation_head_on(self, model):
        """Head-on collisions at ``head_on_speeds`` x ``velocity_scale`` from ``head_on_gaps``: every
        dissipation channel >= 0 and never decreasing, at every step, through contact, rebound or capture.
        The random examples alone let an elastic Hertz law pass whose make/break booking drove
        ``dissipated_normal`` to -6e-6 of the kinetic energy at 1 m/s and -1.9e-4 at 5 m/s (issue 29)."""
        import warnings

        from ..checks import ModelValidityWarning, NumericalResolutionWarning

        dt = model.default_dt()
        for f in self.head_on_speeds:
            v = f * self.velocity_scale
            for gap in self.head_on_gaps:
                steps = int(min(20_000, math.ceil((gap * model.radius / v + 40.0 * model.collision_time()) / dt)))
                with warnings.catch_warnings():  # the speeds probe the model's range on purpose
                    warnings.simplefilter("ignore", ModelValidityWarning)
                    warnings.simplefilter("ignore", NumericalResolutionWarning)
                    sim = self.simulate(model, self.head_on_collision(model, v, gap), steps, probe_every=1)
                try:
                    self._check_monotone(model, sim)
                except AssertionError as exc:
                    raise AssertionError(f"head-on collision at {v:.3g} m/s from a gap of {gap:g} r0: {exc}") from None

    def test_dissipation_monotone_clusters(self, model):
        @self.hypothesis_settings()
        @given(self.cluster_strategy(model, max_size=20))
        def check(cluster):
            sim = self.simulate(model, cluster, 600, probe_every=1)
            self._check_monotone(model, sim)

        check()

    def test_ledger_closure(self, model):
        cl = self.oblique_collision(model)
        dt = model.default_dt()
        steps = 3000
        errs = []
        for f in (1, 2):
            sim = self.simulate(model, cl, steps * f, every=10 * f, dt=dt / f)
            led = sim.observers[0]
            errs.append(led.closure_error())
            if f == 1 and model.dissipation_channels:
                d = _dissipation(led.records, model)
                assert sum(v[-1] for v in d.values()) > 0, "the test collision dissipated nothing"
        assert errs[0] <= self.closure_tolerance, (
            f"ledger closure error {errs[0]:.3e} > {self.closure_tolerance:g} at dt = {dt:.3g} s")
        if errs[0] > 1e-9:
            assert errs[0] / max(errs[1], 1e-300) >= self.closure_order_ratio, (
                f"closure error {errs[0]:.3e} at dt and {errs[1]:.3e} at dt/2: falls by "
                f"{errs[0] / max(errs[1], 1e-300):.2f} < {self.closure_order_ratio} (a leak, not a Verlet error)")

        @self.hypothesis_settings()
        @given(self.collision_strategy(model))
        def check(cluster):
            sim = self.simulate(model, cluster, 2000, every=10)
            err = sim.observers[0].closure_error()
            assert err <= self.closure_tolerance, f"ledger closure error {err:.3e} > {self.closure_tolerance:g}"

        check()

    # ------------------------------------------------------------------ history
    def test_history_across_rebuilds(self, model):
        r0 = model.radius

        @self.hypothesis_settings()
        @given(self.cluster_strategy(model, max_size=20))
        def check(cluster):
            a = self.simulate(model, cluster, 300, skin=1e-5 * r0)
            b = self.simulate(model, cluster, 300, skin=1.0 * r0)
            assert a.counters[builder.C_REBUILDS] >= 5, (
                f"the tiny-skin run rebuilt its neighbour list only {a.counters[builder.C_REBUILDS]} times")
            assert b.counters[builder.C_REBUILDS] < a.counters[builder.C_REBUILDS]
            for name, tol, scale in (("x", 1e-12, r0), ("v", 1e-12, None), ("w", 1e-12, None)):
                u, w = getattr(a, name), getattr(b, name)
                s = scale or float(np.max(np.abs(u), initial=0.0)) + 1e-300
                _assert_close(u, w, s, tol, f"{name} with and without neighbour rebuilds")
            ha, hb = a.contact_history(), b.contact_history()
            assert np.array_equal(ha["i"], hb["i"]) and np.array_equal(ha["j"], hb["j"]), (
                "contact lists differ with and without rebuilds")
            for key in ha:
                s = float(np.max(np.abs(ha[key]), initial=0.0)) + 1e-300
                _assert_close(ha[key], hb[key], s, 1e-12, f"history column {key!r} across rebuilds")

        check()

    # ------------------------------------------------------------------ compilation
    def test_one_compile_per_effect_set(self, model, model_variant, monkeypatch):
        cls = type(model)
        calls = []
        original = cls.build_pair_kernel

        def counting(self_, effects, *args, **kwargs):
            calls.append(frozenset(effects))
            return original(self_, effects, *args, **kwargs)

        monkeypatch.setattr(cls, "build_pair_kernel", counting)
        cl = self.oblique_collision(model)
        s1 = self.simulate(model, cl, 5)
        sigs = len(s1._advance.signatures)
        s2 = self.simulate(model_variant, cl, 5)
        s3 = self.simulate(model, cl, 5)
        assert len(calls) <= 1, f"build_pair_kernel called {len(calls)} times for one effect set"
        assert s1._advance is s2._advance is s3._advance, "a second scene built a new compiled step"
        assert len(s1._advance.signatures) == sigs, (
            "other parameter values made numba compile a new signature (param_values types changed?)")
        full = frozenset(cls.effects)
        assert _pair_kernel(model, full, True) is _pair_kernel(model_variant, full, True)
        assert _energy_pass(model, full, False) is _energy_pass(model_variant, full, False)
        if len(cls.effects) > 1:
            only = frozenset({"normal"})
            assert _pair_kernel(model, only, True) is not _pair_kernel(model, full, True)
            assert _pair_kernel(model, only, True) is _pair_kernel(model, only, True)

    # ------------------------------------------------------------------ validation
    def test_bad_parameters(self, model):
        cls = type(model)
        cases = list(self.bad_parameters)
        if attrs.has(cls):
            for f in attrs.fields(cls):
                if f.init and isinstance(getattr(model, f.name), float):
                    cases.append(({f.name: float("nan")}, f.name))
        if not cases:
            pytest.skip("no float fields and no bad_parameters declared")
        for kwargs, field in cases:
            with pytest.raises(ValueError, match=field):
                if attrs.has(cls):
                    attrs.evolve(model, **kwargs)
                else:
                    cls(**kwargs)

    def test_relative_velocity_declared(self, model):
        """The declaration matches the kernel: with ``uses_relative_velocity = False`` the engine passes
        dv = 0, so the kernel must not read it; with ``True`` the engine computes dv for every pair every
        step, so the kernel must read it (a contact made at an approach speed books or damps differently
        from one made at rest), else the declaration only costs time."""
        declared = type(model).uses_relative_velocity
        effects = model.check_effects(None)
        pair = model.build_pair_kernel(effects, True)
        p = model.params()
        r0, dt = model.radius, model.default_dt()
        out = []
        for dv in ((0.0, 0.0, 0.0), (-self.velocity_scale, 0.3 * self.velocity_scale, 0.0)):
            nh = max(len(model.history_fields), 1)
            hist = np.zeros((1, nh))
            fc, ti, tj = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))
            diss = np.zeros((1, max(len(model.dissipation_channels), 1)))
            t = 0
            for step in range(3):
                d = 2 * r0 * (1 - 1e-3 * step)
                t = pair(p, 0, t, hist, d, 0.0, 0.0, dv[0], dv[1], dv[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                         dt, fc, ti, tj, diss, 0)
            out.append((fc.copy(), ti.copy(), tj.copy(), hist.copy(), diss.copy()))
        same = all(np.array_equal(a, b) for a, b in zip(*out))
        if declared:
            assert not same, (
                "the pair kernel never reads dv but declares uses_relative_velocity = True: declare False "
                "and the engine skips computing it")
        else:
            assert all(np.array_equal(a, b) for a, b in list(zip(*out))[:4]), (
                "the pair kernel reads dv but declares uses_relative_velocity = False (the engine passes 0)")
