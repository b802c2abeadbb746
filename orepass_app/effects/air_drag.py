"""Air drag on each grain: quadratic drag of a sphere in still air.

    F = -1/2 rho_air C_d (pi r^2) |v| v,     rho_air = 1.2 kg/m3

C_d is about 0.4-0.5 for a sphere at the Reynolds numbers of falling grains (10^3-10^4;
Clift, Grace & Weber, "Bubbles, Drops and Particles", 1978), up to about 1.2 for angular
fragments. Against the weight the ratio is 3 rho_air C_d v^2 / (8 rho r g): under 1% for
5-25 mm rock at 2 m/s, so within its physical bounds drag cannot explain a large residual.
That is the point of including it: a diagnosis must not "explain" a slow flow with an
impossible drag coefficient.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Effect, Param, register

RHO_AIR = 1.2


@register
class AirDrag(Effect):
    name = "air_drag"
    summary = "quadratic air drag on each grain, 1/2 rho_air C_d pi r^2 v^2"
    params = {"c_d": Param(off=0.0, lo=0.0, hi=1.5, unit="-",
                           meaning="drag coefficient of a grain (sphere 0.47)")}
    needs_contacts = False
    # a drag on grains at rest is zero: the settled bed is the one without drag (only the
    # fill's fall, which the settle erases, is slower)
    acts_while_settling = False

    def apply(self, world, bodies, contacts) -> None:
        r = world.radius[bodies.pid]
        speed = np.hypot(bodies.vel[:, 0], bodies.vel[:, 1])
        k = 0.5 * RHO_AIR * self.values["c_d"] * math.pi * r ** 2
        force = np.zeros((len(world.radius), 2))
        force[bodies.pid] = -(k * speed)[:, None] * bodies.vel
        world.add_force(force)
