"""`orepass compare STUDY`: every case over seeds against the measurements, worst first."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .. import api
from .base import EXIT_DISAGREES, app, cell, exit_codes, out
from .formats import chosen_format, emit, fail_option, format_option
from .serve import needs_out, with_serve
from .options import MeasurementsFile, Seeds, StudyArg, json_flag, out_option, with_run_settings
from .progress import ConsoleWatcher
from .verbosity import say


def print_comparison(cmp, max_rows: int) -> None:
    table = Table("case", "quantity", "probe", "time s", "measured ± sigma", "model ± spread",
                  "residual", "z", "verdict",
                  title=f"orepass compare: {cell(cmp.study)} against {cell(cmp.measurements)} "
                        f"(worst first)")
    rows = cmp.rows if max_rows == 0 else cmp.rows[:max_rows]
    for r in rows:
        model = "-" if r.model is None else f"{r.model:.4g} ± {r.model_spread:.2g}"
        table.add_row(cell(r.case), cell(r.quantity), "" if r.probe is None else str(r.probe),
                      "" if r.time is None else f"{r.time:g}",
                      f"{r.measured:.4g} ± {r.sigma:.2g}", model,
                      "-" if r.residual is None else f"{r.residual:+.3g}",
                      "-" if r.z is None else f"{r.z:+.1f}",
                      "[green]agrees[/]" if r.agrees else "[red]fails[/]")
    out.print(table)
    if len(rows) < len(cmp.rows):
        hidden = cmp.rows[len(rows):]
        out.print(f"... {len(hidden)} more rows ({sum(not r.agrees for r in hidden)} failing); "
                  f"--rows 0 shows all")
    score = "-" if cmp.score is None else f"{cmp.score:.2f}"
    n_fail = sum(not r.agrees for r in cmp.rows)
    out.print(f"score (chi-square per measured value): {score} over {cmp.n_scored} values "
              f"(99% band if the model agrees: {cmp.band[0]:.2f}-{cmp.band[1]:.2f}); "
              f"{n_fail} of {len(cmp.rows)} values fail (|z| > {cmp.z_fail:.3g}); "
              "seeds per case: "
              + ", ".join(f"{k} {v}" for k, v in cmp.seeds.items()))
    if cmp.systematic:
        out.print("The score lies above the 99% band: the model disagrees with the data as a "
                  "whole (many residuals beyond their noise together), even where no single "
                  "value fails.")
    elif not cmp.failures:
        out.print("The model agrees with every measured value.")
    for f in cmp.failures:
        out.print(f"- {cell(f['sentence'])}")


@app.command("compare")
@with_run_settings
@with_serve
def compare_cmd(
    study: StudyArg,
    measurements: MeasurementsFile = None,
    seeds: Seeds = None,
    as_json: json_flag("comparison") = False,
    fmt: format_option("comparison") = "table",
    out_dir: Optional[Path] = out_option(
        None,
        "Output directory (a path): compare.json, compare.csv and compare.parquet (a row per "
        "measured value) and compare.rrd (measured and model series, residual markers, each "
        "case's first run)."),
    max_rows: int = typer.Option(30, "--rows", min=0, help="Table rows to print (a count; "
                                 "0 = all)."),
    fail: fail_option("the model disagrees with the measurements (a value fails or the "
                      "score lies above its band)") = False,
    *, settings, serve=None,
):
    """Run every case over seeds and compare with the measurements: where the model fails."""
    with exit_codes():
        fmt = chosen_format(fmt, as_json)
        needs_out(serve, out_dir)

    def render(cmp) -> None:
        emit(fmt, cmp.to_json_dict(), lambda: print_comparison(cmp, max_rows), cmp.table)

    watch = ConsoleWatcher(on_ready=render)

    def interrupted(_exc) -> str:
        if not watch.was_ready:
            return ("interrupted before every run finished: nothing compared (the finished "
                    "runs are cached: run the same command again to go on)")
        return (f"interrupted while recording: {out_dir / 'compare.rrd.partial'} holds what "
                f"was written; compare.json not written")

    with exit_codes(interrupted):
        cmp = api.compare(study, measurements, settings=settings, seeds=seeds, out_dir=out_dir,
                          watch=watch)
    if out_dir is not None:
        rrd = out_dir / "compare.rrd"
        say(f"wrote {out_dir / 'compare.json'}, compare.csv, compare.parquet and {rrd} (open "
            f"with `rerun {rrd}`)")
    if serve:
        serve.files([out_dir / "compare.rrd"])
    if fail and not cmp.agrees:
        raise typer.Exit(EXIT_DISAGREES)
