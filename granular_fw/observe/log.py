"""Progress: tqdm on a terminal, throttled log lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import ClassVar

import attrs

from .base import Observer
from .ledger import _every


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


@attrs.define
class ThermoLog(Observer):
    """Shows progress towards ``total`` steps. On a terminal a tqdm bar; otherwise one line at most every
    ``min_interval`` seconds (so CI logs stay short)."""

    name: ClassVar[str] = "thermo_log"
    every: int = attrs.field(default=1000, validator=_every)
    total: int | None = None
    min_interval: float = 10.0
    label: str = "steps"
    stream: object = attrs.field(default=None, repr=False)
    #: optional ``status(sim) -> (text, fraction done of the current stage or None)``: a protocol sets it
    #: so the bar and the log lines name the stage, phi now -> target, and an ETA
    status: object = attrs.field(default=None, repr=False)
    _stage: tuple = attrs.field(default=("", 0.0, 0.0), repr=False, alias="_stage")
    _bar: object = attrs.field(default=None, repr=False, alias="_bar")
    _last: float = attrs.field(default=0.0, alias="_last")

    def attach(self, sim):
        stream = self.stream or sys.stderr
        if hasattr(stream, "isatty") and stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=self.label, unit="step", file=stream, initial=sim.step)
        self._last = 0.0

    def _status(self, sim):
        """(text, fraction, ETA [s] or None) of the current stage."""
        if self.status is None:
            tot = f"/{self.total}" if self.total else ""
            return f"step {sim.step}{tot}", None, None
        text, frac = self.status(sim)
        now = time.monotonic()
        if text.split(":")[0] != self._stage[0].split(":")[0]:
            self._stage = (text, now, frac or 0.0)  # a new stage: restart the ETA clock
        _, t0, f0 = self._stage
        eta = None
        if frac is not None and frac > f0 and now > t0:
            eta = (now - t0) * (1.0 - frac) / (frac - f0)
        return text, frac, eta

    def observe(self, sim):
        text, frac, eta = self._status(sim)
        if self._bar is not None:
            if frac is not None:
                self._bar.total = 1000
                self._bar.n = int(1000 * min(max(frac, 0.0), 1.0))
            else:
                self._bar.n = sim.step
            self._bar.set_description_str(f"{self.label} {text}", refresh=False)
            self._bar.refresh()
            return
        now = time.monotonic()
        if now - self._last >= self.min_interval:
            self._last = now
            pct = "" if frac is None else f" ({100 * min(max(frac, 0.0), 1.0):.0f} %)"
            left = "" if eta is None else f", ETA {_hms(eta)}"
            print(f"[{self.label}] {text}{pct}{left}; step {sim.step}, contacts {int((sim.touching != 0).sum())}",
                  file=self.stream or sys.stderr, flush=True)

    def close(self, sim):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
