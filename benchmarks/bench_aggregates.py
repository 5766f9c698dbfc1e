"""Timing of the aggregate generators, and the figures of docs/aggregates.md.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_aggregates.py                 # timing table, N = 2^10 ... 2^16
    PYTHONPATH=. .venv/bin/python benchmarks/bench_aggregates.py --figures docs/img   # + the docs figures

Times are wall-clock seconds of ``generate_bcca`` / ``generate_bpca`` on one core (numba runs serially),
after a warm-up call that pays the JIT compile; each size runs ``--repeats`` seeds and the table shows the
median and the slowest. The issue's targets: N = 16384 <= 5 s and N = 65536 <= 20 s for BCCA.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from granular_fw.aggregates import generate_bcca, generate_bpca, radius_of_gyration  # noqa: E402

TARGETS = {16384: 5.0, 65536: 20.0}


def time_generator(gen, n: int, repeats: int, radius: float):
    times, rgs = [], []
    for seed in range(repeats):
        t = time.perf_counter()
        agg = gen(n, radius, seed=seed)
        times.append(time.perf_counter() - t)
        rgs.append(radius_of_gyration(agg.positions) / radius)
    return times, rgs


def timing_table(sizes, repeats: int, bpca: bool) -> str:
    t = time.perf_counter()
    generate_bcca(16, 1e-7, seed=0)
    generate_bpca(16, 1e-7, seed=0)
    compile_s = time.perf_counter() - t
    rows = [
        "| N | BCCA median [s] | BCCA max [s] | target [s] | mean R_g/r0 |" + (" BPCA median [s] |" if bpca else ""),
        "|---:|---:|---:|---:|---:|" + ("---:|" if bpca else ""),
    ]
    for n in sizes:
        times, rgs = time_generator(generate_bcca, n, repeats, 1e-7)
        row = (
            f"| {n} | {statistics.median(times):.4f} | {max(times):.4f} | {TARGETS.get(n, float('nan')):g} | "
            f"{np.mean(rgs):.1f} |"
        )
        if bpca:
            bt, _ = time_generator(generate_bpca, n, max(1, repeats // 2), 1e-7)
            row += f" {statistics.median(bt):.3f} |"
        rows.append(row.replace("| nan |", "| - |"))
        print(rows[-1], file=sys.stderr, flush=True)  # progress; the table goes to stdout at the end
    head = (
        f"{platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numba {__import__('numba').__version__}, NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}, "
        f"{repeats} seeds per size, first-call JIT compile (or cache load) {compile_s:.2f} s"
    )
    return head + "\n\n" + "\n".join(rows)


def figures(outdir: str, seeds: int = 10, reference_seeds: int = 200) -> None:
    """docs/img: bcca_16384.png, bcca_fractal_fit.png, aggregates_neighbours.png, aggregates_bpca_16384.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granular_fw.aggregates import cluster_size_samples, fractal_fit, neighbour_counts, power_law_slope
    from granular_fw.aggregates.render import plot_fractal_fit, plot_neighbour_counts, render_aggregate

    os.makedirs(outdir, exist_ok=True)
    agg = generate_bcca(16384, "0.1um", seed=3, material="ice")
    plt.close(render_aggregate(agg, os.path.join(outdir, "bcca_16384.png"), size_px=1800))
    bp = generate_bpca(16384, "0.1um", seed=3, material="ice")
    plt.close(render_aggregate(bp, os.path.join(outdir, "aggregates_bpca_16384.png"), size_px=1000, dpi=130))

    ens = [generate_bcca(16384, 1e-7, seed=s) for s in range(seeds)]
    fit = fractal_fit(ens, n_min=256, n_max=16384, n_bootstrap=1000)
    full = fractal_fit(ens, n_min=2, n_max=16384)
    sub = fractal_fit(ens, n_min=256, n_max=4096, n_bootstrap=1000)
    pooled = {}
    for a in ens:
        for m, v in cluster_size_samples(a).items():
            pooled.setdefault(m, []).append(v)
    samples = {m: np.concatenate(v) for m, v in pooled.items()}
    title = f"BCCA, {seeds} seeds of N = 16384 (all sub-clusters): fit over N = 256 ... 16384"
    plt.close(plot_fractal_fit(fit, os.path.join(outdir, "bcca_fractal_fit.png"), full=full, samples=samples, title=title))
    print(f"fit 256..16384: {fit}")
    print(f"fit 256..4096:  {sub}")
    print("local D:", ", ".join(f"{a}->{b}: {d:.3f}" for a, b, d in zip(full.sizes[:-1], full.sizes[1:], full.local_D)))
    # a larger ensemble, printed only, to show where the 10-seed estimate should converge
    big = ens + [generate_bcca(16384, 1e-7, seed=s) for s in range(seeds, reference_seeds)]
    print(f"reference, {reference_seeds} seeds, 256..16384: {fractal_fit(big, 256, 16384, n_bootstrap=200)}")
    print(f"reference, {reference_seeds} seeds, 256..4096:  {fractal_fit(big, 256, 4096, n_bootstrap=200)}")
    ref = fractal_fit(big, 2, 16384)
    print("reference local D:", ", ".join(f"{a}->{b}: {d:.3f}" for a, b, d in zip(ref.sizes[:-1], ref.sizes[1:], ref.local_D)))

    r = np.geomspace(1.0, 400.0, 48)
    counts = np.mean([neighbour_counts(a.positions / a.radius, r) for a in ens[:3]], axis=0)
    slope = power_law_slope(r, counts, 4.0, 16.0)
    plt.close(
        plot_neighbour_counts(
            r, counts, os.path.join(outdir, "aggregates_neighbours.png"), label="BCCA N = 16384 (3 seeds)",
            title=f"N(r < r_in), isolated BCCA: slope {slope:.2f} over 4-16 r0",
        )
    )
    print(f"N(r<r_in) slope over 4..16 r0: {slope:.3f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[1 << k for k in range(10, 17)])
    p.add_argument("--repeats", type=int, default=5, help="seeds per size")
    p.add_argument("--no-bpca", action="store_true", help="skip the BPCA column")
    p.add_argument("--figures", metavar="DIR", default=None, help="also write the docs figures into DIR")
    args = p.parse_args(argv)
    print(timing_table(args.sizes, args.repeats, not args.no_bpca))
    if args.figures:
        figures(args.figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
