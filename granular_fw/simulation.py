"""Simulation: a :class:`~granular_fw.state.State` (particles, contacts, box, running totals) and its
:class:`~granular_fw.operations.Operations` (contact model, integrator, boundary, observers).

A scene takes a few lines::

    import granular_fw as gf
    sim = gf.Simulation(positions, velocities=v, model=gf.JKRDominikTielens(material="ice"),
                        observers=[gf.EnergyLedger(every=100)])
    sim.run(10_000)

Plugins are given by registry name, class or instance. Python runs only between compiled chunks of
steps: a chunk ends where the next observer is due.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import checks, registry
from . import physics
from .boundary.base import Boundary
from .contact.base import ContactModel
from .engine import builder
from .integrate.base import Integrator
from .observe import reducers
from .observe.base import Observer
from .io.checkpoint import CHECKPOINT_VERSION, read_checkpoint, write_checkpoint  # noqa: F401  (CHECKPOINT_VERSION: its old home)
from .operations import Operations
from .state import ContactList, Particles, State, Totals


def _array(name, value, n, default=0.0):
    if value is None:
        return np.full((n, 3), default, dtype=np.float64)
    arr = np.array(value, dtype=np.float64, copy=True)
    if arr.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return np.ascontiguousarray(arr)


class Simulation:
    """A DEM scene.

    Parameters
    ----------
    positions : (N, 3) array [m]
    velocities, spins : (N, 3) arrays [m/s], [rad/s] (default zero)
    model : ContactModel, its class or registry name (default ``jkr_dt``)
    boundary : Boundary, class or name (default ``open``)
    integrator : Integrator, class or name (default ``velocity_verlet``)
    observers : iterable of Observer instances
    dt : time step [s] (default ``model.default_dt()``, 0.1 t_c for JKR-DT); refused above the bound
    effects : subset of ``model.effects`` to compile in (default: every effect the model says contributes
        in this scene, ``model.null_effects()`` left out, e.g. damping when k_n = 0)
    contacts : (M, 2) index pairs that start in contact (e.g. hit-and-stick contacts at d = 2 r0)
    skin : neighbour-list skin [m] (default 0.3 r0: fewer rebuilds for a few more listed pairs)
    threads : numba threads (default: numba's default)
    parallel : compile the threaded step (default: N >= 2048; small scenes are faster serial)
    radii : (N,) per-particle radii [m] (default: every monomer at ``model.radius``). Unequal radii
        compile the polydisperse kernel (docs/polydisperse.md): each pair's constants at its reduced
        radius and mass, masses and moments of inertia per particle, dt from the smallest pair; radii
        all equal to ``model.radius`` compile the monodisperse kernel, bitwise the same as without them
    """

    #: radii must lie within this factor of ``model.radius`` (the pair constants are exact at any ratio,
    #: but the neighbour cutoff, the skin and the time step follow the extremes of the distribution)
    RADIUS_RATIO = 20.0

    def __init__(self, positions, velocities=None, spins=None, *, model="jkr_dt", boundary="open",
                 integrator="velocity_verlet", observers=(), dt=None, effects=None, contacts=None,
                 skin=None, threads=None, parallel=None, radii=None):
        self.operations = Operations(
            model=registry.resolve("contact_models", model, ContactModel),
            integrator=registry.resolve("integrators", integrator, Integrator),
            boundary=registry.resolve("boundaries", boundary, Boundary),
            observers=[registry.resolve("observers", o, Observer) for o in _observer_list(observers)],
        )
        x = np.array(positions, dtype=np.float64, copy=True)
        if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 1:
            raise ValueError(f"positions must have shape (N, 3) with N >= 1, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("positions contain NaN or inf")
        n = x.shape[0]
        particles = Particles.at_rest(np.ascontiguousarray(x), _array("velocities", velocities, n),
                                      _array("spins", spins, n))
        self.effects = self._choose_effects(effects)
        r0 = self.model.radius
        self._set_radii(radii, n, r0)
        dt = self._check_dt(dt)
        self.skin = 0.3 * self._rmin if skin is None else float(skin)
        if not (self.skin > 0 and math.isfinite(self.skin)):
            raise ValueError(f"skin must be a finite length > 0 [m], got {skin!r}")
        # the largest pair's range: 2 r0 + delta_c scaled up (delta_c grows as R^(1/3), slower than r)
        self.rc = self.model.interaction_range() * max(1.0, self._rmax / r0) + self.skin
        self.threads = threads
        self.parallel = (n >= 2048) if parallel is None else bool(parallel)
        box = np.ascontiguousarray(self.boundary.initial_box(particles.x), dtype=np.float64)
        start = self._compile_observers()
        self.state = State(
            particles=particles,
            contacts=ContactList.empty(n, len(self.model.history_fields)),
            box=box, box_ref=box.copy(),
            totals=Totals.zero(len(self.model.dissipation_channels), builder.WORK_SIZE, start),
            time=0.0, dt=dt,
        )
        self._wrap_initial()
        # refuse inputs the model cannot integrate (coincident or deeply overlapping monomers, dt or k_n
        # past their stability bounds) and warn where the physics leaves its validity (docs/hard_cases.md)
        checks.check_scene(self.x, self.v, self.model, self.dt, self.box_lengths,
                           self.boundary.motion(self.box)["image_velocity"],
                           radii=self.radii if self.polydisperse else None)
        self._seed = None if contacts is None else np.asarray(contacts, dtype=np.int64).reshape(-1, 2)
        if self._seed is not None and (self._seed.min(initial=0) < 0 or self._seed.max(initial=0) >= n):
            raise ValueError(f"contacts must index particles 0..{n - 1}")
        self._advance = None
        self._primed = False
        self._t0, self._s0 = 0.0, 0
        self._parts = self._part_ids()

    # ------------------------------------------------------------------ radii
    def _set_radii(self, radii, n, r0):
        """Per-particle radii, masses and moments of inertia; ``polydisperse`` unless all equal r0."""
        from .contact.pairs import check_radii

        m = self.model
        if radii is None:
            r = np.full(n, float(r0))
        else:
            r = check_radii(radii, r0, self.RADIUS_RATIO)
            if r.shape != (n,):
                raise ValueError(f"radii must have shape ({n},), got {np.shape(radii)}")
        self.polydisperse = bool(np.any(r != r0))
        if self.polydisperse and not hasattr(m, "parts"):
            raise TypeError(f"{type(m).__name__} has no polydisperse kernel (a law composed from parts has one, "
                            "docs/polydisperse.md): give every monomer the radius model.radius")
        self.radii = r
        self._rmin, self._rmax = float(r.min()), float(r.max())
        scale = r / r0
        self.masses = m.mass * scale**3
        self.moments_of_inertia = m.moment_of_inertia * scale**5  # (2/5) m r^2, one density
        if self.polydisperse:
            self._inv_m, self._inv_I, self._mass_arg = 1.0 / self.masses, 1.0 / self.moments_of_inertia, self.masses
            self._rad_arg = r
        else:
            self._inv_m, self._inv_I, self._mass_arg = 1.0 / m.mass, 1.0 / m.moment_of_inertia, m.mass
            self._rad_arg = np.zeros(1)

    def _check_dt(self, dt):
        """dt (default: the law's, 0.1 t_c) and its stable bound, both taken from the law at the smallest
        pair, two monomers of r_min (``pair_checks.pair_model``: the shortest t_c; the same law the scene
        checks and the tensile job's time step use), or at r0 where every monomer is larger."""
        from .pair_checks import pair_model

        m = self.model
        small = pair_model(m, self._rmin) if self._rmin < m.radius else m
        return self.integrator.check_dt(small.default_dt() if dt is None else float(dt), small)

    # ------------------------------------------------------------------ operations after construction
    def _compile_observers(self) -> int:
        """Channels and reducers the compiled step must carry for ``self.observers``; returns the size
        of the accumulator they need."""
        self.channels = frozenset().union(*(o.channels for o in self.observers)) if self.observers else frozenset()
        self.ledger_on = "ledger" in self.channels
        self.virial_on = "virial" in self.channels
        # per-contact sums the observers declare (observe/reducers.py): compiled in only when declared
        self.reducers = reducers.declared(self.observers)
        self._reducer_slots, start = {}, builder.ACCUM_SIZE
        for r in self.reducers:
            self._reducer_slots[r.name] = (start, r.size)
            start += r.size
        self._observer_ids = tuple(id(o) for o in self.observers)
        return start

    def _part_ids(self):
        ops = self.operations
        return id(ops.model), id(ops.integrator), id(ops.boundary)

    def _sync_operations(self):
        """``sim.operations`` changed after construction (issue 29: an EnergyLedger appended to
        ``sim.operations.observers`` ran without the ledger compiled in, and ``energies()`` lost every
        dissipated channel): before the first step the step is recompiled for the new observers; after it,
        an observer that needs a channel or reducer the step does not carry is refused (its totals would
        miss the steps already run), and a replaced model, integrator or boundary is always refused."""
        ops = self.operations
        if self._part_ids() != self._parts:
            raise ValueError("sim.operations.model, .integrator or .boundary was replaced after the Simulation was "
                             "built; the time step, the input checks and the compiled step belong to the old one: "
                             "build a new Simulation with it")
        if tuple(id(o) for o in ops.observers) == self._observer_ids:
            return
        ops.observers[:] = [registry.resolve("observers", o, Observer) for o in _observer_list(ops.observers)]
        new = [o for o in ops.observers if id(o) not in self._observer_ids]
        channels = frozenset().union(*(o.channels for o in ops.observers)) if ops.observers else frozenset()
        names = {(r.name, r.size) for r in reducers.declared(ops.observers)}
        if not self._primed:  # nothing has run yet: recompile for the observers as they are now
            old_size = len(self.state.totals.accum)
            size = self._compile_observers()
            if size != old_size:
                self.state.totals = Totals.zero(len(self.model.dissipation_channels), builder.WORK_SIZE, size)
            self._advance = None
            return
        missing = sorted(channels - self.channels)
        missing += sorted(f"reducer {n}" for n, _ in names - {(r.name, r.size) for r in self.reducers})
        if missing:
            raise ValueError(
                f"observer(s) {', '.join(type(o).__name__ for o in new)} added to sim.operations.observers at step "
                f"{self.step} need {', '.join(missing)}, which the compiled step of this scene does not carry: "
                "their totals would miss every step already run (an EnergyLedger would lose every dissipated "
                "channel). Give them to Simulation(observers=[...]), or add them before the first run")
        self._observer_ids = tuple(id(o) for o in ops.observers)
        for o in new:
            o.attach(self)

    # ------------------------------------------------------------------ construction
    def _choose_effects(self, effects) -> frozenset:
        """The given effects, or the model's minus those that contribute nothing in this scene (only
        what a scene needs is compiled and run; a null effect left out changes nothing, bitwise)."""
        if effects is not None:
            return self.model.check_effects(effects)
        null = getattr(self.model, "null_effects", None)
        drop = frozenset(null()) if null is not None else frozenset()
        return self.model.check_effects(frozenset(self.model.effects) - (drop - {"normal"}))

    def describe(self) -> dict:
        """What this scene compiled and runs: model, effects, engine channels, boundary, integrator,
        threading, dt and skin (also written to the run log and the H5MD parameters)."""
        return {
            "model": self.model.describe(),
            "effects": sorted(self.effects),
            "effects_left_out": sorted(set(self.model.effects) - set(self.effects)),
            "channels": sorted(self.channels),
            "boundary": type(self.boundary).__name__,
            "integrator": type(self.integrator).__name__,
            "stages": [type(st).__name__ for st in self.operations.stages],
            "parallel": bool(self.parallel),
            "threads": self.threads,
            "dt_s": float(self.dt),
            "skin_m": float(self.skin),
            "n": int(self.n),
        }

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def step(self) -> int:
        return int(self.counters[builder.C_STEP])

    @property
    def periodic(self):
        return self.boundary.periodic_axes(self.box)

    @property
    def volume(self) -> float:
        return self.boundary.volume(self.box)

    @property
    def box_lengths(self):
        return self.boundary.edges(self.box)

    def filling_factor(self) -> float:
        """phi = N (4/3) pi r0^3 / V (T19 Eq. 24); polydisperse: sum_i (4/3) pi r_i^3 / V."""
        if self.polydisperse:
            return float(4.0 / 3.0 * math.pi * np.sum(self.radii**3) / self.volume)
        return float(physics.filling_factor(self.n, self.model.radius, self.volume))

    def _wrap_initial(self):
        lengths = self.boundary.edges(self.box)
        for a in range(3):
            if np.isfinite(lengths[a]) and 2 * self.rc >= lengths[a]:
                raise ValueError(f"periodic box edge {a} = {lengths[a]:.4g} m must exceed twice the cutoff {self.rc:.4g} m")
        # the initial positions' own images: x - L round(x / L) (no velocity remap before the first step)
        self.x[:] = self.boundary.minimum_image(self.box, self.x)

    def _build(self):
        first_half, second_half = self.integrator.build_kernels()
        advance_box, wrap = self.boundary.build_kernels()
        pair = _pair_kernel(self.model, self.effects, self.ledger_on, self.polydisperse)
        self._advance, self._rebuild_fn = builder.build_advance(
            pair, first_half, second_half, advance_box, wrap, len(self.model.dissipation_channels),
            self.virial_on, self.ledger_on, self.model.uses_relative_velocity, self.parallel, self.reducers,
            self.polydisperse,
        )
        self._params = self.model.params()

    def _rebuild(self):
        try:
            c = self.state.contacts
            c.replace(self._rebuild_fn(self.x, self.box, self.rc, *c.rebuild_inputs()))
        except ValueError:
            # the neighbour build refuses inf/NaN positions (what an unstable step leaves): say why
            self._check_finite()
            raise
        self.disp[:] = 0.0
        self.box_ref[:] = self.box
        self.counters[builder.C_REBUILDS] += 1

    def _call(self, nsteps, phase):
        """Run ``nsteps`` compiled steps; Python only steps in to rebuild the neighbour list."""
        if self._advance is None:
            self._build()
        if self.threads is not None:
            numba.set_num_threads(int(self.threads))
        m = self.model
        st = self.state
        p, c, t = st.particles, st.contacts, st.totals
        remaining = int(nsteps)
        while True:
            done, stopped = self._advance(
                remaining, phase, st.dt, self._params, p.x, p.v, p.w, p.f, p.tau, p.rot, p.disp,
                self._inv_m, self._inv_I, self._mass_arg, st.box, st.box_ref, self.skin,
                c.pi, c.pj, c.touching, c.hist, c.fc, c.ti, c.tj, c.inc_start, c.inc,
                t.diss_total, t.work, t.accum, t.counters, self._rad_arg,
            )
            remaining -= done
            if not stopped:
                break
            self._rebuild()
            phase = 1  # finish the interrupted step with the new list
        self.time = self._t0 + (self.step - self._s0) * self.dt

    def prime(self):
        """Build the pair list and evaluate the initial forces (done by the first ``run``)."""
        self._sync_operations()
        if self._primed:
            return
        if self._advance is None:
            self._build()
        self.counters[builder.C_REBUILDS] = -1
        self._rebuild()
        if self._seed is not None and len(self._seed):
            # the pair kernel creates them (pointers along n_c) at the force pass
            self.state.contacts.mark_created(self._seed)
        self._call(0, 2)
        self._primed = True
        for o in self.observers:
            o.attach(self)
        for o in self.observers:
            o.observe(self)

    # ------------------------------------------------------------------ running
    def run(self, steps: int, progress=None) -> "Simulation":
        """Advance ``steps`` steps; observers fire every ``every`` steps from their ``origin``."""
        steps = int(steps)
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        self.prime()
        end = self.step + steps
        while self.step < end:
            k = end - self.step
            for o in self.observers:
                k = min(k, o.due_in(self.step))
            self._call(k, 0)
            self._check_finite()
            for o in self.observers:
                if o.due_in(self.step) == o.every:
                    o.observe(self)
            if progress is not None:
                progress(self)
        return self

    def _check_finite(self):
        if not (np.isfinite(self.x).all() and np.isfinite(self.v).all() and np.isfinite(self.w).all()):
            raise FloatingPointError(
                f"non-finite state at step {self.step}: dt = {self.dt:.3g} s is too large or the input "
                f"is unphysical (max stable dt {self.model.max_stable_dt():.3g} s)"
            )

    def close(self):
        for o in self.observers:
            o.close(self)

    # ------------------------------------------------------------------ queries
    def contacts(self) -> np.ndarray:
        """(M, 2) touching pairs."""
        return self.state.contacts.pairs()

    def contact_history(self) -> dict:
        """Touching pairs with their named history columns."""
        return self.state.contacts.history(self.model.history_fields)

    def separations(self, pairs) -> np.ndarray:
        """Minimum-image x_i - x_j for index pairs."""
        pairs = np.asarray(pairs)
        return self.boundary.minimum_image(self.box, self.x[pairs[:, 0]] - self.x[pairs[:, 1]])

    def kinetic_energies(self) -> dict:
        """{"kinetic_translational": (m/2) sum v^2, "kinetic_rotational": (I/2) sum omega^2} [J]: the
        ledger's kinetic channels alone, without its pass over the contacts."""
        m = self.model
        if self.polydisperse:
            return {"kinetic_translational": 0.5 * float(np.sum(self.masses * np.sum(self.v * self.v, axis=1))),
                    "kinetic_rotational": 0.5 * float(np.sum(self.moments_of_inertia * np.sum(self.w * self.w, axis=1)))}
        return {"kinetic_translational": 0.5 * m.mass * float(np.sum(self.v * self.v)),
                "kinetic_rotational": 0.5 * m.moment_of_inertia * float(np.sum(self.w * self.w))}

    def energies(self) -> dict:
        """The energy ledger [J]. ``total`` = kinetic + stored + dissipated - boundary work is conserved."""
        self.prime()
        m = self.model
        out = self.kinetic_energies()
        stored = _energy_pass(m, self.effects, self.parallel, self.polydisperse)(
            self._params, self.x, self.box, self.pi, self.pj, self.touching, self.hist, self._rad_arg)
        for c, name in enumerate(m.stored_channels):
            out["stored_" + name] = float(stored[c])
        if self.ledger_on:
            for c, name in enumerate(m.dissipation_channels):
                out["dissipated_" + name] = float(self.diss_total[c])
            out["boundary_work"] = float(self.work[builder.W_BOUNDARY])
        total = sum(v for k, v in out.items() if k != "boundary_work")
        out["total"] = total - out.get("boundary_work", 0.0)
        return out

    def pressure_tensor(self, instantaneous=True) -> np.ndarray:
        """P_ab = (1/V)[sum_i m v_a v_b + sum_pairs r_a f_b] [Pa], compression positive, with r = x_i - x_j
        (minimum image) and f the total pair force on i (JKR + damping + sliding). T19's tensile
        stress is P_x = -P_xx (Eq. 23)."""
        self.prime()
        if not self.virial_on:
            raise ValueError("pressure needs an observer with the 'virial' channel (e.g. VirialStress)")
        a = builder.A_VIR_LAST
        kin = builder.A_KIN_LAST
        vir = self.accum[a:a + 9].reshape(3, 3)  # [a, b] = sum r_a f_b
        return (self.accum[kin:kin + 9].reshape(3, 3) + vir) / self.volume

    def stress_totals(self) -> tuple[np.ndarray, int]:
        """Running totals since the simulation was built: sum over steps of each step's pressure tensor
        [Pa] (virial + kinetic, each step divided by its own volume), and the number of steps summed.
        Never reset: an observer averages a window as the difference of two readings, so any number of
        observers keep windows of their own and none changes engine state (HOOMD's rule)."""
        a = self.accum
        vir = a[builder.A_VIR:builder.A_VIR + 9].reshape(3, 3)
        kin = a[builder.A_KIN:builder.A_KIN + 9].reshape(3, 3)
        return vir + kin, int(a[builder.A_COUNT])

    def reducer_totals(self, name: str) -> np.ndarray:
        """Running totals of a declared reducer (``ContactReducer.name``): the sum over steps of its
        per-step sums over touching pairs. Never reset; an observer differences two readings."""
        if name not in self._reducer_slots:
            raise KeyError(f"no reducer {name!r} declared by this scene's observers; declared: "
                           f"{sorted(self._reducer_slots)}")
        a, k = self._reducer_slots[name]
        return self.state.totals.accum[a:a + k].copy()

    def linear_momentum(self):
        if self.polydisperse:
            return (self.masses[:, None] * self.v).sum(axis=0)
        return self.model.mass * self.v.sum(axis=0)

    def angular_momentum(self):
        """sum_i (x_i x m_i v_i + I_i omega_i) about the origin (free clusters)."""
        m = self.model
        if self.polydisperse:
            return (np.cross(self.x, self.masses[:, None] * self.v).sum(axis=0)
                    + (self.moments_of_inertia[:, None] * self.w).sum(axis=0))
        return m.mass * np.cross(self.x, self.v).sum(axis=0) + m.moment_of_inertia * self.w.sum(axis=0)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self, path, extra: dict | None = None, observers: bool = True) -> None:
        """Write the full state (contact history included) atomically (``granular_fw.io.checkpoint``).
        ``observers=False`` leaves out the observers' records (a reusable initial state)."""
        self.prime()
        write_checkpoint(path, self.state, model_description=self.model.describe(),
                         observers=self.observers if observers else (), extra=extra)

    def restore(self, path) -> dict:
        """Load a checkpoint written by :meth:`checkpoint` into this (identically configured) scene."""
        self._sync_operations()
        extra = read_checkpoint(path, self.state, self.observers)
        self._t0, self._s0 = self.time, self.step
        if self._advance is None:
            self._build()
        self._primed = True
        for o in self.observers:
            o.attach(self)
        return extra


def _delegate(group, name, doc):
    """``sim.<name>`` reads and writes ``sim.state.<group>.<name>`` (the arrays stay where they were)."""
    if group is None:
        return property(lambda self: getattr(self.state, name),
                        lambda self, v: setattr(self.state, name, v), doc=doc)
    return property(lambda self: getattr(getattr(self.state, group), name),
                    lambda self, v: setattr(getattr(self.state, group), name, v), doc=doc)


for _name, _group in State.SCHEMA + (("time", None), ("dt", None)):
    setattr(Simulation, _name, _delegate(_group, _name, f"``state.{_group + '.' if _group else ''}{_name}``"))
for _name in ("model", "integrator", "boundary", "observers"):
    setattr(Simulation, _name, property(lambda self, _n=_name: getattr(self.operations, _n),
                                        doc=f"``operations.{_name}``"))


def _observer_list(observers) -> list:
    """``observers`` as a list; a string, a lone observer or class is refused (``observers="ledger"``
    iterated the string: "unknown observer 'l'")."""
    if isinstance(observers, (str, bytes)) or isinstance(observers, Observer) or isinstance(observers, type):
        raise TypeError(f"observers must be a list of observers (instances, classes or registry names), got "
                        f"{observers!r}; write observers=[{observers!r}]"
                        + (" (the energy ledger is 'energy_ledger')" if observers in ("ledger", "energy") else ""))
    try:
        return list(observers)
    except TypeError:
        raise TypeError(f"observers must be a list of observers, got {type(observers).__name__} {observers!r}") from None


def _pair_kernel(model, effects, ledger, poly=False):
    key = (type(model), effects, bool(ledger)) + ((type(model.params()),) if poly else ())
    cache = _PAIR_CACHE
    if key not in cache:
        cache[key] = model.build_pair_kernel(effects, ledger, polydisperse=True) if poly else \
            model.build_pair_kernel(effects, ledger)
    return cache[key]


def _energy_pass(model, effects, parallel, poly=False):
    key = (type(model), effects, bool(parallel)) + ((type(model.params()),) if poly else ())
    if key not in _ENERGY_CACHE:
        kkey = (type(model), effects) + key[3:]
        if kkey not in _ENERGY_KERNELS:
            _ENERGY_KERNELS[kkey] = model.build_energy_kernel(effects, polydisperse=True) if poly else \
                model.build_energy_kernel(effects)
        kern = _ENERGY_KERNELS[kkey]
        _ENERGY_CACHE[key] = builder.build_energy_pass(kern, len(model.stored_channels), bool(parallel), bool(poly))
    return _ENERGY_CACHE[key]


_PAIR_CACHE: dict = {}
_ENERGY_CACHE: dict = {}
_ENERGY_KERNELS: dict = {}

__all__ = ["Simulation"]
