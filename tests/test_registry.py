"""Plugin registry: entry points, name lookup, class/instance pass-through, ``granular-fw plugins``."""

import importlib.metadata as md
import os
import subprocess
import sys
from pathlib import Path

import attrs
import numpy as np
import pytest

import granular_fw as gf
from granular_fw import registry

ROOT = Path(__file__).resolve().parents[1]

BUILTIN = {
    "granular_fw.contact_models": {"jkr_dt": "granular_fw.contact.jkr_dt:JKRDominikTielens"},
    "granular_fw.boundaries": {"open": "granular_fw.boundary.periodic:Open",
                               "periodic": "granular_fw.boundary.periodic:Periodic"},
    "granular_fw.integrators": {"velocity_verlet": "granular_fw.integrate.verlet:VelocityVerlet"},
    "granular_fw.observers": {"energy_ledger": "granular_fw.observe.ledger:EnergyLedger",
                              "h5md": "granular_fw.observe.h5md:H5MDWriter"},
}


def _installed(dist):
    try:
        md.distribution(dist)
        return True
    except md.PackageNotFoundError:
        return False


needs_main = pytest.mark.skipif(not _installed("granular-fw"),
                                reason="granular-fw is not pip-installed: no entry points to list")
needs_dmt = pytest.mark.skipif(not _installed("granular-fw-dmt"),
                               reason="plugin granular-fw-dmt is not pip-installed")


@pytest.fixture(autouse=True)
def _fresh_registry(monkeypatch):
    """Isolate runtime registrations and the cached entry-point scan."""
    monkeypatch.setattr(registry, "_RUNTIME", {k: {} for k in registry.GROUPS})
    registry.refresh()
    yield
    registry.refresh()


@needs_main
@pytest.mark.parametrize("group", sorted(BUILTIN))
def test_builtins_are_entry_points(group):
    eps = {ep.name: ep for ep in md.entry_points(group=group)}
    for name, target in BUILTIN[group].items():
        assert name in eps, f"{name} missing from entry-point group {group}: {sorted(eps)}"
        assert eps[name].value == target
        assert eps[name].dist.name in ("granular-fw", "granular_fw")
        kind = next(k for k, g in registry.GROUPS.items() if g == group)
        assert eps[name].load() is registry.get_class(kind, name)


def test_groups_are_the_documented_ones():
    assert set(registry.GROUPS.values()) == {
        "granular_fw.contact_models", "granular_fw.boundaries", "granular_fw.integrators",
        "granular_fw.observers", "granular_fw.protocols"}


@needs_dmt
def test_third_party_plugin_found_by_name():
    from granular_fw_dmt import DMTMindlin

    assert registry.available("contact_models")["dmt_mindlin"] == "granular-fw-dmt"
    assert registry.get_class("contact_models", "dmt_mindlin") is DMTMindlin
    sim = gf.Simulation([[0, 0, 0], [3e-7, 0, 0]], model="dmt_mindlin")  # builds nothing until run
    assert isinstance(sim.model, DMTMindlin)


def test_unknown_name_lists_available():
    with pytest.raises(KeyError) as exc:
        registry.get_class("contact_models", "no_such_model")
    msg = str(exc.value)
    assert "no_such_model" in msg and "jkr_dt" in msg
    with pytest.raises(KeyError, match="open.*periodic|periodic.*open"):
        gf.Simulation([[0, 0, 0]], boundary="moebius")
    with pytest.raises(KeyError, match="velocity_verlet"):
        gf.Simulation([[0, 0, 0]], integrator="leapfrog4")
    with pytest.raises(ValueError, match="contact_models"):
        registry.get_class("contact_model", "jkr_dt")  # unknown kind lists the kinds


@pytest.mark.parametrize("spelling", ["jkr_dt", "JKR-DT", "JkrDt", " jkr dt "])
def test_names_are_normalised(spelling):
    assert registry.get_class("contact_models", spelling) is gf.JKRDominikTielens


@attrs.frozen(kw_only=True)
class SofterJKR(gf.JKRDominikTielens):
    """An unregistered subclass, as a script would define it."""


def test_class_or_instance_accepted_directly():
    x = [[0, 0, 0], [3e-7, 0, 0]]
    inst = SofterJKR(damping_coefficient=0.02)
    assert gf.Simulation(x, model=inst).model is inst
    by_class = gf.Simulation(x, model=SofterJKR).model
    assert type(by_class) is SofterJKR
    assert type(gf.Simulation(x, boundary=gf.Open).boundary) is gf.Open
    assert registry.resolve("contact_models", gf.JKRDominikTielens, gf.ContactModel, damping_coefficient=0.3) \
        .damping_coefficient == 0.3
    with pytest.raises(TypeError, match="ContactModel"):
        gf.Simulation(x, model=gf.Open)
    with pytest.raises(TypeError, match="ContactModel"):
        gf.Simulation(x, model=object())
    with pytest.raises(TypeError, match="keyword"):
        registry.resolve("contact_models", inst, damping_coefficient=0.1)


def test_runtime_registration():
    registry.register("contact_models", "softer-jkr", SofterJKR)
    assert registry.get_class("contact_models", "softer_jkr") is SofterJKR
    assert registry.available("contact_models")["softer_jkr"] == "(registered at runtime)"
    with pytest.raises(ValueError, match="exists already"):
        registry.register("contact_models", "softer_jkr", gf.JKRDominikTielens)
    with pytest.raises(ValueError, match="exists already"):
        registry.register("contact_models", "jkr_dt", SofterJKR)
    registry.register("contact_models", "softer_jkr", gf.JKRDominikTielens, clobber=True)
    assert registry.get_class("contact_models", "softer_jkr") is gf.JKRDominikTielens


def test_duplicate_entry_point_names_warn(monkeypatch):
    fake = [md.EntryPoint("dup_model", "granular_fw.contact.jkr_dt:JKRDominikTielens", "granular_fw.contact_models"),
            md.EntryPoint("Dup-Model", "somewhere.else:Other", "granular_fw.contact_models")]
    monkeypatch.setattr(registry.md, "entry_points", lambda group: fake if group == "granular_fw.contact_models" else [])
    registry.refresh()
    with pytest.warns(RuntimeWarning, match="dup_model"):
        found = registry.available("contact_models")
    assert "dup_model" in found
    assert registry.get_class("contact_models", "dup_model") is gf.JKRDominikTielens  # the first wins


def _cli(*args):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "granular_fw.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=120)


@pytest.mark.skipif(not (ROOT / "granular_fw" / "cli.py").exists(),
                    reason="granular_fw/cli.py does not exist yet (no `granular-fw plugins` command to test)")
def test_cli_plugins_lists_every_plugin_with_its_distribution():
    out = _cli("plugins")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    rows = {}
    for line in lines:
        parts = line.split()
        if len(parts) >= 3:
            rows[(parts[0], parts[1])] = line
    for kind in registry.GROUPS:
        for name in registry.available(kind):
            assert (kind, name) in rows, f"`granular-fw plugins` does not list {kind} {name}:\n{out.stdout}"
    assert "[granular-fw]" in rows[("contact_models", "jkr_dt")]
    assert "granular_fw.contact.jkr_dt:JKRDominikTielens" in rows[("contact_models", "jkr_dt")]
    if _installed("granular-fw-dmt"):
        assert "[granular-fw-dmt]" in rows[("contact_models", "dmt_mindlin")]
