"""The shipped LAMMPS-made measurements (scenarios/crossengine, benchmarks/lammps_hidden.py):
they load under the measurement contract, say where they came from, hold sigmas from 8 trials,
and carry the signal of the effect LAMMPS added beyond their noise, which is what makes them
a test of the loop (the README's "Data from another engine"). No LAMMPS needed."""

from __future__ import annotations

import math

import pytest

from orepass_app.shipped import resolve_scenario
from orepass_app.study.compare import chi2_band
from orepass_app.study.measurements import load_measurements
from orepass_app.study.study_file import load_study

STUDY = resolve_scenario("crossengine/study.toml")


@pytest.fixture(scope="module")
def sets():
    study = load_study(STUDY)
    return study, {name: load_measurements(STUDY.parent / f"lammps_{name}.csv", study)
                   for name in ("plain", "rolling", "cohesion")}


def _key(m):
    return m.case, m.quantity, m.probe, m.time


def test_each_set_says_it_was_made_by_lammps_from_eight_trials(sets):
    study, data = sets
    assert study.measurements.name == "lammps_plain.csv"
    for name, meas in data.items():
        head = (STUDY.parent / f"lammps_{name}.csv").read_text().splitlines()[0]
        assert head.startswith("# Made by LAMMPS") and f"set '{name}'" in head
        assert {m.case for m in meas.rows} == {"pass", "silo"}
        assert all(m.n == 8 and m.sigma > 0 for m in meas.rows)


@pytest.mark.parametrize("name", ["rolling", "cohesion"])
def test_the_added_effect_moves_the_data_beyond_the_noise(sets, name):
    """Over every value both sets hold, the hidden-effect set differs from the plain one by
    far more than two samples of one engine would: chi-square per value above the 99% band's
    top (measured at E = 1 GPa: rolling 4.98 over 55 values, cohesion 5.02 over 29; the band's
    top ~1.6-1.8). The rolling signal sits in the silo (it stops in 3 of 8 trials), the
    cohesion one in both cases (the pass 6.8% slower)."""
    _, data = sets
    plain = {_key(m): m for m in data["plain"].rows}
    zs = [(m.value - plain[_key(m)].value) / math.hypot(m.sigma, plain[_key(m)].sigma)
          for m in data[name].rows if _key(m) in plain]
    assert len(zs) >= 20
    assert sum(z * z for z in zs) / len(zs) > 2 * chi2_band(len(zs))[1], (name, zs)
