"""`orepass diagnose`: the verdict machinery on data with a known truth.

Fast set: measurements of the plain model -> "nothing_missing" (no fitting needed); a user
effect (docs/examples/fluid_drag.py) hidden by synth is named first and its value recovered
within 30% among candidates that cannot mimic it within their physical bounds. The built-in
effects' recovery on the quick study is the slow set and the confusion-matrix benchmark
(benchmarks/diagnose_confusion.py): they need many more runs.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.study.diagnose import (GRID_POINTS, REFINE_STEPS, Candidate, diagnose,
                                        search_grid, verdict)
from orepass_app.study.compare import Z_FAIL
from orepass_app.study.objective import MISSING_Z, chi2_total
from orepass_app.effects import EffectSpec, Param, load_effects_module
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study.evaluate import Evaluator
from orepass_app.study.measurements import load_measurements, write_measurements
from orepass_app.study.study_file import load_study
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize

REPO = Path(__file__).resolve().parent.parent
USER_EFFECT = REPO / "docs" / "examples" / "fluid_drag.py"
STUDY = '[study]\nname = "one"\nseeds = 3\n[[cases]]\nname = "medium"\nscenario = "quick/medium"\n'
# The recovery test's study: the 450-disk test pass, 2 seeds (half the time of a quick/medium
# run, 40 runs in all: about 80 s on 2 idle cores against 308 s for quick/medium at 3 seeds).
TINY_STUDY = '[study]\nname = "tiny"\nseeds = 2\n[[cases]]\nname = "tiny"\nscenario = "test/tiny"\n'


def _synth(tmp_path, effects=(), seeds=4, study_text=STUDY):
    path = tmp_path / "study.toml"
    path.write_text(study_text)
    study = load_study(path)
    truth = dataclasses.replace(study.with_effects(effects) if effects else study,
                                first_seed=TRUTH_FIRST_SEED)
    rows = synthesize(study, run_study(truth, RunSettings(workers=2), seeds=seeds))
    write_measurements(tmp_path / "m.csv", rows)
    return study, load_measurements(tmp_path / "m.csv", study)


def test_grid_spans_the_bounds_geometrically_or_around_an_inner_off():
    assert search_grid(Param(0.0, 0.0, 0.3, "", ""), 5) == pytest.approx([0.3 / 81, 0.3 / 27, 0.3 / 9, 0.1, 0.3])
    g = search_grid(Param(1.0, 0.3, 1.5, "", ""), 5)
    assert g[0] == 0.3 and g[-1] == 1.5 and 1.0 not in g and len(g) == 5


def test_a_linear_parameter_is_searched_evenly_without_repeating_its_off_bound():
    """Angularity acts about evenly from 0 to 1 (repose 9.6 deg -> 36 deg): a geometric grid
    would spend four of five points below 0.33, and `off` is the baseline already."""
    from orepass_app.effects import get_effect
    p = get_effect("grain_shape").params["angularity"]
    assert not p.acts_over_decades
    assert search_grid(p, 5) == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    assert search_grid(Param(1.0, 0.0, 1.0, "", "", linear=True), 4) == pytest.approx([0, 0.25, 0.5, 0.75])


@pytest.mark.parametrize("kind, status, words", [
    ("physics", "explained", "Missing: e"),
    ("parameter", "explained", "Nothing is missing, a value is off"),
    ("numerical", "explained", "Matched only numerically"),
])
def test_verdict_says_what_kind_of_explanation_the_best_candidate_is(kind, status, words):
    base = dict(score=9.0, bic=90.0, failing=[3, 4])
    best = Candidate(effect="e", kind=kind, params={"p": 0.5}, uncertainty={"p": 0.1},
                     score=1.0, chi2=10.0, bic=12.0, evidence=-6.0, fixes=[3, 4], leaves=[],
                     breaks=[])
    v = verdict(base, [best], (0.7, 1.3))
    assert v["status"] == status and v["effect"] == "e" and v["text"].startswith(words)
    far = dataclasses.replace(best, score=5.0, bic=50.0)       # better, but not in the band
    assert verdict(base, [far], (0.7, 1.3))["status"] == "unexplained"


def _cand(effect="e", **kw):
    base = dict(effect=effect, kind="physics", params={"p": 0.5}, uncertainty={"p": 0.1},
                score=1.0, chi2=10.0, bic=12.0, evidence=-6.0, fixes=[3], leaves=[], breaks=[])
    return Candidate(**{**base, **kw})


@pytest.mark.parametrize("change, reason", [
    (dict(bic=28.2, score=1.2), "under the 2"),             # dBIC 1.8: noise can do that
    (dict(at_bound=["p"]), "needs more than its physical bounds allow"),
    (dict(leaves=[4], fixes=[]), "line(s) 4"),              # in the band, a line still fails
    (dict(score=None), "score none stays above the band"),  # no model value anywhere
])
def test_a_candidate_that_breaks_one_rule_is_never_explained(change, reason):
    """The false alarm of the issue (4.62 -> 4.19, dBIC 0.2, c_d at its bound 1.5, the
    failing row still failing) and each rule alone: "unexplained", with the reason."""
    base = dict(score=1.5, bic=30.0, failing=[4])
    v = verdict(base, [_cand(**change)], (0.7, 1.3))
    assert v["status"] == "unexplained" and v["effect"] is None, v
    assert v["closest"] == "e" and reason in v["text"], v["text"]


def test_a_line_still_failing_is_said_with_the_level_it_fails_beyond():
    base = dict(score=1.5, bic=30.0, failing=[4], z_fail=4.014, values=168)
    v = verdict(base, [_cand(leaves=[4], fixes=[])], (0.7, 1.3))
    assert "line(s) 4 of the measurement file still fail (beyond |z| 4.01, the level for 168 " \
           "values)" in v["text"], v["text"]


def test_the_first_candidate_meeting_every_rule_explains_and_the_one_above_is_named():
    base = dict(score=9.0, bic=90.0, failing=[3])
    capped = _cand("a", bic=10.5, at_bound=["p"])           # best BIC, but at its bound
    inside = _cand("b", bic=12.0)                           # ... and within 2 of it
    v = verdict(base, [capped, inside], (0.7, 1.3))
    assert v["status"] == "explained" and v["effect"] == "b", v
    assert "a (it needs more than its physical bounds allow" in v["text"]
    leaving = _cand("c", bic=8.0, leaves=[3], fixes=[])     # better, but a line still fails
    v = verdict(base, [leaving, inside], (0.7, 1.3))
    assert v["status"] == "explained" and v["effect"] == "b", v


def test_a_candidate_far_behind_one_at_its_bound_is_no_explanation():
    """Cohesion hidden at 0.27 N/m (bound 0.3) was fitted at its bound, 35 BIC ahead of grain
    shape, whose fit met every rule: naming grain shape would be a wrong explanation."""
    base = dict(score=1.86, bic=343.0, failing=[100])
    capped = _cand("cohesion", params={"gamma": 0.3}, bic=111.9, at_bound=["gamma"],
                   score=0.62, fixes=[100])
    inside = _cand("grain_shape", params={"angularity": 0.4}, bic=146.6, score=0.82,
                   fixes=[100])
    v = verdict(base, [capped, inside], (0.75, 1.3))
    assert v["status"] == "unexplained" and v["effect"] is None, v
    assert v["closest"] == "cohesion" and v["within_bounds"] == "grain_shape", v
    assert "cohesion fits better (gamma = 0.3, score 0.62) but needs more than its physical " \
           "bounds allow (gamma at the bound)" in v["text"], v["text"]
    assert "grain_shape with angularity = 0.4 (score 0.82), is 34.7 BIC behind" in v["text"]


def test_a_fit_at_the_far_bound_is_flagged_and_one_inside_is_not():
    from orepass_app.study.diagnose import bounds_reached

    assert bounds_reached("air_drag", {"c_d": 1.5}) == ["c_d"]         # the c_d = 1.5
    assert bounds_reached("air_drag", {"c_d": 1.0}) == []
    assert bounds_reached("air_drag", {"c_d": 0.0}) == []             # off: the baseline
    assert bounds_reached("wall_friction", {"scale": 0.3}) == ["scale"]   # inner off: both


def test_plain_model_data_gives_nothing_missing(tmp_path):
    study, meas = _synth(tmp_path)
    ev = Evaluator(study, meas, RunSettings(workers=2))
    result = diagnose(ev, ["cohesion", "plate_friction"], limits="none")
    assert result["verdict"]["status"] == "nothing_missing"
    assert result["verdict"]["effect"] is None and result["candidates"] == []
    assert ev.runs == 3                         # the baseline only: nothing to explain


def test_user_effect_hidden_by_synth_is_named_and_recovered(tmp_path):
    load_effects_module(USER_EFFECT)
    study, meas = _synth(tmp_path, effects=(EffectSpec.of("fluid_drag", {"c": 5.0}),), seeds=3,
                         study_text=TINY_STUDY)
    ev = Evaluator(study, meas, RunSettings(workers=2))
    result = diagnose(ev, ["air_drag", "fluid_drag"])
    v = result["verdict"]
    assert result["baseline"]["failing"], "the hidden drag must show in the data"
    assert v["status"] == "explained" and v["effect"] == "fluid_drag", v
    assert v["params"]["c"] == pytest.approx(5.0, rel=0.3)
    best, other = result["candidates"]
    assert best["effect"] == "fluid_drag" and best["bic"] < other["bic"]
    assert best["fixes"] and not best["leaves"]
    # calibrated score within 1.5x the noise floor: the true model's own score on these data
    floor = ev((EffectSpec.of("fluid_drag", {"c": 5.0}),)).score
    assert best["score"] <= 1.5 * max(floor, 1.0)
    # air drag within its physical bounds (C_d <= 1.5) cannot explain a strong slow-down: on
    # these 6-8 mm grains its force is under 1% of their weight, so its best C_d is set by the
    # seeds' noise (0 or 0.019, by the search and the CPU's float paths) and its score stays high
    assert other["score"] > result["baseline"]["band_99"][1]
    assert other["score"] >= 0.9 * result["baseline"]["score"]


def test_diagnose_cli_json_has_the_contract_keys(tmp_path):
    study, _ = _synth(tmp_path, seeds=3)
    res = CliRunner().invoke(cli.app, ["diagnose", str(tmp_path / "study.toml"),
                                       "--measurements", str(tmp_path / "m.csv"),
                                       "--candidates", "cohesion", "--json", "--out",
                                       str(tmp_path / "out"), "--limits", "none"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data) >= {"baseline", "candidates", "verdict"}
    assert set(data["verdict"]) >= {"status", "effect", "params"}
    assert data["verdict"]["status"] in ("explained", "nothing_missing", "unexplained")
    assert (tmp_path / "out" / "diagnose.json").exists()
    assert (tmp_path / "out" / "diagnose.rrd").exists()


def test_a_bad_limits_choice_is_one_line_and_exit_2(tmp_path):
    _synth(tmp_path, seeds=2)
    res = CliRunner().invoke(cli.app, ["diagnose", str(tmp_path / "study.toml"),
                                       "--measurements", str(tmp_path / "m.csv"),
                                       "--limits", "some"])
    assert res.exit_code == 2 and "--limits: 'some' is not one of auto, all, none" in res.output


def test_bad_candidate_is_one_line_and_exit_2(tmp_path):
    _synth(tmp_path, seeds=2)
    res = CliRunner().invoke(cli.app, ["diagnose", str(tmp_path / "study.toml"),
                                       "--measurements", str(tmp_path / "m.csv"),
                                       "--candidates", "magic"])
    assert res.exit_code == 2 and "--candidates: unknown effect(s) magic" in res.output


def test_chi2_total_penalises_a_value_the_model_cannot_give(tmp_path):
    study, meas = _synth(tmp_path, seeds=2)
    ev = Evaluator(study, meas, RunSettings(workers=2))
    cmp = ev()
    assert chi2_total(cmp) == pytest.approx(sum(r.z ** 2 for r in cmp.rows))
    before = chi2_total(cmp)
    z0 = cmp.rows[0].z
    cmp.rows[0].z = None                       # as if the model had no value there
    assert chi2_total(cmp) == pytest.approx(before - z0 ** 2 + MISSING_Z ** 2)


class _Landscape:
    """A stand-in for the Evaluator: chi-square is a smooth bowl per candidate (no runs), and
    every point asked for is logged, in order."""

    def __init__(self):
        self.asked: list[tuple] = []

    def __call__(self, effects=()):
        return self.many([(effects, None)])[0]

    def one(self, effects):
        from types import SimpleNamespace
        self.asked.append(tuple(effects))
        z = 3.0
        for e in effects:
            v = dict(e.values)
            z = {"air_drag": 1.0 + abs(v.get("c_d", 0) - 0.7),
                 "plate_friction": 0.5 + 40 * abs(v.get("mu_p", 0) - 0.02),
                 "wall_friction": 2.0 + abs(v.get("scale", 1) - 0.8),
                 "cohesion": 6.0 + abs(v.get("gamma", 0) - 0.1),
                 "grain_shape": 7.0 + abs(v.get("angularity", 0) - 0.5)}[e.name]
        row = SimpleNamespace(z=z, agrees=z < 2, line=7)
        return SimpleNamespace(score=z * z, rows=[row], n_scored=1, z_fail=Z_FAIL)


class _Batched(_Landscape):
    def __init__(self):
        super().__init__()
        self.batches: list[int] = []

    def many(self, models):
        self.batches.append(len(models))
        return [self.one(effects) for effects, _ in models]


def test_candidates_searched_in_one_batch_fit_as_they_would_one_at_a_time():
    """The lockstep search asks every candidate's next points as one batch; each candidate's
    own points, their order and so its fit are those of searching it alone."""
    names = ["air_drag", "plate_friction", "wall_friction"]
    alone = {}
    for n in names:
        ev = _Batched()
        alone[n] = (diagnose(ev, [n], search="bracket")["candidates"][0], ev.asked[1:])
    ev = _Batched()
    together = diagnose(ev, names, search="bracket")
    for c in together["candidates"]:
        fit, points = alone[c["effect"]]
        assert c["params"] == fit["params"] and c["path"] == fit["path"]
        assert [p for p in ev.asked if p and p[0].name == c["effect"]] == points
    # the baseline, then rounds holding every candidate's points: the grids (5 each), ...
    assert ev.batches[0] == 1 and ev.batches[1] == 3 * GRID_POINTS
    assert len(ev.batches) <= 2 + REFINE_STEPS + 1


def test_screening_fits_only_the_front_runners_and_names_what_it_dropped():
    """Five candidates on the bowl landscape (chi-square minima 0.25, 1, 4, 36, 49 on one
    measured value, so BIC = chi-square): the three within SCREEN_DBIC of the best are fitted in full,
    exactly as without screening; the two far behind cost their coarse grid only and are
    named, with their distance, in the verdict and the record."""
    names = ["air_drag", "plate_friction", "wall_friction", "cohesion", "grain_shape"]
    ev = _Batched()
    res = diagnose(ev, names, screen=True, search="bracket")
    scr = res["screening"]
    assert [c["effect"] for c in scr["candidates"]] == [
        "plate_friction", "air_drag", "wall_friction", "cohesion", "grain_shape"]
    assert [c["kept"] for c in scr["candidates"]] == [True, True, True, False, False]
    # cohesion's grid holds its minimum (0.1 = 0.3 / 3); plate friction's best grid point
    # is 0.1 / 9 (its minimum 0.02 lies between two points)
    assert scr["candidates"][3]["dbic"] == pytest.approx(36 - (0.5 + 40 * (0.02 - 0.1 / 9)) ** 2)
    assert {c["effect"] for c in res["candidates"]} == {"air_drag", "plate_friction",
                                                        "wall_friction"}
    for dropped in ("cohesion", "grain_shape"):
        assert sum(1 for p in ev.asked if p and p[0].name == dropped) == GRID_POINTS
        assert f"{dropped} (+" in res["verdict"]["text"]
    full = diagnose(_Batched(), names, screen=False, search="bracket")
    fits = {c["effect"]: c["params"] for c in full["candidates"]}
    assert all(c["params"] == fits[c["effect"]] for c in res["candidates"])
    assert res["verdict"]["effect"] == full["verdict"]["effect"] == "plate_friction"
    assert len(ev.asked) < sum(1 for _ in _asked_without_screening(names))


def _asked_without_screening(names):
    ev = _Batched()
    diagnose(ev, names, screen=False, search="bracket")
    return ev.asked


def test_screening_keeps_two_even_when_one_candidate_leads_far():
    names = ["plate_friction", "cohesion", "grain_shape"]     # minima 0.25, 36, 49
    scr = diagnose(_Batched(), names, screen=True, search="bracket")["screening"]
    assert [c["effect"] for c in scr["candidates"] if c["kept"]] == ["plate_friction",
                                                                      "cohesion"]
    assert "screening" not in diagnose(_Batched(), names[:2], screen=True, search="bracket")   # two: nothing to screen


def test_the_screening_view_runs_half_the_seeds_and_hands_them_to_the_full_one(tmp_path):
    """Evaluator.screening(): the first half of the seeds (at least 2), counted in the parent,
    and through the run cache the parent's evaluation of the same model runs only the rest.
    None where it would save nothing (no run cache, or under 4 seeds... but 3 gives 2)."""
    from orepass_app.runs.cache import RunCache
    from orepass_app.study.measurements import Measurements

    study = tmp_path / "s.toml"
    study.write_text(TINY_STUDY.replace("seeds = 2", "seeds = 4"))
    st = load_study(study)
    settings = RunSettings(workers=2, cache=RunCache(tmp_path / "cache"))
    meas = Measurements("none", ())
    hits = []
    ev = Evaluator(st, meas, settings, on_batch_run=lambda run, cached: hits.append(cached))
    view = ev.screening()
    assert view.seeds == 2 and view.runs_per_model() == 2
    view(())
    assert ev.runs == view.runs == 2 and hits == [False, False]
    ev(())
    assert ev.runs == 6 and sorted(hits[2:]) == [False, False, True, True]
    assert Evaluator(st, meas, settings, seeds=3).screening().seeds == 2
    assert Evaluator(st, meas, settings, seeds=2).screening() is None
    assert Evaluator(st, meas, RunSettings(workers=1), seeds=4).screening() is None
