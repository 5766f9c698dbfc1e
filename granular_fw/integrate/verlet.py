"""Velocity Verlet (kick-drift-kick) with contact-pointer rotation.

v(t+dt/2) = v + (dt/2) F/m ;  x(t+dt) = x + dt v(t+dt/2) ;  omega(t+dt/2) = omega + (dt/2) T/I
rot = dt omega(t+dt/2) = dt omega + (dt^2/2) T/I turns every body-fixed contact pointer (model_spec D.2)
v(t+dt) = v(t+dt/2) + (dt/2) F(t+dt)/m ;  omega(t+dt) = omega(t+dt/2) + (dt/2) T(t+dt)/I
"""

from __future__ import annotations

from typing import ClassVar

import attrs
from numba import njit

from .base import Integrator


@njit
def first_half(i, x, v, w, f, tau, rot, disp, inv_m, inv_I, dt):
    h = 0.5 * dt
    for a in range(3):
        v[i, a] += h * f[i, a] * inv_m
        w[i, a] += h * tau[i, a] * inv_I
        s = v[i, a] * dt
        x[i, a] += s
        disp[i, a] += s
        rot[i, a] = w[i, a] * dt


@njit
def second_half(i, v, w, f, tau, inv_m, inv_I, dt):
    h = 0.5 * dt
    for a in range(3):
        v[i, a] += h * f[i, a] * inv_m
        w[i, a] += h * tau[i, a] * inv_I


@attrs.frozen
class VelocityVerlet(Integrator):
    name: ClassVar[str] = "velocity_verlet"

    def build_kernels(self):
        return first_half, second_half
