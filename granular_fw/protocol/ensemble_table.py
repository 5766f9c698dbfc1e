"""The finite-size table of issue 25 item 4 from ensemble JSONs (``granular-fw tensile --seeds K --json``, one
per N): ``python -m granular_fw.protocol.ensemble_table FILE.json ... [--target 0.05]`` prints it as markdown
(docs/precision.md, "Finite size and bias")."""

from __future__ import annotations

from ..sweep.stats import seeds_for
from .ensemble import _f


def n_table(paths, target=0.05) -> str:
    """The finite-size table of issue 25 item 4 from ensemble JSONs (one per N, same setting otherwise),
    as markdown: per N the seeds, mean, s.d. and 95 % CI of P_max / Eq. 33 on both estimators and of
    phi_peak / phi_init, the wall time per realization (compression + stretch), the bias of each estimator
    against the largest N (Welch interval of the difference of the means), and the seeds and wall time a
    +-``target`` CI would need at that N (``stats.seeds_for`` at the measured relative s.d.)."""
    import json

    from ..sweep.stats import welch

    reps = []
    for p in paths:
        with open(p) as fh:
            reps.append(json.load(fh))
    reps.sort(key=lambda r: r["n"])
    ref = reps[-1]

    def vals(rep, key):
        return [r[key] for r in rep["per_seed"] if r.get("status") == "ok" and r.get(key) is not None]

    def ci(rep, key):
        m, c = rep.get(f"mean_{key}"), rep.get(f"ci95_{key}") or [None, None]
        return f"{_f(m, '.3f')} [{_f(c[0], '.3f')}, {_f(c[1], '.3f')}]"

    head = ("| N | seeds ok / run | P_max / Eq. 33 (pinned) [95 % CI] | s.d. | fine [95 % CI] | s.d. | "
            "phi_peak / phi_init [95 % CI] | wall per realization [s] | bias vs N = {ref} (pinned) | bias (fine) | "
            f"seeds for +-{target:.0%} | wall for +-{target:.0%} [core-h] |")
    lines = [head.format(ref=ref["n"]), "|" + "---|" * 12]
    for rep in reps:
        m, sd = rep.get("mean_ratio_to_eq33"), rep.get("sd_ratio_to_eq33")
        need = seeds_for(sd / m, target) if isinstance(sd, (int, float)) and isinstance(m, (int, float)) and sd > 0 and m else None
        wall = rep.get("mean_realization_wall_s")
        bias = []
        for key in ("ratio_to_eq33", "ratio_to_eq33_fine"):
            w = welch(vals(ref, key), vals(rep, key))
            bias.append("-" if rep is ref else f"{_f(w['diff'], '+.3f')} [{_f(w['ci'][0], '+.3f')}, {_f(w['ci'][1], '+.3f')}]")
        lines.append(f"| {rep['n']} | {rep['seeds_ok']} / {rep['seeds_run']} | {ci(rep, 'ratio_to_eq33')} | {_f(sd, '.3f')} | "
                     f"{ci(rep, 'ratio_to_eq33_fine')} | {_f(rep.get('sd_ratio_to_eq33_fine'), '.3f')} | "
                     f"{ci(rep, 'phi_at_peak_over_phi_init')} | {_f(wall, '.0f')} | {bias[0]} | {bias[1]} | "
                     f"{need if need else '-'} | {_f(need * wall / 3600 if need and wall else None, '.2f')} |")
    lines.append(f"\nkernel versions: {sorted({r['kernel_version'] for r in reps})}; CI: {ref['ci_method']}; bias: "
                 "Welch interval of the difference of the means (this N minus the largest)")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m granular_fw.protocol.ensemble_table FILE.json ... [--target 0.05]
    import argparse

    ap = argparse.ArgumentParser(prog="python -m granular_fw.protocol.ensemble_table")
    ap.add_argument("files", nargs="+", help="ensemble JSONs of granular-fw tensile --seeds --json, one per N")
    ap.add_argument("--target", type=float, default=0.05, help="relative CI half-width for the seed count column")
    a = ap.parse_args()
    print(n_table(a.files, a.target))
