"""Issue 8, long: the main job with default flags holds for every material, radius and surface energy.

    python -m pytest -m validation tests/test_validation_rows.py

Each row changes one physical parameter of ``granular-fw tensile`` (N = 1024, seeds 1-3) and must give
a mean P_max (<= 10 % phi windows, T19 section 2.5) within 1.5x of Eq. 33 with that row's F_c and r0, every
peak in [0.35, 0.75] phi_init, and quasi-static stretches. Cost: ~1e8 steps in all, 4-6 h on 2 cores
(benchmarks/main_job_rows.py runs the same rows two at a time; docs/tensile.md has the table).
"""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

import main_job_rows as rows  # noqa: E402

pytestmark = pytest.mark.validation


def _group_params():
    for label, names in rows.ISSUE8_GROUPS.items():
        marks = []
        if label == "ice r0 = 0.9 um":
            # measured over 5 seeds: 0.55 +- 0.13 x Eq. 33 on the merged windows. The stretch is rolling-limited
            # at xi_crit / r0 = 9e-4, below the range Eq. 33 was fitted in (docs/tensile.md, "Two stress
            # scales"). strict: the day it passes, this marker has to go.
            marks = [pytest.mark.xfail(strict=True, reason="xi_crit / r0 = 9e-4: docs/tensile.md, Two stress scales")]
        yield pytest.param(label, names, marks=marks, id=names[0])


@pytest.mark.parametrize("label, names", list(_group_params()))
def test_main_job_row(label, names, tmp_path):
    """One issue-8 row over seeds 1-3: the mean P_max within 1.5x of Eq. 33 (a single N = 1024 seed scatters
    by +-25-30 %, docs/tensile.md), every peak in [0.35, 0.75] phi_init, every stretch quasi-static."""
    import statistics

    from granular_fw.protocol.tensile import TensileConfig, run_tensile

    ratios = []
    for name in names:
        res = run_tensile(TensileConfig(**rows.ROWS[name]), out=str(tmp_path / f"{name}.h5"), plots=False)
        ratios.append(res["tensile_strength_coarse_Pa"] / res["eq33_prediction_Pa"])
        assert rows.PEAK_RANGE[0] <= res["phi_at_peak_coarse_over_phi_init"] <= rows.PEAK_RANGE[1], name
        assert res["quasi_static"], name
    mean = statistics.fmean(ratios)
    assert 1 / rows.PASS_RATIO <= mean <= rows.PASS_RATIO, (label, ratios)


def test_halving_the_default_stretch_speed_keeps_p_max(tmp_path):
    """The default v_b = 0.2 c_s,eff: half of it changes P_max by less than the 3-seed scatter (13 %)."""
    from granular_fw.protocol.tensile import TensileConfig, run_tensile

    a = run_tensile(TensileConfig(), out=str(tmp_path / "a.h5"), plots=False)
    b = run_tensile(TensileConfig(boundary_speed_ratio=0.1), out=str(tmp_path / "b.h5"), plots=False)
    assert b["tensile_strength_coarse_Pa"] == pytest.approx(a["tensile_strength_coarse_Pa"], rel=0.13)
