"""Options more than one command takes, declared once: their names, units and checks.

The runner options (where the runs go, the cache, user effects) belong to every command that
runs ensembles; `with_run_settings` adds them to such a command, which receives them built and
checked as one `settings: RunSettings`.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..engine.scenario import Procedure
from ..errors import InputError
from ..paths import check_path
from .base import exit_codes
from .option_groups import keyword, with_signature

FLOW_TIME_MAX_S = Procedure.__dataclass_fields__["flow_time_s"].metadata["hi"]

Seed = Annotated[int, typer.Option(
    "--seed", min=0, help="Random seed, an integer >= 0 (no unit): same scenario + seed = "
                          "same result.")]
FlowTime = Annotated[Optional[float], typer.Option(
    "--flow-time", help=f"Cap on simulated time after the gate opens, in seconds (> 0, at most "
                        f"{FLOW_TIME_MAX_S:g} s); default: the scenario's "
                        f"procedure.flow_time_s.")]
StudyArg = Annotated[str, typer.Argument(
    metavar="STUDY", help="Study .toml file, or a shipped study name (lopes2019, quick, "
                          "crossengine).")]
MeasurementsFile = Annotated[Optional[Path], typer.Option(
    "--measurements", help="Measurement CSV (a path; default: the one the study names).")]
Seeds = Annotated[Optional[int], typer.Option(
    "--seeds", min=1, max=10_000,
    help="Runs per case (an integer >= 1; default: the study's count per case).")]
Workers = Annotated[int, typer.Option(
    "--workers", min=0, help="Worker processes (a count; 0 = one per core).")]
EffectsModules = Annotated[Optional[list[Path]], typer.Option(
    "--effects-module", help="A Python file of user effects to load (a path; repeat for "
                             "several): effects never load from a scenario file.")]


def out_path(value) -> Path:
    """Every command's --out, checked as typed: typer would make `--out ""` the current folder
    (Path("") is "."), and a name over 255 bytes would fail deep inside as a traceback."""
    try:
        return check_path(value, "--out")
    except InputError as exc:
        raise typer.BadParameter(exc.problem) from None


def out_option(default, help: str):  # noqa: A002 (typer's word)
    """The --out option (a folder, or synth's file), parsed by `out_path`."""
    return typer.Option(default, "--out", parser=out_path, help=help)


def json_flag(what: str):
    return Annotated[bool, typer.Option(
        "--json", help=f"Print the {what} as JSON instead of the table (flag).")]


def comma_list(text: str | None) -> list[str]:
    return [x.strip() for x in (text or "").split(",") if x.strip()]


def check_flow_time(flow_time: float | None) -> None:
    if flow_time is not None and not (math.isfinite(flow_time) and
                                      0 < flow_time <= FLOW_TIME_MAX_S):
        raise InputError("", "--flow-time", f"{flow_time:g} is not allowed: must be > 0 and "
                                            f"<= {FLOW_TIME_MAX_S:g} (seconds after the gate "
                                            f"opens)")


RUNNER_OPTIONS = (
    keyword("workers", 0, Workers),
    keyword("effects_module", None, EffectsModules),
    keyword("no_cache", False, Annotated[bool, typer.Option(
        "--no-cache", help="Run everything again instead of reusing finished runs from the "
                           "cache (flag; see `orepass cache info`).")]),
    keyword("executor", "local", Annotated[str, typer.Option(
        "--executor", help="Where the runs go: local (a process pool on this machine, "
                           "--workers) or dask (an existing Dask distributed cluster at "
                           "--address).")]),
    keyword("address", None, Annotated[Optional[str], typer.Option(
        "--address", help="The Dask scheduler, e.g. tcp://10.0.0.5:8786 (with --executor "
                          "dask).")]),
)


def with_run_settings(command):
    """Decorator: the command gets the runner options on the command line and, in their
    place, `settings` (runs.settings.RunSettings), built once from them; a bad value, or a
    user effect file that does not load, stops before the command starts (exit 2)."""
    from ..runs.settings import RunSettings

    own = [p for name, p in inspect.signature(command, eval_str=True).parameters.items()
           if name != "settings"]

    def with_settings(**kwargs):
        opts = {p.name: kwargs.pop(p.name) for p in RUNNER_OPTIONS}
        with exit_codes():
            settings = RunSettings.from_options(
                workers=opts["workers"], executor=opts["executor"], address=opts["address"],
                use_cache=not opts["no_cache"], effect_modules=opts["effects_module"] or ())
        return command(settings=settings, **kwargs)

    return with_signature(with_settings, command, own + list(RUNNER_OPTIONS))
