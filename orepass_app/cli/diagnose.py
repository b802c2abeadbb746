"""`orepass diagnose STUDY`: which effect is missing, ranked by evidence, with a verdict."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .. import api
from ..study.watch import Interrupted
from ..tables import diagnosis_rows
from .base import EXIT_DISAGREES, app, exit_codes, out
from .formats import chosen_format, emit, fail_option, format_option
from .verbosity import say
from .options import MeasurementsFile, Seeds, StudyArg, comma_list, json_flag, out_option, \
    with_run_settings
from .progress import ConsoleWatcher
from .serve import needs_out, with_serve


def _level(base: dict) -> str:
    """The |z| beyond which a line fails (it grows with the number of values), as compare
    prints it; "" in a diagnosis written before the baseline recorded it."""
    return "" if base.get("z_fail") is None else f" (|z| > {base['z_fail']:.2f})"


def print_diagnosis(result: dict) -> None:
    base = result["baseline"]
    table = Table("candidate", "fitted", "score", "BIC", "dBIC", "fixes", "leaves", "breaks",
                  title=f"orepass diagnose: baseline score {base['score']:.2f} over "
                        f"{base['values']} values (99% band if the model agrees: "
                        f"{base['band_99'][0]:.2f}-{base['band_99'][1]:.2f}), "
                        f"{len(base['failing'])} failing{_level(base)}; BIC {base['bic']:.1f}")
    best = result["candidates"][0]["bic"] if result["candidates"] else 0.0
    for c in result["candidates"]:
        fitted = ", ".join(f"{k} = {v:.4g}" + (f" ± {c['uncertainty'][k]:.2g}"
                                               if math.isfinite(c["uncertainty"][k]) else "")
                           for k, v in c["params"].items())
        table.add_row(c["effect"] + (" (a value)" if c["kind"] == "parameter" else ""), fitted,
                      f"{base['score']:.2f} -> {c['score']:.2f}", f"{c['bic']:.1f}",
                      f"{c['bic'] - best:+.1f}", str(len(c["fixes"])), str(len(c["leaves"])),
                      str(len(c["breaks"])))
    screening = result.get("screening") or {}
    for c in screening.get("candidates", []):
        if not c["kept"]:
            at = "all seeds" if screening["seeds"] is None else f"{screening['seeds']} seeds"
            how = "predicted" if screening.get("by") == "surface" else "grid"
            fitted = ", ".join(f"{k} = {v:.4g} ({how})" for k, v in c["params"].items())
            score = "none" if c["score"] is None else f"{c['score']:.2f}"
            table.add_row(f"{c['effect']} (screened out, {at})", fitted, score,
                          f"{c['bic']:.1f}", f"+{c['dbic']:.1f} (screening)", "", "", "")
    out.print(table)
    v = result["verdict"]
    out.print(f"verdict: {v['status']}: {v['text']} ({result['runs']} runs)")


def interrupted(exc) -> str:
    fitted = (f" ({exc.done} of {exc.total} candidates fitted; they and every search so far "
              f"are in diagnose.partial.json with --out)" if isinstance(exc, Interrupted)
              else "")
    return (f"interrupted: no verdict{fitted}; the finished runs are cached, so the same "
            f"command started again goes on where this one stopped")


@app.command("diagnose")
@with_run_settings
@with_serve
def diagnose_cmd(
    study: StudyArg,
    measurements: MeasurementsFile = None,
    candidates: Optional[str] = typer.Option(None, "--candidates", help="Effects to try, "
                                             "comma-separated (default: every physics and value "
                                             "effect, not the numerical ones; see `orepass "
                                             "effects`)."),
    seeds: Seeds = None,
    as_json: json_flag("diagnosis") = False,
    fmt: format_option("diagnosis") = "table",
    out_dir: Optional[Path] = out_option(
        None,
        "Output directory (a path): diagnose.json, diagnose.csv and diagnose.parquet (a row per "
        "candidate and parameter), diagnose_limits.* and diagnose_next.* (the detection "
        "limits and next measurements, where found) and diagnose.rrd (every evaluation's "
        "score per candidate)."),
    fail: fail_option("the model as given fails the measurements (any verdict but "
                      "nothing_missing)") = False,
    limits: str = typer.Option("auto", "--limits", help="Detection limits, the largest value "
                               "of each candidate these data could miss: auto (after "
                               "nothing_missing: one grid per candidate), all (also each "
                               "other candidate beside an explanation: one grid more each), "
                               "none."),
    screen: Optional[bool] = typer.Option(None, "--screen/--no-screen", help="A flag: with "
                                          "more than two candidates, first a look at each "
                                          "one's coarse grid on half the seeds, then the full "
                                          "fit of the front-runners only (at least two, and "
                                          "every one within 30 BIC of the best by the surface "
                                          "search's prediction, 10 by the bracket's best grid "
                                          "point; one dropped is fitted after all when the "
                                          "fits show the predictions were off). On by default "
                                          "with the surface search (it runs nothing of its "
                                          "own), off with the bracket (its screening dropped "
                                          "the true effect in 2 of 17 detection diagnoses). "
                                          "See the README."),
    reuse_settle: bool = typer.Option(False, "--reuse-settle/--settle-each", help="A flag: "
                                      "models whose added effects leave a settled bed as it "
                                      "is (air drag) are released from the baseline's settled "
                                      "state (settle once per case and seed) instead of "
                                      "settling their own; each fitted candidate is evaluated "
                                      "by the full path for the verdict."),
    new_cases: bool = typer.Option(False, "--new-cases/--no-new-cases", help="A flag: where "
                                   "the two best candidates are close, also run both on the "
                                   "study's cases at 0.75 and 1.5 times their opening (a "
                                   "pass's width, a silo's orifice) and rank what those new "
                                   "cases would show (2 models x cases x 2 x seeds new runs)."),
    search: str = typer.Option("surface", "--search", help="How each candidate is fitted: "
                               "surface (the default: the coarse grid of 5 points on half "
                               "the seeds, each measured value's response interpolated and "
                               "the chi-square it predicts minimised, then two points on all "
                               "the seeds; when the two best lie within 10 BIC, both fitted "
                               "again by the bracket) or bracket (the search before it: the "
                               "grid refined by 4-6 golden-section steps, all on all the "
                               "seeds; about 2.2x the runs). See the README, \"How a "
                               "candidate is fitted\"."),
    *, settings, serve=None,
):
    """Which physical effect is missing: fit each candidate, rank by evidence, give a verdict."""
    with exit_codes():
        fmt = chosen_format(fmt, as_json)
        needs_out(serve, out_dir)

    def render(result: dict) -> None:
        emit(fmt, result, lambda: print_diagnosis(result), lambda: diagnosis_rows(result))

    with exit_codes(interrupted):
        dia = api.diagnose(study, measurements, comma_list(candidates) if candidates else None,
                           settings=settings, seeds=seeds, out_dir=out_dir,
                           watch=ConsoleWatcher(on_ready=render), limits=limits,
                           screen=screen, reuse_settle=reuse_settle, new_cases=new_cases,
                           search=search)
    if out_dir is not None:
        extra = [f"{stem}.csv/.parquet" for stem in ("diagnose_limits", "diagnose_next")
                 if (out_dir / f"{stem}.csv").exists()]
        say(f"wrote {out_dir / 'diagnose.json'}, diagnose.csv, diagnose.parquet, "
            + "".join(f"{e}, " for e in extra) + f"and {out_dir / 'diagnose.rrd'}")
    if serve:
        serve.files([out_dir / "diagnose.rrd"])
    if fail and dia.status != "nothing_missing":
        raise typer.Exit(EXIT_DISAGREES)
