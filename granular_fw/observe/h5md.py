"""H5MD output (https://www.nongnu.org/h5md/) with h5py.

Layout::

    /h5md                       version [1, 1]; author, creator groups
    /particles/all/position     {step, time, value[frame, N, 3]}   unit nm (MDAnalysis reads nm, not m)
    /particles/all/velocity     {step, time, value}                unit nm ps-1
    /particles/all/angular_velocity {step, time, value}            unit ps-1
    /particles/all/box          attrs dimension, boundary; edges {step, time, value[frame, 3]} nm
    /particles/all/radius       [N] nm (time independent)
    /particles/all/species      [N] int32, attr names (time independent; 0 = the model's material)
    /connectivity/contacts      {step, time, value[frame, M_max, 2]} int32 touching pairs of each frame,
                                padded with -1 (attr fill_value); attr particles_group = /particles/all
    /observables/<name>         {step, time, value}                SI unit attribute (J, Pa, 1)
    /observables/stage          {step, time, value[frame]} int32: the stage each particle frame belongs
                                to (index into /parameters/stages/name; -1 before the first mark)
    /parameters                 resolved parameters as attributes (SI), granular_fw_version
    /parameters/stages          name[S], start_step[K] (unit ""), start_time[K] (ps), in step order;
                                also as attributes names / start_steps of the group
    /parameters/results         one scalar (or array) dataset per result, each with its unit

Every dataset carries a ``unit`` attribute (time in ps). Frames are buffered and the whole file is
rewritten atomically (temp file, fsync, rename) every ``flush_every`` frames and at close, so a killed
run leaves the previous complete file, never a corrupt one. Stage marks and results are part of
:meth:`H5MDWriter.state_dict`, so a resumed run keeps them.

Only series aligned with the particle frames (``stage``) are written under /observables by the writer
itself: MDAnalysis reads ``observables/<name>/value[frame]`` at each particle frame, so per-run tables
(stages, results) live under /parameters.
"""

from __future__ import annotations

import json
import os
from typing import ClassVar

import attrs
import numpy as np

from ..atomic import atomic_h5  # noqa: F401  (re-exported: writers import it from here)
from .base import Observer
from .ledger import _every

NM = 1e9  # m -> nm
PS = 1e12  # s -> ps


def _series(group, name, steps, times, values, unit):
    g = group.create_group(name)
    s = g.create_dataset("step", data=np.asarray(steps, dtype=np.int64))
    s.attrs["unit"] = ""
    t = g.create_dataset("time", data=np.asarray(times, dtype=np.float64) * PS)
    t.attrs["unit"] = "ps"
    v = g.create_dataset("value", data=np.asarray(values), compression="gzip" if np.ndim(values) > 2 else None)
    v.attrs["unit"] = unit
    return g


def _unit_for(key: str) -> str:
    """Unit of a result from its name's suffix (``_Pa``, ``_s``, ``_m``, ``_J``, ``_N``), else ``""``."""
    for suffix, unit in (("_Pa", "Pa"), ("_s", "s"), ("_m", "m"), ("_J", "J"), ("_N", "N"), ("_kg", "kg")):
        if key.endswith(suffix):
            return unit
    return ""


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def _write_results(group, results, units):
    for key, val in results.items():
        key = str(key).replace("/", "_")
        if val is None:
            continue
        if isinstance(val, dict):
            _write_results(group.create_group(key), val, units.get(key, {}) if isinstance(units.get(key), dict) else {})
            continue
        if isinstance(val, str):
            ds = group.create_dataset(key, data=np.bytes_(val.encode()))
        else:
            try:
                arr = np.asarray(val)
            except ValueError:  # ragged lists
                arr = np.asarray(repr(val))
            if arr.dtype.kind not in "biuf":
                ds = group.create_dataset(key, data=np.bytes_(repr(val).encode()))
            else:
                ds = group.create_dataset(key, data=arr)
        unit = units.get(key)
        ds.attrs["unit"] = unit if isinstance(unit, str) else _unit_for(key)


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
    #: (name, start step, start time [s]) of each stage, in step order (see :meth:`mark_stage`)
    stages: list = attrs.field(factory=list, repr=False)
    #: run results written to /parameters/results (see :meth:`set_results`)
    results: dict = attrs.field(factory=dict, repr=False)
    result_units: dict = attrs.field(factory=dict, repr=False)
    #: per-frame touching pairs under /connectivity/contacts
    contacts: bool = True

    @property
    def channels(self):
        ch = set()
        if self.energies:
            ch.add("ledger")
        if self.stress:
            ch.add("virial")
        return frozenset(ch)

    def attach(self, sim):
        from ..preflight import check_output_path

        check_output_path(self.path, what="H5MD output file")  # before the first step, not at the end
        self._sim_params = _scene_parameters(sim)
        self._periodic = sim.periodic
        # per-particle radii, where a scene has them (``radii``, issue 26's Simulation argument, or ``radius``)
        radius = getattr(sim, "radii", None)
        if radius is None:
            radius = getattr(sim, "radius", None)
        if radius is None or np.ndim(radius) == 0:
            radius = np.full(sim.n, float(sim.model.radius if radius is None else radius))
        self._radius = np.asarray(radius, dtype=np.float64) * NM
        species = getattr(sim, "species", None)
        self._species = np.zeros(sim.n, np.int32) if species is None else np.asarray(species, np.int32)
        mat = getattr(sim.model, "material", None)
        self._species_names = [str(getattr(mat, "name", None) or type(sim.model).__name__)]

    def mark_stage(self, name, step, time=None):
        """Record that stage ``name`` starts at ``step`` (time [s], default unknown = NaN).

        Marks are kept in step order; marking the same (name, step) again (a resumed run) is a no-op, and
        a mark at a step already marked by another name replaces it."""
        name, step = str(name), int(step)
        t = float("nan") if time is None else float(time)
        for k, (n0, s0, _) in enumerate(self.stages):
            if s0 == step:
                if n0 == name:
                    return
                self.stages[k] = (name, step, t)
                return
        self.stages.append((name, step, t))
        self.stages.sort(key=lambda r: r[1])

    def set_results(self, results: dict, units: dict | None = None):
        """Results of the run (P_max and the rest) for /parameters/results: numbers, strings, arrays or
        nested dicts. Units come from ``units`` or from the key's suffix (``_Pa`` -> Pa, ``_s`` -> s,
        ``_m`` -> m, ``_J`` -> J), else dimensionless. Written at the next :meth:`flush`."""
        self.results.update(_jsonable(results))
        if units:
            self.result_units.update(units)

    def stage_of_steps(self, steps):
        """Index into :attr:`stages` of the stage each step belongs to (-1 before the first mark)."""
        starts = np.array([s for _, s, _ in self.stages], dtype=np.int64)
        return (np.searchsorted(starts, np.asarray(steps, dtype=np.int64), side="right") - 1).astype(np.int32)

    def observe(self, sim):
        fr = self.frames
        fr.setdefault("step", []).append(sim.step)
        fr.setdefault("time", []).append(sim.time)
        fr.setdefault("position", []).append(sim.x * NM)
        fr.setdefault("velocity", []).append(sim.v * (NM / PS))
        fr.setdefault("angular_velocity", []).append(sim.w / PS)
        lengths = sim.boundary.edges(sim.box)
        edges = np.where(np.isfinite(lengths), lengths, 0.0) * NM
        fr.setdefault("edges", []).append(edges)
        if self.contacts:
            fr.setdefault("contacts", []).append(np.asarray(sim.contacts(), dtype=np.int32).reshape(-1, 2))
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
            # MDAnalysis's topology-free parser looks only at particles/trajectory: a hard link to the
            # same group lets `mda.Universe("tensile.h5md")` open the file with no other argument
            h["particles/trajectory"] = part
            st, tm = fr["step"], fr["time"]
            _series(part, "position", st, tm, np.stack(fr["position"]), "nm")
            _series(part, "velocity", st, tm, np.stack(fr["velocity"]), "nm ps-1")
            _series(part, "angular_velocity", st, tm, np.stack(fr["angular_velocity"]), "ps-1")
            box = part.create_group("box")
            box.attrs["dimension"] = 3
            box.attrs["boundary"] = np.array(["periodic" if p else "none" for p in periodic], dtype="S8")
            _series(box, "edges", st, tm, np.stack(fr["edges"]), "nm")
            radius = getattr(self, "_radius", None)
            if radius is not None and len(radius) == np.shape(fr["position"][0])[0]:
                r = part.create_dataset("radius", data=radius)
                r.attrs["unit"] = "nm"
                sp = part.create_dataset("species", data=self._species)
                sp.attrs["unit"] = ""
                sp.attrs["names"] = np.array(self._species_names, dtype="S")
            cl = fr.get("contacts")
            if cl is not None and len(cl) == len(st):
                m = max((len(c) for c in cl), default=0)
                val = np.full((len(cl), m, 2), -1, dtype=np.int32)
                for k, c in enumerate(cl):
                    val[k, : len(c)] = c
                cg = _series(h.require_group("connectivity"), "contacts", st, tm, val, "")
                cg.attrs["particles_group"] = part.ref
                cg.attrs["fill_value"] = np.int32(-1)
                cg["value"].attrs["particles_group"] = "/particles/all"
            obs = h.create_group("observables")
            if self.stages:
                sg = _series(obs, "stage", st, tm, self.stage_of_steps(st), "")
                sg.attrs["names"] = np.array([n for n, _, _ in self.stages], dtype="S")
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
            pg.attrs["granular_fw_version"] = __version__
            if self.stages:
                sg = pg.create_group("stages")
                names = np.array([n for n, _, _ in self.stages], dtype="S")
                starts = np.array([s for _, s, _ in self.stages], dtype=np.int64)
                sg.create_dataset("name", data=names).attrs["unit"] = ""
                sg.create_dataset("start_step", data=starts).attrs["unit"] = ""
                sg.create_dataset("start_time", data=np.array([t for _, _, t in self.stages]) * PS).attrs["unit"] = "ps"
                sg.attrs["names"] = names
                sg.attrs["start_steps"] = starts
            if self.results:
                _write_results(pg.create_group("results"), self.results, self.result_units)

        atomic_h5(self.path, write)

    def close(self, sim):
        self.flush()

    def state_dict(self):
        out = {}
        for k, v in self.frames.items():
            if k == "contacts":  # ragged: one (M_k, 2) array per frame
                out["frame:contacts"] = np.concatenate([np.zeros((0, 2), np.int32), *v]).astype(np.int32)
                out["frame:contacts_count"] = np.array([len(c) for c in v], dtype=np.int64)
                continue
            out["frame:" + k.replace("/", "|")] = np.asarray(v)
        meta = {"stages": [list(r) for r in self.stages], "results": self.results, "result_units": self.result_units}
        out["meta:json"] = np.bytes_(json.dumps(_jsonable(meta)).encode())
        return out

    def load_state_dict(self, state):
        state = dict(state)
        cat, counts = state.pop("frame:contacts", None), state.pop("frame:contacts_count", None)
        self.frames = {k[6:].replace("|", "/"): list(np.asarray(v)) for k, v in state.items() if k.startswith("frame:")}
        if cat is not None and counts is not None:
            cat = np.asarray(cat, dtype=np.int32).reshape(-1, 2)
            self.frames["contacts"] = list(np.split(cat, np.cumsum(np.asarray(counts))[:-1]))
        if "meta:json" in state:
            raw = state["meta:json"]
            raw = raw.tobytes() if isinstance(raw, np.ndarray) else raw
            meta = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
            self.stages = [(str(n), int(s), float("nan") if t is None else float(t)) for n, s, t in meta.get("stages", [])]
            self.results = meta.get("results", {})
            self.result_units = meta.get("result_units", {})


def _scene_parameters(sim):
    m = sim.model
    out = {"dt_s": sim.dt, "n_particles": sim.n, "model": type(m).__name__, "effects": ",".join(sorted(sim.effects)),
           "boundary": type(sim.boundary).__name__, "skin_m": sim.skin}
    out["radius_m"] = float(m.radius)
    if attrs.has(type(m)):
        for f in attrs.fields(type(m)):
            if f.name.startswith("_"):
                continue  # private caches (the derived constants follow as derived.*)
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
