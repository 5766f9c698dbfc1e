"""Issue 9: grid expansion and hashing, resumable sweeps (kill -9), the dask executor, bootstrap fits."""

import glob
import io
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from granular_fw.sweep.collect import VOLATILE, collect_rows
from granular_fw.sweep.fits import coefficient_c, fit_c, fit_eq25, fit_eq31, power_law
from granular_fw.sweep.grid import GridError, _digest, expand, load_grid, run_hash, state_hash
from granular_fw.sweep.runner import run_sweep

# 12 runs of N = 32 (~0.5 s each once compiled), 3 compressions (one per seed) serving both phi_init,
# and one run refused before its first step (v_b above c_s,eff without allow_dynamic): a recorded failure
TINY = """
n = 32
window = 1000
seeds = [1, 2, 3]
[sweep]
checkpoint_every = 5000
[[block]]
phi_init = [0.25, 0.3]
[[block.zip]]
boundary_speed = [1.0, 2.0]
relax_steps = [0, 1000]
[[block]]
phi_init = 0.25
boundary_speed = 50.0
relax_steps = 0
seeds = [1]
"""


# --- grids ---

def test_unknown_key_is_named_with_the_allowed_keys():
    with pytest.raises(GridError, match=r"unknown key 'phi_inti'.*allowed keys:.*phi_init"):
        expand({"phi_inti": [0.1, 0.2], "seeds": [1]})
    with pytest.raises(GridError, match=r"\[\[zip\]\] #1: unknown key 'v_b'"):
        expand({"seeds": [1], "zip": [{"v_b": [1.0], "phi_init": [0.1]}]})
    with pytest.raises(GridError, match="seeds = "):
        expand({"seed": 3, "seeds": [1]})
    with pytest.raises(GridError, match="no seeds"):
        expand({"phi_init": 0.1})
    with pytest.raises(GridError, match="equal lengths"):
        expand({"seeds": [1], "zip": [{"phi_init": [0.1, 0.2], "boundary_speed": [1.0]}]})
    with pytest.raises(GridError, match="phi_init"):  # the config's own validation, before any run
        expand({"seeds": [1], "phi_init": [0.1, 0.9]})


def test_product_zip_blocks_and_quick():
    runs = expand({"n": 64, "phi_init": [0.1, 0.2], "seeds": [1, 2],
                   "zip": [{"boundary_speed": [0.1, 1.0, 2.0], "window": [1000, 200, 100]}]})
    assert len(runs) == 2 * 3 * 2
    combos = {(r["phi_init"], r["boundary_speed"], r["window"], r["seed"]) for r in runs}
    assert len(combos) == 12 and all(r["n"] == 64 for r in runs)
    assert {(v, w) for _, v, w, _ in combos} == {(0.1, 1000), (1.0, 200), (2.0, 100)}
    # blocks: the union of sub-grids that inherit and override the top-level keys; duplicates once
    grid = {"n": 64, "seeds": [1, 2, 3], "radius": "0.1um",
            "block": [{"phi_init": [0.1, 0.2]}, {"phi_init": 0.1, "n": 128, "seeds": [1]}, {"phi_init": 0.1}],
            "quick": {"seeds": [1], "n": 32}}
    runs = expand(grid)
    assert len(runs) == 3 * 2 + 1
    assert sum(r["n"] == 128 for r in runs) == 1 and all(r["radius"] == 1e-7 for r in runs)
    quick = expand(grid, quick=True)
    assert sorted((r["n"], r["phi_init"], r["seed"]) for r in quick) == [(32, 0.1, 1), (32, 0.2, 1)]
    assert expand({"seeds": [1], "critical_rolling_displacement": ["8A", "3.2nm"]})[1][
        "critical_rolling_displacement"] == pytest.approx(3.2e-9, rel=1e-15)


def test_hash_stability():
    assert _digest({"b": 0.1, "a": 1}) == _digest({"a": 1, "b": 0.1}) == "8c5bd7a895436512"
    a = expand({"seeds": [1], "n": 64, "radius": 1e-7, "phi_init": 0.2})[0]
    b = expand({"phi_init": 0.2, "radius": "100nm", "n": 64, "seeds": 1})[0]
    assert run_hash(a) == run_hash(b)
    code = ("from granular_fw.sweep.grid import expand, run_hash; "
            "print(run_hash(expand({'seeds': [1], 'n': 64, 'radius': 1e-7, 'phi_init': 0.2})[0]))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert other.stdout.strip() == run_hash(a)
    runs = expand({"seeds": [1, 2], "n": 64, "phi_init": [0.2, 0.3], "boundary_speed": [1.0, 2.0],
                   "damping_coefficient": [0.01, 0.1]})
    assert len({run_hash(r) for r in runs}) == 16
    # one compressed state per (seed, physics, compression): phi_init and v_b share it
    assert len({state_hash(r) for r in runs}) == 4


def test_load_grid_names_the_file(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text("seeds = [1]\nphi_init = [0.1]\ngamma = 0.05\n")
    with pytest.raises(GridError, match=r"g\.toml.*unknown key 'gamma'"):
        load_grid(p)
    assert len(load_grid("quick").runs) > 0  # the committed grids expand


def test_committed_grids_expand():
    from granular_fw.sweep.grid import grids_dir

    names = sorted(f[:-5] for f in os.listdir(grids_dir()) if f.endswith(".toml"))
    assert {"quick", "fig4_n", "fig4_vb", "fig4_kn", "fig5_phi", "fig6_r0", "fig7_gamma", "fig8_xi",
            "fig11_silicate"} <= set(names)
    for name in names:
        g = load_grid(name)
        assert len({r["seed"] for r in g.runs}) >= (2 if name == "quick" else 5), name
        if name != "quick":
            assert len(load_grid(name, quick=True).runs) < len(g.runs)


# --- fits on synthetic tables (known exponents) ---

def _synthetic(exp_phi=1.8, exp_r=-1.0, exp_g=1.0, radii=(1e-7,), gammas=(0.1,), seeds=range(1, 11), sigma=0.05):
    rng = np.random.default_rng(7)
    rows = []
    for s in seeds:
        shape = rng.normal(0, sigma)  # a seed's aggregate: one offset shared by all its runs
        for phi in (0.02, 0.05, 0.1, 0.2, 0.3, 0.5):
            for r0 in radii:
                for g in gammas:
                    p = 6e5 * phi**exp_phi * (r0 / 1e-7) ** exp_r * (g / 0.1) ** exp_g
                    rows.append({"seed": s, "status": "ok", "material": "ice", "phi_init": phi, "radius": r0,
                                 "surface_energy": g,
                                 "tensile_strength_coarse_Pa": p * math.exp(shape + rng.normal(0, sigma))})
    return rows


@pytest.mark.parametrize("exponent", [1.8, 2.5])
def test_fit_eq25_recovers_a_known_exponent(exponent):
    f = fit_eq25(_synthetic(exponent), n_boot=300)
    assert abs(f["exp_phi_init"].value - exponent) < 0.03
    assert f["exp_phi_init"].contains(exponent) and f["exp_phi_init"].std < 0.03
    assert f["P0"].value == pytest.approx(6e5, rel=0.1)
    assert f["exp_phi_init"].n_seeds == 10 and f["exp_phi_init"].n_boot == 300
    assert fit_eq25(_synthetic(exponent), n_boot=300) == f  # fixed generator: reproducible intervals


def test_fit_eq31_exponents_of_r0_and_gamma():
    rows = _synthetic(radii=(1e-7, 3e-7, 9e-7), gammas=(0.1, 0.05, 0.025), seeds=range(1, 6))
    f = fit_eq31(rows, n_boot=200)
    assert abs(f["exp_radius"].value + 1.0) < 0.03 and abs(f["exp_surface_energy"].value - 1.0) < 0.03
    assert abs(f["exp_phi_init"].value - 1.8) < 0.03
    only_r = [r for r in rows if r["surface_energy"] == 0.1 and r["phi_init"] == 0.1]
    assert power_law(only_r)["exp_radius"] == pytest.approx(-1.0, abs=0.06)


def test_fit_c_of_eq33():
    from granular_fw.materials import material
    from granular_fw.physics import tensile_strength_eq33

    rng = np.random.default_rng(3)
    rows = [{"seed": s, "status": "ok", "material": "ice", "phi_init": phi, "radius": 1e-7, "surface_energy": None,
             "tensile_strength_coarse_Pa": float(tensile_strength_eq33(material("ice"), phi, 0.15)) * rng.lognormal(0, 0.05)}
            for s in range(1, 9) for phi in (0.05, 0.1, 0.2)]
    c = fit_c(rows, n_boot=300)
    assert abs(c.value - 0.15) < 0.005 and c.contains(0.15)
    rows[0]["eq33_prediction_Pa"] = float(tensile_strength_eq33(material("ice"), rows[0]["phi_init"]))
    assert coefficient_c(rows)["C"] == pytest.approx(c.value, rel=1e-12)  # the run's own Eq. 33 agrees


def test_fit_report_groups_and_effects():
    from granular_fw.sweep.fits import report

    rows = _synthetic(radii=(1e-7, 3e-7), seeds=range(1, 4))
    for r in rows:
        r["n"] = 1024 if r["seed"] != 3 else 4096  # an "other setting" that varies: reported as an effect
    text = report(rows, keys=("tensile_strength_coarse_Pa",), n_boot=50)
    assert "Eq. 25 at r0 = 0.1 um" in text and "Eq. 25 at r0 = 0.3 um" in text
    assert "exponent of radius = -1.0" in text and "effect of n on C" in text


@pytest.mark.parametrize("slope", [0.0, 0.15])
def test_effect_slope_pairs_runs_that_share_a_state(slope):
    """A v_b slope under seed-to-seed scatter 6x the within-seed noise, on fig4_vb's unbalanced design
    (fewer seeds at the slow speeds): the paired fit (one intercept per compressed state) recovers it
    tightly; the same numbers with a state per run cannot."""
    from granular_fw.materials import material
    from granular_fw.physics import tensile_strength_eq33
    from granular_fw.sweep.fits import effect_slope, report

    rng = np.random.default_rng(11)
    rows = []
    for s in range(1, 11):
        shape = rng.normal(0, 0.3)
        for vb in (None, 1.0) + ((0.1,) if s <= 6 else ()) + ((0.01,) if s <= 3 else ()):  # None: "auto"
            v = 0.44 if vb is None else vb
            p = float(tensile_strength_eq33(material("ice"), 0.1, 0.12)) * (v / 0.1) ** slope
            rows.append({"seed": s, "status": "ok", "material": "ice", "phi_init": 0.1, "boundary_speed": vb,
                         "boundary_speed_m_s": v, "state_hash": f"s{s}",
                         "tensile_strength_coarse_Pa": p * math.exp(shape + rng.normal(0, 0.05))})
    est, paired = effect_slope(rows, "boundary_speed", n_boot=300)
    assert paired and est.contains(slope) and est.hi - est.lo < 0.08, est
    assert est.contains(0.0) == (slope == 0.0)
    for i, r in enumerate(rows):
        r["state_hash"] = f"r{i}"
    loose, paired = effect_slope(rows, "boundary_speed", n_boot=300)
    assert not paired and loose.hi - loose.lo > 2 * (est.hi - est.lo)
    assert effect_slope([r for r in rows if r["boundary_speed"] == 0.1], "boundary_speed") is None
    text = report(rows, keys=("tensile_strength_coarse_Pa",), n_boot=50)
    assert "d ln C / d ln boundary_speed" in text


# --- sweeps: kill -9 and rerun, dask against the pool (bitwise: each run is single-threaded) ---

def _measured_or_failed(res_or_rows):
    """(ok, failed measurements) of the tiny grid: at N = 32 some runs measure no tensile strength (a
    negative P_max, or a stress that never rose above its start), which a sweep counts failed (issue 29)."""
    rows = res_or_rows
    ok = [r for r in rows if r["status"] == "ok"]
    unmeasured = [r for r in rows if r["status"] == "failed" and "no tensile strength measured" in r.get("error", "")]
    return ok, unmeasured


def _table(out):
    rows = collect_rows(str(out))
    ok, unmeasured = _measured_or_failed(rows)
    assert len(ok) + len(unmeasured) == 12 and len(ok) >= 6, [r.get("error") for r in rows]
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    grid = d / "tiny.toml"
    grid.write_text(TINY)
    t0 = time.perf_counter()
    res = run_sweep(load_grid(grid), d / "pool", workers=2, stream=io.StringIO())
    # 12 runs, one refused (v_b = 50 m/s); the failed measurements of N = 32 count as failed (issue 29)
    assert res["runs"] == 13 and res["done"] + res["failed"] == 13 and res["done"] >= 6, res
    return grid, _table(d / "pool"), time.perf_counter() - t0


@pytest.mark.slow
def test_sweep_table_failure_and_rerun(tiny):
    """The table has every run; the refused run is recorded (with its traceback) and did not stop the
    sweep; one compression per seed served both phi_init; a rerun finds nothing left to do."""
    grid, ref, _ = tiny
    out = os.path.join(os.path.dirname(grid), "pool")
    assert len(ref) == 13 and len({r["hash"] for r in ref}) == 13
    ok = [r for r in ref if r["status"] == "ok"]
    assert all(math.isfinite(r["tensile_strength_Pa"]) and r["steps"] > 0 and r["version"] for r in ok)
    _, unmeasured = _measured_or_failed(ref)
    bad = [r for r in ref if r["status"] == "failed" and r not in unmeasured]
    assert len(bad) == 1 and bad[0]["boundary_speed"] == 50.0 and "stretch: " in bad[0]["error"]
    err = json.loads(open(os.path.join(out, "runs", bad[0]["hash"] + ".error.json")).read())
    assert "Traceback" in err["traceback"] and err["settings"]["boundary_speed"] == 50.0
    assert len(os.listdir(os.path.join(out, "states"))) == 3
    # each row says how static its state's compression was up to its own phi_init (a running maximum)
    for r in ok:
        assert 0 < r["state_contacts_per_monomer"] < 12 and r["compression_max_kinetic_over_breaking_spanning"] >= 0
        assert r["compression_max_face_over_sound_speed_spanning"] >= 0
    by_state = {}
    for r in ok:
        by_state.setdefault(r["state_hash"], {})[r["phi_init"]] = r["compression_max_kinetic_over_breaking_spanning"]
    for ks in by_state.values():
        vals = [ks[p] for p in sorted(ks)]
        assert vals == sorted(vals), ks
    t0 = time.perf_counter()
    res = run_sweep(load_grid(grid), out, workers=2, retry_failed=False, stream=io.StringIO())
    assert res["done"] == len(ok) and res["skipped_failed"] == 13 - len(ok) and time.perf_counter() - t0 < 10


@pytest.mark.slow
def test_kill9_then_rerun_gives_the_same_table(tiny, tmp_path):
    psutil = pytest.importorskip("psutil")
    grid, ref, _ = tiny
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "granular_fw.cli", "sweep", str(grid), "--out", str(out), "--no-collect"]
    proc = subprocess.Popen(cmd + ["--workers", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs"
    t0 = time.time()
    children = []
    while time.time() - t0 < 900:  # ~15 s on idle cores; generous for shared ones
        try:
            children = psutil.Process(proc.pid).children(recursive=True) or children
        except psutil.NoSuchProcess:
            pass
        if runs.is_dir() and any(f.endswith(".json") and not f.startswith(".") for f in os.listdir(runs)):
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_done = len([f for f in os.listdir(runs) if f.endswith(".json") and not f.startswith(".")])
    assert 0 < n_done < 13, n_done  # results and error records
    # the workers die with the sweep: no orphan writes behind the rerun
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive
    subprocess.run(cmd + ["--workers", "1"], capture_output=True, timeout=1200)
    assert _table(out) == ref


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table(tiny, tmp_path):
    pytest.importorskip("distributed")
    grid, ref, _ = tiny
    res = run_sweep(load_grid(grid), tmp_path / "dask", workers=2, dask="local", stream=io.StringIO())
    assert res["done"] == len([r for r in ref if r["status"] == "ok"]) and res["done"] + res["failed"] == 13
    assert _table(tmp_path / "dask") == ref


def test_with_seeds_keeps_the_hashes_and_names_a_missing_seed():
    g = load_grid("fig5_phi")
    part = g.with_seeds([1, 3])
    assert {r["seed"] for r in part.runs} == {1, 3}
    # the same runs as in the whole grid: a later sweep of the whole grid skips them
    assert {run_hash(r) for r in part.runs} == {run_hash(r) for r in g.runs if r["seed"] in (1, 3)}
    assert len(part.runs) == sum(r["seed"] in (1, 3) for r in g.runs)
    with pytest.raises(GridError, match=r"--seeds \[99\] not in the grid"):
        g.with_seeds([1, 99])


def test_fit_where_takes_equalities_and_ranges():
    from granular_fw.sweep.cli import _keep, _parse_where

    conds = _parse_where(["phi_init<=0.3", "seed>1", "material=ice"])
    assert conds == [("phi_init", "<=", 0.3), ("seed", ">", 1), ("material", "=", "ice")]
    rows = [{"phi_init": p, "seed": s, "material": "ice"} for p in (0.1, 0.3, 0.5) for s in (1, 2)]
    kept = [r for r in rows if all(_keep(r, *c) for c in conds)]
    assert [(r["phi_init"], r["seed"]) for r in kept] == [(0.1, 2), (0.3, 2)]
    assert _keep({"phi_init": 0.1 + 1e-15}, "phi_init", "=", 0.1)  # floats equal to 1e-12 relative
    with pytest.raises(ValueError, match="needs a number"):
        _parse_where(["material<ice"])
    with pytest.raises(ValueError, match="--where takes KEY=VALUE"):
        _parse_where(["phi_init"])


def test_sweep_cost_counts_a_shared_compression_once():
    """Two phi_init runs from one compressed state and one from another: the compressions are counted
    once each, the runs' own steps are relax + stretch (not the compression steps their counter carries)."""
    from granular_fw.sweep.collect import format_cost, sweep_cost

    def row(sh, phi, relax, stretch, wall, comp_steps, comp_wall, status="ok"):
        return {"status": status, "n": 1024, "state_hash": sh, "phi_init": phi, "relax_steps_measured": relax,
                "stretch_steps": stretch, "wall_time_s": wall, "compress_steps": comp_steps,
                "compress_particle_steps": comp_steps * 1024, "compress_wall_time_s": comp_wall,
                "steps": comp_steps + relax + stretch}

    rows = [row("a", 0.1, 100, 900, 10.0, 5000, 60.0), row("a", 0.2, 100, 400, 5.0, 5000, 60.0),
            row("b", 0.1, 200, 800, 12.0, 7000, 90.0), {"status": "failed", "n": 1024}]
    c = sweep_cost(rows)
    assert c["runs"] == 3 and c["compressions"] == 2
    assert c["compress_particle_steps"] == (5000 + 7000) * 1024
    assert c["particle_steps"] == (1000 + 500 + 1000 + 5000 + 7000) * 1024
    assert c["core_hours"] == pytest.approx((10 + 5 + 12 + 60 + 90) / 3600)
    assert "3 runs, 2 compressions" in format_cost(c)


@pytest.mark.slow
def test_rerun_recomputes_from_the_states_and_reports_reproduction(tiny, tmp_path):
    """--rerun: every finished run runs again from its compressed state (no compression), the replaced
    results are kept in runs/superseded/, the same code reproduces each one exactly, and an interrupted
    rerun resumes with the same command instead of starting over."""
    import shutil

    grid, ref, _ = tiny
    out = tmp_path / "rerun"
    shutil.copytree(os.path.join(os.path.dirname(grid), "pool"), out)
    compressions = {p: os.path.getmtime(p) for p in glob.glob(str(out / "states" / "*" / "done.json"))}
    res = run_sweep(load_grid(grid), out, workers=2, retry_failed=False, rerun=True, stream=io.StringIO())
    n_ok = len([r for r in ref if r["status"] == "ok"])  # the measured runs (issue 29)
    assert res["done"] == n_ok and len(res["rerun"]["same"]) == n_ok and not res["rerun"]["differ"], res["rerun"]
    assert len(os.listdir(out / "runs" / "superseded")) == n_ok
    assert {p: os.path.getmtime(p) for p in compressions} == compressions  # the states were reused
    assert _table(out) == ref
    # interrupted: two results of the rerun are missing; the same command runs just those two
    gone = res["rerun"]["same"][:2]
    for h in gone:
        os.remove(out / "runs" / f"{h}.json")
    log = io.StringIO()
    res2 = run_sweep(load_grid(grid), out, workers=2, retry_failed=False, rerun=True, stream=log)
    assert len(res2["rerun"]["same"]) == n_ok and "2 to run" in log.getvalue()
    assert _table(out) == ref


def test_a_killed_compression_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    """compress_task checkpoints the compression (states/<sh>/compress.h5.ckpt) and a rerun resumes it:
    the checkpoint of a cut compression is marked with a wall time of 1e6 s, and the finished task's
    record carries it, with the states and steps of an uninterrupted compression."""
    import h5py

    from granular_fw.protocol.tensile import run_compress
    from granular_fw.sweep.collect import read_json, states_done_path
    from granular_fw.sweep.grid import make_config, state_settings
    from granular_fw.sweep import runner
    from granular_fw.sweep.runner import compress_task

    # the task runs in this process: keep the pool worker's environment (NUMBA_NUM_THREADS=1) out of it
    monkeypatch.setattr(runner, "worker_init", lambda: None)
    grid = tmp_path / "tiny.toml"
    grid.write_text(TINY)
    run = next(r for r in load_grid(grid).runs if r["seed"] == 2)
    sh, settings, targets = state_hash(run), state_settings(run), [0.25, 0.3]
    cfg = make_config({**settings, "phi_init": 0.3, "threads": 1})
    ref = compress_task(str(tmp_path / "ref"), sh, settings, targets, {}, checkpoint_every=1000)
    assert ref["ok"], ref
    sdir = tmp_path / "cut" / "states" / sh
    cut = run_compress(cfg, targets, out=str(sdir / "compress.h5"), states_dir=str(sdir), checkpoint_every=1000,
                       max_steps=ref["steps"] // 2)
    assert "interrupted_at_step" in cut
    from granular_fw.checksum import write_checksum

    with h5py.File(sdir / "compress.h5.ckpt", "a") as h:
        h["extra"].attrs["wall_s"] = 1e6
        write_checksum(h)  # the checksum covers attributes (issue 29): a marked checkpoint is re-sealed
    res = compress_task(str(tmp_path / "cut"), sh, settings, targets, {}, checkpoint_every=1000)
    assert res["ok"] and res["steps"] == ref["steps"], res
    rec = read_json(states_done_path(str(tmp_path / "cut"), sh), None)["compressions"][-1]
    assert rec["wall_time_s"] > 1e6
    assert not (sdir / "compress.h5.ckpt").exists()
    a = read_json(states_done_path(str(tmp_path / "ref"), sh), None)["compressions"][-1]
    assert rec["at_targets"] == a["at_targets"]
    # a checkpoint of other targets (the grid gained a phi_init) is dropped, and the task compresses again
    odir = tmp_path / "other" / "states" / sh
    cut = run_compress(cfg, [0.25], out=str(odir / "compress.h5"), states_dir=str(odir), checkpoint_every=1000,
                       max_steps=ref["steps"] // 2)
    assert "interrupted_at_step" in cut
    res = compress_task(str(tmp_path / "other"), sh, settings, targets, {}, checkpoint_every=1000)
    assert res["ok"] and res["steps"] == ref["steps"], res
    assert not (odir / "compress.h5.ckpt").exists()


def test_rerun_comparison_reads_the_results_both_record(tmp_path):
    """A result key an upgrade added is not a difference; a changed value, and a changed value only, is."""
    from granular_fw.sweep.collect import atomic_write_json, result_path
    from granular_fw.sweep.runner import SUPERSEDED, compare_superseded

    old = {"tensile_strength_coarse_Pa": 1.0, "steps": 10, "wall_time_s": 5.0}
    new = {**old, "wall_time_s": 7.0, "boundary_speed_over_breaking_speed": 0.08}
    os.makedirs(tmp_path / "runs" / SUPERSEDED)
    for h, (a, b) in {"same": (old, new), "moved": (old, {**new, "steps": 11})}.items():
        atomic_write_json(str(tmp_path / "runs" / SUPERSEDED / f"{h}.json"), {"results": a})
        atomic_write_json(result_path(str(tmp_path), h), {"results": b})
    rep = compare_superseded(str(tmp_path), ["same", "moved"])
    assert rep["same"] == ["same"] and rep["differ"] == {"moved": ["steps"]}


# --- issue 25: normalised keys, one realization counted once, per-point intervals, kernel versions ---

T19_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sweeps", "t19")


def test_a_default_written_out_hashes_as_the_default():
    from granular_fw.sweep.grid import normalised_settings

    bare = expand({"seeds": [1], "n": 64})[0]
    spelled = expand({"seeds": [1], "n": 64, "surface_energy": 0.1, "critical_rolling_displacement": "8A",
                      "stop_phi_change": 0.1, "spanning_speed_ratio": 0.3, "contact_model": "jkr_dt",
                      "boundary_speed": "auto", "relax_steps": "auto"})[0]
    assert run_hash(spelled) == run_hash(bare)
    # silicate's own gamma written out is silicate's default, ice's is not
    assert run_hash(expand({"seeds": [1], "material": "silicate", "surface_energy": 0.02})[0]) == \
        run_hash(expand({"seeds": [1], "material": "silicate"})[0])
    assert run_hash(expand({"seeds": [1], "material": "ice", "surface_energy": 0.02})[0]) != run_hash(bare)
    assert run_hash(normalised_settings(spelled)) == run_hash(bare)


def test_every_committed_record_keeps_its_name():
    """sweeps/t19/runs/<hash>.json: the normalised settings of every record hash to its file name."""
    from granular_fw.sweep.grid import normalised_settings

    names = glob.glob(os.path.join(T19_DIR, "runs", "*.json"))
    assert len(names) > 200
    for p in names:
        with open(p) as fh:
            rec = json.load(fh)
        assert run_hash(normalised_settings(rec["settings"])) == os.path.basename(p).split(".")[0], p


def test_the_two_records_of_one_realization_collapse_to_one():
    """N = 1024, seed 1, phi_init 0.1: 0e53bc3f41657040 (stop_phi_change 0.1) and ce4d49da7697e4db (a record
    of the rule before it, stop_phi_change None) stretch one state and measured the same P_max: one stays,
    the other is a duplicate of it, and the fiducial point counts seed 1 once."""
    from granular_fw.sweep.collect import points

    rows = collect_rows(T19_DIR, all_runs=True)
    by = {r["hash"]: r for r in rows}
    a, b = by["0e53bc3f41657040"], by["ce4d49da7697e4db"]
    assert a["state_hash"] == b["state_hash"] and a["tensile_strength_coarse_Pa"] == b["tensile_strength_coarse_Pa"]
    assert a["status"] == "ok" and b["status"] == "duplicate" and b["duplicate_of"] == a["hash"]
    assert a["realization"] == b["realization"]
    fid = [p for p in points(rows) if p["n"] == 1024 and p["phi_init"] == 0.1 and p["material"] == "ice"
           and p["radius"] == 1e-7 and p["surface_energy"] is None and p["critical_rolling_displacement"] is None
           and p["boundary_speed"] is None and p["damping_coefficient"] == 0.01]
    assert len(fid) == 1 and fid[0]["n_seeds"] == len(fid[0]["seeds"]) == 10  # seeds 1-10, each once
    # no realization is counted twice anywhere in the table
    ok = [r for r in rows if r["status"] == "ok"]
    assert len({(r["realization"], r["kernel_version"]) for r in ok}) == len(ok)
    assert sum(r["status"] == "duplicate" for r in rows) == 17
    # kept all with dedup=False (a deliberate stop-rule comparison)
    assert all(r["status"] != "duplicate" for r in collect_rows(T19_DIR, all_runs=True, dedup=False))


def test_points_carry_seed_count_mean_sd_and_the_t_interval():
    from granular_fw.sweep.collect import points
    from granular_fw.sweep.stats import t_quantile

    rows = [{"status": "ok", "n": 64, "phi_init": 0.1, "seed": s, "tensile_strength_coarse_Pa": p,
             "tensile_strength_Pa": 2 * p, "eq33_prediction_Pa": 1000.0, "phi_at_peak_coarse_over_phi_init": 0.5}
            for s, p in ((1, 800.0), (2, 1000.0), (3, 1200.0))]
    rows.append(dict(rows[0], n=128))  # another point
    pts = points(rows)
    assert len(pts) == 2
    p = next(p for p in pts if p["n"] == 64)
    assert p["n_seeds"] == 3 and p["seeds"] == [1, 2, 3] and p["kernel_version"] == "k1"
    assert p["ratio_to_eq33_mean"] == pytest.approx(1.0) and p["ratio_to_eq33_sd"] == pytest.approx(0.2)
    half = t_quantile(0.975, 2) * 0.2 / math.sqrt(3)
    assert [p["ratio_to_eq33_ci95_lo"], p["ratio_to_eq33_ci95_hi"]] == pytest.approx([1 - half, 1 + half])
    assert p["ratio_to_eq33_fine_mean"] == pytest.approx(2.0)


def test_two_kernel_versions_are_never_pooled():
    from granular_fw.sweep.collect import KernelMixError, check_kernels, points
    from granular_fw.sweep.fits import report

    rows = [{"status": "ok", "n": 64, "phi_init": f, "seed": s, "tensile_strength_coarse_Pa": 1000.0 * f ** 1.8 * (1 + 0.1 * s),
             "tensile_strength_Pa": 1100.0 * f ** 1.8, "eq33_prediction_Pa": 1000.0 * f ** 1.8 * 0.12 / 0.12,
             **({"kernel_version": "k2"} if s == 3 else {})} for s in (1, 2, 3) for f in (0.1, 0.2)]
    p = points(rows)
    assert all("mix kernel versions ['k1', 'k2']" in q["error"] for q in p) and "ratio_to_eq33_mean" not in p[0]
    with pytest.raises(KernelMixError, match="k1.*k2"):
        check_kernels(rows)
    text = report(rows, n_boot=50)
    assert "=== kernel k1" in text and "=== kernel k2" in text
    from granular_fw.sweep.fits import fit_c

    with pytest.raises(KernelMixError, match="the runs of this fit mix kernel versions"):
        fit_c(rows, n_boot=10)
    assert fit_c([r for r in rows if "kernel_version" not in r], n_boot=10).n_seeds == 2


def test_records_of_another_kernel_are_never_counted_as_done(tmp_path):
    """A result or a compressed state made by another kernel formulation (issue 24: k1 records carry no
    ``kernel_version``) is not done: the states are not ready, and run_sweep moves the result to
    runs/superseded/ before planning, so it runs again instead of being pooled with this kernel's."""
    import json

    from granular_fw.engine import KERNEL_VERSION
    from granular_fw.sweep.collect import ready_states, record_kernel, result_path, states_done_path
    from granular_fw.sweep.plan import plan

    grid = tmp_path / "tiny.toml"
    grid.write_text(TINY)
    g = load_grid(grid)
    out = tmp_path / "sw"
    (out / "runs").mkdir(parents=True)
    h = run_hash(g.runs[0])
    sh = state_hash(g.runs[0])
    with open(result_path(str(out), h), "w") as fh:
        json.dump({"tensile_strength_Pa": 1.0}, fh)  # a k1 record: no kernel_version
    sdir = out / "states" / sh
    sdir.mkdir(parents=True)
    (sdir / "state_phi0.3.h5").write_bytes(b"x")
    with open(states_done_path(str(out), sh), "w") as fh:
        json.dump({"states": {"0.3": "state_phi0.3.h5"}, "compressions": []}, fh)
    assert record_kernel({}) == "k1" and KERNEL_VERSION != "k1"
    assert ready_states(str(out), sh) == {}  # compressed by k1: not ready for this kernel
    runs, done, *_ = plan(g, str(out))
    assert h in done  # the plan alone sees a file ...
    from granular_fw.sweep import runner

    from granular_fw.sweep.plan import supersede_other_kernels

    assert supersede_other_kernels(g, str(out), KERNEL_VERSION) == [h]  # what run_sweep does before planning
    runs, done, *_ = plan(g, str(out))
    assert h not in done
    assert (out / "runs" / "superseded" / f"{h}.json").exists()
    with open(result_path(str(out), h), "w") as fh:
        json.dump({"tensile_strength_Pa": 1.0, "kernel_version": KERNEL_VERSION}, fh)
    assert supersede_other_kernels(g, str(out), KERNEL_VERSION) == []  # this kernel's result stays done
    assert h in plan(g, str(out))[1]
