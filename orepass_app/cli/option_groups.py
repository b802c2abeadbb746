"""Option groups several commands share (verbosity, runner settings, --serve): a decorator adds
the group's options to a command's signature, which Typer reads to build the command line."""

from __future__ import annotations

import inspect


def keyword(name: str, default, annotation) -> inspect.Parameter:
    """One keyword-only option of a group (its Typer declaration in `annotation`)."""
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default,
                             annotation=annotation)


def with_signature(wrapper, command, parameters):
    """`wrapper` made to look like `command` with `parameters` (name, doc, module, signature)."""
    wrapper.__signature__ = inspect.Signature(list(parameters))
    # Typer reads the annotations through typing.get_type_hints, which prefer the function's
    # own __annotations__ over __signature__: without this the wrapper's plain `bool` wins
    # and an option loses its Typer declaration (typer 0.29.5).
    wrapper.__annotations__ = {p.name: p.annotation for p in parameters
                               if p.annotation is not inspect.Parameter.empty}
    wrapper.__name__, wrapper.__doc__ = command.__name__, command.__doc__
    wrapper.__module__ = command.__module__
    return wrapper
