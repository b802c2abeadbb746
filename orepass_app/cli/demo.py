"""`orepass demo`: the seed's three size fractions, one run each, a table against Table 2."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from ..study.demo import run_demo
from .base import app, exit_codes, out
from .options import FlowTime, Seed, check_flow_time, out_option
from .progress import run_progress
from .run import interrupted
from .serve import with_serve


@app.command("demo")
@with_serve
def demo_cmd(
    out_dir: Path = out_option(
        Path("runs/demo"),
        "Output directory (a path): one subdirectory per case with result.json and recording.rrd."),
    seed: Seed = 1,
    flow_time: FlowTime = None,
    variant: str = typer.Option("physical", "--variant", help="Which scenarios: physical "
                                "(sizes as diameters, density 2630 kg/m3) or pfc_literal (the "
                                "appendix scripts as written: sizes as radii, density "
                                "1000 kg/m3)."),
    *, serve=None,
):
    """The seed's three size fractions, each run once; prints a table against Table 2."""
    with exit_codes():
        check_flow_time(flow_time)
        with run_progress() as on_start:
            cases = run_demo(variant, seed, out_dir, flow_time=flow_time, on_start=on_start)
    table = Table("case", "sizes mm", "D/d", "measured", "seed DEM", "orepass", "out kg",
                  "wall s", title=f"orepass demo ({variant}, seed {seed}) against the seed's "
                                  f"Table 2 (flow velocity, m/s)")
    for c in cases:
        r, ref = c.result, c.reference
        model = ("arched" if r.arched else "no steady flow" if r.flow_velocity is None
                 else f"{r.flow_velocity:.3f}")
        table.add_row(c.case, ref["sizes"], f"{ref['D/d']}", ref["measured"], ref["dem"], model,
                      f"{r.discharged_mass:.2f}", f"{r.wall_time:.0f}")
    out.print(table)
    if cases and not cases[-1].result.complete:     # Ctrl-C: the next case was not started
        interrupted(cases[-1].recording.parent)
    typer.echo("measured: Silva (2005) via the seed; seed DEM: the seed's PFC2D. Recordings "
               "(open with `rerun FILE.rrd`):")
    for c in cases:
        typer.echo(f"  {c.recording}")
    if serve:
        serve.files([c.recording for c in cases])
