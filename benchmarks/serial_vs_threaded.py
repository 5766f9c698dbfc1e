"""N = 1024 benchmark scene: the serial build against the threaded build on 1 and 2 threads (wall time,
best of 3 x 2000 steps), and that both give bitwise the same trajectory.

    PYTHONPATH=. .venv/bin/python benchmarks/serial_vs_threaded.py
"""
import sys, time
sys.path.insert(0, __import__("os").path.dirname(__import__("os").path.abspath(__file__)))
import numba, numpy as np
import bench_engine as be
import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger
from granular_fw.observe.virial import VirialStress
for n in (1024,):
    agg = be.relaxed_aggregate(n)
    L = float(agg["L"])
    res = {}
    for label, par, thr in (("serial", False, 1), ("threaded 1", True, 1), ("threaded 2", True, 2), ("serial again", False, 1)):
        sim = gf.Simulation(agg["x"], velocities=agg["v"], spins=agg["w"], model=be.make_model(),
                            boundary=gf.MovingPeriodic((L, L, L), boundary_speed=be.BOUNDARY_SPEED, axis=0),
                            observers=[EnergyLedger(every=500), VirialStress(every=500)], threads=thr,
                            contacts=agg["pairs"], parallel=par)
        sim.run(500)
        best = 1e9
        for rep in range(3):
            t = time.perf_counter(); sim.run(2000); dtw = time.perf_counter() - t
            best = min(best, dtw)
        res[label] = (best, sim.x.copy())
        print(f"N={n} {label:13s}: {best / (n * 2000) * 1e9:6.1f} ns/particle-step (wall, best of 3 x 2000 steps)", flush=True)
    print("serial == threaded 2 bitwise:", np.array_equal(res["serial"][1], res["threaded 2"][1]))
