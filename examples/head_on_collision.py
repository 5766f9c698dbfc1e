"""Head-on collisions of two ice monomers (JKR-DT): stick or bounce, and the restitution coefficient.

    python examples/head_on_collision.py          # prints a table, writes head_on_collision.png
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import granular_fw as gf

model = gf.JKRDominikTielens(material="ice")
r0 = model.radius
speeds = [0.5, 1, 2, 4, 8, 16, 32]  # relative speed [m/s]
restitution = []
for v in speeds:
    sim = gf.Simulation([[-1.01 * r0, 0, 0], [1.01 * r0, 0, 0]], [[v / 2, 0, 0], [-v / 2, 0, 0]], model=model)
    sim.run(4000)  # ~40 t_c: long after a bounce or the first oscillations of a stuck pair
    v_out = sim.v[1, 0] - sim.v[0, 0]  # > 0: flying apart
    restitution.append(v_out / v if not len(sim.contacts()) else 0.0)
    print(f"v = {v:5.1f} m/s: {'stuck  ' if len(sim.contacts()) else 'bounced'}  e = {restitution[-1]:.3f}")

fig, ax = plt.subplots(figsize=(5, 3.5))
ax.semilogx(speeds, restitution, "o-")
ax.set_xlabel("relative impact speed [m/s]")
ax.set_ylabel("coefficient of restitution")
ax.set_title("head-on collision, ice r0 = 0.1 um (JKR-DT)")
fig.tight_layout()
fig.savefig("head_on_collision.png", dpi=120)
print("wrote head_on_collision.png")
