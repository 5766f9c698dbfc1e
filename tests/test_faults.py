"""Issue 13: faults lose nothing. kill -9 at random moments resumes to the bitwise result; a failed
checkpoint write (disk full) leaves the previous checkpoint intact; a truncated or tampered checkpoint is
named and refused, never silently used."""

import errno
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import granular_fw as gf

ARGS = [sys.executable, "-m", "granular_fw.cli", "tensile", "--n", "32", "--phi-init", "0.25",
        "--compression-rate", "3e-4", "--v-b", "1.5", "--seed", "4", "--window", "1000", "--relax-steps", "0"]
KEYS = ("tensile_strength_Pa", "tensile_strength_coarse_Pa", "phi_at_peak", "steps", "contacts_end")


def _env():
    return {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_WAIT_POLICY": "passive"}


def test_random_kill9_five_times_resumes_bitwise(tmp_path):
    """>= 5 kills at random moments (during steps, checkpoint writes or H5MD flushes) in one run, each
    followed by a resume; the final result and trajectory equal an uninterrupted run's, bitwise."""
    ref = tmp_path / "ref.json"
    subprocess.run(ARGS + ["--out", str(tmp_path / "ref.h5"), "--json", str(ref)], check=True, capture_output=True,
                   env=_env())
    out = tmp_path / "run.h5"
    ckpt = str(out) + ".ckpt"
    rng = np.random.default_rng(2026)
    kills = 0
    for attempt in range(12):
        proc = subprocess.Popen(ARGS + ["--out", str(out), "--checkpoint-every", "500", "--json", str(tmp_path / "r.json")],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env())
        # wait for the kernels to compile (the first checkpoint, or the existing one to be rewritten)
        m0 = os.path.getmtime(ckpt) if os.path.exists(ckpt) else 0.0
        t0 = time.time()
        while time.time() - t0 < 120 and proc.poll() is None:
            if os.path.exists(ckpt) and os.path.getmtime(ckpt) > m0:
                break
            time.sleep(0.01)
        time.sleep(float(rng.uniform(0.0, 0.6)))
        if proc.poll() is not None:  # finished before the kill
            break
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        kills += 1
        if kills >= 5:
            break
    assert kills >= 5
    subprocess.run(ARGS + ["--out", str(out), "--checkpoint-every", "500", "--json", str(tmp_path / "r.json")],
                   check=True, capture_output=True, env=_env())
    a, b = json.loads(ref.read_text()), json.loads((tmp_path / "r.json").read_text())
    for k in KEYS:
        assert a[k] == b[k], k
    with h5py.File(tmp_path / "ref.h5") as h1, h5py.File(out) as h2:
        assert np.array_equal(h1["particles/all/position/value"][-1], h2["particles/all/position/value"][-1])
        assert np.array_equal(h1["observables/tensile_stress/value"][()], h2["observables/tensile_stress/value"][()])
    assert not os.path.exists(ckpt)


def _sim():
    r0 = 1e-7
    x = [[0, 0, 0], [2 * r0, 0, 0], [4 * r0, 0.3 * r0, 0]]
    sim = gf.Simulation(x, velocities=[[0, 0.3, 0], [0, 0, 0], [0, -0.3, 0]], contacts=[(0, 1), (1, 2)])
    sim.run(200)
    return sim


def test_disk_full_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    sim = _sim()
    path = tmp_path / "c.h5"
    sim.checkpoint(path)
    before = path.read_bytes()
    sim.run(100)

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(h5py.Group, "create_dataset", full)
    with pytest.raises(OSError, match="No space"):
        sim.checkpoint(path)
    monkeypatch.undo()
    assert path.read_bytes() == before  # intact, and no temp file left beside it
    assert [p.name for p in tmp_path.iterdir()] == ["c.h5"]
    fresh = _sim()
    fresh.restore(path)
    assert fresh.step == 200


def test_truncated_and_tampered_checkpoints_are_refused(tmp_path):
    from granular_fw.preflight import InputError, check_h5_file

    sim = _sim()
    path = tmp_path / "c.h5"
    sim.checkpoint(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.h5"):
        check_h5_file(cut, "checkpoint", kind="checkpoint")
    with pytest.raises((InputError, OSError)):
        _sim().restore(cut)
    # a flipped value in a dataset: the stored checksum no longer matches
    bad = tmp_path / "bad.h5"
    bad.write_bytes(data)
    with h5py.File(bad, "r+") as h:
        h["x"][0, 0] += 1e-9
    with pytest.raises(ValueError, match="checksum"):
        _sim().restore(bad)
    # another particle count, another version: named
    other = gf.Simulation([[0, 0, 0], [2e-7, 0, 0]], contacts=[(0, 1)])
    with pytest.raises(ValueError, match="particles"):
        other.restore(path)


def test_raise_paths_the_issue_lists(tmp_path):
    """Issue 13: contact indices out of range, steps < 0, every < 1, a non-periodic box for Compress or
    Stretch, a checkpoint of another version: each refused with the parameter named."""
    from granular_fw.observe.ledger import EnergyLedger
    from granular_fw.protocol.stages import Compress, Stretch

    r0 = 1e-7
    x = [[0, 0, 0], [2 * r0, 0, 0]]
    with pytest.raises(ValueError, match="contacts must index particles 0..1"):
        gf.Simulation(x, contacts=[(0, 2)])
    sim = gf.Simulation(x, contacts=[(0, 1)])
    with pytest.raises(ValueError, match="steps must be >= 0"):
        sim.run(-1)
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        EnergyLedger(every=0)
    with pytest.raises(ValueError, match="Compress needs a fully periodic box"):
        Compress(targets=0.1).start(sim, {})
    with pytest.raises(ValueError, match="Stretch needs a fully periodic box"):
        Stretch(boundary_speed=0.1).start(sim, {})
    path = tmp_path / "c.h5"
    sim.checkpoint(path)
    with h5py.File(path, "r+") as h:
        h.attrs["version"] = 999
    # an edited attribute no longer matches the checksum (issue 29: it covers attributes)
    with pytest.raises(ValueError, match="checksum mismatch"):
        gf.Simulation(x, contacts=[(0, 1)]).restore(path)
    from granular_fw.preflight import write_checksum

    with h5py.File(path, "r+") as h:
        write_checksum(h)  # a file written by another version carries its own checksum
    with pytest.raises(ValueError, match="checkpoint version 999"):
        gf.Simulation(x, contacts=[(0, 1)]).restore(path)
