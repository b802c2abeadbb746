"""`orepass sweep STUDY --param NAME=FROM:TO:N`: a what-if grid over the study's seeds.

(Not `a:b:n` in help texts: rich renders `:b:` as an emoji.)"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .. import api
from ..study.watch import Interrupted
from .base import app, cell, exit_codes, out
from .options import Seeds, StudyArg, json_flag, out_option, with_run_settings
from .formats import chosen_format, emit, format_option
from .progress import ConsoleWatcher
from .verbosity import say


def interrupted(exc) -> str:
    rows = f" after {exc.done} of {exc.total} rows" if isinstance(exc, Interrupted) else ""
    return (f"interrupted{rows} (kept in sweep.partial.json with --out); the finished runs "
            f"are cached: run it again to go on")


def print_sweep(data: dict) -> None:
    axes = data["axes"]
    table = Table(*axes, "case", "runs", "arched", "flow velocity m/s", "discharge rate kg/s",
                  "discharged kg", title=f"orepass sweep: {cell(data['study'])}")
    for r in data["rows"]:
        fv = ("-" if r["flow_velocity"] is None else f"{r['flow_velocity']:.4g}"
              + (f" ± {r['flow_velocity_sd']:.2g}" if r["flow_velocity_sd"] is not None
                 else ""))
        table.add_row(*[f"{r['point'][a]:g}" for a in axes], cell(r["case"]), str(r["runs"]),
                      f"{r['arched']:.2f}", fv,
                      "-" if r["discharge_rate"] is None else f"{r['discharge_rate']:.4g}",
                      f"{r['discharged_mass']:.3g}")
    out.print(table)


@app.command("sweep")
@with_run_settings
def sweep_cmd(
    study: StudyArg,
    param: list[str] = typer.Option(..., "--param", help="NAME=FROM:TO:N (N values from FROM to TO; "
                                    "NAME is effect.param such as cohesion.gamma, or "
                                    "material.friction_wall); repeat for a grid."),
    seeds: Seeds = None,
    as_json: json_flag("grid") = False,
    fmt: format_option("grid") = "table",
    out_dir: Optional[Path] = out_option(
        None,
        "Output directory (a path): sweep.json, sweep.csv and sweep.parquet (a row per grid "
        "point and case)."),
    *, settings,
):
    """What-if grid: each combination of parameter values run over the study's seeds."""
    with exit_codes(interrupted):
        fmt = chosen_format(fmt, as_json)
        result = api.sweep(study, param, settings=settings, seeds=seeds, out_dir=out_dir,
                           watch=ConsoleWatcher())
    if out_dir is not None:
        say(f"wrote {out_dir / 'sweep.json'}, sweep.csv and sweep.parquet")
    emit(fmt, result.data, lambda: print_sweep(result.data), result.table)
