"""Pull a relaxed pair of ice monomers apart: normal force against separation (JKR hysteresis),
maximal tensile force F_c = 3 pi gamma R and breaking at 2 r0 + delta_c. With the granular-fw-dmt
plugin installed, the DMT law (F_a = 4 pi gamma R, breaking at contact) is drawn for comparison.

    python examples/pull_off.py                   # prints F_max / F_c, writes pull_off.png
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import granular_fw as gf

models = {"jkr_dt": gf.JKRDominikTielens(material="ice", damping_coefficient=0.0)}
if "dmt_mindlin" in gf.available("contact_models"):
    models["dmt_mindlin"] = gf.get_class("contact_models", "dmt_mindlin")(material="ice", damping_ratio=0.0)

fig, ax = plt.subplots(figsize=(5.5, 4))
f_c = gf.derived(gf.material("ice")).critical_force
for name, model in models.items():
    r0, v = model.radius, 20.0  # separation speed [m/s], above what the adhesion can stop
    d0 = 2 * r0 - getattr(model, "equilibrium_overlap", model.constants.delta0)  # relaxed pair
    sim = gf.Simulation([[0, 0, 0], [d0, 0, 0]], [[-v / 2, 0, 0], [v / 2, 0, 0]], model=model, contacts=[(0, 1)],
                        dt=model.default_dt() / 20)  # fine steps: the stretch lasts ~ 0.5 t_c
    sim.prime()
    gap, force = [], []
    while len(sim.contacts()):
        gap.append(np.linalg.norm(sim.x[1] - sim.x[0]) - 2 * r0)
        force.append(sim.f[1, 0])  # force on 1 along +x (away from 0): > 0 repulsive
        sim.run(1)
    reach = model.interaction_range() - 2 * r0
    print(f"{name}: max tensile force {-min(force) / f_c:.3f} F_c (JKR), last contact at d - 2 r0 = "
          f"{gap[-1] * 1e9:.3f} nm (interaction range 2 r0 + {reach * 1e9:.3f} nm)")
    ax.plot(np.array(gap) * 1e9, np.array(force) / f_c, ".-", ms=3, label=name)
ax.axhline(0, color="k", lw=0.5)
ax.set_xlabel("d - 2 r0 [nm]")
ax.set_ylabel("normal force / F_c (JKR)")
ax.legend()
fig.tight_layout()
fig.savefig("pull_off.png", dpi=120)
print("wrote pull_off.png")
