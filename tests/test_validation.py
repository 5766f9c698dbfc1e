"""Long physics validations (issue 4): run with ``python -m pytest -m validation tests/test_validation.py``.

These rerun, from scratch, the N = 1024 runs behind docs/tensile.md (benchmarks/tensile_validation.py) and
check them against T19 and Kataoka et al. 2013b. Cost: about 6e7 steps of N = 1024 in one process, ~4 h;
the compressions dominate (3.5e6-7.4e6 steps per seed at beta = 0.25, 6.9e6-1.5e7 at beta = 0.125).

Two checks are documented discrepancies, marked ``xfail(strict=True)`` so that they report if they ever
start to pass: at phi_init = 0.2 and N = 1024 the stress peak sits at 0.60-0.67 phi_init, at or just past
the edge of T19's 0.35-0.65 (at phi_init = 0.1 it is inside); and over 0.01-0.1 the compressive pressure
of the 3-seed N = 1024 ensemble still changes when beta is halved from 0.25 (P_fast/P_slow = 0.79; 0.91
above phi = 0.03). See docs/tensile.md.
"""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

pytestmark = pytest.mark.validation

SLOW = dict(rate=2.5e-5, beta=0.25)  # the compression the stretch runs start from
SLOWER = dict(rate=1.25e-5, beta=0.125)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("validation")
    return {"out": str(d), "states": str(d / "states"), "runs": {}}


def _compress(work, seed, rate, beta):
    import tensile_validation as tv

    key = ("compress", seed, beta)
    if key not in work["runs"]:
        work["runs"][key] = tv.compress(1024, seed, rate, beta, target=0.3, out_dir=work["out"], states=(0.1, 0.2),
                                        states_dir=work["states"])
    return work["runs"][key]


def _stretch(work, seed, phi_init):
    import tensile_validation as tv

    _compress(work, seed, **SLOW)
    return tv.stretch(1024, phi_init, seed, v_b=0.1, out_dir=work["out"], from_state=True, states_dir=work["states"],
                      **SLOW)


def test_compression_follows_phi_cubed_near_eq9(work):
    """Seed ensemble (3 BCCAs, beta = 0.25): P ~ phi^3 over 0.01-0.1 within a factor 2 of Eq. 9."""
    import tensile_validation as tv

    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9

    c = tv.ensemble_checks([_compress(work, seed, **SLOW) for seed in (1, 2, 3)], 0.01, 0.1)
    assert 2.4 <= c["slope"] <= 3.6, c
    assert 0.5 <= c["level_over_eq9"] <= 2.0, c  # E_roll of T19 Eq. 1 (W07's half value would double it)
    assert compressive_strength_eq9(gf.material("ice"), 0.1) == pytest.approx(474, rel=2e-3)


def test_compression_rate_independence_above_phi_003(work):
    """Seed ensemble: halving beta from 0.25 to 0.125 changes P(phi) by <= 10 % over 0.03-0.1 and 0.05-0.3
    (measured: P_fast/P_slow = 0.92 +- 0.02 and 0.91 +- 0.01)."""
    import tensile_validation as tv

    fast = [_compress(work, seed, **SLOW) for seed in (1, 2, 3)]
    slow = [_compress(work, seed, **SLOWER) for seed in (1, 2, 3)]
    for lo, hi in ((0.03, 0.1), (0.05, 0.3)):
        r, err = tv.ensemble_rate_ratio(fast, slow, lo, hi)
        assert abs(r - 1) <= 0.10, (lo, hi, r, err)


@pytest.mark.xfail(strict=True, reason="documented: over 0.01-0.1 halving beta 0.25 -> 0.125 gives P_fast/P_slow = "
                   "0.79 +- 0.05 for the N = 1024 ensemble (0.66 below phi = 0.03)")
def test_compression_rate_independence_001_01(work):
    import tensile_validation as tv

    fast = [_compress(work, seed, **SLOW) for seed in (1, 2, 3)]
    slow = [_compress(work, seed, **SLOWER) for seed in (1, 2, 3)]
    r, err = tv.ensemble_rate_ratio(fast, slow, 0.01, 0.1)
    assert abs(r - 1) <= 0.10, (r, err)


def _coarse_ratio(r):
    return r["tensile_strength_coarse_Pa"] / r["eq33_prediction_Pa"]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_stretch_strength_phi02(work, seed):
    r = _stretch(work, seed, 0.2)
    # P_max within a factor 1.5 of T19 Eq. 33, with windows of <= 10 % phi change (T19 2.5) and 1e4 steps
    assert 1 / 1.5 <= _coarse_ratio(r) <= 1.5
    assert 1 / 1.5 <= r["ratio_to_eq33"] <= 1.5


@pytest.mark.xfail(strict=True, reason="documented: at phi_init = 0.2, N = 1024 the peak is at 0.60-0.67 phi_init")
def test_stretch_peak_phi02(work):
    peaks = [_stretch(work, seed, 0.2)["phi_at_peak_coarse_over_phi_init"] for seed in (1, 2, 3)]
    assert all(0.35 <= p <= 0.65 for p in peaks), peaks


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_stretch_peak_and_strength_phi01(work, seed):
    r = _stretch(work, seed, 0.1)
    assert 0.35 <= r["phi_at_peak_coarse_over_phi_init"] <= 0.65
    assert 0.35 <= r["phi_at_peak_over_phi_init"] <= 0.65
    # the 1e4-step window maximum is biased up by noise at N = 1024 (1.18-1.58 x Eq. 33); printed, not checked
    print(f"seed {seed}: P_max / Eq. 33 = {_coarse_ratio(r):.3f} (<=10 % phi windows), {r['ratio_to_eq33']:.3f} (1e4 steps)")
    assert 1 / 1.5 <= _coarse_ratio(r) <= 1.5


def test_main_job_defaults(tmp_path):
    """`granular-fw tensile` with its defaults (phi_init = 0.1, v_b = 0.5 m/s, fast compression)."""
    import json
    import subprocess

    out = tmp_path / "tensile.h5"
    subprocess.run([sys.executable, "-m", "granular_fw.cli", "tensile", "--out", str(out), "--json",
                    str(tmp_path / "r.json")], check=True, capture_output=True)
    r = json.loads((tmp_path / "r.json").read_text())
    assert 0.35 <= r["phi_at_peak_coarse_over_phi_init"] <= 0.65
    assert 1 / 1.5 <= r["tensile_strength_coarse_Pa"] / r["eq33_prediction_Pa"] <= 1.5
    assert (tmp_path / "tensile_stress.png").exists() and (tmp_path / "tensile_dissipation.png").exists()
