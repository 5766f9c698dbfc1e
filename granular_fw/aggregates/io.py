"""Length parsing, atomic file writes and the H5MD file of one aggregate.

H5MD layout (H5MD 1.1, https://www.nongnu.org/h5md/h5md.html; lengths in nm because MDAnalysis' H5MD reader
accepts only Angstrom / nm / pm / fm)::

    /h5md                      attrs version = [1, 1]
    /h5md/author               attrs name
    /h5md/creator              attrs name = "granular_fw", version
    /particles/all/box         attrs dimension = 3, boundary = ["none", "none", "none"]
                               (periodic files: boundary "periodic" and box/edges/{value,step,time})
    /particles/all/position/value  (1, N, 3) float64, unit "nm"
    /particles/all/position/step   (1,) int64, unit ""
    /particles/all/position/time   (1,) float64, unit "s"
    /particles/all/radius          (N,) float64, unit "nm" (time independent)
    /connectivity/contacts         (M, 2) int64, unit "", attrs particles_group = "/particles/all"
    /parameters                attrs radius_m, seed, n, method, material

Every dataset carries a ``unit`` attribute ("" for dimensionless).
"""

from __future__ import annotations

import contextlib
import getpass
import math
import os
import re
import tempfile
from decimal import Decimal
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

from .bcca import Aggregate

__all__ = ["parse_length", "to_metres", "atomic_path", "write_h5md", "read_h5md", "read_h5md_box", "LENGTH_UNITS"]

#: decimal exponent of each unit in metres (1 unit = 10**exp m), for :func:`parse_length` and file reading
LENGTH_UNITS = {
    "m": 0,
    "cm": -2,
    "mm": -3,
    "um": -6,
    "\u00b5m": -6,  # micro sign
    "\u03bcm": -6,  # greek mu
    "micron": -6,
    "nm": -9,
    "a": -10,
    "\u00e5": -10,
    "angstrom": -10,
    "pm": -12,
    "fm": -15,
}

_NUMBER_UNIT = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\d\s.+-][^\s]*)?\s*$")


def _unit_exponent(unit: str) -> int:
    key = unit.strip()
    try:
        return LENGTH_UNITS[key] if key in LENGTH_UNITS else LENGTH_UNITS[key.lower()]
    except KeyError:
        raise ValueError(
            f"unknown length unit {unit!r}; use one of m, cm, mm, um (or \u00b5m), nm, A (angstrom), pm, fm"
        ) from None


def to_metres(values, unit: str):
    """Convert ``values`` given in ``unit`` ("" means metres) to metres, dividing by an exact power of ten."""
    exp = _unit_exponent(unit) if unit else 0
    return values / 10.0 ** (-exp) if exp < 0 else values * 10.0**exp


def parse_length(text) -> float:
    """Parse a length such as ``'0.1um'``, ``'100 nm'``, ``'1e-7'`` (bare numbers are metres) or ``'0.1µm'``.

    Returns metres as a float. Raises ``ValueError`` naming the text for anything else (including nan/inf).
    """
    if isinstance(text, (int, float, np.integer, np.floating)) and not isinstance(text, bool):
        value = float(text)
    else:
        if not isinstance(text, str):
            raise ValueError(f"cannot parse a length from {text!r}")
        m = _NUMBER_UNIT.match(text)
        if m is None:
            raise ValueError(f"cannot parse a length from {text!r}; expected e.g. '0.1um', '100nm' or '1e-7' (metres)")
        # exact decimal scaling, one rounding: '100nm' gives exactly the double nearest 1e-7
        value = float(Decimal(m.group(1)).scaleb(_unit_exponent(m.group(2)) if m.group(2) else 0))
    if not math.isfinite(value):
        raise ValueError(f"length must be finite, got {text!r}")
    return value


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path in the target's directory; on success ``os.replace`` it onto ``path``.

    Readers never see a half-written file, and a crash leaves the old file (if any) intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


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
                edges.create_dataset("time", data=np.zeros(1)).attrs["unit"] = "s"
            posg = part.create_group("position")
            v = posg.create_dataset("value", data=agg.positions[None, :, :] * nm)
            v.attrs["unit"] = "nm"
            posg.create_dataset("step", data=np.zeros(1, dtype=np.int64)).attrs["unit"] = ""
            posg.create_dataset("time", data=np.zeros(1)).attrs["unit"] = "s"
            r = part.create_dataset("radius", data=np.full(agg.n, agg.radius * nm))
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
    return path


def _unit_of(ds) -> str:
    unit = ds.attrs.get("unit", "m")
    return unit.decode() if isinstance(unit, bytes) else str(unit)


def read_h5md(path, frame: int = -1) -> Aggregate:
    """Read an aggregate written by :func:`write_h5md` (or any H5MD file with /particles/all/position).

    Positions are converted to metres from their ``unit`` attribute. Missing contacts give an empty list;
    missing /parameters give ``method="unknown"`` and the radius from /particles/all/radius.
    """
    import h5py

    with h5py.File(path, "r") as f:
        posv = f["particles/all/position/value"]
        pos = to_metres(np.asarray(posv[frame], dtype=np.float64), _unit_of(posv))
        par = dict(f["parameters"].attrs) if "parameters" in f else {}
        if "radius_m" in par:
            radius = float(par["radius_m"])
        else:
            rds = f["particles/all/radius"]
            radius = float(to_metres(float(np.asarray(rds).ravel()[0]), _unit_of(rds)))
        contacts = np.asarray(f["connectivity/contacts"]) if "connectivity/contacts" in f else np.empty((0, 2))

    def _s(v, default=None):
        if v is None:
            return default
        return v.decode() if isinstance(v, bytes) else str(v)

    seed = int(par["seed"]) if "seed" in par and int(par["seed"]) >= 0 else None
    material = _s(par.get("material"), "") or None
    return Aggregate(
        positions=pos,
        radius=radius,
        contacts=contacts,
        seed=seed,
        method=_s(par.get("method"), "unknown"),
        material=material,
    )


def read_h5md_box(path, frame: int = -1) -> Optional[np.ndarray]:
    """Box edge lengths (3,) in metres when /particles/all/box is periodic, else None."""
    import h5py

    with h5py.File(path, "r") as f:
        box = f["particles/all/box"]
        boundary = [b.decode() if isinstance(b, bytes) else str(b) for b in box.attrs.get("boundary", [])]
        if "edges" not in box or not any(b == "periodic" for b in boundary):
            return None
        ev = box["edges/value"]
        edges = to_metres(np.asarray(ev[frame] if ev.ndim > 1 else ev, dtype=np.float64), _unit_of(ev))
    lengths = np.diag(edges) if edges.ndim == 2 else edges
    return np.where([b == "periodic" for b in boundary], lengths, np.inf)
