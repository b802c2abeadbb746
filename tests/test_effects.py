"""Built-in effects against their formulas on tiny setups."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orepass_app.effects import EffectSpec, available
from orepass_app.errors import InputError
from orepass_app.engine.geometry import build_geometry
from orepass_app.engine.packing import Fill
from orepass_app.engine.scenario import scenario_from_dict
from orepass_app.engine.world import World

G = 9.81
R = 0.005


def incline(theta_deg: float, mu_r: float, mu: float = 0.9):
    """One disk resting on the right wall of a wide pass inclined at theta, rolling down it."""
    rise = 1000.0
    run = rise / math.tan(math.radians(theta_deg))
    data = {"geometry": {"width_mm": 400.0, "run_mm": run, "rise_mm": rise},
            "material": {"friction_particle": mu, "friction_wall": mu,
                         "restitution_particle": 0.0, "restitution_wall": 0.0},
            "particles": {"size_min_mm": 2e3 * R, "size_max_mm": 2e3 * R, "count": 1},
            "effects": [{"name": "rolling_resistance", "mu_r": mu_r}]}
    s = scenario_from_dict(data, "incline-test")
    geom = build_geometry(s)
    a, b = (np.array(p) for p in (geom.walls()[1].a, geom.walls()[1].b))
    t = (b - a) / np.linalg.norm(b - a)
    inward = np.array([-t[1], t[0]])
    centre = a + 0.8 * (b - a) + inward * R
    world = World(s, geom, Fill(positions=centre[None, :], radii=np.array([R])),
                  effects=s.make_effects())
    return world, t


def fitted_acceleration(world, seconds: float, coordinate, skip: int = 0) -> float:
    """Step for `seconds`, record coordinate(position of disk 0) each step, and return twice
    the quadratic coefficient of a fit over the samples after the first `skip`."""
    times, s = [], []
    for _ in range(int(seconds / world.dt)):
        world.step()
        times.append(world.time)
        s.append(float(coordinate(world.read_state().pos[0])))
    return float(np.polyfit(times[skip:], s[skip:], 2)[0] * 2)


def downhill_acceleration(theta_deg: float, mu_r: float, seconds: float = 0.25) -> float:
    world, t = incline(theta_deg, mu_r)
    for _ in range(int(0.02 / world.dt)):        # let the contact form
        world.step()
    return fitted_acceleration(world, seconds, lambda p: -(p @ t))   # distance down the slope


@pytest.mark.parametrize("theta, mu_r", [(30.0, 0.2), (40.0, 0.5), (25.0, 0.0)])
def test_disk_rolls_on_where_tan_theta_exceeds_mu_r(theta, mu_r):
    """m a (1 + I/(m R^2)) = m g (sin theta - mu_r cos theta), I = 2/5 m R^2 (sphere)."""
    th = math.radians(theta)
    expected = G * (math.sin(th) - mu_r * math.cos(th)) / 1.4
    assert downhill_acceleration(theta, mu_r) == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("theta, mu_r", [(30.0, 0.7), (20.0, 0.5)])
def test_disk_is_held_where_tan_theta_is_below_mu_r(theta, mu_r):
    """Below the threshold the disk does not accelerate (it creeps at ~2.5 g sin(theta) dt)."""
    assert math.tan(math.radians(theta)) < mu_r
    free = G * math.sin(math.radians(theta)) / 1.4
    assert abs(downhill_acceleration(theta, mu_r)) < 0.01 * free


def test_effect_parameters_are_checked_against_physical_bounds():
    cls = available()["rolling_resistance"]
    with pytest.raises(InputError, match="physical range"):
        cls(mu_r=2.0)
    with pytest.raises(InputError, match="unknown parameter"):
        cls(mu_rr=0.1)
    with pytest.raises(InputError, match="unknown effect"):
        scenario_from_dict({"particles": {"size_min_mm": 5, "size_max_mm": 6, "count": 10},
                            "effects": [{"name": "magic"}]}, "x.toml")


# -- plate_friction, cohesion, air_drag, wall_friction ----------------------------------------

def one_disk(data_extra: dict, place, *, geometry=None, mu=0.0, e=0.0):
    """A World with one disk placed by `place(geom) -> centre`; geometry in mm."""
    data = {"geometry": geometry or {"width_mm": 400.0, "run_mm": 0.0, "rise_mm": 400.0},
            "material": {"friction_particle": mu, "friction_wall": mu,
                         "restitution_particle": e, "restitution_wall": e},
            "particles": {"size_min_mm": 2e3 * R, "size_max_mm": 2e3 * R, "count": 1}}
    data.update(data_extra)
    s = scenario_from_dict(data, "effect-test")
    geom = build_geometry(s)
    centre = np.asarray(place(geom), float)
    return World(s, geom, Fill(positions=centre[None, :], radii=np.array([R])),
                 effects=s.make_effects())


def on_the_gate(geom):
    return (0.2, R - 2e-5)            # 0.02 mm into the gate's face: the contact exists at t=0


def slide_acceleration(world, theta_deg: float, settle_s: float) -> float:
    """Tilt gravity by theta over the gate, let the contact form, fit x(t) over 0.2 s."""
    th = math.radians(theta_deg)
    world.space.gravity = (G * math.sin(th), -G * math.cos(th))
    for _ in range(int(settle_s / world.dt)):
        world.step()
    return fitted_acceleration(world, 0.2, lambda p: p[0])


@pytest.mark.parametrize("theta, mu_p", [(10.0, 0.1), (4.0, 0.05), (20.0, 0.0)])
def test_plate_friction_slides_at_g_sin_minus_mu_p_cos(theta, mu_p):
    """Gravity tilted by theta over a frictionless floor: the plates' cap is mu_p m g cos
    (the floor's normal force), so a = g (sin theta - mu_p cos theta) (rotation plays no part:
    nothing grips the disk's rim)."""
    world = one_disk({"effects": [{"name": "plate_friction", "mu_p": mu_p}]}, on_the_gate)
    th = math.radians(theta)
    a = slide_acceleration(world, theta, 0.05)
    assert a == pytest.approx(G * (math.sin(th) - mu_p * math.cos(th)), rel=0.02)


@pytest.mark.parametrize("theta, mu_p", [(3.0, 0.08), (5.0, 0.1)])
def test_plate_friction_holds_a_disk_still_below_the_cap(theta, mu_p):
    """Static friction, not a viscous drag: below tan(theta) = mu_p the disk stops and stays."""
    assert math.tan(math.radians(theta)) < mu_p
    world = one_disk({"effects": [{"name": "plate_friction", "mu_p": mu_p}]}, on_the_gate)
    th = math.radians(theta)
    world.space.gravity = (G * math.sin(th), -G * math.cos(th))
    for _ in range(int(0.05 / world.dt)):
        world.step()
    x0 = float(world.read_state().pos[0, 0])
    for _ in range(int(0.5 / world.dt)):
        world.step()
    st = world.read_state()
    assert abs(st.pos[0, 0] - x0) < 1e-5 and abs(st.vel[0, 0]) < 1e-4


def under_the_roof(geom):
    """Just under the upper wall of a pass inclined 10 deg from horizontal (nearly a roof)."""
    wall = next(w for w in geom.walls() if w.name == "left")   # the upper wall here
    a, b = np.array(wall.a), np.array(wall.b)
    inward = -np.asarray(wall.outward, float)
    assert inward[1] < -0.9           # really a roof: its inner face looks down
    return a + 0.5 * (b - a) + inward * (R - 2e-5)


ROOF = {"width_mm": 400.0, "run_mm": 567.13, "rise_mm": 100.0}      # 10 deg


@pytest.mark.parametrize("ratio, hangs", [(1.15, True), (0.85, False)])
def test_cohesion_holds_a_disk_under_a_roof_exactly_when_pull_off_beats_weight(ratio, hangs):
    """4 pi gamma r (sphere on a plane) against the weight's normal part m g cos(10 deg)."""
    from orepass_app.effects.cohesion import pull_off_force

    mass = 2630.0 * 4 / 3 * math.pi * R ** 3
    gamma = ratio * mass * G * math.cos(math.radians(10.0)) / (4 * math.pi * R)
    assert pull_off_force(gamma, R) == pytest.approx(ratio * mass * G * math.cos(0.17453),
                                                     rel=1e-4)
    world = one_disk({"effects": [{"name": "cohesion", "gamma": gamma}]}, under_the_roof,
                     geometry=ROOF, mu=1.0)
    roof = next(w for w in world.geom.walls() if w.name == "left")
    inward = -np.asarray(roof.outward, float)
    gap = []                          # centre's distance below the roof's face, minus r
    for _ in range(int(0.3 / world.dt)):
        world.step()
        gap.append(float((world.read_state().pos[0] - np.array(roof.a)) @ inward) - R)
    if hangs:                         # it may slide along the roof (friction), never off it
        assert max(gap) < 1e-4
    else:
        assert gap[-1] > 0.03         # fell across the pass (69 mm to the lower wall)


def test_cohesion_bond_number_grows_as_one_over_r_squared():
    from orepass_app.effects.cohesion import pull_off_force

    rho, gamma = 2630.0, 0.072
    bond = [pull_off_force(gamma, r, r) / (rho * 4 / 3 * math.pi * r ** 3 * G)
            for r in (0.0025, 0.005)]
    assert bond[0] / bond[1] == pytest.approx(4.0)
    assert bond[0] == pytest.approx(1.5 * gamma / (rho * G * 0.0025 ** 2))


def test_air_drag_gives_the_quadratic_drag_fall_law():
    """v(t) = v_t tanh(g t / v_t), v_t = sqrt(2 m g / (rho_air C_d pi r^2)), from rest."""
    from orepass_app.effects.air_drag import RHO_AIR

    c_d = 1.5
    world = one_disk({"effects": [{"name": "air_drag", "c_d": c_d}]}, lambda g: (0.2, 0.35),
                     geometry={"width_mm": 400.0, "run_mm": 0.0, "rise_mm": 400.0})
    world.remove_wall("gate")
    mass = float(world.mass[0])
    vt = math.sqrt(2 * mass * G / (RHO_AIR * c_d * math.pi * R ** 2))
    for _ in range(int(1.0 / world.dt)):
        world.step()
    v = -float(world.read_state().vel[0, 1])
    assert v == pytest.approx(vt * math.tanh(G * world.time / vt), rel=2e-3)
    assert v < 0.995 * G * world.time       # and it is really slower than free fall


@pytest.mark.parametrize("scale", [0.5, 1.3])
def test_wall_friction_scales_the_wall_coefficient_a_block_slides_with(scale):
    """A disk with rotation locked on the gate, gravity tilted 40 deg: a = g (sin - mu_w cos)
    with mu_w = scale x 0.5 (particle-particle friction stays 0.5 and plays no part)."""
    from orepass_app.engine.simulation import Simulation

    data = {"geometry": {"width_mm": 400.0, "run_mm": 0.0, "rise_mm": 400.0},
            "material": {"friction_particle": 0.5, "friction_wall": 0.5,
                         "restitution_particle": 0.0, "restitution_wall": 0.0},
            "particles": {"size_min_mm": 10.0, "size_max_mm": 10.0, "count": 1},
            "effects": [{"name": "wall_friction", "scale": scale}]}
    sim = Simulation(scenario_from_dict(data, "wall-test"), 1)
    assert sim.scenario.material.friction_wall == pytest.approx(0.5 * scale)
    world = one_disk({"material": {"friction_particle": 0.5,
                                   "friction_wall": sim.scenario.material.friction_wall,
                                   "restitution_particle": 0.0, "restitution_wall": 0.0}},
                     on_the_gate)
    world.lock_rotation()
    th = math.radians(40.0)
    a = slide_acceleration(world, 40.0, 0.02)
    expected = max(0.0, G * (math.sin(th) - 0.5 * scale * math.cos(th)))
    assert a == pytest.approx(expected, rel=0.02, abs=0.02)


def test_every_builtin_effect_is_registered_with_bounds_that_contain_off():
    names = set(available())
    assert {"rolling_resistance", "plate_friction", "cohesion", "wall_friction",
            "air_drag"} <= names
    for cls in available().values():
        import sys

        if not cls.__module__.startswith("orepass_app."):
            continue                  # a user effect another test loaded

        assert sys.modules[cls.__module__].__doc__ and cls.summary
        for p in cls.params.values():
            assert p.lo <= p.off <= p.hi and p.unit and p.meaning


def test_plate_friction_makes_the_base_load_saturate_as_janssen_predicts():
    """Frictionless side walls, so only the plates hold weight: the base load of settled
    columns follows F/W = (lambda / H)(1 - exp(-H / lambda)) and the Janssen length scales as
    1 / mu_p (lambda = D / (2 mu K): the friction coefficient divides it)."""
    import dataclasses

    from orepass_app.engine.scenario import load_scenario
    from orepass_app.validation.janssen import (SCENARIO, fit_length, janssen_fraction,
                                                measure_columns)

    base = load_scenario(SCENARIO).with_overrides(geometry={"width_mm": 90.0},
                                                  material={"friction_wall": 0.0})
    lam = {}
    counts = (100, 250, 500)
    for mu_p in (0.005, 0.02):
        with_plates = dataclasses.replace(base, effects=(EffectSpec.of("plate_friction",
                                                                       {"mu_p": mu_p}),))
        # two packings per height, averaged: one packing's base fraction of a 100-grain
        # column scatters by 0.02-0.03 about the mean, as much as the tolerance below
        cols = measure_columns(counts, (1, 2), workers=2, base=with_plates)
        assert all(c.settle_converged for c in cols)
        H = np.array([np.mean([c.H for c in cols if c.count == n]) for n in counts])
        f = np.array([np.mean([c.fraction for c in cols if c.count == n]) for n in counts])
        assert np.all(np.diff(f) < 0)                       # saturating, not hydrostatic
        lam[mu_p], _ = fit_length(H, f)
        assert np.abs(f - janssen_fraction(H, lam[mu_p])).max() < 0.03
    assert lam[0.005] / lam[0.02] == pytest.approx(4.0, rel=0.15)


@pytest.mark.parametrize("alpha", [0.3, 0.7])
def test_local_damping_falls_at_g_one_minus_alpha_and_rises_against_g_one_plus_alpha(alpha):
    """PFC local damping, F_d = -alpha |F| sign(v): a free ball falls at g (1 - alpha) and a
    ball thrown up slows at g (1 + alpha) (Cundall 1987); one resting on the gate stays put."""
    tall = {"width_mm": 400.0, "run_mm": 0.0, "rise_mm": 4000.0}
    effects = {"effects": [{"name": "local_damping", "alpha": alpha}]}
    for v0, expected in ((0.0, -G * (1 - alpha)), (8.0, -G * (1 + alpha))):
        world = one_disk(effects, lambda g: (0.2, 2.0), geometry=tall)
        world.body(0).velocity = (0.0, v0)
        # 8 m/s up: still rising after 0.3 s
        a = fitted_acceleration(world, 0.3, lambda p: p[1], skip=5)
        assert a == pytest.approx(expected, rel=1e-3)
    world = one_disk(effects, on_the_gate)
    for _ in range(int(0.5 / world.dt)):
        world.step()
    assert abs(float(world.read_state().pos[0, 1]) - R) < 1e-4
    assert np.abs(world.read_state().vel).max() < 1e-3


def test_numerical_effects_are_no_default_diagnosis_candidate():
    from orepass_app.effects import default_candidates

    assert available()["local_damping"].kind() == "numerical"
    assert available()["wall_friction"].kind() == "parameter"
    assert "local_damping" not in default_candidates()
    assert {"plate_friction", "wall_friction", "cohesion"} <= set(default_candidates())
