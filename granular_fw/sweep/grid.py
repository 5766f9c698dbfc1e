"""Grid files: TOML that names tensile options as lists, expanded into frozen, hashed runs.

A grid names any :class:`~granular_fw.protocol.tensile.TensileConfig` key, as a scalar (fixed) or a list
(an axis), plus ``seeds = [...]``. Axes combine as a product; a ``[[zip]]`` table holds keys whose lists
vary together; each ``[[block]]`` table is a sub-grid (inheriting the top-level keys, overriding them) and
the grid's runs are the union of its blocks. ``[quick]`` holds overrides for ``--quick`` and ``[sweep]``
the sweep options (``checkpoint_every``, ``description``). See ``docs/sweeps.md``.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
import tomllib

import attrs

from ..protocol.config import LATE_KEYS
from ..protocol.presets import AccuracyConfig
from ..protocol.presets import config as preset_config
from ..protocol.tensile import TensileConfig

# the keys that act only after the compression; every other key (physics, N, seed, compression settings,
# and any key added to TensileConfig later) is taken to shape the compressed state, so states are never
# shared across a setting that might change them
STRETCH_KEYS = ("phi_init", "boundary_speed", "boundary_speed_ratio", "allow_dynamic", "relax_steps", "window",
                "stop_phi_change")
RESERVED = ("seeds", "zip", "block", "quick", "sweep")
# keys the sweep sets itself: why a grid may not name them
MANAGED = {"seed": "give the seeds as `seeds = [...]`",
           "threads": "each sweep worker runs one single-threaded run",
           "initial_state": "the sweep compresses and caches the states itself"}
# not part of a run's identity (output only or set by the sweep)
NOT_HASHED = ("threads", "initial_state", "frames")
SWEEP_OPTIONS = {"checkpoint_every": int, "description": str}
LENGTH_KEYS = ("radius", "critical_rolling_displacement")
# keys of protocol.presets.AccuracyConfig: `accuracy = "draft"` takes a preset's settings (the grid's own keys
# override them), `dt_over_tc` the time step; a run that names neither is a plain TensileConfig (same hash as before)
PRESET_KEYS = ("accuracy", "dt_over_tc")
NS_PER_PARTICLE_STEP = 250e-9  # one thread, N = 1024, shared cores (docs/performance.md: 150-250 ns)


class GridError(ValueError):
    """A grid file that cannot be expanded; the message names the offending key or value."""


def config_keys() -> list[str]:
    return [a.name for a in attrs.fields(TensileConfig)] + [k for k in PRESET_KEYS if k not in attrs.fields_dict(TensileConfig)]


def make_config(mapping: dict):
    """The run's config from resolved settings: an AccuracyConfig when they carry a preset key, else a
    TensileConfig (what the sweep workers build)."""
    if any(k in mapping for k in PRESET_KEYS):
        return AccuracyConfig.from_mapping(mapping)
    return TensileConfig.from_mapping(mapping)


def allowed_keys() -> list[str]:
    return sorted(k for k in config_keys() if k not in MANAGED) + list(RESERVED)


def _check_key(key, where):
    if key in MANAGED:
        raise GridError(f"{where}: key {key!r} cannot be set in a grid: {MANAGED[key]}")
    if key not in config_keys():
        raise GridError(f"{where}: unknown key {key!r}; allowed keys: {', '.join(allowed_keys())}")


def _length(text: str) -> float:
    """The package's one length parser ('8A' is exactly the double nearest 8e-10)."""
    from ..aggregates.io import parse_length

    return parse_length(text)


_DEFAULTS = {a.name: a.default for a in attrs.fields(AccuracyConfig)}
#: optional settings with a non-None default that a grid may switch off with "none"
OPTIONAL_CAPS = {"spanning_speed_ratio", "stop_phi_change", "compression_breaking_ratio"}


def _coerce(key, value, where):
    if isinstance(value, (list, dict)):
        raise GridError(f"{where}: {key} = {value!r}: a value must be a number, string or boolean")
    if isinstance(value, str):
        if value.lower() in ("auto", "none", "default") and _DEFAULTS.get(key, 0) is None:
            return None
        if value.lower() in ("none", "off") and key in OPTIONAL_CAPS:
            return None  # a cap switched off
        if key in LENGTH_KEYS:
            try:
                return _length(value)
            except ValueError as exc:
                raise GridError(f"{where}: {key}: {exc}") from None
    return value


def _values(key, v, where):
    vals = v if isinstance(v, list) else [v]
    if not vals:
        raise GridError(f"{where}: {key} is an empty list")
    return [_coerce(key, x, where) for x in vals]


def _seeds(v, where):
    seeds = v if isinstance(v, list) else [v]
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise GridError(f"{where}: seeds must be a non-empty list of integers, got {v!r}")
    return seeds


def _table_runs(table, where, seeds):
    """The partial settings of one (block's) table: product of its axes, zip groups and seeds."""
    axes, zipped = [], set()
    for i, z in enumerate(table.get("zip", [])):
        zw = f"{where} [[zip]] #{i + 1}"
        if not isinstance(z, dict) or not z:
            raise GridError(f"{zw}: a zip group is a table of equal-length lists")
        lists = {}
        for k, v in z.items():
            _check_key(k, zw)
            if k in zipped:
                raise GridError(f"{zw}: key {k!r} is in two zip groups")
            zipped.add(k)
            lists[k] = _values(k, v, zw)
        lengths = {k: len(v) for k, v in lists.items()}
        if len(set(lengths.values())) > 1:
            raise GridError(f"{zw}: zipped lists must have equal lengths, got {lengths}")
        axes.append([dict(zip(lists, combo)) for combo in zip(*lists.values())])
    for k, v in table.items():
        if k in RESERVED:
            continue
        _check_key(k, where)
        if k in zipped:
            raise GridError(f"{where}: key {k!r} is both a zip key and a plain key")
        axes.append([{k: x} for x in _values(k, v, where)])
    axes.append([{"seed": s} for s in _seeds(seeds, where)])
    return [{k: v for part in combo for k, v in part.items()} for combo in itertools.product(*axes)]


def _apply_quick(data):
    quick = data.get("quick")
    if not quick:
        raise GridError("this grid has no [quick] table of overrides for --quick")
    out = {k: v for k, v in data.items() if k != "quick"}
    for k, v in quick.items():
        if k == "block":
            out["block"] = copy.deepcopy(v)
            continue
        if k not in RESERVED:
            _check_key(k, "[quick]")
        out[k] = v
        for tab in [out] + list(out.get("block", [])):
            if tab is not out and k in tab:
                tab[k] = v
            zips = [{kk: vv for kk, vv in z.items() if kk != k} for z in tab.get("zip", [])]
            if "zip" in tab:
                tab["zip"] = [z for z in zips if z]
    return out


def expand(data: dict, quick: bool = False) -> list[dict]:
    """All runs of a grid (a parsed TOML mapping), as full settings dicts, in grid order, deduplicated."""
    data = copy.deepcopy(data)
    if quick:
        data = _apply_quick(data)
    for k in data:
        if k not in RESERVED:
            _check_key(k, "grid")
    for k, v in data.get("sweep", {}).items():
        if k not in SWEEP_OPTIONS or not isinstance(v, SWEEP_OPTIONS[k]):
            raise GridError(f"[sweep]: unknown option or wrong type {k} = {v!r}; options: {sorted(SWEEP_OPTIONS)}")
    blocks = data.get("block") or [{}]
    top = {k: v for k, v in data.items() if k not in ("block", "quick", "sweep")}
    partials = []
    for i, b in enumerate(blocks):
        where = f"[[block]] #{i + 1}" if data.get("block") else "grid"
        for z in top.get("zip", []):
            if set(z) & (set(b) - {"zip"}):
                raise GridError(f"{where}: sets {sorted(set(z) & set(b))}, zipped at the top level; zip them per block")
        merged = {**{k: v for k, v in top.items() if k != "zip"}, **{k: v for k, v in b.items() if k != "zip"}}
        merged["zip"] = list(top.get("zip", [])) + list(b.get("zip", []))
        if "seeds" not in merged:
            raise GridError(f"{where}: no seeds; add e.g. seeds = [1, 2, 3, 4, 5]")
        partials += [(where, p) for p in _table_runs(merged, where, merged["seeds"])]
    runs, seen = [], set()
    for where, p in partials:
        s = run_settings(p, where)
        h = run_hash(s)
        if h not in seen:
            seen.add(h)
            runs.append(s)
    return runs


def run_settings(partial: dict, where: str = "run") -> dict:
    """The frozen settings of a run: every TensileConfig key resolved (defaults filled, types converted)."""
    try:
        if any(k in partial for k in PRESET_KEYS):  # the preset's settings, then the grid's keys
            cfg = preset_config(None, **{**partial, "threads": 1})
        else:
            cfg = TensileConfig.from_mapping({**partial, "threads": 1})
        from ..validate import check_physics

        check_physics(cfg)  # the model's own validity (xi_crit, the JKR contact, dt), before any run starts
    except (ValueError, TypeError) as exc:
        raise GridError(f"{where}: settings {partial}: {exc}") from None
    d = _material_defaults(attrs.asdict(cfg))
    # keys added after sweeps had run (the contact law) count only when set otherwise: the runs of the
    # default law keep their names
    return {k: v for k, v in d.items() if k not in NOT_HASHED and not (k in LATE_KEYS and v == LATE_KEYS[k])}


#: material properties a run may leave at None (the material's value); written out, they name the same run
MATERIAL_DEFAULT_KEYS = ("surface_energy", "critical_rolling_displacement")
#: settings that only decide when the stretch ends after its peak: two runs of one state that differ in
#: them alone read the same stress windows up to the earlier stop (the stretch is deterministic)
STOP_KEYS = ("stop_phi_change",)


def _material_defaults(d: dict) -> dict:
    """``d`` with gamma and xi_crit that equal the material's own value set to None (the default written
    out hashes as the default; no committed run names one, so no run is renamed)."""
    from ..materials import material

    try:
        mat = material(d.get("material") or "ice")
    except ValueError:
        return d
    return {k: (None if k in MATERIAL_DEFAULT_KEYS and v is not None and float(v) == float(getattr(mat, k)) else v)
            for k, v in d.items()}


def normalised_settings(settings: dict) -> dict:
    """The settings of a stored record (any version) as a run of today names them: keys it lacks are
    those added later, at the value that reproduces the runs before them (``LATE_KEYS``); then resolved
    like a grid's run. ``run_hash(normalised_settings(rec["settings"]))`` is the record's file name."""
    full = {**{k: v for k, v in LATE_KEYS.items() if k not in settings}, **settings}
    return run_settings({k: v for k, v in full.items() if k not in NOT_HASHED})


def realization_key(settings: dict) -> str:
    """16 hex digits naming one realization: the normalised settings without ``STOP_KEYS``. Records that
    share it and measured the same P_max are one measurement (``collect`` counts it once)."""
    s = normalised_settings(settings)
    return _digest({k: v for k, v in s.items() if k not in STOP_KEYS})


def _digest(d: dict) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def run_hash(settings: dict) -> str:
    """16 hex digits naming a run: a hash of its resolved settings (key order and int/float spelling do not
    matter; a changed default or a new TensileConfig key renames every run, so results of other code are
    never mixed in; a key of ``LATE_KEYS`` at its default, which reproduces the runs before it, does not)."""
    return _digest({k: v for k, v in settings.items() if k not in NOT_HASHED})


def state_settings(settings: dict) -> dict:
    return {k: v for k, v in settings.items() if k not in STRETCH_KEYS and k not in NOT_HASHED}


def state_hash(settings: dict) -> str:
    """The hash of what a compressed state depends on: every setting but ``STRETCH_KEYS``."""
    return _digest(state_settings(settings))


@attrs.frozen
class Grid:
    name: str
    runs: list
    options: dict
    source: str = ""

    @property
    def checkpoint_every(self):
        return self.options.get("checkpoint_every")

    def with_seeds(self, seeds) -> "Grid":
        """The runs of these seeds only (``sweep --seeds``: the first seeds now, the rest in a later sweep
        of the same grid, which skips what is done). The run hashes do not change."""
        seeds = [int(s) for s in seeds]
        have = sorted({r["seed"] for r in self.runs})
        missing = sorted(set(seeds) - set(have))
        if missing:
            raise GridError(f"{self.name}: --seeds {missing} not in the grid; its seeds are {have}")
        return attrs.evolve(self, runs=[r for r in self.runs if r["seed"] in seeds])


def load_grid(path, quick: bool = False) -> Grid:
    """Read and expand a grid file. ``path`` may also name a grid of the repository's ``grids/`` folder."""
    path = find_grid(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        data = tomllib.loads(raw.decode())
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"{path}: {exc}") from None
    try:
        runs = expand(data, quick=quick)
    except GridError as exc:
        raise GridError(f"{path}: {exc}") from None
    name = os.path.splitext(os.path.basename(path))[0] + ("-quick" if quick else "")
    return Grid(name=name, runs=runs, options=dict(data.get("sweep", {})), source=raw.decode())


def grids_dir() -> str:
    return os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "grids")


def find_grid(path) -> str:
    path = os.fspath(path)
    if os.path.isfile(path):
        return path
    for cand in (os.path.join(grids_dir(), path), os.path.join(grids_dir(), path + ".toml")):
        if os.path.isfile(cand):
            return cand
    raise GridError(f"no grid file {path!r} (nor in {grids_dir()})")


# --- cost model (for --dry-run and the ETA): particle-steps of the compression and of a stretch ---

def _cfg(settings, **over):
    return make_config({k: v for k, v in {**settings, **over}.items() if k in config_keys()})


def estimate_compress_steps(settings: dict, phi_max: float) -> float:
    """Steps to compress from the starting cube to ``phi_max``: the presets' stage model
    (``presets.compression_steps``: dlnL/dt = -min(C_v/t_c, 2 beta c_s,eff(phi)/L) on the stage's own
    100-step grid) from an estimated start, phi_a ~ 0.0085 (N/1024)^-0.58 at the first image contact
    (0.003 (N/1024)^-0.58 for the isolated cube); seeds scatter x0.5-2 around it (measured for seeds 1-5
    at N = 256, 1024, 4096). A run's own prediction starts from its real cube instead."""
    from ..protocol.presets import compression_steps

    cfg = _cfg(settings, phi_init=phi_max)
    start = getattr(cfg, "compression_start", "isolated")
    phi_a = (0.0085 if start == "first_contact" else 0.003) * (cfg.n / 1024) ** -0.58
    if phi_max <= phi_a:
        return 0.0
    return float(compression_steps(cfg, phi_a))


def estimate_stretch_steps(settings: dict) -> float:
    """Steps of a stretch, 1.7 L0 / (2 v_b dt) (L_x grows to ~2.7 L0 before the stop rule ends it; measured
    1.4-2.4 at N = 256 and 1024), plus the relaxation."""
    cfg = _cfg(settings)
    dt = cfg.model().default_dt()
    vb = cfg.resolved_boundary_speed() if hasattr(cfg, "resolved_boundary_speed") else cfg.boundary_speed
    steps = 1.7 * cfg.box_edge() / (2 * vb * dt)
    if hasattr(cfg, "relax_length"):
        steps += cfg.relax_length(dt, cfg.stress_window(dt))
    return steps
