"""LAMMPS cross-engine: the LAMMPS geometry holds the fill and the gate releases it.

The runs are skipped where the optional `lammps` package is missing (CI); the tests that need no
LAMMPS (time step, crossing, the "not available" note) run everywhere. LAMMPS runs in a forked
worker (`run_lammps_jobs`), so this pytest process never initialises MPI.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from orepass_app.engine.geometry import sizes_as_diameters
from orepass_app.engine.scenario import load_scenario
from orepass_app.engine.simulation import run
from orepass_app.validation import crossengine
from orepass_app.validation import lammps_engine as le

TINY = Path(__file__).resolve().parent.parent / "scenarios" / "test" / "tiny.toml"


@pytest.fixture(scope="module")
def lammps_ok():
    pytest.importorskip("lammps")
    ok, why = le.check_in_subprocess()
    if not ok:
        pytest.skip(f"LAMMPS not available: {why}")
    return why


@pytest.fixture(scope="module")
def small():
    """The tiny pass with 200 disks and a short flow: seconds in either engine."""
    return load_scenario(TINY).with_overrides(particles={"count": 200},
                                              procedure={"flow_time_s": 0.4,
                                                         "settle_max_s": 1.0})


@pytest.fixture(scope="module")
def both(lammps_ok, small):
    (lm,) = le.run_lammps_jobs([le.LammpsJob(small, seed=3)])
    op = run(small, seed=3)
    return op, lm


def test_time_step_is_a_fraction_of_the_rayleigh_time(small):
    s = le.LammpsSettings()
    d_min, _ = sizes_as_diameters(small.particles)
    t_r = le.rayleigh_time(d_min / 2, small.material.density, s.youngs_modulus, s.poisson)
    # by hand: G = E / 2.6, t_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766)
    g = s.youngs_modulus / (2 * (1 + s.poisson))
    assert t_r == pytest.approx(math.pi * 3e-3 * math.sqrt(2630 / g) / 0.92553, rel=1e-4)
    assert le.time_step(small, s) == pytest.approx(s.dt_fraction * t_r)


def test_lammps_walls_hold_the_fill_while_the_gate_is_shut(both):
    _, lm = both
    assert lm.n_generated == 200
    assert lm.escaped_settle == 0 and lm.lost == 0
    assert lm.discharged_before_release == 0
    assert lm.max_outside_settle_mm == 0.0       # no centre ever beyond a wall face
    assert lm.settle["time"] > 0 and lm.n_particles > 0


def test_lammps_walls_stand_on_the_orepass_wall_faces(both, small):
    """Settled disks touch the gate at y = 0 and the side walls at their inner faces: overlaps
    are small and positive (a wall misplaced by its 2 mm thickness would show -2 mm)."""
    _, lm = both
    d_min, _ = sizes_as_diameters(small.particles)
    assert 0.0 < lm.settled_gate_overlap_mm < 0.05 * d_min * 1e3
    assert 0.0 < lm.settled_side_overlap_mm < 0.05 * d_min * 1e3


def test_discharge_starts_after_the_gate_opens_in_both_engines(both):
    op, lm = both
    for name, t, mass, released in (
            ("orepass", op.series["discharge"]["t"], op.series["discharge"]["mass"], None),
            ("lammps", lm.series["discharge"]["t"], lm.series["discharge"]["mass"],
             lm.mass_at_release)):
        t, mass = np.asarray(t), np.asarray(mass)
        assert t[0] == pytest.approx(0.0) and mass[0] == 0.0, name   # nothing out at release
        first = t[np.argmax(mass > 0)]
        assert mass[-1] > 0 and 0.0 < first < 0.25, (name, first)
    assert lm.discharged_mass > 0.5 * lm.mass_at_release
    assert op.discharged_mass > 0
    assert lm.escaped_flow == 0 and lm.lost == 0
    assert not lm.arched and not op.arched


def test_same_fill_in_both_engines(both):
    op, lm = both
    assert op.n_generated == lm.n_generated
    # same seed, same generator: the same disks, so the released masses differ only by the
    # settled packing (the soft fill holds a few more disks below the pass top)
    assert abs(lm.n_particles - op.n_particles) <= 0.1 * op.n_particles


def test_half_crossing():
    assert crossengine.half_crossing([33, 34, 35, 36], [1.0, 1.0, 0.5, 0.0]) == 35.0
    assert crossengine.half_crossing([33, 34, 35], [1.0, 0.75, 0.25]) == pytest.approx(34.5)
    assert crossengine.half_crossing([33, 34], [1.0, 1.0]) is None


def test_no_lammps_is_a_note_not_a_check(monkeypatch, tmp_path):
    from orepass_app.validation.base import Context

    monkeypatch.setattr(le, "check_in_subprocess", lambda: (False, "test: not installed"))
    notes = []
    assert crossengine.run(Context(quick=True, out_dir=tmp_path, progress=notes.append)) == []
    assert crossengine.SKIP_REASON == "LAMMPS not available: test: not installed"
    assert any("LAMMPS not available" in n for n in notes)


# -- LAMMPS's own rolling and cohesion laws (hidden-effect data from another engine) -----------

def _rebound(eta: float, e_target: float, speed: float) -> float:
    """Restitution of a head-on Hertz impact with viscoelastic damping, integrated
    independently of lammps_engine (semi-implicit Euler, 20,000 steps per contact time)."""
    radius, rho, youngs, nu = 3.5e-3, 2630.0, 1e7, 0.3
    r_eff, e_eff = radius / 2, youngs / (2 * (1 - nu ** 2))
    m_eff = rho * 4 / 3 * math.pi * radius ** 3 / 2
    k = 4 / 3 * e_eff * math.sqrt(r_eff) / m_eff
    t_c = 2.87 * (m_eff ** 2 / (r_eff * (4 / 3 * e_eff) ** 2 * speed)) ** 0.2
    d, v, dt = 0.0, speed, t_c / 20000
    while True:
        v += (-k * d ** 1.5 - eta * math.sqrt(r_eff * d) * v) * dt
        d += v * dt
        if d <= 0:
            return -v / speed


@pytest.mark.parametrize("e", [0.3, 0.7])
def test_viscoelastic_damping_gives_the_restitution_at_the_reference_speed(e):
    eta = le.viscoelastic_prefactor(e, 3.5e-3, 2630.0, 1e7, 0.3)
    assert _rebound(eta, e, le.DAMPING_REF_SPEED) == pytest.approx(e, abs=0.01)
    # Brilliantov's law: the same damping dissipates more of a faster impact
    assert _rebound(eta, e, 3.0) < e - 0.02
    assert le.viscoelastic_prefactor(1.0, 3.5e-3, 2630.0, 1e7, 0.3) < 1e-6 * eta


def test_lammps_contact_args_name_its_laws_and_refuse_what_lammps_refuses(small):
    plain = le._contact_args(le.LammpsSettings(), 0.3, 0.7, small)
    assert plain.startswith("hertz/material 1e+07 0.3 0.3 damping coeff_restitution")
    both = le._contact_args(le.LammpsSettings(damping="viscoelastic", surface_energy=0.2,
                                              rolling_mu=0.3), 0.3, 0.7, small)
    assert both.startswith("jkr 1e+07 ") and " 0.3 0.2 damping viscoelastic" in both
    assert both.endswith("rolling sds 1000 0.5 0.3")
    with pytest.raises(ValueError, match="viscoelastic"):
        le._contact_args(le.LammpsSettings(surface_energy=0.2), 0.3, 0.7, small)


def test_lammps_jkr_cohesion_slows_the_pass_and_each_run_says_its_laws(lammps_ok, small):
    """The same 200 disks, seed and damping law: JKR's pull (0.2 J/m2, pull-off 3 pi gamma
    R_eff = 3.3 mN between two 7 mm disks, 0.7 of one's weight) holds the flow back (on
    the 450-disk pass: 11% less discharge rate at this seed)."""
    laws = [le.LammpsSettings(damping="viscoelastic"),
            le.LammpsSettings(damping="viscoelastic", surface_energy=0.2)]
    plain, jkr = le.run_lammps_jobs([le.LammpsJob(small, 3, settings=s) for s in laws],
                                    workers=2)
    assert plain.contact_model["normal"] == "hertz/material"
    assert jkr.contact_model["normal"] == "jkr"
    assert jkr.contact_model["surface_energy_J_m2"] == 0.2
    assert jkr.contact_model["damping"] == "viscoelastic"
    assert jkr.discharged_mass < plain.discharged_mass
    assert set(plain.probe_detail) == set(plain.probes)
