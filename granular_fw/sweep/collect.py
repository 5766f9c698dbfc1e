"""A sweep directory's files, and ``granular-fw collect DIR``: one table (``DIR/table.csv``,
``DIR/table.json``) of every run of a sweep.

``DIR/runs/<hash>.json`` (a result) or ``<hash>.error.json`` (a failure), ``DIR/states/<state hash>/``
(compressed states, ``done.json`` written last), ``DIR/work/`` (checkpoints of runs in flight),
``DIR/logs/``, ``DIR/manifest.json`` (the runs of each grid swept into DIR).
"""

from __future__ import annotations

import csv
import datetime
import glob
import io
import json
import math
import os
import subprocess

from ..atomic import atomic_write_json as _atomic_json, atomic_write_text
from .grid import config_keys, realization_key, state_hash
from .rows import eq33_denominator

def _clean(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def atomic_write_json(path, obj) -> None:
    """Results JSON, strict (no NaN), through the package's one atomic writer."""
    _atomic_json(path, obj, indent=1, sort_keys=True, allow_nan=False, default=str)


def read_json(path, default=None):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (FileNotFoundError, json.JSONDecodeError):
        return default


def result_path(out, h):
    return os.path.join(out, "runs", h + ".json")


def error_path(out, h):
    return os.path.join(out, "runs", h + ".error.json")


def states_done_path(out, sh):
    return os.path.join(out, "states", sh, "done.json")


def record_kernel(rec) -> str:
    """The kernel formulation a record (run result or states' done.json) was made by ("k1" before it was
    recorded, issue 24)."""
    return (rec or {}).get("kernel_version") or "k1"


def ready_states(out, sh) -> dict:
    """{phi_init: state file} of a finished compression (``done.json`` is written after all its states).
    States compressed by another kernel formulation are not ready: a stretch from them would mix two."""
    from ..engine import KERNEL_VERSION

    info = read_json(states_done_path(out, sh), {})
    if info and record_kernel(info) != KERNEL_VERSION:
        return {}
    d = os.path.dirname(states_done_path(out, sh))
    return {float(k): os.path.join(d, f) for k, f in info.get("states", {}).items() if os.path.isfile(os.path.join(d, f))}


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("granular-fw")
    except Exception:  # not installed: the source tree's version
        from .. import __version__

        return __version__


def code_commit():
    """The git commit of the package source, '+dirty' with uncommitted changes; None outside git."""
    src = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True, timeout=10)
        if head.returncode:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."], cwd=src,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _now():
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")



# the columns a reader looks for first; every other scalar result follows
PRIMARY = ("tensile_strength_coarse_Pa", "tensile_strength_Pa", "phi_at_peak_coarse_over_phi_init",
           "phi_at_peak_over_phi_init", "eq33_prediction_Pa", "phi_init_measured", "steps", "stretch_steps",
           "particle_steps", "wall_time_s")
TRAILER = ("compress_steps", "compress_particle_steps", "compress_wall_time_s", "version", "commit", "finished",
           "error")
# columns that differ between two identical sweeps (timings, provenance)
VOLATILE = ("wall_time_s", "compress_wall_time_s", "finished", "commit", "task_wall_s")


def _hashes(out, grids=None, all_runs=False):
    man = read_json(os.path.join(out, "manifest.json"), {"grids": {}})
    if all_runs or not man["grids"]:
        names = glob.glob(os.path.join(out, "runs", "*.json"))
        return sorted({os.path.basename(p).split(".")[0] for p in names})
    unknown = sorted(set(grids or ()) - set(man["grids"]))
    if unknown:
        raise ValueError(f"no grid {unknown} in {out}/manifest.json; grids there: {sorted(man['grids'])}")
    hs = []
    for name, g in man["grids"].items():
        if grids is None or name in grids:
            hs += g["runs"]
    return list(dict.fromkeys(hs))


def _compression(out, sh, phi):
    """Steps and wall time of the compression that made the state this run started from, and how static
    it was up to this run's phi_init (``run_compress``'s ``at_targets``: the state's contacts per monomer,
    the largest kinetic energy per monomer over E_break and face speed over c_s,eff of the spanning
    network), under the names a run that compresses itself reports them by (compressions of a version
    before it record none)."""
    info = read_json(states_done_path(out, sh), {})
    for c in info.get("compressions", []):
        if phi in c.get("targets", []):
            return {"compress_steps": c["steps"], "compress_particle_steps": c["steps"] * c.get("n", 0),
                    "compress_wall_time_s": c.get("wall_time_s"),
                    **c.get("at_targets", {}).get(repr(float(phi)), {})}
    return {}


def _sortable(v):
    if v is None:
        return (0, 0.0, "")
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return (1, float(v), "")
    return (2, 0.0, str(v))


def collect_rows(out, grids=None, all_runs=False, curves=False, dedup=True) -> list[dict]:
    """Rows of settings, seed, results, provenance and status (ok, failed or pending), sorted by settings.
    The table holds scalars only; ``curves`` adds each run's ``stress_curve`` (P_x against phi) where its
    result file has one (runs of a version before it have none)."""
    keys = [k for k in config_keys() if k not in ("threads", "initial_state", "frames", "seed")] + ["seed"]
    rows = []
    for h in _hashes(out, grids, all_runs):
        rec, err = read_json(result_path(out, h)), read_json(error_path(out, h))
        src = rec or err
        if src is None:  # listed by the manifest, not run yet
            rows.append({"hash": h, "status": "pending"})
            continue
        settings = src["settings"]
        row = {"hash": h, "status": "ok" if rec else "failed"}
        row.update({k: settings.get(k) for k in keys})
        row.update({k: v for k, v in settings.items() if k not in row})
        if rec:
            for k, v in rec["results"].items():  # a result named like a setting (phi_init): <key>_measured
                if isinstance(v, (dict, list)):
                    if curves and k == "stress_curve":
                        row[k] = v
                    continue
                row[k + "_measured" if k in settings or k in ("hash", "status") else k] = v
            sh = rec.get("state_hash") or state_hash(settings)
            row["state_hash"] = sh
            row.update(_compression(out, sh, settings.get("phi_init")))
        else:
            row["error"] = f"{err.get('stage', '')}: {err['error']}"
        row.update({k: src.get(k) for k in ("version", "commit", "finished")})
        row["kernel_version"] = src.get("kernel_version", "k1")  # records before issue 24 ran the first kernel
        try:
            row["realization"] = realization_key(settings)
        except (ValueError, TypeError):  # settings today's code cannot resolve (a plugin not installed)
            row["realization"] = None
        rows.append(row)
    rows.sort(key=lambda r: ([_sortable(r.get(k)) for k in keys], r["hash"]))
    return mark_duplicates(rows) if dedup else rows


def mark_duplicates(rows) -> list[dict]:
    """One realization counted once: of the finished rows that share a ``realization`` key (the same seed
    and settings, differing only in the stop rule, e.g. a record of the rule before issue 8 beside its
    rerun), one stays "ok" and the others get status "duplicate" and ``duplicate_of``. The one kept runs
    today's default stop rule, else the longest stretch (its maximum covers the earlier stop's).
    ``collect_rows(..., dedup=False)`` keeps them all (a deliberate stop-rule comparison)."""
    from ..protocol.tensile import TensileConfig

    default = {k: getattr(TensileConfig(), k) for k in ("stop_phi_change",)}
    by = {}
    for r in rows:
        if r.get("status") == "ok" and r.get("realization"):
            by.setdefault((r["realization"], r.get("kernel_version")), []).append(r)
    for group in by.values():
        if len(group) < 2:
            continue
        group.sort(key=lambda r: (all(r.get(k) == v for k, v in default.items()), r.get("steps") or 0,
                                  str(r.get("finished") or "")), reverse=True)
        for r in group[1:]:
            r["status"], r["duplicate_of"] = "duplicate", group[0]["hash"]
    return rows


def sweep_cost(rows) -> dict:
    """What the finished runs of ``rows`` cost, measured: their own relax + stretch particle-steps and wall
    time, plus each compression they started from once (a compression serves every phi_init and v_b of
    its state, so it is counted once however many runs share it)."""
    ok = [r for r in rows if r.get("status", "ok") == "ok"]
    own_ps = sum(((r.get("relax_steps_measured") or 0) + (r.get("stretch_steps") or 0)) * int(r.get("n") or 0)
                 for r in ok)
    comps = {}
    for r in ok:
        if r.get("compress_steps") is not None:
            comps[(r.get("state_hash"), r["compress_steps"])] = (r.get("compress_particle_steps") or 0,
                                                                 r.get("compress_wall_time_s") or 0.0)
    comp_ps = sum(c[0] for c in comps.values())
    wall = sum(r.get("wall_time_s") or 0.0 for r in ok) + sum(c[1] for c in comps.values())
    return {"runs": len(ok), "compressions": len(comps), "particle_steps": own_ps + comp_ps,
            "compress_particle_steps": comp_ps, "core_hours": wall / 3600.0}


def format_cost(c) -> str:
    return (f"cost (measured): {c['runs']} runs, {c['compressions']} compressions, {c['particle_steps']:.3g} "
            f"particle-steps ({c['compress_particle_steps']:.2g} compressing), {c['core_hours']:.2f} core-hours "
            "of wall time on the cores they ran on")


def columns(rows) -> list[str]:
    seen = list(dict.fromkeys(k for r in rows for k in r))
    head = [k for k in seen if k not in PRIMARY and k not in TRAILER]
    n_settings = next((i for i, k in enumerate(head) if k == "seed"), len(head) - 1) + 1
    rest = sorted(head[n_settings:])
    return head[:n_settings] + [k for k in PRIMARY if k in seen] + rest + [k for k in TRAILER if k in seen]


def _write_json_csv(out, stem, cols, full) -> tuple[str, str]:
    """``<stem>.json`` (the rows, nulls for blanks) and ``<stem>.csv`` (repr floats: exact round trip)."""
    jpath, cpath = os.path.join(out, stem + ".json"), os.path.join(out, stem + ".csv")
    atomic_write_json(jpath, full)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in full:
        w.writerow({c: "" if v is None else v for c, v in r.items()})
    atomic_write_text(cpath, buf.getvalue())
    return cpath, jpath


def write_table(out, rows) -> tuple[str, str]:
    """``table.json`` and ``table.csv``, one row per run."""
    cols = columns(rows)
    return _write_json_csv(out, "table", cols, [{c: _clean(r.get(c)) for c in cols} for r in rows])


def collect(out, grids=None, all_runs=False):
    """Collect and write the table (``table.csv``, ``table.json``) and the parameter points
    (``points.csv``, ``points.json``: ``points``); returns (rows, csv path, json path)."""
    out = os.path.abspath(out)
    if not os.path.isdir(os.path.join(out, "runs")):
        raise ValueError(f"{out} is not a sweep directory (no runs/ folder)")
    rows = collect_rows(out, grids, all_runs)
    paths = write_table(out, rows)
    write_points(out, points(rows))
    return (rows, *paths)


# the per-point statistics: (column, value of a row) for the pinned estimator, then the other one
def _ratio(key):
    def f(r):
        p = r.get(key)
        return p / (0.12 * eq33_denominator(r)) if isinstance(p, (int, float)) and math.isfinite(p) else None
    return f


POINT_STATS = (("ratio_to_eq33", _ratio("tensile_strength_coarse_Pa")),
               ("phi_at_peak_over_phi_init", lambda r: r.get("phi_at_peak_coarse_over_phi_init")),
               ("tensile_strength_Pa", lambda r: r.get("tensile_strength_coarse_Pa")),
               ("ratio_to_eq33_fine", _ratio("tensile_strength_Pa")),
               ("phi_at_peak_fine_over_phi_init", lambda r: r.get("phi_at_peak_over_phi_init")))
_POINT_SKIP = ("seed", "threads", "initial_state", "frames")


class KernelMixError(ValueError):
    """Rows of one parameter point made by two kernel versions (two formulations: two different draws)."""


def point_key(row) -> tuple:
    return tuple((k, json.dumps(row.get(k), sort_keys=True)) for k in config_keys() if k not in _POINT_SKIP)


def check_kernels(rows, where="") -> str:
    """The one kernel version of ``rows``; KernelMixError naming them when there are two."""
    vs = sorted({r.get("kernel_version") or "k1" for r in rows})
    if len(vs) > 1:
        raise KernelMixError(f"{where or 'these runs'} mix kernel versions {vs}: not pooled (rerun the older "
                             "runs, or select one version with --where kernel_version=...)")
    return vs[0] if vs else None


def points(rows) -> list[dict]:
    """One entry per parameter point (every setting but the seed) of the finished rows: its settings,
    seeds, seed count and, per statistic of ``POINT_STATS`` (P_max / Eq. 33, phi_peak / phi_init and
    P_max on the pinned estimator, the ratio and phi on the fine one as ``*_fine``), the mean, s.d. and
    95 % CI (Student-t over the seeds, ``stats.summary``). A point mixing kernel versions carries
    ``error`` and no statistics."""
    from ..protocol.analysis import ESTIMATOR
    from .stats import T_METHOD, summary

    by = {}
    for r in rows:
        if r.get("status", "ok") == "ok":
            by.setdefault(point_key(r), []).append(r)
    out = []
    for key, rs in by.items():
        p = {k: json.loads(v) for k, v in key}
        p.update(seeds=sorted(r.get("seed") for r in rs), n_seeds=len({r.get("seed") for r in rs}),
                 estimator=ESTIMATOR, ci_method=T_METHOD)
        try:
            p["kernel_version"] = check_kernels(rs, "this point")
        except KernelMixError as exc:
            p["error"] = str(exc)
            out.append(p)
            continue
        for name, f in POINT_STATS:
            s = summary([f(r) for r in rs])
            p.update({f"{name}_mean": s["mean"], f"{name}_sd": s["sd"], f"{name}_ci95_lo": s["ci"][0],
                      f"{name}_ci95_hi": s["ci"][1]})
        out.append(p)
    return out


def write_points(out, pts) -> tuple[str, str]:
    cols = list(dict.fromkeys(k for p in pts for k in p if k != "seeds")) + ["seeds"]
    full = [{c: _clean(p.get(c)) if c != "seeds" else " ".join(map(str, p.get("seeds", []))) for c in cols}
            for p in pts]
    return _write_json_csv(out, "points", cols, full)


def load_table(path) -> list[dict]:
    """Rows of a sweep directory (collected now) or of a ``table.json``."""
    if os.path.isdir(path):
        return collect_rows(os.path.abspath(path))
    import json

    with open(path) as fh:
        return json.load(fh)
