"""`orepass diagnose`: which effect is missing, with its outputs and what an interrupt keeps.

Outputs in the output directory: diagnose.json, diagnose.csv / diagnose.parquet (a row per
candidate and parameter), diagnose_limits.csv / .parquet (the detection limits, where
scanned), diagnose_next.csv / .parquet (the next measurements, where ranked) and
diagnose.rrd. On Ctrl-C the baseline and
the candidates fitted so far go to diagnose.partial.json (no verdict); the finished runs are
in the run cache, so the same command started again goes on where this one stopped.
"""

from __future__ import annotations

from pathlib import Path

from ..effects import available, default_candidates, get_effect
from ..errors import InputError
from ..recording.atomic import prepare_out_dir, write_json_atomic
from ..recording.diagnose_recording import write_diagnose_recording
from ..runs.executors import check_reachable
from ..runs.settings import RunSettings
from ..tables import diagnosis_rows, limit_rows, next_measurement_rows, write_tables
from .diagnose import (GRID_POINTS, LIMITS, SCREEN_KEEP, SEARCHES, diagnose,
                       planned_evaluations, screening_on)
from .evaluate import Evaluator
from .measurements import load_study_and_measurements, one_seed_notice
from .new_cases import planned_runs as new_cases_runs
from .watch import Interrupted, Watcher


def _to_fit(names: list[str], partial: dict) -> int:
    """How many candidates the diagnosis was to fit: after a screening, those it kept."""
    screening = partial.get("screening")
    if not screening:
        return len(names)
    return sum(c["kept"] for c in screening["candidates"])


def diagnose_study(study_ref: str | Path, measurements: str | Path | None,
                   candidates: list[str] | None, settings: RunSettings, *,
                   seeds: int | None = None, out_dir: Path | None = None,
                   watch: Watcher = Watcher(), limits: str = "auto",
                   screen: bool | None = None, reuse_settle: bool = False,
                   new_cases: bool = False, search: str = SEARCHES[0]) -> dict:
    """`candidates` None: every physics and value effect (effects.default_candidates).
    `limits`: when to scan for what the data could miss (diagnose.LIMITS); `screen`: a
    first look at every candidate before the full fit of the front-runners (None: on with
    the surface search, off with the bracket; diagnose's module doc); `reuse_settle`:
    the search releases every model from the baseline's settled state (engine/settled.py),
    each fitted candidate is then evaluated by the full path; `new_cases`: the two best also
    run on the cases at other openings when the next measurement is ranked (new_cases.py);
    `search`: how each candidate is fitted (diagnose.SEARCHES, diagnose's module doc)."""
    study, meas = load_study_and_measurements(study_ref, measurements)
    names = list(dict.fromkeys(default_candidates() if candidates is None else candidates))
    if limits not in LIMITS:
        raise InputError("", "--limits", f"{limits!r} is not one of {', '.join(LIMITS)}")
    if search not in SEARCHES:
        raise InputError("", "--search", f"{search!r} is not one of {', '.join(SEARCHES)}")
    unknown = [n for n in names if n not in available()]
    if unknown or not names:
        raise InputError("", "--candidates", f"unknown effect(s) {', '.join(unknown)}; "
                         f"available: {', '.join(sorted(available()))}")
    if out_dir is not None:
        check_reachable(settings)           # before diagnose.json goes, not after
        prepare_out_dir(out_dir, "diagnose.json", "diagnose.csv", "diagnose.parquet",
                        "diagnose.rrd", "diagnose_limits.csv", "diagnose_limits.parquet",
                        "diagnose_next.csv", "diagnose_next.parquet")
    for notice in [*meas.notices, one_seed_notice(study, seeds)]:
        if notice:
            watch.notice(notice)
    screen = screening_on(screen, search)
    evaluate = Evaluator(study, meas, settings, seeds=seeds, reuse_settle=reuse_settle)
    planned = 1 + sum(planned_evaluations(n, search) for n in names)   # baseline, searches
    per_model = evaluate.runs_per_model()
    grids = sum(len(get_effect(n).params) for n in names) * GRID_POINTS
    cheap = evaluate.screening(reused=search == "bracket")
    half = per_model if cheap is None else cheap.runs_per_model()
    if search == "surface":         # the grids and the baseline on half the seeds, two points
        planned_runs = per_model * (1 + 2 * len(names)) + (grids + 1) * half   # on all
        if len(names) > 1:          # a close call: the two best fitted again by the bracket
            close = sum(sorted((planned_evaluations(n, "bracket") for n in names))[-2:])
            planned += close
            planned_runs += per_model * close
    else:
        planned_runs = per_model * planned
    if screen and len(names) > SCREEN_KEEP:     # a line per grid point it looks at
        planned += grids
        if search != "surface":     # its own grids (the surface screens on those it runs)
            screened = evaluate.screening()
            planned_runs += grids * (per_model if screened is None else
                                     screened.runs_per_model())
    if limits == "all":                                         # the scans beside the best
        planned += grids
        planned_runs += grids * per_model
    if new_cases:                                               # both models, new openings
        planned_runs += new_cases_runs(study, seeds)
    steps = [0]

    def progress(text: str) -> None:
        steps[0] += 1
        watch.line(f"[{steps[0]:3d} of at most {planned}, {evaluate.runs} runs] {text}")

    partial: dict = {}
    try:
        with watch.runs(planned_runs, "diagnose, at most") as track:
            evaluate.on_batch_run = track.on_run
            result = diagnose(evaluate, names, progress=progress, partial=partial,
                              limits=limits, screen=screen, new_cases=new_cases,
                              search=search)
    except KeyboardInterrupt:
        path = None if out_dir is None else out_dir / "diagnose.partial.json"
        if path is not None:
            write_json_atomic(path, dict(partial, complete=False, verdict=None))
        raise Interrupted(len(partial.get("candidates", [])), _to_fit(names, partial),
                          path) from None
    result["runs"] = evaluate.runs
    result["failed_runs"] = [dict(scenario=f.scenario, seed=f.seed, error=f.error)
                             for f in evaluate.failures]
    watch.failed_runs(evaluate.failures)
    watch.ready(result)
    if out_dir is not None:
        write_json_atomic(out_dir / "diagnose.json", result)
        write_tables(out_dir, "diagnose", diagnosis_rows(result))
        for stem, rows in (("diagnose_limits", limit_rows(result)),
                           ("diagnose_next", next_measurement_rows(result))):
            if rows:
                write_tables(out_dir, stem, rows)
        write_diagnose_recording(out_dir / "diagnose.rrd", result)
    return result
