"""Progress: tqdm on a terminal, throttled log lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import ClassVar

import attrs

from .base import Observer
from .ledger import _every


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
    _bar: object = attrs.field(default=None, repr=False, alias="_bar")
    _last: float = attrs.field(default=0.0, alias="_last")

    def attach(self, sim):
        stream = self.stream or sys.stderr
        if hasattr(stream, "isatty") and stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=self.label, unit="step", file=stream, initial=sim.step)
        self._last = 0.0

    def observe(self, sim):
        if self._bar is not None:
            self._bar.n = sim.step
            self._bar.refresh()
            return
        now = time.monotonic()
        if now - self._last >= self.min_interval:
            self._last = now
            tot = f"/{self.total}" if self.total else ""
            print(f"[{self.label}] step {sim.step}{tot}  t = {sim.time:.4e} s  contacts = {int((sim.touching != 0).sum())}",
                  file=self.stream or sys.stderr, flush=True)

    def close(self, sim):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
