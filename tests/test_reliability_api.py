"""Issue 29, the Python API and plugins fail loudly: operations changed after construction are recompiled
(before the first step) or refused; a string where the observer list belongs is refused; the contract
suite catches negative dissipation in head-on collisions; a broken plugin is a named user error.

docs/reliability.md ("Issue 29") lists each case with the test here that holds it.
"""

import importlib.metadata as md
import io
import math
import warnings

import numpy as np
import pytest
from numba import njit

import granular_fw as gf
from granular_fw import registry
from granular_fw.cli import main
from granular_fw.contact.compose import NormalPart, compose
from granular_fw.observe.ledger import EnergyLedger
from granular_fw.observe.log import ThermoLog
from granular_fw.testing.contracts import ContactModelContract

R0 = 1e-7
X = [[0.0, 0, 0], [2.2 * R0, 0, 0]]
V = [[2.0, 0, 0], [-2.0, 0, 0]]


def test_observers_given_as_a_string_are_refused():
    """`observers="ledger"` iterated the string ("unknown observer 'l'")."""
    for bad in ("ledger", "energy_ledger", EnergyLedger(every=10), EnergyLedger):
        with pytest.raises(TypeError, match="observers must be a list of observers"):
            gf.Simulation(X, velocities=V, observers=bad)
    sim = gf.Simulation(X, velocities=V, observers=["energy_ledger"])
    assert isinstance(sim.observers[0], EnergyLedger)


def test_observer_appended_before_the_first_step_is_compiled_in():
    """`sim.operations.observers.append(EnergyLedger())` after construction ran without the ledger compiled
    in: energies() lost every dissipated channel and the closure read 0.85. Now the step is recompiled: the
    energies equal, bitwise, those of a scene built with the ledger."""
    ref = gf.Simulation(X, velocities=V, observers=[EnergyLedger(every=100)]).run(3000)
    sim = gf.Simulation(X, velocities=V)
    assert "ledger" not in sim.channels
    sim.operations.observers.append(EnergyLedger(every=100))
    sim.run(3000)
    assert sim.ledger_on and sim.energies() == ref.energies()
    assert sim.energies()["dissipated_normal"] > 0
    assert sim.observers[0].closure_error() == ref.observers[0].closure_error() < 1e-2
    # a name appended is resolved too
    sim2 = gf.Simulation(X, velocities=V)
    sim2.operations.observers.append("energy_ledger")
    sim2.run(10)
    assert isinstance(sim2.observers[0], EnergyLedger) and sim2.ledger_on


def test_observer_needing_a_channel_after_the_first_step_is_refused():
    sim = gf.Simulation(X, velocities=V)
    sim.run(10)
    sim.operations.observers.append(EnergyLedger(every=100))
    with pytest.raises(ValueError, match="EnergyLedger added to sim.operations.observers at step 10 need ledger"):
        sim.run(10)
    with pytest.raises(ValueError, match="need ledger"):
        sim.energies()
    # an observer of channels the step carries is accepted mid-run
    ok = gf.Simulation(X, velocities=V)
    ok.run(10)
    stream = io.StringIO()
    ok.operations.observers.append(ThermoLog(every=5, stream=stream))
    ok.run(10)
    assert stream.getvalue()


def test_replaced_model_is_refused():
    sim = gf.Simulation(X, velocities=V)
    sim.operations.model = gf.JKRDominikTielens(material="silicate")
    with pytest.raises(ValueError, match="was replaced after the Simulation was built"):
        sim.run(1)


# ------------------------------------------------------------------------------------------ contract suite
@njit
def _hz_force(p, delta):
    d = max(delta, 0.0)
    return p.k_h * d * math.sqrt(d)


@njit
def _hz_energy(p, delta):
    d = max(delta, 0.0)
    return 0.4 * p.k_h * d * d * math.sqrt(d)


@njit
def _hz_detaches(p, delta):
    return delta < 0.0


class ElasticHertz(NormalPart):
    """F = (4/3) E* sqrt(R) delta^1.5, no adhesion: the law of the issue's example, composed from parts."""

    normal_force = staticmethod(_hz_force)
    normal_energy = staticmethod(_hz_energy)
    normal_detaches = staticmethod(_hz_detaches)

    @classmethod
    def _k(cls, model):
        c = model.constants
        return 4.0 / 3.0 * c.reduced_youngs_modulus * math.sqrt(c.reduced_radius)

    @classmethod
    def stiffness(cls, model):
        return 1.5 * cls._k(model) * math.sqrt(model.constants.delta0)

    @classmethod
    def contact_radius(cls, model):
        return model.constants.a0

    @classmethod
    def interaction_range(cls, model):
        return 2.0 * model.radius

    @classmethod
    def param_values(cls, model):
        return dict(k_h=cls._k(model))


def test_contract_suite_catches_negative_dissipation_of_an_elastic_hertz_law():
    """An elastic Hertz law from parts books its make/break residual in dissipated_normal, which goes
    negative in a head-on collision (-6e-6 of the kinetic energy at 1 m/s); the suite's head-on check
    at several speeds fails it, naming the channel and the speed."""
    law = compose(ElasticHertz, name="elastic_hertz_issue29")(material="ice")
    suite = ContactModelContract()
    with pytest.raises(AssertionError, match=r"head-on collision at .* m/s .*dissipated_normal (went negative|decreased)"):
        suite.test_dissipation_head_on(law)


# ------------------------------------------------------------------------------------------ plugins
@pytest.fixture
def fake_plugins(monkeypatch, tmp_path):
    """Replace the entry-point scan with fake entry points (and the registry's cache around it)."""
    (tmp_path / "gf_issue29_broken.py").write_text("raise RuntimeError('boom at import')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = [md.EntryPoint("missing_law", "gf_issue29_no_such_module:Law", "granular_fw.contact_models"),
           md.EntryPoint("raising_law", "gf_issue29_broken:Law", "granular_fw.contact_models"),
           md.EntryPoint("not_a_law", "collections:OrderedDict", "granular_fw.contact_models"),
           md.EntryPoint("no_attr_law", "collections:NoSuchThing", "granular_fw.contact_models"),
           md.EntryPoint("jkr_dt", "collections:OrderedDict", "granular_fw.contact_models")]
    real = md.entry_points

    def fake(group=None, **kw):
        return [e for e in eps if e.group == group] if group == "granular_fw.contact_models" else real(group=group, **kw)

    monkeypatch.setattr(registry.md, "entry_points", fake)
    registry.refresh()
    yield
    monkeypatch.undo()
    registry.refresh()


@pytest.mark.parametrize("name,needle", [
    ("missing_law", "its module 'gf_issue29_no_such_module' is not installed"),
    ("raising_law", "raised RuntimeError: boom at import"),
    ("not_a_law", "is not a ContactModel subclass"),
    ("no_attr_law", "has no attribute 'NoSuchThing'"),
])
def test_broken_plugins_are_named_user_errors(fake_plugins, tmp_path, capsys, name, needle):
    """A plugin entry point to a missing module, a plugin whose import raises, and one to a class that is
    not a contact model each gave `internal error: ...`; now a PluginError (exit 2) naming the plugin."""
    with pytest.raises(registry.PluginError, match=needle):
        registry.get_class("contact_models", name)
    code = main(["tensile", "--n", "32", "--model", name, "--out", str(tmp_path / "o.h5")])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and f"plugin {name!r}" in err and "internal error" not in err, err


def test_plugin_with_a_builtin_name_is_warned_and_the_builtin_used(fake_plugins):
    """A plugin registering a built-in name was reported as kept, while the built-in was used."""
    registry.refresh()
    with pytest.warns(RuntimeWarning, match="has the name of a built-in contact model: the built-in .* is used"):
        avail = registry.available("contact_models")
    assert avail["jkr_dt"] == "granular-fw"
    assert registry.get_class("contact_models", "jkr_dt") is gf.JKRDominikTielens
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows = registry.describe_all()  # the scan is cached: warned once
    assert ("contact_models", "jkr_dt", "granular_fw.contact.jkr_dt:JKRDominikTielens", "granular-fw") in rows
    np.testing.assert_equal(len([r for r in rows if r[1] == "jkr_dt"]), 1)
