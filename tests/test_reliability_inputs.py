"""Issue 29, inputs: one validation layer for the CLI, TOML files, grids and the Python API. Wrong types name
the key and the file; resource flags and the model's own validity are refused before any work; failed
measurements, non-spanning networks and broken plugins are user errors (exit 2), not internal ones.

docs/reliability.md ("Issue 29") lists each case with the test here that holds it.
"""

import json
import math
import time

import attrs
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import granular_fw as gf
from cli_harness import cli, refused
from granular_fw import checks, validate
from granular_fw.materials import material
from granular_fw.preflight import InputError
from granular_fw.protocol.analysis import measurement_failure
from granular_fw.protocol.presets import AccuracyConfig, compression_steps
from granular_fw.protocol.tensile import TensileConfig


_cli = cli


def _refused(code, err, *needles):
    refused(code, err, *needles, only=False, anywhere=True)


# ------------------------------------------------------------------------------------------ the schema
TYPES = validate.field_types(AccuracyConfig)

# a value of each kind, and the kinds each declared type must refuse
_TEXT = st.text(min_size=1, max_size=8).filter(lambda t: t.strip().lower() != "none")
_WRONG = {
    "bool": st.one_of(st.sampled_from(["false", "true", "no", "0"]), _TEXT, st.integers(-3, 3), st.floats(-2, 2),
                      st.lists(st.booleans(), min_size=1, max_size=2)),
    "int": st.one_of(st.booleans(), _TEXT, st.floats(-1e6, 1e6, allow_nan=False).filter(lambda x: x != int(x)),
                     st.integers(1, 10**6).map(float), st.lists(st.integers(), min_size=1, max_size=2),
                     st.dictionaries(st.text(max_size=3), st.integers(), min_size=1, max_size=1)),
    "float": st.one_of(st.booleans(), _TEXT.filter(lambda t: not _numberish(t)), st.lists(st.floats(), min_size=1, max_size=2),
                       st.sampled_from([math.nan, math.inf, -math.inf])),
    "str": st.one_of(st.booleans(), st.integers(), st.floats(allow_nan=False), st.lists(st.text(max_size=3), max_size=2)),
    "dict": st.one_of(st.booleans(), st.integers(), st.floats(allow_nan=False), _TEXT, st.lists(st.integers(), max_size=2)),
}


def _numberish(text):
    try:
        from granular_fw.aggregates.io import parse_length

        parse_length(text)
        return True
    except ValueError:
        return False


@st.composite
def wrong_settings(draw):
    key = draw(st.sampled_from(sorted(k for k, (t, _) in TYPES.items() if t is not None)))
    return key, draw(_WRONG[TYPES[key][0]])


def test_every_key_has_a_type():
    """The schema is the config's own annotations: every key has one (a new key without one would go
    unchecked)."""
    assert {k for k, (t, _) in TYPES.items() if t is None} == set()
    assert TYPES["allow_dynamic"] == ("bool", False) and TYPES["window"] == ("int", True)
    assert TYPES["radius"][0] == "float" and TYPES["model_options"][0] == "dict"


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(wrong_settings())
def test_wrong_type_for_any_key_names_the_key_and_the_source(case):
    """Random wrong types for every key of the configuration: an InputError naming the key and where the
    value came from, whether read by from_mapping (TOML, grids, flags) or given to the constructor."""
    key, value = case
    with pytest.raises(InputError) as exc:
        AccuracyConfig.from_mapping({key: value}, where="--config run.toml")
    msg = str(exc.value)
    assert msg.startswith("--config run.toml: ") and f"{key} " in msg, msg
    with pytest.raises(InputError, match=rf"AccuracyConfig: {key} "):
        AccuracyConfig(**{key: value})


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON's escapes are TOML basic-string escapes
    if isinstance(value, float):
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, "nan" if value != value else repr(value))
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    return repr(value)


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(wrong_settings())
def test_wrong_type_in_a_toml_file_names_key_and_file(tmp_path, case):
    """The same through a real TOML file, with and without a preset (config_from)."""
    key, value = case
    path = tmp_path / "run.toml"
    path.write_text(f"{key} = {_toml(value)}\n")
    from granular_fw.protocol.presets import config_from

    for load in (lambda: AccuracyConfig.from_toml(path), lambda: config_from("draft", path, {})):
        with pytest.raises(InputError) as exc:
            load()
        assert str(exc.value).startswith(f"--config {path}: {key} "), str(exc.value)


def test_quoted_false_no_longer_switches_the_dynamic_guard_off(tmp_path, capsys):
    """allow_dynamic = "false" with v_b = 5 m/s ran a dynamic stretch at 2.3 c_s,eff (bool("false") is
    True); now the key and the file are named, from a --config, a grid, and the API."""
    cfg = tmp_path / "run.toml"
    cfg.write_text('allow_dynamic = "false"\nboundary_speed = 5.0\n')
    code, _, err = _cli(["tensile", "--config", cfg, "--n", 64, "--out", tmp_path / "o.h5"], capsys)
    _refused(code, err, f"--config {cfg}: allow_dynamic = 'false'", "boolean")
    grid = tmp_path / "g.toml"
    grid.write_text('n = 64\nallow_dynamic = "false"\nboundary_speed = 5.0\nseeds = [1]\n')
    code, _, err = _cli(["sweep", grid, "--out", tmp_path / "sw", "--dry-run"], capsys)
    _refused(code, err, str(grid), "allow_dynamic = 'false'")
    with pytest.raises(InputError, match="allow_dynamic"):
        TensileConfig(allow_dynamic="false")
    assert TensileConfig(allow_dynamic=True).allow_dynamic is True


def test_unparsable_number_names_key_and_file(tmp_path, capsys):
    """Before: "could not convert string to float: 'abc'", naming neither key nor file."""
    cfg = tmp_path / "run.toml"
    cfg.write_text('phi_init = "abc"\n')
    for extra in ([], ["--accuracy", "draft"]):
        code, _, err = _cli(["tensile", "--config", cfg, "--out", tmp_path / "o.h5"] + extra, capsys)
        _refused(code, err, f"--config {cfg}: phi_init = 'abc'", "must be a number")
    cfg.write_text('radius = "0.1um"\ncritical_rolling_displacement = "8A"\n')  # lengths may be strings
    c = TensileConfig.from_toml(cfg)
    assert c.radius == 1e-7 and c.critical_rolling_displacement == 8e-10


# ------------------------------------------------------------------------------------------ resources
@pytest.mark.parametrize("flags,needle", [
    (["--threads", "0"], "--threads (threads) = 0"),
    (["--threads", "-3"], "--threads (threads) = -3"),
    (["--checkpoint-every=-5"], "--checkpoint-every = -5"),
    (["--checkpoint-every", "0"], "--checkpoint-every = 0"),
    (["--window", "1"], "--window (window) = 1"),
    (["--relax-steps", "-1"], "--relax-steps (relax_steps) = -1"),
    (["--predict-only"], "--predict-only predicts from an accuracy preset"),
])
def test_resource_flags_refused_before_any_work(tmp_path, capsys, monkeypatch, flags, needle):
    """Refused with the flag named before BCCA or a kernel build (before: after both, unnamed; --window 1
    ran > 60x slower; --predict-only without --accuracy started the full run)."""
    import granular_fw.protocol.pipeline as pipeline

    def no_build(*a, **k):
        raise AssertionError("the scene was built before the refusal")

    monkeypatch.setattr(pipeline, "build_simulation", no_build)
    t0 = time.perf_counter()
    code, _, err = _cli(["tensile", "--n", 32, "--out", tmp_path / "o.h5"] + flags, capsys)
    _refused(code, err, needle)
    assert time.perf_counter() - t0 < 5
    assert validate.check_resources(threads=1, checkpoint_every=1, window=100, workers=1, relax_steps=0)


def test_sweep_refuses_non_positive_workers(tmp_path, capsys):
    """A sweep with 0 or -1 workers waited forever ("0 running, ETA ?"); 0 also stood for 'all cores'."""
    grid = tmp_path / "g.toml"
    grid.write_text("n = 32\nphi_init = 0.25\nseeds = [1]\n")
    for w in ("0", "-1"):
        code, _, err = _cli(["sweep", grid, "--out", tmp_path / "sw", "--workers", w], capsys)
        _refused(code, err, f"--workers = {w}")
    from granular_fw.sweep.grid import load_grid
    from granular_fw.sweep.runner import run_sweep

    with pytest.raises(InputError, match="--workers = 0"):
        run_sweep(load_grid(grid), tmp_path / "sw", workers=0)


# ------------------------------------------------------------------------------------------ physics ranges
def test_xi_crit_range_from_the_material():
    """xi_crit in [1e-9 r0, a0): T19's 2-32 A pass for ice and silicate, 1 m and 1e-20 m are refused with
    the range computed from the material."""
    for name in ("ice", "silicate"):
        m = gf.JKRDominikTielens(material=name)
        lo, hi = checks.xi_crit_range(m.constants)
        assert lo == pytest.approx(1e-9 * m.radius) and hi == m.constants.a0
        for xi in (2e-10, 8e-10, 32e-10):
            checks.check_model_validity(gf.JKRDominikTielens(material=material(name, critical_rolling_displacement=xi)))
        for xi in (1.0, 1.001 * hi, 0.5 * lo):
            with pytest.raises(ValueError, match=r"xi_crit \(--xi-crit\) = .* is outside its range \["):
                checks.check_model_validity(gf.JKRDominikTielens(material=material(name, critical_rolling_displacement=xi)))
    # just inside and just outside the upper bound
    ice = gf.JKRDominikTielens(material="ice").constants
    checks.check_model_validity(gf.JKRDominikTielens(material=material("ice", critical_rolling_displacement=0.999 * ice.a0)))


@pytest.mark.parametrize("flags,needle", [
    (["--n", "64", "--xi-crit", "1"], "xi_crit (--xi-crit) = 1 m"),
    (["--gamma", "1e6"], "the contact is larger than the monomer"),
    (["--radius", "1e-30"], "the contact is larger than the monomer"),
])
def test_model_validity_refused_in_seconds_with_a_preset(tmp_path, capsys, flags, needle):
    """--xi-crit 1 ran to P_max = -66.93 Pa labelled [quasi-static]; --gamma 1e6 and --radius 1e-30 hung
    for 300 s in the step predictor. Now refused before the predictor, in seconds."""
    t0 = time.perf_counter()
    code, out, err = _cli(["tensile", "--accuracy", "draft", "--out", tmp_path / "o.h5"] + flags, capsys)
    _refused(code, err, needle)
    assert time.perf_counter() - t0 < 10 and "predicted" not in out


def test_predictor_is_bounded():
    """An absurd step count (a compression rate of 1e-12: ~1e13 steps) is an error naming its inputs, at once,
    instead of a loop up to 1e10 steps."""
    cfg = TensileConfig(n=64, compression_rate=1e-12)
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"needs .* steps, over the limit of 1e\+09: compression_rate = 1e-12"):
        compression_steps(cfg, 0.01)
    assert time.perf_counter() - t0 < 1
    with pytest.raises(InputError, match="over the limit"):
        validate.check_steps(2e9, "x", "inputs")
    assert compression_steps(TensileConfig(n=64), 0.01) < validate.MAX_STEPS


@pytest.mark.parametrize("flags,needle", [
    (["--v-b", "1e-9"], "the stretch (to its first counted window at 0.9 phi_init) needs 3.16e+12 steps"),
    (["--compression-rate", "1e-12"], "the compression needs 1.52e+12 steps"),
])
def test_absurd_runs_refused_without_a_preset(tmp_path, capsys, flags, needle):
    """Without --accuracy no predictor runs, but a closed-form lower bound of the steps does: v_b = 1e-9 m/s
    passed the (0, 100) m/s range and would have stretched for ever."""
    t0 = time.perf_counter()
    code, _, err = _cli(["tensile", "--n", 32, "--out", tmp_path / "o.h5"] + flags, capsys)
    _refused(code, err, needle, "over the limit of 1e+09")
    assert time.perf_counter() - t0 < 5
    info = validate.check_physics(TensileConfig())  # the main job: far inside
    # below the main job's own steps (~1e5 compressing, a few 1e5 stretching at N = 1024)
    assert 1e3 < info["compression_steps_lower_bound"] < 1e6 and 1e3 < info["stretch_steps_lower_bound"] < 1e6


# ------------------------------------------------------------------------------------------ results
def test_failed_measurement_reasons():
    """A negative or non-finite P_max, or a stress that never rose above its start, is a failed
    measurement with its reason; a real curve is not."""
    assert measurement_failure(5.0, 4.0, [0.1, 3.0, 5.0, 2.0]) is None
    assert "not positive" in measurement_failure(-66.93, -70.0, [-1.0, -66.93])
    assert "not finite" in measurement_failure(1.0, math.nan, [0.0, 1.0])
    assert "never rose" in measurement_failure(5.0, 4.0, [5.0, 4.0, 3.0])
    assert measurement_failure(5.0, 4.0, [5.0]) is None  # one window: nothing to compare


def test_cli_reports_a_failed_measurement_as_an_error(tmp_path, capsys, monkeypatch):
    """The CLI prints no tensile strength for a failed measurement: exit 2 with the reason, the JSON kept
    with measurement_failed: true; a sweep counts the run failed (stretch_task raises)."""
    import json

    import granular_fw.protocol.tensile as tensile

    def fake(cfg, out, **kw):
        return {"measurement_failed": True, "failure_reason": "P_max = -66.93 Pa is not positive", "plots": []}

    monkeypatch.setattr(tensile, "run_tensile", fake)
    js = tmp_path / "r.json"
    code, out, err = _cli(["tensile", "--n", 32, "--out", tmp_path / "o.h5", "--json", js], capsys)
    _refused(code, err, "no tensile strength measured: P_max = -66.93 Pa is not positive")
    assert "tensile strength P_max" not in out
    assert json.loads(js.read_text())["measurement_failed"] is True


# ------------------------------------------------------------------------------------------ user errors
def test_non_spanning_network_is_a_user_error(capsys, monkeypatch):
    """`tensile --n 16` ended in `internal error: PercolationError` (exit 1): a network that does not span
    the box is a normal outcome at small N, now exit 2 with the stage's explanation."""
    import granular_fw.protocol.cli as pcli
    from granular_fw.protocol.stages import PercolationError

    def raiser(args):
        raise PercolationError("the contact network does not span the periodic box along x")

    monkeypatch.setattr(pcli, "_cmd_tensile", raiser)
    parser = __import__("granular_fw.cli", fromlist=["build_parser"]).build_parser
    import granular_fw.cli as cli

    def build():
        p = parser()
        for action in p._subparsers._group_actions:
            action.choices["tensile"].set_defaults(func=raiser)
        return p

    monkeypatch.setattr(cli, "build_parser", build)
    monkeypatch.delenv("GRANULAR_FW_DEBUG", raising=False)
    code, _, err = _cli(["tensile"], capsys)
    _refused(code, err, "does not span the periodic box")


def test_numba_cache_dir_pointing_at_a_file(tmp_path, capsys, monkeypatch):
    """NUMBA_CACHE_DIR at a file made numba write kernels into the installed package, silently."""
    f = tmp_path / "afile"
    f.write_text("x")
    assert validate.numba_cache_problem({"NUMBA_CACHE_DIR": str(f)}).startswith(f"NUMBA_CACHE_DIR={str(f)!r} is a file")
    assert "lies below the file" in validate.numba_cache_problem({"NUMBA_CACHE_DIR": str(f / "sub")})
    assert validate.numba_cache_problem({"NUMBA_CACHE_DIR": str(tmp_path / "new" / "dir")}) is None
    assert validate.numba_cache_problem({}) is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(f))
    code, _, err = _cli(["plugins"], capsys)
    _refused(code, err, "is a file, not a folder")


def test_check_mapping_refuses_unknown_keys_and_accepts_numpy_numbers():
    import numpy as np

    with pytest.raises(InputError, match=r"unknown configuration key\(s\) \['phi'\]"):
        TensileConfig.from_mapping({"phi": 0.1})
    cfg = TensileConfig.from_mapping({"n": np.int64(64), "phi_init": np.float64(0.2), "allow_dynamic": np.bool_(False)})
    assert cfg.n == 64 and cfg.allow_dynamic is False
    assert attrs.evolve(cfg, seed=3).seed == 3
