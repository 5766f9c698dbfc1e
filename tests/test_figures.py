"""Issue 9: `granular-fw figure` draws T19's figures from a sweep table, and the 67P radius of T19 4.3."""

import io
import json
import math

import numpy as np
import pytest

from granular_fw.figures import FIGURES, comet_67p_radius, make_figure, seed_means
from granular_fw.materials import material
from granular_fw.physics import tensile_strength_eq33


def _rows():
    """A synthetic table: P_max = Eq. 33 x (1 + noise) over phi_init, r0, gamma and xi_crit."""
    rng = np.random.default_rng(1)
    rows = []
    grid = ([dict(phi_init=p) for p in (0.02, 0.05, 0.1, 0.2, 0.3, 0.5)]
            + [dict(phi_init=0.1, radius=r) for r in (0.3e-6, 0.9e-6)]
            + [dict(phi_init=0.1, surface_energy=g) for g in (0.025, 0.05)]
            + [dict(phi_init=0.1, critical_rolling_displacement=x) for x in (2e-10, 32e-10)]
            + [dict(phi_init=0.1, n=4096), dict(phi_init=0.1, boundary_speed=0.01)]
            + [dict(phi_init=p, material="silicate", radius=0.6e-6) for p in (0.1, 0.2, 0.4)])
    for g in grid:
        for seed in (1, 2, 3):
            r = {"status": "ok", "material": "ice", "radius": 1e-7, "surface_energy": None,
                 "critical_rolling_displacement": None, "n": 1024, "boundary_speed": None,
                 "damping_coefficient": 0.01, "seed": seed, **g}
            over = {k: r[k] for k in ("radius", "surface_energy", "critical_rolling_displacement") if r[k] is not None}
            pred = float(tensile_strength_eq33(material(r["material"], **over), r["phi_init"]))
            r["tensile_strength_coarse_Pa"] = pred * (1 + 0.05 * rng.standard_normal())
            r["eq33_prediction_Pa"] = pred
            rows.append(r)
    return rows


def test_seed_means():
    st = seed_means(_rows(), "phi_init", where=lambda r: r["material"] == "ice" and r["radius"] == 1e-7)
    assert sorted(st) == [0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
    m, s, n = st[0.02]
    assert n == 3 and m == pytest.approx(float(tensile_strength_eq33(material("ice"), 0.02)), rel=0.15)


@pytest.mark.parametrize("name", ["fig4", "fig5", "fig6", "fig7", "fig8", "fig11", "fig12", "67p"])
def test_sweep_figures_draw(name, tmp_path):
    (tmp_path / "table.json").write_text(json.dumps(_rows()))
    out = make_figure(name, str(tmp_path / "table.json"), str(tmp_path / f"{name}.png"))
    assert (tmp_path / f"{name}.png").stat().st_size > 5000 and out.endswith(".png")


def test_unknown_figure_and_empty_sweep(tmp_path):
    with pytest.raises(ValueError, match="figure must be one of"):
        make_figure("fig99", str(tmp_path), "x.png")
    (tmp_path / "table.json").write_text("[]")
    with pytest.raises(ValueError, match="no finished runs"):
        make_figure("fig5", str(tmp_path / "table.json"), str(tmp_path / "x.png"))
    assert set(FIGURES) >= {"fig3", "fig9", "fig10", "67p"}


def test_67p_radius_of_t19():
    """T19 4.3: 3-200 Pa, phi = 0.20, gamma = 20 mJ m^-2, C = 0.12 -> 3.3-220 um. With F_c = 3 pi gamma R,
    R = r0/2, Eq. 33 gives 3.1-209 um (T19's numbers are 6 % higher)."""
    lo, hi = comet_67p_radius(0.12)
    assert lo == pytest.approx(0.12 * 3 * math.pi * 0.02 * 0.2**1.8 / 400, rel=1e-12)
    assert lo * 1e6 == pytest.approx(3.3, rel=0.07) and hi * 1e6 == pytest.approx(220, rel=0.07)
    assert hi / lo == pytest.approx(200 / 3)


def test_control_rows_hold_every_other_setting_fixed():
    """A figure's points are means over seeds of one setting: the synthetic table mixes phi_init series
    of ice and silicate and r0 / gamma / xi / N / v_b variations at phi_init = 0.1; Fig. 5 must take the
    ice series at the fiducial values only, Fig. 6 the three radii, each at its phi_init."""
    from granular_fw.figures import control_rows

    rows = _rows()
    fig5 = control_rows(rows, ("phi_init",))
    assert {r["material"] for r in fig5} == {"ice"} and {r["radius"] for r in fig5} == {1e-7}
    assert sorted({r["phi_init"] for r in fig5}) == [0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
    assert len(fig5) == 6 * 3  # no gamma, xi, N or v_b variant among them
    fig6 = control_rows(rows, ("radius", "phi_init"))
    assert sorted({r["radius"] for r in fig6}) == [1e-7, 0.3e-6, 0.9e-6]
    assert {r["material"] for r in fig6} == {"ice"} and len(fig6) == 8 * 3
    # a run naming the fiducial gamma and one leaving it at the default are the same setting
    named = [dict(r, surface_energy=0.1) if r["phi_init"] == 0.02 else r for r in rows]
    assert len(control_rows(named, ("phi_init",))) == 6 * 3
    fig8 = control_rows(rows, ("critical_rolling_displacement",))
    assert sorted({round(r["critical_rolling_displacement"] * 1e10, 6) for r in fig8}) == [2, 8, 32]


def test_auto_boundary_speed_is_one_level():
    """v_b = "auto" resolves from each seed's measured phi (0.4356-0.4360 m/s in fig4_vb): Fig. 4b must
    show it as one level at the seeds' mean speed, not one point per seed."""
    from granular_fw.figures import control_rows, seed_means

    rows = [r for r in _rows() if r["phi_init"] == 0.1 and r["material"] == "ice"]
    for r in rows:
        if r["boundary_speed"] is None:
            r["boundary_speed_m_s"] = 0.4356 + 1e-4 * r["seed"]
    sel = control_rows(rows, ("boundary_speed",))
    assert sorted({r["boundary_speed"] for r in sel}) == [0.01, pytest.approx(0.4358)]
    st = seed_means(sel, "boundary_speed")
    assert [n for (_, _, n) in st.values()] == [3, 3]


def test_figures_read_their_own_grid_of_a_shared_sweep_directory(tmp_path):
    """A sweep directory holds several grids: a figure takes its committed grid's runs (manifest), and
    --grid names others; without the figure's grid it falls back to every run."""
    from granular_fw.figures import figure_rows
    from granular_fw.sweep.collect import atomic_write_json

    runs = tmp_path / "runs"
    runs.mkdir()
    rows = _rows()
    hashes = []
    for k, r in enumerate(rows):
        h = f"{k:016x}"
        settings = {key: r[key] for key in ("material", "radius", "surface_energy", "critical_rolling_displacement",
                                              "n", "boundary_speed", "damping_coefficient", "phi_init", "seed")}
        atomic_write_json(str(runs / f"{h}.json"), {"hash": h, "settings": settings, "results": {
            "tensile_strength_coarse_Pa": r["tensile_strength_coarse_Pa"]}, "state_hash": "x"})
        hashes.append(h)
    sil = [h for h, r in zip(hashes, rows) if r["material"] == "silicate"]
    atomic_write_json(str(tmp_path / "manifest.json"), {"grids": {"fig11_silicate": {"runs": sil},
                                                                   "other": {"runs": hashes}}})
    assert {r["material"] for r in figure_rows("fig11", str(tmp_path))} == {"silicate"}
    assert len(figure_rows("fig5", str(tmp_path))) == len(rows)  # no fig5_phi there: every run
    assert len(figure_rows("fig5", str(tmp_path), grids=["fig11_silicate"])) == len(sil)
    with pytest.raises(ValueError, match="no grid"):
        figure_rows("fig5", str(tmp_path), grids=["fig99"])
    out = make_figure("fig11", str(tmp_path), str(tmp_path / "fig11.png"))
    assert (tmp_path / "fig11.png").stat().st_size > 5000 and out.endswith(".png")


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    from granular_fw.protocol.config import TensileConfig
    from granular_fw.protocol.pipeline import run_tensile

    out = str(tmp_path_factory.mktemp("run") / "run.h5")
    cfg = TensileConfig(n=32, phi_init=0.25, compression_rate=3e-4, boundary_speed=2.0, seed=4, window=1000,
                        frames=12)
    return out, run_tensile(cfg, out=out, plots=False)


@pytest.mark.parametrize("name", ["fig3", "fig9", "fig10"])
def test_run_figures_draw(name, small_run, tmp_path):
    path, _ = small_run
    out = make_figure(name, path, str(tmp_path / f"{name}.png"))
    assert (tmp_path / f"{name}.png").stat().st_size > 5000 and out.endswith(".png")


def test_fig9_curves_are_the_ledger_since_the_stretch(small_run, tmp_path):
    """Fig. 9 draws each channel's dissipation from the stretch's start: they start at 0 and their sum is
    the total the run's ledger books over the stretch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granular_fw.figures import _run_curves, fig9

    path, _ = small_run
    axes = []
    fig9(path, lambda nr, nc, size: axes.extend(plt.subplots(nr, nc, figsize=size, squeeze=False)[1].ravel()) or axes)
    lines = {ln.get_label().split(" ")[0]: ln.get_ydata() for ln in axes[0].get_lines() if len(ln.get_ydata()) > 2}
    _, _, _, energy, e_step, start, _ = _run_curves(path)
    m = e_step >= start
    booked = sum(energy["dissipated_" + ch][m][-1] - energy["dissipated_" + ch][m][0]
                 for ch in ("normal", "sliding", "rolling", "twisting", "damping") if "dissipated_" + ch in energy)
    assert lines["total"][0] == 0.0 and lines["total"][-1] == pytest.approx(booked, rel=1e-12)
    assert booked > 0
    plt.close("all")


def test_a_run_carries_its_stress_curve(small_run):
    """The results hold P_x(phi) of the stretch, both window sizes, and P_max is a point of each curve."""
    _, res = small_run
    c = res["stress_curve"]
    assert len(c["filling_factor"]) == len(c["tensile_stress_Pa"]) >= len(c["tensile_stress_coarse_Pa"]) > 1
    assert res["tensile_strength_Pa"] in c["tensile_stress_Pa"]
    assert res["tensile_strength_coarse_Pa"] in c["tensile_stress_coarse_Pa"]
    assert np.all(np.diff(c["filling_factor"]) < 0)  # the stretch lowers phi window by window


def _with_curves(rows):
    """Each synthetic run gets a P_x(phi) curve peaking at its P_max at 0.5 phi_init."""
    out = []
    for r in rows:
        phi = np.linspace(r["phi_init"], 0.3 * r["phi_init"], 12)
        px = r["tensile_strength_coarse_Pa"] * np.exp(-((phi / r["phi_init"] - 0.5) / 0.2) ** 2)
        out.append(dict(r, stress_curve={"filling_factor_coarse": phi.tolist(), "tensile_stress_coarse_Pa": px.tolist()}))
    return out


@pytest.mark.parametrize("name", ["fig4", "fig8"])
def test_curve_figures_draw_t19s_panels(name, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granular_fw.figures import FIGURES

    figs = []

    def ax_set(nr, nc, size):
        fig, axes = plt.subplots(nr, nc, figsize=size, squeeze=False)
        figs.append(fig)
        return list(axes.ravel())

    FIGURES[name](_with_curves(_rows()), ax_set)
    axes = figs[0].axes
    assert len(axes) == (6 if name == "fig4" else 2)
    curve_ax = axes[0]
    # the mean of 3 seeds' curves, each peaking at its P_max at 0.5 phi_init
    peak = max(max(ln.get_ydata()) for ln in curve_ax.get_lines())
    assert 0.5 * 8e3 < peak < 1.5 * 1.2e4
    plt.close("all")


def test_figure_all_draws_what_its_sources_allow(small_run, tmp_path):
    """`granular-fw figure all DIR --run RUN -o FOLDER`: every sweep figure from the table, the run
    figures from the run; a figure with nothing to draw is skipped with its reason, not fatal."""
    from granular_fw.figures import FILE_NAMES, make_all

    (tmp_path / "table.json").write_text(json.dumps(_rows()))
    path, _ = small_run
    done = make_all(str(tmp_path / "table.json"), str(tmp_path / "img"), run=path, stream=io.StringIO())
    assert set(done) == set(FIGURES) == set(FILE_NAMES)
    assert all(v.endswith(".png") for v in done.values()), done
    no_run = make_all(str(tmp_path / "table.json"), str(tmp_path / "img2"), stream=io.StringIO())
    assert no_run["fig9"].startswith("skipped") and no_run["fig5"].endswith(".png")


def test_paired_ratios_take_out_the_seed_scatter():
    """Fig. 4b's paired series: each seed's P_max over its own at the reference v_b. Seeds that differ by
    x0.7-x1.3 but share a 0.95 ratio give 0.95 with a small spread; a run whose state has no reference run
    is left out."""
    from granular_fw.figures import paired_ratios

    rows = []
    for seed, scale in enumerate((0.7, 1.0, 1.3)):
        h = f"s{seed}"
        rows.append({"status": "ok", "state_hash": h, "boundary_speed": 0.44, "tensile_strength_coarse_Pa": 100 * scale})
        rows.append({"status": "ok", "state_hash": h, "boundary_speed": 0.1,
                     "tensile_strength_coarse_Pa": 100 * scale * (0.95 + 0.01 * (seed - 1))})
    rows.append({"status": "ok", "state_hash": "orphan", "boundary_speed": 0.1, "tensile_strength_coarse_Pa": 10.0})
    pr = paired_ratios(rows, "boundary_speed", 0.44)
    assert list(pr) == [0.1]
    m, s, n = pr[0.1]
    assert n == 3 and m == pytest.approx(0.95, abs=1e-12) and s == pytest.approx(0.01, rel=1e-9)


def test_fig11_draws_the_slowest_series_and_each_speeds_ratio():
    """Silicate v_b / c_s,eff series: the left panel's points are the seed means of the slowest series that
    spans every phi_init, the right panel has one line per series (P_max / Eq. 33, the fast one at half the
    slow one's, the one-phi_init check as one point)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granular_fw.figures import FIGURES

    sil = [r for r in _rows() if r["material"] == "silicate"]
    rows = [dict(r, boundary_speed_ratio=0.05) for r in sil]
    rows += [dict(r, boundary_speed_ratio=0.2, tensile_strength_coarse_Pa=0.5 * r["tensile_strength_coarse_Pa"])
             for r in sil]
    # a slower check at one phi_init only: drawn on the right, not on T19's axes
    rows += [dict(r, boundary_speed_ratio=0.025) for r in sil if r["phi_init"] == 0.4]
    figs = []

    def ax_set(nr, nc, size):
        fig, axes = plt.subplots(nr, nc, figsize=size, squeeze=False)
        figs.append(fig)
        return list(axes.ravel())

    FIGURES["fig11"](rows, ax_set)
    left, right = figs[0].axes
    means = seed_means([r for r in rows if r["boundary_speed_ratio"] == 0.05], "phi_init")
    pts = left.containers[0].lines[0].get_ydata()
    assert np.allclose(pts, [m for m, _, _ in means.values()])
    lines = [np.asarray(c.lines[0].get_ydata(), float) for c in right.containers]
    assert [len(v) for v in lines] == [1, 3, 3] and np.allclose(lines[2], 0.5 * lines[1])
    plt.close("all")


def test_error_bars_are_the_95_percent_ci_of_the_seed_mean():
    """Issue 25: every figure's error bar is t(0.975, n-1) s.d. / sqrt(n), not the seed s.d.; one seed: none."""
    import math

    from granular_fw.figures import ci_half

    assert ci_half((1.0, 0.2, 5)) == pytest.approx(2.77645 * 0.2 / math.sqrt(5), rel=1e-5)
    assert ci_half((1.0, 0.2, 2)) == pytest.approx(12.7062 * 0.2 / math.sqrt(2), rel=1e-5)
    assert ci_half((1.0, 0.0, 1)) == 0.0
