"""Wall friction: the particle-wall friction coefficient differs from the scenario's value.

Not new physics but a miscalibrated parameter: steel or concrete liners, worn or wet walls
give a particle-wall friction unlike the particle-particle one (the seed sets both to 0.7).
The effect scales the scenario's `material.friction_wall` by `scale` for the whole run, so
a diagnosis that picks it says "nothing is missing, a value is off: friction_wall should be
scale x its value". Bounds: rock on steel 0.3-0.5, rock on rock 0.6-0.9 (Jenike's wall yield
loci; Schulze, "Powders and Bulk Solids", 2008, ch. 8), i.e. about 0.3x to 1.5x the seed's 0.7.
"""

from __future__ import annotations

from .base import Effect, Param, register


@register
class WallFriction(Effect):
    name = "wall_friction"
    summary = "particle-wall friction = scale x material.friction_wall (a value, not physics)"
    params = {"scale": Param(off=1.0, lo=0.3, hi=1.5, unit="-",
                             meaning="factor on material.friction_wall")}
    needs_contacts = False
    is_parameter = True

    def material_overrides(self, material) -> dict:
        return {"friction_wall": material.friction_wall * self.values["scale"]}
