"""`orepass validate`: the engine against published granular physics; exit 1 if a check fails."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError
from .base import app, exit_codes
from .options import Workers, comma_list, out_option
from .progress import ConsoleWatcher


@app.command("validate")
def validate_cmd(
    quick: bool = typer.Option(False, "--quick", help="A flag: the fast variant of every check "
                               "(a few minutes on 2 cores; what CI runs)."),
    out_dir: Path = out_option(
        Path("runs/validation"),
        "Output directory (a path): validation.md, validation.json, validation.rrd and the PNG "
        "plots."),
    only: Optional[str] = typer.Option(None, "--only", help="Check names, comma-separated "
                                       "(default: all; see the report for names)."),
    workers: Workers = 0,
    no_cache: bool = typer.Option(False, "--no-cache", help="Run every scenario run again "
                                  "instead of reusing finished ones from the run cache (flag; "
                                  "an interrupted validation started again otherwise goes on "
                                  "from its finished runs)."),
):
    """Validate the engine against published granular physics; exit 1 if any check fails."""
    from ..runs.cache import RunCache
    from ..runs.settings import default_workers
    from ..validation.base import Context
    from ..validation.suite import CHECKS, OPTIONAL_CHECKS, validate

    names = comma_list(only) or None
    with exit_codes():
        unknown = [n for n in names or [] if n not in CHECKS + OPTIONAL_CHECKS]
        if unknown:
            raise InputError("", "--only", f"unknown check(s) {', '.join(unknown)}; allowed: "
                                           f"{', '.join(CHECKS + OPTIONAL_CHECKS)}")
        ctx = Context(quick=quick, out_dir=out_dir, workers=workers or default_workers(),
                      progress=lambda text: typer.echo(text, err=True),
                      cache=None if no_cache else RunCache(), watch=ConsoleWatcher())
        results, paths = validate(ctx, names)
    n_fail = sum(not r.passed for r in results)
    typer.echo(f"{len(results) - n_fail} of {len(results)} checks pass, {n_fail} fail; report: "
               f"{paths['md']} (recording {paths['rrd']})")
    if n_fail:
        raise typer.Exit(1)
