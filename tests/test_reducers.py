"""Observer-declared per-contact reducers (observe/reducers.py): compiled into the step only when
declared, equal to the same sums in numpy at every step, no effect on the trajectory, bitwise the same
for any thread count, and carried through checkpoints."""


import numpy as np
import pytest
from numba import njit

import granular_fw as gf
from granular_fw.observe.base import Observer
from granular_fw.observe.reducers import ContactFabric, ContactReducer, FabricReducer, declared
from conftest import random_tree

R0 = 0.1e-6


def _sim(observers, n=64, seed=2, speed=3.0, **kw):
    x, bonds = random_tree(n, seed, R0)
    rng = np.random.default_rng(seed)
    return gf.Simulation(x, velocities=rng.normal(0, speed, x.shape), spins=rng.normal(0, 1e7, x.shape),
                         model=gf.JKRDominikTielens(material="ice"), contacts=bonds, observers=observers, **kw)


class NumpyFabric(Observer):
    """The fabric sums from the state after each step, in numpy (the reference)."""

    every = 1

    def __init__(self):
        self.rows = []

    def observe(self, sim):
        pairs = sim.contacts()
        d = sim.separations(pairs)
        n = d / np.linalg.norm(d, axis=1)[:, None]
        sel = sim.touching != 0
        f = sim.fc[sel]
        nn = np.einsum("ka,kb->ab", n, n)
        self.rows.append((sim.step, len(pairs), nn, float(np.einsum("ka,ka->", f, n))))


def test_fabric_equals_numpy_at_every_step():
    fab, ref = ContactFabric(every=1), NumpyFabric()
    sim = _sim([fab, ref])
    sim.run(300)
    rec = fab.as_arrays()
    by_step = {s: (nc, nn, fn) for s, nc, nn, fn in ref.rows}
    assert len(rec["step"]) == 300
    for s, z, F, fn in zip(rec["step"], rec["coordination_number"], rec["fabric"], rec["normal_force_N"]):
        nc, nn, fsum = by_step[s]
        assert z == pytest.approx(2 * nc / sim.n, rel=1e-12)
        np.testing.assert_allclose(F, nn / nc, rtol=1e-11, atol=1e-13)
        assert fn == pytest.approx(fsum / nc, rel=1e-9, abs=1e-20)
    assert np.trace(rec["fabric"][-1]) == pytest.approx(1.0, rel=1e-12)
    assert len({nc for _, nc, _, _ in ref.rows}) > 1  # contacts broke or formed: not a frozen list


def test_declaring_a_reducer_leaves_the_trajectory_bitwise_and_the_default_build_unchanged():
    a = _sim([])
    b = _sim([ContactFabric(every=50)])
    a.run(400)
    b.run(400)
    for k in ("x", "v", "w", "hist", "touching"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.reducers == () and b.reducers == (FabricReducer,)
    assert a._advance is not b._advance
    assert "r" not in a._advance.py_func.__name__.split("_")[-1] and "r" in b._advance.py_func.__name__.split("_")[-1]
    with pytest.raises(KeyError, match=r"no reducer 'fabric' declared .* declared: \[\]"):
        a.reducer_totals("fabric")


def test_reducer_totals_are_bitwise_for_any_thread_count():
    tots = []
    for threads in (1, 2):
        s = _sim([ContactFabric(every=100)], n=1100, speed=1.0, parallel=True, threads=threads)
        s.run(200)
        tots.append(s.reducer_totals("fabric"))
    assert np.array_equal(tots[0], tots[1])


def test_fabric_record_continues_through_a_checkpoint(tmp_path):
    a = _sim([ContactFabric(every=25)])
    a.run(100)
    a.checkpoint(tmp_path / "c.h5")
    a.run(100)
    fb = ContactFabric(every=25)
    b = _sim([fb])
    b.restore(tmp_path / "c.h5")
    b.run(100)
    ra, rb = a.observers[0].as_arrays(), fb.as_arrays()
    for k in ra:
        assert np.array_equal(ra[k], rb[k]), k


class PairCount(ContactReducer):
    """A plugin author's reducer: the number of touching pairs with tension (f.n < 0)."""

    name = "tension_pairs"
    size = 1

    @classmethod
    def kernel(cls):
        @njit(inline="always")
        def count(k, dx, dy, dz, fc, ti, tj, hist, acc, c, base):
            if fc[k, 0] * dx + fc[k, 1] * dy + fc[k, 2] * dz < 0.0:
                acc[c, base] += 1.0

        return count


class TensionCount(Observer):
    every = 1
    reducers = (PairCount,)

    def __init__(self):
        self.counts, self.ref, self._last = [], [], None

    def attach(self, sim):
        self._last = sim.reducer_totals("tension_pairs")[0]

    def observe(self, sim):
        t = sim.reducer_totals("tension_pairs")[0]
        self.counts.append(t - self._last)
        self._last = t
        sel = sim.touching != 0
        d = sim.separations(sim.contacts())
        self.ref.append(int(np.sum(np.einsum("ka,ka->k", sim.fc[sel], d) < 0)))


def test_a_user_reducer_needs_no_engine_edit():
    obs = TensionCount()
    sim = _sim([obs, ContactFabric(every=10)])
    sim.run(200)
    assert sim.reducers == (FabricReducer, PairCount)  # by name: fabric, tension_pairs
    assert obs.counts[1:] == obs.ref[1:] and max(obs.ref) > 0


def test_declared_refuses_bad_and_clashing_reducers():
    class Bad(Observer):
        reducers = (int,)

        def observe(self, sim):
            pass

    with pytest.raises(TypeError, match="not a ContactReducer"):
        declared([Bad()])

    class Other(FabricReducer):
        pass

    class Clash(Observer):
        reducers = (Other,)

        def observe(self, sim):
            pass

    with pytest.raises(ValueError, match="two reducers named 'fabric'"):
        declared([ContactFabric(), Clash()])
    with pytest.raises(ValueError, match="every must be >= 1"):
        ContactFabric(every=0)
