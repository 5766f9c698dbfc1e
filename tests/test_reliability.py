"""Bad input and faults (issue 13): each refusal names the file or parameter and exits 2 without a
traceback; simulation output opens in export/analyze and in real readers (OVITO, VTK, MDAnalysis).

The table in docs/reliability.md lists each case with the test here that checks it.
"""

import os
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import granular_fw as gf
from cli_harness import cli, refused
from granular_fw import preflight
from granular_fw.aggregates.io import read_h5md, read_h5md_frame
from granular_fw.cli import main
from granular_fw.observe.h5md import H5MDWriter
from granular_fw.preflight import InputError
from conftest import random_tree

MODEL = gf.JKRDominikTielens(material="ice")
R0 = MODEL.radius
N = 12
L = 40 * R0


_cli = cli
_refused = refused


@pytest.fixture(scope="module")
def sim_output(tmp_path_factory):
    """H5MDWriter output of a small periodic scene: 4 frames, two stages, results (tensile.h5-like)."""
    d = tmp_path_factory.mktemp("simout")
    path = d / "run.h5"
    x, bonds = random_tree(N, 3, R0, gap=MODEL.constants.delta0)
    rng = np.random.default_rng(2)
    w = H5MDWriter(path, every=100, energies=False)
    sim = gf.Simulation(x, rng.normal(scale=0.3, size=x.shape), model=MODEL, contacts=bonds, observers=[w],
                        boundary=gf.Periodic((L, L, L)))
    w.mark_stage("compress", 0, 0.0)
    sim.run(200)
    w.mark_stage("stretch", sim.step, sim.time)
    sim.run(100)
    w.set_results({"tensile_strength_Pa": 1.5e4, "phi_at_peak": 0.31, "steps": sim.step, "label": "demo"})
    sim.close()
    with h5py.File(path) as h:
        frames = h["particles/all/position/value"][()] * 1e-9
    return {"path": path, "sim": sim, "frames": frames, "contacts": sim.contacts(), "writer": w}


# ------------------------------------------------------------------------------------------------------------
# output paths
# ------------------------------------------------------------------------------------------------------------


def test_check_output_path(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(InputError, match=r"--out .*afile.* is a file, not a folder"):
        preflight.check_output_path(afile / "x.h5")
    with pytest.raises(InputError, match="is a folder; give a file name"):
        preflight.check_output_path(tmp_path)
    with pytest.raises(InputError, match="--json"):
        preflight.check_output_path(afile / "deeper" / "x.json", what="--json")
    before = sorted(tmp_path.rglob("*"))
    assert preflight.check_output_path(tmp_path / "new" / "sub" / "x.h5") == tmp_path / "new" / "sub" / "x.h5"
    assert sorted(tmp_path.rglob("*")) == before  # the folders made for the probe are gone again
    preflight.check_output_path(tmp_path / "ok.h5")
    assert sorted(tmp_path.rglob("*")) == before  # no probe file left
    with pytest.raises(InputError, match="required"):
        preflight.check_output_path("")
    with pytest.raises(InputError, match="MiB free"):
        preflight.check_output_path(tmp_path / "big.h5", min_free_bytes=1 << 62)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_check_output_path_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(InputError, match="cannot create a file"):
            preflight.check_output_path(ro / "x.h5")
    finally:
        ro.chmod(0o755)


def test_cli_generate_unwritable_out_refused_before_generating(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    code, _, err = _cli(["bcca", "--n", "16", "--out", tmp_path / "afile" / "x.h5"], capsys)
    _refused(code, err, "--out", "is a file, not a folder")
    assert time.perf_counter() - t0 < 5
    code, _, err = _cli(["bpca", "--n", "16", "--out", tmp_path], capsys)
    _refused(code, err, "is a folder")


def test_cli_subprocess_no_traceback(tmp_path):
    """The installed entry point (python -m granular_fw.cli): exit 2, one line, no traceback."""
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "granular_fw.cli", "bcca", "--n", "16", "--out", "afile/x.h5"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "is a file, not a folder" in r.stderr, r.stderr
    assert time.perf_counter() - t0 < 60
    r = subprocess.run([sys.executable, "-m", "granular_fw.cli", "analyze", "missing.h5"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "no such file" in r.stderr, r.stderr


def test_h5md_writer_refuses_unwritable_path_before_the_first_step(tmp_path):
    (tmp_path / "afile").write_text("x")
    x, bonds = random_tree(4, 1, R0, gap=MODEL.constants.delta0)
    w = H5MDWriter(tmp_path / "afile" / "x.h5", every=10)
    sim = gf.Simulation(x, model=MODEL, contacts=bonds, observers=[w])
    with pytest.raises(InputError, match="H5MD output file .* is a file, not a folder"):
        sim.run(10)
    assert sim.step == 0


def test_cli_tensile_unwritable_out(tmp_path, capsys):
    """`granular-fw tensile --out afile/x.h5` exits 2 before anything is built (protocol/cli.py checks
    every output path first)."""
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    code, _, err = _cli(["tensile", "--n", "16", "--out", tmp_path / "afile" / "x.h5"], capsys)
    _refused(code, err, "afile", "is a file, not a folder")
    assert time.perf_counter() - t0 < 5
    assert not list((tmp_path).glob("*.ckpt"))


# ------------------------------------------------------------------------------------------------------------
# TOML
# ------------------------------------------------------------------------------------------------------------


def test_load_toml_names_file_and_line(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text('n = 64\nphi_init = 0.1\nmaterial = "ice"\ntargets = [0.1, 0.2\n')
    with pytest.raises(InputError) as e:
        preflight.load_toml(p)
    msg = str(e.value)
    assert f"{p}:4:" in msg and "Unclosed array" in msg and "end of the file" in msg, msg
    p.write_text('n = 64\nphi_init = = 0.1\n')
    with pytest.raises(InputError, match=rf"{p}:2:\d+: invalid TOML: Invalid value") as e:
        preflight.load_toml(p)
    assert "2 | phi_init = = 0.1" in str(e.value)
    p.write_bytes(b'n = 64\nmaterial = "\xff"\n')
    with pytest.raises(InputError, match=rf"{p}:2: not UTF-8"):
        preflight.load_toml(p)
    with pytest.raises(InputError, match="no such file"):
        preflight.load_toml(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="is a folder"):
        preflight.load_toml(tmp_path)
    p.write_text('n = 64\n[extra]\nx = 1\n')
    assert preflight.load_toml(p) == {"n": 64, "extra": {"x": 1}}


def test_cli_tensile_malformed_toml(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("n = 16\nphi_init = [0.1\n")
    code, _, err = _cli(["tensile", "--config", p, "--out", tmp_path / "x.h5"], capsys)
    _refused(code, err, f"{p}:2:", "Unclosed array", only=False)  # the error, then the offending line


# ------------------------------------------------------------------------------------------------------------
# HDF5 inputs: missing, not HDF5, truncated, wrong kind, checksum
# ------------------------------------------------------------------------------------------------------------


def _state_file(path):
    with h5py.File(path, "w") as h:
        h.attrs["version"] = 1
        for k in ("x", "v", "w", "box", "counters"):
            h.create_dataset(k, data=np.arange(3000.0).reshape(1000, 3))
        preflight.write_checksum(h)
    return path


def test_check_h5_file_refusals(tmp_path):
    good = _state_file(tmp_path / "state.h5")
    meta = preflight.check_h5_file(good, "--initial-state", kind="state")
    assert meta["attrs"]["version"] == 1 and meta["datasets"]["x"] == ((1000, 3), "<f8") and meta["checksum"]

    with pytest.raises(InputError, match="--initial-state .*missing.h5.*: no such file"):
        preflight.check_h5_file(tmp_path / "missing.h5", "--initial-state")
    (tmp_path / "empty.h5").write_bytes(b"")
    with pytest.raises(InputError, match="is empty"):
        preflight.check_h5_file(tmp_path / "empty.h5", "--initial-state")
    (tmp_path / "corrupt.h5").write_text("this is not HDF5\n")
    with pytest.raises(InputError, match="corrupt.h5.* is not an HDF5 file"):
        preflight.check_h5_file(tmp_path / "corrupt.h5", "--initial-state")
    raw = good.read_bytes()
    for frac in (0.9, 0.5, 0.05):
        (tmp_path / "trunc.h5").write_bytes(raw[: int(len(raw) * frac)])
        with pytest.raises(InputError, match="trunc.h5.* is truncated"):
            preflight.check_h5_file(tmp_path / "trunc.h5", "--initial-state")
    (tmp_path / "head.h5").write_bytes(raw[:6])
    with pytest.raises(InputError, match="head.h5"):
        preflight.check_h5_file(tmp_path / "head.h5", "--initial-state")
    with h5py.File(tmp_path / "other.h5", "w") as h:
        h.create_dataset("something", data=[1])
    with pytest.raises(InputError, match="is not a state file: it lacks x, v, w, box, counters, attribute version"):
        preflight.check_h5_file(tmp_path / "other.h5", "--initial-state", kind="state")
    with pytest.raises(ValueError, match="kind must be one of"):
        preflight.check_h5_file(good, "x", kind="nonsense")


def test_checksum_detects_changed_data(tmp_path):
    path = _state_file(tmp_path / "state.h5")
    with h5py.File(path, "r") as h:
        assert preflight.verify_checksum(h)
        digest = preflight.content_checksum(h)  # datasets and attributes (issue 29)
        assert digest == h.attrs["sha256"] and len(digest) == 64
        assert h.attrs["sha256_scope"] == "datasets+attributes"
        assert preflight.content_checksum(h, ["x"]) != digest
    with h5py.File(path, "r+") as h:
        h["v"][500, 1] += 1e-12  # one changed value, file structure intact
    with pytest.raises(InputError, match="checksum mismatch"):
        preflight.check_h5_file(path, "--initial-state", kind="state")
    with h5py.File(path, "r") as h:
        with pytest.raises(InputError, match="checksum mismatch"):
            preflight.verify_checksum(h)
    # a checksum over named datasets only is verified over the same names
    with h5py.File(path, "r+") as h:
        preflight.write_checksum(h, ["x", "box"])
        h["v"][0, 0] = -1.0
    assert preflight.check_h5_file(path, "s", kind="state")["checksum"]
    with h5py.File(path, "r+") as h:
        del h["box"]
    with pytest.raises(InputError, match="'box'.*checksum covers"):
        preflight.check_h5_file(path, "s")
    # files without a checksum (older ones) pass
    with h5py.File(tmp_path / "old.h5", "w") as h:
        h.create_dataset("x", data=[1.0])
    with h5py.File(tmp_path / "old.h5") as h:
        assert preflight.verify_checksum(h) is False
    assert preflight.file_checksum(tmp_path / "old.h5") == preflight.file_checksum(tmp_path / "old.h5")


def test_cli_export_analyze_bad_inputs(tmp_path, capsys, sim_output):
    (tmp_path / "corrupt.h5").write_text("not hdf5")
    raw = sim_output["path"].read_bytes()
    (tmp_path / "trunc.h5").write_bytes(raw[: len(raw) // 2])
    with h5py.File(tmp_path / "other.h5", "w") as h:
        h.create_dataset("x", data=[1.0])
    for cmd in (["analyze"], ["export", "-o", tmp_path / "o.xyz"], ["render", "-o", tmp_path / "o.png"]):
        code, _, err = _cli([cmd[0], tmp_path / "corrupt.h5", *cmd[1:]], capsys)
        _refused(code, err, "corrupt.h5", "is not an HDF5 file")
        code, _, err = _cli([cmd[0], tmp_path / "trunc.h5", *cmd[1:]], capsys)
        _refused(code, err, "trunc.h5", "is truncated")
        code, _, err = _cli([cmd[0], tmp_path / "missing.h5", *cmd[1:]], capsys)
        _refused(code, err, "missing.h5", "no such file")
        code, _, err = _cli([cmd[0], tmp_path / "other.h5", *cmd[1:]], capsys)
        _refused(code, err, "other.h5", "particles/all/position")
    (tmp_path / "afile").write_text("x")
    code, _, err = _cli(["export", sim_output["path"], "-o", tmp_path / "afile" / "o.xyz"], capsys)
    _refused(code, err, "-o/--out", "is a file, not a folder")
    code, _, err = _cli(["export", sim_output["path"], "-o", tmp_path / "o.csv"], capsys)
    _refused(code, err, "cannot tell the export format")
    code, _, err = _cli(["analyze", sim_output["path"], "--plot", tmp_path / "afile" / "n.png"], capsys)
    _refused(code, err, "--plot")


# ------------------------------------------------------------------------------------------------------------
# simulation output: export and analyze, frames
# ------------------------------------------------------------------------------------------------------------


def test_read_simulation_output_frames(sim_output):
    path, frames = sim_output["path"], sim_output["frames"]
    agg, info = read_h5md_frame(path)
    assert agg.n == N and agg.radius == R0 and agg.method == "simulation" and agg.material == "ice"
    np.testing.assert_allclose(agg.positions, frames[-1], rtol=1e-14)
    assert (info["frame"], info["n_frames"], info["step"], info["stage"]) == (3, 4, 300, "stretch")
    np.testing.assert_allclose(info["box"], L, rtol=1e-14)
    assert info["contacts"] == "stored"
    got = {tuple(sorted(c)) for c in agg.contacts.tolist()}
    assert got == {tuple(sorted(c)) for c in sim_output["contacts"].tolist()}
    for k, step, stage in ((0, 0, "compress"), (1, 100, "compress"), (2, 200, "stretch"), (-4, 0, "compress"),
                           (-2, 200, "stretch")):
        agg, info = read_h5md_frame(path, frame=k)
        np.testing.assert_allclose(agg.positions, frames[k], rtol=1e-14)
        assert (info["step"], info["stage"]) == (step, stage)
    for bad in (4, -5, 100):
        with pytest.raises(InputError, match=rf"--frame {bad} is out of range: .* has 4 frames; allowed -4 \.\.\. 3"):
            read_h5md(path, frame=bad)


def test_read_older_simulation_output_without_radius(tmp_path, sim_output):
    """Files written before /particles/all/radius and /connectivity existed: radius from the parameters,
    contacts from the geometry."""
    old = tmp_path / "old.h5"
    old.write_bytes(sim_output["path"].read_bytes())
    with h5py.File(old, "r+") as h:
        del h["particles/all/radius"], h["particles/all/species"], h["connectivity"]
        del h["parameters"].attrs["radius_m"]
        h["parameters"].attrs["config.radius"] = R0
    agg, info = read_h5md_frame(old)
    assert agg.radius == R0 and info["contacts"] == "geometric"
    got = {tuple(sorted(c)) for c in agg.contacts.tolist()}
    want = {tuple(sorted(c)) for c in sim_output["contacts"].tolist()}
    assert got == want  # touching pairs are exactly those within 2 r0 + delta_c here
    with h5py.File(old, "r+") as h:
        del h["parameters"].attrs["config.radius"], h["parameters"].attrs["material.radius"]
        del h["parameters"].attrs["derived.r0"]
    with pytest.raises(InputError, match="no monomer radius"):
        read_h5md(old)


def _parse_dump(text):
    lines = text.splitlines()
    n = int(lines[3])
    flags = lines[4].split()[3:]
    bounds = np.array([[float(v) for v in lines[5 + k].split()] for k in range(3)])
    cols = lines[8].split()[2:]
    atoms = np.array([[float(v) for v in ln.split()] for ln in lines[9 : 9 + n]])
    return int(lines[1]), n, flags, bounds, cols, atoms


def test_cli_export_simulation_output(tmp_path, capsys, sim_output):
    path, frames = sim_output["path"], sim_output["frames"]
    # extended XYZ (read by ASE), default last frame
    code, out, err = _cli(["export", path, "-o", tmp_path / "t.xyz"], capsys)
    assert code == 0 and "frame 3 of 4" in out and "stage stretch" in out, err
    ase_io = pytest.importorskip("ase.io")
    atoms = ase_io.read(str(tmp_path / "t.xyz"))
    assert len(atoms) == N and atoms.pbc.all()
    np.testing.assert_allclose(atoms.cell.lengths(), L * 1e10, rtol=1e-12)
    np.testing.assert_allclose(atoms.arrays["radius"], R0 * 1e10)
    np.testing.assert_allclose(atoms.positions * 1e-10, frames[-1], rtol=1e-12, atol=1e-20)
    assert atoms.info["timestep"] == 300
    # LAMMPS dump of frame 1
    code, out, err = _cli(["export", path, "-o", tmp_path / "t.dump", "--frame", "1"], capsys)
    assert code == 0, err
    step, n, flags, bounds, cols, a = _parse_dump((tmp_path / "t.dump").read_text())
    assert (step, n, flags, cols) == (100, N, ["pp", "pp", "pp"], ["id", "type", "x", "y", "z", "radius"])
    np.testing.assert_allclose(bounds, [[-L * 5e8, L * 5e8]] * 3, rtol=1e-12)
    np.testing.assert_allclose(a[:, 2:5] * 1e-9, frames[1], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(a[:, 5], R0 * 1e9)
    # VTP of frame 0
    code, _, err = _cli(["export", path, "-o", tmp_path / "t.vtp", "--frame", "0"], capsys)
    assert code == 0 and (tmp_path / "t.vtp").read_text().count(f'NumberOfPoints="{N}"') == 1, err
    # out-of-range frame: named, exit 2, nothing written
    code, _, err = _cli(["export", path, "-o", tmp_path / "u.xyz", "--frame", "4"], capsys)
    _refused(code, err, "--frame 4 is out of range", "4 frames")
    assert not (tmp_path / "u.xyz").exists()


def test_vtkhdf_export_read_back(tmp_path, capsys, sim_output):
    path, frames = sim_output["path"], sim_output["frames"]
    code, _, err = _cli(["export", path, "-o", tmp_path / "t.vtkhdf", "--frame", "-2"], capsys)
    assert code == 0, err
    n_contacts = len(read_h5md(path, frame=-2).contacts)
    with h5py.File(tmp_path / "t.vtkhdf") as f:
        root = f["VTKHDF"]
        assert root.attrs["Type"] == b"PolyData" and list(root.attrs["Version"]) == [2, 0]
        assert root.attrs["Type"].dtype.kind == "S"  # fixed-length ASCII, as the spec's examples
        assert root["NumberOfPoints"][()].tolist() == [N] and root["Points"].shape == (N, 3)
        np.testing.assert_allclose(root["Points"][()] * 1e-9, frames[-2], rtol=1e-14)
        np.testing.assert_allclose(root["PointData/radius"][()], R0 * 1e9)
        assert root["Vertices/NumberOfCells"][()].tolist() == [N]
        assert root["Vertices/Offsets"][()].tolist() == list(range(N + 1))
        m = int(root["Lines/NumberOfCells"][0])
        assert m <= n_contacts and root["Lines/Connectivity"].shape == (2 * m,)
        assert root["CellData/kind"].shape == (N + m,)
        for g in ("Polygons", "Strips"):
            assert root[f"{g}/NumberOfCells"][()].tolist() == [0] and root[f"{g}/Offsets"][()].tolist() == [0]
        np.testing.assert_allclose(root["FieldData/box_lengths"][()], L * 1e9, rtol=1e-14)
        assert root["FieldData/timestep"][()].tolist() == [200]


def test_vtkhdf_read_by_vtk(tmp_path, capsys, sim_output):
    """Independent reader: VTK's own vtkHDFReader (the reader ParaView uses for .vtkhdf)."""
    pytest.importorskip("vtkmodules.vtkIOHDF")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOHDF import vtkHDFReader
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    path, frames = sim_output["path"], sim_output["frames"]
    assert _cli(["export", path, "-o", tmp_path / "t.vtkhdf"], capsys)[0] == 0
    assert _cli(["export", path, "-o", tmp_path / "t.vtp"], capsys)[0] == 0
    m = len(read_h5md(path).contacts)
    for reader, name in ((vtkHDFReader(), "t.vtkhdf"), (vtkXMLPolyDataReader(), "t.vtp")):
        reader.SetFileName(str(tmp_path / name))
        reader.Update()
        pd = reader.GetOutput()
        assert pd.GetNumberOfPoints() == N and pd.GetNumberOfVerts() == N and pd.GetNumberOfLines() <= m
        np.testing.assert_allclose(vtk_to_numpy(pd.GetPoints().GetData()) * 1e-9, frames[-1], rtol=1e-12)
        np.testing.assert_allclose(vtk_to_numpy(pd.GetPointData().GetArray("radius")), R0 * 1e9)


def test_cli_analyze_simulation_output(tmp_path, capsys, sim_output):
    code, out, err = _cli(["analyze", sim_output["path"], "--frame", "0", "--plot", tmp_path / "n.png"], capsys)
    assert code == 0, err
    assert "frame 0 of 4 (step 0" in out and "stage compress" in out and "filling factor phi" in out
    phi = N * 4 / 3 * np.pi * R0**3 / L**3
    assert f"{phi:.5g}" in out
    assert f"{len(read_h5md(sim_output['path'], frame=0).contacts)} contacts" in out
    assert (tmp_path / "n.png").exists()
    code, _, err = _cli(["analyze", sim_output["path"], "--frame", "-9", "--plot", tmp_path / "n.png"], capsys)
    _refused(code, err, "--frame -9 is out of range")


# ------------------------------------------------------------------------------------------------------------
# real readers
# ------------------------------------------------------------------------------------------------------------


def test_ovito_reads_exported_simulation_output(tmp_path, capsys, sim_output):
    """OVITO's own Python module (pip install ovito) reads exported frames: count, radius, cell."""
    pytest.importorskip("ovito")
    from ovito.io import import_file

    path, frames = sim_output["path"], sim_output["frames"]
    assert _cli(["export", path, "-o", tmp_path / "t.xyz", "--frame", "2"], capsys)[0] == 0
    assert _cli(["export", path, "-o", tmp_path / "t.dump", "--frame", "2"], capsys)[0] == 0
    for name, per_m in (("t.xyz", 1e10), ("t.dump", 1e9)):
        data = import_file(str(tmp_path / name)).compute()
        assert data.particles.count == N, name
        np.testing.assert_allclose(np.asarray(data.particles["Radius"]), R0 * per_m, rtol=1e-12)
        cell = np.asarray(data.cell[...])
        np.testing.assert_allclose(np.diag(cell[:, :3]), L * per_m, rtol=1e-12)
        np.testing.assert_allclose(cell[:, 3], -0.5 * L * per_m, rtol=1e-12)
        assert tuple(data.cell.pbc) == (True, True, True)
        pos = np.asarray(data.particles.positions)
        order = np.argsort(np.asarray(data.particles["Particle Identifier"]))
        np.testing.assert_allclose(pos[order] / per_m, frames[2], rtol=1e-9, atol=1e-18)


def test_mdanalysis_reads_writer_output(tmp_path, sim_output):
    """MDAnalysis reads H5MDWriter output (radius, species, stages, results, time-dependent contacts
    included) -- with a .h5md suffix without format='H5MD'."""
    mda = pytest.importorskip("MDAnalysis")
    h5md = tmp_path / "run.h5md"
    h5md.write_bytes(sim_output["path"].read_bytes())
    u = mda.Universe.empty(N, trajectory=False)
    u.load_new(str(h5md))  # format from the suffix
    assert len(u.trajectory) == 4
    u.trajectory[2]
    np.testing.assert_allclose(u.atoms.positions, sim_output["frames"][2] * 1e10, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(u.dimensions[:3], L * 1e10, rtol=1e-6)
    assert int(u.trajectory.ts.data["stage"]) == 1 and int(u.trajectory.ts.data["step"]) == 200


# ------------------------------------------------------------------------------------------------------------
# main(): no traceback
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "exc,code,needle",
    [
        (FileNotFoundError(2, "No such file or directory", "x.h5"), 2, "error: x.h5: No such file or directory"),
        (PermissionError(13, "Permission denied", "/root/x"), 2, "error: /root/x: Permission denied"),
        (OSError("Unable to synchronously open file (truncated file)"), 2, "error: Unable to"),
        (KeyError("radius"), 2, "error: missing entry radius"),
        (InputError("--out 'a/x.h5': 'a' is a file"), 2, "error: --out 'a/x.h5'"),
        (FloatingPointError("non-finite state at step 5"), 2, "error: non-finite state"),
        (KeyboardInterrupt(), 130, "interrupted"),
        (RuntimeError("boom"), 1, "internal error: RuntimeError: boom"),
    ],
)
def test_main_turns_exceptions_into_one_line(monkeypatch, capsys, exc, code, needle):
    import granular_fw.cli as cli

    def raiser(args):
        raise exc

    real = cli.build_parser

    def parser():
        p = real()
        p.set_defaults(func=raiser)
        for action in p._subparsers._group_actions:
            for sp in action.choices.values():
                sp.set_defaults(func=raiser)
        return p

    monkeypatch.setattr(cli, "build_parser", parser)
    monkeypatch.delenv("GRANULAR_FW_DEBUG", raising=False)
    got = cli.main(["plugins"])
    out, err = capsys.readouterr()
    assert got == code and needle in err and "Traceback" not in err, err
    assert err.startswith("granular-fw plugins: ")
    if code != 130:
        monkeypatch.setenv("GRANULAR_FW_DEBUG", "1")
        with pytest.raises(type(exc)):
            cli.main(["plugins"])
