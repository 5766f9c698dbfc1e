"""Issue 4: boundaries, remap rules (H21), virial normalisation (H22), stretching work (H23),
percolation refusal, checkpoint/restart, configuration errors."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger
from granular_fw.observe.virial import VirialStress
from granular_fw.physics import compressive_strength_eq9, sound_speed_eq10, tensile_strength_eq33
from granular_fw.protocol.stages import PercolationError, PhysicsWarning, Stretch, run_stages
from granular_fw.protocol.tensile import TensileConfig, run_tensile

MODEL = gf.JKRDominikTielens(material="ice")
C = MODEL.constants
R0 = C.r0


def test_closed_form_laws():
    ice = gf.material("ice")
    # model_spec G.6 table (C = 0.12, fiducial ice)
    for phi, p in [(0.01, 142), (0.1, 8.96e3), (0.2, 3.12e4), (0.5, 1.62e5)]:
        assert tensile_strength_eq33(ice, phi) == pytest.approx(p, rel=3e-3)
    assert compressive_strength_eq9(ice, 0.1) == pytest.approx(474, rel=2e-3)
    assert compressive_strength_eq9(ice, 0.1, "w07") == pytest.approx(237, rel=2e-3)
    assert sound_speed_eq10(ice, 1.0) * 100 == pytest.approx(2.2e3, rel=0.02)
    assert 0.12 * C.critical_force / R0**2 == pytest.approx(5.65e5, rel=2e-3)


def test_h21_remap_rules():
    L = 30 * R0
    vb = 2.0
    box = gf.MovingPeriodic((L, L, L), boundary_speed=vb)
    sim = gf.Simulation([[0.5 * L - 1e-11, 0, 0], [0, 0.2 * L, 0]], [[50.0, 0, 0], [-50.0, 0, 0]], model=MODEL,
                        boundary=box)
    sim.run(1)
    # particle 0 crossed +L_x/2: x -> x - L_x, v_x -> v_x - 2 v_b (T19 Eqs. 12-15)
    Lx = sim.box[0]
    assert Lx == pytest.approx(L + 2 * vb * sim.dt, rel=1e-14)
    assert sim.x[0, 0] == pytest.approx(0.5 * L - 1e-11 + 50.0 * sim.dt - Lx, rel=1e-12)
    assert sim.v[0, 0] == pytest.approx(50.0 - 2 * vb, rel=1e-14)
    assert sim.v[1, 0] == -50.0  # not wrapped: unchanged
    # crossing -L_x/2 the other way: v_x + 2 v_b; y, z wrap without velocity change
    sim2 = gf.Simulation([[-0.5 * L + 1e-11, 0.5 * L - 1e-11, 0]], [[-50.0, 50.0, 0]], model=MODEL, boundary=box)
    sim2.run(1)
    assert sim2.v[0, 0] == pytest.approx(-50.0 + 2 * vb, rel=1e-14)
    assert sim2.v[0, 1] == 50.0
    assert sim2.x[0, 1] < 0


def test_wrap_crosses_several_images_in_one_call():
    from granular_fw.boundary.periodic import wrap
    L, rate = 2.0, 0.3
    box = np.zeros(15)
    box[0:3] = L
    box[3:6] = 1 / L
    box[6] = rate  # dL_x/dt
    x = np.array([[3.5 * L + 0.1, -2.5 * L - 0.1, 0.2]])
    v = np.array([[1.0, 1.0, 1.0]])
    dk = wrap(0, x, v, box)
    # x: 4 images back, v_x -> v_x - 4 dL/dt (Eq. 12 applied per image); y: 3 images forward, rate 0
    assert x[0] == pytest.approx([-0.5 * L + 0.1, 0.5 * L - 0.1, 0.2], abs=1e-12)
    assert v[0] == pytest.approx([1.0 - 4 * rate, 1.0, 1.0], rel=1e-14)
    assert dk == pytest.approx(0.5 * ((1 - 4 * rate) ** 2 - 1), rel=1e-12)
    # a runaway particle is left for the engine's finite check instead of looping forever
    x = np.array([[np.inf, np.nan, 0.0]])
    wrap(0, x, v, box)
    assert np.isinf(x[0, 0]) and np.isnan(x[0, 1])


def test_h21_straddling_pair_same_forces_and_virial():
    L = 20 * R0
    d = 2 * R0 - 0.5 * C.delta0
    out = []
    for x0 in (0.0, 0.5 * L - 0.5 * d):  # interior, then across the moving x face
        box = gf.MovingPeriodic((L, L, L), boundary_speed=0.5)
        sim = gf.Simulation([[x0, 0, 0], [x0 + d, 0, 0]], [[0.1, 0, 0], [-0.1, 0, 0]], model=MODEL, boundary=box,
                            contacts=[(0, 1)], observers=[VirialStress(every=1)])
        sim.prime()
        out.append((sim.f.copy(), sim.pressure_tensor()))
    assert np.allclose(out[0][0], out[1][0], rtol=1e-10, atol=1e-12 * C.critical_force)
    assert np.allclose(out[0][1], out[1][1], rtol=1e-10, atol=1e-10 * abs(out[0][1]).max())


@pytest.mark.parametrize("m", [3, 5, 8])  # M = 2 needs L_x > 2 x cutoff: refused with a message
def test_h22_virial_of_periodic_chain(m):
    """M monomers per period along x, every bond at tension F, at rest: P_x = F / L0^2."""
    from granular_fw.contact.jkr_dt import jkr_root, normal_force

    p = MODEL.params()
    delta = -0.3 * C.delta_c  # stretched bond
    force = -normal_force(p, jkr_root(p, delta, 1.0))  # tension (> 0)
    d = 2 * R0 - delta
    L0 = 15 * R0
    box = gf.Periodic((m * d, L0, L0))
    x = np.array([[-0.5 * m * d + (k + 0.5) * d, 0, 0] for k in range(m)])
    bonds = [(k, (k + 1) % m) for k in range(m)]
    sim = gf.Simulation(x, model=MODEL, boundary=box, contacts=bonds, observers=[VirialStress(every=1)])
    sim.prime()
    px = -sim.pressure_tensor()[0, 0]
    assert px == pytest.approx(force / L0**2, rel=1e-10)
    # at the equilibrium spacing P_x = 0
    d = 2 * R0 - C.delta0
    x = np.array([[-0.5 * m * d + (k + 0.5) * d, 0, 0] for k in range(m)])
    sim = gf.Simulation(x, model=MODEL, boundary=gf.Periodic((m * d, L0, L0)), contacts=bonds,
                        observers=[VirialStress(every=1)])
    sim.prime()
    assert abs(sim.pressure_tensor()[0, 0]) <= 1e-10 * force / L0**2


def branched_chain(m=12, seed=0):
    """A periodic chain along x with random side branches: a network that spans x."""
    rng = np.random.default_rng(seed)
    d = 2 * R0 - C.delta0
    x = [[-0.5 * m * d + (k + 0.5) * d, 0.0, 0.0] for k in range(m)]
    bonds = [(k, (k + 1) % m) for k in range(m)]
    for k in range(0, m, 3):
        u = rng.normal(size=3)
        u[0] = 0
        u /= np.linalg.norm(u)
        x.append(list(np.array(x[k]) + d * u))
        bonds.append((k, len(x) - 1))
    return np.array(x), bonds, m * d


def test_h23_stretching_work_and_ledger_closure():
    """Quasi-static stretch (v_b = 5 cm/s, k_n = 0.3) of a spanning network: the integral of the
    instantaneous virial P_x over dV equals the change in mechanical energy + dissipation (1e-3), and
    the ledger, boundary work included, closes."""
    x, bonds, Lx = branched_chain()
    L0 = 12 * R0
    vs = VirialStress(every=50)
    led = EnergyLedger(every=50)
    model = gf.JKRDominikTielens(material="ice", damping_coefficient=0.3)
    vb = 0.05
    box = gf.MovingPeriodic((Lx, L0, L0), boundary_speed=vb)
    sim = gf.Simulation(x, model=model, boundary=box, contacts=bonds, observers=[vs, led])
    sim.run(200_000)
    a = led.as_arrays()
    r = vs.as_arrays()
    assert sim.box[0] == pytest.approx(Lx + 2 * vb * sim.time, rel=1e-9)  # L_x = L0 + 2 v_b t (T19 Eq. 11)
    w_ledger = a["boundary_work"][-1]
    assert w_ledger > 0
    # dV per step is constant: the integral is (sum over windows of mean P_x x steps) dV_step
    dv_step = L0 * L0 * 2 * vb * sim.dt
    w_virial = np.sum(r["tensile_stress"][1:] * r["window_steps"][1:]) * dv_step
    de = (a["total"][-1] + a["boundary_work"][-1]) - (a["total"][0] + a["boundary_work"][0])  # mech + diss change
    assert w_virial == pytest.approx(de, rel=1e-3)
    assert w_ledger == pytest.approx(w_virial, rel=1e-3)
    scale = max(abs(a["boundary_work"]).max(), abs(a["stored_normal"]).max())
    assert np.max(np.abs(a["total"] - a["total"][0])) <= 1e-3 * scale


def test_percolation_refusal():
    x, bonds, _ = branched_chain()
    L = 40 * R0  # the chain no longer closes on itself through the box
    open_chain = [b for b in bonds if set(b) != {0, 11}]  # drop the bond that closes through the box
    sim = gf.Simulation(x, model=MODEL, boundary=gf.Periodic((L, L, L)), contacts=open_chain)
    with pytest.raises(PercolationError, match="does not span"):
        run_stages(sim, [Stretch(boundary_speed=0.1, grid=100)])


def test_fast_stretch_warns_and_dynamic_is_refused():
    """Between 0.3 c_s,eff and c_s,eff: a warning and quasi_static False; at or above: refused, naming
    both speeds, unless allow_dynamic."""
    from granular_fw.physics import sound_speed_eq10
    from granular_fw.protocol.stages import DynamicStretchError

    x, bonds, Lx = branched_chain()
    sim = gf.Simulation(x, model=MODEL, boundary=gf.Periodic((Lx, 12 * R0, 12 * R0)), contacts=bonds)
    sim.prime()
    cs = float(sound_speed_eq10(MODEL.material, sim.filling_factor()))
    st = Stretch(boundary_speed=0.5 * cs, grid=100)
    with pytest.warns(PhysicsWarning, match="c_s,eff"):
        st.start(sim, {})
    assert not st.quasi_static and st.speed_ratio == pytest.approx(0.5)
    with pytest.raises(DynamicStretchError, match=r"v_b = .* m/s .* c_s,eff = .* m/s"):
        Stretch(boundary_speed=1.5 * cs, grid=100).start(sim, {})
    st = Stretch(boundary_speed=1.5 * cs, grid=100, allow_dynamic=True)
    with pytest.warns(PhysicsWarning):
        st.start(sim, {})
    assert not st.quasi_static
    st = Stretch(boundary_speed=0.1 * cs, grid=100)
    st.start(sim, {})
    assert st.quasi_static


SMALL = dict(n=32, phi_init=0.25, compression_rate=3e-4, boundary_speed=2.0, seed=4, window=1000)


def test_restart_is_bitwise(tmp_path):
    cfg = TensileConfig(**SMALL)
    ref = run_tensile(cfg, out=str(tmp_path / "ref.h5"), plots=False)
    # interrupt at a checkpoint during compression, resume; then again during stretching
    out = str(tmp_path / "cut.h5")
    total = ref["steps"]
    import h5py

    walls = []
    for stop in (total // 3, total - 2000):
        r = run_tensile(cfg, out=out, checkpoint_every=1000, max_steps=stop, plots=False)
        assert r["interrupted_at_step"] >= stop
        with h5py.File(out + ".ckpt") as h:
            walls.append(float(h["extra"].attrs["wall_s"]))
    res = run_tensile(cfg, out=out, checkpoint_every=1000, plots=False)
    for k in ("tensile_strength_Pa", "phi_at_peak", "steps", "contacts_end"):
        assert res[k] == ref[k], k
    # the run's wall time is that of all three segments, not of the last one
    assert 0 < walls[0] < walls[1] < res["wall_time_s"]

    with h5py.File(tmp_path / "ref.h5") as a, h5py.File(out) as b:
        assert np.array_equal(a["particles/all/position/value"][-1], b["particles/all/position/value"][-1])
        assert np.array_equal(a["observables/tensile_stress/value"][()], b["observables/tensile_stress/value"][()])
        for ds in ("observables/tensile_stress/value", "observables/filling_factor/value", "particles/all/position/value"):
            assert "unit" in a[ds].attrs


def test_kill9_resume(tmp_path):
    """kill -9 at a random moment; the output is never corrupt and the resumed run reaches the same result."""
    import h5py

    args = [sys.executable, "-m", "granular_fw.cli", "tensile", "--n", "32", "--phi-init", "0.25",
            "--compression-rate", "3e-4", "--v-b", "2.0", "--seed", "4", "--window", "1000"]
    ref = tmp_path / "ref.json"
    subprocess.run(args + ["--out", str(tmp_path / "ref.h5"), "--json", str(ref)], check=True, capture_output=True)
    out = tmp_path / "run.h5"
    proc = subprocess.Popen(args + ["--out", str(out), "--checkpoint-every", "2000"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ckpt = str(out) + ".ckpt"
    t0 = time.time()
    while not os.path.exists(ckpt) and time.time() - t0 < 120:
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert os.path.exists(ckpt)
    with h5py.File(out) as h:  # the last flushed file is complete
        assert h["particles/all/position/value"].shape[-1] == 3
    res = tmp_path / "res.json"
    subprocess.run(args + ["--out", str(out), "--checkpoint-every", "2000", "--json", str(res)], check=True,
                   capture_output=True)
    a, b = json.loads(ref.read_text()), json.loads(res.read_text())
    for k in ("tensile_strength_Pa", "phi_at_peak", "steps"):
        assert a[k] == b[k], k
    assert not os.path.exists(ckpt)


def test_config_errors(tmp_path):
    bad = tmp_path / "run.toml"
    bad.write_text("n = 1024\nphi_inti = 0.1\n")
    with pytest.raises(ValueError, match="phi_inti"):
        TensileConfig.from_toml(bad)
    with pytest.raises(ValueError, match="n must be a power of two"):
        TensileConfig(n=1000)
    with pytest.raises(ValueError, match="phi_init"):
        TensileConfig(phi_init=0.9)
    with pytest.raises(ValueError, match="v_b"):
        TensileConfig(boundary_speed=-1)
    good = tmp_path / "ok.toml"
    good.write_text('n = 256\nphi_init = 0.3\nmaterial = "silicate"\nradius = 6e-7\n')
    cfg = TensileConfig.from_toml(good)
    assert cfg.n == 256 and cfg.model().constants.r0 == 6e-7


def test_virial_observer_periodic(tmp_path):
    R0 = MODEL.radius
    L = 12 * R0
    x = np.array([[0.0, 0, 0], [2 * R0 - MODEL.constants.delta0, 0, 0]])
    vs = VirialStress(every=10)
    sim = gf.Simulation(x, model=MODEL, boundary=gf.Periodic((L, L, L)), contacts=[(0, 1)], observers=[vs])
    sim.run(100)
    p = sim.pressure_tensor()
    assert p.shape == (3, 3) and np.all(np.isfinite(p))
    assert len(vs.records["tensile_stress"]) == 10


def test_compressed_state_serves_a_sweep(tmp_path):
    """One compression, states saved at two targets; stretching the saved state gives bitwise the result
    of the straight BCCA -> compress -> stretch pipeline (model_spec F; issue 4 'Compress snapshots')."""
    from granular_fw.protocol.tensile import read_state_info, run_compress, state_path

    cfg = TensileConfig(**SMALL)
    ref = run_tensile(cfg, out=str(tmp_path / "ref.h5"), plots=False)
    comp = run_compress(cfg, [0.2, SMALL["phi_init"]], out=str(tmp_path / "c.h5"), states_dir=str(tmp_path / "st"))
    assert sorted(comp["states"]) == [0.2, SMALL["phi_init"]]
    info = read_state_info(state_path(str(tmp_path / "st"), 0.2))
    assert 0.2 <= info["phi"] < 0.21
    path = state_path(str(tmp_path / "st"), SMALL["phi_init"])
    # the state's seed and target win over the configuration's
    other = {**SMALL, "seed": 9, "phi_init": 0.3}
    res = run_tensile(TensileConfig(**other, initial_state=path), out=str(tmp_path / "s.h5"), plots=False)
    for k in ("tensile_strength_Pa", "phi_at_peak", "phi_init", "steps", "contacts_end"):
        assert res[k] == ref[k], k
    import h5py

    with h5py.File(tmp_path / "s.h5") as h:
        assert h["parameters"].attrs["config.seed"] == SMALL["seed"]
    assert res["stretch_steps"] < res["steps"]
    # a state made with other physics is refused, naming the setting
    with pytest.raises(ValueError, match="surface_energy"):
        run_tensile(TensileConfig(**SMALL, initial_state=path, surface_energy=0.05), out=str(tmp_path / "x.h5"))
    with pytest.raises(FileNotFoundError, match="initial_state"):
        run_tensile(TensileConfig(**SMALL, initial_state=str(tmp_path / "nope.h5")), out=str(tmp_path / "y.h5"))


def test_coarsen_windows():
    """Merged windows: step-weighted means, the longest group with <= 10 % phi change."""
    from granular_fw.protocol.tensile import coarsen_windows

    phi = 0.2 / (1 + 0.03 * np.arange(1, 21))  # L grows 3 % of L0 per window
    px = np.arange(20.0)
    counts = np.full(20, 100)
    counts[1] = 300
    pm, phim, k = coarsen_windows(px, phi, counts, 0.2)
    assert k == 3  # 3 windows: phi 0.2 -> 0.2/1.09, a 8.3 % change; 4 would be 10.7 %
    assert len(pm) == 6
    assert pm[0] == pytest.approx((0 * 100 + 1 * 300 + 2 * 100) / 500)
    assert pm[1] == pytest.approx(4.0) and phim[1] == pytest.approx(phi[3:6].mean())


def test_virial_observers_own_their_windows():
    """Two VirialStress observers with windows of 10 and 30 steps on one stretched, vibrating chain:
    observing never changes the engine's totals (observers only read), and the 30-step means are the
    averages of three 10-step means (to round-off: both are differences of the same running totals)."""
    R0 = MODEL.radius
    L = 12 * R0
    rng = np.random.default_rng(5)
    x = np.array([[0.0, 0, 0], [2 * R0 - MODEL.constants.delta0, 0, 0], [0, 2 * R0 - MODEL.constants.delta0, 0]])
    v = rng.normal(size=x.shape) * 0.3
    fine, coarse = VirialStress(every=10), VirialStress(every=30)
    sim = gf.Simulation(x, velocities=v, model=MODEL, boundary=gf.MovingPeriodic((L, L, L), boundary_speed=0.5, axis=0),
                        contacts=[(0, 1), (0, 2)], observers=[fine, coarse])
    sim.run(90)
    before = sim.accum.copy()
    fine.observe(sim)  # an extra reading closes an empty window: no record, no engine change
    assert np.array_equal(sim.accum, before)
    assert len(fine.records["tensile_stress"]) == 9 and len(coarse.records["tensile_stress"]) == 3
    f = np.asarray(fine.records["pressure_tensor"]).reshape(3, 3, 3, 3).mean(axis=1)
    c = np.asarray(coarse.records["pressure_tensor"])
    scale = np.abs(c).max()
    assert scale > 0
    np.testing.assert_allclose(f, c, rtol=0, atol=1e-12 * scale)
    total, count = sim.stress_totals()
    assert count == 90
    np.testing.assert_allclose(total / count, c.mean(axis=0), rtol=0, atol=1e-12 * scale)


def test_compression_resumes_bitwise_and_counts_its_whole_wall_time(tmp_path):
    """A compression stopped at a checkpoint (as kill -9 leaves it) resumes to bitwise the states of an
    uninterrupted one, keeps the states written before the stop, and reports the wall time of all its
    segments; the checkpoint is removed at the end, and one of other targets is refused."""
    import h5py

    from granular_fw.protocol.tensile import run_compress, state_path

    cfg = TensileConfig(**SMALL)
    targets = [0.2, SMALL["phi_init"]]
    ref = run_compress(cfg, targets, out=str(tmp_path / "ref.h5"), states_dir=str(tmp_path / "ref"))
    out, sdir = str(tmp_path / "cut.h5"), str(tmp_path / "cut")
    stops = (ref["steps"] // 3, ref["steps"] - 1500)  # before and after the phi = 0.2 state is written
    walls = []
    for stop, written in zip(stops, (False, True)):
        r = run_compress(cfg, targets, out=out, states_dir=sdir, checkpoint_every=1000, max_steps=stop)
        assert r["interrupted_at_step"] >= stop and os.path.exists(out + ".ckpt")
        assert os.path.exists(state_path(sdir, 0.2)) == written
        with h5py.File(out + ".ckpt") as h:
            walls.append(float(h["extra"].attrs["wall_s"]))
    assert 0 < walls[0] < walls[1]
    with pytest.raises(ValueError, match="different configuration"):
        run_compress(cfg, [0.2], out=out, states_dir=sdir, checkpoint_every=1000)
    res = run_compress(cfg, targets, out=out, states_dir=sdir, checkpoint_every=1000)
    assert res["steps"] == ref["steps"] and sorted(res["states"]) == targets
    assert res["wall_time_s"] > walls[1]
    assert res["at_targets"] == ref["at_targets"]
    assert not os.path.exists(out + ".ckpt")
    for t in targets:
        with h5py.File(state_path(str(tmp_path / "ref"), t)) as a, h5py.File(state_path(sdir, t)) as b:
            keys = [k for k in a if isinstance(a[k], h5py.Dataset)]
            assert {"x", "v", "w", "hist"} <= set(keys)
            for key in keys:
                assert np.array_equal(a[key][()], b[key][()]), (t, key)
    # the stretch from the resumed state equals that from the uninterrupted one
    runs = [run_tensile(TensileConfig(**SMALL, initial_state=state_path(d, SMALL["phi_init"])),
                        out=str(tmp_path / f"s{k}.h5"), plots=False)
            for k, d in enumerate((str(tmp_path / "ref"), sdir))]
    for k in ("tensile_strength_Pa", "phi_at_peak", "steps", "contacts_end"):
        assert runs[0][k] == runs[1][k], k
