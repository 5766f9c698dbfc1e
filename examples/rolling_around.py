"""Roll one ice monomer around another: monomer 1 starts spinning at 3e8 rad/s in contact with a
monomer at rest; friction turns the spin into rolling around its partner (JKR-DT pointers), and the
rolling and sliding springs dissipate the spin energy.

    python examples/rolling_around.py             # prints angle and ledger, writes rolling_around.png
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import granular_fw as gf
from granular_fw.observe.ledger import EnergyLedger

model = gf.JKRDominikTielens(material="ice")
r0 = model.radius
ledger = EnergyLedger(every=100)
sim = gf.Simulation([[0, 0, 0], [2 * r0, 0, 0]], spins=[[0, 0, 0], [0, 0, 3e8]], model=model,
                    contacts=[(0, 1)], observers=[ledger])
angle = []
for _ in range(200):
    sim.run(100)
    d = sim.x[1] - sim.x[0]
    angle.append(np.arctan2(d[1], d[0]))
angle = np.degrees(np.unwrap(angle))

e = sim.energies()
print(f"after {sim.time * 1e9:.0f} ns the line of centres turned {angle[-1]:.0f} deg; contact held: {len(sim.contacts()) == 1}")
print(f"spins now {sim.w[0, 2]:.3g} and {sim.w[1, 2]:.3g} rad/s (started 0 and 3e8)")
for k in ("dissipated_sliding", "dissipated_rolling", "dissipated_damping"):
    print(f"  {k:<20} {e[k]:.3e} J")
print(f"  E_roll = 6 pi^2 gamma r0 xi_crit (T19 Eq. 1) = {model.constants.rolling_energy:.3e} J")

fig, ax = plt.subplots(figsize=(5, 3.5))
ax.plot(np.arange(1, len(angle) + 1) * 100 * sim.dt * 1e9, angle)
ax.set_xlabel("time [ns]")
ax.set_ylabel("angle of the line of centres [deg]")
fig.tight_layout()
fig.savefig("rolling_around.png", dpi=120)
print("wrote rolling_around.png")
