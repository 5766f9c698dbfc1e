"""Change one effect of JKR-DT in a script: a 10x softer rolling spring (same critical rolling
displacement, so E_roll drops 10x). Subclass, override the two rolling sub-kernels, pass the instance
to Simulation: nothing is registered. A monomer given a small spin against its partner rocks on the
rolling spring (below the yield point); the softer law rocks sqrt(10) times slower.

    python examples/custom_rolling_law.py         # prints the comparison, writes custom_rolling_law.png
"""

import attrs
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numba import njit

import granular_fw as gf
from granular_fw.contact.vec import add, cross, dot, scale

SOFT = 0.1  # rolling stiffness factor


@njit
def soft_rolling_torque(p, ni, nj):
    """T_r,i = -SOFT k_r R^2 (n_i x n_j)."""
    return scale(-SOFT * p.k_r * p.reduced_radius**2, cross(ni, nj))


@njit
def soft_rolling_energy(p, ni, nj):
    """U_r = SOFT k_r |R (n_i + n_j)|^2 / 2 (the torque above is its gradient)."""
    s = add(ni, nj)
    return 0.5 * SOFT * p.k_r * p.reduced_radius**2 * dot(s, s)


@attrs.frozen(kw_only=True)
class SoftRollingJKR(gf.JKRDominikTielens):
    rolling_torque = staticmethod(soft_rolling_torque)
    rolling_energy = staticmethod(soft_rolling_energy)


fig, ax = plt.subplots(figsize=(5.5, 3.5))
for model in (gf.JKRDominikTielens(material="ice"), SoftRollingJKR(material="ice")):
    r0, c = model.radius, model.constants
    sim = gf.Simulation([[0, 0, 0], [2 * r0, 0, 0]], spins=[[0, 0, 0], [0, 0, 1e6]], model=model, contacts=[(0, 1)])
    rel = []
    for _ in range(3000):
        sim.run(1)
        rel.append(sim.w[1, 2] - sim.w[0, 2])  # relative spin: the rolling mode
    crossings = np.nonzero(np.diff(np.sign(rel)))[0]
    period = 2 * np.mean(np.diff(crossings)) * sim.dt
    k_r = c.k_roll * (SOFT if isinstance(model, SoftRollingJKR) else 1.0)
    predicted = 2 * np.pi * np.sqrt(c.moment_of_inertia / (2 * k_r * c.reduced_radius**2))
    print(f"{type(model).__name__:<18} rolling period {period * 1e9:6.2f} ns "
          f"(2 pi sqrt(I / (2 k_r R^2)) = {predicted * 1e9:6.2f} ns)")
    ax.plot(np.arange(1, 3001) * sim.dt * 1e9, np.array(rel) / 1e6, label=type(model).__name__)
ax.set_xlabel("time [ns]")
ax.set_ylabel("relative spin [1e6 rad/s]")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig("custom_rolling_law.png", dpi=120)
print("wrote custom_rolling_law.png")
