"""Writers for viewers: extended XYZ (OVITO, ASE), LAMMPS text dump (OVITO, LAMMPS tools), VTK XML PolyData
``.vtp`` and VTKHDF PolyData ``.vtkhdf`` (ParaView: monomers as vertices with a ``radius`` point array,
contacts as lines).

``box_lengths`` (3,) in metres marks a periodic box centred on the origin (as the simulation wraps
positions into [-L/2, L/2)); an axis with ``inf`` is open and gets the bounding box padded by the largest
radius. Every format carries each monomer's own radius (``Aggregate.monomer_radii``). In VTP
and VTKHDF a contact whose minimum image crosses a periodic face is left out of the lines (it would
otherwise be drawn across the whole box).

Lengths are written in a chosen unit; defaults follow each format's habit:

=========  ==============  ==========================================================================
format     default unit    why
=========  ==============  ==========================================================================
extxyz     Angstrom        ASE reads extended XYZ positions as Angstrom
dump       nm              LAMMPS dumps carry no unit; nm keeps 0.1 um monomers at readable numbers
vtp        nm              as dump
vtkhdf     nm              as dump
=========  ==============  ==========================================================================

All writers are atomic (temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import io as _io
from pathlib import Path
from typing import Optional

import numpy as np

from .bcca import Aggregate
from .io import LENGTH_UNITS, atomic_path

__all__ = ["write_extxyz", "write_lammps_dump", "write_vtp", "write_vtkhdf", "export", "FORMATS", "format_from_suffix"]

FORMATS = ("extxyz", "dump", "vtp", "vtkhdf")
_SUFFIX = {".xyz": "extxyz", ".extxyz": "extxyz", ".dump": "dump", ".lammpstrj": "dump", ".vtp": "vtp",
           ".vtkhdf": "vtkhdf"}
_DEFAULT_UNIT = {"extxyz": "Angstrom", "dump": "nm", "vtp": "nm", "vtkhdf": "nm"}


def _per_metre(unit: str) -> float:
    key = unit if unit in LENGTH_UNITS else unit.lower()
    if key not in LENGTH_UNITS:
        raise ValueError(f"unknown length unit {unit!r}")
    return 10.0 ** (-LENGTH_UNITS[key])


def _periodic(box_lengths) -> np.ndarray:
    if box_lengths is None:
        return np.zeros(3, bool)
    box = np.asarray(box_lengths, dtype=np.float64)
    if box.shape != (3,) or np.any(np.isnan(box)) or np.any(box <= 0):
        raise ValueError(f"box_lengths must be three lengths > 0 [m] (inf = open axis), got {box_lengths!r}")
    return np.isfinite(box)


def _bounds(x: np.ndarray, r: float, box_lengths) -> np.ndarray:
    """(3, 2) box bounds: per periodic axis the box centred on the origin, per open axis the bounding box
    padded by r."""
    per = _periodic(box_lengths)
    out = np.stack([x.min(axis=0) - r, x.max(axis=0) + r], axis=1)
    if per.any():
        box = np.asarray(box_lengths, dtype=np.float64)
        out[per] = np.stack([-box[per] / 2, box[per] / 2], axis=1)
    return out


def _drawable_contacts(agg: Aggregate, box_lengths) -> np.ndarray:
    """Contacts whose segment x_i -> x_j is their minimum image (those crossing a periodic face dropped)."""
    c = np.asarray(agg.contacts, dtype=np.int64).reshape(-1, 2)
    per = _periodic(box_lengths)
    if not per.any() or len(c) == 0:
        return c
    box = np.asarray(box_lengths, dtype=np.float64)
    d = agg.positions[c[:, 1]] - agg.positions[c[:, 0]]
    keep = np.all(np.abs(d[:, per]) <= 0.5 * box[per], axis=1)
    return c[keep]


def _write_text(path, text: str) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def write_extxyz(
    agg: Aggregate, path, unit: str = "Angstrom", species: str = "X", box_lengths=None, comment: str = "",
    timestep: Optional[int] = None, time: Optional[float] = None,
) -> Path:
    """Extended XYZ: ``Properties=species:S:1:pos:R:3:radius:R:1:id:I:1``, a Lattice of the bounding
    (or periodic) box, ``pbc``, and the unit and metadata as extra key=value pairs.

    ``species`` must be a chemical symbol for ASE; "X" is ASE's dummy element.
    """
    s = _per_metre(unit)
    x = agg.positions * s
    rad = agg.monomer_radii
    lo_hi = _bounds(agg.positions, float(rad.max()), box_lengths) * s
    lat = np.diag(lo_hi[:, 1] - lo_hi[:, 0])
    pbc = " ".join("T" if p else "F" for p in _periodic(box_lengths))
    lattice = " ".join(f"{v:.17g}" for v in lat.ravel())
    origin = " ".join(f"{v:.17g}" for v in lo_hi[:, 0])
    header = (
        f'Lattice="{lattice}" Origin="{origin}" Properties=species:S:1:pos:R:3:radius:R:1:id:I:1 pbc="{pbc}" '
        f'length_unit={unit} method={agg.method} n={agg.n} seed={-1 if agg.seed is None else agg.seed} '
        f'radius_m={agg.radius:.17g} material="{agg.material or "none"}"'
    )
    if timestep is not None:
        header += f" timestep={int(timestep)}"
    if time is not None and np.isfinite(time):
        header += f" time_s={float(time):.17g}"
    if comment:
        header += f' comment="{comment}"'
    buf = _io.StringIO()
    buf.write(f"{agg.n}\n{header}\n")
    table = np.empty(agg.n, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("r", "f8"), ("i", "i8")])
    table["x"], table["y"], table["z"] = x[:, 0], x[:, 1], x[:, 2]
    table["r"] = rad * s
    table["i"] = np.arange(1, agg.n + 1)
    np.savetxt(buf, table, fmt=f"{species} %.17g %.17g %.17g %.17g %d")
    return _write_text(path, buf.getvalue())


def write_lammps_dump(agg: Aggregate, path, unit: str = "nm", timestep: int = 0, box_lengths=None) -> Path:
    """LAMMPS text dump, one frame: ``ITEM: ATOMS id type x y z radius`` (ids from 1, type 1).

    Bounds are the bounding box padded by the largest radius with ``ff`` (open) flags, or the periodic box with ``pp``.
    OVITO maps the ``radius`` column to particle radius.
    """
    s = _per_metre(unit)
    rad = agg.monomer_radii
    lo_hi = _bounds(agg.positions, float(rad.max()), box_lengths) * s
    flags = " ".join("pp" if p else "ff" for p in _periodic(box_lengths))
    buf = _io.StringIO()
    buf.write(f"ITEM: TIMESTEP\n{int(timestep)}\nITEM: NUMBER OF ATOMS\n{agg.n}\n")
    buf.write(f"ITEM: BOX BOUNDS {flags}\n")
    for lo, hi in lo_hi:
        buf.write(f"{lo:.17g} {hi:.17g}\n")
    buf.write("ITEM: ATOMS id type x y z radius\n")
    table = np.empty(agg.n, dtype=[("i", "i8"), ("t", "i8"), ("x", "f8"), ("y", "f8"), ("z", "f8"), ("r", "f8")])
    table["i"] = np.arange(1, agg.n + 1)
    table["t"] = 1
    x = agg.positions * s
    table["x"], table["y"], table["z"] = x[:, 0], x[:, 1], x[:, 2]
    table["r"] = rad * s
    np.savetxt(buf, table, fmt="%d %d %.17g %.17g %.17g %.17g")
    return _write_text(path, buf.getvalue())


def _vtk_array(values: np.ndarray, name: Optional[str], vtk_type: str, ncomp: int = 1, fmt: str = "%.17g") -> str:
    attrs_ = f'type="{vtk_type}"' + (f' Name="{name}"' if name else "")
    if ncomp > 1:
        attrs_ += f' NumberOfComponents="{ncomp}"'
    buf = _io.StringIO()
    np.savetxt(buf, np.asarray(values).reshape(-1, ncomp) if ncomp > 1 else np.asarray(values).reshape(-1, 1), fmt=fmt)
    return f'<DataArray {attrs_} format="ascii">\n{buf.getvalue()}</DataArray>\n'


def write_vtp(agg: Aggregate, path, unit: str = "nm", box_lengths=None) -> Path:
    """VTK XML PolyData (ascii): points = monomer centres, one vertex per monomer, one line per contact;
    point arrays ``radius`` (Float64) and ``id`` (Int64); cell data ``kind`` (0 vertex, 1 contact).
    In ParaView use a Glyph filter (sphere, scale by ``radius``, factor 1) or Point Gaussian."""
    s = _per_metre(unit)
    n = agg.n
    c = _drawable_contacts(agg, box_lengths)
    m = len(c)
    parts = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n',
        "<PolyData>\n",
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="{m}" NumberOfStrips="0" NumberOfPolys="0">\n',
        '<PointData Scalars="radius">\n',
        _vtk_array(agg.monomer_radii * s, "radius", "Float64"),
        _vtk_array(np.arange(n), "id", "Int64", fmt="%d"),
        "</PointData>\n",
        "<CellData>\n",
        _vtk_array(np.concatenate([np.zeros(n, np.int64), np.ones(m, np.int64)]), "kind", "Int64", fmt="%d"),
        "</CellData>\n",
        "<Points>\n",
        _vtk_array(agg.positions * s, "Points", "Float64", ncomp=3),
        "</Points>\n",
        "<Verts>\n",
        _vtk_array(np.arange(n), "connectivity", "Int64", fmt="%d"),
        _vtk_array(np.arange(1, n + 1), "offsets", "Int64", fmt="%d"),
        "</Verts>\n",
        "<Lines>\n",
        _vtk_array(c.ravel(), "connectivity", "Int64", fmt="%d"),
        _vtk_array(2 * np.arange(1, m + 1), "offsets", "Int64", fmt="%d"),
        "</Lines>\n",
        "</Piece>\n</PolyData>\n</VTKFile>\n",
    ]
    return _write_text(path, "".join(parts))


def write_vtkhdf(agg: Aggregate, path, unit: str = "nm", box_lengths=None, timestep: int = 0,
                 time: Optional[float] = None) -> Path:
    """VTKHDF PolyData (https://docs.vtk.org/en/latest/vtk_file_formats/vtkhdf_file_format/), read by
    ParaView >= 5.12 / VTK >= 9.3: group /VTKHDF with attributes Version = [2, 0] and Type = "PolyData"
    (fixed-length ASCII), NumberOfPoints, Points (N, 3); Vertices (one per monomer), Lines (one per
    drawable contact), Polygons and Strips (empty), each with NumberOfCells, NumberOfConnectivityIds,
    Offsets and Connectivity; PointData ``radius`` and ``id``; CellData ``kind`` (0 vertex, 1 contact);
    FieldData ``box_lengths`` (periodic edges in ``unit``, 0 = open axis), ``timestep`` and ``time``.
    Written atomically."""
    import h5py

    s = _per_metre(unit)
    n = agg.n
    c = _drawable_contacts(agg, box_lengths)
    m = len(c)
    per = _periodic(box_lengths)
    box = np.where(per, np.asarray(box_lengths if box_lengths is not None else np.zeros(3), dtype=np.float64), 0.0)
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            root = f.create_group("VTKHDF")
            root.attrs["Version"] = np.array([2, 0], dtype=np.int64)
            kind = b"PolyData"
            root.attrs.create("Type", kind, dtype=h5py.string_dtype("ascii", len(kind)))
            root.create_dataset("NumberOfPoints", data=np.array([n], dtype=np.int64))
            pts = root.create_dataset("Points", data=np.asarray(agg.positions * s, dtype=np.float64))
            pts.attrs["unit"] = unit
            cells = {
                "Vertices": (np.arange(n, dtype=np.int64), np.arange(n + 1, dtype=np.int64)),
                "Lines": (c.ravel(), 2 * np.arange(m + 1, dtype=np.int64)),
                "Polygons": (np.zeros(0, np.int64), np.zeros(1, np.int64)),
                "Strips": (np.zeros(0, np.int64), np.zeros(1, np.int64)),
            }
            for name, (conn, offsets) in cells.items():
                g = root.create_group(name)
                g.create_dataset("NumberOfCells", data=np.array([len(offsets) - 1], dtype=np.int64))
                g.create_dataset("NumberOfConnectivityIds", data=np.array([len(conn)], dtype=np.int64))
                g.create_dataset("Offsets", data=offsets.astype(np.int64))
                g.create_dataset("Connectivity", data=conn.astype(np.int64))
            pd = root.create_group("PointData")
            pd.create_dataset("radius", data=agg.monomer_radii * s).attrs["unit"] = unit
            pd.create_dataset("id", data=np.arange(n, dtype=np.int64)).attrs["unit"] = ""
            cd = root.create_group("CellData")
            cd.create_dataset("kind", data=np.concatenate([np.zeros(n, np.int64), np.ones(m, np.int64)])).attrs["unit"] = ""
            fd = root.create_group("FieldData")
            fd.create_dataset("box_lengths", data=box * s).attrs["unit"] = unit
            fd.create_dataset("timestep", data=np.array([int(timestep)], dtype=np.int64)).attrs["unit"] = ""
            fd.create_dataset("time", data=np.array([np.nan if time is None else float(time)])).attrs["unit"] = "s"
    return path


def format_from_suffix(path) -> str:
    """Export format implied by a file name (.xyz/.extxyz, .dump/.lammpstrj, .vtp, .vtkhdf)."""
    suffix = Path(path).suffix.lower()
    try:
        return _SUFFIX[suffix]
    except KeyError:
        raise ValueError(f"cannot tell the export format from {str(path)!r}; use one of {sorted(_SUFFIX)}") from None


def export(agg: Aggregate, path, fmt: Optional[str] = None, unit: Optional[str] = None, box_lengths=None,
           timestep: int = 0, time: Optional[float] = None) -> Path:
    """Write ``agg`` in ``fmt`` (extxyz, dump, vtp or vtkhdf; default from the suffix), length ``unit``
    (default per format), in the periodic box ``box_lengths`` [m] (inf = open axis; None = isolated)."""
    fmt = format_from_suffix(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {FORMATS}, got {fmt!r}")
    unit = _DEFAULT_UNIT[fmt] if unit is None else unit
    _per_metre(unit)  # refuse a bad unit before anything is written
    _periodic(box_lengths)
    if fmt == "extxyz":
        return write_extxyz(agg, path, unit=unit, box_lengths=box_lengths, timestep=timestep, time=time)
    if fmt == "dump":
        return write_lammps_dump(agg, path, unit=unit, timestep=timestep, box_lengths=box_lengths)
    if fmt == "vtp":
        return write_vtp(agg, path, unit=unit, box_lengths=box_lengths)
    return write_vtkhdf(agg, path, unit=unit, box_lengths=box_lengths, timestep=timestep, time=time)
