"""Long physics validations (issue 4): run with ``python -m pytest -m validation``.

These run the real pipeline at N = 1024 (several minutes each on 2 cores) and check it against T19 and
Kataoka et al. 2013b. The numbers in docs/tensile.md come from benchmarks/tensile_validation.py, which
these tests call.
"""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

pytestmark = pytest.mark.validation


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("validation"))


def test_compression_follows_phi_cubed_and_is_rate_independent(results_dir):
    import tensile_validation as tv

    import granular_fw as gf
    from granular_fw.physics import compressive_strength_eq9

    fast = tv.compress(1024, 1, 1e-4, 1.0, target=0.12, out_dir=results_dir)
    slow = tv.compress(1024, 1, 5e-5, 0.5, target=0.12, out_dir=results_dir)
    checks = tv.compression_checks([fast, slow])
    for c in checks:
        assert 2.4 <= c["slope"] <= 3.6, c  # P ~ phi^3 over 0.01-0.1
        assert 0.5 <= c["level_over_eq9"] <= 2.0, c  # within a factor 2 of Eq. 9 (E_roll of T19 Eq. 1)
    edges = np.logspace(np.log10(0.02), np.log10(0.1), 5)
    pf = tv.binned(fast["phi"], fast["pressure"], edges)
    ps = tv.binned(slow["phi"], slow["pressure"], edges)
    ok = np.isfinite(pf) & np.isfinite(ps)
    assert np.all(np.abs(pf[ok] / ps[ok] - 1) <= 0.10)  # halving the rate changes P(phi) by <= 10 %
    assert compressive_strength_eq9(gf.material("ice"), 0.1) == pytest.approx(474, rel=2e-3)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_stretch_peak_and_strength(results_dir, seed):
    import tensile_validation as tv

    r = tv.stretch(1024, 0.2, seed, v_b=1.0, rate=1e-4, beta=1.0, out_dir=results_dir)
    assert 0.35 <= r["phi_at_peak_over_phi_init"] <= 0.65
    assert 1 / 1.5 <= r["ratio_to_eq33"] <= 1.5  # P_max within a factor 1.5 of T19 Eq. 33
