"""Simulation as State + Operations: the state holds every array a restart needs (one checkpoint schema),
the operations hold none, and the Simulation's array attributes are views of the state."""

import attrs
import h5py
import numpy as np
import pytest

import granular_fw as gf
from granular_fw.io import CHECKPOINT_VERSION
from granular_fw.state import ContactList, Particles, State, Totals
from conftest import random_tree

R0 = 0.1e-6


def _sim(seed=3, observers=True):
    x, bonds = random_tree(24, seed, R0)
    rng = np.random.default_rng(seed)
    obs = [gf.get_class("observers", "energy_ledger")(every=50)] if observers else []
    return gf.Simulation(x, velocities=rng.normal(0, 2.0, x.shape), model=gf.JKRDominikTielens(material="ice"),
                         contacts=bonds, observers=obs)


def test_schema_covers_every_array_of_the_state():
    names = [k for k, _ in State.SCHEMA]
    assert len(names) == len(set(names))
    fields = {f.name for cls in (Particles, ContactList, Totals) for f in attrs.fields(cls)} | {"box", "box_ref"}
    assert set(names) == fields


def test_simulation_arrays_are_the_state_and_operations_hold_the_plugins():
    sim = _sim()
    sim.run(10)
    assert sim.x is sim.state.particles.x and sim.hist is sim.state.contacts.hist
    assert sim.counters is sim.state.totals.counters and sim.box is sim.state.box
    assert sim.model is sim.operations.model and sim.boundary is sim.operations.boundary
    assert sim.observers is sim.operations.observers
    assert sim.state.dt == sim.dt and sim.step == 10
    new = np.zeros_like(sim.v)
    sim.v = new  # writing the attribute replaces the state's array
    assert sim.state.particles.v is new
    # the operations carry no per-particle data: every ndarray reachable from them is small
    for op in (sim.operations.integrator, sim.operations.boundary):
        assert not any(isinstance(v, np.ndarray) and v.size >= sim.n for v in vars(op).values())


def test_checkpoint_restores_every_state_array_and_continues_bitwise(tmp_path):
    a = _sim()
    a.run(200)
    a.checkpoint(tmp_path / "c.h5")
    a.run(300)
    b = _sim()
    b.restore(tmp_path / "c.h5")
    assert b.step == 200
    b.run(300)
    for k, arr in a.state.arrays().items():
        assert np.array_equal(arr, b.state.arrays()[k]), k
    assert a.energies() == b.energies()


def test_checkpoint_of_another_version_is_refused(tmp_path):
    a = _sim(observers=False)
    a.run(5)
    p = tmp_path / "c.h5"
    a.checkpoint(p)
    with h5py.File(p, "r+") as h:
        h.attrs["version"] = CHECKPOINT_VERSION + 1
        # the checksum covers attributes (issue 29): a file of another version comes with its own checksum
        from granular_fw.preflight import write_checksum

        write_checksum(h)
    with pytest.raises(ValueError, match=f"version {CHECKPOINT_VERSION + 1} is not supported"):
        _sim(observers=False).restore(p)


def test_seeded_contact_out_of_range_is_refused():
    x = np.array([[0.0, 0, 0], [2 * R0, 0, 0], [10 * R0, 0, 0]])
    sim = gf.Simulation(x, model=gf.JKRDominikTielens(material="ice"), contacts=[[0, 2]])
    with pytest.raises(ValueError, match=r"seeded contact \(0, 2\) is farther apart"):
        sim.run(1)


def test_protocol_stages_are_listed_as_operations():
    from granular_fw.protocol.stages import Relax, run_stages

    sim = _sim(observers=False)
    st = Relax(steps=20, grid=10)
    run_stages(sim, [st])
    assert sim.operations.stages == [st] and sim.operations.stage_index == 0
    assert sim.describe()["stages"] == ["Relax"]
