"""Issue 8, long: the main job with default flags holds for every material, radius and surface energy.

    python -m pytest -m validation tests/test_validation_rows.py

Each row changes one physical parameter of ``granular-fw tensile`` (N = 1024, seed 1) and must give
P_max (<= 10 % phi windows, T19 section 2.5) within 1.5x of Eq. 33 with that row's F_c and r0, the peak
in [0.35, 0.75] phi_init, and a quasi-static stretch. Cost: ~4e7 steps in all, 1-2 h on 2 cores
(benchmarks/main_job_rows.py runs the same rows two at a time; docs/tensile.md has the table).
"""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))

import main_job_rows as rows  # noqa: E402

pytestmark = pytest.mark.validation


@pytest.mark.parametrize("row", [r for r in rows.ROWS if r != "vb_ratio_0.1"])
def test_main_job_row(row, tmp_path):
    from granular_fw.protocol.tensile import TensileConfig, run_tensile

    res = run_tensile(TensileConfig(**rows.ROWS[row]), out=str(tmp_path / "t.h5"), plots=False)
    ratio = res["tensile_strength_coarse_Pa"] / res["eq33_prediction_Pa"]
    assert 1 / rows.PASS_RATIO <= ratio <= rows.PASS_RATIO, ratio
    assert rows.PEAK_RANGE[0] <= res["phi_at_peak_coarse_over_phi_init"] <= rows.PEAK_RANGE[1]
    assert res["quasi_static"]


def test_halving_the_default_stretch_speed_keeps_p_max(tmp_path):
    """The default v_b = 0.2 c_s,eff: half of it changes P_max by less than the 3-seed scatter (13 %)."""
    from granular_fw.protocol.tensile import TensileConfig, run_tensile

    a = run_tensile(TensileConfig(), out=str(tmp_path / "a.h5"), plots=False)
    b = run_tensile(TensileConfig(boundary_speed_ratio=0.1), out=str(tmp_path / "b.h5"), plots=False)
    assert b["tensile_strength_coarse_Pa"] == pytest.approx(a["tensile_strength_coarse_Pa"], rel=0.13)
