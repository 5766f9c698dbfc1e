"""``granular-fw sweep``, ``granular-fw collect`` and ``granular-fw fit``."""

from __future__ import annotations

import os
import sys


def _cmd_sweep(args):
    from .collect import collect
    from .grid import find_grid, load_grid
    from .runner import estimate, run_sweep, union

    from ..validate import check_resources

    # before any grid is read or worker started: a non-positive count waited forever (issue 29)
    check_resources(workers=args.workers, checkpoint_every=args.checkpoint_every)
    if not args.grid and not args.quick:
        raise ValueError("name a grid file (or use --quick for grids/quick.toml)")
    if not args.grid:  # --quick alone: the quick figure set
        grids = [load_grid(find_grid("quick"))]
    else:
        grids = [load_grid(g, quick=args.quick) for g in args.grid]
    if args.seeds:
        grids = [g.with_seeds(args.seeds) for g in grids]
    grid = union(grids)
    out = args.out or os.path.join("sweeps", grids[0].name if len(grids) == 1 else "all")
    workers = args.workers or os.cpu_count() or 1
    if args.dry_run:
        e = estimate(grid, os.path.abspath(out), workers)
        print(f"{grid.name}: {e['runs']} runs ({e['done']} done, {e['failed']} failed), {e['to_run']} to run, "
              f"{e['compressions']} compressions; ~{e['particle_steps']:.3g} particle-steps "
              f"({e['compress_particle_steps']:.2g} compressing) = ~{e['core_hours']:.2f} core-hours, "
              f"~{e['wall_hours']:.2f} h on {workers} workers")
        return 0
    try:
        res = run_sweep(grids, out, workers=workers, dask=args.dask, h5md=args.h5md,
                        checkpoint_every=args.checkpoint_every, retry_failed=not args.skip_failed, rerun=args.rerun,
                        every=args.progress_every)
    except RuntimeError as exc:
        print(f"granular-fw sweep: error: {exc}", file=sys.stderr)
        return 2
    print(f"sweep {res['grid']}: {res['done']}/{res['runs']} runs done, {res['failed']} failed "
          f"({res['skipped_failed']} earlier failures skipped), {res['wall_s']:.0f} s; {res['out']}")
    if not args.no_collect:
        rows, csv_path, _ = collect(res["out"])
        print(f"table of {len(rows)} runs: {csv_path}")
    return 1 if res["failed"] else 0


def _cmd_collect(args):
    from .collect import collect

    rows, csv_path, json_path = collect(args.dir, grids=args.grid, all_runs=args.all)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "pending")}
    print(f"{len(rows)} runs ({counts['ok']} ok, {counts['failed']} failed, {counts['pending']} pending): "
          f"{csv_path}, {json_path}")
    return 0


_OPS = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b, ">": lambda a, b: a > b}


def _value(v):
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return v


def _parse_where(items):
    """``KEY=VALUE`` (equal; floats to 1e-12 relative) or ``KEY<=V``, ``KEY>=V``, ``KEY<V``, ``KEY>V``
    (numeric): a list of (key, op, value)."""
    out = []
    for item in items or ():
        for op in ("<=", ">=", "<", ">", "="):
            k, sep, v = item.partition(op)
            if sep and k:
                break
        else:
            raise ValueError(f"--where takes KEY=VALUE, KEY<=VALUE, KEY>=VALUE, KEY<VALUE or KEY>VALUE, got {item!r}")
        v = _value(v)
        if op != "=" and not isinstance(v, (int, float)):
            raise ValueError(f"--where {item!r}: {op} needs a number, got {v!r}")
        out.append((k, op, v))
    return out


def _keep(row, key, op, v):
    have = row.get(key)
    if op == "=":
        return have == v or (isinstance(v, float) and isinstance(have, (int, float))
                             and abs(have - v) <= 1e-12 * abs(v))
    return isinstance(have, (int, float)) and _OPS[op](have, v)


def _cmd_fit(args):
    from .collect import collect_rows, load_table
    from .fits import COARSE, FINE, report

    path = os.path.abspath(args.dir)
    rows = collect_rows(path, grids=args.grid) if os.path.isdir(path) else load_table(path)
    for k, op, v in _parse_where(args.where):
        rows = [r for r in rows if _keep(r, k, op, v)]
    keys = {"coarse": (COARSE,), "fine": (FINE,), "both": (COARSE, FINE)}[args.key]
    print(report(rows, keys=keys, n_boot=args.n_boot))
    return 0


def register(sub):
    sp = sub.add_parser("sweep", help="run a grid of tensile runs (resumable; local pool or dask)")
    sp.add_argument("grid", nargs="*", help="grid TOML file(s), or names in grids/ (e.g. fig5_phi); several "
                                            "grids run as one sweep, sharing runs and states")
    sp.add_argument("--workers", type=int, help="single-threaded workers (default: one per core)")
    sp.add_argument("--out", help="sweep directory (default sweeps/<grid name>); share one across grids "
                                  "to reuse runs and compressed states")
    sp.add_argument("--dask", metavar="local|tcp://HOST:PORT", help="run on dask.distributed instead")
    sp.add_argument("--h5md", action="store_true", help="keep each run's H5MD file in DIR/h5md/")
    sp.add_argument("--quick", action="store_true", help="apply the grid's [quick] overrides; alone: grids/quick.toml")
    sp.add_argument("--seeds", type=int, nargs="+", help="only these of the grid's seeds (a later sweep of the "
                    "same grid and --out runs the rest)")
    sp.add_argument("--checkpoint-every", type=int, help="checkpoint interval [steps] (default 100000)")
    sp.add_argument("--skip-failed", action="store_true", help="do not retry runs that failed before")
    sp.add_argument("--rerun", action="store_true", help="run the grid's finished runs again too, from their "
                    "compressed states (e.g. after an upgrade): the replaced results go to DIR/runs/superseded/ "
                    "and the sweep reports which were reproduced exactly; the same command resumes an interrupted rerun")
    sp.add_argument("--dry-run", action="store_true", help="print the runs left and their estimated cost")
    sp.add_argument("--no-collect", action="store_true", help="do not write DIR/table.csv at the end")
    sp.add_argument("--progress-every", type=float, default=30.0, help="seconds between progress lines (no TTY)")
    sp.set_defaults(func=_cmd_sweep)
    sp = sub.add_parser("collect", help="table (CSV and JSON) of every run of a sweep directory")
    sp.add_argument("dir")
    sp.add_argument("--grid", action="append", help="only the runs of this grid (repeatable; default all)")
    sp.add_argument("--all", action="store_true", help="every result file in DIR/runs, listed by a grid or not")
    sp.set_defaults(func=_cmd_collect)
    sp = sub.add_parser("fit", help="Eq. 25, 31 and 33 fits with seed-bootstrap intervals")
    sp.add_argument("dir", help="sweep directory or table.json")
    sp.add_argument("--grid", action="append", help="only the runs of this grid (repeatable)")
    sp.add_argument("--where", action="append", metavar="KEY=VALUE", help="keep rows with this setting (KEY=VALUE), or in a range (e.g. phi_init<=0.3; repeatable)")
    sp.add_argument("--key", choices=("coarse", "fine", "both"), default="both",
                    help="P_max from the <= 10 %% phi windows (coarse, T19's rule), the short windows, or both")
    sp.add_argument("--n-boot", type=int, default=1000)
    sp.set_defaults(func=_cmd_fit)
