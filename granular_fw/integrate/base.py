"""Abstract integrator: two per-particle ``@njit`` kernels the engine inlines around the force pass.

``first_half(i, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt)`` advances to the force evaluation
(and writes the rotation vector ``rot[i]`` that turns body-fixed contact history this step);
``second_half(i, v, w, f, tau, inv_m, inv_I, dt)`` completes the step with the new forces.
"""

from __future__ import annotations

import abc
from typing import ClassVar


class Integrator(abc.ABC):
    name: ClassVar[str] = ""

    @abc.abstractmethod
    def build_kernels(self):
        """(first_half, second_half) ``@njit`` kernels."""

    def check_dt(self, dt: float, model) -> float:
        bound = model.max_stable_dt()
        if not (dt > 0 and dt <= bound):
            raise ValueError(
                f"dt = {dt:.4g} s is outside the stable range (0, {bound:.4g}] s for "
                f"{type(model).__name__} (default {model.default_dt():.4g} s)"
            )
        return dt
