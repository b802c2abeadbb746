"""`orepass cache info|clear`: the cache of finished runs."""

from __future__ import annotations

import typer

from .base import OrepassApp, app, exit_codes

cache_app = OrepassApp(add_completion=False, help="The cache of finished runs (`$OREPASS_CACHE_DIR`, else "
                             "~/.cache/orepass).", no_args_is_help=True)
app.add_typer(cache_app, name="cache")


@cache_app.command("info")
def cache_info_cmd():
    """Where the cache is, how many runs it holds, how much disk they take."""
    from ..runs.cache import RunCache

    info = RunCache().info()
    typer.echo(f"{info['directory']}: {info['entries']} runs, {info['bytes'] / 1e6:.1f} MB")


@cache_app.command("clear")
def cache_clear_cmd():
    """Delete every cached run (they are recomputed when needed)."""
    from ..runs.cache import RunCache

    cache = RunCache()
    with exit_codes():
        n = cache.clear()
    typer.echo(f"{cache.dir}: {n} runs deleted")
