"""3-vector helpers on tuples (registers, no allocation) for the numba kernels: the public module a part
or a plugin law uses (``from granular_fw.contact.vec import add, cross, dot, scale``).

Each is ``@njit(inline="always")``: inlined into the kernel that calls it. ``granular_fw.contact._vec`` (their
home before issue 28) re-exports them.
"""

import math

from numba import njit


@njit(inline="always")
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(inline="always")
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(inline="always")
def axpy(s, a, b):
    """s*a + b"""
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


@njit(inline="always")
def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(inline="always")
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(inline="always")
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(inline="always")
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(inline="always")
def normalize(a):
    s = 1.0 / math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (s * a[0], s * a[1], s * a[2])


@njit(inline="always")
def rotate(n, th):
    """Rotate the unit vector n by the rotation vector th to second order, renormalised without a root.

    m = n + th x n + (1/2) th x (th x n) is the Taylor series of exp([th]x) n, error O(|th|^3), and
    |m|^2 = 1 + eps with eps = |th|^4/4 + (|n|^2 - 1). The factor (3 - |m|^2)/2 is one Newton step of
    1/sqrt(|m|^2) from 1, so |n'|^2 = 1 - (3/4) eps^2 + O(eps^3): the drift of |n| does not accumulate
    (each step squares it) and no sqrt or division is spent (kernel k2; tests/test_kernel_k2.py bounds it).
    """
    c1 = cross(th, n)
    c2 = cross(th, c1)
    mx = n[0] + c1[0] + 0.5 * c2[0]
    my = n[1] + c1[1] + 0.5 * c2[1]
    mz = n[2] + c1[2] + 0.5 * c2[2]
    s = 1.5 - 0.5 * (mx * mx + my * my + mz * mz)
    return (s * mx, s * my, s * mz)
