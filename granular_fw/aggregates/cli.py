"""Command-line subcommands for aggregates: ``bcca``, ``bpca``, ``analyze``, ``render``, ``export``.

``register(subparsers)`` adds them to the ``granular-fw`` parser; each sets ``func(args) -> int``.
``python -m granular_fw.aggregates.cli ...`` runs them stand-alone (same arguments).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..physics import filling_factor

__all__ = ["register", "main"]

SLOPE_RANGE = (4.0, 16.0)  # r_in/r0 range of the printed small-r slope of N(r < r_in)


def _fail(cmd: str, exc: Exception) -> int:
    print(f"granular-fw {cmd}: error: {exc}", file=sys.stderr)
    return 2


def _add_generator(sub, name: str, helptext: str) -> None:
    p = sub.add_parser(name, help=helptext, description=helptext)
    p.add_argument("--n", type=int, required=True, help="number of monomers" + (" (a power of two)" if name == "bcca" else ""))
    p.add_argument("--seed", type=int, default=None, help="seed of numpy.random.default_rng (default: fresh, recorded in the file)")
    p.add_argument("--radius", default=None, help="monomer radius (the median with --radius-sigma), e.g. 0.1um, 100nm, "
                   "1e-7 (metres); default 0.1um, or the median of --radii-file")
    p.add_argument("--radius-sigma", type=float, default=0.0,
                   help="sigma of ln r: log-normal monomer radii of median --radius (default 0: equal monomers)")
    p.add_argument("--radii-file", default=None,
                   help="text file of monomer radii, one per line (metres, or e.g. 2.3um); exactly --n of them")
    p.add_argument("--material", default=None, help="material name stored as metadata (e.g. ice, silicate)")
    p.add_argument("--out", "-o", default=None, help=f"output H5MD file (default {name}_N<n>_seed<seed>.h5)")
    p.set_defaults(func=_cmd_generate, method=name)


def _cmd_generate(args) -> int:
    from ..preflight import check_output_path
    from .bcca import generate_bcca
    from .bpca import generate_bpca
    from .io import parse_length, write_h5md

    try:
        # the output is checked before the (possibly long) generation, not after it
        check_output_path(args.out if args.out else f"{args.method}_N{args.n}.h5", what="--out")
        radii = None
        if args.radii_file:
            from .radii import read_radii_file

            radii = read_radii_file(args.radii_file, n=args.n)
        radius = parse_length(args.radius) if args.radius is not None else (None if radii is not None else 1e-7)
        gen = generate_bcca if args.method == "bcca" else generate_bpca
        agg = gen(args.n, radius, seed=args.seed, material=args.material, radius_sigma=args.radius_sigma,
                  radii=radii)
    except (ValueError, TypeError) as exc:
        return _fail(args.method, exc)
    out = Path(args.out) if args.out else Path(f"{args.method}_N{agg.n}_seed{agg.seed}.h5")
    write_h5md(agg, out)
    print(f"wrote {out}: {agg.method.upper()} N = {agg.n}, r0 = {agg.radius:.4g} m, seed {agg.seed}, {len(agg.contacts)} contacts")
    if agg.polydisperse:
        print(_radii_line(agg))
    return 0


def _radii_line(agg) -> str:
    """The radius range and the candidate mean radii of docs/polydisperse.md."""
    from .radii import mean_radii

    mr = mean_radii(agg.radii, agg.contacts if len(agg.contacts) else None)
    line = (f"radii {agg.radii.min():.4g} ... {agg.radii.max():.4g} m (median {np.median(agg.radii):.4g}, "
            f"sigma of ln r {np.std(np.log(agg.radii), ddof=1):.3g}); <r> = {mr.number_mean:.4g}, "
            f"<r^2>/<r> = {mr.r2_over_r1:.4g}, <r^3>/<r^2> = {mr.r3_over_r2:.4g}, 1/<1/r> = {mr.harmonic:.4g} m")
    if math.isfinite(mr.contact_reduced):
        line += f", contacts' <R> = {mr.contact_reduced:.4g} m (2<R> = {2 * mr.contact_reduced:.4g} m)"
    return line


def _auto_n_min(n: int) -> int:
    """Smallest sub-cluster size in the default D fit: 256 (the issue's range), fewer levels for small N."""
    return min(256, max(2, n // 8))


def _cmd_analyze(args) -> int:
    from .analysis import (
        coordination_distribution,
        fractal_fit,
        mass_radius_dimension,
        neighbour_counts,
        power_law_slope,
        radius_of_gyration,
        spanning_axes,
    )
    from .render import plot_neighbour_counts

    try:
        agg, info = _read_input(args)
        plot = Path(args.plot) if args.plot else Path(args.path).with_name(Path(args.path).stem + "_neighbours.png")
        from ..preflight import check_output_path

        check_output_path(plot, what="--plot")
    except (OSError, KeyError, ValueError) as exc:
        return _fail("analyze", exc)
    box = info["box"]
    r0 = agg.radius
    rg = radius_of_gyration(agg.positions, agg.radii)
    print(
        f"{args.path}: {agg.method.upper()}, N = {agg.n} monomers, r0 = {r0:.4g} m"
        + (f", seed {agg.seed}" if agg.seed is not None else "")
        + (f", material {agg.material}" if agg.material else "")
    )
    if info["n_frames"] > 1 or info["simulation"]:
        print(_frame_line(info))
    if agg.polydisperse:
        print(_radii_line(agg) + "; r0 below is the median")
    if box is not None and np.all(np.isfinite(box)):
        if agg.polydisperse:
            from .radii import filling_factor_of

            phi = filling_factor_of(agg.radii, float(np.prod(box)))
            print(f"filling factor phi = sum (4/3) pi r_i^3 / V = {phi:.5g}")
        else:
            phi = filling_factor(agg.n, r0, float(np.prod(box)))
            print(f"filling factor phi = N (4/3) pi r0^3 / V = {phi:.5g}")
    mw = " (mass-weighted, m ~ r^3)" if agg.polydisperse else ""
    print(f"R_g = {rg:.5g} m = {rg / r0:.4g} r0{mw}   (R_c = sqrt(5/3) R_g = {math.sqrt(5 / 3) * rg / r0:.4g} r0)")

    if agg.hierarchical:
        n_min = args.n_min or _auto_n_min(agg.n)
        try:
            fit = fractal_fit(agg, n_min=n_min, n_max=args.n_max, weighted=True)
            print(
                f"D = {fit.D:.3f} +/- {fit.D_err:.3f}, k0 = {fit.k0:.3f} +/- {fit.k0_err:.3f}   from the sub-cluster "
                f"levels N = {fit.n_min} ... {fit.n_max} ({len(fit.sizes)} sizes; ln N against mean ln(R_g/r0), "
                f"weighted by clusters per size)"
            )
            print(
                "local D: "
                + ", ".join(f"{a}->{b} {d:.3f}" for a, b, d in zip(fit.sizes[:-1], fit.sizes[1:], fit.local_D))
            )
        except ValueError as exc:
            print(f"D: n/a ({exc})")
    else:
        try:
            D, _ = mass_radius_dimension(agg.positions, r0, radii=agg.radii)
            k0 = agg.n / (rg / r0) ** D
            print(
                f"D = {D:.3f}, k0 = N (R_g/r0)^-D = {k0:.3f}   from the mass-radius relation N(<r) around the centre "
                f"of mass, r = 4 r0 ... R_g (no stored hierarchy for method {agg.method!r})"
            )
        except ValueError as exc:
            print(f"D: n/a ({exc})")

    z, frac = coordination_distribution(agg.n, agg.contacts)
    mean_z = 2.0 * len(agg.contacts) / agg.n
    tree = f" (tree: 2(N-1)/N = {2 * (agg.n - 1) / agg.n:.6g})" if len(agg.contacts) == agg.n - 1 else ""
    how = {"geometric": (" (geometric: centre distance <= r_i + r_j + delta_c" if agg.polydisperse else
                         " (geometric: centre distance <= 2 r0 + delta_c") + "; the file stores no contact list)",
           "stored": "", "none": ""}[info["contacts"]]
    print(
        f"coordination{how}: mean {mean_z:.6g}{tree}, {len(agg.contacts)} contacts; "
        + ", ".join(f"z={zi}: {100 * f:.2f}%" for zi, f in zip(z, frac))
    )
    if box is not None:
        span = spanning_axes(agg.positions, agg.contacts, box)
        print("periodic box " + " x ".join(f"{b / r0:.4g}" for b in box) + " r0; spans x/y/z: " + "/".join("yes" if s else "no" for s in span))

    r_max = args.r_max if args.r_max else (0.5 * np.min(box[np.isfinite(box)]) / r0 if box is not None and np.isfinite(box).any() else 2.0 * rg / r0)
    r_max = max(r_max, 2.0 * SLOPE_RANGE[1])
    r = np.geomspace(1.0, r_max, 40)
    counts = neighbour_counts(agg.positions / r0, r, None if box is None else box / r0,
                              radii=None if agg.radii is None else agg.radii / r0)
    plot_neighbour_counts(r, counts, plot, label=f"{agg.method.upper()} N = {agg.n}", title=f"N(r < r_in), {Path(args.path).name}")
    slope = power_law_slope(r, counts, *SLOPE_RANGE)
    print(f"N(r < r_in): slope {slope:.3f} over r_in = {SLOPE_RANGE[0]:g} ... {SLOPE_RANGE[1]:g} r0; plot written to {plot}")
    return 0


def _read_input(args):
    """Check the input file (exists, HDF5, not truncated, has particle positions), then read --frame."""
    from ..preflight import check_h5_file
    from .io import read_h5md_frame

    check_h5_file(args.path, what="input file", kind="trajectory", read_all=False)
    return read_h5md_frame(args.path, frame=getattr(args, "frame", -1))


def _frame_line(info) -> str:
    t = info["time_s"]
    return (f"frame {info['frame']} of {info['n_frames']} (step {info['step']}"
            + (f", t = {t:.6g} s" if np.isfinite(t) else "")
            + (f", stage {info['stage']}" if info["stage"] else "") + ")")


def _cmd_render(args) -> int:
    from ..preflight import check_output_path
    from .render import render_aggregate

    try:
        agg, _ = _read_input(args)
        out = Path(args.out) if args.out else Path(args.path).with_suffix(".png")
        check_output_path(out, what="--out")
    except (OSError, KeyError, ValueError) as exc:
        return _fail("render", exc)
    try:
        render_aggregate(agg, out, view=args.view, size_px=args.size, dpi=args.dpi)
    except ValueError as exc:
        return _fail("render", exc)
    print(f"wrote {out}")
    return 0


def _cmd_export(args) -> int:
    from ..preflight import check_output_path
    from .export import export, format_from_suffix

    try:
        fmt = args.format or format_from_suffix(args.out)
        check_output_path(args.out, what="-o/--out")
        agg, info = _read_input(args)
        out = export(agg, args.out, fmt=fmt, unit=args.unit, box_lengths=info["box"], timestep=info["step"],
                     time=info["time_s"])
    except (OSError, KeyError, ValueError) as exc:
        return _fail("export", exc)
    extra = f", {_frame_line(info)}" if info["n_frames"] > 1 or info["simulation"] else ""
    print(f"wrote {out}: {fmt}, N = {agg.n}, {len(agg.contacts)} contacts{extra}")
    return 0


def _add_frame(p) -> None:
    p.add_argument("--frame", type=int, default=-1,
                   help="frame of a trajectory (simulation output): 0 = first, -1 = last (default), negative from the end")


def register(subparsers) -> None:
    """Add the aggregate subcommands to an ``argparse`` subparsers object (``parser.add_subparsers()``)."""
    _add_generator(subparsers, "bcca", "generate a hierarchical ballistic cluster-cluster aggregate (H5MD)")
    _add_generator(subparsers, "bpca", "generate a ballistic particle-cluster aggregate (H5MD)")

    p = subparsers.add_parser("analyze", help="R_g, D, k0, coordination and the N(r<r_in) plot of an aggregate file")
    p.add_argument("path", help="H5MD file written by 'granular-fw bcca', or simulation output (tensile.h5)")
    _add_frame(p)
    p.add_argument("--plot", default=None, help="N(r<r_in) plot path (default <file stem>_neighbours.png next to the file)")
    p.add_argument("--n-min", type=int, default=None, help="smallest sub-cluster size in the D fit (default min(256, N/8))")
    p.add_argument("--n-max", type=int, default=None, help="largest sub-cluster size in the D fit (default N)")
    p.add_argument("--r-max", type=float, default=None, help="largest r_in/r0 of the N(r<r_in) curve (default 2 R_g, or L/2)")
    p.set_defaults(func=_cmd_analyze)

    p = subparsers.add_parser("render", help="draw an aggregate file as shaded spheres (PNG, matplotlib)")
    p.add_argument("path", help="H5MD file")
    _add_frame(p)
    p.add_argument("-o", "--out", default=None, help="image path (default: the file with suffix .png)")
    p.add_argument("--view", default="principal", choices=["principal", "x", "y", "z"], help="viewing direction")
    p.add_argument("--size", type=int, default=1600, help="rendered long side in pixels (default 1600)")
    p.add_argument("--dpi", type=int, default=200, help="figure dpi (default 200)")
    p.set_defaults(func=_cmd_render)

    p = subparsers.add_parser("export", help="convert an aggregate file or a frame of simulation output to extended XYZ, "
                              "LAMMPS dump, VTK .vtp or VTKHDF")
    p.add_argument("path", help="H5MD file (aggregate, or simulation output such as tensile.h5)")
    p.add_argument("-o", "--out", required=True,
                   help="output file; the suffix (.xyz, .dump/.lammpstrj, .vtp, .vtkhdf) picks the format")
    p.add_argument("--format", choices=["extxyz", "dump", "vtp", "vtkhdf"], default=None, help="override the format")
    _add_frame(p)
    p.add_argument("--unit", default=None, help="length unit (default: Angstrom for extxyz, nm otherwise)")
    p.set_defaults(func=_cmd_export)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Stand-alone driver: ``python -m granular_fw.aggregates.cli bcca --n 1024 --seed 1 --out a.h5``."""
    parser = argparse.ArgumentParser(prog="granular-fw", description="granular_fw aggregate tools")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"granular-fw {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, KeyError, TypeError, OSError) as exc:  # no traceback for bad input or files
        return _fail(args.command, exc)


if __name__ == "__main__":
    sys.exit(main())
