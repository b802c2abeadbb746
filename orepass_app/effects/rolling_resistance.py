"""Rolling resistance: a moment opposing relative rotation at each contact, PFC `rrlinear` style.

    M_c = -sign(w_rel) * min(mu_r * R_eff * F_n,  I_eff |w_rel| / (dt n_c))

with w_rel = w_a - w_b (a wall does not rotate), R_eff = r_a r_b / (r_a + r_b) for two particles
(PFC's effective radius) and r_a against a wall, F_n the contact's normal force from the last
step's impulse, I_eff = I_a I_b / (I_a + I_b), n_c the larger contact count of the two bodies.
The second term stops the relative rotation within a step instead of reversing it. A disk on an incline then keeps rolling only where tan(theta) > mu_r
(m a (1 + I/(m R^2)) = m g (sin theta - mu_r cos theta)).

It stands in for particle shape and angularity, which round disks lack (Ai et al. 2011,
"Assessment of rolling resistance models in discrete element simulations", Powder Technology
206; Itasca PFC rolling-resistance linear model). Applied as bulk torques between steps, a
disk it holds still creeps at about 2.5 g sin(theta) dt (a few mm/s): the rolling constraint is
not inside pymunk's solver.
"""

from __future__ import annotations

import numpy as np

from ..engine.contact_kernels import rolling_torques
from .base import Effect, Param, register


@register
class RollingResistance(Effect):
    name = "rolling_resistance"
    summary = "moment opposing rolling, capped at mu_r R F_n (shape / angularity proxy)"
    params = {"mu_r": Param(off=0.0, lo=0.0, hi=1.0, unit="-",
                            meaning="rolling resistance coefficient (PFC rr_fric)")}

    def apply(self, world, bodies, contacts) -> None:
        mu_r = self.values["mu_r"]
        if mu_r == 0.0 or len(contacts.a) == 0:
            return
        w = np.zeros(len(world.radius))
        w[bodies.pid] = bodies.angvel
        # each contact may stop at most its share of the relative rotation within one step, so
        # the sum over a body's contacts never overshoots (a Jacobi-style split); one compiled
        # loop (engine/contact_kernels.py) over the contacts
        world.add_torque(rolling_torques(contacts.a, contacts.b, contacts.impulse,
                                         contacts.normal, world.radius, world.inertia, w,
                                         mu_r, world.dt))
