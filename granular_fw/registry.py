"""Plugin registry over entry points (xarray-backends style).

Built-ins are declared as entry points in the project's own ``pyproject.toml``; a built-in table of
dotted paths is the fast path so that a source checkout works before ``pip install``. Third-party entry
points are scanned lazily, once, and cached; :func:`refresh` clears the cache. Every API that takes a
plugin also accepts the class or an instance directly.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata as md
import re
import warnings

GROUPS = {
    "contact_models": "granular_fw.contact_models",
    "boundaries": "granular_fw.boundaries",
    "integrators": "granular_fw.integrators",
    "observers": "granular_fw.observers",
    "protocols": "granular_fw.protocols",
}

_BUILTIN = {
    "contact_models": {"jkr_dt": "granular_fw.contact.jkr_dt:JKRDominikTielens"},
    "boundaries": {
        "open": "granular_fw.boundary.periodic:Open",
        "periodic": "granular_fw.boundary.periodic:Periodic",
        "compressing_periodic": "granular_fw.boundary.periodic:CompressingPeriodic",
        "moving_periodic": "granular_fw.boundary.periodic:MovingPeriodic",
    },
    "integrators": {"velocity_verlet": "granular_fw.integrate.verlet:VelocityVerlet"},
    "observers": {
        "energy_ledger": "granular_fw.observe.ledger:EnergyLedger",
        "h5md": "granular_fw.observe.h5md:H5MDWriter",
        "virial_stress": "granular_fw.observe.virial:VirialStress",
        "thermo_log": "granular_fw.observe.log:ThermoLog",
    },
    "protocols": {
        "compress": "granular_fw.protocol.stages:Compress",
        "stretch": "granular_fw.protocol.stages:Stretch",
        "relax": "granular_fw.protocol.stages:Relax",
    },
}

_RUNTIME: dict[str, dict[str, object]] = {k: {} for k in GROUPS}

#: the abstract base a plugin of each kind must derive from (dotted paths: imported when a plugin is loaded)
BASES = {
    "contact_models": "granular_fw.contact.base:ContactModel",
    "boundaries": "granular_fw.boundary.base:Boundary",
    "integrators": "granular_fw.integrate.base:Integrator",
    "observers": "granular_fw.observe.base:Observer",
}


class PluginError(ValueError):
    """A plugin that cannot be used: its module is missing, its import raises, or its target is not a
    plugin of its kind. The message names the entry point, its distribution and what to do."""


def normalize(name: str) -> str:
    """'JKR-DT', 'jkr_dt' and 'JkrDt' are the same key."""
    s = re.sub(r"(?<=[a-z0-9])([A-Z])", r"_\1", name.strip())
    return re.sub(r"[\s\-]+", "_", s).lower()


def _check_kind(kind: str) -> str:
    if kind not in GROUPS:
        raise ValueError(f"unknown plugin kind {kind!r}; kinds are {sorted(GROUPS)}")
    return kind


def _load(target: str, kind: str | None = None, name: str = "", dist: str = "granular-fw"):
    """Import ``module:attr``; every failure is a :class:`PluginError` naming the plugin (never an internal
    error): a missing module, an import that raises, a missing attribute, a target of the wrong kind."""
    mod, _, attr = target.partition(":")
    where = f"plugin {name!r} ({target}, from {dist})" if name else f"{target}"
    try:
        obj = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        raise PluginError(f"{where}: its module {exc.name!r} is not installed; reinstall {dist} or uninstall it "
                          "(`granular-fw plugins` lists the plugins)") from None
    except Exception as exc:  # the plugin's own import failed: its bug, reported as such
        raise PluginError(f"{where}: importing {mod!r} raised {type(exc).__name__}: {exc}; fix or uninstall "
                          f"{dist}") from None
    for part in attr.split(".") if attr else ():
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"{where}: {mod!r} has no attribute {part!r}; the entry point is wrong") from None
    if kind in BASES:
        bmod, _, battr = BASES[kind].partition(":")
        base = getattr(importlib.import_module(bmod), battr)
        if not (isinstance(obj, type) and issubclass(obj, base)):
            raise PluginError(f"{where}: {obj!r} is not a {base.__name__} subclass, so it cannot be a "
                              f"{kind[:-1].replace('_', ' ')}; the entry point names the wrong object")
    return obj


@functools.cache
def _entry_points(kind: str) -> dict[str, tuple[str, str]]:
    """name -> (dotted target, distribution) for one group, scanned once."""
    found: dict[str, tuple[str, str]] = {}
    for ep in md.entry_points(group=GROUPS[kind]):
        key = normalize(ep.name)
        dist = ep.dist.name if getattr(ep, "dist", None) is not None else "?"
        if key in _BUILTIN[kind] and ep.value != _BUILTIN[kind][key]:
            warnings.warn(
                f"plugin {key!r} of {dist} ({ep.value}) has the name of a built-in {kind[:-1].replace('_', ' ')}: "
                f"the built-in {_BUILTIN[kind][key]} is used, the plugin is ignored; rename its entry point",
                RuntimeWarning, stacklevel=2)
            continue
        if key in found and found[key][0] != ep.value:
            warnings.warn(
                f"two plugins named {key!r} in {GROUPS[kind]}: {found[key]} and {(ep.value, dist)}; "
                f"keeping the first",
                RuntimeWarning,
                stacklevel=2,
            )
            continue
        found[key] = (ep.value, dist)
    return found


def refresh() -> None:
    """Forget the cached entry-point scan (after installing a plugin in a running process)."""
    _entry_points.cache_clear()


def available(kind: str) -> dict[str, str]:
    """name -> providing distribution, for every plugin of ``kind``."""
    _check_kind(kind)
    out = {k: "granular-fw" for k in _BUILTIN[kind]}
    for k, (_, dist) in _entry_points(kind).items():
        out.setdefault(k, dist)
    for k in _RUNTIME[kind]:
        out.setdefault(k, "(registered at runtime)")
    return dict(sorted(out.items()))


def register(kind: str, name: str, cls, *, clobber: bool = False) -> None:
    """Register a plugin class at run time (no packaging needed)."""
    _check_kind(kind)
    key = normalize(name)
    if not clobber and (key in _RUNTIME[kind] or key in _BUILTIN[kind]):
        raise ValueError(f"a {kind[:-1]} named {key!r} exists already; pass clobber=True to replace it")
    _RUNTIME[kind][key] = cls


def get_class(kind: str, name: str):
    """The plugin class registered as ``name`` in ``kind``."""
    _check_kind(kind)
    key = normalize(name)
    if key in _RUNTIME[kind]:
        return _RUNTIME[kind][key]
    if key in _BUILTIN[kind]:
        return _load(_BUILTIN[kind][key])
    eps = _entry_points(kind)
    if key in eps:
        return _load(eps[key][0], kind, key, eps[key][1])
    raise KeyError(
        f"unknown {kind[:-1].replace('_', ' ')} {name!r}; available: {', '.join(available(kind))}"
    )


def resolve(kind: str, spec, base=None, **kwargs):
    """Turn a name, class or instance into an instance of a plugin of ``kind``.

    A string is looked up in the registry, a class is instantiated with ``kwargs``, an instance is
    returned as is. ``base`` (optional) is the abstract base the result must derive from.
    """
    obj = get_class(kind, spec) if isinstance(spec, str) else spec
    if isinstance(obj, type):
        if base is not None and not issubclass(obj, base):
            raise TypeError(f"{obj.__name__} is not a {base.__name__}")
        obj = obj(**kwargs)
    elif kwargs:
        raise TypeError(f"keyword arguments {sorted(kwargs)} given with an instance {obj!r}")
    if base is not None and not isinstance(obj, base):
        raise TypeError(f"{obj!r} is not a {base.__name__}")
    return obj


def describe_all() -> list[tuple[str, str, str, str]]:
    """(kind, name, target, distribution) rows for ``granular-fw plugins``."""
    rows = []
    for kind in GROUPS:
        eps = _entry_points(kind)
        for name, dist in available(kind).items():
            target = eps[name][0] if name in eps else _BUILTIN[kind].get(name, "?")
            rows.append((kind, name, target, dist))
    return rows
