"""The same aggregate in LAMMPS: ``pair_style granular`` with jkr + damping viscoelastic +
tangential mindlin NULL + rolling sds + twisting marshall, ``fix nve/sphere`` and ``fix deform`` along x
with ``remap v``, SI units and the same dt (used by ``bench_engine.py --lammps``).

LAMMPS comes from the pip packages ``lammps`` and ``mpich`` (``pip install lammps mpich`` into the venv).
Its ``lmp`` executable and ``mpirun`` live in the venv's ``bin``; the MPI shared libraries in the venv's
``lib`` (exported in ``LD_LIBRARY_PATH`` here).

Parameter mapping (ice, T19 Table 1; see docs/performance.md):

* jkr E nu gamma: LAMMPS mixes E_eff = E / (2 (1 - nu^2)) = our E*, and its JKR uses the surface energy per
  surface, F_pulloff = 3 pi gamma R_eff = our F_c. Same normal law.
* damping viscoelastic: eta_n = eta_n0 a m_eff; eta_n0 = c / (a0 m_eff) gives our constant c = k_n m0 / t_c
  at the equilibrium contact radius a0.
* tangential mindlin NULL: k_t a with k_t = 4 G / (2 - nu), = our k_s = 8 G* a0 at a = a0; x_gamma,t = 0
  (our model has no tangential dashpot); mu_s = k_s xi_s,crit / (2 F_c) so the Coulomb limit of an
  equilibrium contact (F_n0 = |F_ne + 2 F_pulloff| = 2 F_c) equals our sliding yield force.
* rolling sds: k_roll = our k_r, gamma_roll = 0, mu_roll = k_r xi_r,crit / (2 F_c) (same yield force).
* twisting marshall: no parameters (k_twist = 0.5 k_t a^2, ours is (16/3) G_t a0^3; same order).

The laws differ in detail (LAMMPS integrates tangential displacements, we use contact pointers), so the
trajectories differ; the work per contact is comparable, which is what the timing compares.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

import numpy as np

VENV = os.path.dirname(os.path.dirname(os.path.abspath(sys.executable)))


def lammps_env(nthreads_omp: int = 1) -> dict:
    env = dict(os.environ)
    lib = os.path.join(VENV, "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = str(nthreads_omp)
    env["PATH"] = os.path.join(VENV, "bin") + ":" + env.get("PATH", "")
    return env


def executables():
    """(lmp, mpirun) paths or None where missing."""
    b = os.path.join(VENV, "bin")
    lmp = os.path.join(b, "lmp") if os.path.exists(os.path.join(b, "lmp")) else shutil.which("lmp")
    mpirun = os.path.join(b, "mpirun") if os.path.exists(os.path.join(b, "mpirun")) else shutil.which("mpirun")
    return lmp, mpirun


def coefficients(model) -> dict:
    """pair_coeff numbers for a JKRDominikTielens model (SI)."""
    mat = model.material
    c = model.constants
    m_eff = 0.5 * c.mass
    c_damp = model.damping_coefficient * c.mass / c.collision_time
    two_fc = 2.0 * c.critical_force
    return dict(
        E=mat.youngs_modulus, nu=mat.poisson_ratio, gamma=mat.surface_energy,
        eta_n0=c_damp / (c.a0 * m_eff),
        x_gamma_t=0.0,
        mu_s=c.k_slide * c.xi_slide_crit / two_fc,
        k_roll=c.k_roll, gamma_roll=0.0, mu_roll=c.k_roll * c.xi_roll_crit / two_fc,
        density=mat.density, diameter=2.0 * c.r0,
    )


def write_data(path, x, v, w, L, diameter, density):
    n = x.shape[0]
    h = 0.5 * L
    # LAMMPS wants lo <= x < hi; our positions are wrapped into [-L/2, L/2)
    with open(path, "w") as fh:
        fh.write("granular_fw benchmark aggregate (SI units)\n\n")
        fh.write(f"{n} atoms\n1 atom types\n\n")
        for ax in "xyz":
            fh.write(f"{-h:.17g} {h:.17g} {ax}lo {ax}hi\n")
        fh.write("\nAtoms # sphere\n\n")
        for i in range(n):
            fh.write(f"{i + 1} 1 {diameter:.17g} {density:.17g} {x[i, 0]:.17g} {x[i, 1]:.17g} {x[i, 2]:.17g}\n")
        fh.write("\nVelocities\n\n")
        for i in range(n):
            fh.write(f"{i + 1} {v[i, 0]:.17g} {v[i, 1]:.17g} {v[i, 2]:.17g} "
                     f"{w[i, 0]:.17g} {w[i, 1]:.17g} {w[i, 2]:.17g}\n")


INPUT_TEMPLATE = """\
# granular_fw benchmark: JKR aggregate, all effects (LAMMPS pair_style granular)
units           si
atom_style      sphere
atom_modify     map array
dimension       3
boundary        p p p
newton          {newton}
comm_modify     vel yes
read_data       {data}

pair_style      granular
pair_coeff      * * jkr {E:.10g} {eta_n0:.10g} {nu:.10g} {gamma:.10g} &
                damping viscoelastic &
                tangential mindlin NULL {x_gamma_t:.10g} {mu_s:.10g} &
                rolling sds {k_roll:.10g} {gamma_roll:.10g} {mu_roll:.10g} &
                twisting marshall

neighbor        {skin:.10g} bin
neigh_modify    delay 0 every 1 check yes

timestep        {dt:.17g}
fix             integ all nve/sphere
fix             strain all deform 1 x vel {dLdt:.10g} remap v

compute         cc all contact/atom
compute         ncsum all reduce sum c_cc
variable        ncontact equal c_ncsum/2
thermo_style    custom step time atoms ke v_ncontact lx pxx press
thermo_modify   norm no
thermo          {thermo}

run             {warmup}
run             {steps}
"""


def write_input(path, data_path, *, model, steps, warmup, dt, skin, dLdt, newton="off", thermo=None):
    co = coefficients(model)
    text = INPUT_TEMPLATE.format(data=data_path, steps=steps, warmup=warmup, dt=dt, skin=skin, dLdt=dLdt,
                                 newton=newton, thermo=thermo or max(steps // 4, 1), **co)
    with open(path, "w") as fh:
        fh.write(text)
    return text


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_log(text: str) -> dict:
    loops = _LOOP.findall(text)
    if not loops:
        raise RuntimeError("no 'Loop time' line in the LAMMPS output:\n" + text[-3000:])
    t, procs, steps, atoms = loops[-1]
    out = dict(loop_time=float(t), procs=int(procs), steps=int(steps), atoms=int(atoms))
    m = re.findall(r"([0-9.]+)% CPU use with (\d+) MPI tasks x (\d+) OpenMP threads", text)
    out["cpu_percent"] = float(m[-1][0]) if m else None
    # the last run's section: after the last "Loop time" header's run
    last = text[text.rfind("Per MPI rank memory") if "Per MPI rank memory" in text else 0:]
    m = re.findall(r"Total # of neighbors = (\d+)", last)
    out["neighbors"] = int(m[-1]) if m else None
    m = re.findall(r"Ave neighs/atom = ([0-9.eE+-]+)", last)
    out["neighs_per_atom"] = float(m[-1]) if m else None
    m = re.findall(r"Neighbor list builds = (\d+)", last)
    out["neighbor_builds"] = int(m[-1]) if m else None
    m = re.findall(r"Dangerous builds = (\d+)", last)
    out["dangerous_builds"] = int(m[-1]) if m else None
    # thermo rows of the last run: lines of 8 numbers after the last header
    hdr = last.rfind("Step ")
    rows = []
    if hdr >= 0:
        for line in last[hdr:].splitlines()[1:]:
            parts = line.split()
            if len(parts) != 8:
                break
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                break
    out["thermo"] = rows
    if rows:
        out["contacts_start"] = rows[0][4]
        out["contacts_end"] = rows[-1][4]
        out["ke_start"] = rows[0][3]
        out["ke_end"] = rows[-1][3]
    m = re.search(r"Pair\s+\|[^|]*\|[^|]*\|[^|]*\|[^|]*\|\s*([0-9.]+)", last)
    out["pair_percent"] = float(m.group(1)) if m else None
    m = re.search(r"Neigh\s+\|[^|]*\|[^|]*\|[^|]*\|[^|]*\|\s*([0-9.]+)", last)
    out["neigh_percent"] = float(m.group(1)) if m else None
    return out


def run_lammps(agg, *, model, steps, warmup, dt, skin, dLdt, nranks=1, newton="off", keep=None,
               timeout=3600):
    """Run the aggregate in LAMMPS; returns the parsed timing of the second (timed) run."""
    lmp, mpirun = executables()
    if lmp is None:
        raise RuntimeError("no lmp executable: pip install lammps mpich into the venv")
    co = coefficients(model)
    work = keep or tempfile.mkdtemp(prefix="gfw_lammps_")
    os.makedirs(work, exist_ok=True)
    data = os.path.join(work, "aggregate.data")
    inp = os.path.join(work, "in.jkr")
    if not os.path.exists(data) or keep is None:
        write_data(data, agg["x"], agg["v"], agg["w"], float(agg["L"]), co["diameter"], co["density"])
    write_input(inp, data, model=model, steps=steps, warmup=warmup, dt=dt, skin=skin, dLdt=dLdt, newton=newton)
    cmd = [lmp, "-in", inp, "-log", os.path.join(work, f"log.np{nranks}"), "-screen", "none"]
    if nranks > 1:
        if mpirun is None:
            raise RuntimeError("no mpirun: pip install mpich into the venv")
        cmd = [mpirun, "-np", str(nranks)] + cmd
    proc = subprocess.run(cmd, cwd=work, env=lammps_env(1), capture_output=True, text=True, timeout=timeout)
    logpath = os.path.join(work, f"log.np{nranks}")
    text = open(logpath).read() if os.path.exists(logpath) else ""
    if proc.returncode != 0:
        raise RuntimeError(f"LAMMPS failed (rc {proc.returncode}): {proc.stderr[-2000:]}\n{text[-2000:]}")
    out = parse_log(text)
    out["command"] = " ".join(cmd)
    out["ns_per_particle_step"] = out["loop_time"] / (out["atoms"] * out["steps"]) * 1e9
    if out["cpu_percent"] is not None:
        # CPU time the ranks actually got during the loop (each rank: loop time x its CPU share), per rank
        out["cpu_ns_per_particle_step"] = out["ns_per_particle_step"] * out["cpu_percent"] / 100.0
    if keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return out
