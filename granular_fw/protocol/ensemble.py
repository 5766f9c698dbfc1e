"""``granular-fw tensile --seeds K``: an ensemble of K realizations (BCCA seeds) of one setting, run on the
sweep's process pool (or dask), with the mean of P_max / Eq. 33 and of phi_peak / phi_init and their 95 %
confidence intervals (Student-t over the seeds, ``granular_fw.sweep.stats``).

The realizations are the runs of a one-axis sweep (the seeds) in a sweep directory next to the output
(``<json or out stem>.seeds/``): ``runs/<hash>.json`` per seed, keyed as sweep runs are, so rerunning the
same command reuses every finished seed (and resumes a killed one from its checkpoint) and prints the
same table. Records of another ``KERNEL_VERSION`` are moved to ``runs/superseded/`` and run again: two
formulations are two different draws, never pooled.

``--precision p`` adds seeds (at least one batch of ``--workers``; as many as the measured scatter says
are needed, ``stats.seeds_for``) until the CI half-width of mean P_max / Eq. 33 is <= p x the mean, or
``--max-seeds`` seeds have been run. ``--pair KEY=VALUE`` stretches the same compressed states a second
time with a stretch setting changed (``PAIRABLE``) and reports the paired difference seed by seed.

The estimator is T19 section 2.5's, read literally (docs/tensile.md, "The estimator"):
``tensile_strength_coarse_Pa``, the largest P_x over windows merged to <= 10 % change of phi; the
10^4-step-window maximum (``tensile_strength_Pa`` of a run's results) is kept as the ``*_fine`` columns.
"""

from __future__ import annotations

import math
import os
import sys
import time

import attrs

from ..sweep.grid import STRETCH_KEYS
from ..sweep.stats import BOOT_METHOD, LEVEL, T_METHOD, bootstrap_interval, paired, seeds_for, summary
from .analysis import ESTIMATOR, ESTIMATOR_READING

FINE = "tensile_strength_Pa"
#: settings that act after the compression only: a second arm with one of them changed reuses the states
PAIRABLE = tuple(k for k in STRETCH_KEYS if k != "phi_init")
_NOT_SETTINGS = ("seed", "threads", "initial_state", "frames")


def records_dir(path: str) -> str:
    """The sweep directory of an ensemble whose output is ``path`` (its JSON or H5MD file)."""
    return os.path.splitext(os.path.abspath(path))[0] + ".seeds"


def base_settings(cfg) -> dict:
    """The config's settings as a sweep run names them (seed, threads and outputs left out)."""
    return {k: v for k, v in attrs.asdict(cfg).items() if k not in _NOT_SETTINGS}


def _grid(name, base, seeds):
    from ..sweep.grid import Grid, run_settings

    return Grid(name=name, runs=[run_settings({**base, "seed": int(s)}, where=f"seed {s}") for s in seeds],
                options={}, source="")


def _stale(out, grid) -> list:
    """Hashes of ``grid`` whose record was made by another kernel version (no key: "k1")."""
    from ..engine import KERNEL_VERSION
    from ..sweep.collect import read_json, result_path
    from ..sweep.grid import run_hash

    stale = []
    for s in grid.runs:
        rec = read_json(result_path(out, run_hash(s)))
        if rec is not None and rec.get("kernel_version", "k1") != KERNEL_VERSION:
            stale.append(run_hash(s))
    return stale


def _value(res, key):
    v = res.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def seed_row(out, settings) -> dict:
    """One seed's row: the pinned estimator's P_max, ratio and phi_peak / phi_init, the fine ones beside
    them, and its status (ok; failed: the run raised, e.g. a network that never spans a small box, or
    measured no positive, finite P_max; pending)."""
    from ..sweep.collect import error_path, read_json, result_path
    from ..sweep.grid import run_hash

    h = run_hash(settings)
    row = {"seed": settings["seed"], "hash": h}
    rec, err = read_json(result_path(out, h)), read_json(error_path(out, h))
    if rec is None:
        row.update(status="failed" if err else "pending", error=(err or {}).get("error"))
        return row
    res = rec["results"]
    p, pf, pred = _value(res, ESTIMATOR), _value(res, FINE), _value(res, "eq33_prediction_Pa")
    row.update(tensile_strength_Pa=p, ratio_to_eq33=p / pred if p is not None and pred else None,
               phi_at_peak_over_phi_init=_value(res, "phi_at_peak_coarse_over_phi_init"),
               tensile_strength_fine_Pa=pf, ratio_to_eq33_fine=pf / pred if pf is not None and pred else None,
               phi_at_peak_fine_over_phi_init=_value(res, "phi_at_peak_over_phi_init"),
               eq33_prediction_Pa=pred, wall_time_s=_value(res, "wall_time_s"),
               compress_wall_time_s=_compress_wall(out, rec, settings),
               kernel_version=rec.get("kernel_version", "k1"), status="ok")
    if p is None or p <= 0:
        row.update(status="failed", error=f"no positive, finite {ESTIMATOR} measured ({res.get(ESTIMATOR)!r})")
    return row


def _compress_wall(out, rec, settings):
    """The wall time of the compression this seed's stretch started from (a realization's cost is both)."""
    from ..sweep.collect import _compression

    if not rec.get("state_hash"):
        return None
    w = _compression(out, rec["state_hash"], settings.get("phi_init")).get("compress_wall_time_s")
    return float(w) if isinstance(w, (int, float)) else None


def _stats(rows, key):
    vals = [r[key] for r in rows if r["status"] == "ok" and r.get(key) is not None]
    s = summary(vals)
    s["bootstrap_ci"] = list(bootstrap_interval(vals))
    return s


def _summaries(rows) -> dict:
    """The ensemble's means and intervals, pinned estimator first, the fine one as ``*_fine``."""
    out = {}
    for r in rows:
        if r.get("wall_time_s") is not None:
            r["realization_wall_s"] = r["wall_time_s"] + (r.get("compress_wall_time_s") or 0.0)
    for key in ("ratio_to_eq33", "phi_at_peak_over_phi_init", "tensile_strength_Pa", "ratio_to_eq33_fine",
                "phi_at_peak_fine_over_phi_init", "tensile_strength_fine_Pa", "realization_wall_s"):
        s = _stats(rows, key)
        out[f"mean_{key}"], out[f"sd_{key}"] = s["mean"], s["sd"]
        out[f"ci95_{key}"], out[f"bootstrap_ci95_{key}"] = s["ci"], s["bootstrap_ci"]
        out[f"rel_half_width_{key}"] = s["rel_half_width"]
    return out


def _precision_key(rows):
    """P_max / Eq. 33 where the law has Eq. 33, else P_max itself."""
    return "ratio_to_eq33" if any(r.get("ratio_to_eq33") is not None for r in rows) else "tensile_strength_Pa"


def run_ensemble(cfg, seeds: int, workers=None, dask=None, out=None, precision=None, max_seeds=None, pair=None,
                 checkpoint_every=None, stream=None) -> dict:
    """Run (or resume) the ensemble; returns the report dictionary (module docstring; ``write_json``)."""
    from ..engine import KERNEL_VERSION
    from ..sweep.runner import _supersede, run_sweep

    stream = sys.stderr if stream is None else stream
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ValueError(f"--seeds must be an integer >= 1, got {seeds!r}")
    if cfg.initial_state:
        raise ValueError("--seeds runs its own compressions, one per seed: it cannot take --initial-state")
    if precision is not None and not (0 < precision < 1):
        raise ValueError(f"--precision (CI half-width over the mean) must lie in (0, 1), got {precision!r}")
    max_seeds = int(max_seeds) if max_seeds is not None else (max(seeds, 100) if precision else seeds)
    if max_seeds < seeds:
        raise ValueError(f"--max-seeds ({max_seeds}) must be >= --seeds ({seeds})")
    workers = int(workers or os.cpu_count() or 1)
    out = os.path.abspath(out or records_dir("tensile.json"))
    base = base_settings(cfg)
    arm = None
    if pair:
        bad = sorted(set(pair) - set(PAIRABLE))
        if bad:
            raise ValueError(f"--pair {bad}: only settings that act after the compression can be paired "
                             f"(the same states serve both arms): {', '.join(PAIRABLE)}")
        arm = {**base, **pair}
    first = int(cfg.seed)
    t0 = time.time()
    n = seeds
    while True:
        ids = list(range(first, first + n))
        grids = [_grid("ensemble", base, ids)] + ([_grid("ensemble-pair", arm, ids)] if arm else [])
        for g in grids:
            stale = _stale(out, g)
            if stale:
                print(f"ensemble: {len(stale)} records of another kernel version than {KERNEL_VERSION} run again "
                      f"(kept in {os.path.join(out, 'runs', 'superseded')})", file=stream)
                _supersede(out, stale)
        run_sweep(grids, out, workers=workers, dask=dask, checkpoint_every=checkpoint_every, stream=stream)
        rows = [seed_row(out, s) for s in grids[0].runs]
        key = _precision_key(rows)
        s = summary([r[key] for r in rows if r["status"] == "ok" and r.get(key) is not None])
        if precision is None:
            verdict = None
            break
        if s["n"] >= 2 and s["rel_half_width"] <= precision:
            verdict = (f"reached: CI half-width {s['rel_half_width']:.3f} x mean <= {precision:g} with "
                       f"{s['n']} seeds ({n} run)")
            break
        if n >= max_seeds:
            verdict = (f"NOT reached: --max-seeds {max_seeds} run, CI half-width "
                       f"{s['rel_half_width']:.3f} x mean > {precision:g}")
            break
        need = seeds_for(s["sd"] / abs(s["mean"]), precision) if s["n"] >= 2 and s["sd"] > 0 else n + workers
        n = min(max_seeds, max(n + workers, n + (need - s["n"])))
        print(f"ensemble: CI half-width {s['rel_half_width']:.3f} x mean > {precision:g}; running seeds up to "
              f"{first + n - 1}", file=stream)
    report = {
        "kernel_version": KERNEL_VERSION, "n": int(cfg.n), "settings": base, "seeds_requested": seeds,
        "seeds_run": len(rows), "seeds_ok": sum(r["status"] == "ok" for r in rows),
        "failed_seeds": [{"seed": r["seed"], "error": r.get("error")} for r in rows if r["status"] != "ok"],
        "estimator": ESTIMATOR, "estimator_reading": ESTIMATOR_READING, "other_estimator": FINE + " (columns *_fine)",
        "ci_method": T_METHOD, "ci_level": LEVEL, "bootstrap_method": BOOT_METHOD,
        "per_seed": rows, **_summaries(rows), "records_dir": out, "wall_s": time.time() - t0,
        "precision": None if precision is None else {"target_rel_half_width": precision, "max_seeds": max_seeds,
                                                     "on": key, "result": verdict},
    }
    if arm:
        other = {r["seed"]: r for r in (seed_row(out, s) for s in grids[1].runs)}
        report["pair"] = pair_report(rows, other, pair)
    return report


def pair_report(rows, other, pair) -> dict:
    """The paired comparison of the second arm (``pair`` changed) against the first, seed by seed."""
    out = {"changed": pair, "per_seed": [dict(seed=s, **{k: r.get(k) for k in ("ratio_to_eq33", "ratio_to_eq33_fine",
                                                                                 "phi_at_peak_over_phi_init", "status")})
                                         for s, r in sorted(other.items())]}
    for key in ("ratio_to_eq33", "ratio_to_eq33_fine", "phi_at_peak_over_phi_init"):
        x = {r["seed"]: r.get(key) for r in rows if r["status"] == "ok"}
        y = {s: r.get(key) for s, r in other.items() if r["status"] == "ok"}
        d = paired(x, y)
        out[f"diff_{key}"] = {"mean": d["mean"], "ci95": d["ci"], "sd": d["sd"], "n": d["n"],
                              "ratio_of_means": d["ratio_of_means"], "seeds": d["seeds"]}
    out["ci_method"] = d["method"]
    return out


def _f(v, fmt):
    if isinstance(v, (int, float)) and math.isfinite(v):
        return format(v, fmt)
    width = fmt.split(".")[0]
    return "-".rjust(int(width) if width.isdigit() else 1)


def format_report(rep) -> str:
    """The per-seed table and the means with their intervals, as ``granular-fw tensile --seeds`` prints."""
    lines = [f"ensemble at N = {rep['n']} ({rep['kernel_version']}): estimator {rep['estimator']} (T19 section 2.5; "
             "the 10^4-step-window maximum in the *_fine columns)",
             f"{'seed':>5} {'P_max [Pa]':>11} {'P/Eq.33':>8} {'phi_pk/phi_i':>12} | {'fine P/Eq.33':>12} "
             f"{'fine phi':>8} {'wall [s]':>9}  status"]
    for r in rep["per_seed"]:
        lines.append(f"{r['seed']:>5} {_f(r.get('tensile_strength_Pa'), '11.4g')} {_f(r.get('ratio_to_eq33'), '8.3f')} "
                     f"{_f(r.get('phi_at_peak_over_phi_init'), '12.3f')} | {_f(r.get('ratio_to_eq33_fine'), '12.3f')} "
                     f"{_f(r.get('phi_at_peak_fine_over_phi_init'), '8.3f')} {_f(r.get('realization_wall_s'), '9.1f')}  "
                     f"{r['status']}{': ' + str(r['error']) if r.get('error') else ''}")
    for key, name in (("ratio_to_eq33", "P_max / Eq. 33"), ("phi_at_peak_over_phi_init", "phi_peak / phi_init"),
                      ("ratio_to_eq33_fine", "P_max / Eq. 33 (fine)")):
        m, ci, sd = rep[f"mean_{key}"], rep[f"ci95_{key}"], rep[f"sd_{key}"]
        lines.append(f"mean {name} = {_f(m, '.3f')}, 95 % CI [{_f(ci[0], '.3f')}, {_f(ci[1], '.3f')}], "
                     f"s.d. {_f(sd, '.3f')} ({rep['seeds_ok']} seeds ok of {rep['seeds_run']})")
    lines.append(f"CI: {rep['ci_method']}")
    if rep.get("precision"):
        lines.append(f"precision {rep['precision']['target_rel_half_width']:g}: {rep['precision']['result']}")
    if rep.get("pair"):
        p = rep["pair"]
        d = p["diff_ratio_to_eq33"]
        lines.append(f"paired ({p['changed']} minus the base setting, {d['n']} seeds, same states): "
                     f"difference of P_max / Eq. 33 = {_f(d['mean'], '.3f')}, 95 % CI [{_f(d['ci95'][0], '.3f')}, "
                     f"{_f(d['ci95'][1], '.3f')}]; ratio of the means {_f(d['ratio_of_means'], '.3f')}")
    lines.append(f"records: {rep['records_dir']} (rerun the same command to reuse them)")
    return "\n".join(lines)


def predict_ensemble(cfg, pred, seeds, workers=None) -> dict:
    """Before an ensemble runs: its 95 % CI half-width t(0.975, K-1) s_rel / sqrt(K) at K seeds and the
    seeds the preset's target (``presets.CI_TARGETS``) needs, both from the study's seed scatter s_rel at
    this N (``pred["seed_scatter"]``, a few seeds: itself uncertain), and the wall time: ceil(K / workers)
    realizations per worker at the predicted wall time of one (``presets.predict``)."""
    from ..sweep.stats import t_quantile
    from .presets import CI_TARGETS

    workers = int(workers or os.cpu_count() or 1)
    rel = pred.get("seed_scatter")
    target = CI_TARGETS.get(getattr(cfg, "accuracy", None))
    out = {"seeds": seeds, "workers": workers, "seed_scatter": rel, "ci_target": target,
           "wall_s": math.ceil(seeds / workers) * pred["wall_s"], "core_s": seeds * pred["wall_s"]}
    if rel:
        out["ci_half_width"] = t_quantile(0.975, seeds - 1) * rel / math.sqrt(seeds) if seeds > 1 else math.inf
        out["seeds_for_target"] = seeds_for(rel, target) if target else None
    return out


def format_ensemble_prediction(cfg, pred, seeds, workers=None) -> str:
    p = predict_ensemble(cfg, pred, seeds, workers)
    line = (f"  ensemble of {seeds} seeds on {p['workers']} workers: wall time ~{p['wall_s']:.0f} s "
            f"({p['core_s'] / 3600:.2g} core-hours)")
    if p.get("ci_half_width") is not None:
        line += (f"; 95 % CI of mean P_max / Eq. 33 ~ +-{100 * p['ci_half_width']:.0f} % at the study's seed scatter "
                 f"{100 * p['seed_scatter']:.0f} %")
        if p.get("ci_target"):
            line += (f"; the preset's target +-{100 * p['ci_target']:.0f} % needs ~{p['seeds_for_target']} seeds "
                     f"({'met' if p['ci_half_width'] <= p['ci_target'] else 'not met'} by {seeds})")
    return line


def write_json(path, rep) -> None:
    from ..sweep.collect import _clean, atomic_write_json

    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return _clean(v)

    atomic_write_json(path, clean(rep))


def add_arguments(sp) -> None:
    """The ensemble options of ``granular-fw tensile``."""
    sp.add_argument("--seeds", type=int, default=None, metavar="K", help="run K realizations (seeds --seed, "
                    "--seed + 1, ...) on a process pool and report the means with 95 %% CIs; resumable")
    sp.add_argument("--workers", type=int, default=None, help="with --seeds: single-threaded workers (default: one per core)")
    sp.add_argument("--dask", default=None, metavar="local|tcp://HOST:PORT", help="with --seeds: run on dask.distributed")
    sp.add_argument("--precision", type=float, default=None, help="with --seeds: add seeds until the 95 %% CI "
                    "half-width of mean P_max / Eq. 33 is <= this fraction of the mean (e.g. 0.05)")
    sp.add_argument("--max-seeds", type=int, default=None, help="with --precision: stop after this many seeds (default 100)")
    sp.add_argument("--pair", action="append", default=None, metavar="KEY=VALUE", help="with --seeds: stretch the same "
                    f"compressed states again with this setting changed (one of {', '.join(PAIRABLE)}) and report "
                    "the paired difference")


def _pair_values(items):
    from ..sweep.grid import _coerce

    out = {}
    for item in items or ():
        k, sep, v = item.partition("=")
        if not sep or not k:
            raise ValueError(f"--pair takes KEY=VALUE, got {item!r}")
        k = k.strip().replace("-", "_")
        for conv in (int, float):
            try:
                v = conv(v)
                break
            except ValueError:
                continue
        out[k] = _coerce(k, v, "--pair")
    return out


def run_from_cli(args, cfg) -> int:
    """``granular-fw tensile --seeds K ...`` (the hook of ``protocol.cli``)."""
    if args.max_seeds is not None and args.precision is None:
        raise ValueError("--max-seeds needs --precision")
    out = records_dir(args.json or args.out)
    rep = run_ensemble(cfg, args.seeds, workers=args.workers, dask=args.dask, out=out, precision=args.precision,
                       max_seeds=args.max_seeds, pair=_pair_values(args.pair), checkpoint_every=args.checkpoint_every)
    print(format_report(rep), flush=True)
    if args.json:
        write_json(args.json, rep)
        print(f"wrote {args.json}")
    return 0 if rep["seeds_ok"] else 1

