"""The Typer app, the consoles and the exit policy every command shares.

Bad input of any kind (a scenario file, an option) ends as ONE unwrapped line on stderr,
``error: <file>: <field>: <problem>``, and exit code 2, never a traceback; a PhysicsError exits 1;
a result file that cannot be written (a full disk, a file-size limit) is one line and exit 74.
With --fail-on-disagreement, compare and diagnose exit 3 when the model fails the data.
A warning (an allowed setting that costs hours, engine/cost.py) is one line on stderr too,
``warning: <message>``, and the command goes on.
Ctrl-C exits 130 and leaves either no result.json or one marked ``"complete": false``; SIGTERM
takes the same path and exits 143 (terminate.py).
"""

from __future__ import annotations

import errno
import sys
import warnings
from contextlib import contextmanager
from typing import Callable, Iterator

import typer
from rich.console import Console

from .. import __version__
from ..errors import InputError, OutputError, PhysicsError, printable
from ..paths import NAME_MAX
from . import terminate

EXIT_INPUT, EXIT_PHYSICS, EXIT_INTERRUPTED = 2, 1, 130
EXIT_OUTPUT = 74             # a result file could not be written (sysexits EX_IOERR)
EXIT_DISAGREES = 3           # --fail-on-disagreement: the model fails the measurements
# what a full disk, a quota or `ulimit -f` raise while a result is written
OUTPUT_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EFBIG", "EDQUOT", "EROFS")
                          if hasattr(errno, n))


class OrepassApp(typer.Typer):
    """A Typer app whose own usage errors (bad option value, unknown option) are one line too.

    Typer draws them as a multi-line box; scripts and tests want `error: ...` and exit 2.
    """

    def command(self, *args, **kwargs):
        """Every command gets --quiet and --verbose (verbosity.py)."""
        from .verbosity import with_verbosity

        register = super().command(*args, **kwargs)
        return lambda f: register(with_verbosity(f))

    def __call__(self, *args, **kwargs):
        terminate.install()                       # SIGTERM: Ctrl-C's path, exit 143
        try:
            sys.exit(self._exit_code(*args, **kwargs))
        finally:
            terminate.uninstall()

    def _exit_code(self, *args, **kwargs) -> int:
        kwargs["standalone_mode"] = False
        warnings.showwarning = show_warning        # one line each, not file:line + source
        try:
            code = super().__call__(*args, **kwargs)
        except typer.TyperException as exc:       # click's exceptions, vendored by typer
            if type(exc).__name__ == "NoArgsIsHelpError":
                typer.echo(exc.format_message())
                return 0
            ctx = getattr(exc, "ctx", None)
            where = f"{ctx.command_path}: " if ctx is not None else ""
            hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
            echo_error(f"{where}{exc.format_message()}{hint}")
            return getattr(exc, "exit_code", EXIT_INPUT)
        except typer.Abort:
            echo_error("aborted")
            return 1
        except KeyboardInterrupt:
            code = EXIT_INTERRUPTED
        code = code if isinstance(code, int) else 0
        return terminate.exit_code(code, EXIT_INTERRUPTED)


app = OrepassApp(add_completion=True, no_args_is_help=True, pretty_exceptions_show_locals=False,
                 help="orepass: DEM simulation of granular flow in ore passes (pymunk + Rerun).")
err = Console(stderr=True, soft_wrap=True)
# a pipe or a file gets 160 columns: rich's default of 80 would wrap every table cell
out = Console(soft_wrap=True, width=None if sys.stdout.isatty() else 160)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"orepass {__version__}")
        raise typer.Exit()


@app.callback()
def _global_options(version: bool = typer.Option(False, "--version", callback=_print_version,
                                                 is_eager=True,
                                                 help="Print the version and exit (flag).")):
    """The options before the command (`orepass --version`)."""


def echo_error(message: str) -> None:
    """One line on stderr, whatever the terminal width (rich would wrap it)."""
    typer.echo(typer.style("error:", fg="red", bold=True) + " "
               + " ".join(printable(message).split()), err=True)


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """`warnings.showwarning` for the CLI: `warning: <message>`, one line on stderr."""
    typer.echo(typer.style("warning:", fg="yellow", bold=True) + " "
               + " ".join(printable(str(message)).split()), err=True)


def cell(value) -> str:
    """A value from a user's file as a table cell: control codes escaped, and rich's markup
    characters too (a case named "[red]x" is shown, not obeyed)."""
    from rich.markup import escape

    return escape(printable(str(value)))


def fail(exc: Exception, code: int = EXIT_INPUT) -> None:
    echo_error(str(exc))
    raise typer.Exit(code)


@contextmanager
def exit_codes(on_interrupt: str | Callable[[KeyboardInterrupt], str] | None = None
               ) -> Iterator[None]:
    """Around a command's library call: an InputError is one line and exit 2, a PhysicsError
    exit 1, a result file the disk refused (OutputError; ENOSPC, EFBIG, EDQUOT, EROFS) exit 74,
    Ctrl-C exit 130 after `on_interrupt` (a line, or made from the interrupt: a
    study.watch.Interrupted says what was kept)."""
    try:
        yield
    except InputError as exc:
        fail(exc)
    except PhysicsError as exc:
        fail(exc, EXIT_PHYSICS)
    except OutputError as exc:
        fail(exc, EXIT_OUTPUT)
    except OSError as exc:
        if exc.errno in OUTPUT_ERRNOS:
            # a result file that a full disk or a size limit stopped: one line, exit 74
            fail(OutputError(exc.filename or "output", f"cannot be written "
                             f"({exc.strerror or exc})"), EXIT_OUTPUT)
        if exc.errno != errno.ENAMETOOLONG:
            raise
        # a path too long for the file system that no loader checked: still one line
        fail(InputError(str(exc.filename or ""), "path", f"too long for the file system "
                        f"(a file or folder name may have at most {NAME_MAX} bytes)"))
    except KeyboardInterrupt as exc:
        if on_interrupt is not None:
            typer.echo(on_interrupt(exc) if callable(on_interrupt) else on_interrupt, err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
