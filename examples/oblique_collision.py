"""An oblique collision of two spinning ice monomers: where the energy goes (energy ledger).

    python examples/oblique_collision.py          # prints the ledger, writes oblique_collision.png
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger

model = gf.JKRDominikTielens(material="ice")
r0, v = model.radius, 3.0  # relative speed [m/s]
b = 0.8  # impact parameter in units of r0 (contact at centre distance 2 r0)
x = [[-1.05 * r0, -b * r0 / 2, 0], [1.05 * r0, b * r0 / 2, 0]]
ledger = EnergyLedger(every=20)
sim = gf.Simulation(x, [[v / 2, 0, 0], [-v / 2, 0, 0]], spins=[[0, 0, 2e7], [0, 0, 0]], model=model, observers=[ledger])
sim.run(10_000)

e = sim.energies()
print(f"{'stuck' if len(sim.contacts()) else 'separated'} after {sim.time * 1e9:.1f} ns; spins [rad/s]:", sim.w[:, 2])
for k, val in e.items():
    print(f"  {k:<24} {val:11.4e} J")
print(f"ledger closure error {ledger.closure_error():.2e} (Verlet O(dt^2))")

a = ledger.as_arrays()
fig, ax = plt.subplots(figsize=(6, 4))
for k in [k for k in a if k not in ("step", "time", "boundary_work")]:
    if abs(a[k]).max() > 0:
        ax.plot(a["time"] * 1e9, a[k], label=k)
ax.set_xlabel("time [ns]")
ax.set_ylabel("energy [J]")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig("oblique_collision.png", dpi=120)
print("wrote oblique_collision.png")
