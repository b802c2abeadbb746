"""`orepass effects`: the effects a scenario or study may add, with their bounds."""

from __future__ import annotations

import json

import typer
from rich.table import Table

from .base import app, exit_codes, out
from .options import EffectsModules, json_flag


@app.command("effects")
def effects_cmd(
    as_json: json_flag("list") = False,
    effects_module: EffectsModules = None,
):
    """List the physical effects (built-in and loaded): parameters, off value, bounds, unit."""
    from ..effects import available, load_effect_modules

    with exit_codes():
        load_effect_modules(effects_module or ())
    effects = available()
    if as_json:
        typer.echo(json.dumps([dict(name=cls.name, summary=cls.summary, kind=cls.kind(),
                                    module=cls.__module__,
                                    params={k: dict(off=p.off, lo=p.lo, hi=p.hi, unit=p.unit,
                                                    meaning=p.meaning)
                                            for k, p in cls.params.items()})
                               for cls in effects.values()], indent=2))
        return
    table = Table("effect", "parameter", "off", "bounds", "unit", "meaning",
                  title="orepass effects (add under \\[\\[effects]] in a scenario or study)")
    for cls in effects.values():
        for i, (k, p) in enumerate(cls.params.items()):
            table.add_row(cls.name if i == 0 else "", k, f"{p.off:g}", f"[{p.lo:g}, {p.hi:g}]",
                          p.unit, p.meaning)
    out.print(table)
    for cls in effects.values():
        out.print(f"{cls.name} ({cls.kind()}): {cls.summary}")
    out.print("physics: an effect the model may lack; parameter: a value that may be off; "
              "numerical: a solver artefact, tried by diagnose only when named")
