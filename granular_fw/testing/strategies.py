"""Hypothesis strategies for small random DEM scenes (SI units).

Every strategy takes the monomer ``radius`` [m] and a ``speed`` scale [m/s], so it serves any contact
model. Geometry comes from a NumPy generator seeded by a drawn integer (fast, reproducible, and
hypothesis still shrinks the size, the seed and the kinematic scales). The strategies at the extremes
(``extreme_materials``, ``impacts``, ``damping_fractions``, ``rotating_clusters``,
``overlapping_starts``; used by ``tests/test_hard_cases.py``, listed in ``docs/hard_cases.md``) span the
ranges of issue 12: r0 1e-8..1e-3 m, gamma 1e-3..1 J/m^2, E 1e8..1e11 Pa, impacts from 0.01 v_stick to
100 m/s; the impact ones need a JKR-DT model (they use ``granular_fw.checks``)::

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

__all__ = ["Cluster", "random_tree", "random_rotation", "clusters", "two_body_collisions", "separated_pairs",
           "log_uniform", "extreme_materials", "impact_speeds", "impacts", "damping_fractions", "rotating_clusters",
           "overlapping_starts", "OverlappingStart"]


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


# ---------------------------------------------------------------------------------------- extremes
def log_uniform(lo, hi):
    """Floats spread uniformly in log between ``lo`` and ``hi`` (> 0)."""
    lo, hi = float(lo), float(hi)
    if not 0.0 < lo <= hi:
        raise ValueError(f"log_uniform needs 0 < lo <= hi, got {lo!r}, {hi!r}")
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: float(min(max(10.0**e, lo), hi)))


@st.composite
def extreme_materials(draw, base="ice", radius=(1e-8, 1e-3), surface_energy=(1e-3, 1.0),
                      youngs_modulus=(1e8, 1e11), valid_only=True, strain_limit=0.1):
    """A :class:`~granular_fw.materials.Material` from preset ``base`` with r0, gamma and E drawn
    log-uniformly over the given ranges (issue 12: r0 10 nm..1 mm, gamma 1e-3..1 J/m^2, E 1e8..1e11 Pa).
    ``valid_only`` rejects draws whose JKR equilibrium overlap delta0 exceeds ``strain_limit`` R
    (``granular_fw.checks.check_model_validity`` warns there; about 5 % of the default cube) and those whose
    contact radius a0 is below the base's xi_crit (refused there: the smallest r0, gamma and stiffest E)."""
    from hypothesis import assume

    from ..materials import derived, material

    m = material(base, radius=draw(log_uniform(*radius)), surface_energy=draw(log_uniform(*surface_energy)),
                 youngs_modulus=draw(log_uniform(*youngs_modulus)))
    if valid_only:
        c = derived(m)
        assume(c.delta0 <= strain_limit * c.reduced_radius)
        assume(c.xi_roll_crit < c.a0)  # xi_crit below the contact radius (checks.xi_crit_range, issue 29)
    return m


def impact_speeds(model, min_factor=0.01, max_speed=100.0):
    """Relative impact speeds [m/s] log-uniform from ``min_factor`` v_stick
    (``granular_fw.checks.sticking_velocity``) to ``max_speed``."""
    from ..checks import sticking_velocity

    lo = min_factor * sticking_velocity(model)
    return log_uniform(lo, max(lo, float(max_speed)))


@st.composite
def impacts(draw, model, min_factor=0.01, max_speed=100.0, max_impact=0.9, spin=0.0, gap_steps=3.0):
    """A two-monomer impact for a JKR-DT ``model``: the relative speed from :func:`impact_speeds`, an
    impact parameter b in [0, ``max_impact``] (in units of 2 r0) in a random direction normal to the
    approach (x), random spins of rms ``spin`` [rad/s]. The centres start ``gap_steps`` steps of
    approach apart (at least 1e-3 delta_c), so even 0.01 v_stick meets within a few steps. Returns
    ``(cluster, speed, b)``."""
    v = draw(impact_speeds(model, min_factor, max_speed))
    b = draw(st.one_of(st.just(0.0), st.floats(0.0, max_impact)))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    c = model.constants
    r0 = c.r0
    gap = max(gap_steps * v * model.default_dt(), 1e-3 * c.delta_c)
    d = 2.0 * r0 + gap
    phi = rng.uniform(0.0, 2.0 * np.pi)
    e = np.array([0.0, np.cos(phi), np.sin(phi)])
    off = b * 2.0 * r0
    ax = np.sqrt(d * d - off * off)
    x = np.array([[0.0, 0.0, 0.0], ax * np.array([1.0, 0.0, 0.0]) + off * e])
    x -= x.mean(axis=0)
    vel = np.array([[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]])
    w = rng.normal(size=(2, 3)) * spin / np.sqrt(3.0)
    return Cluster(x, vel, w, np.zeros((0, 2), dtype=np.int64), seed), v, b


def damping_fractions(low=0.02, high=0.95):
    """Fractions of the damping stability bound (``granular_fw.checks.damping_bound``): log-uniform in
    [``low``, ``high``] for the stable side; pass ``low`` > 1 for the unstable side."""
    return log_uniform(low, high)


@st.composite
def rotating_clusters(draw, radius, min_size=3, max_size=20, surface_speed=(0.01, 10.0), bond_distance=None):
    """A tree cluster (seeded contacts at ``bond_distance``, default 2 r0) turning rigidly about its
    centre of mass: v_i = Omega x (x_i - x_cm), omega_i = Omega, with |Omega| r_max = a surface speed
    drawn log-uniformly from ``surface_speed`` [m/s] and a random axis."""
    n = draw(st.integers(min_size, max_size))
    seed = draw(st.integers(0, 2**32 - 1))
    us = draw(log_uniform(*surface_speed))
    rng = np.random.default_rng(seed)
    x, bonds = random_tree(n, radius, rng, distance=bond_distance)
    x -= x.mean(axis=0)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rmax = max(float(np.sqrt((x * x).sum(axis=1)).max()), radius)
    omega = axis * us / rmax
    v = np.cross(omega, x)
    w = np.tile(omega, (n, 1))
    return Cluster(x, v, w, bonds, seed)


@attrs.frozen(eq=False)
class OverlappingStart:
    """Positions [m] with planted bad pairs (sorted (i, j), i < j) and, for a periodic scene, the box
    edges [m] (None: open)."""

    positions: np.ndarray
    bad_pairs: tuple
    box_lengths: tuple | None = None


@st.composite
def overlapping_starts(draw, radius, min_size=2, max_size=30, min_overlap=0.1, max_overlap=2.0,
                       max_bad=3, periodic=None):
    """Monomers on a loose grid (site spacing 8 r0) with 1..``max_bad`` planted pairs that
    coincide or overlap by ``min_overlap``..``max_overlap`` r0 (2 r0 is coincident), along a random
    direction. ``periodic`` (None: draw) puts the scene in a periodic box whose faces the planted pairs
    may straddle (minimum image)."""
    n = draw(st.integers(max(min_size, 2), max_size))
    nbad = draw(st.integers(1, max(1, min(max_bad, n // 2))))
    seed = draw(st.integers(0, 2**32 - 1))
    per = draw(st.booleans()) if periodic is None else bool(periodic)
    coincide = draw(st.booleans())
    rng = np.random.default_rng(seed)
    spacing = 8.0 * radius  # a planted partner sits within 2 r0 of its site: any other pair stays >= 3.6 r0 apart
    m = int(np.ceil(n ** (1.0 / 3.0)))
    sites = np.array([(i, j, k) for i in range(m) for j in range(m) for k in range(m)], dtype=float)[:n] * spacing
    x = sites + rng.uniform(-0.2, 0.2, size=sites.shape) * radius
    order = rng.permutation(n)
    bad = []
    for q in range(nbad):
        i, j = int(order[2 * q]), int(order[2 * q + 1])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        ov = 2.0 if (coincide and q == 0) else float(rng.uniform(min_overlap, max_overlap))
        x[j] = x[i] + (2.0 - ov) * radius * u
        bad.append((min(i, j), max(i, j)))
    box = None
    if per:
        L = m * spacing
        box = (L, L, L)
        x -= 0.5 * L - 0.5 * spacing + rng.uniform(0.0, spacing, size=3)  # shift: some pairs straddle a face
        x -= L * np.floor(x / L + 0.5)
    return OverlappingStart(x, tuple(sorted(bad)), box)
