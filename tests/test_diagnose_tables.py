"""diagnose's extra tables: the detection limits and the next measurements as rows a
DataFrame reads (CSV and Parquet), from the result's JSON-ready dicts."""

from __future__ import annotations

import csv
import io

import pyarrow.parquet as pq

from orepass_app.tables import limit_rows, next_measurement_rows, table_bytes

RESULT = dict(
    limits=dict(beside=None, candidates=dict(
        cohesion=dict(gamma=dict(unit="N/m", off=0.0, above=dict(
            value=0.13, at_bound=False, noticed_at=0.3, basis="the score leaves the band"))),
        wall_friction=dict(scale=dict(unit="-", off=1.0,
                                      above=dict(value=1.5, at_bound=True, noticed_at=None,
                                                 basis="not excluded even at the physical "
                                                       "bound"),
                                      below=dict(value=0.8, at_bound=False, noticed_at=0.65,
                                                 basis="line 7 fails"))))),
    next_measurement=dict(between=["cohesion", "wall_friction"], best_in_file=1.7, rows=[
        dict(case="silo", quantity="probe_velocity", probe=12, time_s=0.7, unit="m/s",
             model_a=0.12, model_b=0.151, sigma=0.005, separation=2.4, measured=False),
        dict(case="coarse", quantity="flow_velocity", probe=None, time_s=None, unit="m/s",
             model_a=1.8, model_b=2.1, sigma=0.04, separation=1.7, measured=True)]))


def test_limits_are_a_row_per_candidate_parameter_and_side():
    rows = limit_rows(RESULT)
    assert [(r["effect"], r["parameter"], r["side"], r["limit"]) for r in rows] == [
        ("cohesion", "gamma", "above", 0.13), ("wall_friction", "scale", "below", 0.8),
        ("wall_friction", "scale", "above", 1.5)]
    assert rows[2]["at_bound"] and rows[2]["noticed_at"] is None
    back = pq.read_table(io.BytesIO(table_bytes(rows, "parquet"))).to_pylist()
    assert [r["limit"] for r in back] == [0.13, 0.8, 1.5] and back[2]["noticed_at"] is None


def test_next_measurements_are_ranked_rows_naming_both_models():
    rows = next_measurement_rows(RESULT)
    assert [r["rank"] for r in rows] == [1, 2]
    assert rows[0]["model_a_effect"] == "cohesion" and rows[0]["model_b_effect"] == "wall_friction"
    text = table_bytes(rows, "csv").decode()
    read = list(csv.DictReader(io.StringIO(text)))
    assert read[0]["separation"] == "2.4" and read[1]["measured"] == "True"


def test_no_limits_or_next_measurement_gives_no_rows():
    assert limit_rows({}) == [] and next_measurement_rows({"next_measurement": None}) == []


def test_the_printed_diagnosis_names_the_failing_level_and_marks_predicted_values(capsys):
    """The title says at which |z| a line fails (it grows with the number of values, so a bare
    "1 failing" leaves the reader to guess); a candidate the surface's screening dropped shows
    the value its grid's surface predicted, marked so, not as a grid point."""
    from orepass_app.cli.diagnose import print_diagnosis

    fitted = dict(effect="plate_friction", kind="physics", params=dict(mu_p=0.0096),
                  uncertainty=dict(mu_p=0.00025), score=0.65, bic=114.8, fixes=["x"],
                  leaves=[], breaks=[])
    result = dict(baseline=dict(score=1.73, values=168, band_99=[0.74, 1.3], failing=["x"],
                                bic=313.2, z_fail=4.01),
                  candidates=[fitted],
                  screening=dict(seeds=2, by="surface", candidates=[
                      dict(effect="cohesion", params=dict(gamma=0.1764), score=1.46,
                           bic=250.7, dbic=113.0, kept=False)]),
                  verdict=dict(status="explained", text="Missing: plate_friction."), runs=385)
    print_diagnosis(result)
    text = " ".join(capsys.readouterr().out.split())
    assert "1 failing (|z| > 4.01); BIC 313.2" in text
    assert "gamma = 0.1764 (predicted)" in text and "(grid)" not in text
    del result["baseline"]["z_fail"]                 # a diagnosis.json from before the level
    result["screening"]["by"] = "grid"
    print_diagnosis(result)
    text = " ".join(capsys.readouterr().out.split())
    assert "1 failing; BIC 313.2" in text and "gamma = 0.1764 (grid)" in text


def test_an_interrupted_diagnosis_counts_the_candidates_its_screening_kept():
    """"3 of 6 candidates fitted" would say half is missing when the screening had kept only
    three to fit: the count is of those it kept (all of them before any screening)."""
    from orepass_app.study.diagnose_study import _to_fit

    names = ["a", "b", "c", "d", "e", "f"]
    assert _to_fit(names, {}) == 6
    kept = dict(screening=dict(candidates=[dict(effect=n, kept=n in "abc") for n in names]))
    assert _to_fit(names, kept) == 3
