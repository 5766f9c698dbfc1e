"""H5MD output: layout, units, atomic writes, and an independent reader (MDAnalysis)."""

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.observe.h5md import H5MDWriter
from granular_fw.observe.ledger import EnergyLedger
from conftest import random_tree

MODEL = gf.JKRDominikTielens(material="ice")


def _scene(path, boundary="open"):
    x, bonds = random_tree(20, 7, MODEL.radius, gap=MODEL.constants.delta0)
    rng = np.random.default_rng(1)
    w = H5MDWriter(path, every=100, energies=True)
    sim = gf.Simulation(x, rng.normal(scale=0.5, size=x.shape), model=MODEL, contacts=bonds, observers=[w, EnergyLedger(every=100)],
                        boundary=boundary)
    sim.run(300)
    sim.close()
    return sim


def test_layout_and_units(tmp_path):
    import h5py

    path = tmp_path / "run.h5md"
    sim = _scene(path)
    with h5py.File(path) as h:
        assert list(h["h5md"].attrs["version"]) == [1, 1]
        pos = h["particles/all/position"]
        assert pos["value"].shape == (4, 20, 3)
        assert list(pos["step"][()]) == [0, 100, 200, 300]
        np.testing.assert_allclose(pos["value"][-1], sim.x * 1e9, rtol=1e-15)
        np.testing.assert_allclose(pos["time"][()], np.arange(4) * 100 * sim.dt * 1e12, rtol=1e-12)

        def walk(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert "unit" in obj.attrs, name

        h.visititems(walk)
        assert h["particles/all/velocity/value"].attrs["unit"] == "nm ps-1"
        assert h["observables/energy/total/value"].attrs["unit"] == "J"
        assert h["parameters"].attrs["derived.critical_force"] == pytest.approx(4.712e-8, rel=1e-3)


def test_independent_reader_mdanalysis(tmp_path):
    mda = pytest.importorskip("MDAnalysis")
    path = tmp_path / "run.h5md"
    L = 60 * MODEL.radius
    sim = _scene(path, boundary=gf.Periodic((L, L, L)))
    u = mda.Universe.empty(sim.n, trajectory=False)  # topology-free: only the trajectory is read from H5MD
    u.load_new(str(path), format="H5MD")
    assert len(u.atoms) == 20 and len(u.trajectory) == 4
    u.trajectory[-1]
    np.testing.assert_allclose(u.atoms.positions, sim.x * 1e10, rtol=1e-5, atol=1e-3)  # Angstrom, float32
    np.testing.assert_allclose(u.dimensions[:3], L * 1e10, rtol=1e-6)
    np.testing.assert_allclose(u.trajectory.ts.time, 300 * sim.dt * 1e12, rtol=1e-6)  # ps
    np.testing.assert_allclose(u.atoms.velocities, sim.v * 1e10 / 1e12, rtol=1e-5, atol=1e-6)  # A/ps


def test_atomic_rewrite_keeps_previous_file(tmp_path, monkeypatch):
    import h5py

    from granular_fw.observe import h5md

    path = tmp_path / "run.h5md"
    _scene(path)
    before = path.read_bytes()

    def boom(group, name, *a, **k):
        raise KeyboardInterrupt("killed while writing")

    w = H5MDWriter(path, every=1)
    w.frames = {"step": [1], "time": [0.0], "position": [np.zeros((2, 3))], "velocity": [np.zeros((2, 3))],
                "angular_velocity": [np.zeros((2, 3))], "edges": [np.zeros(3)]}
    monkeypatch.setattr(h5md, "_series", boom)
    with pytest.raises(KeyboardInterrupt):
        w.flush()
    assert path.read_bytes() == before  # the old, complete file is untouched
    assert not list(tmp_path.glob(".*tmp"))  # no temp file left behind
    with h5py.File(path) as h:
        assert h["particles/all/position/value"].shape[0] == 4
