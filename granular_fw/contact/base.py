"""Abstract contact model.

A ContactModel is a frozen attrs class of physical parameters (SI) plus small ``@njit`` kernels. Most
laws are composed from parts (``granular_fw.contact.compose``), which write both kernels below; a law
may also subclass ContactModel directly and write them itself.
The engine asks it for a *pair kernel* specialised to the effects a scene enables and inlines it into
the compiled step (closure specialisation, as LIGGGHTS does with templates). Parameter *values* travel
as a runtime NamedTuple (``params()``), so changing them never recompiles.

Pair-kernel contract (all arguments positional, SI units)::

    touching_new = pair(p, k, touching, hist, dx, dy, dz, dvx, dvy, dvz,
                        thix, thiy, thiz, thjx, thjy, thjz, dt, fc, ti, tj, diss, row)

* ``k``: row of this pair in the per-pair arrays; ``touching``: 0 apart, 1 in contact, 2 create now.
* ``dx..dz``: minimum-image separation x_i - x_j; ``dv..``: v_i - v_j of the image actually used.
* ``th..``: rotation vectors omega*dt of i and j during this step (body-fixed history rotates by them).
* The kernel writes the force on i to ``fc[k]`` (the force on j is its negative) and the torques on i
  and j to ``ti[k]``, ``tj[k]``; it adds dissipated energy per channel to ``diss[row, :]``.

Energy-kernel contract: ``energy(p, k, hist, dx, dy, dz, out)`` adds the stored energy of the
touching pair k per ``stored_channels`` to ``out``.
"""

from __future__ import annotations

import abc
import collections
import functools
import hashlib
import math
from typing import ClassVar

import attrs


class MissingScaleError(NotImplementedError, ValueError):
    """A contact law gives no value for a scale a protocol needs (t_c, c_s,eff, ...); the message names the
    method to write. A ValueError too, so the command line reports it as a setting it cannot run, not a bug."""


def missing_scale(law, method: str, why: str) -> MissingScaleError:
    return MissingScaleError(
        f"{type(law).__name__} gives no {method}: {why}. Write {method} "
        f"(docs/write_a_contact_law.md, 'The protocol's scales'), or run another law")


class ContactModel(abc.ABC):
    """Base of every contact law. Subclass it (attrs frozen), declare the ClassVars, implement the
    abstract methods. See ``docs/write_a_contact_law.md``."""

    #: registry key
    name: ClassVar[str] = ""
    #: effects the model can switch on or off (``normal`` is always required)
    effects: ClassVar[tuple[str, ...]] = ("normal",)
    #: named per-contact history columns (zero-initialised, carried across neighbour rebuilds)
    history_fields: ClassVar[tuple[str, ...]] = ()
    #: cumulative dissipation channels booked by the pair kernel
    dissipation_channels: ClassVar[tuple[str, ...]] = ()
    #: stored-energy channels reported by the energy kernel
    stored_channels: ClassVar[tuple[str, ...]] = ()
    #: whether the pair kernel reads the relative velocity (the engine skips it otherwise)
    uses_relative_velocity: ClassVar[bool] = False

    # --- physical scales the engine needs -------------------------------------------------------
    @property
    @abc.abstractmethod
    def radius(self) -> float:
        """Monomer radius [m] (monodisperse)."""

    @property
    @abc.abstractmethod
    def mass(self) -> float:
        """Monomer mass [kg]."""

    @property
    def moment_of_inertia(self) -> float:
        """Solid sphere, I = (2/5) m r^2 [kg m^2]."""
        return 0.4 * self.mass * self.radius**2

    @abc.abstractmethod
    def interaction_range(self) -> float:
        """Largest centre distance [m] at which an existing contact still acts."""

    @abc.abstractmethod
    def default_dt(self) -> float:
        """Recommended time step [s]."""

    @abc.abstractmethod
    def max_stable_dt(self) -> float:
        """Upper bound on dt [s]; the integrator refuses larger steps."""

    # --- scales the protocols need (granular_fw.protocol: the tensile job) -------------------------
    # A law that runs ``granular-fw tensile --model NAME`` gives network_sound_speed (and collision_time
    # unless t_c = 10 default_dt); the predictions are optional (None: the results and plots then carry no
    # reference line and no ratio). ``phi`` may be an array (the plots pass one).
    @property
    def density(self) -> float:
        """Material density of a monomer, rho0 = m0 / ((4/3) pi r0^3) [kg m^-3]."""
        return self.mass / (4.0 / 3.0 * math.pi * self.radius**3)

    def collision_time(self) -> float:
        """The contact time scale t_c [s]: the compression rate is C_v / t_c (K13b), and the shipped laws
        step at dt = 0.1 t_c. Default: 10 ``default_dt()``, that relation read backwards (override it)."""
        return 10.0 * self.default_dt()

    def network_sound_speed(self, phi) -> float:
        """Effective sound speed c_s,eff [m/s] of a contact network of these monomers at filling factor
        ``phi``: the default stretching speed is a fraction of it, and the compression face, the relax
        length and the refusal of a dynamic stretch are measured in it. A law should err slow (a scale too
        fast would call a dynamic run quasi-static; one too slow only costs steps)."""
        raise missing_scale(self, "network_sound_speed(phi) [m/s]",
                            "the tensile protocol needs it for v_b, the compression cap and the relax length")

    def contact_breaking_energy(self) -> float | None:
        """The work to pull one contact apart from equilibrium [J] (JKR-DT: 1.54 F_c delta_c, W07), or None.
        The compression calls itself not static when the kinetic energy per monomer of a spanning
        network exceeds it (``Compress.STATIC_KINETIC_RATIO``): such a network breaks its own contacts."""
        return None

    def breaking_speed(self) -> float | None:
        """v_break = sqrt(2 E_break / m0) [m/s], the speed at which a monomer carries the energy that breaks one
        contact (``contact_breaking_energy``), or None where the law gives none. The default stretching
        speed and the compression face are held to fractions of it."""
        e = self.contact_breaking_energy()
        if not e:
            return None
        if not (math.isfinite(e) and e > 0):
            raise ValueError(f"{type(self).__name__}.contact_breaking_energy() must be a finite energy > 0 [J] "
                             f"(or None), got {e!r}")
        return math.sqrt(2.0 * e / float(self.mass))

    def tensile_strength_prediction(self, phi) -> float | None:
        """A closed-form tensile strength [Pa] at ``phi`` to compare P_max with (JKR-DT: T19 Eq. 33), or
        None where the law has none."""
        return None

    def compressive_strength_prediction(self, phi) -> float | None:
        """A closed-form compressive strength [Pa] at ``phi`` (JKR-DT: K13b / T19 Eq. 9), or None."""
        return None

    # --- kernels ----------------------------------------------------------------------------------
    @abc.abstractmethod
    def param_values(self) -> dict:
        """name -> float of every runtime parameter read by the kernels."""

    def params(self):
        """Runtime parameters as a NamedTuple (numba types it; values never freeze into code)."""
        values = self.param_values()
        return _param_type(type(self).__name__, tuple(values))(**values)

    @abc.abstractmethod
    def build_pair_kernel(self, effects: frozenset, ledger: bool = True):
        """An ``@njit`` pair kernel (contract in the module docstring) with only ``effects`` compiled in;
        with ``ledger`` false it books nothing into ``diss`` (the engine passes the flag it compiles)."""

    @abc.abstractmethod
    def build_energy_kernel(self, effects: frozenset):
        """An ``@njit`` stored-energy kernel for the same effects."""

    def null_effects(self) -> frozenset:
        """Effects that contribute nothing with this model's values; a scene that does not name its
        effects leaves them out (override it; the default: none)."""
        return frozenset()

    def check_effects(self, effects) -> frozenset:
        effects = frozenset(self.effects if effects is None else effects)
        unknown = effects - set(self.effects)
        if unknown:
            raise ValueError(
                f"effects {sorted(unknown)} are not provided by {type(self).__name__}; "
                f"available: {list(self.effects)}"
            )
        if "normal" not in effects:
            raise ValueError("effects must include 'normal'")
        return effects

    def describe(self) -> str:
        fields = attrs.fields(type(self)) if attrs.has(type(self)) else ()
        shown = (f for f in fields if f.init)
        return f"{type(self).__name__}(" + ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in shown) + ")"


@functools.cache
def _param_type(name, fields):
    """The NamedTuple class of a law's parameters, one per (law name, fields), published in this module
    under a name made from both: numba types the tuple by its class, so the on-disk kernel cache
    (engine/kernel_cache.py) can only match a step compiled in another process when the class pickles
    by reference to the same name."""
    tag = hashlib.sha256(repr((name, fields)).encode()).hexdigest()[:12]
    cls = collections.namedtuple(f"{name}Params_{tag}", fields)
    cls.__module__ = __name__
    # an instance pickles by its law name and fields, so it loads in a process that never built the class
    cls.__reduce__ = lambda self: (_params_instance, (name, fields, tuple(self)))
    globals()[cls.__name__] = cls
    return cls


def _params_instance(name, fields, values):
    return _param_type(name, fields)(*values)
