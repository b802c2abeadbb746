"""`orepass run SCENARIO`: one run, DIR/result.json and DIR/recording.rrd."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from ..recording.recorded_run import recorded_run
from ..recording.viewer_process import GRPC_PORT, WEB_PORT
from .base import EXIT_INTERRUPTED, app, exit_codes
from .options import EffectsModules, FlowTime, Seed, check_flow_time, out_option
from .progress import run_progress
from .verbosity import say


def interrupted(out_dir: Path) -> None:
    """A run cut short inside the step loop: its result.json says so."""
    typer.echo(f"interrupted: {out_dir / 'result.json'} holds the partial result, marked "
               f"\"complete\": false", err=True)
    raise typer.Exit(EXIT_INTERRUPTED)


@app.command("run")
def run_cmd(
    scenario: str = typer.Argument(..., metavar="SCENARIO",
                                   help="Scenario .toml file, or a shipped name such as "
                                        "lopes2019/gravel1 (see `orepass scenarios`)."),
    seed: Seed = 1,
    out_dir: Path = out_option(
        Path("runs/run"),
        "Output directory (a path; created if missing): writes result.json and recording.rrd."),
    flow_time: FlowTime = None,
    spawn: bool = typer.Option(False, "--spawn", help="Also stream live to a Rerun viewer "
                               "started on this machine, its server listening on --bind (port "
                               "9876; flag)."),
    serve: bool = typer.Option(False, "--serve", help="Also serve the Rerun web viewer on "
                               "http://127.0.0.1:9090 (--web-port; gRPC on --grpc-port, 9876), "
                               "both listening on --bind only, and keep serving after the run "
                               "until Ctrl-C (flag)."),
    web_port: int = typer.Option(WEB_PORT, "--web-port", min=1, max=65535,
                                 help="The web viewer's port with --serve (1-65535)."),
    grpc_port: int = typer.Option(GRPC_PORT, "--grpc-port", min=1, max=65535,
                                  help="The recording's gRPC port with --serve (1-65535; "
                                       "--spawn alone uses it for the native viewer, with "
                                       "--serve the next one)."),
    memory_limit: str = typer.Option("75%", "--memory-limit", help="What the viewer started "
                                     "by --spawn may hold in memory before it drops the oldest "
                                     "data (rerun's --memory-limit: a size such as 4GB, or a "
                                     "share of the RAM such as 75%)."),
    vtk: bool = typer.Option(False, "--vtk", help="Also write a ParaView time series: "
                             "DIR/vtk/particles.pvd (grain centres, radii, velocities), "
                             "contacts.pvd (contact forces) and, for angular grains, "
                             "grains.pvd (outlines) (flag; needs meshio: "
                             "pip install 'orepass[vtk]')."),
    bind: str = typer.Option("127.0.0.1", "--bind", help="The address --serve and --spawn "
                             "listen on (an IP address; default 127.0.0.1: this machine only; "
                             "0.0.0.0: every network interface, so anyone who reaches this "
                             "machine can watch). orepass starts the `rerun` executable with "
                             "--bind itself: rerun's serve_web_viewer and spawn (0.46.1) take "
                             "no address and listen on 0.0.0.0."),
    effects_module: EffectsModules = None,
):
    """Run one scenario: fill, settle, open the gate, flow; write result.json, recording.rrd,
    probes.csv and discharge.csv (the time series)."""
    from ..effects import load_effect_modules
    from ..recording.viewer_process import check_memory_limit

    with exit_codes(f"interrupted outside the step loop: no result.json written in {out_dir}"):
        check_flow_time(flow_time)
        load_effect_modules(effects_module or ())
        viewer = dict(web_port=web_port, grpc_port=grpc_port,
                      memory_limit=check_memory_limit(memory_limit))
        with run_progress() as on_start:
            result = recorded_run(scenario, seed, out_dir, flow_time=flow_time, spawn=spawn,
                                  serve=serve, bind=bind, on_start=on_start, vtk=vtk,
                                  viewer=viewer)
    fv = "-" if result.flow_velocity is None else f"{result.flow_velocity:.3f} m/s"
    say(f"wrote {out_dir / 'result.json'}, recording.rrd, probes.csv, discharge.csv"
        + (", vtk/" if vtk else ""))
    typer.echo(f"{result.scenario} seed {seed}: {result.end_reason}, arched={result.arched}, "
               f"flow velocity {fv}, discharged {result.discharged_mass:.2f} kg, "
               f"{result.steps} steps in {result.wall_time:.1f} s -> {out_dir}")
    if not result.complete:
        interrupted(out_dir)
    if serve:
        typer.echo("serving; press Ctrl-C to stop", err=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
