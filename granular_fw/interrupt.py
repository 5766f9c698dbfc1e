"""SIGINT and SIGTERM: stop at the next safe point, write the checkpoint, say what was kept (issue 29).

Python raises ``KeyboardInterrupt`` wherever the interpreter happens to be when the signal arrives. Inside
a numba-compiled call that surfaced once in ten Ctrl-Cs as ``SystemError: CPUDispatcher(...) returned a
result with an exception set``, and anywhere else it can leave the observers, the stages and the state
out of step with each other. So, while a run's stages are stepping (:func:`deferred`), the handler only
records the signal; the run stops at the end of the current chunk of steps (at most one stress window),
where a checkpoint is consistent (:func:`chunk_hook`: the same place the periodic checkpoints are taken),
writes its checkpoint when one is configured, and raises :class:`Interrupted` with what was kept. A second
signal while one is pending stops at once. Outside :func:`deferred` (BCCA, the kernel build) a signal
raises at once. The CLI exits 128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

__all__ = ["Interrupted", "chunk_hook", "deferred", "install", "pending"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"deferring": 0, "pending": None}


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM; ``exit_code`` = 128 + signal, ``detail`` says what was kept."""

    def __init__(self, signum=signal.SIGINT, detail: str = ""):
        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        self.detail = detail
        super().__init__(f"{signal.Signals(self.signum).name}" + (f": {detail}" if detail else ""))


def _handler(signum, frame):
    if _state["deferring"] and _state["pending"] is None:
        _state["pending"] = signum
        print(f"\n{signal.Signals(signum).name} received: stopping at the end of this chunk of steps "
              "(again to stop at once)", file=sys.stderr, flush=True)
        return
    _state["pending"] = _state["pending"] or signum
    raise Interrupted(signum)


def install() -> None:
    """Route SIGINT and SIGTERM through this module (main thread only; the CLI calls it first)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for s in _SIGNALS:
        signal.signal(s, _handler)


def pending():
    """The signal received and not yet acted on, or None."""
    return _state["pending"]


@contextlib.contextmanager
def deferred():
    """Within this block a first SIGINT/SIGTERM is only recorded, for :func:`chunk_hook` to act on. In the
    main thread the handlers are installed for the block (and the previous ones restored after it)."""
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.getsignal(s) for s in _SIGNALS} if main else {}
    if main:
        install()
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1
        if not _state["deferring"]:
            _state["pending"] = None
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def chunk_hook(checkpoint=None, path=None, inner=None):
    """An ``on_chunk(sim, stage_index)`` for ``run_stages``: when a signal is pending, call
    ``checkpoint(sim, stage_index)`` (if given) and raise :class:`Interrupted` saying what was kept.
    ``inner``: another on_chunk to call first."""

    def on_chunk(sim, idx):
        if inner is not None:
            inner(sim, idx)
        signum = _state["pending"]
        if signum is None:
            return
        if checkpoint is not None:
            checkpoint(sim, idx)
            detail = (f"checkpoint {path} written at step {sim.step}; rerun the same command to resume from it"
                      if path else f"checkpoint written at step {sim.step}")
        else:
            detail = (f"stopped at step {sim.step}; no checkpoint was configured, so nothing is kept "
                      "(give --checkpoint-every to make a run resumable)")
        raise Interrupted(signum, detail)

    return on_chunk
