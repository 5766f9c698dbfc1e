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


def test_radius_species_contacts_stages_results(tmp_path):
    """Issue 13: per-particle radius and species, per-frame contacts, stage boundaries and results."""
    import h5py

    path = tmp_path / "run.h5md"
    L = 60 * MODEL.radius
    x, bonds = random_tree(20, 7, MODEL.radius, gap=MODEL.constants.delta0)
    w = H5MDWriter(path, every=100, energies=False)
    sim = gf.Simulation(x, model=MODEL, contacts=bonds, observers=[w], boundary=gf.Periodic((L, L, L)))
    w.mark_stage("compress", 0, 0.0)
    sim.run(200)
    w.mark_stage("relax", sim.step, sim.time)
    w.mark_stage("relax", sim.step, sim.time)  # a resumed run marks again: no duplicate
    sim.run(100)
    w.mark_stage("stretch", sim.step, sim.time)
    w.set_results({"tensile_strength_Pa": 2.5e4, "steps": 300, "label": "x", "curve": [1.0, 2.0],
                   "nested": {"wall_time_s": 1.5}}, units={"steps": ""})
    sim.close()
    with h5py.File(path) as h:
        part = h["particles/all"]
        assert part["radius"].shape == (20,) and part["radius"].attrs["unit"] == "nm"
        np.testing.assert_allclose(part["radius"][()], MODEL.radius * 1e9)
        assert part["species"].dtype.kind == "i" and set(part["species"][()]) == {0}
        assert part["species"].attrs["names"].tolist() == [b"ice"]
        con = h["connectivity/contacts"]
        assert con["value"].shape[:2] == (4, con["value"].shape[1]) and con.attrs["fill_value"] == -1
        last = con["value"][-1]
        got = {tuple(sorted(p)) for p in last[(last >= 0).all(1)].tolist()}
        assert got == {tuple(sorted(p)) for p in sim.contacts().tolist()}
        assert h[con.attrs["particles_group"]].name == "/particles/all"
        st = h["parameters/stages"]
        assert st["name"][()].tolist() == [b"compress", b"relax", b"stretch"]
        assert st["start_step"][()].tolist() == [0, 200, 300] and st.attrs["start_steps"].tolist() == [0, 200, 300]
        np.testing.assert_allclose(st["start_time"][1], 200 * sim.dt * 1e12, rtol=1e-12)
        assert h["observables/stage/value"][()].tolist() == [0, 0, 1, 2]  # stage of each particle frame
        assert list(h["observables/stage/step"][()]) == list(h["particles/all/position/step"][()])
        res = h["parameters/results"]
        assert res["tensile_strength_Pa"][()] == 2.5e4 and res["tensile_strength_Pa"].attrs["unit"] == "Pa"
        assert res["steps"][()] == 300 and res["label"][()] == b"x" and res["curve"][()].tolist() == [1.0, 2.0]
        assert res["nested/wall_time_s"].attrs["unit"] == "s"
        assert h["parameters"].attrs["granular_fw_version"]
        assert not any(k.startswith("_") for k in h["parameters"].attrs)

        def walk(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert "unit" in obj.attrs, name

        h.visititems(walk)


def test_stages_results_contacts_survive_a_checkpoint(tmp_path):
    import h5py

    x, bonds = random_tree(10, 3, MODEL.radius, gap=MODEL.constants.delta0)
    w = H5MDWriter(tmp_path / "a.h5md", every=50, energies=False)
    sim = gf.Simulation(x, model=MODEL, contacts=bonds, observers=[w])
    w.mark_stage("compress", 0, 0.0)
    sim.run(100)
    w.mark_stage("stretch", 100, sim.time)
    w.set_results({"p_max_Pa": 3.0})
    sim.checkpoint(tmp_path / "c.h5")
    w2 = H5MDWriter(tmp_path / "b.h5md", every=50, energies=False)
    sim2 = gf.Simulation(x, model=MODEL, contacts=bonds, observers=[w2])
    sim2.restore(tmp_path / "c.h5")
    assert w2.stages == w.stages and w2.results == w.results
    assert [c.tolist() for c in w2.frames["contacts"]] == [c.tolist() for c in w.frames["contacts"]]
    w.flush()
    w2.flush()
    with h5py.File(tmp_path / "a.h5md") as a, h5py.File(tmp_path / "b.h5md") as b:
        for name in ("connectivity/contacts/value", "parameters/stages/start_step", "observables/stage/value",
                     "parameters/results/p_max_Pa", "particles/all/position/value"):
            assert np.array_equal(a[name][()], b[name][()]), name


def test_mdanalysis_opens_the_file_alone(tmp_path):
    """Issue 13: `mda.Universe("run.h5md")` with no topology and no format argument."""
    mda = pytest.importorskip("MDAnalysis")
    path = tmp_path / "run.h5md"
    L = 60 * MODEL.radius
    sim = _scene(path, boundary=gf.Periodic((L, L, L)))
    u = mda.Universe(str(path))
    assert len(u.atoms) == sim.n and len(u.trajectory) == 4
    u.trajectory[-1]
    np.testing.assert_allclose(u.atoms.positions, sim.x * 1e10, rtol=1e-5, atol=1e-3)
