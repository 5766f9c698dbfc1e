"""Issue 29, signals: SIGINT and SIGTERM stop a run at the end of a chunk of steps, write its checkpoint,
say what was kept and how to resume, and exit 130 / 143 -- every time, with the checkpoint intact (no
`SystemError: CPUDispatcher(...) returned a result with an exception set` under repeated interrupts).

The default suite sends 3 signals at random moments; the validation loop sends 22 and then checks that the
resumed run ends bitwise equal to an uninterrupted one (~3 min).
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from granular_fw import interrupt
from granular_fw.atomic import stale_temporaries
from granular_fw.preflight import check_h5_file

ARGS = [sys.executable, "-m", "granular_fw.cli", "tensile", "--n", "32", "--phi-init", "0.25",
        "--compression-rate", "3e-4", "--v-b", "1.5", "--seed", "4", "--window", "1000", "--relax-steps", "0"]
KEYS = ("tensile_strength_Pa", "tensile_strength_coarse_Pa", "phi_at_peak", "steps", "contacts_end")


def _env():
    return {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_WAIT_POLICY": "passive", "PYTHONUNBUFFERED": "1"}


# ------------------------------------------------------------------------------------------ in-process
def test_deferred_signal_stops_at_the_chunk_hook_with_a_checkpoint():
    """Inside ``deferred()`` a first signal is only recorded; the chunk hook writes the checkpoint and
    raises Interrupted(exit 130 / 143, what was kept); a second signal stops at once."""
    saved = []
    # the handler deferred() must restore: Python's default_int_handler, or SIG_IGN where the suite was
    # started in the background by a shell without job control (SIGINT ignored from the start)
    before = signal.getsignal(signal.SIGINT)

    class Sim:
        step = 700

    for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        hook = interrupt.chunk_hook(lambda sim, idx: saved.append((sim.step, idx)), "run.h5.ckpt")
        with interrupt.deferred():
            hook(Sim(), 1)  # nothing pending: nothing happens
            os.kill(os.getpid(), sig)
            time.sleep(0.01)
            assert interrupt.pending() == sig
            with pytest.raises(interrupt.Interrupted) as exc:
                hook(Sim(), 1)
        assert exc.value.exit_code == code and "checkpoint run.h5.ckpt written at step 700" in exc.value.detail
        assert interrupt.pending() is None and saved[-1] == (700, 1)
    with interrupt.deferred():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        with pytest.raises(interrupt.Interrupted):
            os.kill(os.getpid(), signal.SIGINT)  # the second one: at once
            time.sleep(0.01)
    with pytest.raises(interrupt.Interrupted, match="no checkpoint was configured"):
        with interrupt.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
            interrupt.chunk_hook(None)(Sim(), 0)
    assert signal.getsignal(signal.SIGINT) is before  # restored


# ------------------------------------------------------------------------------------------ the loop
def _ckpt_id(path):
    try:
        st = os.stat(path)
        return st.st_ino, st.st_mtime_ns
    except FileNotFoundError:
        return None


def _interrupt_loop(tmp_path, signals, seed):
    """Run, signal, rerun: each ``(signal, when)`` starts the run and sends the signal at a random moment,
    ``"start"``: 0-3 s after its first output line (BCCA, the kernel build or the first steps), or
    ``"stepping"``: 0-40 ms after it rewrote its checkpoint (mid-stage: the N = 32 run steps in ~1 s).
    Checks the exit code, the message and the checkpoint each time; returns (output path, signals sent)."""
    out = tmp_path / "run.h5"
    ckpt = str(out) + ".ckpt"
    rng = np.random.default_rng(seed)
    sent = 0
    for sig, when in signals:
        before = _ckpt_id(ckpt)
        proc = subprocess.Popen(ARGS + ["--out", str(out), "--checkpoint-every", "500"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=_env())
        first = proc.stdout.readline()  # printed after the handlers are installed and the inputs checked
        assert first, proc.stderr.read()
        if when == "stepping":
            t0 = time.time()
            while _ckpt_id(ckpt) == before and proc.poll() is None and time.time() - t0 < 120:
                time.sleep(0.002)
            time.sleep(float(rng.uniform(0.0, 0.04)))
        else:
            time.sleep(float(rng.uniform(0.0, 3.0)))
        if proc.poll() is not None:
            break  # finished first
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError("the run did not stop within 120 s of the signal")
        code = {signal.SIGINT: 130, signal.SIGTERM: 143}[sig]
        if proc.returncode == 0:  # it ended just before the signal
            break
        assert proc.returncode == code, err
        name = signal.Signals(sig).name
        assert f"granular-fw tensile: interrupted ({name})" in err and "Traceback" not in err, err
        assert "SystemError" not in err and "internal error" not in err, err
        assert ("rerun the same command to resume" in err) or ("nothing was kept" in err), err
        if os.path.exists(ckpt):  # intact: HDF5, its layout and its checksum over data and attributes
            check_h5_file(ckpt, "checkpoint", kind="checkpoint")
        sent += 1
    return out, sent


def test_three_signals_at_random_moments(tmp_path):
    out, sent = _interrupt_loop(tmp_path, [(signal.SIGINT, "start"), (signal.SIGTERM, "stepping"),
                                           (signal.SIGINT, "stepping")], seed=29)
    assert sent == 3


@pytest.mark.validation
def test_twenty_interrupts_then_a_bitwise_resume(tmp_path):
    """>= 20 SIGINTs (and 2 SIGTERMs) at random moments: exit 130 (143) each time with the checkpoint
    intact; the rerun then ends bitwise equal to an uninterrupted run and leaves no temporary behind."""
    ref = tmp_path / "ref.json"
    r = subprocess.run(ARGS + ["--out", str(tmp_path / "ref.h5"), "--json", str(ref)], capture_output=True, text=True,
                       env=_env())
    assert r.returncode == 0, r.stderr
    sigs = ([(signal.SIGINT, "start"), (signal.SIGINT, "stepping")] * 5 + [(signal.SIGTERM, "stepping")]) * 2
    out, sent = _interrupt_loop(tmp_path, sigs, seed=2029)
    assert sent == 22
    r = subprocess.run(ARGS + ["--out", str(out), "--checkpoint-every", "500", "--json", str(tmp_path / "r.json"),
                               "--overwrite"], capture_output=True, text=True, env=_env())
    assert r.returncode == 0, r.stderr
    a, b = json.loads(ref.read_text()), json.loads((tmp_path / "r.json").read_text())
    for k in KEYS:
        assert a[k] == b[k], k
    assert not os.path.exists(str(out) + ".ckpt") and stale_temporaries(out) == []
