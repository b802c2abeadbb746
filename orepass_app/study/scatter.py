"""The model's own seed-to-seed scatter where a case runs on one seed, from a pilot.

A DEM run is chaotic: the same model on another seed gives another flow velocity. With one seed
per case an ensemble has no spread, and a z that takes it as 0 is wrong both ways: it
overstates a miss where the model scatters as much as the data, and it leaves Welch's t with
the measurement's few degrees of freedom alone, whose heavy tail understates one where the
model scatters little. So before a one-seed comparison a pilot runs the model as given (no
candidate effect) on PILOT_SEEDS seeds of each one-seed case, once per command; every measured
value then takes the pilot's spread as the model's standard error there (one seed: the error of the
mean is the spread itself), with the pilot's degrees of freedom in Welch's t. The first pilot
seed is the comparison's own seed, so through the run cache the pilot costs PILOT_SEEDS - 1
more runs per case. The scatter of the plain model stands in for every candidate's: an
effect changes the mean far more than the chaos around it.
"""

from __future__ import annotations

import dataclasses

from .model_values import ensemble_value

PILOT_SEEDS = 3


@dataclasses.dataclass(frozen=True)
class Scatter:
    """Per measured value (Measurement.key): the pilot's (spread over seeds, seeds that gave
    a value)."""

    spread: dict[tuple, tuple[float, int]]
    runs: int                   # runs the pilot asked for (its first seed is shared)


def one_seed_cases(study, seeds: int | None) -> list[str]:
    return [c.name for c in study.cases if len(study.seeds(c, seeds)) == 1]


def pilot_scatter(study, measurements, settings, seeds: int | None,
                  failures: list | None = None) -> Scatter | None:
    """The pilot over the study's one-seed cases; None when every case has 2 seeds or more.
    A value the pilot gives on fewer than 2 seeds (arched, probe empty) gets no estimate,
    and neither does an arching fraction (its binomial error needs none)."""
    from ..runs.ensemble import run_study

    single = one_seed_cases(study, seeds)
    if not single:
        return None
    pilot = dataclasses.replace(study, cases=tuple(c for c in study.cases if c.name in single))
    ensembles = run_study(pilot, settings, seeds=PILOT_SEEDS, failures=failures)
    spread = {}
    for m in measurements.rows:
        if m.case in ensembles and m.quantity != "arched":
            ev = ensemble_value(ensembles[m.case], m.quantity, m.probe, m.time)
            if ev.valid >= 2:
                spread[m.key] = (ev.spread, ev.valid)
    return Scatter(spread, PILOT_SEEDS * len(single))
