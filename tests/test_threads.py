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


