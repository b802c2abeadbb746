"""`--quiet` / `--verbose` on every command: how much a command says on stderr as it goes.

quiet: no progress (bars, lines, notices, "wrote ..."), only the result, warnings and errors;
normal: progress as it goes; verbose: also a line per finished run (scenario, seed, how it
ended, wall time, whether it came from the cache). The level lives in a context variable set
for the command's duration (base.OrepassApp.command adds the options to each command), so
an in-process caller of one command never sees another's.
"""

from __future__ import annotations

import contextvars
import inspect
from typing import Annotated

import typer

from .option_groups import keyword, with_signature

QUIET, NORMAL, VERBOSE = 0, 1, 2
_LEVEL = contextvars.ContextVar("orepass_verbosity", default=NORMAL)

_OPTIONS = (
    keyword("quiet", False, Annotated[bool, typer.Option(
        "--quiet", "-q", help="Say nothing as it goes: only the result, warnings and errors "
                              "(flag).")]),
    keyword("verbose", False, Annotated[bool, typer.Option(
        "--verbose", "-v", help="Say more as it goes: a line per finished run (flag).")]),
)


def level() -> int:
    return _LEVEL.get()


def say(text: str) -> None:
    """A progress or "wrote" line on stderr, unless --quiet."""
    if level() >= NORMAL:
        typer.echo(text, err=True)


def with_verbosity(command):
    """Decorator: `--quiet` and `--verbose` added to the command's options; the level is set
    while it runs. Both at once is a usage error."""
    own = list(inspect.signature(command, eval_str=True).parameters.values())

    def with_level(*args, quiet: bool = False, verbose: bool = False, **kwargs):
        if quiet and verbose:
            raise typer.BadParameter("--quiet and --verbose exclude each other",
                                     param_hint="--quiet")
        token = _LEVEL.set(QUIET if quiet else VERBOSE if verbose else NORMAL)
        try:
            return command(*args, **kwargs)
        finally:
            _LEVEL.reset(token)

    return with_signature(with_level, command, own + list(_OPTIONS))
