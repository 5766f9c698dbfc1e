import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "granular",
    deadline=None,
    max_examples=int(os.environ.get("GF_HYPOTHESIS_EXAMPLES", "8")),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.load_profile("granular")


def random_tree(n, seed, r0, gap=0.0, box=None):
    """Random tree of n monomers, each attached at centre distance 2 r0 - gap to a random earlier one,
    no overlaps (pairs closer than 2 r0 - gap only along tree bonds). Returns (positions, bonds)."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    bonds = []
    d0 = 2 * r0 - gap
    k = 1
    while k < n:
        p = rng.integers(0, k)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        cand = x[p] + d0 * u
        dd = x[:k] - cand
        if box is not None:
            dd -= box * np.round(dd / box)
        dist = np.linalg.norm(dd, axis=1)
        dist[p] = np.inf
        if np.all(dist > 2 * r0 * 1.02):
            x[k] = cand
            bonds.append((p, k))
            k += 1
    return x, np.array(bonds)


@pytest.fixture(scope="session")
def ice():
    import granular_fw as gf

    return gf.JKRDominikTielens(material="ice")


# skip LLVM teardown at exit (see granular_fw.testing.exit_hooks)
from granular_fw.testing.exit_hooks import pytest_sessionfinish, pytest_unconfigure  # noqa: E402,F401
