"""What a sweep has left to do and what a rerun replaced: the plan of runs by hash and state, its cost
estimate, the union of grids, the output folder's lock and the superseded results of ``--rerun`` (moved from
``runner.py`` in issue 28, which re-exports them).
"""

from __future__ import annotations

import collections
import contextlib
import os

from .collect import VOLATILE, error_path, read_json, ready_states, result_path
from .grid import NS_PER_PARTICLE_STEP as NS_PER_STEP
from .grid import estimate_compress_steps, estimate_stretch_steps, run_hash, state_hash

@contextlib.contextmanager
def _lock(out):
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        yield
        return
    fh = open(os.path.join(out, ".lock"), "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise RuntimeError(f"another sweep is writing {out}; wait for it or use another --out") from None
    try:
        yield
    finally:
        fh.close()


def plan(grid, out):
    """What is left to do: runs by hash, the pending runs grouped by state, the compressions needed."""
    runs = {run_hash(s): s for s in grid.runs}
    done = {h for h in runs if os.path.exists(result_path(out, h))}
    failed = {h for h in runs if h not in done and os.path.exists(error_path(out, h))}
    groups = collections.OrderedDict()
    for h, s in runs.items():
        if h not in done:
            groups.setdefault(state_hash(s), []).append(h)
    need = {}
    for sh, hs in groups.items():
        missing = sorted({runs[h]["phi_init"] for h in hs} - set(ready_states(out, sh)))
        if missing:
            need[sh] = tuple(missing)
    return runs, done, failed, groups, need


def estimate(grid, out, workers=1):
    """Runs, compressions and estimated cost (particle-steps, core-hours) of what is left."""
    runs, done, failed, groups, need = plan(union(grid), out)
    comp = {sh: estimate_compress_steps(runs[groups[sh][0]], max(t)) * runs[groups[sh][0]]["n"] for sh, t in need.items()}
    stre = {h: estimate_stretch_steps(runs[h]) * runs[h]["n"] for hs in groups.values() for h in hs}
    ps = sum(comp.values()) + sum(stre.values())
    core_h = ps * NS_PER_STEP / 3600
    return {"runs": len(runs), "done": len(done), "failed": len(failed), "to_run": len(runs) - len(done),
            "compressions": len(need), "particle_steps": ps, "compress_particle_steps": sum(comp.values()),
            "core_hours": core_h, "wall_hours": core_h / max(1, workers), "_costs": (comp, stre)}


def union(grids):
    """One grid of the runs of several (each run once), so that they share one pool and their states."""
    from .grid import Grid

    if not isinstance(grids, (list, tuple)):
        return grids
    runs = list({run_hash(s): s for g in grids for s in g.runs}.values())
    opts = {k: v for g in reversed(grids) for k, v in g.options.items()}
    return Grid(name="+".join(g.name for g in grids), runs=runs, options=opts, source="")


SUPERSEDED = "superseded"  # out/runs/superseded/: the results a --rerun replaced


def _supersede(out, hashes) -> list:
    """Move the finished results of ``hashes`` to runs/superseded/ so that they run again from their
    compressed states. A run whose superseded copy already exists keeps its current result: that is a
    rerun interrupted earlier, and running the same command again resumes it instead of starting over."""
    sdir = os.path.join(out, "runs", SUPERSEDED)
    os.makedirs(sdir, exist_ok=True)
    moved = []
    for h in hashes:
        src, dst = result_path(out, h), os.path.join(sdir, h + ".json")
        if os.path.exists(src) and not os.path.exists(dst):
            os.replace(src, dst)
            moved.append(h)
    return moved


def supersede_other_kernels(grid, out, kernel) -> list:
    """Move the finished results of ``grid`` made by another kernel formulation than ``kernel`` to
    runs/superseded/ (they run again): a round-off change of the per-contact arithmetic is another draw of
    each realization, so tables and fits never pool two (issue 24, item 5)."""
    from .collect import read_json, record_kernel

    stale = [h for h in (run_hash(s) for s in grid.runs)
             if os.path.exists(result_path(out, h)) and record_kernel(read_json(result_path(out, h), {})) != kernel]
    return _supersede(out, stale) if stale else []


def compare_superseded(out, hashes) -> dict:
    """{"same": [...], "differ": {hash: [result keys that differ]}, "pending": [...]} between each rerun's
    result and the one it superseded (timings, provenance and the stress curve left out)."""
    rep = {"same": [], "differ": {}, "pending": []}
    for h in hashes:
        old = read_json(os.path.join(out, "runs", SUPERSEDED, h + ".json"))
        new = read_json(result_path(out, h))
        if old is None:
            continue
        if new is None:
            rep["pending"].append(h)
            continue
        a, b = old.get("results", {}), new.get("results", {})
        # the results both record: a key an upgrade added (or dropped) is not a different result
        keys = sorted(k for k in set(a) & set(b) if k not in VOLATILE and k != "stress_curve")
        diff = [k for k in keys if a.get(k) != b.get(k)]
        if diff:
            rep["differ"][h] = diff
        else:
            rep["same"].append(h)
    return rep
