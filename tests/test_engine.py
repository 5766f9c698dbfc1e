"""Engine guarantees: determinism, output-independence, specialisation, bad input."""

import numpy as np
import pytest

import granular_fw as gf
from granular_fw.contact.jkr_dt import JKRDominikTielens
from granular_fw.observe.h5md import H5MDWriter
from granular_fw.observe.ledger import EnergyLedger
from granular_fw.observe.virial import VirialStress
from conftest import random_tree

MODEL = JKRDominikTielens(material="ice")
R0 = MODEL.radius


def scene(n=30, seed=2, **kw):
    x, bonds = random_tree(n, seed, R0, gap=MODEL.constants.delta0)
    rng = np.random.default_rng(seed)
    v = rng.normal(scale=1.0, size=x.shape)
    w = rng.normal(scale=1e7, size=x.shape)
    return gf.Simulation(x, v, w, model=kw.pop("model", MODEL), contacts=bonds, **kw)


def state(sim):
    return np.concatenate([sim.x.ravel(), sim.v.ravel(), sim.w.ravel()])


def test_bitwise_reproducible_and_output_independent(tmp_path):
    a = scene().run(2000)
    b = scene().run(2000)
    assert np.array_equal(state(a), state(b))
    # observers (ledger + virial compiled in, chunked runs, file output) do not change the trajectory
    c = scene(boundary="open", observers=[EnergyLedger(every=7), H5MDWriter(tmp_path / "o.h5", every=333)])
    c.run(1000).run(1000)
    assert np.array_equal(state(a), state(c))


class BrokenRolling(JKRDominikTielens):
    """A rolling law that cannot even be typed: proves the disabled effect is never compiled."""

    @staticmethod
    def _bad(p, ni, nj):
        return p.this_field_does_not_exist

    from numba import njit as _nj

    rolling_torque = staticmethod(_nj(_bad.__func__ if hasattr(_bad, "__func__") else _bad))
    rolling_yield = rolling_torque
    rolling_energy = rolling_torque


DISABLED_CHECK = """
import sys
sys.path.insert(0, "tests")
import numpy as np
from numba.core.errors import TypingError
from test_engine import MODEL, BrokenRolling, scene, state
eff = ("normal", "damping", "sliding")
broken = BrokenRolling(material="ice")
a = scene(model=broken, effects=eff).run(300)  # compiles: rolling and twisting code is absent
b = scene(model=MODEL, effects=eff).run(300)
assert np.array_equal(state(a), state(b))
try:
    scene(model=broken).run(1)
except TypingError:
    sys.exit(7)
sys.exit(1)
"""


def test_disabled_effects_are_not_compiled():
    """An untypable rolling law compiles and runs when rolling is off (bitwise equal to jkr_dt with the
    same effects) and fails to type when rolling is on. Runs in a child process: a failed numba compile
    can leave LLVM state behind that aborts later compiles in the same process."""
    import subprocess
    import sys

    root = __file__.rsplit("/tests/", 1)[0]
    proc = subprocess.run([sys.executable, "-c", DISABLED_CHECK], cwd=root, capture_output=True, text=True)
    assert proc.returncode == 7, proc.stderr[-2000:]
    # the normal forces alone do not depend on which tangential effects are compiled in
    s1 = scene(effects=("normal",))
    s2 = scene(effects=("normal", "rolling", "twisting"))
    s1.prime()
    s2.prime()
    assert np.array_equal(s1.f, s2.f)


def test_parameter_change_does_not_recompile():
    from granular_fw.engine.builder import build_advance

    scene().run(10)
    before = build_advance.cache_info().currsize
    soft = JKRDominikTielens(material=gf.material("ice", surface_energy=0.05), damping_coefficient=0.2)
    sim = scene(model=soft, dt=0.5 * MODEL.default_dt())
    sim.run(10)
    assert build_advance.cache_info().currsize == before
    assert len(sim._advance.signatures) == 1


@pytest.mark.parametrize("kw,match", [
    (dict(dt=-1.0), "dt"), (dict(dt=1e-9), "stable range"), (dict(skin=0.0), "skin"),
    (dict(effects=("normal", "gravity")), "gravity"), (dict(effects=("rolling",)), "normal"),
    (dict(model="no_such_model"), "jkr_dt"), (dict(boundary="nope"), "moving_periodic"),
])
def test_bad_input_is_refused(kw, match):
    with pytest.raises((ValueError, KeyError), match=match):
        scene(**kw)


def test_bad_arrays_are_refused():
    with pytest.raises(ValueError, match="positions"):
        gf.Simulation([[0, 0, np.nan]], model=MODEL)
    with pytest.raises(ValueError, match=r"velocities must have shape"):
        gf.Simulation([[0, 0, 0]], [[0, 0]], model=MODEL)
    with pytest.raises(ValueError, match="twice the cutoff"):
        gf.Simulation([[0, 0, 0]], model=MODEL, boundary=gf.Periodic((3 * R0, 1e-5, 1e-5)))
    with pytest.raises(ValueError, match="poisson_ratio"):
        JKRDominikTielens(material=gf.Material(radius=1e-7, density=1000, surface_energy=0.1, youngs_modulus=7e9,
                                               poisson_ratio=0.7, critical_rolling_displacement=8e-10))
    with pytest.raises(ValueError, match="damping_coefficient"):
        JKRDominikTielens(damping_coefficient=-1)


@pytest.mark.parametrize("field,value", [("v", np.inf), ("v", np.nan), ("x", np.inf), ("x", np.nan)])
@pytest.mark.parametrize("boundary", ["open", "periodic"])
def test_blow_up_is_reported_not_silent(field, value, boundary):
    # an inf/NaN position forces a neighbour rebuild inside the run: it must raise, never bin garbage
    bnd = "open" if boundary == "open" else gf.Periodic((40 * R0,) * 3)
    sim = scene(boundary=bnd)
    sim.run(10)
    getattr(sim, field)[3, 0] = value  # what an unstable step produces
    with pytest.raises(FloatingPointError, match="non-finite"):
        sim.run(10)


def test_neighbour_list_refuses_non_finite_positions():
    from granular_fw.engine.neighbor import build_pairs
    x = np.zeros((4, 3))
    x[:, 0] = np.arange(4) * 2 * R0
    build_pairs(x, np.array([np.inf] * 3 + [0.0] * 3), 3 * R0)
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        build_pairs(x, np.array([np.inf] * 3 + [0.0] * 3), 3 * R0)
