"""Small numba kernels of hit-and-stick geometry, shared by the BCCA and BPCA generators: a uniform random
rotation, an isotropic direction, an orthonormal frame about it, a uniform impact point on a disk, and the
snap of a moving body onto exact contact.

Separate from bcca.py so that it holds the cluster-cluster algorithm only (the container is in aggregate.py);
bcca.py re-exports these names (bpca.py imports them from there).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["random_rotation", "random_direction", "orthonormal_basis", "random_impact", "snap_to_contact"]


@njit(cache=True)
def random_rotation(rng, r):
    """Fill the 3 x 3 array ``r`` with a uniform random rotation matrix from three uniforms
    (Shoemake 1992, 'Uniform random rotations'). Output buffers keep the merge loop allocation-free."""
    u1 = rng.random()
    u2 = rng.random()
    u3 = rng.random()
    a = math.sqrt(1.0 - u1)
    b = math.sqrt(u1)
    x = a * math.sin(2.0 * math.pi * u2)
    y = a * math.cos(2.0 * math.pi * u2)
    z = b * math.sin(2.0 * math.pi * u3)
    w = b * math.cos(2.0 * math.pi * u3)
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - z * w)
    r[0, 2] = 2.0 * (x * z + y * w)
    r[1, 0] = 2.0 * (x * y + z * w)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - x * w)
    r[2, 0] = 2.0 * (x * z - y * w)
    r[2, 1] = 2.0 * (y * z + x * w)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def random_direction(rng, e):
    """Fill ``e`` with an isotropic unit vector (Archimedes: z uniform in [-1, 1], azimuth uniform)."""
    z = 2.0 * rng.random() - 1.0
    phi = 2.0 * math.pi * rng.random()
    s = math.sqrt(max(0.0, 1.0 - z * z))
    e[0] = s * math.cos(phi)
    e[1] = s * math.sin(phi)
    e[2] = z


@njit(cache=True)
def orthonormal_basis(e, e1, e2):
    """Fill e1, e2 so that (e1, e2, e) is a right-handed orthonormal frame."""
    # cross e with the coordinate axis least aligned with it, for conditioning
    k = 0
    if abs(e[1]) < abs(e[k]):
        k = 1
    if abs(e[2]) < abs(e[k]):
        k = 2
    a0 = 1.0 if k == 0 else 0.0
    a1 = 1.0 if k == 1 else 0.0
    a2 = 1.0 if k == 2 else 0.0
    e1[0] = a1 * e[2] - a2 * e[1]
    e1[1] = a2 * e[0] - a0 * e[2]
    e1[2] = a0 * e[1] - a1 * e[0]
    nrm = math.sqrt(e1[0] ** 2 + e1[1] ** 2 + e1[2] ** 2)
    e1[0] /= nrm
    e1[1] /= nrm
    e1[2] /= nrm
    e2[0] = e[1] * e1[2] - e[2] * e1[1]
    e2[1] = e[2] * e1[0] - e[0] * e1[2]
    e2[2] = e[0] * e1[1] - e[1] * e1[0]


@njit(cache=True)
def random_impact(rng, b_max):
    """Polar coordinates of a point uniform over the disk of radius b_max: (b cos a, b sin a)."""
    rb = b_max * math.sqrt(rng.random())
    ang = 2.0 * math.pi * rng.random()
    return rb * math.cos(ang), rb * math.sin(ang)


@njit(cache=True)
def snap_to_contact(pos, start, stop, p, q, dist):
    """Translate rows [start, stop) of ``pos`` (the moving body, containing q) along the p-q line so that
    |x_q - x_p| = dist to round-off. The travel root is exact only to round-off; this Newton step along the
    pair direction (well conditioned even for grazing hits) removes the residual.
    """
    for _ in range(3):
        w0 = pos[q, 0] - pos[p, 0]
        w1 = pos[q, 1] - pos[p, 1]
        w2 = pos[q, 2] - pos[p, 2]
        d = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        err = dist - d
        if abs(err) <= 2.0e-16 * dist:
            break
        f = err / d
        for i in range(start, stop):
            pos[i, 0] += f * w0
            pos[i, 1] += f * w1
            pos[i, 2] += f * w2
