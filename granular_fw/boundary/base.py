"""Abstract boundary.

A boundary owns the box state (a float64 array, layout below) and two ``@njit`` kernels that the
engine inlines into its step: ``advance_box(box, dt)`` moves the box by one step and
``wrap(i, x, v, box) -> dK/m`` wraps particle i back into the box, remapping its velocity by the
image velocity, and returns the kinetic-energy change per unit mass (booked as boundary work).

Box layout: ``[0:3]`` edges L (a huge finite number on open axes), ``[3:6]`` 1/L (0 = open),
``[6:9]`` dL/dt of the last step (the image velocity of the next image), ``[9:12]`` constant edge
speed, ``[12:15]`` strain rate (dL/dt = speed + rate * L).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

BOX_SIZE = 15


class Boundary(abc.ABC):
    name: ClassVar[str] = ""

    @abc.abstractmethod
    def initial_box(self, positions: np.ndarray) -> np.ndarray:
        """Box array for these positions (particles are wrapped into it by the engine)."""

    @abc.abstractmethod
    def build_kernels(self):
        """(advance_box, wrap) ``@njit`` kernels."""

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return (False, False, False)
