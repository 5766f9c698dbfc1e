"""H5MD output (https://www.nongnu.org/h5md/) with h5py.

Layout::

    /h5md                       version [1, 1]; author, creator groups
    /particles/all/position     {step, time, value[frame, N, 3]}   unit nm (MDAnalysis reads nm, not m)
    /particles/all/velocity     {step, time, value}                unit nm ps-1
    /particles/all/angular_velocity {step, time, value}            unit ps-1
    /particles/all/box          attrs dimension, boundary; edges {step, time, value[frame, 3]} nm
    /observables/<name>         {step, time, value}                SI unit attribute (J, Pa, 1)
    /parameters                 resolved parameters as attributes (SI)

Every dataset carries a ``unit`` attribute (time in ps). Frames are buffered and the whole file is
rewritten atomically (temp file, fsync, rename) every ``flush_every`` frames and at close, so a killed
run leaves the previous complete file, never a corrupt one.
"""

from __future__ import annotations

import os
import tempfile
from typing import ClassVar

import attrs
import numpy as np

from .base import Observer
from .ledger import _every

NM = 1e9  # m -> nm
PS = 1e12  # s -> ps


def atomic_h5(path, write):
    """Call ``write(h5file)`` on a temp file next to ``path``, fsync it, then rename over ``path``."""
    import h5py

    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as h:
            write(h)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _series(group, name, steps, times, values, unit):
    g = group.create_group(name)
    s = g.create_dataset("step", data=np.asarray(steps, dtype=np.int64))
    s.attrs["unit"] = ""
    t = g.create_dataset("time", data=np.asarray(times, dtype=np.float64) * PS)
    t.attrs["unit"] = "ps"
    v = g.create_dataset("value", data=np.asarray(values), compression="gzip" if np.ndim(values) > 2 else None)
    v.attrs["unit"] = unit
    return g


def _attr(value):
    if isinstance(value, (str, int, float, bool, np.number)):
        return value
    if isinstance(value, (tuple, list)) and all(isinstance(x, (int, float)) for x in value):
        return np.asarray(value)
    return repr(value)


@attrs.define
class H5MDWriter(Observer):
    """Writes particles every ``every`` steps plus the ledger and stress observables."""

    name: ClassVar[str] = "h5md"
    path: str = attrs.field(converter=os.fspath)
    every: int = attrs.field(default=1000, validator=_every)
    energies: bool = True
    stress: bool = False
    flush_every: int = 20
    parameters: dict = attrs.field(factory=dict)
    frames: dict = attrs.field(factory=dict, repr=False)
    extra_observables: dict = attrs.field(factory=dict, repr=False)

    @property
    def channels(self):
        ch = set()
        if self.energies:
            ch.add("ledger")
        if self.stress:
            ch.add("virial")
        return frozenset(ch)

    def attach(self, sim):
        self._sim_params = _scene_parameters(sim)
        self._periodic = sim.periodic

    def observe(self, sim):
        fr = self.frames
        fr.setdefault("step", []).append(sim.step)
        fr.setdefault("time", []).append(sim.time)
        fr.setdefault("position", []).append(sim.x * NM)
        fr.setdefault("velocity", []).append(sim.v * (NM / PS))
        fr.setdefault("angular_velocity", []).append(sim.w / PS)
        edges = np.where(sim.box[3:6] > 0, sim.box[0:3], 0.0) * NM
        fr.setdefault("edges", []).append(edges)
        if self.energies:
            for k, v in sim.energies().items():
                fr.setdefault("energy/" + k, []).append(v)
        if self.stress:
            p = sim.pressure_tensor()
            fr.setdefault("pressure_tensor", []).append(p)
            fr.setdefault("tensile_stress", []).append(-p[0, 0])
            fr.setdefault("filling_factor", []).append(sim.filling_factor())
        if len(fr["step"]) % self.flush_every == 0:
            self.flush()

    def add_observable(self, name, step, time, value, unit):
        """Extra observable series (e.g. window-averaged stress from a protocol)."""
        rec = self.extra_observables.setdefault(name, {"step": [], "time": [], "value": [], "unit": unit})
        rec["step"].append(step)
        rec["time"].append(time)
        rec["value"].append(value)

    def flush(self):
        if not self.frames.get("step"):
            return
        fr = self.frames
        params = dict(getattr(self, "_sim_params", {}))
        params.update(self.parameters)
        periodic = getattr(self, "_periodic", (False, False, False))

        def write(h):
            g = h.create_group("h5md")
            g.attrs["version"] = np.array([1, 1])
            g.create_group("author").attrs["name"] = "granular_fw"
            c = g.create_group("creator")
            c.attrs["name"] = "granular_fw"
            from .. import __version__

            c.attrs["version"] = __version__
            part = h.create_group("particles/all")
            st, tm = fr["step"], fr["time"]
            _series(part, "position", st, tm, np.stack(fr["position"]), "nm")
            _series(part, "velocity", st, tm, np.stack(fr["velocity"]), "nm ps-1")
            _series(part, "angular_velocity", st, tm, np.stack(fr["angular_velocity"]), "ps-1")
            box = part.create_group("box")
            box.attrs["dimension"] = 3
            box.attrs["boundary"] = np.array(["periodic" if p else "none" for p in periodic], dtype="S8")
            _series(box, "edges", st, tm, np.stack(fr["edges"]), "nm")
            obs = h.create_group("observables")
            for key, vals in fr.items():
                if key.startswith("energy/"):
                    _series(obs.require_group("energy"), key[7:], st, tm, np.asarray(vals), "J")
            if "pressure_tensor" in fr:
                _series(obs, "pressure_tensor", st, tm, np.stack(fr["pressure_tensor"]), "Pa")
                _series(obs, "tensile_stress", st, tm, np.asarray(fr["tensile_stress"]), "Pa")
                _series(obs, "filling_factor", st, tm, np.asarray(fr["filling_factor"]), "")
            for key, rec in self.extra_observables.items():
                _series(obs, key, rec["step"], rec["time"], np.asarray(rec["value"]), rec["unit"])
            pg = h.create_group("parameters")
            for k, v in params.items():
                pg.attrs[k] = _attr(v)

        atomic_h5(self.path, write)

    def close(self, sim):
        self.flush()

    def state_dict(self):
        out = {}
        for k, v in self.frames.items():
            out["frame:" + k.replace("/", "|")] = np.asarray(v)
        return out

    def load_state_dict(self, state):
        self.frames = {k[6:].replace("|", "/"): list(np.asarray(v)) for k, v in state.items() if k.startswith("frame:")}


def _scene_parameters(sim):
    m = sim.model
    out = {"dt_s": sim.dt, "n_particles": sim.n, "model": type(m).__name__, "effects": ",".join(sorted(sim.effects)),
           "boundary": type(sim.boundary).__name__, "skin_m": sim.skin}
    if attrs.has(type(m)):
        for f in attrs.fields(type(m)):
            val = getattr(m, f.name)
            if attrs.has(type(val)):
                for g in attrs.fields(type(val)):
                    out[f"{f.name}.{g.name}"] = getattr(val, g.name)
            else:
                out[f.name] = val
    if hasattr(m, "constants"):
        for k, v in m.constants.as_dict().items():
            out["derived." + k] = v
    return out
