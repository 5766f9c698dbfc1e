"""Issue 8: stress windows that start with the stage, a stop rule no start transient can trigger, and
default stretch speeds that follow c_s,eff (T19 Eq. 10) for every material, radius and surface energy."""

import math
import warnings

import numpy as np
import pytest

from granular_fw.physics import sound_speed_eq10
from granular_fw.protocol.stages import DynamicStretchError, stretch_stop
from granular_fw.protocol.tensile import TensileConfig, run_tensile

GRID = 1000


def _series(px, phi_init=0.1, dphi=0.02):
    """Full windows with phi falling by ``dphi`` phi_init per window (L grows linearly)."""
    px = np.asarray(px, float)
    phi = phi_init / (1 + dphi * np.arange(1, len(px) + 1))
    return px, phi, np.full(len(px), GRID)


def _first_stop(px, phi_init=0.1, **kw):
    px, phi, cnt = _series(px, phi_init)
    for k in range(1, len(px) + 1):
        if stretch_stop(px[:k], phi[:k], cnt[:k], GRID, phi_init, **kw)[0]:
            return k - 1
    return None


def test_high_first_window_does_not_stop_before_the_true_peak():
    """A spike in the first window (the switch from compression to stretch) and a later true peak:
    the run stops only after the true peak has been passed."""
    rise = np.linspace(10, 100, 40)
    fall = np.linspace(100, 1, 20)
    px = np.concatenate([[5000.0], rise, fall])
    k = _first_stop(px)
    assert k is not None and k > 1 + len(rise)
    assert px[k] < 0.2 * 100


def test_one_noisy_window_does_not_set_the_peak():
    px = np.linspace(10, 100, 60)
    px[30] = 1e5  # one outlier among counting windows
    assert _first_stop(px) is None


def test_monotonic_series_never_stops_early():
    assert _first_stop(np.linspace(1, 100, 200)) is None
    assert _first_stop(np.geomspace(1e-3, 1e4, 200)) is None


def test_stub_window_never_counts():
    px, phi, cnt = _series(np.concatenate([np.linspace(1, 100, 30), np.full(5, 1.0)]))
    cnt[5] = 300  # a partial window: excluded from the reference peak
    px[5] = 1e6
    stop, peak = stretch_stop(px, phi, cnt, GRID, 0.1)
    assert stop and peak == pytest.approx(np.median(px[[27, 28, 29]]))


def test_no_decision_before_the_strain_gate():
    """Even a collapse of the stress gives no stop before phi <= 0.8 phi_init."""
    px, phi, cnt = _series(np.concatenate([np.full(5, 100.0), np.full(5, 1.0)]), dphi=0.01)
    assert phi[-1] > 0.8 * 0.1
    assert not stretch_stop(px, phi, cnt, GRID, 0.1)[0]


def test_windows_per_group_is_the_analysis_grouping():
    from granular_fw.protocol.analysis import coarsen_windows
    from granular_fw.protocol.stages import windows_per_group

    for dphi in (0.005, 0.02, 0.05, 0.2):
        px, phi, cnt = _series(np.linspace(1, 2, 80), dphi=dphi)
        k = windows_per_group(0.1, phi)
        assert k == coarsen_windows(px, phi, cnt, 0.1)[2]
        # the group's last window is within 10 % of phi_init (or it is the one window there is), one more
        # would not be
        assert (k == 1 or (0.1 - phi[k - 1]) / 0.1 <= 0.1) and (k == len(phi) or (0.1 - phi[k]) / 0.1 > 0.1)
        assert k == {0.005: 22, 0.02: 5, 0.05: 2, 0.2: 1}[dphi]


def test_a_dip_shorter_than_an_averaging_window_does_not_stop():
    """One load-bearing chain breaks and the next loads (the sawtooth of large r0 / xi_crit): a dip of 4
    stress windows below 0.2 x the peak, when an averaging window of <= 10 % phi change holds 5 (dphi =
    0.02), stops the run under the rule of stress windows but not under that of averaging windows, which
    stops after 3 averaging windows (15 stress windows) of a real fall."""
    rise = np.linspace(10, 100, 40)
    dip = np.full(4, 5.0)
    again = np.linspace(60, 120, 10)
    fall = np.full(20, 5.0)
    px = np.concatenate([rise, dip, again, fall])
    assert _first_stop(px) == len(rise) + 2  # the old rule: the third dip window
    k = _first_stop(px, max_phi_change=0.1)
    assert k == len(rise) + len(dip) + len(again) + 15 - 1


SMALL = dict(n=32, phi_init=0.25, compression_rate=3e-4, seed=4, window=GRID, boundary_speed=1.5)


def test_compression_off_the_window_grid_gives_no_stub(tmp_path):
    import h5py

    res = run_tensile(TensileConfig(**SMALL, relax_steps=0), out=str(tmp_path / "a.h5"), plots=False)
    start = res["steps"] - res["stretch_steps"]
    assert start % GRID != 0  # the case of issue 8: the compression ends off the window grid
    with h5py.File(tmp_path / "a.h5") as h:
        steps = h["observables/window_steps/step"][()]
        counts = h["observables/window_steps/value"][()]
    after = steps > start
    assert after.sum() >= 3
    assert np.all(counts[after] == GRID)
    assert np.all((steps[after] - start) % GRID == 0)
    # the partial window at the end of the compression closes at the stage boundary
    assert start in steps
    assert res["stop_reason"]
    # the main job's stop rule counts averaging windows of <= 10 % phi change, and says so
    assert TensileConfig().stop_phi_change == 0.1 and res["stop_phi_change"] == 0.1
    assert res["stop_reason"].startswith("phi reached") or "averaging windows" in res["stop_reason"]


def test_default_relax_stage_is_whole_windows(tmp_path):
    cfg = TensileConfig(**SMALL)
    dt = cfg.model().default_dt()
    n = cfg.relax_length(dt, GRID)
    assert n > 0 and n % GRID == 0
    assert n >= cfg.box_edge() / (2 * cfg.sound_speed() * dt)


# issue 8's rows: each changes one physical parameter of the defaults
ROWS = {
    "default": {},
    "r0 0.3 um": {"radius": 0.3e-6},
    "r0 0.9 um": {"radius": 0.9e-6},
    "gamma 50 mJ": {"surface_energy": 0.05},
    "gamma 25 mJ": {"surface_energy": 0.025},
    "xi 2 A": {"critical_rolling_displacement": 2e-10},
    "xi 32 A": {"critical_rolling_displacement": 32e-10},
    "silicate 0.6 um": {"material": "silicate", "radius": 0.6e-6},
}


def _breaking_speed(m):
    """sqrt(2 E_break / m0), E_break = 1.5425853 F_c delta_c (W07 Eq. 18), from the material's own numbers."""
    R = m.radius / 2
    e_star = m.youngs_modulus / (2 * (1 - m.poisson_ratio**2))
    a0 = (9 * math.pi * m.surface_energy * R**2 / e_star) ** (1 / 3)
    f_c, d_c = 3 * math.pi * m.surface_energy * R, a0**2 / (2 * 6 ** (1 / 3) * R)
    return math.sqrt(2 * 1.5425853 * f_c * d_c / (4 / 3 * math.pi * m.radius**3 * m.density))


@pytest.mark.parametrize("row", ROWS)
def test_default_stretch_speed_follows_the_sound_speed(row):
    cfg = TensileConfig(**ROWS[row])
    cs = float(sound_speed_eq10(cfg.model().material, cfg.phi_init))
    # c_s,eff = sqrt(E_roll / (rho r0^3)) phi with E_roll = 6 pi^2 gamma r0 xi_crit (T19 Eqs. 1, 10)
    m = cfg.model().material
    e_roll = 6 * math.pi**2 * m.surface_energy * m.radius * m.critical_rolling_displacement
    assert cs == pytest.approx(math.sqrt(e_roll / (m.density * m.radius**3)) * cfg.phi_init, rel=1e-12)
    # ... held to 0.3 of the breaking speed sqrt(2 E_break / m0), E_break = 1.5426 F_c delta_c (W07), issue 24
    v_break = _breaking_speed(m)
    want = min(0.2 * cs, 0.3 * v_break)
    assert cfg.resolved_boundary_speed() == pytest.approx(want, rel=1e-12)
    assert cfg.boundary_speed_rule()[1] == ("sound speed" if 0.2 * cs <= 0.3 * v_break else "breaking speed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default is quasi-static: no warning
        assert cfg.check() == pytest.approx(want / cs)
    # a given v_b overrides; at or above c_s,eff it is refused naming both speeds
    with pytest.raises(DynamicStretchError, match=r"v_b = .* at or above .* c_s,eff = "):
        TensileConfig(**ROWS[row], boundary_speed=1.01 * cs).check()
    with pytest.warns(UserWarning, match="not quasi-static"):
        TensileConfig(**ROWS[row], boundary_speed=1.01 * cs, allow_dynamic=True).check()
    with pytest.warns(UserWarning, match="not quasi-static"):
        TensileConfig(**ROWS[row], boundary_speed=0.5 * cs).check()


def test_cli_refuses_a_dynamic_stretch_within_seconds(tmp_path, capsys):
    import time

    from granular_fw.cli import main

    t0 = time.time()
    rc = main(["tensile", "--material", "silicate", "--radius", "0.6um", "--v-b", "0.5", "--out", str(tmp_path / "x.h5")])
    err = capsys.readouterr().err
    assert rc == 2 and time.time() - t0 < 20
    assert "c_s,eff" in err and "--allow-dynamic" in err and "Traceback" not in err
    assert not (tmp_path / "x.h5").exists()


def test_first_contact_edge_is_the_touching_edge():
    """The fast-forwarded compression start: at the returned edge no image is within reach, 0.1 % below it
    one is; the loose isolated cube is larger."""
    from scipy.spatial import cKDTree

    from granular_fw.aggregates import generate_bcca
    from granular_fw.protocol.scene import first_contact_edge

    r0 = 1e-7
    agg = generate_bcca(256, r0, seed=3)
    x = np.asarray(agg.positions)
    reach = 2.1 * r0
    loose = float(np.ptp(x, axis=0).max()) + 2 * r0 + 2 * reach
    edge = first_contact_edge(x, reach, loose, rel_tol=1e-5)
    assert edge < 0.95 * loose
    direct = cKDTree(x).query_pairs(reach)

    def image_pairs(L):
        return cKDTree(np.mod(x, L), boxsize=L).query_pairs(reach) - direct

    assert not image_pairs(edge)
    assert image_pairs(edge * (1 - 1e-3))
    with pytest.raises(ValueError, match="already brings periodic images"):
        first_contact_edge(x, reach, edge * 0.9)


def test_compression_start_choice(tmp_path):
    with pytest.raises(ValueError, match="compression_start"):
        TensileConfig(compression_start="tight")
    from granular_fw.protocol.scene import build_simulation

    a = build_simulation(TensileConfig(**SMALL), [])
    b = build_simulation(TensileConfig(**SMALL, compression_start="isolated"), [])
    assert a.filling_factor() > b.filling_factor()


def test_runs_outside_t19s_xi_over_r0_range_say_so():
    """r0 = 0.9 um with xi_crit = 8 A (xi/r0 = 8.9e-4) is below the range where T19 tested Eq. 33's xi
    independence: the run says so and what this model gives there; the fiducial point says nothing."""
    from granular_fw.protocol.cli import xi_note
    from granular_fw.protocol.config import TensileConfig

    note = xi_note(TensileConfig(radius=0.9e-6))
    assert note is not None and "0.00089" in note
    assert f"{0.94 * (8e-10 / 0.9e-6 / 8e-3) ** 0.19:.2f}" in note
    assert xi_note(TensileConfig()) is None
    assert xi_note(TensileConfig(critical_rolling_displacement=2e-10)) is None  # 2e-3: the range's edge
    assert xi_note(TensileConfig(critical_rolling_displacement=64e-10)) is not None  # 6.4e-2, above it


def test_stretch_warns_near_the_breaking_speed():
    """v_b over sqrt(2 E_break / m), E_break = 1.542585 F_c delta_c (W07 Eq. 18), m = 4/3 pi r0^3 rho:
    silicate r0 = 0.6 um has 0.0999 m/s, ice 5.41 m/s. Silicate at v_b = 0.2 c_s,eff(0.3) = 0.0946 m/s warns
    (ratio 0.95), at 0.05 c_s,eff (0.0236 m/s) not; the ice default at phi_init = 0.1 (0.436 m/s) not."""
    from types import SimpleNamespace

    import granular_fw as gf
    from granular_fw.materials import material
    from granular_fw.protocol.stages import PhysicsWarning, Stretch

    for mat, v_b, warns in ((material("silicate", radius=0.6e-6), 0.0946, True),
                            (material("silicate", radius=0.6e-6), 0.0236, False), ("ice", 0.436, False)):
        model = gf.JKRDominikTielens(material=mat)
        c = model.constants
        v_break = math.sqrt(2 * 1.542585 * c.critical_force * c.delta_c / (4 / 3 * math.pi * c.r0**3 * model.material.density))
        st = Stretch(boundary_speed=v_b)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            st._check_breaking_speed(SimpleNamespace(model=model))
        assert st.breaking_speed_ratio == pytest.approx(v_b / v_break, rel=1e-5)
        assert any(issubclass(w.category, PhysicsWarning) and "breaking speed" in str(w.message) for w in caught) == warns
        assert st.breaking_speed_ratio == pytest.approx(v_b / (0.0999 if mat != "ice" else 5.41), rel=2e-3)
    state = st.state_dict()
    fresh = Stretch(boundary_speed=0.436)
    fresh.load_state_dict(state)
    assert fresh.breaking_speed_ratio == st.breaking_speed_ratio
