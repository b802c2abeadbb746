"""The seed's Table 2, physical default against `pfc_literal`: what each variant gives.

Table 2 (Lopes et al.): gravel 2 arched in every physical test; gravel 1 and 0 flowed with mean
flow velocities 0.2073 and 0.2855 m/s. The band for a velocity is the measured value +-20%
(the seed's own PFC2D model was within 12.3% and 3.6%); for gravel 2 the arching fraction must
be 1. The known outcome for rigid pymunk disks is a plug sliding out at 2-3 m/s: these checks
are expected to fail, and the report says so rather than hiding it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..runs.executors import Job
from ..engine.scenario import load_scenario
from ..shipped import SCENARIO_DIR
from .base import CheckResult, Context
from .plots import bar_plot

MEASURED = {"gravel1": 0.2073, "gravel0": 0.2855}
VELOCITY_BAND = 0.20
SOURCE = "Lopes et al. (seed), Table 2: Silva (2005) physical model"


def run(ctx: Context) -> list[CheckResult]:
    seeds = 1 if ctx.quick else 3
    cases = ["gravel2", "gravel1"] if ctx.quick else ["gravel2", "gravel1", "gravel0"]
    cap = 2.0 if ctx.quick else None
    jobs, keys = [], []
    for variant, suffix in (("physical", ""), ("pfc_literal", "_pfc_literal")):
        for case in cases:
            sc = load_scenario(SCENARIO_DIR / "lopes2019" / f"{case}{suffix}.toml")
            for seed in range(1, seeds + 1):
                jobs.append(Job(sc, seed, cap))
                keys.append((variant, case))
    ctx.say(f"table 2: {len(jobs)} runs of the seed's pass")
    results = ctx.run_jobs(jobs, "table2")
    by = {}
    for key, r in zip(keys, results):
        by.setdefault(key, []).append(r)
    out, summary = [], {}
    for variant in ("physical", "pfc_literal"):
        for case in cases:
            rs = by[(variant, case)]
            arched = float(np.mean([r.arched for r in rs]))
            v = [r.flow_velocity for r in rs if r.flow_velocity is not None]
            vel = float(np.mean(v)) if v else None
            summary[f"{variant}/{case}"] = dict(arched_fraction=arched, flow_velocity=vel,
                                                seeds=len(rs),
                                                end=[r.end_reason for r in rs])
            if case == "gravel2":
                out.append(CheckResult(
                    name=f"table2.{variant}.gravel2", unit="(fraction arched)",
                    title=f"{variant}: gravel 2 (25-19 mm) arches, as in every physical test",
                    measured=arched, band=(1.0, 1.0), reference=SOURCE,
                    details=summary[f"{variant}/{case}"]))
            else:
                m = MEASURED[case]
                out.append(CheckResult(
                    name=f"table2.{variant}.{case}", unit="m/s",
                    title=f"{variant}: {case} mean flow velocity within 20% of the measured "
                          f"{m} m/s", measured=vel,
                    band=(m * (1 - VELOCITY_BAND), m * (1 + VELOCITY_BAND)), reference=SOURCE,
                    details=summary[f"{variant}/{case}"],
                    notes="" if vel is None else f"model / measured = {vel / m:.1f}"))
    flows = [c for c in cases if c != "gravel2"]
    plot = bar_plot(Path(ctx.out_dir) / "table2.png", flows,
                    {"measured": [MEASURED[c] for c in flows],
                     "physical": [summary[f"physical/{c}"]["flow_velocity"] or 0 for c in flows],
                     "pfc_literal": [summary[f"pfc_literal/{c}"]["flow_velocity"] or 0
                                     for c in flows]},
                    ylabel="mean flow velocity (m/s)", title="Table 2: measured and modelled",
                    logy=True)
    for r in out:
        r.plots = [plot]
    return out
