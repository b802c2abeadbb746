"""`--format` for the commands that print a table: table (rich, for people), json (the whole
result), csv or parquet (the rows, for pandas and spreadsheets; tables.py)."""

from __future__ import annotations

import json
import sys
from typing import Annotated, Callable

import typer

from ..errors import InputError
from ..recording.atomic import json_safe
from ..tables import table_bytes

FORMAT_CHOICES = ("table", "json", "csv", "parquet")


def format_option(what: str):
    return Annotated[str, typer.Option(
        "--format", help=f"How to print the {what}: table (default), json (everything), csv or "
                         f"parquet (one row per line of the table; parquet is binary: redirect "
                         f"stdout to a file).")]


def fail_option(what: str):
    return Annotated[bool, typer.Option(
        "--fail-on-disagreement", help=f"Exit with code 3 when {what} (flag; default: exit 0 "
                                       f"whenever the command ran).")]


def chosen_format(fmt: str, as_json: bool) -> str:
    """The format asked for (`--json` is `--format json`), checked before any run: parquet
    to a terminal would print bytes."""
    fmt = "json" if as_json and fmt == "table" else fmt
    if fmt not in FORMAT_CHOICES:
        raise InputError("", "--format", f"{fmt!r} is not one of {', '.join(FORMAT_CHOICES)}")
    if fmt == "parquet" and sys.stdout.isatty():
        raise InputError("", "--format", "parquet is binary: redirect stdout to a file "
                                         "(> rows.parquet), or use --out for the files")
    return fmt


def emit(fmt: str, data: dict, print_table: Callable[[], None],
         rows: Callable[[], list[dict]]) -> None:
    """A result on stdout in the chosen format: `data` as JSON, the rich table, or `rows()`
    as CSV or Parquet."""
    if fmt == "json":
        typer.echo(json.dumps(json_safe(data), indent=2))
    elif fmt == "table":
        print_table()
    else:
        sys.stdout.flush()
        sys.stdout.buffer.write(table_bytes(rows(), fmt))
        sys.stdout.buffer.flush()
