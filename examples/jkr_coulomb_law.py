"""A new law from existing parts, in one file: JKR adhesion with Coulomb friction.

granular_fw's JKR normal force, Eq. 5 damping and Dominik-Tielens rolling and twisting, with the
Coulomb-limited Mindlin spring of the third-party DMT plugin in place of DT's sliding pointers:
k_t = 8 G* a0 (the same stiffness as DT's k_s), |k_t s| <= mu |F_N + 2 F_c| (Thornton & Yin 1991).
Nothing is written but the slots; effects, history, ledger channels and the fields (material,
damping_coefficient, friction_coefficient, twist_shear) come from the parts.

    python examples/jkr_coulomb_law.py        # an oblique collision at 3 m/s, JKR-DT and JKR-Coulomb side by side
"""

from typing import ClassVar

import attrs
import numpy as np

import granular_fw as gf
from granular_fw.contact.compose import ComposedContactModel
from granular_fw.contact.parts import DTRolling, DTTwisting, Eq5Damping, JKRNormal
from granular_fw.observe.ledger import EnergyLedger
from granular_fw_dmt.model import MindlinCoulomb


@attrs.frozen(kw_only=True)
class JKRCoulomb(ComposedContactModel):
    """JKR + Eq. 5 damping + Mindlin/Coulomb sliding + DT rolling and twisting."""

    name: ClassVar[str] = "jkr_coulomb"
    normal = JKRNormal
    damping = Eq5Damping
    tangential = MindlinCoulomb
    rolling = DTRolling
    twisting = DTTwisting


def collide(model, steps=3000, speed=1.0):
    """The contract suite's oblique, spinning two-monomer collision, with an energy ledger."""
    r0 = model.radius
    x = [[-0.93 * r0, -0.4 * r0, 0.0], [0.93 * r0, 0.4 * r0, 0.0]]
    v = np.array([[0.5, 0.0, 0.1], [-0.5, 0.0, -0.1]]) * speed
    w = np.array([[0.0, 0.2, 1.0], [0.3, -0.5, 0.0]]) * speed / r0
    sim = gf.Simulation(x, v, w, model=model, observers=[EnergyLedger(every=10)])
    return sim.run(steps)


if __name__ == "__main__":
    for law in (gf.JKRDominikTielens(material="ice"), JKRCoulomb(material="ice", friction_coefficient=0.3)):
        sim = collide(law, speed=3.0)  # fast enough to slide
        lost = ", ".join(f"{k[11:]} {v:.2e}" for k, v in sim.energies().items() if k.startswith("dissipated_"))
        print(f"{type(law).__name__:<18} contacts {len(sim.contacts())}, dissipated [J]: {lost}; "
              f"ledger closure {sim.observers[0].closure_error():.1e}")
