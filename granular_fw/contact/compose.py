"""Contact laws composed from parts, in the manner of LAMMPS GRANULAR's ``GranularModel``.

A *part* is one sub-model in one of five slots (normal, damping, tangential, rolling, twisting). It
declares, as ClassVars, its switchable ``effect``, its per-contact ``history`` columns by name, its
``dissipation`` and ``stored`` ledger channels and the law ``fields`` (attrs parameters) it needs; it
computes its runtime values in ``param_values(model)`` and gives small ``@njit`` *roles* with a fixed
signature per slot (listed on each slot's base class below). A part is never instantiated.

A *law* is an attrs class that fills the slots::

    @attrs.frozen(kw_only=True)
    class JKRDominikTielens(ComposedContactModel):
        name = "jkr_dt"
        normal, damping, tangential, rolling, twisting = JKRNormal, Eq5Damping, DTSliding, DTRolling, DTTwisting

Its effects, history columns, channels and attrs fields are derived from the parts when the class is
created (bad combinations are refused there), and ``granular_fw.contact.assemble`` writes the one pair
kernel: geometry, the creation overlap, make/break booking, the trapezoid work on breaking, zeroing the
rows, the history and row writes and every ledger booking live there, once. A role is looked up on the
law class first (a subclass may override one sub-kernel by its name, e.g. ``rolling_torque``), then on
the part. The role's attribute name is ``f"{slot}_{role}"`` unless the part's ``names`` says otherwise.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar

import attrs
from numba import njit

from ..materials import Material, derived, material as _preset
from . import scales
from .base import ContactModel, missing_scale
from .columns import OVERLAP_FIELD, POINTER_FIELDS  # here before issue 28 (compose.POINTER_FIELDS still works)

SLOTS = ("normal", "damping", "tangential", "rolling", "twisting")


# ---------------------------------------------------------------- parameters
def nonneg(instance, attribute, value):
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{attribute.name} must be finite and >= 0, got {value!r}")


def parameter(default, validator=nonneg, converter=float, type=float):
    """The spec of one law field a part declares (``Part.fields``); made into an ``attrs.field``."""
    return dict(default=default, validator=validator, converter=converter, type=type)


def _material_converter(value):
    if isinstance(value, str):
        return _preset(value)
    if isinstance(value, Material):
        return value
    raise TypeError(f"material must be a Material or a preset name, got {value!r}")


@njit(inline="always")
def overlap_state(p, delta, x_old):
    return delta


# ---------------------------------------------------------------- parts
class Part:
    """Base of every part. Subclass one of the slot bases below."""

    slot: ClassVar[str] = ""
    #: the effect name that switches the part on or off (``Simulation(effects=...)``)
    effect: ClassVar[str] = ""
    #: own per-contact history columns, by name (zero for a new pair)
    history: ClassVar[tuple] = ()
    #: uses the composer's shared pointer columns (``POINTER_FIELDS``)
    pointers: ClassVar[bool] = False
    #: at most one dissipation and one stored-energy channel
    dissipation: ClassVar[tuple] = ()
    stored: ClassVar[tuple] = ()
    #: law fields the part needs: name -> ``parameter(...)`` spec (added to every law that uses it)
    fields: ClassVar[dict] = {}
    #: law fields passed on to ``granular_fw.materials.derived`` (``model.constants``)
    derived_options: ClassVar[tuple] = ()
    #: role -> attribute name, where it is not f"{slot}_{role}"
    names: ClassVar[dict] = {}
    #: polydisperse scenes (docs/polydisperse.md): each runtime parameter's value for a pair of radii
    #: r_i, r_j is its reference value times (R/R_ref)^a (mu/mu_ref)^b, name -> (a, b), with the reduced
    #: radius R = r_i r_j/(r_i + r_j) and mass mu = m_i m_j/(m_i + m_j) (3a, 2b integers); every
    #: parameter the part gives must be named, (0, 0) where it does not depend on the pair
    pair_scaling: ClassVar[dict] = {}
    #: role -> attribute name of its unequal-sphere form (two extra arguments r_i, r_j), for a role
    #: whose kinematics needs each sphere's own radius (contact points at r_i n_i, r_j n_j)
    pair_roles: ClassVar[dict] = {}

    @classmethod
    def roles(cls) -> tuple:
        return ()

    @classmethod
    def kernel_name(cls, role) -> str:
        return cls.names.get(role, f"{cls.slot}_{role}")

    @classmethod
    def is_null(cls, model) -> bool:
        """True when the part contributes nothing with these values (the scene then leaves it out)."""
        return False

    @classmethod
    def param_values(cls, model) -> dict:
        """name -> float of the runtime parameters its roles read from ``p``."""
        return {}

    @classmethod
    def frequency(cls, model) -> float:
        """Angular frequency [1/s] of its stiffest single-contact mode (0: it bounds no step)."""
        return 0.0

    @classmethod
    def _check(cls):
        pass


class NormalPart(Part):
    """Normal force. ``x`` is the part's state: its one history column, or the overlap itself when it has none.

    Roles: ``state(p, delta, x_old) -> x`` (``x_old = fresh_state`` for a new contact),
    ``force(p, x) -> F_N`` (> 0 repulsive), ``energy(p, x) -> U_N``, ``detaches(p, delta) -> bool``
    (the contact may break in this step), with ``midpoint_rule`` also ``must_detach(p, delta)``, and
    optionally ``friction_load(p, delta, x)``, the load a Coulomb-limited tangential part scales with.
    """

    slot = "normal"
    effect = "normal"
    dissipation = ("normal",)
    stored = ("normal",)
    #: the state a new contact starts its ``state`` iteration from
    fresh_state: ClassVar[float] = 0.0
    #: a contact seeded by ``Simulation(contacts=...)`` books -U_N like one made in a run
    book_seeded: ClassVar[bool] = True
    #: make and break only in a step whose booked residual is >= 0 (the contact exists while its
    #: mid-step overlap is >= 0), always breaking once ``must_detach``; for force jumps at contact
    midpoint_rule: ClassVar[bool] = False

    normal_state = staticmethod(overlap_state)  # a part without history keeps the overlap as its state

    @classmethod
    def roles(cls):
        return ("state", "force", "energy", "detaches") + (("must_detach",) if cls.midpoint_rule else ())

    @classmethod
    def interaction_range(cls, model) -> float:
        """Largest centre distance [m] at which an existing contact still acts."""
        raise NotImplementedError

    @classmethod
    def stiffness(cls, model) -> float:
        """dF_N/d delta at the equilibrium overlap [N/m]."""
        raise NotImplementedError

    @classmethod
    def contact_radius(cls, model) -> float:
        """Contact radius at the equilibrium overlap [m]."""
        raise NotImplementedError

    @classmethod
    def frequency(cls, model):
        return math.sqrt(2.0 * cls.stiffness(model) / model.mass)

    @classmethod
    def collision_time(cls, model) -> float:
        """t_c = sqrt((m0/2) / k_eq) [s], 1/omega_0 of the pair's normal oscillation about equilibrium, k_eq =
        ``stiffness`` (T19 Eq. 6 is this for JKR, its 0.95 rounding 0.9536; the DMT plugin's t_c)."""
        try:
            k = cls.stiffness(model)
        except NotImplementedError:
            raise missing_scale(model, f"{cls.__name__}.stiffness(model) (dF_N/d delta at equilibrium [N/m])",
                                "the collision time t_c = sqrt((m0/2) / k_eq) sets the time step 0.1 t_c and "
                                "the compression rate C_v / t_c") from None
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"{cls.__name__}.stiffness(model) must be a finite stiffness > 0 [N/m], got {k!r}")
        return math.sqrt(0.5 * model.mass / k)

    @classmethod
    def _check(cls):
        if len(cls.history) > 1:
            raise TypeError(f"{cls.__name__}: a normal part keeps at most one history column")


class DampingPart(Part):
    """Normal damping on r = d(delta)/dt (backward difference). Roles: ``force(p, rate)`` (added to F_N),
    ``dissipation(p, rate, rate_old, made, dt)`` (booked per step). History: one column, the last rate."""

    slot = "damping"
    effect = "damping"
    dissipation = ("damping",)

    @classmethod
    def roles(cls):
        return ("force", "dissipation")

    @classmethod
    def _check(cls):
        if len(cls.history) != 1:
            raise TypeError(f"{cls.__name__}: a damping part keeps exactly one history column (the rate)")


class TangentialPart(Part):
    """Tangential force. Two kinds:

    * ``pointers = True`` (W07 pointers, shared with a pointer rolling part): ``yield(p, ni, nj, n) ->
      (ni, nj, excess)``, ``energy(p, ni, nj, n)``, ``force(p, ni, nj, n, d) -> (F_i, T_i, T_j)`` and
      ``excess(p, excess)``, the spring energy of the excess that the trapezoid rule keeps;
    * a spring vector of three history columns: ``spring(p, s, made, n, d, dv, th_i, th_j, dt, load)
      -> (s, F_i, T_i, T_j, dissipated)`` and ``energy(p, s)``.
    """

    slot = "tangential"

    @classmethod
    def roles(cls):
        return ("yield", "energy", "force", "excess") if cls.pointers else ("spring", "energy")

    @classmethod
    def _check(cls):
        if len(cls.history) != (0 if cls.pointers else 3):
            raise TypeError(f"{cls.__name__}: a tangential part keeps pointers or a 3-column spring vector")


class RollingPart(Part):
    """Rolling torque on the shared pointers. Roles: ``yield(p, ni, nj) -> (ni, nj, excess)``,
    ``energy(p, ni, nj)``, ``torque(p, ni, nj)`` (T_i; T_j = -T_i) and ``excess(p, excess)``."""

    slot = "rolling"
    pointers = True

    @classmethod
    def roles(cls):
        return ("yield", "energy", "torque", "excess")

    @classmethod
    def _check(cls):
        if not cls.pointers or cls.history:
            raise TypeError(f"{cls.__name__}: rolling parts work on the shared pointers only")


class TwistingPart(Part):
    """Twisting torque on the twist angle phi (one history column; phi += (th_i - th_j).n each step).
    Roles: ``yield(p, phi) -> phi``, ``energy(p, phi)``, ``torque(p, phi)`` (T_i = -torque n) and
    ``dissipation(p, phi, clipped)``."""

    slot = "twisting"

    @classmethod
    def roles(cls):
        return ("yield", "energy", "torque", "dissipation")

    @classmethod
    def _check(cls):
        if len(cls.history) != 1:
            raise TypeError(f"{cls.__name__}: a twisting part keeps exactly one history column (the angle)")


_SLOT_BASE = dict(normal=NormalPart, damping=DampingPart, tangential=TangentialPart, rolling=RollingPart,
                  twisting=TwistingPart)


# ---------------------------------------------------------------- the law
@attrs.frozen(kw_only=True)
class ComposedContactModel(ContactModel):
    """A contact law assembled from parts: set the slots (part classes, or None) as plain class attributes.

    Parameters
    ----------
    material : Material or preset name ("ice", "silicate")
    (plus the fields the parts declare)
    """

    normal: ClassVar = None
    damping: ClassVar = None
    tangential: ClassVar = None
    rolling: ClassVar = None
    twisting: ClassVar = None
    uses_relative_velocity: ClassVar[bool] = True  # the creation overlap and the breaking work read dv

    material: Material = attrs.field(default="ice", converter=_material_converter)
    _constants: object = attrs.field(init=False, repr=False, eq=False, alias="_constants")

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.normal is None:
            return  # an abstract intermediate
        parts = cls.parts()
        for slot, part in parts.items():
            if not (isinstance(part, type) and issubclass(part, _SLOT_BASE[slot])):
                raise TypeError(f"{cls.__name__}.{slot} = {part!r} is not a {_SLOT_BASE[slot].__name__}")
            part._check()
            if len(part.dissipation) > 1 or len(part.stored) > 1:
                raise TypeError(f"{part.__name__}: a part books at most one dissipation and one stored channel")
        effects = ("normal",) + tuple(p.effect for s, p in parts.items() if s != "normal")
        history = (POINTER_FIELDS if any(p.pointers for p in parts.values()) else ())
        for slot in ("tangential", "rolling", "twisting"):
            history += parts[slot].history if slot in parts else ()
        history += (OVERLAP_FIELD,) + parts["normal"].history + (parts["damping"].history if "damping" in parts else ())
        declared = dict(effects=effects, history_fields=history,
                        dissipation_channels=sum((p.dissipation for p in parts.values()), ()),
                        stored_channels=sum((p.stored for p in parts.values()), ()))
        for what, names in declared.items():
            if len(set(names)) != len(names):
                raise TypeError(f"{cls.__name__}: duplicate {what} {names}")
            setattr(cls, what, names)
        if "tangential" in parts and not parts["tangential"].pointers:
            _require(cls, "normal", "friction_load", parts["tangential"])
        for slot, part in parts.items():
            for role in part.roles():
                _require(cls, slot, role, part)
        _expose(cls, parts)
        _inject_fields(cls, parts)

    @classmethod
    def parts(cls) -> dict:
        """slot -> part class, for the filled slots."""
        return {s: getattr(cls, s) for s in SLOTS if getattr(cls, s) is not None}

    @classmethod
    def kernel(cls, slot, role):
        """The @njit function for ``role`` of the part in ``slot``: overridden on the law (or a subclass
        below the class that set the slot) by its attribute name, else the part's own."""
        part = getattr(cls, slot)
        name = part.kernel_name(role)
        for c in cls.__mro__:
            if name in vars(c):
                return vars(c)[name].__func__ if isinstance(vars(c)[name], staticmethod) else vars(c)[name]
            if slot in vars(c):
                break
        fn = getattr(part, name, None)
        if fn is None:
            raise TypeError(f"{part.__name__} has no {name!r} (the {role!r} role of a {slot} part)")
        return fn

    def __attrs_post_init__(self):
        cls = type(self)
        missing = [f for p in cls.parts().values() for f in p.fields if f not in attrs.fields_dict(cls)]
        if missing:
            raise TypeError(f"decorate {cls.__name__} with @attrs.frozen(kw_only=True): its parts declare {missing}")
        opts = {o: getattr(self, o) for p in cls.parts().values() for o in p.derived_options}
        object.__setattr__(self, "_constants", derived(self.material, **opts))

    @property
    def constants(self):
        """The material's derived constants (``granular_fw.materials.derived``)."""
        return self._constants

    @property
    def radius(self):
        return self.material.radius

    @property
    def mass(self):
        return self.constants.mass

    def interaction_range(self):
        return self.normal.interaction_range(self)

    def default_dt(self):
        """0.1 t_c, t_c this law's own (``collision_time``)."""
        return 0.1 * self.collision_time()

    def max_stable_dt(self):
        """1/omega of the stiffest mode any part declares (velocity Verlet needs omega dt < 2)."""
        return 1.0 / max(p.frequency(self) for p in self.parts().values())

    # --- the protocol's scales, from the parts (contact/scales.py measures them on the law's own roles) ---
    def collision_time(self):
        """t_c of the normal part: sqrt((m0/2) / k_eq) (``NormalPart.collision_time``)."""
        return self.normal.collision_time(self)

    def rolling_barrier_energy(self) -> float | None:
        """E_roll = (pi/2) r0 F_roll [J], F_roll the rolling part's yield force read from its torque role
        (``scales.rolling_barrier``; T19 Eq. 1 for the W07 spring), or None without a yielding rolling part."""
        return scales.rolling_barrier(self)

    def network_sound_speed(self, phi):
        """T19 Eq. 10 with this law's own rolling barrier: c_s,eff = sqrt(E_roll / (rho r0^3)) phi."""
        e = self.rolling_barrier_energy()
        if e is None:
            raise missing_scale(self, "network_sound_speed(phi) [m/s]",
                                "T19 Eq. 10 takes the barrier of the network's softest restructuring mode, "
                                "rolling, and this law has no rolling part that yields; the tensile protocol "
                                "needs c_s,eff for v_b, the compression cap and the relax length")
        return math.sqrt(e / (self.density * self.radius**3)) * phi

    def contact_breaking_energy(self):
        """The work to pull one contact apart from equilibrium along the normal part's roles [J]
        (``scales.pull_off``), or None where the normal part has no attraction."""
        got = scales.pull_off(self)
        return None if got is None else got[0]

    def pull_off_force(self) -> float | None:
        """The largest attraction along that path [N] (JKR: F_c), or None."""
        got = scales.pull_off(self)
        return None if got is None else got[1]

    def param_values(self):
        r0 = self.radius
        values = dict(r0=r0, contact_distance_sq=(2.0 * r0) ** 2)
        for part in self.parts().values():
            for key, value in part.param_values(self).items():
                if key in values and values[key] != value:
                    raise ValueError(f"parameter {key!r} of {part.__name__} clashes with another part's")
                values[key] = value
        return values

    def null_effects(self) -> frozenset:
        """Effects whose part contributes nothing with this law's values (e.g. damping at k_n = 0)."""
        return frozenset(p.effect for s, p in self.parts().items() if s != "normal" and p.is_null(self))

    def build_pair_kernel(self, effects, ledger=True, polydisperse=False):
        from .assemble import build_pair

        ptype = pair_params_type(self, effects) if polydisperse else None
        return build_pair(type(self), self.check_effects(effects), bool(ledger), ptype)

    def build_energy_kernel(self, effects, polydisperse=False):
        from .assemble import build_energy

        ptype = pair_params_type(self, effects) if polydisperse else None
        return build_energy(type(self), self.check_effects(effects), ptype)

    def describe(self) -> str:
        parts = ", ".join(f"{s}={p.__name__}" for s, p in self.parts().items())
        return super().describe()[:-1] + f"; {parts})"


def pair_params_type(model, effects):
    """The parameter class of ``model`` after checking that every enabled part scales each parameter it
    gives (``Part.pair_scaling``): a polydisperse kernel is never built on a guess."""
    values = model.param_values()
    on = [p for s, p in type(model).parts().items() if p.effect in model.check_effects(effects)]
    for part in on:
        missing = sorted(set(part.param_values(model)) - set(part.pair_scaling))
        if missing:
            raise TypeError(f"{part.__name__} cannot run a polydisperse scene: declare how its parameters "
                            f"{missing} scale with the pair's reduced radius and mass in {part.__name__}.pair_scaling "
                            "(docs/polydisperse.md), or give all monomers one radius")
    return type(model.params()) if values else None


def _require(cls, slot, role, user):
    try:
        cls.kernel(slot, role)
    except TypeError as err:
        raise TypeError(f"{cls.__name__}: {user.__name__} needs the {role!r} role of the {slot} part: {err}") from None


def _expose(cls, parts):
    """Each role's kernel is reachable as a staticmethod of the law (``JKRDominikTielens.jkr_root``)."""
    for slot, part in parts.items():
        if slot not in vars(cls):
            continue
        optional = ("friction_load",) if slot == "normal" and hasattr(part, part.kernel_name("friction_load")) else ()
        for role in part.roles() + optional:
            name = part.kernel_name(role)
            if name not in vars(cls):
                setattr(cls, name, staticmethod(cls.kernel(slot, role)))


def _inject_fields(cls, parts):
    """The parts' fields become attrs fields of the law (before ``@attrs.frozen`` reads the class)."""
    have = set(vars(cls).get("__annotations__", {}))
    for base in cls.__mro__[1:]:
        if "__attrs_attrs__" in vars(base):
            have |= {a.name for a in base.__attrs_attrs__}
    new = {}
    for part in parts.values():
        for fname, spec in part.fields.items():
            if fname not in have and fname not in new:
                spec = dict(spec)
                new[fname] = spec.pop("type")
                setattr(cls, fname, attrs.field(**spec))
    if new:
        cls.__annotations__ = {**new, **vars(cls).get("__annotations__", {})}


@functools.cache
def compose(normal, damping=None, tangential=None, rolling=None, twisting=None, *, name=""):
    """A law class from parts, one per structure (so one compile): ``compose(JKRNormal, tangential=DTSliding)``."""
    slots = dict(normal=normal, damping=damping, tangential=tangential, rolling=rolling, twisting=twisting)
    label = "_".join(p.__name__ for p in slots.values() if p is not None)
    cls = type(f"Composed_{label}", (ComposedContactModel,), dict(slots, name=name, __module__=__name__))
    return attrs.frozen(kw_only=True)(cls)
