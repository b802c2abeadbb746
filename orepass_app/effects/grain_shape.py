"""Grain shape: angular grains in place of disks, as a candidate the loop can hide, fit and try.

Round disks roll where crushed rock interlocks: the seed paper names the sphericity of its
disks as what kept its model from the gneiss, and the ore-pass surveys (Hadjigeorgiou & Lessard,
Int. J. Rock Mech. Min. Sci. 44, 2007) find angular fragments hang up where round ones flow.
This effect turns a scenario's grains into the seeded convex polygons of
`engine/grain_shapes.py` with the given angularity (0 = disks, 1 = sharp corners), keeping
their sieve sizes, vertex counts and elongations as the scenario's [particles] states them.
It is physics (kind "physics"): `diagnose` tries it by default, `synth --hide
grain_shape:angularity=0.8` hides it, `calibrate --effect grain_shape` fits it, and
`sweep --param grain_shape.angularity=0:1:5` sweeps it.
"""

from __future__ import annotations

from .base import Effect, Param, register


@register
class GrainShape(Effect):
    name = "grain_shape"
    summary = "angular grains: convex polygons of the given angularity instead of disks"
    params = {"angularity": Param(off=0.0, lo=0.0, hi=1.0, unit="-",
                                  meaning="corner sharpness of the polygons (0 = disks, "
                                          "1 = sharp corners)",
                                  linear=True)}
    needs_contacts = False

    def particle_overrides(self, particles) -> dict:
        return {"shape": "polygon", "angularity": self.values["angularity"]}
