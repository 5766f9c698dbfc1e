"""The analysis behind the validation checks (benchmarks/tensile_validation.py) on synthetic P(phi)."""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

import granular_fw as gf  # noqa: E402
from granular_fw.physics import compressive_strength_eq9  # noqa: E402


def _run(scale, exponent=3.0, noise=0.0, seed=0):
    phi = np.logspace(-2.2, np.log10(0.35), 4000)
    p = scale * compressive_strength_eq9(gf.material("ice"), 0.1) * (phi / 0.1) ** exponent
    p *= 1 + noise * np.random.default_rng(seed).standard_normal(len(phi))
    return {"phi": phi.tolist(), "pressure": p.tolist()}


def test_ensemble_slope_and_level():
    import tensile_validation as tv

    c = tv.ensemble_checks([_run(2.0), _run(1.0)], 0.01, 0.1)  # mean level 1.5 x Eq. 9
    assert c["slope"] == pytest.approx(3.0, abs=0.01)
    # bin means of phi^3 over log-uniform windows divided by the bin centre cubed: sinh(x)/x with
    # x = 3 ln(10) h for bins of half-width h = 0.05 dex, a 2.0 % upward bias of the level
    x = 3 * np.log(10) * 0.05
    assert c["level_over_eq9"] == pytest.approx(1.5 * np.sinh(x) / x, rel=3e-3)
    assert tv.ensemble_checks([_run(1.0, exponent=2.5)], 0.01, 0.1)["slope"] == pytest.approx(2.5, abs=0.01)


def test_rate_ratios():
    import tensile_validation as tv

    r, err = tv.rate_ratio(_run(1.0), _run(1.1), 0.01, 0.1)
    assert r == pytest.approx(1 / 1.1, rel=1e-3) and err < 1e-3
    r, err = tv.ensemble_rate_ratio([_run(1.0), _run(2.0)], [_run(1.2), _run(1.8)], 0.05, 0.3)
    assert r == pytest.approx(1.0, rel=1e-3)
    r, err = tv.rate_ratio(_run(1.0, noise=0.3, seed=1), _run(1.0, noise=0.3, seed=2), 0.01, 0.1)
    assert abs(r - 1) < 3 * err + 0.02 and err > 0.001  # scatter shows up in the error, not the mean
    assert np.isnan(tv.rate_ratio(_run(1.0), _run(1.0), 0.5, 0.6)[0])  # no windows there
