"""Threaded build: bitwise equal to the serial build for any thread count (own process: OpenMP)."""

import pytest

from test_engine import scene, state
import numpy as np


@pytest.mark.parametrize("threads", [1, 2])
def test_thread_count_independent(threads):
    # the parallel build; reductions are chunked in a fixed order, so results equal for any thread count
    ref = scene(parallel=True, threads=1).run(500)
    other = scene(parallel=True, threads=threads).run(500)
    serial = scene(parallel=False).run(500)
    assert np.array_equal(state(ref), state(other))
    assert np.array_equal(state(ref), state(serial))




@pytest.mark.parametrize("which", ["compressing", "moving"])
def test_thread_count_independent_under_moving_boundaries(which):
    """Issue 13: the same under a compressing and a moving periodic box (remaps, boundary work)."""
    import granular_fw as gf
    from granular_fw.aggregates import generate_bcca
    from granular_fw.observe.ledger import EnergyLedger

    r0 = 1e-7
    agg = generate_bcca(256, r0, seed=2)
    x = np.asarray(agg.positions)
    from granular_fw.protocol.scene import first_contact_edge

    edge = first_contact_edge(x, 2.1 * r0, float(np.ptp(x, axis=0).max()) + 8 * r0)
    rng = np.random.default_rng(1)
    v = rng.normal(0, 0.5, x.shape)

    def run(**kw):
        box = (gf.CompressingPeriodic((edge,) * 3, strain_rate=-3e6) if which == "compressing"
               else gf.MovingPeriodic((edge,) * 3, boundary_speed=0.5))
        sim = gf.Simulation(x, velocities=v, boundary=box, contacts=agg.contacts,
                            observers=[EnergyLedger(every=100)], **kw)
        return sim.run(600)

    a, b, s = run(parallel=True, threads=1), run(parallel=True, threads=2), run(parallel=False)
    for name in ("x", "v", "w", "box", "work"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.array_equal(getattr(a, name), getattr(s, name)), name
