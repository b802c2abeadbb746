"""The next measurement: which quantity would tell two close candidates apart, relative to the
noise it would be measured with.

Real runs of the 450-disk test pass: the plain model against the same pass with the user's
linear drag (docs/examples/fluid_drag.py, c = 5/s). Drag slows the flow, so probe speeds late
in the flow and the discharged mass must separate the two by several sigma, while arching (no
run arches in either) separates nothing; each separation is the formula's, recomputed here.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from orepass_app.effects import EffectSpec, load_effects_module
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study import next_measurement as nm
from orepass_app.study.diagnose import diagnose
from orepass_app.study.measurements import Measurement, Measurements
from orepass_app.study.model_values import ensemble_value
from orepass_app.study.study_file import load_study
from test_diagnose import REPO, TINY_STUDY

@pytest.fixture(scope="module")
def two_models(tmp_path_factory):
    load_effects_module(REPO / "docs" / "examples" / "fluid_drag.py")
    path = tmp_path_factory.mktemp("nm") / "study.toml"
    path.write_text(TINY_STUDY)
    study = load_study(path)
    settings = RunSettings(workers=2)
    plain = run_study(study, settings)
    drag = run_study(study.with_effects((EffectSpec.of("fluid_drag", {"c": 5.0}),)), settings)
    # a file holding one value, with a 5% sigma: the noise a new measurement would have
    v = ensemble_value(plain["tiny"], "flow_velocity", None, None).mean
    meas = Measurements("m.csv", (Measurement("tiny", "flow_velocity", None, None, v,
                                              0.05 * v, 3, 2),))
    return study, meas, plain, drag


def test_the_quantities_drag_changes_rank_first_by_the_formula(two_models):
    study, meas, plain, drag = two_models
    found = nm.rank(study, meas, ("plain", "drag"), plain, drag, top=10_000)
    rows = found["rows"]
    assert found["between"] == ["plain", "drag"]
    new = [r for r in rows if not r["measured"]]
    assert rows[-1]["measured"] and len(new) == len(rows) - 1     # the file's row comes last
    best = new[0]
    assert best["separation"] >= 3, best
    assert best["quantity"] in ("probe_velocity", "discharge_mass", "flow_velocity",
                                "discharge_rate")
    assert best["model_b"] < best["model_a"], "drag must give the lower value"
    a = ensemble_value(plain["tiny"], best["quantity"], best["probe"], best["time_s"])
    b = ensemble_value(drag["tiny"], best["quantity"], best["probe"], best["time_s"])
    sigma = max(0.05 * abs(0.5 * (a.mean + b.mean)), nm.SIGMA_FLOOR[best["unit"]])
    assert best["sigma"] == pytest.approx(sigma)
    assert best["separation"] == pytest.approx(abs(a.mean - b.mean) /
                                               math.sqrt(a.se ** 2 + b.se ** 2 + sigma ** 2))
    arched = next(r for r in rows if r["quantity"] == "arched")
    assert arched["separation"] == 0 and arched["model_a"] == arched["model_b"] == 0
    assert new.index(arched) > new.index(best)
    assert [r["separation"] for r in new] == sorted((r["separation"] for r in new),
                                                    reverse=True)


def test_the_sentence_names_where_and_when(two_models):
    study, meas, plain, drag = two_models
    found = nm.rank(study, meas, ("cohesion", "wall_friction"), plain, drag)
    text = nm.sentence(found, shown=2)
    assert text.startswith(" To tell cohesion from wall_friction, measure: ")
    first = found["rows"][0]
    assert nm.describe(first) in text and f"{first['separation']:.1f} sigma" in text
    assert len(found["rows"]) == 10


class _Close:
    """A stand-in evaluator: two candidates whose BICs differ by `dbic`, the real runs of the
    plain and the drag model behind them."""

    def __init__(self, models, dbic):
        self.study, self.measurements, plain, drag = models
        self._runs = {"air_drag": plain, "plate_friction": drag}
        self.dbic = dbic
        self.asked = []

    def __call__(self, effects=()):
        return self.many([(effects, None)])[0]

    def many(self, models):
        out = []
        for effects, _ in models:
            s = 9.0 if not effects else {"air_drag": 3.0, "plate_friction": 3.0 +
                                         self.dbic / 2}[effects[0].name]
            out.append(SimpleNamespace(score=s, n_scored=2, rows=[
                SimpleNamespace(line=7, agrees=s < 4, z=math.sqrt(s)),
                SimpleNamespace(line=8, agrees=s < 4, z=math.sqrt(s))]))
        return out

    def ensembles(self, effects):
        self.asked.append(effects[0].name)
        return self._runs[effects[0].name]


@pytest.mark.parametrize("dbic, ranked", [(4.0, True), (30.0, False)])
def test_a_diagnosis_ranks_measurements_only_when_its_two_best_are_close(two_models, dbic,
                                                                          ranked):
    ev = _Close(two_models, dbic)
    result = diagnose(ev, ["air_drag", "plate_friction"])
    assert ("next_measurement" in result) is ranked
    if ranked:
        found = result["next_measurement"]
        assert found["between"] == ["air_drag", "plate_friction"]
        assert found["dbic"] == pytest.approx(dbic)
        assert ev.asked == ["air_drag", "plate_friction"]
        assert "To tell air_drag from plate_friction, measure:" in result["verdict"]["text"]
    else:
        assert ev.asked == []
