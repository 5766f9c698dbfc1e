"""Open and (deforming) orthorhombic periodic boundaries.

Periodic images of particle j sit at x_j + k L with velocity v_j + k dL/dt. A particle crossing a
face is wrapped, x -> x -/+ L, and its velocity remapped, v -> v -/+ dL/dt (T19 Eqs. 12-15 for the
moving x faces, where dL_x/dt = 2 v_b; the isotropic analogue for compression, Kataoka et al. 2013).
Particles are never rescaled affinely; only the images move. Spins and contact pointers are
untouched by wrapping.
"""

from __future__ import annotations

import math
from typing import ClassVar

import attrs
import numpy as np
from numba import njit

from ..engine.neighbor import OPEN_LENGTH
from .base import BOX_SIZE, Boundary


@njit
def advance_box(box, dt):
    for a in range(3):
        if box[3 + a] > 0.0:
            rate = box[9 + a] + box[12 + a] * box[a]
            box[6 + a] = rate
            box[a] += rate * dt
            box[3 + a] = 1.0 / box[a]


@njit
def wrap(i, x, v, box):
    dk = 0.0
    for a in range(3):
        if box[3 + a] > 0.0:
            L = box[a]
            h = 0.5 * L
            xa = x[i, a]
            if xa >= h or xa < -h:
                if not np.isfinite(xa):
                    continue  # left for the engine's finite check: an inf would never wrap in
                # images crossed in one go (a loop of x -= L never ends for a runaway particle)
                n = np.floor(xa / L + 0.5)
                xa -= n * L
                if xa >= h:  # rounding at the face
                    xa -= L
                    n += 1.0
                elif xa < -h:
                    xa += L
                    n -= 1.0
                x[i, a] = xa
                vo = v[i, a]
                v[i, a] -= n * box[6 + a]
                dk += 0.5 * (v[i, a] * v[i, a] - vo * vo)
    return dk


def _lengths(value):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"lengths must be three finite numbers > 0 [m], got {value!r}")
    return tuple(arr)


def _finite(instance, attribute, value):
    if not math.isfinite(value):
        raise ValueError(f"{attribute.name} must be finite, got {value!r}")


class _Orthorhombic(Boundary):
    def build_kernels(self):
        return advance_box, wrap

    def _box(self, lengths, periodic, speed=(0, 0, 0), rate=(0, 0, 0)):
        box = np.zeros(BOX_SIZE)
        for a in range(3):
            if periodic[a]:
                box[a] = lengths[a]
                box[3 + a] = 1.0 / lengths[a]
                box[9 + a] = speed[a]
                box[12 + a] = rate[a]
                box[6 + a] = speed[a] + rate[a] * lengths[a]
            else:
                box[a] = OPEN_LENGTH
        return box


@attrs.frozen
class Open(_Orthorhombic):
    """No box: a free cluster in vacuum."""

    name: ClassVar[str] = "open"

    def initial_box(self, positions):
        return self._box((0, 0, 0), (False, False, False))


@attrs.frozen
class Periodic(_Orthorhombic):
    """Fixed periodic box, edges ``lengths`` [m], centred on the origin."""

    name: ClassVar[str] = "periodic"
    lengths: tuple = attrs.field(converter=_lengths)

    @property
    def periodic(self):
        return (True, True, True)

    def initial_box(self, positions):
        return self._box(self.lengths, self.periodic)


@attrs.frozen
class CompressingPeriodic(_Orthorhombic):
    """Isotropic compression by approaching periodic images, dL/dt = strain_rate * L (strain_rate < 0).

    Kataoka et al. (2013) compress at a constant strain rate -C_v / t_c; see ``granular_fw.protocol``
    for the C_v form and the sound-speed check.
    """

    name: ClassVar[str] = "compressing_periodic"
    lengths: tuple = attrs.field(converter=_lengths)
    strain_rate: float = attrs.field(default=0.0, converter=float, validator=_finite)

    @property
    def periodic(self):
        return (True, True, True)

    def initial_box(self, positions):
        r = self.strain_rate
        return self._box(self.lengths, self.periodic, rate=(r, r, r))


@attrs.frozen
class MovingPeriodic(_Orthorhombic):
    """T19 section 2.4: faces normal to ``axis`` at +-L/2 move outward at ``boundary_speed`` v_b
    (L = L0 + 2 v_b t, T19 Eq. 11); the other two axes are periodic and fixed."""

    name: ClassVar[str] = "moving_periodic"
    lengths: tuple = attrs.field(converter=_lengths)
    boundary_speed: float = attrs.field(default=0.0, converter=float, validator=_finite)
    axis: int = attrs.field(default=0)

    @axis.validator
    def _axis(self, attribute, value):
        if value not in (0, 1, 2):
            raise ValueError(f"axis must be 0, 1 or 2, got {value!r}")

    @property
    def periodic(self):
        return (True, True, True)

    def initial_box(self, positions):
        speed = [0.0, 0.0, 0.0]
        speed[self.axis] = 2.0 * self.boundary_speed
        return self._box(self.lengths, self.periodic, speed=speed)
