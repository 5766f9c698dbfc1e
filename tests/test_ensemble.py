"""Issue 25: confidence intervals (coverage against a known distribution), paired differences, and
``granular-fw tensile --seeds K``: the JSON's fields, its mean and interval recomputed from per_seed, a
rerun that reuses the finished seeds and prints the same table, a lost seed rerun alone, --precision."""

import json
import math
import os

import numpy as np
import pytest

from granular_fw.sweep import stats


# --- the interval code against a known distribution ---

def test_t_quantile_matches_the_tables():
    # Student's t, two-sided 95 %: 12.706 (1 dof), 4.303 (2), 2.776 (4), 2.262 (9); z = 1.960
    for dof, t in ((1, 12.7062), (2, 4.30265), (4, 2.77645), (9, 2.26216), (10_000, 1.96018)):
        assert stats.t_quantile(0.975, dof) == pytest.approx(t, abs=2e-4)


@pytest.mark.parametrize("n", [3, 5, 10])
def test_t_interval_covers_a_normal_mean_95_percent_of_the_time(n):
    """4000 samples of n draws from N(mu, sigma): the Student-t interval holds mu in 95 % of them. The band
    is +- 3.5 binomial s.d. (sqrt(0.95 0.05 / 4000) = 0.0034): [0.938, 0.962]. A 1.96-sigma (z) interval,
    the usual mistake at few seeds, covers 0.81 (n = 3) / 0.88 (n = 5) / 0.92 (n = 10) and fails it."""
    rng = np.random.default_rng(7 + n)
    mu, sigma, draws = 0.84, 0.19, 4000
    hit = hit_z = 0
    for _ in range(draws):
        x = rng.normal(mu, sigma, n)
        s = stats.summary(x)
        lo, hi = s["ci"]
        hit += lo <= mu <= hi
        hit_z += abs(x.mean() - mu) <= 1.96 * s["sem"]
        assert s["mean"] == pytest.approx(x.mean(), rel=1e-12)
        assert s["sd"] == pytest.approx(x.std(ddof=1), rel=1e-12)
    band = 3.5 * math.sqrt(0.95 * 0.05 / draws)
    assert abs(hit / draws - 0.95) <= band, hit / draws
    assert hit_z / draws < 0.95 - band  # the band can fail: the z interval is too narrow at few seeds


def test_bootstrap_interval_covers_at_ten_seeds_within_its_known_undercoverage():
    """The percentile bootstrap of a mean undercovers at small n (its width ~ sqrt((n-1)/n) z s/sqrt(n)):
    at n = 10 ~0.91-0.93. Over 600 samples (s.d. 0.011) it lies in [0.87, 0.96]."""
    rng = np.random.default_rng(3)
    hit = 0
    for _ in range(600):
        x = rng.normal(1.0, 0.2, 10)
        lo, hi = stats.bootstrap_interval(x, n_boot=800, seed=int(rng.integers(1 << 30)))
        hit += lo <= 1.0 <= hi
    assert 0.87 <= hit / 600 <= 0.96, hit / 600


def test_paired_difference_removes_the_shared_scatter():
    """y_i = x_i + 0.1 + noise of s.d. 0.01, x_i of s.d. 0.2: the paired interval holds 0.1 and is ~20x
    narrower than the unpaired difference of the two t intervals."""
    rng = np.random.default_rng(11)
    x = {s: v for s, v in enumerate(rng.normal(1.0, 0.2, 10))}
    y = {s: v + 0.1 + rng.normal(0, 0.01) for s, v in x.items()}
    y[99] = 5.0  # a seed only one arm has: not paired
    d = stats.paired(x, y)
    assert d["n"] == 10 and d["seeds"] == list(range(10))
    assert d["ci"][0] <= 0.1 <= d["ci"][1]
    unpaired = stats.summary(list(x.values()))["half_width"]
    assert d["half_width"] < unpaired / 10


def test_seeds_for_a_target_precision():
    # s.d. 19 % of the mean (N = 1024, docs/precision.md): n with t(n-1) 0.19 / sqrt(n) <= 0.05
    n = stats.seeds_for(0.19, 0.05)
    assert stats.t_quantile(0.975, n - 1) * 0.19 / math.sqrt(n) <= 0.05
    assert stats.t_quantile(0.975, n - 2) * 0.19 / math.sqrt(n - 1) > 0.05
    assert 55 <= n <= 62  # ~ (1.96 x 0.19 / 0.05)^2 = 55.5, plus the t correction
    with pytest.raises(ValueError, match="rel_sd"):
        stats.seeds_for(0.0, 0.05)


def test_summary_of_one_value_has_no_interval():
    s = stats.summary([1.0, float("nan"), None])
    assert s["n"] == 1 and s["mean"] == 1.0 and all(math.isnan(v) for v in s["ci"])


# --- seeds that fail ---

def test_a_failed_or_unmeasured_seed_is_reported_not_counted(tmp_path):
    from granular_fw.protocol.ensemble import _summaries, seed_row
    from granular_fw.sweep.collect import atomic_write_json, error_path, result_path
    from granular_fw.sweep.grid import run_hash, run_settings

    out = str(tmp_path)
    os.makedirs(os.path.join(out, "runs"))
    s = [run_settings({"n": 32, "seed": k}) for k in (1, 2, 3, 4)]
    good = {"tensile_strength_coarse_Pa": 900.0, "tensile_strength_Pa": 1000.0, "eq33_prediction_Pa": 1000.0,
            "phi_at_peak_coarse_over_phi_init": 0.5, "phi_at_peak_over_phi_init": 0.45, "wall_time_s": 1.0}
    atomic_write_json(result_path(out, run_hash(s[0])), {"settings": s[0], "results": good})
    atomic_write_json(result_path(out, run_hash(s[1])), {"settings": s[1], "results": dict(good, tensile_strength_coarse_Pa=1100.0)})
    atomic_write_json(error_path(out, run_hash(s[2])), {"settings": s[2], "error": "PercolationError: does not span"})
    atomic_write_json(result_path(out, run_hash(s[3])), {"settings": s[3], "results": dict(good, tensile_strength_coarse_Pa=None)})
    rows = [seed_row(out, x) for x in s]
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed"]
    assert "span" in rows[2]["error"] and "no positive, finite" in rows[3]["error"]
    assert rows[0]["ratio_to_eq33"] == 0.9 and rows[0]["ratio_to_eq33_fine"] == 1.0
    summ = _summaries(rows)
    assert summ["mean_ratio_to_eq33"] == pytest.approx(1.0)  # (0.9 + 1.1) / 2: failed seeds not counted
    half = stats.t_quantile(0.975, 1) * 0.2 / math.sqrt(2) / math.sqrt(2)
    assert summ["ci95_ratio_to_eq33"] == pytest.approx([1.0 - half, 1.0 + half])


def test_pair_refuses_a_setting_that_changes_the_compressed_state():
    from granular_fw.protocol.ensemble import run_ensemble
    from granular_fw.protocol.tensile import TensileConfig

    with pytest.raises(ValueError, match=r"--pair \['damping_coefficient'\].*boundary_speed"):
        run_ensemble(TensileConfig(n=32), 2, pair={"damping_coefficient": 0.1}, out="/nonexistent/x")


# --- the command, end to end (N = 64, short windows: ~1 min on 2 cores with the compiled step cached) ---

FAST = ["--n", "64", "--phi-init", "0.2", "--window", "1000", "--relax-steps", "0", "--v-b", "1.0"]


def _cli(*args):
    from granular_fw.cli import main

    return main(["tensile", *FAST, *args])


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory):
    d = tmp_path_factory.mktemp("ens")
    js = str(d / "out.json")
    assert _cli("--seeds", "3", "--workers", "2", "--json", js) == 0
    with open(js) as fh:
        return d, js, json.load(fh)


@pytest.mark.slow
def test_ensemble_json_fields_and_the_recomputed_interval(ensemble):
    from granular_fw.engine import KERNEL_VERSION

    _, _, rep = ensemble
    assert rep["kernel_version"] == KERNEL_VERSION and rep["n"] == 64
    assert rep["estimator"] == "tensile_strength_coarse_Pa" and "student-t" in rep["ci_method"]
    assert [r["seed"] for r in rep["per_seed"]] == [1, 2, 3]
    for r in rep["per_seed"]:
        assert {"seed", "tensile_strength_Pa", "ratio_to_eq33", "phi_at_peak_over_phi_init"} <= set(r)
    ok = [r for r in rep["per_seed"] if r["status"] == "ok"]
    assert len(ok) >= 2, rep["per_seed"]
    for r in ok:  # the ratio is the pinned P_max over Eq. 33
        assert r["ratio_to_eq33"] == pytest.approx(r["tensile_strength_Pa"] / r["eq33_prediction_Pa"], rel=1e-12)
    x = np.array([r["ratio_to_eq33"] for r in ok])
    assert rep["mean_ratio_to_eq33"] == pytest.approx(x.mean(), rel=1e-12)
    half = {2: 12.7062, 3: 4.30265}[len(x)] * x.std(ddof=1) / math.sqrt(len(x))
    lo, hi = rep["ci95_ratio_to_eq33"]
    assert abs((hi - lo) - 2 * half) <= 0.1 * 2 * half
    assert lo == pytest.approx(x.mean() - half, rel=1e-3) and hi == pytest.approx(x.mean() + half, rel=1e-3)
    assert len(rep["ci95_phi_at_peak_over_phi_init"]) == 2


@pytest.mark.slow
def test_rerun_reuses_the_finished_seeds_and_gives_the_same_table(ensemble, capsys):
    d, js, rep = ensemble
    runs = sorted((d / "out.seeds" / "runs").glob("*.json"))
    stamp = {p: p.stat().st_mtime_ns for p in runs}
    capsys.readouterr()
    assert _cli("--seeds", "3", "--workers", "2", "--json", js) == 0
    err = capsys.readouterr().err
    assert "3 done, 0 to run" in err
    assert {p: p.stat().st_mtime_ns for p in runs} == stamp  # not one record rewritten
    with open(js) as fh:
        again = json.load(fh)
    assert again["per_seed"] == rep["per_seed"] and again["ci95_ratio_to_eq33"] == rep["ci95_ratio_to_eq33"]
    # a seed whose record is lost runs again alone (from its cached compressed state) and gives the same row
    lost = d / "out.seeds" / "runs" / (rep["per_seed"][1]["hash"] + ".json")
    os.remove(lost)
    assert _cli("--seeds", "3", "--workers", "2", "--json", js) == 0
    assert "2 done, 1 to run (0 compressions)" in capsys.readouterr().err
    with open(js) as fh:
        third = json.load(fh)
    keep = ("seed", "tensile_strength_Pa", "ratio_to_eq33", "phi_at_peak_over_phi_init", "ratio_to_eq33_fine")
    assert [{k: r.get(k) for k in keep} for r in third["per_seed"]] == [{k: r.get(k) for k in keep} for r in rep["per_seed"]]


@pytest.mark.slow
def test_precision_adds_seeds_up_to_max_seeds_and_says_which(ensemble):
    d, js, _ = ensemble
    assert _cli("--seeds", "3", "--workers", "2", "--precision", "0.001", "--max-seeds", "4", "--json", js) == 0
    with open(js) as fh:
        rep = json.load(fh)
    assert rep["seeds_run"] == 4 and rep["precision"]["result"].startswith("NOT reached: --max-seeds 4")
    assert _cli("--seeds", "3", "--workers", "2", "--precision", "0.9", "--json", js) == 0
    with open(js) as fh:
        rep = json.load(fh)
    assert rep["seeds_run"] == 3 and rep["precision"]["result"].startswith("reached")


def test_welch_and_the_n_table(tmp_path):
    """Welch's interval holds a known shift of two normal samples; the N table reads the ensemble JSONs,
    gives the bias against the largest N and the seeds a +-5 % CI needs."""
    from granular_fw.protocol.ensemble import _summaries, write_json
    from granular_fw.protocol.ensemble_table import n_table

    rng = np.random.default_rng(5)
    x, y = rng.normal(1.0, 0.2, 40), rng.normal(0.8, 0.05, 10)
    w = stats.welch(x, y)
    assert w["ci"][0] <= -0.2 <= w["ci"][1] and w["diff"] == pytest.approx(y.mean() - x.mean())
    paths = []
    for n, vals in ((1024, x), (16384, y)):
        rows = [{"seed": i + 1, "status": "ok", "ratio_to_eq33": v, "ratio_to_eq33_fine": 1.1 * v,
                 "phi_at_peak_over_phi_init": 0.5, "tensile_strength_Pa": v, "wall_time_s": 10.0 * n / 1024}
                for i, v in enumerate(vals)]
        rep = {"n": n, "kernel_version": "k1", "seeds_ok": len(rows), "seeds_run": len(rows), "per_seed": rows,
               "ci_method": stats.T_METHOD, **_summaries(rows)}
        paths.append(str(tmp_path / f"n{n}.json"))
        write_json(paths[-1], rep)
    text = n_table(paths)
    row = next(line for line in text.splitlines() if line.startswith("| 1024 "))
    assert f"{w['diff'] * -1:+.3f}" in row  # N = 1024 minus N = 16384
    assert f"| {stats.seeds_for(x.std(ddof=1) / x.mean(), 0.05)} |" in row


def test_preset_ensemble_prediction_of_ci_and_wall_time():
    """--accuracy P --seeds K --predict-only: CI half-width t(K-1) s_rel / sqrt(K), the seeds the preset's
    target needs at that scatter, and ceil(K / workers) realizations of wall time per worker."""
    from granular_fw.protocol import presets
    from granular_fw.protocol.ensemble import predict_ensemble

    cfg = presets.config("standard")
    p = predict_ensemble(cfg, {"seed_scatter": 0.27, "wall_s": 100.0}, seeds=10, workers=4)
    assert p["ci_target"] == presets.CI_TARGETS["standard"] == 0.10
    assert p["ci_half_width"] == pytest.approx(2.26216 * 0.27 / math.sqrt(10), rel=1e-4)
    assert p["seeds_for_target"] == stats.seeds_for(0.27, 0.10)
    assert p["wall_s"] == 300.0 and p["core_s"] == 1000.0  # 10 seeds on 4 workers: 3 rounds
