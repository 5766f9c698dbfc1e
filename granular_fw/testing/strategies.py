"""Hypothesis strategies for small random DEM scenes (SI units).

Every strategy takes the monomer ``radius`` [m] and a ``speed`` scale [m/s], so it serves any contact
model. Geometry comes from a NumPy generator seeded by a drawn integer (fast, reproducible, and
hypothesis still shrinks the size, the seed and the kinematic scales)::

    from hypothesis import given
    from granular_fw.testing.strategies import clusters

    @given(clusters(radius=1e-7, min_size=2, max_size=20))
    def test_something(cluster):
        sim = granular_fw.Simulation(cluster.positions, cluster.velocities, cluster.spins,
                                     contacts=cluster.contacts)
"""

from __future__ import annotations

import attrs
import numpy as np
from hypothesis import strategies as st

__all__ = ["Cluster", "random_tree", "random_rotation", "clusters", "two_body_collisions", "separated_pairs"]


@attrs.frozen(eq=False)
class Cluster:
    """A scene: (N, 3) positions [m], velocities [m/s], spins [rad/s] and (M, 2) seeded contacts."""

    positions: np.ndarray
    velocities: np.ndarray
    spins: np.ndarray
    contacts: np.ndarray
    seed: int = 0

    @property
    def n(self) -> int:
        return self.positions.shape[0]

    def permuted(self, perm) -> "Cluster":
        """The same scene with particle k renamed to inverse(perm)[k]: new[i] = old[perm[i]]."""
        perm = np.asarray(perm)
        inv = np.argsort(perm)
        return Cluster(self.positions[perm], self.velocities[perm], self.spins[perm],
                       inv[self.contacts] if len(self.contacts) else self.contacts, self.seed)

    def transformed(self, rotation=None, shift=None) -> "Cluster":
        """Rigidly rotated (3x3 proper rotation) and shifted copy; velocities and spins rotate too."""
        q = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        t = np.zeros(3) if shift is None else np.asarray(shift, dtype=float)
        return Cluster(self.positions @ q.T + t, self.velocities @ q.T, self.spins @ q.T,
                       self.contacts.copy(), self.seed)


def random_tree(n, radius, rng, distance=None, clearance=1.02):
    """n monomers, each attached at centre distance ``distance`` (default 2 r0) to a random earlier one,
    no other pair closer than ``clearance`` * 2 r0. Returns (positions centred on their mean, bonds)."""
    d0 = 2.0 * radius if distance is None else float(distance)
    x = np.zeros((n, 3))
    bonds = []
    k = 1
    tries = 0
    while k < n:
        tries += 1
        if tries > 1000 * n:
            raise RuntimeError("random_tree: could not place monomers")
        p = int(rng.integers(0, k))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        cand = x[p] + d0 * u
        dist = np.linalg.norm(x[:k] - cand, axis=1)
        dist[p] = np.inf
        if np.all(dist > 2.0 * radius * clearance):
            x[k] = cand
            bonds.append((p, k))
            k += 1
    x -= x.mean(axis=0)
    return x, np.array(bonds, dtype=np.int64).reshape(-1, 2)


def random_rotation(rng) -> np.ndarray:
    """Uniform random proper rotation matrix."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


@st.composite
def clusters(draw, radius, min_size=2, max_size=50, speed=1.0, spin=None, zero_momentum=False,
             bond_distance=None):
    """A random tree cluster of 2..50 monomers in contact (seeded contacts at centre distance
    ``bond_distance``, default 2 r0), with Gaussian velocities (rms ``speed`` times a drawn factor in
    [0.05, 1]) and spins (rms ``spin``, default speed / radius, times a drawn factor in [0, 1])."""
    n = draw(st.integers(min_size, max_size))
    seed = draw(st.integers(0, 2**32 - 1))
    vf = draw(st.floats(0.05, 1.0))
    wf = draw(st.floats(0.0, 1.0))
    rng = np.random.default_rng(seed)
    x, bonds = random_tree(n, radius, rng, distance=bond_distance)
    v = rng.normal(size=(n, 3)) * speed * vf / np.sqrt(3.0)
    if zero_momentum:
        v -= v.mean(axis=0)
    w_scale = speed / radius if spin is None else spin
    w = rng.normal(size=(n, 3)) * w_scale * wf / np.sqrt(3.0)
    return Cluster(x, v, w, bonds, seed)


@st.composite
def two_body_collisions(draw, radius, speed=1.0, gap=0.02, max_impact=0.95, spin=None):
    """Two monomers a small ``gap`` (in r0) apart along x, approaching at a relative normal speed in
    [0.05, 3] * speed, with an impact parameter up to ``max_impact`` * 2 r0, a tangential relative
    speed and random spins (rms up to ``spin``, default speed / radius)."""
    vn = draw(st.floats(0.05, 3.0)) * speed
    vt = draw(st.floats(0.0, 1.0)) * speed
    b = draw(st.floats(0.0, max_impact))
    seed = draw(st.integers(0, 2**32 - 1))
    wf = draw(st.floats(0.0, 1.0))
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0, 2 * np.pi)
    e = np.array([0.0, np.cos(phi), np.sin(phi)])
    half = radius * (1.0 + 0.5 * gap)
    # lateral offset b * 2 r0 * sin, keep the initial centre distance at 2 r0 (1 + gap / 2)
    bo = min(b, 0.999) * 2.0 * half
    ax = np.sqrt((2.0 * half) ** 2 - bo * bo) / 2.0
    x = np.array([-ax * np.array([1.0, 0, 0]) - 0.5 * bo * e, ax * np.array([1.0, 0, 0]) + 0.5 * bo * e])
    t = np.cross([1.0, 0, 0], e)
    v = np.array([0.5 * vn * np.array([1.0, 0, 0]) + 0.5 * vt * t, -0.5 * vn * np.array([1.0, 0, 0]) - 0.5 * vt * t])
    w_scale = speed / radius if spin is None else spin
    w = rng.normal(size=(2, 3)) * w_scale * wf / np.sqrt(3.0)
    return Cluster(x, v, w, np.zeros((0, 2), dtype=np.int64), seed)


@st.composite
def separated_pairs(draw, radius, min_distance, max_distance, speed=1.0):
    """Two monomers at a centre distance in [min_distance, max_distance] along a random direction,
    with random velocities of rms up to ``speed`` and random spins."""
    d = draw(st.floats(min_distance, max_distance))
    seed = draw(st.integers(0, 2**32 - 1))
    vf = draw(st.floats(0.0, 1.0))
    rng = np.random.default_rng(seed)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    x = np.array([0.5 * d * u, -0.5 * d * u])
    v = rng.normal(size=(2, 3)) * speed * vf
    w = rng.normal(size=(2, 3)) * speed * vf / radius
    return Cluster(x, v, w, np.zeros((0, 2), dtype=np.int64), seed)
