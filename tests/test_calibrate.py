"""`orepass calibrate`: the error falls, the value is recovered, the calibrated study runs.

On synthetic data from a known truth (the README's user effect, docs/examples/fluid_drag.py,
hidden at c = 5 1/s), so "recovered" has a meaning.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import pytest
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.effects import get_effect
from orepass_app.study.calibrate import FreeParam, calibrate, coarse_grid, effect_params
from orepass_app.study.diagnose import GRID_POINTS, search_grid
from orepass_app.study.compare import compare
from orepass_app.effects import EffectSpec, load_effects_module
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study.measurements import load_measurements
from orepass_app.study.study_file import load_study

REPO = Path(__file__).resolve().parent.parent
USER_EFFECT = REPO / "docs" / "examples" / "fluid_drag.py"
STUDY = ('[study]\nname = "two"\nseeds = 3\n[[cases]]\nname = "medium"\nscenario = '
         '"quick/medium"\n[[cases]]\nname = "fine"\nscenario = "quick/fine"\n')


def test_unit_coordinates_round_trip():
    for fp in (FreeParam("x", "a", 0.0, 0.3, 0.01, True),
               FreeParam(None, "friction_wall", 0.0, 1.5, 0.7, False)):
        for x in (fp.hi * 2e-3, 0.1, fp.hi):
            assert fp.from_unit(fp.to_unit(x)) == pytest.approx(x)
        assert fp.from_unit(-1) >= fp.lo and fp.from_unit(2) == pytest.approx(fp.hi)


def _two_minima(gamma: float) -> float:
    """chi-square over cohesion's gamma: a broad local minimum (6 at u 0.55, gamma ~ 0.013)
    and a narrow deeper one (2 at u 0.84, gamma ~ 0.1), u its unit coordinate (log)."""
    u = FreeParam("cohesion", "gamma", 0.0, 0.3, 0.0, True).to_unit(gamma)
    return 10 - 4 * math.exp(-((u - 0.55) / 0.1) ** 2) - 8 * math.exp(-((u - 0.84) / 0.04) ** 2)


def _landscape(asked: list):
    def evaluate(effects, material):
        gamma = dict(effects[0].values)["gamma"] if effects else 0.0
        asked.append(gamma)
        chi = _two_minima(gamma)
        return SimpleNamespace(score=chi, rows=[SimpleNamespace(z=math.sqrt(chi))], n_scored=1)
    return evaluate


def test_one_parameter_starts_off_then_diagnoses_grid_then_searches_its_best_bracket():
    """Bounded Brent over the whole range settles in the broad local minimum its first
    golden-section points fall near; after diagnose's coarse grid it searches between the
    best grid point's neighbours and finds the deeper one. The start (the effect off) and the
    grid points are asked for exactly as diagnose asks (the cached runs)."""
    free = effect_params("cohesion", {})
    grid = coarse_grid(free, 20)
    assert grid == search_grid(get_effect("cohesion").params["gamma"], GRID_POINTS)
    asked: list = []
    off = [dataclasses.replace(free[0], start=0.0)]
    found = calibrate(_landscape(asked), off, max_evals=20, grid=grid)
    assert asked[:1 + len(grid)] == [0.0] + grid
    assert found["start"]["values"] == {"cohesion.gamma": 0.0}
    assert found["best"]["values"]["cohesion.gamma"] == pytest.approx(0.1, rel=0.1)
    assert len(found["history"]) <= 21
    blind = calibrate(_landscape([]), free, max_evals=20)
    assert blind["best"]["values"]["cohesion.gamma"] < 0.03      # the local minimum


def test_no_grid_for_several_values_material_fields_or_a_small_budget():
    assert coarse_grid(effect_params("cohesion", {}), GRID_POINTS + 2) is None
    assert coarse_grid(effect_params("cohesion", {}), GRID_POINTS + 3) is not None
    assert coarse_grid(effect_params("grain_shape", {}) + effect_params("cohesion", {}),
                       30) is None
    assert coarse_grid([FreeParam(None, "friction_wall", 0.0, 1.5, 0.7, False)], 30) is None


# Both variants are slow tests (one case, quick/medium: 5 min on 2 cores at load ~1.5; two
# cases with quick/fine's 1,500 grains: 14 min idle). The default set keeps the loop's proof in
# tests/test_diagnose.py (the hidden drag named, its value fitted within 30 %, the score at the
# noise floor) and calibrate's own run in tests/test_resume.py (the error falls, a resumed
# calibration equals an uninterrupted one).
ONE_CASE = STUDY.split("[[cases]]\nname = \"fine\"")[0]


@pytest.mark.slow
@pytest.mark.parametrize("text", [ONE_CASE, STUDY], ids=["medium", "medium+fine"])
def test_calibrate_recovers_a_hidden_value_and_writes_a_study_that_agrees(tmp_path, text):
    from rrd_tools import Rrd

    study = tmp_path / "study.toml"
    study.write_text(text)
    meas = tmp_path / "m.csv"
    runner = CliRunner()
    res = runner.invoke(cli.app, ["synth", str(study), "--hide", "fluid_drag:c=5", "--seeds",
                                  "4", "--effects-module", str(USER_EFFECT), "--csv",
                                  str(meas)])
    assert res.exit_code == 0, res.output
    out = tmp_path / "cal"
    res = runner.invoke(cli.app, ["calibrate", str(study), "--measurements", str(meas),
                                  "--effect", "fluid_drag", "--effects-module",
                                  str(USER_EFFECT), "--max-evals", "12", "--out", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "calibrate.json").read_text())
    best = data["best"]
    assert best["values"]["fluid_drag.c"] == pytest.approx(5.0, rel=0.3)
    assert best["score"] < data["start"]["score"] / 2
    assert len(data["history"]) <= 13          # the budget and the response-surface check
    assert data["best"]["score"] <= data["luckiest"]["score"] * 3
    # the error falls: the running best is non-increasing
    running = [min(h["chi2"] for h in data["history"][:i + 1])
               for i in range(len(data["history"]))]
    assert running == sorted(running, reverse=True)
    # the calibrated study runs and agrees with the measurements
    load_effects_module(USER_EFFECT)
    moved = tmp_path.parent / f"{tmp_path.name}-moved"
    shutil.copytree(tmp_path, moved)          # the study, the measurements and cal/ together
    cal = load_study(moved / "cal" / "calibrated.toml")
    assert cal.effects == (EffectSpec("fluid_drag", (("c", best["values"]["fluid_drag.c"]),)),)
    m = load_measurements(cal.measurements, cal)    # the copy beside the moved study
    cmp = compare(cal, m, run_study(cal, RunSettings(workers=2)))
    assert cmp.score == pytest.approx(best["score"], rel=1e-9)     # the same runs, exactly
    # within 1.5x the noise floor, the true model's own score. One score is one draw of a
    # chaotic ensemble (it scatters by +-0.4 here), so both are the median over three seed
    # sets, the same sets for both (paired)
    truth = load_study(study).with_effects((EffectSpec.of("fluid_drag", {"c": 5.0}),))

    def median_score(st):
        return float(np.median([compare(st, m, run_study(dataclasses.replace(
            st, first_seed=first), RunSettings(workers=2))).score for first in (1, 101, 201)]))

    calibrated, floor = median_score(cal), median_score(truth)
    assert calibrated <= 1.5 * max(floor, 1.0), (calibrated, floor)
    # the recording holds the score per iteration
    rrd = Rrd(out / "calibrate.rrd")
    scores = [r[2][0] for c in rrd.chunks["/score"] for r in
              [(None, None, v) for v in c.to_record_batch().column("Scalars:scalars")
               .to_pylist()]]
    assert len(scores) == len(data["history"])
    assert scores[-1] == pytest.approx(best["score"]) and min(scores) < scores[0] / 2


@pytest.mark.parametrize("args, expected", [
    ([], "nothing to fit"),
    (["--effect", "cohesion:gamma=5"], "outside the physical range"),
    (["--free", "density"], "'density' cannot be freed"),
])
def test_calibrate_bad_options_are_one_line(tmp_path, args, expected):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    (tmp_path / "m.csv").write_text("case,quantity,probe,time_s,value,sigma,n\n"
                                    "medium,arched,,,0,0.1,3\nfine,arched,,,0,0.1,3\n")
    res = CliRunner().invoke(cli.app, ["calibrate", str(study), "--measurements",
                                       str(tmp_path / "m.csv"), *args,
                                       "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and expected in res.output, res.output


def test_a_calibrated_study_moves_with_its_folder(tmp_path):
    """calibrated.toml names its files relative to its folder (a shipped scenario by its
    shipped name): the whole project copied elsewhere still loads, to the same study."""
    import tomllib

    from orepass_app.study.study_file import study_toml

    proj = tmp_path / "proj"
    proj.mkdir()
    (proj / "own.toml").write_text((REPO / "scenarios" / "quick" / "fine.toml").read_text())
    (proj / "study.toml").write_text(STUDY.replace("[study]\n", '[study]\nmeasurements = '
                                                   '"m.csv"\n').replace('"quick/fine"',
                                                                         '"own.toml"'))
    (proj / "m.csv").write_text("case,quantity,probe,time_s,value,sigma,n\n"
                                "medium,arched,,,0,0.1,3\nfine,arched,,,0,0.1,3\n")
    study = load_study(proj / "study.toml")
    fitted = (EffectSpec.of("cohesion", {"gamma": 0.1234567890123}),)
    cal = dataclasses.replace(study.with_effects(fitted).with_material({"friction_wall": 0.55}),
                              measurements=proj / "m.csv")
    (proj / "cal").mkdir()
    (proj / "cal" / "calibrated.toml").write_text(study_toml(cal, proj / "cal", "a note"))
    data = tomllib.loads((proj / "cal" / "calibrated.toml").read_text())
    assert data["study"]["measurements"] == "../m.csv"
    assert [c["scenario"] for c in data["cases"]] == ["quick/medium.toml", "../own.toml"]

    moved = tmp_path / "elsewhere" / "proj"
    shutil.copytree(proj, moved)
    shutil.rmtree(proj)
    again = load_study(moved / "cal" / "calibrated.toml")
    assert again.effects == fitted and again.material == {"friction_wall": 0.55}
    assert again.measurements.resolve() == (moved / "m.csv").resolve()
    assert Path(again.case("fine").scenario_path).resolve() == (moved / "own.toml").resolve()
    for a, b in zip(again.cases, cal.cases):
        assert dataclasses.replace(a.scenario, source="") == dataclasses.replace(b.scenario,
                                                                                 source="")
    assert load_measurements(again.measurements, again).rows


def test_a_score_over_fewer_values_says_so():
    """Seen on lopes2019: gravel 1 arched in its one seed, its velocity had no model value, and
    the score fell (5.7 -> 4.6) while chi-square, the objective, rose (28 -> 43.6)."""
    from orepass_app.study.calibrate import score_text

    whole = dict(score=5.549, chi2=27.7, scored=5, values_measured=5)
    short = dict(score=4.642, chi2=43.57, scored=4, values_measured=5)
    assert score_text(whole) == "5.549"
    assert score_text(short) == "4.642 on 4 of 5 values (chi-square 43.6)"
