"""The next measurement: which quantity would tell two close candidates apart, relative to the
noise it would be measured with.

Real runs of the 450-disk test pass: the plain model against the same pass with the user's
linear drag (docs/examples/fluid_drag.py, c = 5/s). Drag slows the flow, so probe speeds late
in the flow and the discharged mass must separate the two by several sigma, while arching (no
run arches in either) separates nothing; each separation is the formula's, recomputed here.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import pytest

from orepass_app.effects import EffectSpec, load_effects_module
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study import new_cases as nc
from orepass_app.study import next_measurement as nm
from orepass_app.tables import next_measurement_rows
from orepass_app.study.compare import Z_FAIL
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
            out.append(SimpleNamespace(score=s, n_scored=2, z_fail=Z_FAIL, rows=[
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
    result = diagnose(ev, ["air_drag", "plate_friction"], search="bracket")
    assert ("next_measurement" in result) is ranked
    if ranked:
        found = result["next_measurement"]
        assert found["between"] == ["air_drag", "plate_friction"]
        assert found["dbic"] == pytest.approx(dbic)
        assert ev.asked == ["air_drag", "plate_friction"]
        assert "To tell air_drag from plate_friction, measure:" in result["verdict"]["text"]
    else:
        assert ev.asked == []


# -- new cases at other openings (new_cases.py) -------------------------------------------------

def test_variants_scale_each_opening_and_leave_out_what_cannot_be_built():
    quick = load_study(REPO / "scenarios" / "quick" / "study.toml")
    vs = nc.variant_study(quick)
    assert len(vs.cases) == 2 * len(quick.cases)
    for case in vs.cases:
        base = quick.case(case.name.split("@")[0])
        (field, was), (same, now) = nc.opening(base.scenario), nc.opening(case.scenario)
        assert field == same and case.name == f"{base.name}@{field[:-3]}{now:g}mm"
        assert min(abs(now / was - f) for f in nc.WIDTH_FACTORS) < 0.01
        assert case.scenario.particles == base.scenario.particles
        assert case.scenario.procedure == base.scenario.procedure
    assert nc.planned_runs(quick, 3) == 2 * 3 * len(vs.cases)
    silo, coarse = quick.case("silo"), quick.case("coarse")
    tight = dataclasses.replace(quick, cases=(
        # 1.5 x 150 mm would not fit a 200 mm silo; 0.75 x 24 mm is under a 20 mm grain
        dataclasses.replace(silo, scenario=silo.scenario.with_overrides(
            geometry={"orifice_mm": 150.0})),
        dataclasses.replace(coarse, scenario=coarse.scenario.with_overrides(
            geometry={"width_mm": 24.0}))))
    assert [c.name for c in nc.variant_study(tight).cases] == ["silo@orifice112.5mm",
                                                               "coarse@width36mm"]


@pytest.fixture(scope="module")
def variant_runs(two_models):
    """The plain and the drag model on the tiny pass at 45 and 90 mm (8 runs)."""
    study = two_models[0]
    vs = nc.variant_study(study)
    drag = (EffectSpec.of("fluid_drag", {"c": 5.0}),)
    settings = RunSettings(workers=2)
    return {(): run_study(vs, settings), drag: run_study(vs.with_effects(drag), settings)}


def test_new_cases_are_ranked_from_both_models_runs_at_the_new_openings(two_models,
                                                                       variant_runs):
    study, meas, plain, drag = two_models
    ev = SimpleNamespace(study=study, measurements=meas,
                         ensembles=lambda effects, on: variant_runs[tuple(effects)])
    models = tuple(variant_runs)
    proposed = nc.propose(ev, ("plain", "drag"), models, top=10_000)
    assert proposed["cases"] == ["tiny@width45mm", "tiny@width90mm"]
    rows = proposed["rows"]
    assert {r["case"] for r in rows} == set(proposed["cases"]) and not any(
        r["measured"] for r in rows)
    assert [r["separation"] for r in rows] == sorted((r["separation"] for r in rows),
                                                     reverse=True)
    best = rows[0]
    a = ensemble_value(variant_runs[()][best["case"]], best["quantity"], best["probe"],
                       best["time_s"])
    assert best["model_a"] == pytest.approx(a.mean) and best["separation"] >= 3
    # the sentence says whether the new case beats the study's own best measurement
    found = nm.rank(study, meas, ("plain", "drag"), plain, drag)
    text = nc.sentence(dict(proposed, rows=rows[:10]), found)
    here = found["rows"][0]["separation"]
    if best["separation"] > here:
        assert text.startswith(" A new case would part them further: ") and \
            nm.describe(best) in text
    else:
        assert text.startswith(" No case at another opening (x0.75, x1.5) parts them")
    # a file row says which came from a new case
    result = dict(next_measurement=dict(found, new_cases=dict(proposed, rows=rows[:3])))
    table = next_measurement_rows(result)
    assert [r["new_case"] for r in table] == [False] * len(found["rows"]) + [True] * 3
    assert table[-3]["case"] == best["case"] and table[-3]["rank"] == 1


@pytest.mark.parametrize("asked", [True, False])
def test_a_diagnosis_runs_the_two_best_at_new_openings_only_when_asked(two_models,
                                                                      variant_runs, asked):
    drag = (EffectSpec.of("fluid_drag", {"c": 5.0}),)
    ev = _Close(two_models, 4.0)
    calls = []

    def ensembles(effects, on=None):
        calls.append((effects[0].name, on is not None))
        if on is None:
            return ev._runs[effects[0].name]
        assert [c.name for c in on.cases] == ["tiny@width45mm", "tiny@width90mm"]
        return variant_runs[() if effects[0].name == "air_drag" else drag]

    ev.ensembles = ensembles
    result = diagnose(ev, ["air_drag", "plate_friction"], new_cases=asked, search="bracket")
    found = result["next_measurement"]
    assert sorted(calls) == sorted([("air_drag", False), ("plate_friction", False)] +
                                   [("air_drag", True), ("plate_friction", True)] * asked)
    assert ("new_cases" in found) is asked
    if asked:
        assert result["verdict"]["text"].endswith(nc.sentence(found["new_cases"], found))


@pytest.mark.parametrize("valid, total, ranked", [(1, 3, False), (2, 3, True), (1, 1, True)])
def test_a_value_one_run_of_several_holds_is_not_ranked(two_models, monkeypatch, valid, total,
                                                        ranked):
    """Two of three runs arched, the third flowed: its speed has no spread to be judged by
    (its standard error would read 0), so it is not offered as a measurement; a one-seed
    study's single values still are (every value there is one run's)."""
    from orepass_app.study.model_values import EnsembleValue

    study, meas, plain, drag = two_models
    real = nm.ensemble_value

    def value(runs, quantity, probe, time):
        v = real(runs, quantity, probe, time)
        if runs is drag["tiny"] and quantity == "flow_velocity" and probe is None:
            return EnsembleValue(v.mean, 0.0, 0.0, valid, total, "arched")
        return v

    monkeypatch.setattr(nm, "ensemble_value", value)
    rows = nm.rank(study, meas, ("plain", "drag"), plain, drag, top=10_000)["rows"]
    overall = [r for r in rows if r["quantity"] == "flow_velocity" and r["probe"] is None]
    assert len(overall) == int(ranked)
