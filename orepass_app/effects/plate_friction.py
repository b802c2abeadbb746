"""Plate friction: the front and back plates of a quasi-2D physical model resist the grains.

A laboratory ore pass or silo "in 2D" is a slot between two plates about one grain apart. The
grains press on the plates with a force that grows with the in-plane stress (the Janssen
redirection of vertical into horizontal stress, here out of the plane), and Coulomb friction
on the plates opposes each grain's motion:

    |F_plate| <= mu_p * sum_c F_n,c          (static or sliding, opposing the motion)

where the sum runs over the grain's in-plane contacts (their normal forces from the last
step's impulses) and mu_p lumps the plate friction coefficient with the out-of-plane stress
ratio (mu_plate * K_out, 0.3-0.5 times 0.05-0.2: at most about 0.1). In a packed column the
contact forces on a grain add up to several times the load it passes on, so small values
act strongly: measured, the Janssen length is lambda = 0.27 d / mu_p (d the mean grain
diameter; 8-12 mm disks, mu_p 0.005-0.02). Because the cap grows with depth, a tall settled
column passes part of its weight to the plates and its base load saturates as Janssen's law
says, with a Janssen length proportional to 1 / mu_p (Janssen 1895; Sperl 2006 for the
translation; plate friction in quasi-2D silos: Sperl, Granular Matter 8 (2006); Kondic et
al., "Stress distribution in a 2D silo", Phys. Rev. E (2014)).

Static friction from a force applied between steps, without a constraint in pymunk's solver.
Before each step the plates' force opposes the momentum the grain would reach at the step's
end without them: m (v + g dt) plus its contacts' impulse, predicted as the mean of the last
two steps' (one step's alone carries an impact's one-off push into the prediction, and then
the plates push the grain into the contact: columns settled that way put less of their
weight on the plates than Janssen's law, by 0.015-0.03 of it in the shortest). Where the cap
allows, the force cancels that momentum whole, so a grain whose contacts and weight the
plates balance stays exactly at rest (a fixed point: the same force every step); beyond the
cap it slides, opposed at the cap. Pymunk integrates positions with the velocity a step ends
with, so this force acts on the same step's motion. What the prediction misses (a contact
that opens or closes within the step) is corrected a step later. Forces the other effects
add in the same step are not in the prediction.

Measured against the constraint it replaced (one pivot joint per grain with the cap as its
max_force, pymunk's top-down friction, which doubled Chipmunk's own solver work: 2.25-2.46x a
plain step in benchmarks/effects_cost.py, 1.35x now): validation/janssen.py's columns (90 mm,
frictionless walls, 100-500 grains, four packings per height) give Janssen lengths of 0.534
and 0.135 m at mu_p 0.005 and 0.02 against the joints' 0.526 and 0.143, and follow Janssen's
form to 0.007 of the weight (the joints to 0.012). On the quick study with mu_p 0.01 hidden
at 2% noise, each model scores inside or under the other's band (0.78 and 0.71), and over six
seeds the two give the same mean flow velocities within 1% in four of its five cases (the
coarse case arches in some seeds and not in others).
"""

from __future__ import annotations

import numpy as np

from ..engine.contact_kernels import plate_friction_forces
from .base import Effect, Param, register


@register
class PlateFriction(Effect):
    name = "plate_friction"
    summary = "friction on the front/back plates of a quasi-2D model, ~ in-plane pressure"
    params = {"mu_p": Param(off=0.0, lo=0.0, hi=0.1, unit="-",
                            meaning="plate friction x out-of-plane stress ratio: cap on the "
                                    "plate force per unit in-plane contact force")}

    def setup(self, world) -> None:
        self._last_j = np.zeros((len(world.radius), 2))   # the step before's contact impulses
        self._have_last = False

    def apply(self, world, bodies, contacts) -> None:
        gx, gy = world.space.gravity
        world.add_force(plate_friction_forces(
            contacts.a, contacts.b, contacts.impulse, contacts.normal, bodies.pid,
            bodies.vel, world.mass, float(gx), float(gy), world.dt, self.values["mu_p"],
            self._last_j, self._have_last))
        self._have_last = True
