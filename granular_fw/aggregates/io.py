"""The H5MD file of one aggregate (length parsing in ``lengths.py``, re-exported here).

H5MD layout (H5MD 1.1, https://www.nongnu.org/h5md/h5md.html; lengths in nm because MDAnalysis' H5MD reader
accepts only Angstrom / nm / pm / fm)::

    /h5md                      attrs version = [1, 1]
    /h5md/author               attrs name
    /h5md/creator              attrs name = "granular_fw", version
    /particles/all/box         attrs dimension = 3, boundary = ["none", "none", "none"]
                               (periodic files: boundary "periodic" and box/edges/{value,step,time})
    /particles/all/position/value  (1, N, 3) float64, unit "nm"
    /particles/all/position/step   (1,) int64, unit ""
    /particles/all/position/time   (1,) float64, unit "ps" (as the simulation output's H5MDWriter)
    /particles/all/radius          (N,) float64, unit "nm" (time independent), each monomer's own radius
    /connectivity/contacts         (M, 2) int64, unit "", attrs particles_group = "/particles/all"
    /parameters                attrs radius_m (r0, or the median for unequal monomers), seed, n, method,
                               material, polydisperse (0/1)

Every dataset carries a ``unit`` attribute ("" for dimensionless).

The readers also take the simulation output of ``granular_fw.observe.h5md.H5MDWriter`` (``tensile.h5``):
many frames (``frame``, negative from the end), box edges per frame, time-dependent contacts
(/connectivity/contacts/{step, time, value[frame, M, 2]} padded with -1), and for files written before
/particles/all/radius existed, the radius from the parameters (config.radius, material.radius, derived.r0).
"""

from __future__ import annotations

import getpass
import math
import os
from pathlib import Path
from typing import Optional

import numpy as np

from ..atomic import atomic_path  # noqa: F401  (the package's one atomic writer; exports use it)
from .aggregate import Aggregate
from .contacts import geometric_contacts  # noqa: F401  (re-exported: its home before issue 26)
# re-exported: their home before issue 28 (lengths.py is below the Aggregate, which parses lengths too)
from .lengths import LENGTH_UNITS, _unit_exponent, parse_length, to_metres  # noqa: F401

__all__ = [
    "parse_length",
    "to_metres",
    "atomic_path",
    "write_h5md",
    "read_h5md",
    "read_h5md_frame",
    "read_h5md_box",
    "frame_index",
    "geometric_contacts",
    "LENGTH_UNITS",
]

def _creator_version() -> str:
    try:
        from importlib.metadata import version

        return version("granular-fw")
    except Exception:
        return "0+unknown"


def write_h5md(agg: Aggregate, path, author: Optional[str] = None, box_lengths=None) -> Path:
    """Write ``agg`` to an H5MD file at ``path`` (atomically). Lengths in nm.

    ``box_lengths`` (3,) in metres marks a periodic box (boundary "periodic", box/edges); default: isolated.
    """
    import h5py

    path = Path(path)
    nm = 1e9
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            h5 = f.create_group("h5md")
            h5.attrs["version"] = np.array([1, 1], dtype=np.int32)
            au = h5.create_group("author")
            if author is None:
                try:
                    author = getpass.getuser()
                except Exception:
                    author = "unknown"
            au.attrs["name"] = author
            cr = h5.create_group("creator")
            cr.attrs["name"] = "granular_fw"
            cr.attrs["version"] = _creator_version()

            part = f.create_group("particles/all")
            box = part.create_group("box")
            box.attrs["dimension"] = np.int32(3)
            if box_lengths is None:
                box.attrs["boundary"] = np.array(["none"] * 3, dtype=h5py.string_dtype())
            else:
                box.attrs["boundary"] = np.array(["periodic"] * 3, dtype=h5py.string_dtype())
                edges = box.create_group("edges")
                ev = edges.create_dataset("value", data=np.asarray(box_lengths, dtype=np.float64)[None, :] * nm)
                ev.attrs["unit"] = "nm"
                edges.create_dataset("step", data=np.zeros(1, dtype=np.int64)).attrs["unit"] = ""
                edges.create_dataset("time", data=np.zeros(1)).attrs["unit"] = "ps"
            posg = part.create_group("position")
            v = posg.create_dataset("value", data=agg.positions[None, :, :] * nm)
            v.attrs["unit"] = "nm"
            posg.create_dataset("step", data=np.zeros(1, dtype=np.int64)).attrs["unit"] = ""
            posg.create_dataset("time", data=np.zeros(1)).attrs["unit"] = "ps"
            r = part.create_dataset("radius", data=np.asarray(agg.monomer_radii, dtype=np.float64) * nm)
            r.attrs["unit"] = "nm"

            con = f.create_group("connectivity")
            c = con.create_dataset("contacts", data=np.asarray(agg.contacts, dtype=np.int64).reshape(-1, 2))
            c.attrs["unit"] = ""
            c.attrs["particles_group"] = "/particles/all"

            par = f.create_group("parameters")
            par.attrs["radius_m"] = float(agg.radius)
            par.attrs["seed"] = -1 if agg.seed is None else int(agg.seed)
            par.attrs["n"] = int(agg.n)
            par.attrs["method"] = agg.method
            par.attrs["material"] = agg.material or ""
            par.attrs["polydisperse"] = np.int8(agg.polydisperse)
    return path


def _unit_of(ds) -> str:
    unit = ds.attrs.get("unit", "m")
    return unit.decode() if isinstance(unit, bytes) else str(unit)


_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "ps": 1e-12, "fs": 1e-15, "": 1.0}


def _s(v, default=None):
    if v is None:
        return default
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    return v.decode() if isinstance(v, bytes) else str(v)


def _open(path):
    """Open an HDF5 file for reading; a missing, non-HDF5 or damaged file raises a ValueError naming it."""
    import h5py

    from ..preflight import InputError

    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise InputError(f"{os.fspath(path)!r}: no such file") from None
    except OSError as exc:
        msg = str(exc)
        what = "is truncated" if "truncated" in msg else "is not a readable HDF5 file"
        raise InputError(f"{os.fspath(path)!r} {what} ({msg})") from None


def frame_index(n_frames: int, frame: int, path="") -> int:
    """Index in [0, n_frames) of ``frame`` (negative counts from the end, -1 = last); ValueError otherwise."""
    from ..preflight import InputError

    try:
        k = int(frame)
    except (TypeError, ValueError):
        raise InputError(f"--frame must be an integer, got {frame!r}") from None
    if n_frames < 1:
        raise InputError(f"{os.fspath(path)!r} holds no frames")
    kk = k + n_frames if k < 0 else k
    if not 0 <= kk < n_frames:
        raise InputError(f"--frame {k} is out of range: {os.fspath(path)!r} has {n_frames} frame"
                         f"{'s' if n_frames != 1 else ''}; allowed {-n_frames} ... {n_frames - 1} (-1 = last)")
    return kk


_RADIUS_KEYS = ("config.radius", "material.radius", "derived.r0")


def _radius(f, par, path) -> float:
    from ..preflight import InputError

    if "radius_m" in par:
        return float(par["radius_m"])
    if "particles/all/radius" in f:
        rds = f["particles/all/radius"]
        values = np.asarray(rds[()], dtype=np.float64).ravel()
        if values.size:
            return float(to_metres(float(values[0]), _unit_of(rds)))
    for key in _RADIUS_KEYS:  # files written before /particles/all/radius existed
        if key in par:
            try:
                value = float(par[key])
            except (TypeError, ValueError):
                continue
            if math.isfinite(value) and value > 0:
                return value
    raise InputError(f"{os.fspath(path)!r}: no monomer radius (neither /particles/all/radius nor the parameters "
                     f"radius_m, {', '.join(_RADIUS_KEYS)})")


def _radii(f, n: int) -> Optional[np.ndarray]:
    """Per-particle radii [m] from /particles/all/radius when they differ, else None (equal monomers)."""
    if "particles/all/radius" not in f:
        return None
    rds = f["particles/all/radius"]
    values = to_metres(np.asarray(rds[()], dtype=np.float64).ravel(), _unit_of(rds))
    if values.shape != (n,) or np.all(values == values[0]):
        return None
    return values


def _time_seconds(ds, k) -> float:
    unit = _unit_of(ds) if "unit" in ds.attrs else "s"
    return float(ds[k]) * _TIME_UNITS.get(unit, 1.0)


def read_h5md_frame(path, frame: int = -1, contacts: str = "auto"):
    """One frame of an aggregate file (:func:`write_h5md`) or of simulation output (``H5MDWriter``).

    Returns ``(aggregate, info)``. ``info`` has ``frame`` (the index), ``n_frames``, ``step``, ``time_s``,
    ``box`` (edge lengths [m], inf = open axis; None for an isolated aggregate), ``stage`` (name or None),
    ``simulation`` (True for H5MDWriter output) and ``contacts`` ("stored", "geometric" or "none").

    Contacts: a static /connectivity/contacts, or the frame's row of the time-dependent one; without them
    ``contacts="auto"`` derives them geometrically for simulation output (centre distance <= 2 r0 +
    delta_c from the parameters, else 2 r0) and leaves them empty for other files; ``"none"`` never does.
    The radius comes from /parameters radius_m, /particles/all/radius, or (older simulation files)
    the parameters config.radius, material.radius or derived.r0. Unequal values in /particles/all/radius
    become ``aggregate.radii`` (and the geometric contacts then use r_i + r_j + delta_c, delta_c being the
    file's one derived.delta_c).
    """
    from ..preflight import InputError

    with _open(path) as f:
        if "particles/all/position/value" not in f:
            raise InputError(f"{os.fspath(path)!r} is not an aggregate or trajectory file: it has no "
                             "/particles/all/position (write one with 'granular-fw bcca' or a simulation)")
        posg = f["particles/all/position"]
        posv = posg["value"]
        if posv.ndim != 3 or posv.shape[2] != 3:
            raise InputError(f"{os.fspath(path)!r}: /particles/all/position/value has shape {posv.shape}, "
                             "expected (frames, N, 3)")
        n_frames = posv.shape[0]
        k = frame_index(n_frames, frame, path)
        pos = to_metres(np.asarray(posv[k], dtype=np.float64), _unit_of(posv))
        step = int(posg["step"][k]) if "step" in posg and len(posg["step"]) > k else k
        time_s = _time_seconds(posg["time"], k) if "time" in posg and len(posg["time"]) > k else float("nan")
        pg = f["parameters"] if "parameters" in f else None
        par = dict(pg.attrs) if pg is not None else {}
        simulation = "particles/all/velocity" in f and "method" not in par
        radius = _radius(f, par, path)
        radii = _radii(f, pos.shape[0])
        if radii is not None and "radius_m" not in par:
            radius = float(np.median(radii))  # the reference radius of unequal monomers
        box = _box(f, k, step)
        source = "none"
        cg = f.get("connectivity/contacts")
        con = np.empty((0, 2), np.int64)
        if cg is not None and not hasattr(cg, "keys"):  # a static dataset
            con, source = np.asarray(cg[()], dtype=np.int64).reshape(-1, 2), "stored"
        elif cg is not None and "value" in cg:
            cv = cg["value"]
            ck = k
            if "step" in cg:
                hit = np.nonzero(np.asarray(cg["step"][()]) == step)[0]
                ck = int(hit[0]) if len(hit) else None
            if ck is not None and ck < cv.shape[0]:
                rows = np.asarray(cv[ck], dtype=np.int64).reshape(-1, 2)
                con, source = rows[(rows >= 0).all(axis=1)], "stored"
        if source == "none" and contacts == "auto" and simulation:
            dc = par.get("derived.delta_c")
            reach = 2.0 * radius + float(dc) if dc is not None else None
            con, source = geometric_contacts(pos, radius, box, reach, radii), "geometric"
        stage = None
        if "observables/stage/value" in f:
            og = f["observables/stage"]
            names = [_s(n) for n in og.attrs.get("names", [])]
            if k < og["value"].shape[0]:
                idx = int(og["value"][k])
                stage = names[idx] if 0 <= idx < len(names) else None
        elif pg is not None and "stages" in pg:
            names = [_s(n) for n in pg["stages/name"][()]]
            starts = np.asarray(pg["stages/start_step"][()])
            idx = int(np.searchsorted(starts, step, side="right")) - 1
            stage = names[idx] if idx >= 0 else None

    seed = None
    for key in ("seed", "config.seed"):
        if key in par:
            try:
                seed = int(par[key])
            except (TypeError, ValueError):
                continue
            seed = seed if seed >= 0 else None
            break
    material = _s(par.get("material", par.get("config.material", par.get("material.name"))), "") or None
    method = _s(par.get("method"), "simulation" if simulation else "unknown")
    agg = Aggregate(positions=pos, radius=radius, contacts=con, seed=seed, method=method, material=material,
                    radii=radii)
    info = {"frame": k, "n_frames": n_frames, "step": step, "time_s": time_s, "box": box, "stage": stage,
            "simulation": simulation, "contacts": source}
    return agg, info


def read_h5md(path, frame: int = -1, contacts: str = "auto") -> Aggregate:
    """Read an aggregate written by :func:`write_h5md` (or any H5MD file with /particles/all/position,
    simulation output included): frame ``frame`` (default the last). See :func:`read_h5md_frame`.

    Positions are converted to metres from their ``unit`` attribute. Missing contacts give an empty list
    (simulation output: geometric contacts); missing /parameters give ``method="unknown"`` and the radius
    from /particles/all/radius.
    """
    return read_h5md_frame(path, frame, contacts)[0]


def _box(f, k: int, step: int) -> Optional[np.ndarray]:
    if "particles/all/box" not in f:
        return None
    box = f["particles/all/box"]
    boundary = [b.decode() if isinstance(b, bytes) else str(b) for b in box.attrs.get("boundary", [])]
    if "edges" not in box or not any(b == "periodic" for b in boundary):
        return None
    eg = box["edges"]
    if hasattr(eg, "keys"):  # time-dependent {step, time, value}
        ev = eg["value"]
        kk = min(k, ev.shape[0] - 1)
        if "step" in eg:
            hit = np.nonzero(np.asarray(eg["step"][()]) == step)[0]
            kk = int(hit[0]) if len(hit) else kk
        raw = ev[kk] if ev.ndim > 1 else ev[()]
    else:  # fixed edges dataset
        ev = eg
        raw = ev[()]
    edges = to_metres(np.asarray(raw, dtype=np.float64), _unit_of(ev))
    lengths = np.diag(edges) if edges.ndim == 2 else edges
    return np.where([b == "periodic" for b in boundary], lengths, np.inf)


def read_h5md_box(path, frame: int = -1) -> Optional[np.ndarray]:
    """Box edge lengths (3,) in metres of frame ``frame`` when /particles/all/box is periodic (open axes
    inf), else None."""
    with _open(path) as f:
        n = f["particles/all/position/value"].shape[0] if "particles/all/position/value" in f else 1
        k = frame_index(n, frame, path)
        posg = f.get("particles/all/position")
        step = int(posg["step"][k]) if posg is not None and "step" in posg and len(posg["step"]) > k else k
        return _box(f, k, step)
