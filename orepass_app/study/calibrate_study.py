"""`orepass calibrate`: fit the chosen values, record each iteration, write the study as fitted.

Outputs in the output directory: calibrated.toml (the study with the fitted effects and
[material] values, paths relative to that directory), calibrate.json (every iteration) and
calibrate.rrd (named calibrate.rrd.partial until the calibration is complete: an interrupted
one keeps what it recorded). Finished runs are in the run cache, so the same command started
again after Ctrl-C repeats the iterations so far from the cache and goes on.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..effects import get_effect
from ..errors import InputError
from ..recording.atomic import atomic_path, prepare_out_dir, write_json_atomic, \
    write_text_atomic
from ..recording.calibrate_recording import CalibrateRecorder
from ..recording.rrd_whole import rrd_problem
from ..runs.executors import check_reachable
from ..runs.settings import RunSettings
from .calibrate import (calibrate, coarse_grid, effect_params, material_params, score_text,
                        split)
from .evaluate import Evaluator
from .measurements import load_study_and_measurements, one_seed_notice
from .study_file import study_toml
from .watch import Interrupted, Watcher


def calibrate_study(study_ref: str | Path, measurements: str | Path | None, effects: tuple,
                    free: list[str], settings: RunSettings, *, out_dir: Path,
                    seeds: int | None = None, max_evals: int = 30,
                    watch: Watcher = Watcher()) -> dict:
    """Fit every parameter of the `effects` (EffectSpecs: their values are the starts) and
    the [material] fields `free`; returns calibrate.json's content."""
    study, meas = load_study_and_measurements(study_ref, measurements)
    params = [fp for spec in effects for fp in effect_params(spec.name, spec.values)]
    params += material_params(free, study)
    grid = coarse_grid(params, max_evals)
    if grid is not None and params[0].name not in effects[0].values:
        # no start given: begin where the study stands (the effect off), as diagnose does
        params = [dataclasses.replace(params[0], start=get_effect(params[0].effect)
                                      .params[params[0].name].off)]
    if not params:
        raise InputError("", "--effect", "nothing to fit: give --effect NAME (see "
                                         "`orepass effects`) or --free FIELD")
    check_reachable(settings)               # before calibrate.json goes, not after
    prepare_out_dir(out_dir, "calibrate.json", "calibrate.rrd")
    notice = one_seed_notice(study, seeds)
    if notice:
        watch.notice(notice)
    evaluate = Evaluator(study, meas, settings, seeds=seeds)
    best: dict = {}

    def on_iteration(k: int, entry: dict, cmp) -> None:
        recorder.iteration(k, entry, cmp)
        if not best or entry["chi2"] < best["chi2"]:
            best.update(entry)
        values = ", ".join(f"{lab} = {v:.4g}" for lab, v in entry["values"].items())
        watch.line(f"[iteration {k:3d} of at most {max_evals + 1}, {evaluate.runs} runs] "
                   f"{values}: score "
                   f"{score_text(entry)} (best {score_text(best)})")

    rrd = out_dir / "calibrate.rrd"
    with atomic_path(rrd, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
        recorder = CalibrateRecorder(tmp, study, [p.label for p in params])
        try:
            # the start, (the coarse grid,) the rest of max_evals in scipy's search, the
            # response surface's minimum
            with watch.runs((max_evals + 1) * evaluate.runs_per_model(),
                            "calibrate, at most") as track:
                evaluate.on_batch_run = track.on_run
                result = calibrate(evaluate, params, max_evals=max_evals,
                                   on_iteration=on_iteration, grid=grid)
        except KeyboardInterrupt:
            recorder.close("interrupted")
            raise Interrupted(partial=tmp) from None
        except BaseException:
            recorder.close("failed")
            raise
        watch.failed_runs(evaluate.failures)
        b = result["best"]
        fitted, material = split(params, [b["values"][p.label] for p in params])
        calibrated = dataclasses.replace(
            study.with_effects(fitted).with_material(material),
            description="calibrated: " + (study.description or study.name),
            measurements=Path(meas.source))
        toml_path = out_dir / "calibrated.toml"
        note = (f"Calibrated by `orepass calibrate` from {study.source} against "
                f"{meas.source}:\nscore {result['start']['score']:.3f} -> {b['score']:.3f} in "
                f"{len(result['history'])} evaluations ({evaluate.runs} runs).")
        write_text_atomic(toml_path, study_toml(calibrated, out_dir, note))
        result.update(calibrated_study=str(toml_path), runs=evaluate.runs,
                      cache_hits=settings.cache.hits if settings.cache else 0)
        write_json_atomic(out_dir / "calibrate.json", result)
        recorder.close(f"**score** {result['start']['score']:.3f} -> **{b['score']:.3f}**\n\n"
                       + "\n".join(f"- {lab} = {v:.5g}" for lab, v in b["values"].items())
                       + f"\n\ncalibrated study: `{toml_path}`")
    return result
