"""`orepass compare`: every case over its seeds, set against the measurements; the outputs.

With an output directory: DIR/compare.json and DIR/compare.rrd, the recording holding each
case's representative run (its first seed, run again here into the recording: same seed, same
result), and compare.csv / compare.parquet, a row per measured value. Stale ones go first, so
they never pass for this comparison's; the numbers are written before the recording, so a
recording that cannot be written (exit 74) leaves the numbers.
"""

from __future__ import annotations

from pathlib import Path

from ..engine.simulation import run
from ..recording.atomic import prepare_out_dir, write_json_atomic
from ..recording.compare_recording import compare_recording
from ..runs.ensemble import run_study
from ..runs.executors import check_reachable
from ..runs.settings import RunSettings
from ..tables import write_tables
from .compare import Comparison, compare
from .measurements import load_study_and_measurements, one_seed_notice
from .scatter import pilot_scatter
from .watch import Watcher


def compare_study(study_ref: str | Path, measurements: str | Path | None,
                  settings: RunSettings, *, seeds: int | None = None,
                  out_dir: Path | None = None, watch: Watcher = Watcher()) -> Comparison:
    study, meas = load_study_and_measurements(study_ref, measurements)
    if out_dir is not None:
        check_reachable(settings)           # before compare.json goes, not after
        prepare_out_dir(out_dir, "compare.json", "compare.csv", "compare.parquet",
                        "compare.rrd")
    for notice in [*meas.notices, one_seed_notice(study, seeds)]:
        if notice:
            watch.notice(notice)
    failures: list = []
    with watch.ensemble(study, seeds) as track:
        ensembles = run_study(study, settings, seeds=seeds, on_done=track.on_done,
                              failures=failures, on_run=track.on_run)
    scatter = pilot_scatter(study, meas, settings, seeds, failures=failures)
    watch.failed_runs(failures)
    cmp = compare(study, meas, ensembles, scatter)
    watch.ready(cmp)
    if out_dir is not None:
        write_json_atomic(out_dir / "compare.json", cmp.to_json_dict())   # the numbers first:
        write_tables(out_dir, "compare", cmp.table())
        record_comparison(out_dir / "compare.rrd", study, cmp, ensembles,  # a full disk keeps
                          watch)                                            # the numbers
    return cmp


def record_comparison(path: Path, study, cmp: Comparison, ensembles: dict,
                      watch: Watcher = Watcher()) -> Path:
    """compare.rrd: the comparison and, streaming into it, each case's representative run
    (run again here, in this process: progress says so, a run per case)."""
    with compare_recording(path, study, cmp, ensembles) as run_recorder, \
            watch.runs(len(study.cases), f"recording {path.name}") as track:
        for case in study.cases:
            result = run(case.scenario, study.seeds(case)[0], recorder=run_recorder(case))
            if track.on_run:
                track.on_run(result, False)
    return path
