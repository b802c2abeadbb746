"""A user-written effect: linear drag from a viscous interstitial fluid (slurry, wet fines).

    F = -c m v        (c in 1/s: the rate at which the fluid would stop a free grain)

Load it with `orepass ... --effects-module docs/examples/fluid_drag.py`; a scenario or study
then names it under [[effects]] like a built-in one.
"""

import numpy as np

from orepass_app.effects import Effect, Param, register


@register
class FluidDrag(Effect):
    name = "fluid_drag"
    summary = "linear drag -c m v from a viscous fluid between the grains"
    params = {"c": Param(off=0.0, lo=0.0, hi=50.0, unit="1/s",
                         meaning="drag rate: the fluid stops a free grain in about 1/c s")}
    needs_contacts = False          # apply() gets contacts=None: no contact read for us
    # a drag on grains at rest is zero, so the settled bed is the same with it or without:
    # `diagnose --reuse-settle` may release our models from the baseline's settle
    acts_while_settling = False

    def apply(self, world, bodies, contacts) -> None:
        force = np.zeros((len(world.radius), 2))
        force[bodies.pid] = -self.values["c"] * world.mass[bodies.pid, None] * bodies.vel
        world.add_force(force)
