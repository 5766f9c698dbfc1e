"""Issue 29, outputs and integrity: no output is another output or an input; an existing result is kept
unless --overwrite; a second writer of one --out is refused (lock file); temporaries of a killed run are
removed by the next; the checksum of checkpoints and run H5MD files covers their attributes.

docs/reliability.md ("Issue 29") lists each case with the test here that holds it.
"""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import granular_fw as gf
from cli_harness import cli, refused
from granular_fw import preflight
from granular_fw.atomic import clean_stale_temporaries, output_lock, stale_temporaries
from granular_fw.cli import build_parser
from granular_fw.observe.h5md import H5MDWriter
from granular_fw.preflight import InputError
from granular_fw.protocol.cli import _check_outputs


_cli = cli


def _refused(code, err, *needles):
    refused(code, err, *needles, only=False, anywhere=True)


# --------------------------------------------------------------------------------------------- equal paths
# the paths of a tensile run: outputs (--out and what it implies, --json) and inputs (--config, --initial-state)
ROLES = ("out", "ckpt", "plot", "json", "config", "initial_state")


def _spell(base, how, path):
    """``path`` (relative to ``base``) spelled another way: as is, ./, sub/.., absolute, a symbolic link."""
    if how == "plain":
        return path
    if how == "dot":
        return os.path.join(".", path)
    if how == "updown":
        os.makedirs(base / "sub", exist_ok=True)
        return os.path.join("sub", "..", path)
    if how == "absolute":
        return str(base / path)
    link = f"link_{abs(hash(path)) % 10**6}_{len(os.listdir(base))}"
    (base / path).touch()
    os.symlink(base / path, base / link)
    return link


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(pair=st.sampled_from([(a, b) for i, a in enumerate(ROLES) for b in ROLES[i + 1:]
                             if not {a, b} <= {"out", "ckpt", "plot"} and not {a, b} <= {"config", "initial_state"}]),
       how=st.sampled_from(["plain", "dot", "updown", "absolute", "symlink"]))
def test_every_pair_of_equal_paths_is_refused(tmp_path_factory, monkeypatch, pair, how):
    """For every pair of an output and another output or an input, the same file under any spelling
    (./, sub/.., absolute, a symbolic link) is refused before anything runs. (--out and what it implies
    are derived from one name: --json as --out's checkpoint or plot stands for them.)"""
    base = tmp_path_factory.mktemp("paths")
    monkeypatch.chdir(base)
    a, b = pair
    target = "shared.ckpt" if "ckpt" in pair else "shared_stress.png" if "plot" in pair else "shared.h5"
    paths = {"out": "o.h5md", "json": "o.json", "config": "c.toml", "initial_state": "s.h5"}
    argv = lambda: ["tensile", "--out", paths["out"], "--json", paths["json"], "--config", paths["config"],
                    "--initial-state", paths["initial_state"]]
    _check_outputs(build_parser().parse_args(argv()), checkpoint=True)  # all distinct: accepted
    direct = [r for r in pair if r in ("json", "config", "initial_state")]
    for role in pair:
        if role == "out":
            paths["out"] = target
        elif role == "ckpt":
            paths["out"] = target[: -len(".ckpt")]
        elif role == "plot":
            paths["out"] = "shared.h5"
        else:  # the last direct path of the pair gets the other spelling
            paths[role] = _spell(base, how, target) if role == direct[-1] else target
    with pytest.raises(InputError, match="same file|is also the input"):
        _check_outputs(build_parser().parse_args(argv()), checkpoint=True)


def test_out_and_json_the_same_file(tmp_path, capsys, monkeypatch):
    """The example: `--out run.h5md --json run.h5md` exited 0 and left a JSON where the H5MD file was."""
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(["tensile", "--n", 64, "--accuracy", "draft", "--out", "run.h5md", "--json", "run.h5md"], capsys)
    _refused(code, err, "--out 'run.h5md' and --json 'run.h5md' are the same file")
    assert not os.path.exists("run.h5md")
    code, _, err = _cli(["compress", "--n", 32, "--out", "c.h5", "--states", "st", "--targets", "0.2",
                         "--config", "st/state_phi0.2.h5"], capsys)
    _refused(code, err, "is also the input --config")


def test_existing_result_needs_overwrite(tmp_path, capsys, monkeypatch):
    """An existing --out or --json is refused without --overwrite; a resume (its checkpoint exists) is not
    an overwrite."""
    import granular_fw.protocol.tensile as tensile

    calls = []
    monkeypatch.setattr(tensile, "run_tensile", lambda cfg, out, **kw: calls.append(out) or _fake_result())
    out = tmp_path / "run.h5"
    out.write_bytes(b"a finished result")
    code, _, err = _cli(["tensile", "--n", 32, "--out", out], capsys)
    _refused(code, err, f"--out {str(out)!r} exists already", "--overwrite")
    js = tmp_path / "r.json"
    js.write_text("{}")
    code, _, err = _cli(["tensile", "--n", 32, "--out", tmp_path / "new.h5", "--json", js], capsys)
    _refused(code, err, f"--json {str(js)!r} exists already")
    assert calls == []
    code, _, err = _cli(["tensile", "--n", 32, "--out", out, "--json", js, "--overwrite"], capsys)
    assert code == 0, err
    (tmp_path / "run.h5.ckpt").write_bytes(b"x")  # a run to resume: not refused
    code, _, err = _cli(["tensile", "--n", 32, "--out", out], capsys)
    assert code == 0, err
    code, _, err = _cli(["tensile", "--n", 32, "--out", out, "--fresh"], capsys)  # --fresh starts over: refused
    _refused(code, err, "exists already")


def _fake_result():
    keys = dict(eq33_prediction_Pa=1.0, quasi_static=True, boundary_speed_over_breaking_speed=0.1,
                boundary_speed_m_s=1.0, boundary_speed_over_sound_speed=0.2, compression_max_face_over_sound_speed=0.1,
                compression_speed_cap=1.0, window_steps=100, relax_steps=0, stop_reason="x",
                tensile_strength_coarse_Pa=1.0, phi_at_peak_coarse_over_phi_init=0.9, coarse_window_steps=100,
                tensile_strength_Pa=1.0, phi_at_peak=0.1, phi_at_peak_over_phi_init=0.9, ratio_to_eq33=1.0,
                compressive_strength_eq9_Pa=None, steps=1, particle_steps=1, wall_time_s=0.0, plots=[],
                measurement_failed=False, failure_reason=None)
    return keys


def test_a_second_writer_of_one_out_is_refused(tmp_path, capsys, monkeypatch):
    """Two processes writing one --out both reported success (the last rename won): the second is refused
    while the first holds <out>.lock, and a lock dies with its process (even kill -9)."""
    import granular_fw.protocol.tensile as tensile

    monkeypatch.setattr(tensile, "run_tensile", lambda cfg, out, **kw: _fake_result())
    out = tmp_path / "run.h5"
    with output_lock(out):
        code, _, err = _cli(["tensile", "--n", 32, "--out", out], capsys)
        _refused(code, err, "is being written by another process", f"pid {os.getpid()}")
    assert not os.path.exists(str(out) + ".lock")
    # a holder killed by SIGKILL leaves the file but not the lock
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from granular_fw.atomic import output_lock\n"
                               f"with output_lock({str(out)!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(InputError, match=f"pid {holder.pid}"):
        with output_lock(out):
            pass
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert os.path.exists(str(out) + ".lock")
    code, _, err = _cli(["tensile", "--n", 32, "--out", out], capsys)
    assert code == 0, err


def test_temporaries_of_a_killed_run_are_removed_by_the_next(tmp_path, capsys, monkeypatch):
    """After a kill -9 mid-write, a hidden .ckpt.*.tmp stayed behind past a successful rerun."""
    import granular_fw.protocol.tensile as tensile

    monkeypatch.setattr(tensile, "run_tensile", lambda cfg, out, **kw: _fake_result())
    out = tmp_path / "run.h5"
    left = [tmp_path / ".run.h5.ckpt.a1b2c3.tmp", tmp_path / ".run.h5.x9y8.tmp", tmp_path / ".run.h5.q.probe"]
    other = tmp_path / ".other.h5.z.tmp"
    for p in left + [other]:
        p.write_bytes(b"partial")
    assert stale_temporaries(out) == sorted(left)
    code, _, err = _cli(["tensile", "--n", 32, "--out", out], capsys)
    assert code == 0 and "removed 3 temporary file(s)" in err, err
    assert not any(p.exists() for p in left) and other.exists()
    assert clean_stale_temporaries(out) == []


# --------------------------------------------------------------------------------------------- integrity
def _checkpoint(path):
    r0 = 1e-7
    sim = gf.Simulation([[0, 0, 0], [2 * r0, 0, 0]], velocities=[[0, 0.2, 0], [0, 0, 0]], contacts=[(0, 1)])
    sim.run(50)
    sim.checkpoint(path, extra={"stage": 1, "digest": "abc"})
    return sim


@pytest.mark.parametrize("edit", [("", "time", 1.0), ("", "dt", 2e-11), ("", "model", "other"),
                                  ("extra", "stage", 2), ("extra", "digest", "abd")])
def test_checkpoint_with_edited_attributes_is_refused(tmp_path, edit):
    """A checkpoint whose attributes were edited resumed silently (the checksum covered datasets only)."""
    path = tmp_path / "c.h5"
    sim = _checkpoint(path)
    sim.restore(path)  # unedited: fine
    group, key, value = edit
    with h5py.File(path, "r+") as h:
        (h[group] if group else h).attrs[key] = value
    with pytest.raises(InputError, match="checksum mismatch.*attributes"):
        sim.restore(path)
    with pytest.raises(InputError, match="checksum mismatch"):
        preflight.check_h5_file(path, "checkpoint", kind="checkpoint")


def test_checkpoints_of_before_issue_29_still_verify(tmp_path):
    """A checksum over datasets only (no sha256_scope attribute) is still accepted over its datasets."""
    path = tmp_path / "c.h5"
    sim = _checkpoint(path)
    with h5py.File(path, "r+") as h:
        del h.attrs["sha256_scope"]
        h.attrs["sha256"] = preflight.dataset_checksum(h)
    assert sim.restore(path)["stage"] == 1


def test_run_h5md_carries_a_checksum_that_analyze_verifies(tmp_path, capsys):
    r0 = 1e-7
    x = np.array([[0, 0, 0], [2 * r0, 0, 0], [4 * r0, 0.2 * r0, 0]])
    path = tmp_path / "run.h5md"
    w = H5MDWriter(path, every=50, energies=False)
    sim = gf.Simulation(x, velocities=[[0, 0.3, 0], [0, 0, 0], [0, -0.3, 0]], contacts=[(0, 1), (1, 2)], observers=[w])
    sim.run(100)
    sim.close()
    with h5py.File(path) as h:
        assert h.attrs["sha256_scope"] == "datasets+attributes" and preflight.verify_checksum(h)
    code, out, err = _cli(["analyze", path], capsys)
    assert code == 0, err
    for edit in ("data", "attribute"):
        bad = tmp_path / f"{edit}.h5md"
        bad.write_bytes(path.read_bytes())
        with h5py.File(bad, "r+") as h:
            if edit == "data":
                h["particles/all/position/value"][0, 0, 0] += 1e-3
            else:
                h["parameters"].attrs["dt"] = 1.0
        code, _, err = _cli(["analyze", bad], capsys)
        _refused(code, err, "checksum mismatch")
