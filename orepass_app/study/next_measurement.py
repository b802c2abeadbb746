"""Which measurement would tell the two front-runners apart?

When a diagnosis ends with two candidates close (a BIC difference under 10, below Kass &
Raftery's "very strong" evidence) or with no explanation, the runs it made at each one's fit
already hold every quantity the tool can compute: probe speeds at any time, the discharged
mass, the steady rates, arching. Each quantity a user could measure in the study's cases is
scored by how far apart the two models put it, relative to the noise it would be measured
with:

    separation = |mean_a - mean_b| / sqrt(se_a^2 + se_b^2 + sigma^2)

with se the models' standard errors over their seeds and sigma the measurement's own noise,
taken from the user's file (the median relative sigma of that quantity there, else of every
row; SIGMA_FLOOR at least). A separation of 3 or more would tell the two apart in one
measurement; values the file already holds are flagged, since measuring them again helps only
through more trials. A value that only one of a model's several runs gives (the others arched
or left the probe empty) is not ranked: its standard error would read 0, and one run's value
would look certain.
"""

from __future__ import annotations

import math
from statistics import median

from ..engine.geometry import build_geometry, probe_points
from .model_values import ensemble_value
from .synth import SIGMA_FLOOR

CLOSE_DBIC = 10.0            # Kass & Raftery: below 10 the evidence is not "very strong"
TIMES = 8                    # proposed times per case, evenly over the flow both models ran
ARCHED_TRIALS = 3            # a proposed arching fraction: so many trials, unless the file says


def menu(study, runs_a: dict, runs_b: dict) -> list[tuple]:
    """(case, quantity, probe, time) the user could measure: arching, the steady flow
    velocity (overall and per probe), the steady discharge rate, and probe speeds and the
    discharged mass at TIMES times over the flow."""
    out = []
    for case in study.cases:
        pids = [pid for pid, _, _ in probe_points(case.scenario, build_geometry(case.scenario))]
        end = min(r.flow_time for r in [*runs_a[case.name], *runs_b[case.name]])
        times = [round(end * (i + 1) / TIMES, 4) for i in range(TIMES)]
        out += [(case.name, "arched", None, None), (case.name, "flow_velocity", None, None),
                (case.name, "discharge_rate", None, None)]
        out += [(case.name, "flow_velocity", p, None) for p in pids]
        out += [(case.name, "probe_velocity", p, t) for p in pids for t in times]
        out += [(case.name, "discharge_mass", None, t) for t in times]
    return out


def _noise(measurements, quantity: str, unit: str, value: float) -> float:
    """The sigma a new measurement of `quantity` near `value` would have, from the file."""
    rows = [m for m in measurements.rows if m.quantity == quantity]
    if quantity == "arched":
        ns = [m.n for m in rows if m.n]
        n = int(median(ns)) if ns else ARCHED_TRIALS
        p = min(max(value, 0.5 / (n + 1)), 1 - 0.5 / (n + 1))
        return math.sqrt(p * (1 - p) / n)
    rel = [m.sigma / abs(m.value) for m in (rows or measurements.rows)
           if m.value and m.quantity != "arched"]
    r = median(rel) if rel else 0.05
    return max(r * abs(value), SIGMA_FLOOR.get(unit, 0.0))


def rank(study, measurements, names: tuple[str, str], runs_a: dict, runs_b: dict,
         top: int = 10) -> dict:
    """The measurements that best separate model a (`names[0]`, runs `runs_a` per case) from
    model b, best first (`top` of them, new ones before any already in the file)."""
    from .measurements import QUANTITIES

    have = {m.key for m in measurements.rows}
    rows = []
    for case, quantity, probe, time in menu(study, runs_a, runs_b):
        a = ensemble_value(runs_a[case], quantity, probe, time)
        b = ensemble_value(runs_b[case], quantity, probe, time)
        if a.mean is None or b.mean is None:
            continue
        if min(a.valid, b.valid) < 2 <= min(a.total, b.total):
            continue        # one run holds it (the others arched): no spread to judge it by
        unit = QUANTITIES[quantity].unit
        sigma = _noise(measurements, quantity, unit, 0.5 * (a.mean + b.mean))
        se = [x for x in (a.se, b.se) if math.isfinite(x)]
        scale = math.sqrt(sum(x * x for x in se) + sigma * sigma)
        sep = abs(a.mean - b.mean) / scale if scale > 0 else 0.0
        rows.append(dict(case=case, quantity=quantity, probe=probe, time_s=time, unit=unit,
                         model_a=a.mean, model_b=b.mean, sigma=sigma, separation=sep,
                         measured=(case, quantity, probe, time) in have))
    rows.sort(key=lambda r: (r["measured"], -r["separation"]))
    best_measured = max((r["separation"] for r in rows if r["measured"]), default=None)
    return dict(between=list(names), rows=rows[:top], best_in_file=best_measured)


def describe(row: dict) -> str:
    """"probe_velocity at probe 3, t = 0.4 s, case wide" """
    where = [row["quantity"]]
    if row["probe"] is not None:
        where.append(f"at probe {row['probe']}")
    if row["time_s"] is not None:
        where.append(f"t = {row['time_s']:g} s")
    return " ".join(where[:1]) + (" " + ", ".join(where[1:]) if where[1:] else "") + \
        f", case {row['case']}"


def sentence(found: dict, shown: int = 3) -> str:
    a, b = found["between"]
    new = [r for r in found["rows"] if not r["measured"]][:shown]
    if not new:
        return ""
    parts = [f"{describe(r)} ({r['model_a']:.3g} against {r['model_b']:.3g} {r['unit']}, "
             f"{r['separation']:.1f} sigma)".replace("  ", " ") for r in new]
    return f" To tell {a} from {b}, measure: " + "; ".join(parts) + "."
