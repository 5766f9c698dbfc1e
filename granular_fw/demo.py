"""Two-monomer collision demo (the main job until the tensile pipeline runs)."""

from __future__ import annotations

import numpy as np


def collision(velocity=1.0, impact_parameter=0.0, steps=20000, material="ice", damping=0.01, every=20):
    """Head-on (or oblique, impact parameter b in r0) collision of two monomers at relative speed
    ``velocity``. Returns (simulation, ledger)."""
    from . import JKRDominikTielens, Simulation
    from .observe.ledger import EnergyLedger

    model = JKRDominikTielens(material=material, damping_coefficient=damping)
    r0 = model.radius
    gap = 0.05 * r0
    x = [[0.0, 0.0, 0.0], [2 * r0 + gap, impact_parameter * r0, 0.0]]
    v = [[0.5 * velocity, 0.0, 0.0], [-0.5 * velocity, 0.0, 0.0]]
    ledger = EnergyLedger(every=every)
    sim = Simulation(x, v, model=model, observers=[ledger])
    sim.run(steps)
    return sim, ledger


def collision_demo(velocity=1.0, impact_parameter=0.0, out="collision.png", steps=20000):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sim, ledger = collision(velocity, impact_parameter, steps)
    a = ledger.as_arrays()
    c = sim.model.constants
    stuck = len(sim.contacts()) == 1
    rel = np.linalg.norm(sim.v[1] - sim.v[0])
    print(f"relative speed {velocity:.3g} m/s, impact parameter {impact_parameter:.3g} r0: "
          f"{'stuck' if stuck else 'bounced'}; final relative speed {rel:.3g} m/s")
    print(f"dissipated normal {a['dissipated_normal'][-1] / (c.critical_force * c.delta_c):.4f} F_c delta_c, "
          f"damping {a['dissipated_damping'][-1] / (c.critical_force * c.delta_c):.4f} F_c delta_c; "
          f"ledger closure {ledger.closure_error():.2e}")
    fig, ax = plt.subplots(figsize=(6, 4))
    t = a["time"] * 1e9
    for k in ("kinetic_translational", "stored_normal", "dissipated_normal", "dissipated_damping", "total"):
        ax.plot(t, a[k] / (c.critical_force * c.delta_c), label=k)
    ax.set_xlabel("time [ns]")
    ax.set_ylabel(r"energy [$F_c\delta_c$]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    return 0
