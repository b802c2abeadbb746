"""Measurements from a truth model: the ensemble of a study (with whatever effects it holds),
turned into a measurement file in the contract format, with measurement noise if asked.

Used by tests (a file made from the model's own ensemble must agree with the model), by demos
and by the hidden-effect proof. The truth runs use seeds disjoint from the model's, as a real
experiment shares no random numbers with the simulation.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..engine.geometry import build_geometry, probe_points
from .measurements import Measurement
from .model_values import ensemble_value
from .watch import Watcher

TRUTH_FIRST_SEED = 10_001
TIMES_PER_CASE = 6
# Smallest sigma per unit, so a value every trial shares (nothing out yet) is not "exact".
SIGMA_FLOOR = {"m/s": 0.005, "kg": 0.005, "kg/s": 0.005, "": 0.0}


def default_times(results, steady_after: float) -> list[float]:
    """Times where every truth run still flows: spread over (0, half the shortest run]."""
    end = min(r.flow_time for r in results)
    t_max = max(0.5 * end, min(end, 2 * steady_after))
    return [round(t_max * (i + 1) / TIMES_PER_CASE, 4) for i in range(TIMES_PER_CASE)]


def plan_rows(study, ensembles: dict[str, list]) -> list[tuple]:
    """(case, quantity, probe, time) a synthetic experiment measures: arching, flow velocity
    (overall and per probe), probe velocities over time, discharged mass over time."""
    out = []
    for case in study.cases:
        rs = ensembles[case.name]
        pids = [pid for pid, _, _ in probe_points(case.scenario, build_geometry(case.scenario))]
        times = default_times(rs, case.scenario.observe.steady_after_s)
        out.append((case.name, "arched", None, None))
        out.append((case.name, "flow_velocity", None, None))
        out += [(case.name, "flow_velocity", p, None) for p in pids]
        out += [(case.name, "probe_velocity", p, t) for p in pids for t in times]
        out += [(case.name, "discharge_mass", None, t) for t in times]
    return out


def synthesize(study, ensembles: dict[str, list], *, noise: float = 0.0,
               rng: np.random.Generator | None = None, plan=None) -> list[Measurement]:
    """One row per planned value that every truth run gives (an arched run has no flow
    velocity; an emptied probe none either). sigma = the ensemble's standard error and the
    relative `noise` together; the value is perturbed by that noise."""
    from .measurements import QUANTITIES

    rng = rng if rng is not None else np.random.default_rng(0)
    rows = []
    for case, quantity, probe, time in plan if plan is not None else plan_rows(study, ensembles):
        ev = ensemble_value(ensembles[case], quantity, probe, time)
        if ev.mean is None or ev.valid < ev.total:
            continue
        unit = QUANTITIES[quantity].unit
        noise_sd = noise * abs(ev.mean)
        value = ev.mean + (rng.normal(0.0, noise_sd) if noise_sd > 0 else 0.0)
        if quantity == "arched":
            value = min(1.0, max(0.0, value))
        elif QUANTITIES[quantity].lo == 0.0:
            value = max(0.0, value)
        sigma = max(math.hypot(ev.se, noise_sd), SIGMA_FLOOR[unit])
        rows.append(Measurement(case, quantity, probe, time, float(value), float(sigma),
                                ev.total, len(rows) + 2))
    return rows


def write_synthetic_measurements(study_ref, hidden: tuple, out_file: Path, settings, *,
                                 noise: float = 0.0, seeds: int | None = None,
                                 noise_seed: int = 0, watch: Watcher = Watcher()) -> dict:
    """`orepass synth`: run the study with the `hidden` EffectSpecs added (seeds from
    TRUTH_FIRST_SEED), write the measurement file and the truth beside it,
    FILE.truth.json; returns that truth (with `values`, the rows written)."""
    from .. import __version__
    from ..errors import InputError
    from ..recording.atomic import write_json_atomic
    from ..runs.ensemble import run_study
    from .measurements import write_measurements
    from .study_file import load_study

    study = load_study(study_ref)
    if not out_file.parent.is_dir():
        raise InputError("", "--csv", f"{out_file.parent} is not a directory")
    truth_path = out_file.with_name(out_file.name + ".truth.json")
    for path in (out_file, truth_path):     # before the runs, not when writing after them
        if path.is_dir():
            raise InputError("", "--csv", f"{path} is a directory: --csv names the "
                                          f"measurement CSV to write (e.g. {path}/m.csv; "
                                          f"--out DIR writes DIR/measurements.csv)")
    truth_model = dataclasses.replace(study.with_effects(hidden), first_seed=TRUTH_FIRST_SEED)
    failures: list = []
    with watch.ensemble(truth_model, seeds) as track:
        ensembles = run_study(truth_model, settings, seeds=seeds, on_done=track.on_done,
                              failures=failures, on_run=track.on_run)
    watch.failed_runs(failures)
    rows = synthesize(study, ensembles, noise=noise, rng=np.random.default_rng(noise_seed))
    truth = dict(study=study.source, hidden=[dict(effect=h.name, params=h.values)
                                             for h in hidden],
                 noise=noise, noise_seed=noise_seed, first_seed=TRUTH_FIRST_SEED,
                 seeds={k: len(v) for k, v in ensembles.items()})
    write_json_atomic(truth_path, truth)
    write_measurements(out_file, rows, header_comment=(
        f"Synthetic measurements for {study.name} by `orepass synth` (orepass "
        f"{__version__}).\nEach value: the mean over the truth "
        f"model's runs (seeds from {TRUTH_FIRST_SEED}); sigma: their standard error and "
        f"{noise:g} relative noise.\nThe truth model is in {truth_path.name}."))
    return dict(truth, values=len(rows), path=str(out_file), truth_path=str(truth_path))
