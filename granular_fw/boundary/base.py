"""Abstract boundary.

A boundary owns space, as jax-md's ``space`` does: the box state (a float64 array, layout below,
held by the Simulation), the minimum image, wrapping and the box motion. Everybody else goes through
its methods (``edges``, ``volume``, ``minimum_image``, ``set_motion``, ``motion``, ``stop``); only
the boundary's own kernels touch the slots. The two ``@njit`` kernels the engine inlines into its step: ``advance_box(box, dt)`` moves the box by one step and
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


#: slots of the box array (see the layout above)
EDGES, INVERSE_EDGES, IMAGE_VELOCITY, EDGE_SPEED, STRAIN_RATE = (slice(0, 3), slice(3, 6), slice(6, 9),
                                                                slice(9, 12), slice(12, 15))


class Boundary(abc.ABC):
    """The space of a simulation. Attribute values (lengths, speeds, rates) describe the initial box;
    the current state is the box array, read and changed through the methods below."""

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

    # --- space: the box array's meaning, in one place -------------------------------------------
    @staticmethod
    def periodic_axes(box) -> tuple[bool, bool, bool]:
        """Which axes of this box are periodic (1/L > 0)."""
        return tuple(bool(box[3 + a] > 0) for a in range(3))

    @staticmethod
    def edges(box) -> np.ndarray:
        """Edge lengths [m]; inf on open axes."""
        return np.where(box[INVERSE_EDGES] > 0, box[EDGES], np.inf)

    @staticmethod
    def volume(box) -> float:
        """L_x L_y L_z [m^3] of a fully periodic box."""
        if not all(box[3 + a] > 0 for a in range(3)):
            raise ValueError("the volume is defined only for a fully periodic box")
        return float(box[0] * box[1] * box[2])

    @staticmethod
    def minimum_image(box, d) -> np.ndarray:
        """Minimum-image separations d - L floor(d / L + 1/2) for an (..., 3) array of x_i - x_j (open
        axes unchanged). (The engine's compiled ``minimum_image`` multiplies by the stored 1/L instead
        of dividing; the two can differ in the last bit, which is why analysis never mixes them.)"""
        d = np.array(d, dtype=np.float64)
        for a in range(3):
            if box[3 + a] > 0:
                d[..., a] -= box[a] * np.floor(d[..., a] / box[a] + 0.5)
        return d

    @staticmethod
    def set_motion(box, speed=(0.0, 0.0, 0.0), strain_rate=(0.0, 0.0, 0.0)) -> None:
        """Move the edges from the next step on at dL/dt = speed + strain_rate L [m/s] per axis (a
        protocol's handle on the box; the engine's ``advance_box`` applies it)."""
        box[EDGE_SPEED] = np.asarray(speed, dtype=np.float64)
        box[STRAIN_RATE] = np.asarray(strain_rate, dtype=np.float64)

    @staticmethod
    def motion(box) -> dict:
        """The box's current motion: edge speed, strain rate and the last step's dL/dt (image velocity)."""
        return {"speed": box[EDGE_SPEED].copy(), "strain_rate": box[STRAIN_RATE].copy(),
                "image_velocity": box[IMAGE_VELOCITY].copy()}

    @staticmethod
    def stop(box) -> None:
        """Hold the box: no edge motion, and images at rest relative to the box (a stage's end)."""
        box[IMAGE_VELOCITY] = 0.0
        box[EDGE_SPEED] = 0.0
        box[STRAIN_RATE] = 0.0

    @staticmethod
    def restore_motion(box, motion: dict) -> None:
        """Set the motion read earlier with :meth:`motion`."""
        box[EDGE_SPEED] = motion["speed"]
        box[STRAIN_RATE] = motion["strain_rate"]
        box[IMAGE_VELOCITY] = motion["image_velocity"]
