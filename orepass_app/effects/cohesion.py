"""Cohesion: moisture (liquid bridges) or clay fines pull touching grains together.

At each contact a pull-off force along the contact normal, the capillary-bridge maximum
(Derjaguin approximation for a wetting liquid, Israelachvili, "Intermolecular and Surface
Forces", ch. 17; Willett et al., Langmuir 16 (2000) 9396):

    particle-particle:  F_c = 2 pi gamma R*,   R* = 2 r_a r_b / (r_a + r_b)
    particle-wall:      F_c = 4 pi gamma r_a   (a sphere on a plane)

gamma lumps surface tension and wetting, gamma cos(theta) (water: 0.072 N/m). Each disk is a
sphere (sphere mass), so the force keeps its true ratio to the weight: the granular Bond
number Bo = F_c / (m g) = 1.5 gamma / (rho g r^2) for equal grains grows as 1/r^2, and
cohesion slows the fine fractions far more than the coarse ones: its signature.

Applied as explicit forces before each step on the contacts of the last step (a bridge acts
while the grains touch; rupture distance and hysteresis are not modelled).
"""

from __future__ import annotations

import math

import numpy as np

from ..engine.contact_kernels import cohesion_forces
from .base import Effect, Param, register


def pull_off_force(gamma: float, r_a, r_b=None):
    """F_c (N) between two grains of radii r_a, r_b (m), or a grain and a wall (r_b None)."""
    r_a = np.asarray(r_a, float)
    if r_b is None:
        return 4 * math.pi * gamma * r_a
    r_b = np.asarray(r_b, float)
    return 2 * math.pi * gamma * 2 * r_a * r_b / (r_a + r_b)


@register
class Cohesion(Effect):
    name = "cohesion"
    summary = "capillary pull-off force at contacts, 2 pi gamma R* (size-dependent, Bond number)"
    params = {"gamma": Param(off=0.0, lo=0.0, hi=0.3, unit="N/m",
                             meaning="effective surface tension gamma cos(theta) of the "
                                     "liquid bridges (water 0.072)")}

    def apply(self, world, bodies, contacts) -> None:
        gamma = self.values["gamma"]
        if contacts is None or len(contacts.a) == 0:
            return
        # contacts.normal points from a towards b (or the wall): pull a that way, b back; one
        # compiled loop over the contacts (engine/contact_kernels.py), pull_off_force's law
        world.add_force(cohesion_forces(contacts.a, contacts.b, contacts.normal, world.radius,
                                        gamma))
