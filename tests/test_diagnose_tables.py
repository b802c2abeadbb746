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
