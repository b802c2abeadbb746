"""`orepass compare`: measurements from the model's own ensemble agree; a planted 30% error in
the upper pass is found exactly where it was planted; an arching mismatch gets its direction;
the pool gives the single-process numbers; compare.rrd holds what the user needs to see.

The model and the "experiment" use disjoint seeds (the experiment's from synth.TRUTH_FIRST_SEED),
so the agreement test is a real statistical test, not a comparison of a run with itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import defaultdict

import numpy as np
import pytest
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.study.compare import FAMILY_FAIL, Z_FAIL, chi2_band, compare, z_fail
from orepass_app.recording.atomic import json_safe
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study.measurements import load_measurements, write_measurements
from orepass_app.study.model_values import ensemble_value
from orepass_app.study.study_file import load_study
from orepass_app.study.synth import TRUTH_FIRST_SEED, plan_rows, synthesize

SEEDS = 6
STUDY = """
[study]
name = "quick2"
seeds = {seeds}
[[cases]]
name = "medium"
scenario = "quick/medium"
[[cases]]
name = "fine"
scenario = "quick/fine"
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The quick study's medium and fine cases: a truth ensemble and a model ensemble."""
    d = tmp_path_factory.mktemp("compare")
    path = d / "study.toml"
    path.write_text(STUDY.format(seeds=SEEDS))
    study = load_study(path)
    truth = run_study(dataclasses.replace(study, first_seed=TRUTH_FIRST_SEED),
                      RunSettings(workers=2))
    model = run_study(study, RunSettings(workers=2))
    return d, study, truth, model


def _precise_plan(study, truth, model, max_rel_spread=0.06):
    """The synthetic experiment's rows whose scatter over trials and over the model's seeds
    are both under 6%: a 30% error is then 8.7 or more combined sigmas (6 trials, 6 seeds:
    z above 4.4 after Welch's t with about 10 degrees of freedom, beyond the failing level
    of 3.7-3.8 for this file's 40-50 values), so it cannot hide in the noise. Noisier rows
    (the start-up at the upper probes, 10-20% scatter) would need more trials to resolve
    30%."""
    def precise(ensemble, q, probe, t):
        ev = ensemble_value(ensemble, q, probe, t)
        return ev.mean and ev.valid == ev.total and ev.spread <= max_rel_spread * abs(ev.mean)

    return [row for row in plan_rows(study, truth)
            if row[1] == "arched" or (precise(truth[row[0]], *row[1:])
                                      and precise(model[row[0]], *row[1:]))]


def _roundtrip(d, study, rows, name):
    path = d / name
    write_measurements(path, rows)
    return load_measurements(path, study)


def test_own_ensemble_agrees_within_chi_square_spread(setup):
    d, study, truth, model = setup
    meas = _roundtrip(d, study, synthesize(study, truth), "own.csv")
    cmp = compare(study, meas, model)
    lo, hi = chi2_band(cmp.n_scored)
    assert cmp.n_scored == len(meas.rows) > 60
    assert lo <= cmp.score <= hi, (cmp.score, lo, hi)
    assert cmp.failures == [] and all(r.agrees for r in cmp.rows)
    # the failing level is the one for this file's number of values, and each row's verdict
    # follows from its own |z| against it
    assert cmp.z_fail == z_fail(cmp.n_scored) > 3.7
    assert all(r.agrees == (abs(r.z) <= cmp.z_fail) for r in cmp.rows)


@pytest.mark.parametrize("n", [3, 5, 20, 168])
def test_failing_level_holds_the_chance_of_any_false_failure_at_one_percent(n):
    """Files of n values from an agreeing model (z ~ N(0, 1)): a share FAMILY_FAIL of them
    has a value beyond z_fail(n) (Sidak), whatever n; at 3 values the floor of 3 sits above
    Sidak's level, so fewer. 40,000 files: the share's sd is 0.05%, the tolerance 4 sd."""
    z = np.random.default_rng(n).standard_normal((40_000, n))
    share = float(np.mean(np.abs(z).max(axis=1) > z_fail(n)))
    tol = 4 * math.sqrt(FAMILY_FAIL * (1 - FAMILY_FAIL) / z.shape[0])
    if z_fail(n) == Z_FAIL:
        assert share <= FAMILY_FAIL + tol and share == pytest.approx(
            1 - (1 - 0.0027) ** n, abs=tol)
    else:
        assert share == pytest.approx(FAMILY_FAIL, abs=tol)
    # a fixed 3 would fail a third of the agreeing 168-value files somewhere
    if n == 168:
        assert np.mean(np.abs(z).max(axis=1) > Z_FAIL) > 0.3


def test_upper_half_raised_30_percent_fails_exactly_there(setup):
    d, study, truth, model = setup
    rows = synthesize(study, truth, plan=_precise_plan(study, truth, model))
    heights = {c.name: c for c in study.cases}
    from orepass_app.engine.geometry import build_geometry, probe_points

    frac = {}
    for case in study.cases:
        geom = build_geometry(case.scenario)
        frac[case.name] = {pid: y / geom.rise for pid, _, y in probe_points(case.scenario, geom)}
    raised = []
    for i, m in enumerate(rows):
        if m.probe is not None and m.quantity in ("probe_velocity", "flow_velocity") \
                and frac[m.case][m.probe] >= 0.5:
            rows[i] = dataclasses.replace(m, value=m.value * 1.3)
            raised.append(rows[i].line)
    meas = _roundtrip(d, study, rows, "upper30.csv")
    cmp = compare(study, meas, model)
    failing = sorted(r.line for r in cmp.rows if not r.agrees)
    # 5 precise upper-half rows on a CPU with AVX-512, 6 or more without (other float paths)
    assert len(raised) >= 4 and heights
    assert failing == sorted(raised)
    velocity_groups = [f for f in cmp.failures if "velocity" in f["quantity"]]
    assert velocity_groups and len(velocity_groups) == len(cmp.failures)
    for f in velocity_groups:
        assert "upper pass" in f["sentence"] and "model too slow" in f["sentence"], f
    lower = [r for r in cmp.rows if r.probe is not None and frac[r.case][r.probe] < 0.5]
    assert lower and all(r.agrees for r in lower)


def test_arching_mismatch_is_flagged_with_its_direction(setup):
    d, study, truth, model = setup
    rows = [r for r in synthesize(study, truth) if not (r.case == "fine" and
                                                         r.quantity == "arched")]
    rows.append(dataclasses.replace(rows[0], case="fine", quantity="arched", probe=None,
                                    time=None, value=1.0, sigma=0.19, n=3, line=999))
    meas = _roundtrip(d, study, rows, "arched.csv")
    cmp = compare(study, meas, model)
    bad = [r for r in cmp.rows if r.case == "fine" and r.quantity == "arched"]
    assert len(bad) == 1 and not bad[0].agrees and bad[0].z < -cmp.z_fail
    assert bad[0].model == 0.0
    (group,) = [f for f in cmp.failures if f["quantity"] == "arched"]
    assert "fine" in group["sentence"] and "model arches too rarely" in group["sentence"]


def test_pool_gives_the_single_process_numbers(setup):
    _, study, _, model = setup
    small = dataclasses.replace(study, cases=study.cases[:1])
    single = run_study(small, RunSettings(workers=1), seeds=2)
    for a, b in zip(single["medium"], model["medium"][:2]):
        da, db = a.to_json_dict(with_series=True), b.to_json_dict(with_series=True)
        da.pop("wall_time"), db.pop("wall_time")
        # through JSON: an empty probe's speed is nan, and nan != nan in a list comparison
        assert json.dumps(json_safe(da)) == json.dumps(json_safe(db))


def test_compare_cli_writes_json_and_a_readable_recording(setup, tmp_path):
    from rrd_tools import Rrd

    d, study, truth, _ = setup
    path = d / "study_small.toml"
    path.write_text(STUDY.format(seeds=2).replace('[[cases]]\nname = "fine"\nscenario = '
                                                  '"quick/fine"\n', ""))
    small = load_study(path)
    rows = [r for r in synthesize(small, {"medium": truth["medium"]})]
    write_measurements(d / "small.csv", rows)
    res = CliRunner().invoke(cli.app, ["compare", str(path), "--measurements",
                                       str(d / "small.csv"), "--out", str(tmp_path),
                                       "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert "score (chi-square per measured value)" in res.output
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["score"]["values"] == len(rows)
    level = data["score"]["z_fail"]                  # the level for this many values, said
    assert level == z_fail(len(rows)) and f"(|z| > {level:.3g})" in res.output
    assert not (tmp_path / "compare.rrd.partial").exists()
    rrd = Rrd(tmp_path / "compare.rrd")
    probes = sorted({r.probe for r in rows if r.quantity == "probe_velocity"})
    for p in probes:
        for kind in ("model", "measured"):
            ent = f"/cases/medium/probe_velocity/{p}/{kind}"
            assert rrd.chunks.get(ent), ent
    t, v = rrd.series(f"/cases/medium/probe_velocity/{probes[0]}/measured", "flow_time")
    want = sorted((r.time, r.value) for r in rows
                  if r.quantity == "probe_velocity" and r.probe == probes[0])
    assert np.allclose(t, [w[0] for w in want], atol=1e-6)
    assert np.allclose(v, [w[1] for w in want])
    labels = rrd.static_values("/cases/medium/run/pass/residuals", "Points2D:labels")
    zs = {r["probe"]: r for r in data["rows"] if r["probe"] is not None}
    assert len(labels) == len(rrd.static_values("/cases/medium/run/pass/residuals",
                                                "Points2D:positions"))
    assert any(lab.startswith(f"{p}: z ") for lab in labels for p in zs)
    assert rrd.chunks.get("/cases/medium/run/pass/particles"), "representative run missing"
    table = rrd.static_values("/summary/table", "TextDocument:text")[0]
    assert "| medium |" in table and "score" in table


def _study_files(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text('[study]\nname = "t"\nmeasurements = "m.csv"\n[[cases]]\nname = "fine"\n'
                     'scenario = "quick/fine"\n')
    return study, tmp_path / "m.csv"


HEADER = "case,quantity,probe,time_s,value,sigma,n\n"
BAD_FILES = {
    "missing column": ("case,quantity,probe,time_s,value,n\nfine,arched,,,0,3\n",
                       "m.csv:1: header: missing column(s) sigma"),
    "unknown quantity": (HEADER + "fine,speed,,,0.2,0.01,3\n",
                         "m.csv:2: column quantity: unknown quantity 'speed'"),
    "unknown case": (HEADER + "gravel9,arched,,,0,0.1,3\n",
                     "m.csv:2: column case: unknown case 'gravel9'"),
    "unknown probe": (HEADER + "fine,flow_velocity,99,,0.2,0.01,3\n",
                      "m.csv:2: column probe: unknown probe 99 in case 'fine'"),
    "non-numeric value": (HEADER + "fine,flow_velocity,,,fast,0.01,3\n",
                          "m.csv:2: column value: 'fast' is not a number"),
    "negative sigma": (HEADER + "fine,flow_velocity,,,0.2,-0.01,3\n",
                       "m.csv:2: column sigma: -0.01 must be > 0"),
    "fraction outside [0, 1]": (HEADER + "fine,arched,,,1.5,0.1,3\n",
                                "m.csv:2: column value: 1.5 is outside [0, 1]"),
    "time beyond the run": (HEADER + "fine,probe_velocity,10,7.5,0.2,0.01,3\n",
                            "m.csv:2: column time_s: 7.5 s is beyond the run"),
    "missing time": (HEADER + "fine,probe_velocity,10,,0.2,0.01,3\n",
                     "m.csv:2: column time_s: missing"),
    "bad n": (HEADER + "fine,arched,,,0,0.1,0\n", "m.csv:2: column n: 0 must be >= 1"),
    "duplicate": (HEADER + "fine,arched,,,0,0.1,3\nfine,arched,,,0,0.1,3\n",
                  "m.csv:3: row: the same value"),
}


@pytest.mark.parametrize("what", list(BAD_FILES))
def test_bad_measurement_file_is_one_clear_line_and_exit_2(tmp_path, what):
    text, expected = BAD_FILES[what]
    study, meas = _study_files(tmp_path)
    meas.write_text(text)
    res = CliRunner().invoke(cli.app, ["compare", str(study)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], lines


def test_extra_columns_are_ignored_with_a_notice(tmp_path):
    study, meas = _study_files(tmp_path)
    meas.write_text("case,quantity,probe,time_s,value,sigma,n,operator,note\n"
                    "fine,arched,,,0,0.1,3,AB,dry day\n")
    m = load_measurements(meas, load_study(study))
    assert len(m.rows) == 1 and m.rows[0].value == 0.0
    assert m.notices and "operator, note" in m.notices[0] and "ignored" in m.notices[0]


def test_a_known_sigma_is_an_empty_n_and_has_no_t_tail(tmp_path):
    """n empty: the sigma is an instrument's stated one, known, so z is the plain ratio once
    the model's own spread is known too; an estimated sigma (n trials) has Student's heavier
    tail, so the same residual is less surprising: its z is smaller."""
    from orepass_app.study.compare import normal_equivalent_z

    study, meas = _study_files(tmp_path)
    meas.write_text("case,quantity,probe,time_s,value,sigma,n\n"
                    "fine,flow_velocity,,,1.0,0.1,\n"
                    "fine,discharge_rate,,,2.0,0.1,3\n")
    known, estimated = load_measurements(meas, load_study(study)).rows
    assert known.n is None and estimated.n == 3
    assert normal_equivalent_z(0.4, 0.1, None, 0.0, 6) == pytest.approx(4.0)
    # Welch with n - 1 = 2 degrees of freedom: t = 4 has p = 0.0286, the z of that tail 1.90
    assert normal_equivalent_z(0.4, 0.1, 3, 0.0, 6) == pytest.approx(1.90, abs=0.01)
    # and the model's standard error from 4 seeds keeps its own tail beside a known sigma
    assert 2.0 < normal_equivalent_z(0.4, 0.1, None, 0.1, 4) < 0.4 / math.hypot(0.1, 0.1)
    write_measurements(tmp_path / "again.csv", [known, estimated])
    assert (tmp_path / "again.csv").read_text().splitlines()[1].endswith(",0.1,")


@pytest.mark.parametrize("text, expected", [
    ('[study]\nseeds = 0\n[[cases]]\nname = "a"\nscenario = "quick/fine"\n',
     "study.seeds: expected an integer in [1, 10000]"),
    ('[study]\n[[cases]]\nname = "a"\nscenario = "nowhere.toml"\n',
     "cases[0].scenario: 'nowhere.toml' not found"),
    ('[study]\n', "cases: missing"),
    ('[study]\ncolour = 1\n[[cases]]\nname = "a"\nscenario = "quick/fine"\n',
     "study.colour: unknown key"),
])
def test_bad_study_file_is_one_clear_line(tmp_path, text, expected):
    path = tmp_path / "s.toml"
    path.write_text(text)
    res = CliRunner().invoke(cli.app, ["compare", str(path), "--measurements", "x.csv"])
    assert res.exit_code == 2 and expected in res.output, res.output


def test_study_without_measurements_names_the_fix(tmp_path):
    study, _ = _study_files(tmp_path)
    study.write_text(study.read_text().replace('measurements = "m.csv"\n', ""))
    res = CliRunner().invoke(cli.app, ["compare", str(study)])
    assert res.exit_code == 2 and "--measurements" in res.output


def test_shipped_studies_load_with_their_measurements():
    study = load_study("lopes2019")
    meas = load_measurements(study.measurements, study)
    by_case = defaultdict(dict)
    for m in meas.rows:
        by_case[m.case][m.quantity] = m.value
    assert by_case["gravel2"]["arched"] == 1.0
    assert by_case["gravel1"]["flow_velocity"] == pytest.approx(0.2073)
    assert by_case["gravel0"]["flow_velocity"] == pytest.approx(0.2855)
    assert [c.name for c in load_study("quick").cases] == ["coarse", "medium", "fine", "wide",
                                                            "silo"]


def test_many_small_residuals_in_one_direction_fail_as_a_whole(setup):
    """Every velocity 2 sigma low: no single row beyond 3, but the score leaves the band."""
    d, study, truth, model = setup
    rows = synthesize(study, truth)
    shifted = [dataclasses.replace(m, value=m.value - 2.2 * m.sigma)
               if "velocity" in m.quantity else m for m in rows]
    cmp = compare(study, _roundtrip(d, study, shifted, "shift.csv"), model)
    assert cmp.score > cmp.band[1] and cmp.systematic and not cmp.agrees


def test_one_seed_per_case_is_said_since_its_scatter_is_unknown():
    """With one seed the model's spread is 0 and z ignores its chaotic scatter: a notice
    names the cases, and none comes with two seeds or more."""
    from orepass_app.study.measurements import one_seed_notice
    from orepass_app.study.study_file import load_study

    study = load_study("quick")
    text = one_seed_notice(study, 1)
    assert text and all(c.name in text for c in study.cases) and "--seeds 2" in text
    assert one_seed_notice(study, 2) is None
