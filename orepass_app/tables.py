"""Results as flat tables (one dict per row, SI units in the column names), and their files.

One shape serves every consumer: `to_pandas()` on the API's objects, `--format csv|parquet`
on the command line, the CSV and Parquet files beside each JSON in an output folder. Columns
name their unit (`speed_m_s`, `time_s`), so a table read without this code still says what it
holds. Parquet is written with pyarrow, which rerun-sdk already requires; pandas is needed
only for DataFrames (the `tables` extra).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict
from pathlib import Path

FORMATS = ("csv", "parquet", "json")


def comparison_rows(cmp) -> list[dict]:
    """compare: one row per measured value, worst first (the table `orepass compare` prints)."""
    out = []
    for r in cmp.rows:
        d = asdict(r)
        out.append(dict(case=d["case"], quantity=d["quantity"], probe=d["probe"],
                        time_s=d["time"], measured=d["measured"], sigma=d["sigma"],
                        n_trials=d["n"], model=d["model"], model_spread=d["model_spread"],
                        model_se=d["model_se"], seeds_valid=d["seeds_valid"],
                        seeds=d["seeds"], residual=d["residual"], z=d["z"],
                        agrees=d["agrees"], direction=r.direction, phase=d["phase"],
                        height_m=d["height"], height_fraction=d["height_fraction"],
                        line=d["line"], ramp_seeds=d["ramp_seeds"], ramp=d["ramp"],
                        note=d["note"]))
    return out


def diagnosis_rows(result: dict) -> list[dict]:
    """diagnose: one row per candidate and fitted parameter, best evidence first; the
    baseline first, as the row every dBIC is measured from. The candidates a screening
    dropped come last (`screened_out`): their value, score and BIC the screening's (the
    minimum their grid's response surface predicts, or with the bracket search the best point
    of their coarse grid), their dBIC from the screening's best."""
    base = result["baseline"]
    best = result["candidates"][0]["bic"] if result["candidates"] else base["bic"]
    rows = [dict(effect="(baseline)", kind="", parameter="", value=None, uncertainty=None,
                 at_bound=False, score=base["score"], chi2=base["chi2"], bic=base["bic"],
                 dbic=base["bic"] - best, fixes=0, leaves=len(base["failing"]), breaks=0)]
    for c in result["candidates"]:
        for key, value in c["params"].items():
            u = c["uncertainty"].get(key)
            rows.append(dict(effect=c["effect"], kind=c["kind"], parameter=key, value=value,
                             uncertainty=u if _finite(u) else None,
                             at_bound=key in c["at_bound"], score=c["score"], chi2=c["chi2"],
                             bic=c["bic"], dbic=c["bic"] - best, fixes=len(c["fixes"]),
                             leaves=len(c["leaves"]), breaks=len(c["breaks"]),
                             screened_out=False))
    rows[0]["screened_out"] = False
    for c in (result.get("screening") or {}).get("candidates", []):
        if not c["kept"]:
            rows.extend(dict(effect=c["effect"], kind="", parameter=key, value=value,
                             uncertainty=None, at_bound=False, score=c["score"], chi2=None,
                             bic=c["bic"], dbic=c["dbic"], fixes=None, leaves=None,
                             breaks=None, screened_out=True)
                        for key, value in c["params"].items())
    return rows


def limit_rows(result: dict) -> list[dict]:
    """diagnose's detection limits: a row per candidate, parameter and side of its "off"
    value (the largest value these data could miss there); [] where none were scanned."""
    limits = result.get("limits") or {}
    return [dict(effect=name, parameter=key, side=side, off=entry["off"],
                 unit=entry["unit"], limit=found["value"], at_bound=found["at_bound"],
                 noticed_at=found["noticed_at"], basis=found["basis"],
                 beside=limits.get("beside"))
            for name, params in limits.get("candidates", {}).items()
            for key, entry in params.items()
            for side in ("below", "above") if side in entry
            for found in (entry[side],)]


def next_measurement_rows(result: dict) -> list[dict]:
    """diagnose's next measurements: the quantities that would best separate the two
    front-runners, best first (model_a is the first named in `between`), then those of the
    new cases at other openings (`new_case` True, ranked among themselves); []: none ranked."""
    found = result.get("next_measurement") or {}
    a, b = (found.get("between") or [None, None])[:2]
    new = (found.get("new_cases") or {}).get("rows", [])
    return [dict(rank=i + 1, model_a_effect=a, model_b_effect=b, new_case=is_new, **row)
            for rows, is_new in ((found.get("rows", []), False), (new, True))
            for i, row in enumerate(rows)]


def sweep_rows(data: dict) -> list[dict]:
    """sweep: one row per grid point and case, the swept values as their own columns."""
    return [dict(**r["point"], case=r["case"], runs=r["runs"], arched=r["arched"],
                 flow_velocity_m_s=r["flow_velocity"],
                 flow_velocity_sd_m_s=r["flow_velocity_sd"],
                 discharge_rate_kg_s=r["discharge_rate"],
                 discharged_mass_kg=r["discharged_mass"]) for r in data["rows"]]


def probe_rows(result) -> list[dict]:
    """One run's probe time series, long form: a row per probe and sample (time since the
    gate opened; speed nan where the circle held no grain)."""
    rows = []
    for pid, s in result.series.get("probes", {}).items():
        rows += [dict(probe=int(pid), flow_time_s=t, speed_m_s=v, solid_fraction=f)
                 for t, v, f in zip(s["t"], s["speed"], s["solid"])]
    return rows


def discharge_rows(result) -> list[dict]:
    """One run's discharged mass over time since the gate opened."""
    d = result.series.get("discharge", {})
    return [dict(flow_time_s=t, discharged_kg=m) for t, m in zip(d.get("t", []),
                                                                 d.get("mass", []))]


def history_rows(result: dict) -> list[dict]:
    """calibrate: one row per iteration, the fitted values as their own columns."""
    return [dict(iteration=e["iteration"], **e["values"], score=e["score"], chi2=e["chi2"])
            for e in result["history"]]


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _plain(value):
    """A cell for CSV and Parquet: nan and inf as empty (None), everything else as is."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def to_pandas(rows: list[dict]):
    """The rows as a pandas DataFrame (missing values as NaN)."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_pandas() needs pandas: pip install 'orepass[tables]'") from None
    return pd.DataFrame([{k: _plain(v) for k, v in r.items()} for r in rows])


def table_bytes(rows: list[dict], fmt: str) -> bytes:
    """The rows as a CSV, Parquet or JSON file's bytes (JSON: a list of objects)."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    rows = [{k: _plain(v) for k, v in r.items()} for r in rows]
    if fmt == "json":
        return (json.dumps(rows, indent=1) + "\n").encode("utf-8")
    if fmt == "csv":
        columns = list(dict.fromkeys(k for r in rows for k in r))
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return buf.getvalue().encode("utf-8")
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(rows), sink)
    return sink.getvalue().to_pybytes()


def write_tables(folder: Path, stem: str, rows: list[dict]) -> list[Path]:
    """STEM.csv and STEM.parquet in `folder`, each written whole or not at all."""
    from .recording.atomic import write_bytes_atomic

    paths = []
    for fmt in ("csv", "parquet"):
        path = folder / f"{stem}.{fmt}"
        write_bytes_atomic(path, table_bytes(rows, fmt))
        paths.append(path)
    return paths
