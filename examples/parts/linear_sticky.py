"""A new normal part in one file: a linear "sticky" spring, a linearised JKR.

F_N = k delta (attractive when stretched), U_N = k delta^2 / 2; a contact is made at delta >= 0 and
broken at delta < -delta_s, so each make-break cycle loses k delta_s^2 / 2 (the composer books it in
"normal"). k = (6/5) F_c / delta0 is JKR's stiffness at equilibrium, delta_s = ``sticky_range`` x delta_c.
Compose it with any other parts, e.g. with every JKR-DT part but the normal one::

    from granular_fw.contact.compose import compose
    from granular_fw.contact.parts import DTRolling, DTSliding, DTTwisting, Eq5Damping
    StickyDT = compose(LinearSticky, Eq5Damping, DTSliding, DTRolling, DTTwisting, name="sticky_dt")
    sim = gf.Simulation(x, v, model=StickyDT(material="ice", sticky_range=0.5))
"""

from numba import njit

from granular_fw.contact.compose import NormalPart, parameter


@njit
def normal_force(p, delta):
    return p.k_lin * delta


@njit
def normal_energy(p, delta):
    return 0.5 * p.k_lin * delta * delta


@njit
def normal_detaches(p, delta):
    return delta < -p.delta_s


class LinearSticky(NormalPart):
    """F_N = k delta for delta >= -delta_s; no history (its state is the overlap itself)."""

    book_seeded = False  # a seeded contact starts with its spring energy: nothing to book
    fields = {"sticky_range": parameter(1.0)}
    normal_force = staticmethod(normal_force)
    normal_energy = staticmethod(normal_energy)
    normal_detaches = staticmethod(normal_detaches)

    @classmethod
    def stiffness(cls, model):
        c = model.constants
        return 1.2 * c.critical_force / c.delta0

    @classmethod
    def contact_radius(cls, model):
        return model.constants.a0

    @classmethod
    def interaction_range(cls, model):
        return 2.0 * model.radius + model.sticky_range * model.constants.delta_c

    @classmethod
    def param_values(cls, model):
        return dict(k_lin=cls.stiffness(model), delta_s=model.sticky_range * model.constants.delta_c)
