"""Issue 12, item 2: accuracy presets (granular_fw/protocol/presets.py, docs/accuracy.md).

What is checked: a preset's settings reach the config and the model's time step, flags override them, the
CLI and the sweep grids take ``accuracy``, an unknown name is refused with the allowed names, the printed
prediction is the one ``predict`` computes and is built from the study's numbers, the study was made with the
presets as they are defined now, and the predicted compression steps are those the stage takes.
"""

from __future__ import annotations

import math

import attrs
import pytest

from granular_fw.cli import build_parser, main
from granular_fw.protocol import presets
from granular_fw.protocol.cli import _config
from granular_fw.protocol.tensile import TensileConfig
from granular_fw.sweep.grid import GridError, expand, make_config, run_hash

STUDY = presets.load_study()
needs_study = pytest.mark.skipif(not STUDY, reason="accuracy_study.json not written yet (benchmarks/accuracy_cost.py summarize)")


@pytest.mark.parametrize("name", presets.names())
def test_preset_settings_reach_the_config_and_the_time_step(name):
    p = presets.PRESETS[name]
    cfg = presets.config(name)
    assert isinstance(cfg, TensileConfig) and cfg.accuracy == name
    for key, value in p.settings().items():
        assert getattr(cfg, key) == value, key
    model = cfg.model()
    assert model.default_dt() == pytest.approx(p.dt_over_tc * model.constants.collision_time, rel=1e-12)
    # the step stays below the engine's stable bound (0.449 t_c for ice), and a quasi-static stretch
    assert model.default_dt() <= model.max_stable_dt()
    assert cfg.check() <= 0.3
    assert presets.AccuracyConfig.from_preset(name) == cfg


def test_default_step_keeps_the_plain_model_and_overrides_win():
    std = presets.config("standard")
    plain = TensileConfig()
    assert type(std.model()) is type(plain.model())  # same compiled kernels as the plain pipeline
    assert std.model().default_dt() == plain.model().default_dt()
    cfg = presets.config("draft", n=512, boundary_speed_ratio=0.1, seed=7)
    assert (cfg.n, cfg.boundary_speed_ratio, cfg.seed) == (512, 0.1, 7)
    assert cfg.dt_over_tc == presets.PRESETS["draft"].dt_over_tc
    # an unset CLI flag (None) does not override the preset
    assert presets.config("draft", n=None).n == presets.PRESETS["draft"].n
    with pytest.raises(ValueError, match="two accuracy presets"):
        presets.config("draft", accuracy="paper")
    with pytest.raises(ValueError, match="dt_over_tc"):
        presets.config(None, dt_over_tc=0.0)


def test_an_unknown_preset_names_the_allowed_ones(capsys):
    allowed = ", ".join(presets.names())
    with pytest.raises(ValueError) as exc:
        presets.config("fast")
    assert "'fast'" in str(exc.value) and allowed in str(exc.value)
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["tensile", "--accuracy", "fast"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--accuracy" in err and allowed in err
    with pytest.raises(GridError, match=allowed):
        expand({"accuracy": "fast", "seeds": [1]})


def test_cli_parsing_takes_the_preset_then_the_flags(tmp_path):
    args = build_parser().parse_args(["tensile", "--accuracy", "draft", "--n", "512", "--seed", "4"])
    cfg = _config(args)
    assert (cfg.accuracy, cfg.n, cfg.seed) == ("draft", 512, 4)
    assert cfg.dt_over_tc == presets.PRESETS["draft"].dt_over_tc
    toml = tmp_path / "run.toml"
    toml.write_text("phi_init = 0.2\nn = 128\n")
    args = build_parser().parse_args(["tensile", "--accuracy", "paper", "--config", str(toml), "--n", "64"])
    cfg = _config(args)
    assert (cfg.phi_init, cfg.n, cfg.boundary_speed_ratio) == (0.2, 64, presets.PRESETS["paper"].boundary_speed_ratio)
    plain = _config(build_parser().parse_args(["tensile", "--n", "64"]))
    assert type(plain) is TensileConfig  # without --accuracy nothing changes


def test_prediction_is_steps_times_cost_and_is_printed(capsys, tmp_path):
    cfg = presets.config("draft", seed=5)
    p = presets.predict(cfg)
    steps = p["compression"] + p["relax"] + p["stretch_fraction"]["median"] * p["stretch_full"]
    assert p["steps"] == pytest.approx(steps)
    assert p["wall_s"] == pytest.approx(steps * cfg.n * p["ns_per_particle_step"] * 1e-9)
    assert p["wall_low_s"] <= p["wall_s"] <= p["wall_high_s"]
    # the relaxation and the window are the pipeline's own arithmetic
    dt = cfg.model().default_dt()
    assert p["window"] == cfg.stress_window(dt) and p["relax"] == cfg.relax_length(dt, p["window"])
    rc = main(["tensile", "--accuracy", "draft", "--seed", "5", "--predict-only", "--no-calibration",
               "--out", str(tmp_path / "t.h5md")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "[accuracy draft]" in out and f"predicted {p['wall_s']:.0f} s" in out
    assert not (tmp_path / "t.h5md").exists()  # --predict-only runs nothing
    if "pmax_band_Pa" in p:
        lo, hi = p["pmax_band_Pa"]
        assert f"[{lo:.3g}, {hi:.3g}] Pa" in out
        assert lo < p["eq33_Pa"] * p["pmax_mean_over_eq33"] < hi


def test_calibration_reads_the_median_of_three_chunks(monkeypatch):
    """One slow chunk (a hiccup right after another run) must not set the calibration."""
    cfg = presets.config("draft", seed=5, n=64)
    clock = {"cpu": 0.0, "wall": 0.0, "calls": 0}
    durations = iter([1.0, 5.0, 2.0])  # the three timed chunks, in CPU seconds; the middle one a hiccup

    class FakeSim:
        def run(self, steps):
            clock["calls"] += 1
            if clock["calls"] > 1:  # call 1 is the warm-up
                d = next(durations)
                clock["cpu"] += d
                clock["wall"] += 2 * d  # half a core
        def close(self):
            pass

    import granular_fw.protocol.scene as scene
    monkeypatch.setattr(scene, "build_simulation", lambda cfg, observers: FakeSim())
    monkeypatch.setattr(presets.time, "process_time", lambda: clock["cpu"])
    monkeypatch.setattr(presets.time, "perf_counter", lambda: clock["wall"])
    cal = presets.calibrate(cfg, particle_steps=3 * 200 * 64)
    ps = 200 * 64
    assert cal["cpu_ns_per_particle_step"] == pytest.approx(2.0 / ps * 1e9)
    assert cal["ns_per_particle_step"] == pytest.approx(4.0 / ps * 1e9)  # the wall time of the same chunk
    assert cal["chunk_cpu_ns_per_particle_step"] == pytest.approx([1e9 / ps, 5e9 / ps, 2e9 / ps])


@needs_study
def test_prediction_uses_the_study_numbers():
    cfg = presets.config("draft")
    p = presets.predict(cfg, study=STUDY)
    cost = STUDY["cost"][str(p["cost_n"])]
    assert p["ns_per_particle_step"] == pytest.approx(cost["cpu_ns_per_particle_step"])
    # a calibration twice as slow as the study's doubles the prediction; a half share of the core doubles it again
    c = cost["calibration_cpu_ns_per_particle_step"]
    slow = presets.predict(cfg, calibrate_now={"ns_per_particle_step": 4 * c, "cpu_ns_per_particle_step": 2 * c,
                                               "warmup_s": 0.0}, study=STUDY)
    assert slow["wall_s"] == pytest.approx(4 * p["wall_s"])
    ent = STUDY["presets"]["draft"]
    assert p["pmax_band_over_eq33"] == ent["band_over_eq33"]


@needs_study
@pytest.mark.parametrize("name", presets.names())
def test_the_study_was_made_with_these_presets(name):
    """A preset changed after the study would print numbers measured for other settings."""
    ent = STUDY["presets"][name]
    assert ent["settings"] == presets.PRESETS[name].settings()
    assert ent["n"] == presets.PRESETS[name].n
    lo, hi = ent["band_over_eq33"]
    assert 0 <= lo < ent["mean_over_eq33"] < hi
    measured = {k for k, v in STUDY["knob_errors"].items() if v is not None}
    p = presets.PRESETS[name]
    for knob, value in (("dt_over_tc", p.dt_over_tc), ("vb_ratio", p.boundary_speed_ratio), ("beta", p.max_speed_ratio)):
        assert f"{knob}={value:g}" in measured, (knob, value)  # every knob value of a preset was measured


def test_sweep_grid_accuracy_key():
    runs = expand({"accuracy": "draft", "seeds": [1, 2], "block": [{}, {"n": 512}]})
    assert len(runs) == 4
    d = presets.PRESETS["draft"]
    for r in runs:
        assert r["accuracy"] == "draft" and r["dt_over_tc"] == d.dt_over_tc
        assert r["boundary_speed_ratio"] == d.boundary_speed_ratio and r["max_speed_ratio"] == d.max_speed_ratio
        cfg = make_config({**r, "threads": 1})
        assert isinstance(cfg, presets.AccuracyConfig)
        assert cfg.model().default_dt() == pytest.approx(d.dt_over_tc * cfg.model().constants.collision_time)
    assert sorted(r["n"] for r in runs) == [d.n, d.n, 512, 512]
    # a grid without the key is named as before: no preset keys in its settings
    plain = expand({"n": 256, "seeds": [1]})[0]
    assert "accuracy" not in plain and "dt_over_tc" not in plain
    assert type(make_config({**plain, "threads": 1})) is TensileConfig
    assert run_hash(plain) != run_hash(expand({"accuracy": "standard", "n": 256, "seeds": [1]})[0])
    dt_only = expand({"dt_over_tc": [0.05, 0.2], "n": 256, "seeds": [1]})
    assert [r["dt_over_tc"] for r in dt_only] == [0.05, 0.2] and all(r["accuracy"] is None for r in dt_only)


def test_predicted_compression_steps_are_the_stages(tmp_path):
    """The wall-time prediction's compression part against a real compression (draft at N = 128, seed 9)."""
    from granular_fw.protocol.tensile import run_compress

    cfg = presets.config("draft", n=128, seed=9, threads=1)
    pred = presets.compression_steps(cfg, presets.start_filling_factor(cfg))
    res = run_compress(cfg, [cfg.phi_init], out=str(tmp_path / "c.h5md"))
    assert abs(res["steps"] - pred) <= 100, (res["steps"], pred)  # one decision interval of the stage
    assert pred > 1000


def test_compression_steps_follow_the_rate_law():
    """Halving the cap beta where it binds doubles the compression, halving C_v where it binds doubles it."""
    cfg = presets.config("draft")
    phi0 = 0.01
    a = presets.compression_steps(cfg, phi0)
    capped = attrs.evolve(cfg, max_speed_ratio=cfg.max_speed_ratio / 2, compression_rate=1.0e-2 - 1e-9)
    b = presets.compression_steps(capped, phi0)
    assert b == pytest.approx(2 * presets.compression_steps(attrs.evolve(capped, max_speed_ratio=cfg.max_speed_ratio), phi0), rel=0.01)
    slow = attrs.evolve(cfg, compression_rate=1e-7, max_speed_ratio=9.0)  # C_v binds everywhere
    tc_steps = math.log(cfg.phi_init / phi0) / (3 * 1e-7) / cfg.dt_over_tc
    assert presets.compression_steps(slow, phi0) == pytest.approx(tc_steps, rel=0.01)
    assert a > 0
