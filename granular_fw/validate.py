"""One validation layer for every input of a run, before its first step (issue 29).

Every way into a run passes here, whatever its source:

* **types** (:func:`check_mapping`, :func:`check_field`): each key of a run's configuration
  (``TensileConfig``, ``AccuracyConfig``, any attrs class) against the type its annotation names, strictly
  -- a string is not a boolean (``allow_dynamic = "false"`` is refused, where ``bool("false")`` is true), a
  boolean is not a number, a float is not an integer. The message names the key and where it came from
  (``--config run.toml``, a grid block, the Python API). ``TensileConfig.__attrs_pre_init__`` calls it, so
  the CLI, TOML files, grids and direct construction share it; :func:`strict_bool` is the converter of its
  boolean fields.
* **resources** (:func:`check_resources`): threads, checkpoint interval, averaging window, sweep workers,
  checked before BCCA or a kernel build, with the flag named.
* **physics** (:func:`check_physics`): the model's own validity -- the JKR contact against the monomer and
  xi_crit against the contact (``checks.check_model_validity``), the time step against its stability bound
  (``checks.check_time_step``) -- before any predictor or build, so an input that no run can integrate is
  refused in a second instead of hanging a step predictor.
* **bounded work** (:data:`MAX_STEPS`): a run or prediction over 1e9 steps is an error naming its inputs.
"""

from __future__ import annotations

import math
import numbers
import os
import warnings

import attrs
import numpy as np

from .preflight import InputError

__all__ = ["InputError", "MAX_STEPS", "MIN_WINDOW", "check_field", "check_mapping", "check_physics",
           "check_resources", "check_steps", "field_types", "numba_cache_problem", "strict_bool"]

#: the most steps a run (or a predicted run) may take: 1e9 steps at N = 1024 are ~3 core-days at 250 ns per
#: particle-step; a larger count comes from inputs outside the model's regime (a rate or a step far too small)
MAX_STEPS = 10**9
#: the smallest stress averaging window [steps]: each window costs a Python round trip and a virial reading
#: (measured: ``--window 1`` runs > 60x slower than the automatic window); the automatic rule never goes below it
MIN_WINDOW = 100

#: keys whose strings are lengths ('0.1um', '8A'; bare numbers are metres)
LENGTH_KEYS = ("radius", "critical_rolling_displacement")
_TRUE_NAMES = {"bool": "a boolean (true or false, unquoted in TOML)", "int": "an integer",
               "float": "a number", "str": "a string", "dict": "a table (a mapping of names to values)"}


def strict_bool(value) -> bool:
    """A converter that accepts True/False only (and numpy booleans): ``bool("false")`` is True, so a quoted
    'false' from a TOML file would switch a guard off."""
    if isinstance(value, bool):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    raise InputError(f"expected a boolean (true or false), got {value!r} ({type(value).__name__})")


def _base_type(annotation) -> tuple[str | None, bool]:
    """('float', optional) from an annotation string such as 'float | None'; (None, _) when unknown."""
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    parts = [p.strip() for p in text.replace("Optional[", "").replace("]", "").split("|")]
    optional = "None" in parts or "Optional[" in text
    parts = [p for p in parts if p != "None"]
    if len(parts) == 1 and parts[0] in _TRUE_NAMES:
        return parts[0], optional
    return None, optional


def field_types(cls) -> dict:
    """{key: (type name, optional)} of an attrs class's init fields, from their annotations."""
    out = {}
    for f in attrs.fields(cls):
        if not f.init:
            continue
        typ, optional = _base_type(f.type) if f.type is not None else (None, True)
        if typ is None and f.default is None:
            optional = True
        out[f.alias or f.name] = (typ, optional)
    return out


def _where(where):
    return f"{where}: " if where else ""


def check_field(key, value, typ, optional=False, where=""):
    """``value`` for ``key`` checked against ``typ`` ('bool', 'int', 'float', 'str', 'dict'); returns it,
    with a length string of :data:`LENGTH_KEYS` parsed and 'none' turned into None for an optional key.
    Raises :class:`InputError` naming the key and ``where``."""
    if value is None:
        if optional:
            return None
        raise InputError(f"{_where(where)}{key} is required (got none); it must be {_TRUE_NAMES.get(typ, typ)}")
    if typ is None:
        return value
    if optional and isinstance(value, str) and value.strip().lower() == "none":
        return None
    if typ == "float" and key in LENGTH_KEYS and isinstance(value, str):
        from .aggregates.io import parse_length

        try:
            return parse_length(value)
        except ValueError as exc:
            raise InputError(f"{_where(where)}{key} = {value!r}: {exc}") from None
    is_bool = isinstance(value, (bool, np.bool_))
    ok = {"bool": is_bool,
          "int": isinstance(value, numbers.Integral) and not is_bool,
          "float": isinstance(value, numbers.Real) and not is_bool,
          "str": isinstance(value, str),
          "dict": isinstance(value, dict)}[typ]
    if not ok:
        hint = ""
        if typ == "bool" and isinstance(value, str):
            hint = " (a quoted string; bool('false') would be true)"
        elif typ == "int" and isinstance(value, float) and math.isfinite(value) and value == int(value):
            hint = f" (write {int(value)})"
        elif typ in ("int", "float") and isinstance(value, str):
            hint = " (a quoted string)"
        raise InputError(f"{_where(where)}{key} = {value!r} is {type(value).__name__}{hint}; it must be "
                         f"{_TRUE_NAMES[typ]}" + (" or none" if optional else ""))
    if typ == "float" and not math.isfinite(float(value)):
        raise InputError(f"{_where(where)}{key} = {value!r}: must be finite")
    if isinstance(value, np.generic):  # numpy scalars (a grid or script's arrays) as plain Python numbers
        return {"bool": bool, "int": int, "float": float}.get(typ, lambda v: v)(value)
    return value


def check_mapping(data: dict, cls, where: str = "") -> dict:
    """Every key of ``data`` against ``cls``'s fields: unknown keys and wrong types raise
    :class:`InputError` naming the key and ``where``; returns the checked mapping (lengths parsed)."""
    if not isinstance(data, dict):
        raise InputError(f"{_where(where)}expected a table of settings, got {type(data).__name__}")
    types = field_types(cls)
    unknown = sorted(set(data) - set(types))
    if unknown:
        raise InputError(f"{_where(where)}unknown configuration key(s) {unknown}; allowed: {sorted(types)}")
    out = {}
    for key, value in data.items():
        if value is attrs.NOTHING or isinstance(value, attrs.Factory):
            out[key] = value
            continue
        typ, optional = types[key]
        out[key] = check_field(key, value, typ, optional, where)
    return out


# ------------------------------------------------------------------------------------------------ resources
def _positive_int(value, flag, lo=1, hi=None, what="", none_ok=True):
    if value is None and none_ok:
        return None
    is_int = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not is_int or value < lo or (hi is not None and value > hi):
        rng = f"{lo} ... {hi}" if hi is not None else f">= {lo}"
        raise InputError(f"{flag} = {value!r}: must be an integer {rng}{what}")
    return int(value)


def check_resources(threads=None, checkpoint_every=None, window=None, workers=None, relax_steps=None) -> dict:
    """Resource arguments, before any work: ``--threads`` in 1 ... numba's thread count,
    ``--checkpoint-every`` >= 1, ``--window`` >= :data:`MIN_WINDOW`, sweep ``--workers`` >= 1,
    ``--relax-steps`` >= 0. Each refusal names the flag and the allowed range."""
    out = {}
    if threads is not None:
        import numba

        out["threads"] = _positive_int(threads, "--threads (threads)", 1, int(numba.config.NUMBA_NUM_THREADS),
                                       f" (numba's thread count here; NUMBA_NUM_THREADS = "
                                       f"{numba.config.NUMBA_NUM_THREADS})")
    out["checkpoint_every"] = _positive_int(checkpoint_every, "--checkpoint-every", 1, what=" [steps]")
    out["window"] = _positive_int(window, "--window (window)", MIN_WINDOW, what=(
        f" [steps] (each window is a Python round trip: window 1 runs > 60x slower; none: the automatic "
        f"window, 100 ... 10^4 steps)"))
    out["workers"] = _positive_int(workers, "--workers", 1, what=" (processes)")
    out["relax_steps"] = _positive_int(relax_steps, "--relax-steps (relax_steps)", 0, what=" [steps]")
    return out


def check_steps(steps, what: str, inputs: str) -> int:
    """Refuse a step count over :data:`MAX_STEPS` (an absurd prediction), naming the inputs driving it."""
    if not (isinstance(steps, (int, float)) and math.isfinite(steps)) or steps > MAX_STEPS:
        raise InputError(f"{what} needs {steps:.3g} steps, over the limit of {MAX_STEPS:.0e}: {inputs}. These "
                         "inputs are outside the regime a run can reach; check the rate, the time step and the "
                         "material")
    return int(steps)


# ------------------------------------------------------------------------------------------------ physics
def check_physics(cfg) -> dict:
    """The run's model against its own validity, before any build or prediction: the JKR contact smaller
    than the monomer, xi_crit within its range (both ``checks.check_model_validity``), the time step within
    its stability bound and the damping stable (``checks.check_time_step``). Raises InputError naming the
    inputs; returns the checks' numbers."""
    from . import checks

    model = cfg.model()
    info = {}
    try:
        info.update(checks.check_model_validity(model))
        info.update(checks.check_time_step(model.default_dt(), model))
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(str(exc)) from None
    info.update(_step_bounds(cfg, model))
    return info


def _step_bounds(cfg, model) -> dict:
    """Lower bounds of a tensile run's steps, in closed form (no BCCA built): the compression at its
    fastest rate C_v / t_c from phi ~ 0.0085 (N/1024)^-0.58 (the first-contact cube; sweep.grid's
    estimate) and the stretch to 0.9 phi_init (its first counted window) at v_b. Either over
    :data:`MAX_STEPS` is refused, naming the inputs (a v_b of 1e-9 m/s passed the (0, 100) m/s check and
    would run for ever)."""
    try:
        dt = float(model.default_dt())
        tc = float(model.collision_time())
    except (ValueError, NotImplementedError, AttributeError):  # a law without the scales: nothing to bound
        return {}
    out = {}
    rate = getattr(cfg, "compression_rate", None)
    if rate and not getattr(cfg, "initial_state", None):
        phi_a = 0.0085 * (cfg.n / 1024) ** -0.58
        if cfg.phi_init > phi_a:
            steps = math.log(cfg.phi_init / phi_a) / (3.0 * rate / tc * dt)
            out["compression_steps_lower_bound"] = check_steps(
                steps, "the compression", f"compression_rate C_v = {rate:g} (dL/dt = -C_v L / t_c at most), t_c = "
                f"{tc:.3g} s, dt = {dt:.3g} s, phi {phi_a:.3g} -> {cfg.phi_init:g}")
    if hasattr(cfg, "resolved_boundary_speed") and hasattr(cfg, "box_edge"):
        try:
            vb = float(cfg.resolved_boundary_speed())
        except (ValueError, NotImplementedError):
            return out
        if vb > 0:
            steps = (1.0 / 0.9 - 1.0) * cfg.box_edge() / (2.0 * vb * dt)
            out["stretch_steps_lower_bound"] = check_steps(
                steps, "the stretch (to its first counted window at 0.9 phi_init)",
                f"v_b = {vb:.3g} m/s, box edge L0 = {cfg.box_edge():.3g} m, dt = {dt:.3g} s")
    return out


# ------------------------------------------------------------------------------------------------ environment
def numba_cache_problem(environ=None) -> str | None:
    """A message when ``NUMBA_CACHE_DIR`` cannot hold numba's cache (a file, or below one): numba then
    writes kernels next to the installed package instead, silently. None when it is fine or unset."""
    environ = os.environ if environ is None else environ
    path = environ.get("NUMBA_CACHE_DIR")
    if not path:
        return None
    anc = os.path.abspath(path)
    while True:
        if os.path.exists(anc):
            if not os.path.isdir(anc):
                which = "is a file" if anc == os.path.abspath(path) else f"lies below the file {anc!r}"
                return (f"NUMBA_CACHE_DIR={path!r} {which}, not a folder: numba would write its compiled kernels "
                        "into the installed package instead; point it at a folder (or unset it)")
            if not os.access(anc, os.W_OK):
                return f"NUMBA_CACHE_DIR={path!r}: the folder {anc!r} is not writable; point it at a writable folder"
            return None
        parent = os.path.dirname(anc)
        if parent == anc:
            return None
        anc = parent


def warn_numba_cache():
    """Warn (RuntimeWarning) when :func:`numba_cache_problem` finds one; returns the message or None."""
    msg = numba_cache_problem()
    if msg:
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return msg
