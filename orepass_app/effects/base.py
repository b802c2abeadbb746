"""The Effect protocol and the registry of effects a scenario may name.

An effect is a named set of parameters (each with the value that means "off", physical bounds,
unit and meaning) and hooks into the World: `setup(world)` once (contact rules), `apply(world,
bodies, contacts)` before every step, computing forces and torques in bulk with numpy from the
previous step's state and contact impulses. No Python callback per body or per contact.

Effects from outside the package are loaded only on explicit request (`--effects-module FILE.py`
or the `orepass.effects` entry point group), never because a scenario file names them.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..errors import InputError
from ..paths import check_path


@dataclass(frozen=True)
class Param:
    off: float          # the value at which the effect does nothing
    lo: float           # physical bounds: calibration and diagnosis stay inside them
    hi: float
    unit: str
    meaning: str
    linear: bool = False    # acts evenly across its range (a shape): searched linearly

    @property
    def acts_over_decades(self) -> bool:
        """Off at a lower bound >= 0 (a friction, a drag, a pull-off force): the parameter
        matters over decades (plate friction 0.001 already shows), so a search steps through
        it geometrically, in log coordinates, not linearly. A parameter declared `linear`
        (angularity: repose rises about evenly from 0 to 1) is not."""
        return self.off <= self.lo and self.lo >= 0 and not self.linear


def check_values(effect: type["Effect"], values: dict, source: str = "",
                 where: str = "") -> dict[str, float]:
    """The one check of an effect's parameter values: known names, numbers, inside the
    physical bounds; returns them as floats. An InputError names `source` and `where` (the
    file's table such as `effects[0]`, or the option such as `--hide`) and the parameter."""
    where = where or f"effect {effect.name}"
    out = {}
    for key, value in values.items():
        if key not in effect.params:
            raise InputError(source, where, f"unknown parameter {key!r} of {effect.name} "
                                            f"(allowed: {', '.join(effect.params)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(source, where, f"{effect.name}.{key}: expected a number, got "
                                            f"{value!r}")
        p = effect.params[key]
        if not (math.isfinite(value) and p.lo <= value <= p.hi):
            raise InputError(source, where, f"{effect.name}.{key} = {value:g} is outside the "
                                            f"physical range [{p.lo:g}, {p.hi:g}] "
                                            f"{p.unit}".rstrip())
        out[key] = float(value)
    return out


class Effect:
    """Base class: subclass, set `name`, `params`, and override `setup` / `apply`."""

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}
    needs_contacts: ClassVar[bool] = True
    # True for a miscalibrated value rather than missing physics (wall_friction): a diagnosis
    # that picks it says "nothing is missing, a value is off"
    is_parameter: ClassVar[bool] = False
    # True for a solver artefact rather than physics (PFC's local damping): never a default
    # diagnosis candidate, and a diagnosis that picks it says the match is numerical
    is_numerical: ClassVar[bool] = False
    # False only where the settled bed is the same with the effect or without it (a force
    # that needs motion, on grains at rest): then a run may be released from a settle made
    # without it (engine/settled.py). Cohesion, rolling resistance, plate friction, a wall
    # friction and the grain shape all change how the bed settles.
    acts_while_settling: ClassVar[bool] = True

    @classmethod
    def kind(cls) -> str:
        """physics | parameter | numerical: what a diagnosis naming this effect means."""
        return "numerical" if cls.is_numerical else "parameter" if cls.is_parameter \
            else "physics"

    def __init__(self, **values: float):
        given = check_values(type(self), values)
        self.values = {k: given.get(k, float(p.off)) for k, p in self.params.items()}

    def __getattr__(self, key: str) -> float:
        values = self.__dict__.get("values", {})
        if key in values:
            return values[key]
        raise AttributeError(key)

    @property
    def is_off(self) -> bool:
        return all(v == self.params[k].off for k, v in self.values.items())

    def setup(self, world) -> None:
        """Once, after the World is built (e.g. change contact coefficients)."""

    def apply(self, world, bodies, contacts) -> None:
        """Before each step: add forces/torques via world.add_torque / world.add_force."""

    def acts_on_step(self, step: int) -> bool:
        """Whether `apply` does anything before step `step`: on steps where no effect acts the
        World reads neither state nor contacts (an effect that only changes the material, or
        refreshes something every few steps, then costs nothing in between)."""
        return type(self).apply is not Effect.apply

    def material_overrides(self, material) -> dict:
        """Changes to the scenario's [material] for the whole run (a value, not a force)."""
        return {}

    def particle_overrides(self, particles) -> dict:
        """Changes to the scenario's [particles] for the whole run (grain shape)."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        return f"{self.name}({args})"


_REGISTRY: dict[str, type[Effect]] = {}
_BUILTINS_LOADED = False
_BUILTIN_NAMES: set[str] = set()    # orepass's own effects: no later file may take a name
_LOADING: list[str] = []            # the user effects file being imported, for messages


def register(cls: type[Effect]) -> type[Effect]:
    """Class decorator: make an effect nameable in scenarios and on the command line."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    _load_builtins()        # first: a user class registered before them is never "built-in"
    if cls.name in _BUILTIN_NAMES and _REGISTRY.get(cls.name) is not cls:
        # a user file or plugin replacing a built-in would change every scenario that names
        # it, without the scenario saying so
        source = _LOADING[-1] if _LOADING else getattr(cls, "__module__", "")
        raise InputError(source, "--effects-module",
                         f"{cls.__name__} registers the effect name {cls.name!r}, which is a "
                         f"built-in effect's; give it another name (`orepass effects` lists "
                         f"the built-in ones)")
    _REGISTRY[cls.name] = cls
    return cls


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        from . import (air_drag, cohesion, grain_shape,  # noqa: F401  (register
                       local_damping, plate_friction,  # themselves)
                       rolling_resistance, wall_friction)
        _BUILTIN_NAMES.update(_REGISTRY)
        for ep in entry_points(group="orepass.effects"):
            register(ep.load())


def available() -> dict[str, type[Effect]]:
    _load_builtins()
    return dict(_REGISTRY)


def default_candidates() -> list[str]:
    """What a diagnosis tries unless told otherwise: every effect that is physics or a value,
    not the numerical ones (a solver artefact is no explanation of a measurement)."""
    return sorted(name for name, cls in available().items() if not cls.is_numerical)


def get_effect(name: str, source: str = "") -> type[Effect]:
    effects = available()
    if name not in effects:
        raise InputError(source, "effects.name", f"unknown effect {name!r}; available: "
                         f"{', '.join(sorted(effects))} (user effects load with "
                         f"--effects-module FILE.py)")
    return effects[name]


def load_effects_module(path: str | Path) -> list[str]:
    """Import a user's effects file (it registers its classes); returns the new names. A file
    imported before in this process is not imported again."""
    path = check_path(path, "--effects-module", os.fspath(path)).resolve()
    if not path.is_file():
        raise InputError(str(path), "--effects-module", "file not found")
    name = f"orepass_user_effects_{path.stem}"
    if getattr(sys.modules.get(name), "__file__", None) == str(path):
        return []
    before = set(available())
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    _LOADING.append(str(path))
    try:
        spec.loader.exec_module(module)
    except InputError:
        raise                           # register() refused a name: its own message
    except SystemExit as exc:           # sys.exit() at import would end orepass, silently
        raise InputError(str(path), "--effects-module", f"called sys.exit({exc.code!r}) while "
                         f"being imported; an effects file must only define and register "
                         f"effects") from None
    except Exception as exc:
        raise InputError(str(path), "--effects-module", f"failed to import: "
                                                        f"{type(exc).__name__}: {exc}") from None
    finally:
        _LOADING.pop()
    sys.modules[name] = module
    return sorted(set(available()) - before)


def inline_effects(names=None) -> list[type[Effect]]:
    """The registered effects defined in `__main__` (a notebook cell, a script): a worker
    process started by spawn or forkserver (macOS, Windows, Python 3.14's Linux default) or on
    a Dask cluster cannot import them by name, so they travel by value (`inline_blob`).
    `names`: only those (a scenario's effects), else all."""
    _load_builtins()
    return [cls for name, cls in _REGISTRY.items()
            if cls.__module__ == "__main__" and (names is None or name in names)]


def inline_blob() -> bytes:
    """Every `__main__` effect class pickled by value (cloudpickle), for the workers'
    initializer; b"" when there are none. A class that cannot be pickled (it holds an open
    file, a lock) is an InputError naming it: the caller runs in this process instead."""
    classes = inline_effects()
    if not classes:
        return b""
    import cloudpickle

    try:
        return cloudpickle.dumps(classes)
    except Exception as exc:
        names = ", ".join(c.name for c in classes)
        raise InputError("__main__", "effects", f"{names} cannot be sent to worker processes "
                         f"({type(exc).__name__}: {exc})") from None


def register_inline(blob: bytes) -> None:
    """In a worker: register the classes `inline_blob` pickled (a no-op for b"")."""
    if blob:
        import cloudpickle

        _load_builtins()
        for cls in cloudpickle.loads(blob):
            _REGISTRY[cls.name] = cls


def inline_digest(names) -> list[str]:
    """What a run's cache key holds of the `__main__` effects among `names`: each one pickled
    by value (its code and the globals it reads), so a class redefined in a notebook under
    the same name, or one whose module-level constant changed, is a new model, not a cache
    hit. (A new kernel pickles the same class differently, file names included: a cache
    miss, never a wrong hit.)"""
    import hashlib

    classes = inline_effects(set(names))
    if not classes:
        return []
    import cloudpickle

    return sorted(f"{cls.name}:{hashlib.sha256(cloudpickle.dumps(cls)).hexdigest()}"
                  for cls in classes)


def load_effect_modules(paths) -> tuple[str, ...]:
    """Import each user effects file; returns their absolute paths, for the run settings."""
    resolved = tuple(str(Path(p).resolve()) for p in paths)
    for path in resolved:
        load_effects_module(path)
    return resolved
