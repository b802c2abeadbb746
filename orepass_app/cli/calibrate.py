"""`orepass calibrate STUDY --effect NAME`: fit values to the measurements, watch the error fall."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .. import api
from ..study.calibrate import score_text
from .base import app, exit_codes, out
from .serve import with_serve
from .options import MeasurementsFile, Seeds, StudyArg, comma_list, out_option, with_run_settings
from .progress import ConsoleWatcher
from .verbosity import say


def interrupted(exc) -> str:
    kept = f" are in {exc.partial} (marked partial)" if getattr(exc, "partial", None) else ""
    return (f"interrupted: the iterations so far{kept}; the finished runs are cached, so the "
            f"same command started again repeats the same iterations from the cache and goes "
            f"on")


@app.command("calibrate")
@with_run_settings
@with_serve
def calibrate_cmd(
    study: StudyArg,
    effect: Optional[list[str]] = typer.Option(None, "--effect", help="EFFECT[:param=start,"
                                               "...] whose parameters to fit within their "
                                               "physical bounds (repeat for several). One "
                                               "parameter alone: its start (default: off), "
                                               "diagnose's coarse grid (cached after a "
                                               "diagnosis), then a search between the best "
                                               "point's neighbours."),
    free: Optional[str] = typer.Option(None, "--free", help="Material fields to fit too, "
                                       "comma-separated (friction_particle, friction_wall, "
                                       "restitution_particle, restitution_wall)."),
    measurements: MeasurementsFile = None,
    seeds: Seeds = None,
    max_evals: int = typer.Option(30, "--max-evals", min=2, max=10_000, help="Model "
                                  "evaluations at most (a count >= 2; each runs every case "
                                  "over its seeds)."),
    out_dir: Path = out_option(
        Path("runs/calibrate"),
        "Output directory (a path): calibrated.toml (the study as fitted), calibrate.json, "
        "calibrate.rrd."),
    *, settings, serve=None,
):
    """Fit effect parameters (and material values) to the measurements; watch the error fall."""
    from ..effects import EffectSpec

    with exit_codes(interrupted):
        effects = tuple(EffectSpec.parse(text, "--effect") for text in effect or [])
        result = api.calibrate(study, measurements, effects=effects, free=comma_list(free),
                               settings=settings, out_dir=out_dir, seeds=seeds,
                               max_evals=max_evals, watch=ConsoleWatcher()).data
    b, start = result["best"], result["start"]
    worse = b["chi2"] > start["chi2"]
    out.print("calibrated: " + ", ".join(f"{lab} = {v:.4g}" for lab, v in b["values"].items())
              + f"; score {score_text(start)} -> {score_text(b)} "
                f"({len(result['history'])} evaluations, {result['runs']} runs)"
              + (f"; NOT better than the start: chi-square {start['chi2']:.1f} -> "
                 f"{b['chi2']:.1f}" if worse else ""))
    toml_path = result["calibrated_study"]
    say(f"wrote {toml_path} (run `orepass compare {toml_path}`), "
        f"{out_dir / 'calibrate.json'}, {out_dir / 'calibrate.rrd'}")
    if serve:
        serve.files([out_dir / "calibrate.rrd"])
