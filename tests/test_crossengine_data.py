"""The shipped LAMMPS-made measurements (scenarios/crossengine, benchmarks/lammps_hidden.py):
they load under the measurement contract, say where they came from, hold sigmas from 8 trials,
and carry the signal of the effect LAMMPS added beyond their noise, which is what makes them
a test of the loop (the README's "Data from another engine"). No LAMMPS needed."""

from __future__ import annotations

import math

import pytest

from orepass_app.shipped import resolve_scenario
from orepass_app.study.measurements import load_measurements
from orepass_app.study.study_file import load_study

STUDY = resolve_scenario("crossengine/study.toml")


@pytest.fixture(scope="module")
def sets():
    study = load_study(STUDY)
    return study, {name: load_measurements(STUDY.parent / f"lammps_{name}.csv", study)
                   for name in ("plain", "rolling", "cohesion")}


def _overall(meas, case: str):
    (row,) = [m for m in meas.rows if m.case == case and m.quantity == "flow_velocity"
              and m.probe is None]
    return row


def test_each_set_says_it_was_made_by_lammps_from_eight_trials(sets):
    study, data = sets
    assert study.measurements.name == "lammps_plain.csv"
    for name, meas in data.items():
        head = (STUDY.parent / f"lammps_{name}.csv").read_text().splitlines()[0]
        assert head.startswith("# Made by LAMMPS") and f"set '{name}'" in head
        assert {m.case for m in meas.rows} == {"pass", "silo"}
        assert all(m.n == 8 and m.sigma > 0 for m in meas.rows)


@pytest.mark.parametrize("name, case", [("rolling", "pass"), ("cohesion", "pass")])
def test_the_added_effect_slows_the_flow_beyond_the_noise(sets, name, case):
    """rolling sds (mu_roll 0.3): the pass 3.6% slower; jkr (0.2 J/m2): 6.5% slower; each more
    than 3 combined standard errors from the plain set."""
    _, data = sets
    plain, hidden = _overall(data["plain"], case), _overall(data[name], case)
    z = (plain.value - hidden.value) / math.hypot(plain.sigma, hidden.sigma)
    assert z > 3, (name, case, plain.value, hidden.value, z)
