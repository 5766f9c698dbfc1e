"""Execute a grid: one compression per (seed, physics, compression settings), cached in ``DIR/states/``,
then one stretch per run, each result written atomically to ``DIR/runs/<hash>.json``.

Tasks run on a local process pool ('spawn', one single-threaded worker per core) or on dask.distributed.
A run already in ``runs/`` is skipped, so rerunning the same command resumes; a run killed in flight
resumes from its checkpoint (``DIR/work/<hash>.h5.ckpt``); a failed run writes ``runs/<hash>.error.json``
and the sweep goes on.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import glob
import os
import sys
import time
import traceback
import warnings

from .collect import (_clean, _now, atomic_write_json, code_commit, error_path, package_version, read_json,
                      ready_states, record_kernel, result_path, states_done_path)
from .grid import run_hash, state_hash, state_settings
# the workers' environment and pools, and the plan of a sweep: their own modules since issue 28, re-exported here
from .plan import (SUPERSEDED, _lock, _supersede, compare_superseded, estimate, plan,  # noqa: F401
                   supersede_other_kernels, union)
from .pool import _BLAS_ENV, WORKER_ENV, _env, _fmt, _Progress, make_executor, worker_init  # noqa: F401

# --- worker side ---

@contextlib.contextmanager
def _captured(log_path):
    """Send a task's log lines, prints and warnings to its log file; yields (stream, caught warnings)."""
    os.makedirs(os.path.dirname(log_path), exist_ok=True)
    with open(log_path, "a", buffering=1) as fh, contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fh.write(f"--- {_now()} pid {os.getpid()}\n")
        try:
            yield fh, caught
        finally:
            for w in caught:
                fh.write(f"warning: {w.category.__name__}: {w.message}\n")


def _warning_list(caught):
    return list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))[:20]


def _error_record(exc, **extra):
    return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(), **extra}


def _resume_or_restart(run, ckpt):
    """``run()``, resuming its checkpoint ``ckpt``; a checkpoint of another configuration (the grid gained
    a phi_init, DIR was moved) is deleted and the task starts again."""
    from ..protocol.pipeline import CheckpointMismatchError

    try:
        return run()
    except CheckpointMismatchError:
        os.remove(ckpt)
        return run()


def compress_task(out, sh, settings, targets, meta, checkpoint_every=None):
    """Compress once to every target phi_init; write the states and, last, ``states/<sh>/done.json``.
    The compression checkpoints to ``states/<sh>/compress.h5.ckpt`` and a rerun resumes from it."""
    worker_init()
    t0 = time.perf_counter()
    sdir = os.path.join(out, "states", sh)
    try:
        from ..protocol.tensile import run_compress
        from .grid import make_config

        os.makedirs(sdir, exist_ok=True)
        cfg = make_config({**settings, "phi_init": max(targets), "threads": 1})
        with _captured(os.path.join(sdir, "compress.log")) as (log, caught):
            path = os.path.join(sdir, "compress.h5")
            res = _resume_or_restart(lambda: run_compress(cfg, sorted(targets), out=path, log_stream=log,
                                                          states_dir=sdir, checkpoint_every=checkpoint_every),
                                     path + ".ckpt")
        missing = [t for t in targets if t not in res["states"]]
        if missing:
            raise RuntimeError(f"the compression ended without reaching phi = {missing}")
        info = read_json(states_done_path(out, sh), {"settings": state_settings(settings), "states": {},
                                                     "compressions": []})
        if record_kernel(info) != meta.get("kernel_version", record_kernel(info)):
            info["states"] = {}  # states of another kernel formulation are replaced, never mixed with these
        info["kernel_version"] = meta.get("kernel_version", record_kernel(info))
        info["states"].update({repr(float(t)): os.path.basename(p) for t, p in res["states"].items()})
        info["compressions"].append({"targets": sorted(targets), "steps": int(res["steps"]), "n": cfg.n,
                                     "wall_time_s": res["wall_time_s"], "finished": _now(),
                                     "at_targets": {repr(float(t)): v for t, v in res["at_targets"].items()},
                                     "warnings": _warning_list(caught), **meta})
        atomic_write_json(states_done_path(out, sh), info)
        return {"ok": True, "steps": int(res["steps"]), "wall": time.perf_counter() - t0}
    except Exception as exc:
        return _error_record(exc)


def stretch_task(out, h, sh, settings, state_file, checkpoint_every, h5md, meta):
    """Stretch one run from its state (resuming its checkpoint); write ``runs/<h>.json`` or ``.error.json``."""
    worker_init()
    t0 = time.perf_counter()
    try:
        from ..protocol.tensile import run_tensile
        from .grid import make_config

        cfg = make_config({**settings, "threads": 1, "initial_state": state_file})
        work = os.path.join(out, "work", h + ".h5")
        with _captured(os.path.join(out, "logs", h + ".log")) as (log, caught):
            res = _resume_or_restart(lambda: run_tensile(cfg, log_stream=log, out=work, checkpoint_every=checkpoint_every,
                                                         resume=True, plots=False), work + ".ckpt")
        if "interrupted_at_step" in res:
            raise RuntimeError(f"run_tensile stopped early at step {res['interrupted_at_step']}")
        if res.get("measurement_failed"):  # issue 29: a failed measurement is a failed run, not a result
            from ..protocol.analysis import MeasurementFailed

            raise MeasurementFailed(f"no tensile strength measured: {res['failure_reason']}")
        results = {k: _clean(v) for k, v in res.items() if v is None or isinstance(v, (bool, int, float, str))}
        if isinstance(res.get("stress_curve"), dict):  # P_x(phi) of the stretch, for the curve figures
            results["stress_curve"] = {k: [_clean(x) for x in v] for k, v in res["stress_curve"].items()}
        if h5md:
            os.makedirs(os.path.join(out, "h5md"), exist_ok=True)
            os.replace(work, os.path.join(out, "h5md", h + ".h5"))
        elif os.path.exists(work):
            os.remove(work)
        atomic_write_json(result_path(out, h), {
            "hash": h, "state_hash": sh, "settings": settings, "results": results, "finished": _now(),
            "task_wall_s": time.perf_counter() - t0, "warnings": _warning_list(caught), **meta})
        with contextlib.suppress(FileNotFoundError):
            os.remove(error_path(out, h))
        return {"ok": True, "wall": time.perf_counter() - t0}
    except Exception as exc:
        rec = _error_record(exc)
        write_error(out, h, sh, settings, "stretch", rec, meta)
        return {**rec, "recorded": True}


def write_error(out, h, sh, settings, stage, rec, meta):
    atomic_write_json(error_path(out, h), {
        "hash": h, "state_hash": sh, "settings": settings, "stage": stage, "error": rec["error"],
        "traceback": rec.get("traceback", ""), "finished": _now(), **meta})


# --- parent side ---

def run_sweep(grids, out, workers=None, dask=None, h5md=False, checkpoint_every=None, retry_failed=True,
              stream=None, every=30.0, rerun=False) -> dict:
    """Run every run of ``grids`` (a Grid or a list) not yet in ``out/runs``; returns counts. See the
    module docstring. ``rerun``: run the finished ones again too, from their compressed states (e.g. after
    an upgrade), keeping the replaced results in runs/superseded/ and reporting which were reproduced."""
    stream = sys.stderr if stream is None else stream
    out = os.path.abspath(out)
    from ..validate import check_resources

    # 0 or fewer workers never ran a task: "0 running, ETA ?" forever (issue 29)
    check_resources(workers=workers, checkpoint_every=checkpoint_every)
    workers = int(workers or os.cpu_count() or 1)
    parts = grids if isinstance(grids, (list, tuple)) else [grids]
    grid = union(grids)
    # a grid's [sweep] checkpoint_every too
    checkpoint_every = check_resources(checkpoint_every=int(checkpoint_every or grid.checkpoint_every or 100_000))[
        "checkpoint_every"]
    for sub in ("runs", "states", "work", "logs"):
        os.makedirs(os.path.join(out, sub), exist_ok=True)
    from ..engine import KERNEL_VERSION

    # every record names the kernel formulation that made it (collect and fit never pool two)
    meta = {"version": package_version(), "commit": code_commit(), "kernel_version": KERNEL_VERSION}
    with _lock(out):
        for pat in ("runs/.tmp-*", "work/.*.tmp", "work/.ckpt-*", "states/*/.ckpt-*", "states/*/.*.tmp",
                    "states/*/.tmp-*"):
            for tmp in glob.glob(os.path.join(out, pat)):  # temp files of a sweep killed mid-write
                with contextlib.suppress(OSError):
                    os.remove(tmp)
        man = read_json(os.path.join(out, "manifest.json"), {"grids": {}})
        for g in parts:
            man["grids"][g.name] = {"runs": [run_hash(s) for s in g.runs], "source": g.source, "updated": _now()}
        atomic_write_json(os.path.join(out, "manifest.json"), man)
        rerun_hashes = []
        if rerun:
            _supersede(out, [run_hash(s) for s in grid.runs])
            sdir = os.path.join(out, "runs", SUPERSEDED)
            rerun_hashes = [h for h in (run_hash(s) for s in grid.runs) if os.path.exists(os.path.join(sdir, h + ".json"))]
        # a result of another kernel formulation is another draw of its realization: it is moved to
        # runs/superseded/ and runs again, so no table or fit ever pools two kernels (issue 24, item 5)
        moved = supersede_other_kernels(grid, out, KERNEL_VERSION)
        if moved:
            print(f"{len(moved)} finished runs were made by another kernel formulation than {KERNEL_VERSION}: "
                  f"moved to runs/{SUPERSEDED}/, running them again", file=stream or sys.stdout)
        est = estimate(grid, out, workers)
        runs, done0, failed0, groups, need = plan(grid, out)
        comp_cost, stretch_cost = est["_costs"]
        todo = {h for hs in groups.values() for h in hs if retry_failed or h not in failed0}
        # queues served costliest first (longest-processing-time order: the sweep ends soonest)
        ready = [h for sh, hs in groups.items() if sh not in need for h in hs if h in todo]
        to_compress = [(sh, t) for sh, t in need.items() if any(h in todo for h in groups[sh])]
        group_cost = {sh: comp_cost.get(sh, 0.0) + sum(stretch_cost[h] for h in hs if h in todo)
                      for sh, hs in groups.items()}
        state_files = {sh: ready_states(out, sh) for sh in groups}
        n_done, n_failed = len(done0), 0
        cost_done, cost_left = 0.0, sum(comp_cost[sh] for sh, _ in to_compress) + sum(stretch_cost[h] for h in todo)

        def take(queue, cost):
            return queue.pop(max(range(len(queue)), key=lambda i: cost(queue[i])))

        prog = _Progress(len(runs), n_done, stream, every)
        prog.note(f"sweep {grid.name}: {len(runs)} runs, {n_done} done, {len(todo)} to run "
                  f"({len(to_compress)} compressions), ~{est['core_hours']:.2g} core-hours; {workers} "
                  f"{'dask ' + dask if dask else 'local'} workers; results in {out}")
        crashes = collections.Counter()
        t0 = time.time()
        with _env({**WORKER_ENV, **{k: os.environ.get(k, v) for k, v in _BLAS_ENV.items()}}):
            pool = []  # (executor, capacity, close), made at the first task: nothing to run, no workers
            inflight = {}

            def capacity():
                return pool[0][1]() if pool else workers

            def submit(item):
                if not pool:
                    pool.append(make_executor(workers, dask))
                ex = pool[0][0]
                if item[0] == "s":
                    h = item[1]
                    s = runs[h]
                    fut = ex.submit(stretch_task, out, h, state_hash(s), s, state_files[state_hash(s)][s["phi_init"]],
                                    checkpoint_every, h5md, meta)
                else:
                    sh, targets = item[1]
                    fut = ex.submit(compress_task, out, sh, state_settings(runs[groups[sh][0]]), targets, meta,
                                    checkpoint_every)
                inflight[fut] = item

            def failed(item, rec):
                nonlocal n_failed
                hs = [item[1]] if item[0] == "s" else [h for h in groups[item[1][0]] if h in todo]
                for h in hs:
                    if not rec.get("recorded"):
                        write_error(out, h, state_hash(runs[h]), runs[h], "stretch" if item[0] == "s" else "compress",
                                    rec, meta)
                n_failed += len(hs)
                prog.note(f"failed ({'stretch' if item[0] == 's' else 'compression'}): {', '.join(hs)}: {rec['error']}")

            try:
                while ready or to_compress or inflight:
                    while len(inflight) < capacity() and (ready or to_compress):
                        submit(("s", take(ready, stretch_cost.get)) if ready else
                               ("c", take(to_compress, lambda c: group_cost[c[0]])))
                    prog.update(n_done, n_failed, len(inflight), cost_done, cost_left)
                    finished, _ = cf.wait(list(inflight), timeout=min(every, 5.0), return_when=cf.FIRST_COMPLETED)
                    broken = False
                    for fut in finished:
                        item = inflight.pop(fut)
                        try:
                            rec = fut.result()
                        except cf.process.BrokenProcessPool:
                            broken = True
                            crashes[item] += 1
                            if crashes[item] >= 2:
                                failed(item, {"error": "a worker process died twice while this task ran"})
                            else:
                                (ready if item[0] == "s" else to_compress).append(item[1])
                            continue
                        except Exception as exc:  # the executor's own failure (dask KilledWorker, pickling)
                            rec = _error_record(exc)
                        cost = stretch_cost[item[1]] if item[0] == "s" else comp_cost[item[1][0]]
                        cost_done, cost_left = cost_done + cost, max(0.0, cost_left - cost)
                        if not rec.get("ok"):
                            failed(item, rec)
                            if item[0] == "c":  # its stretches will not run
                                cost_left = max(0.0, cost_left - group_cost[item[1][0]] + cost)
                        elif item[0] == "s":
                            n_done += 1
                        else:
                            sh = item[1][0]
                            state_files[sh] = ready_states(out, sh)
                            ready.extend(h for h in groups[sh] if h in todo)
                    if broken:  # every task still in the dead pool fails too: requeue them on a new pool
                        for fut, item in list(inflight.items()):
                            (ready if item[0] == "s" else to_compress).append(item[1])
                        inflight.clear()
                        pool.pop()[2]()
            finally:
                prog.update(n_done, n_failed, len(inflight), cost_done, cost_left, force=True)
                prog.close()
                if pool:
                    pool[0][2]()
    res = {"grid": grid.name, "out": out, "runs": len(runs), "done": n_done, "failed": n_failed,
           "skipped_failed": len(failed0 - todo), "wall_s": time.time() - t0}
    if rerun:
        rep = compare_superseded(out, rerun_hashes)
        res["rerun"] = rep
        print(f"rerun: {len(rep['same'])} of {len(rerun_hashes)} runs reproduced their earlier results "
                  f"exactly, {len(rep['differ'])} differ ({', '.join(f'{h}: {k[:3]}' for h, k in list(rep['differ'].items())[:5])}), "
                  f"{len(rep['pending'])} not run yet; the earlier results are in {os.path.join(out, 'runs', SUPERSEDED)}",
              file=stream, flush=True)
    return res
