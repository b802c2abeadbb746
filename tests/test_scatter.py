"""One seed per case: the model's own scatter comes from a pilot, not 0.

With one seed an ensemble has no spread, and a z that takes the DEM's chaotic seed-to-seed
scatter as 0 misstates every miss. The pilot runs the plain model on 3 seeds; its
spread stands in as the one-seed model's standard error, with 2 degrees of freedom in
Welch's t."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study.compare import compare, normal_equivalent_z
from orepass_app.study.measurements import Measurement, Measurements
from orepass_app.study.scatter import PILOT_SEEDS, pilot_scatter
from orepass_app.study.study_file import load_study

TINY = Path(__file__).resolve().parent.parent / "scenarios" / "test" / "tiny.toml"


def test_one_seed_takes_the_pilots_scatter_and_its_degrees_of_freedom(tmp_path):
    (tmp_path / "s.toml").write_text(f'[study]\nname = "s"\nseeds = 1\n[[cases]]\n'
                                     f'name = "tiny"\nscenario = "{TINY}"\n')
    study = load_study(tmp_path / "s.toml")
    one = run_study(study, RunSettings(workers=2))
    v1 = one["tiny"][0].discharge_rate
    pilot = run_study(study, RunSettings(workers=2), seeds=PILOT_SEEDS)["tiny"]
    rates = [r.discharge_rate for r in pilot]
    # a sigma a quarter of the model's own scatter: the case the pilot exists for
    sigma = float(np.std(rates, ddof=1)) / 4
    meas = Measurements("m.csv", (Measurement("tiny", "discharge_rate", None, None, 0.8 * v1,
                                              sigma, 3, 2),))
    scatter = pilot_scatter(study, meas, RunSettings(workers=2), None)
    assert scatter.runs == PILOT_SEEDS
    spread, k = scatter.spread[("tiny", "discharge_rate", None, None)]
    assert pilot[0].discharge_rate == v1                 # the pilot's first seed is the run's
    assert k == 3 and spread == pytest.approx(np.std(rates, ddof=1)) and spread > 0
    plain, piloted = compare(study, meas, one), compare(study, meas, one, scatter)
    assert plain.rows[0].model_se == 0 and piloted.rows[0].model_se == spread
    assert "3-seed pilot" in piloted.rows[0].note
    residual = v1 - 0.8 * v1
    assert piloted.rows[0].z == pytest.approx(
        normal_equivalent_z(residual, sigma, 3, spread, 3))
    # the model scatters four times more than the sigma: with its scatter the miss is less
    # certain (where the model scatters little the pilot can raise z: Welch's t then has more
    # degrees of freedom than the measurement's 2; on an Intel Xeon the tiny pass's scatter
    # was far above a 2% sigma, on an AMD EPYC not: the runs follow the CPU's float paths)
    assert abs(piloted.rows[0].z) < abs(plain.rows[0].z)


def test_no_pilot_where_every_case_has_two_seeds_or_more(tmp_path):
    (tmp_path / "s.toml").write_text(f'[study]\nname = "s"\nseeds = 2\n[[cases]]\n'
                                     f'name = "tiny"\nscenario = "{TINY}"\n')
    study = load_study(tmp_path / "s.toml")
    assert pilot_scatter(study, Measurements("m.csv", ()), RunSettings(workers=1), None) is None
