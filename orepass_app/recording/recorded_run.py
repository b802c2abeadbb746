"""One run into a directory: DIR/recording.rrd and DIR/result.json, both or neither new.

Nothing in DIR is deleted before every check has passed (the scenario, the folder, the
viewer's ports): a bad option leaves the last run's files as they were. The recording is
written as recording.rrd.partial and result.json as result.json.tmp; only when both are whole
are they renamed over the old ones, the recording first. So a crash, a full disk or a
file-size limit leaves the previous valid pair, and a stale file never passes for this run's:

- an interrupt before the step loop (or a PhysicsError) deletes the old result.json and writes
  none; the recording so far stays as recording.rrd.partial;
- an interrupt inside the step loop ends the run early: a result marked `"complete": false`;
- a recording that could not be written (rerun's file sink failed: see
  `RerunRecorder.file_problem`) is an OutputError, after result.json is written with
  `"complete": false` and `recording_error` saying why; the old recording.rrd stays;
- result.json that cannot be written is an OutputError; the old result.json and
  recording.rrd stay, the new recording is dropped with it.

Beside them: probes.csv and discharge.csv (the run's time series, tables.py), written whole
before result.json; with `vtk`, the ParaView time series in DIR/vtk (vtk_export.py), as
DIR/vtk.partial until the run ends whole.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

from ..engine.scenario import Scenario, load_scenario
from ..errors import InputError, OutputError, PhysicsError
from ..shipped import resolve_scenario
from ..tables import table_bytes
from .atomic import create_fresh, json_text, prepare_out_dir, write_bytes_atomic, write_temp

# on_start(scenario, flow-time cap s, web viewer URL or None) -> on_progress(Progress) or None
OnStart = Callable[[object, float, "str | None"], "Callable | None"]
RECORDING, RESULT = "recording.rrd", "result.json"
SERIES_TABLES = ("probes", "discharge")         # DIR/probes.csv, DIR/discharge.csv
PARTIAL = RECORDING + ".partial"


def recorded_run(scenario_ref: str | Path | Scenario, seed: int, out_dir: Path, *,
                 flow_time: float | None = None, spawn: bool = False, serve: bool = False,
                 bind: str = "127.0.0.1", on_start: OnStart | None = None,
                 vtk: bool = False, viewer: dict | None = None):
    """Load the scenario (a path, a shipped name, or a Scenario), run it with a
    RerunRecorder, write result.json; returns the RunResult. `bind`: the address the
    --spawn / --serve servers listen on; `viewer`: RerunRecorder's port and memory keywords."""
    scenario = (scenario_ref if isinstance(scenario_ref, Scenario)
                else load_scenario(resolve_scenario(str(scenario_ref))))
    prepare_out_dir(out_dir)                    # made if missing; nothing deleted
    from ..engine.simulation import run
    from .run_recording import RerunRecorder
    from .vtk_export import TeeRecorder, VtkRecorder

    rec_cfg = scenario.recording
    cap = flow_time if flow_time is not None else scenario.procedure.flow_time_s
    partial = out_dir / PARTIAL
    recorder = frames = None
    try:
        frames = VtkRecorder(out_dir / "vtk", fps=rec_cfg.fps,
                             contacts=rec_cfg.contacts) if vtk else None
        os.close(create_fresh(partial))         # a regular file of ours, never a link
        recorder = RerunRecorder(partial, fps=rec_cfg.fps,
                                 contacts=rec_cfg.contacts, velocities=rec_cfg.velocities,
                                 spawn=spawn, serve=serve, bind=bind,
                                 recording_id=f"{scenario.name}-seed{seed}", **(viewer or {}))
        on_progress = on_start(scenario, cap, recorder.web_url) if on_start else None
        result = run(scenario, seed,
                     recorder=TeeRecorder(recorder, frames) if frames else recorder,
                     flow_time=flow_time, on_progress=on_progress)
    except InputError:                          # a check refused (a port in use): no trace
        _close(recorder)
        partial.unlink(missing_ok=True)
        if frames is not None:
            shutil.rmtree(frames.partial, ignore_errors=True)
        raise
    except (KeyboardInterrupt, PhysicsError):
        _close(recorder)                        # valid up to here: kept as .partial
        if frames is not None:
            frames.close(complete=False)
        if partial.exists() and partial.stat().st_size == 0:
            partial.unlink()                    # (unless nothing was written yet)
        for name in (RESULT, *(f"{t}.csv" for t in SERIES_TABLES)):
            (out_dir / name).unlink(missing_ok=True)  # no result: the old one must not pass
        raise
    except BaseException:
        _close(recorder)
        raise
    recorder.close()
    if frames is not None:
        frames.close(complete=result.complete)
    elif (out_dir / "vtk" / "particles.pvd").is_file():
        shutil.rmtree(out_dir / "vtk")          # an earlier run's frames: not this run's
    _publish(out_dir, result, recorder.file_problem())
    return result


def _close(recorder) -> None:
    if recorder is not None:
        recorder.close()


def _publish(out_dir: Path, result, recording_problem: str | None) -> None:
    """Rename the recording and result.json into place once both are whole (see above)."""
    partial, rrd, res = out_dir / PARTIAL, out_dir / RECORDING, out_dir / RESULT
    data = result.to_json_dict()
    if recording_problem:
        data["complete"] = False                # the run is whole, its outputs are not
        data["recording_error"] = f"{RECORDING}: {recording_problem}"
        partial.unlink(missing_ok=True)         # truncated: of no use, and it holds the space
    try:
        for name in SERIES_TABLES:              # the series first: result.json says they are
            write_bytes_atomic(out_dir / f"{name}.csv", table_bytes(result.table(name), "csv"))
        tmp = write_temp(res, json_text(data).encode("utf-8"))
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise OutputError(exc.filename or res, f"cannot be written ({exc.strerror or exc}); "
                          f"the previous result.json and recording.rrd (if any) are "
                          f"unchanged") from None
    if not recording_problem:
        os.replace(partial, rrd)
    os.replace(tmp, res)
    if recording_problem:
        raise OutputError(rrd, f"not written: {recording_problem}; result.json holds the "
                               f"run's numbers, marked \"complete\": false; the previous "
                               f"recording.rrd (if any) is unchanged")
