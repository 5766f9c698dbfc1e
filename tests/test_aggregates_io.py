"""H5MD file, exports (read back by independent readers), pictures and the CLI of the aggregates package."""

import argparse
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from granular_fw.aggregates import (
    export,
    generate_bcca,
    generate_bpca,
    parse_length,
    read_h5md,
    read_h5md_box,
    write_extxyz,
    write_h5md,
    write_lammps_dump,
    write_vtp,
)
from granular_fw.aggregates.cli import register

R0 = 1e-7


@pytest.fixture(scope="module")
def agg():
    return generate_bcca(256, R0, seed=7, material="ice")


# ------------------------------------------------------------------------------------------------------------
# parse_length
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text,metres",
    [
        ("0.1um", 1e-7),
        ("100nm", 1e-7),
        ("100 nm", 1e-7),
        ("1e-7", 1e-7),
        ("0.1\u00b5m", 1e-7),  # micro sign
        ("0.1\u03bcm", 1e-7),  # greek mu
        ("1000A", 1e-7),
        ("6e-5cm", 6e-7),
        ("2mm", 2e-3),
        (2.5e-7, 2.5e-7),
    ],
)
def test_parse_length(text, metres):
    assert parse_length(text) == metres  # exact: decimal scaling with one rounding


@pytest.mark.parametrize("text", ["abc", "1 parsec", "", "nan", "1e999", "0.1 u m", None])
def test_parse_length_errors(text):
    with pytest.raises(ValueError, match="length|unit"):
        parse_length(text)


# ------------------------------------------------------------------------------------------------------------
# H5MD
# ------------------------------------------------------------------------------------------------------------


def test_h5md_round_trip_and_layout(agg, tmp_path):
    path = write_h5md(agg, tmp_path / "agg.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agg.h5"]  # the temporary file was renamed away
    back = read_h5md(path)
    np.testing.assert_allclose(back.positions, agg.positions, rtol=0, atol=1e-15 * np.abs(agg.positions).max())
    assert np.array_equal(back.contacts, agg.contacts)
    assert (back.radius, back.seed, back.method, back.material, back.n) == (R0, 7, "bcca", "ice", 256)
    assert back.hierarchical
    d = np.linalg.norm(back.positions[back.contacts[:, 0]] - back.positions[back.contacts[:, 1]], axis=1)
    assert np.max(np.abs(d / (2 * R0) - 1)) < 1e-12
    with h5py.File(path) as f:
        assert f["h5md"].attrs["version"].tolist() == [1, 1]
        assert "name" in f["h5md/author"].attrs and f["h5md/creator"].attrs["name"] == "granular_fw"
        box = f["particles/all/box"]
        assert box.attrs["dimension"] == 3 and [str(b) for b in box.attrs["boundary"].astype(str)] == ["none"] * 3
        pos = f["particles/all/position"]
        assert pos["value"].shape == (1, 256, 3) and pos["value"].attrs["unit"] == "nm"
        assert pos["step"].shape == (1,) and pos["time"].shape == (1,)
        assert f["particles/all/radius"].attrs["unit"] == "nm"
        np.testing.assert_allclose(f["particles/all/radius"][...], 100.0)
        assert f["connectivity/contacts"].shape == (255, 2)
        par = f["parameters"].attrs
        assert (par["radius_m"], par["seed"], par["n"], par["method"], par["material"]) == (R0, 7, 256, "bcca", "ice")
        units = []
        f.visititems(lambda name, obj: units.append((name, "unit" in obj.attrs)) if isinstance(obj, h5py.Dataset) else None)
        assert units and all(has for _, has in units), units


def test_h5md_read_by_mdanalysis(agg, tmp_path):
    """Independent reader: MDAnalysis' H5MD reader converts our nm to its Angstrom."""
    H5MDReader = pytest.importorskip("MDAnalysis.coordinates.H5MD").H5MDReader
    path = write_h5md(agg, tmp_path / "agg.h5")
    reader = H5MDReader(str(path))
    ts = reader[0]
    assert reader.n_atoms == agg.n and ts.dimensions is None
    np.testing.assert_allclose(ts.positions, agg.positions * 1e10, rtol=1e-6, atol=1e-2)
    reader.close()


def test_h5md_periodic_box(agg, tmp_path):
    box = np.array([3e-6, 4e-6, 5e-6])
    path = write_h5md(agg, tmp_path / "p.h5", box_lengths=box)
    np.testing.assert_allclose(read_h5md_box(path), box, rtol=1e-15)
    assert read_h5md_box(write_h5md(agg, tmp_path / "o.h5")) is None


def test_atomic_write_keeps_old_file_on_error(agg, tmp_path):
    path = write_h5md(agg, tmp_path / "agg.h5")
    before = path.read_bytes()
    with pytest.raises(ValueError):
        write_extxyz(agg, tmp_path / "agg.h5", unit="parsec")  # fails before anything is written
    with pytest.raises(ValueError):
        export(agg, tmp_path / "agg.h5", fmt="extxyz", unit="furlong")
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["agg.h5"]


# ------------------------------------------------------------------------------------------------------------
# Exports, each read back by a reader that is not ours (ase, xml.etree) or a small independent parser
# ------------------------------------------------------------------------------------------------------------


def test_extxyz_read_by_ase(agg, tmp_path):
    ase_io = pytest.importorskip("ase.io")
    path = write_extxyz(agg, tmp_path / "agg.xyz")
    atoms = ase_io.read(str(path))
    assert len(atoms) == agg.n and set(atoms.get_chemical_symbols()) == {"X"}
    np.testing.assert_allclose(atoms.positions * 1e-10, agg.positions, rtol=1e-14, atol=1e-22)
    np.testing.assert_allclose(atoms.arrays["radius"], 1000.0)  # 0.1 um in Angstrom
    assert atoms.arrays["id"].tolist() == list(range(1, agg.n + 1))
    assert atoms.info["length_unit"] == "Angstrom" and atoms.info["method"] == "bcca"
    assert not atoms.pbc.any()


def _parse_lammps_dump(text):
    lines = text.splitlines()
    out, i = {}, 0
    while i < len(lines):
        item = lines[i]
        if item == "ITEM: TIMESTEP":
            out["timestep"] = int(lines[i + 1])
            i += 2
        elif item == "ITEM: NUMBER OF ATOMS":
            out["n"] = int(lines[i + 1])
            i += 2
        elif item.startswith("ITEM: BOX BOUNDS"):
            out["flags"] = item.split()[3:]
            out["bounds"] = np.array([[float(v) for v in lines[i + k].split()] for k in (1, 2, 3)])
            i += 4
        elif item.startswith("ITEM: ATOMS"):
            out["columns"] = item.split()[2:]
            out["atoms"] = np.array([[float(v) for v in ln.split()] for ln in lines[i + 1 : i + 1 + out["n"]]])
            i += 1 + out["n"]
        else:
            raise AssertionError(f"unexpected line {item!r}")
    return out


def test_lammps_dump_parsed(agg, tmp_path):
    path = write_lammps_dump(agg, tmp_path / "agg.dump", timestep=5)
    d = _parse_lammps_dump(path.read_text())
    assert d["timestep"] == 5 and d["n"] == agg.n and d["flags"] == ["ff", "ff", "ff"]
    assert d["columns"] == ["id", "type", "x", "y", "z", "radius"]
    atoms = d["atoms"]
    assert atoms[:, 0].tolist() == list(range(1, agg.n + 1)) and set(atoms[:, 1]) == {1.0}
    np.testing.assert_allclose(atoms[:, 2:5] * 1e-9, agg.positions, rtol=1e-14, atol=1e-22)
    np.testing.assert_allclose(atoms[:, 5], 100.0)
    lo, hi = d["bounds"][:, 0], d["bounds"][:, 1]
    assert np.all(atoms[:, 2:5] - 100.0 >= lo - 1e-9) and np.all(atoms[:, 2:5] + 100.0 <= hi + 1e-9)


def test_vtp_parsed_by_xml(agg, tmp_path):
    path = write_vtp(agg, tmp_path / "agg.vtp")
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.attrib["type"] == "PolyData"
    piece = root.find("PolyData/Piece")
    assert int(piece.attrib["NumberOfPoints"]) == agg.n and int(piece.attrib["NumberOfLines"]) == agg.n - 1

    def arr(xpath, name):
        node = [e for e in piece.findall(xpath) if e.attrib.get("Name") == name][0]
        return np.array(node.text.split(), dtype=float)

    pts = arr("Points/DataArray", "Points").reshape(-1, 3)
    np.testing.assert_allclose(pts * 1e-9, agg.positions, rtol=1e-14, atol=1e-22)
    np.testing.assert_allclose(arr("PointData/DataArray", "radius"), 100.0)
    conn = arr("Lines/DataArray", "connectivity").astype(int).reshape(-1, 2)
    assert np.array_equal(conn, agg.contacts)
    assert arr("Lines/DataArray", "offsets").astype(int).tolist() == list(range(2, 2 * agg.n - 1, 2))
    assert arr("Verts/DataArray", "offsets").astype(int).tolist() == list(range(1, agg.n + 1))


def test_export_dispatch_by_suffix(agg, tmp_path):
    for name in ("a.xyz", "a.extxyz", "a.dump", "a.lammpstrj", "a.vtp", "a.vtkhdf"):
        assert export(agg, tmp_path / name).exists()
    with pytest.raises(ValueError, match="format"):
        export(agg, tmp_path / "a.csv")


# ------------------------------------------------------------------------------------------------------------
# Pictures
# ------------------------------------------------------------------------------------------------------------


def test_render_and_plots(agg, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    from granular_fw.aggregates import fractal_fit, neighbour_counts
    from granular_fw.aggregates.render import plot_fractal_fit, plot_neighbour_counts, render_aggregate

    fig = render_aggregate(agg, tmp_path / "agg.png", size_px=300)
    plt.close(fig)
    img = mpimg.imread(tmp_path / "agg.png")
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.05  # not blank
    r = np.geomspace(1, 30, 12)
    plt.close(plot_neighbour_counts(r, neighbour_counts(agg.positions / R0, r), tmp_path / "nr.png"))
    aggs = [generate_bcca(256, R0, seed=s) for s in range(5)]
    plt.close(plot_fractal_fit(fractal_fit(aggs, 16), tmp_path / "fit.png", full=fractal_fit(aggs, 2)))
    assert (tmp_path / "nr.png").stat().st_size > 1000 and (tmp_path / "fit.png").stat().st_size > 1000


# ------------------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------------------


def _run(argv):
    parser = argparse.ArgumentParser(prog="granular-fw")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_bcca_analyze_render_export(tmp_path, capsys):
    h5 = tmp_path / "agg.h5"
    assert _run(["bcca", "--n", "512", "--seed", "3", "--radius", "0.1um", "--material", "ice", "--out", str(h5)]) == 0
    agg = read_h5md(h5)
    assert agg.n == 512 and agg.seed == 3 and agg.radius == 1e-7 and agg.material == "ice"
    assert np.array_equal(agg.contacts, generate_bcca(512, 1e-7, seed=3).contacts)
    capsys.readouterr()

    assert _run(["analyze", str(h5)]) == 0
    out = capsys.readouterr().out
    for key in ("R_g =", "D =", "k0 =", "coordination: mean", "N(r < r_in): slope"):
        assert key in out, out
    assert (tmp_path / "agg_neighbours.png").exists()
    assert _run(["analyze", str(h5), "--plot", str(tmp_path / "n.png")]) == 0 and (tmp_path / "n.png").exists()

    assert _run(["render", str(h5), "-o", str(tmp_path / "agg.png"), "--size", "300"]) == 0
    assert (tmp_path / "agg.png").stat().st_size > 1000
    assert _run(["export", str(h5), "-o", str(tmp_path / "agg.xyz")]) == 0
    assert _run(["export", str(h5), "-o", str(tmp_path / "agg.txt"), "--format", "dump"]) == 0
    assert (tmp_path / "agg.txt").read_text().startswith("ITEM: TIMESTEP")


def test_cli_bpca_and_errors(tmp_path, capsys):
    h5 = tmp_path / "b.h5"
    assert _run(["bpca", "--n", "300", "--seed", "1", "--out", str(h5)]) == 0
    assert read_h5md(h5).method == "bpca"
    assert _run(["analyze", str(h5)]) == 0
    assert "mass-radius" in capsys.readouterr().out
    assert _run(["bcca", "--n", "1000", "--out", str(tmp_path / "x.h5")]) == 2
    assert "n must be a power of two" in capsys.readouterr().err
    assert _run(["bcca", "--n", "64", "--radius=-1um", "--out", str(tmp_path / "x.h5")]) == 2
    assert "radius" in capsys.readouterr().err
    assert _run(["bcca", "--n", "64", "--radius", "1 parsec", "--out", str(tmp_path / "x.h5")]) == 2
    assert not (tmp_path / "x.h5").exists()
    assert _run(["analyze", str(tmp_path / "missing.h5")]) == 2


def test_bpca_h5md_not_hierarchical(tmp_path):
    a = generate_bpca(64, R0, seed=2)
    assert not read_h5md(write_h5md(a, tmp_path / "b.h5")).hierarchical


# ------------------------------------------------------------------------------------------------------------
# VTKHDF, partially periodic boxes, frames (issue 13)
# ------------------------------------------------------------------------------------------------------------


def test_vtkhdf_layout(agg, tmp_path):
    from granular_fw.aggregates.export import write_vtkhdf

    path = export(agg, tmp_path / "agg.vtkhdf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agg.vtkhdf"]
    with h5py.File(path) as f:
        root = f["VTKHDF"]
        assert root.attrs["Type"] == b"PolyData" and root["NumberOfPoints"][()].tolist() == [agg.n]
        np.testing.assert_allclose(root["Points"][()] * 1e-9, agg.positions, rtol=1e-14, atol=1e-22)
        conn = root["Lines/Connectivity"][()].reshape(-1, 2)
        assert np.array_equal(conn, agg.contacts) and root["Lines/Offsets"][()].tolist() == list(range(0, 2 * agg.n - 1, 2))
        np.testing.assert_allclose(root["PointData/radius"][()], 100.0)
        assert root["FieldData/box_lengths"][()].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="unknown length unit"):
        write_vtkhdf(agg, tmp_path / "b.vtkhdf", unit="parsec")
    assert not (tmp_path / "b.vtkhdf").exists()


def test_export_partially_periodic_box_and_crossing_contacts(tmp_path):
    from granular_fw.aggregates import Aggregate

    box = np.array([1e-6, np.inf, 1e-6])
    # a contact pair straddling the x face: its segment is not the minimum image
    x = np.array([[0.49e-6, 0.0, 0.0], [-0.49e-6, 0.0, 0.0], [0.0, 2e-7, 0.0]])
    a = Aggregate(positions=x, radius=1e-8, contacts=[[0, 1], [0, 2]], method="test")
    d = _parse_lammps_dump(export(a, tmp_path / "a.dump", box_lengths=box, timestep=7).read_text())
    assert d["flags"] == ["pp", "ff", "pp"] and d["timestep"] == 7
    np.testing.assert_allclose(d["bounds"][0], [-500.0, 500.0])
    np.testing.assert_allclose(d["bounds"][1], [-10.0, 210.0])
    head = (tmp_path / "a.xyz")
    export(a, head, box_lengths=box)
    assert 'pbc="T F T"' in head.read_text().splitlines()[1]
    with h5py.File(export(a, tmp_path / "a.vtkhdf", box_lengths=box)) as f:
        assert f["VTKHDF/Lines/Connectivity"][()].tolist() == [0, 2]  # the straddling contact left out
        np.testing.assert_allclose(f["VTKHDF/FieldData/box_lengths"][()], [1000.0, 0.0, 1000.0])
    with pytest.raises(ValueError, match="box_lengths"):
        export(a, tmp_path / "b.xyz", box_lengths=[1e-6, -1.0, 1e-6])


def test_frame_selection_single_frame_file(agg, tmp_path):
    from granular_fw.aggregates.io import read_h5md_frame

    path = write_h5md(agg, tmp_path / "agg.h5")
    a0, info = read_h5md_frame(path, 0)
    assert info["n_frames"] == 1 and info["contacts"] == "stored" and not info["simulation"]
    assert np.array_equal(a0.positions, read_h5md(path, -1).positions)
    with pytest.raises(ValueError, match=r"--frame 1 is out of range: .* has 1 frame; allowed -1 \.\.\. 0"):
        read_h5md(path, 1)
    assert _run(["export", str(path), "-o", str(tmp_path / "a.vtkhdf")]) == 0
    assert _run(["export", str(path), "-o", str(tmp_path / "b.xyz"), "--frame", "3"]) == 2
