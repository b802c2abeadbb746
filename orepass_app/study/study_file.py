"""Study files (TOML): the cases a comparison runs, their seed counts and the measurement file.

A study is what `orepass compare` (and later `diagnose`, `calibrate`, `synth`) works on:

    [study]
    name = "lopes2019"
    measurements = "measurements.csv"   # relative to the study file, or a shipped name
    seeds = 4                           # runs per case (arching is a probability)

    [[cases]]
    name = "gravel1"
    scenario = "gravel1.toml"           # relative to the study file, or a shipped name
    seeds = 4                           # optional: this case's own count

    [[effects]]                         # optional: added to every case's scenario
    name = "rolling_resistance"
    mu_r = 0.1

    [material]                          # optional: [material] fields for every case
    friction_wall = 0.5

Paths are resolved against the study file's directory, so a study travels with its files.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

from ..effects import replace_effects
from ..errors import InputError
from ..paths import check_path
from ..engine.scenario import Scenario, load_scenario, parse_effects
from ..shipped import SCENARIO_DIR
from ..tomlfile import read_toml

SEEDS_MAX = 10_000
STUDY_KEYS = {"name": "study name (default: the directory name)",
              "description": "one line",
              "measurements": "measurement CSV, relative to the study file, or a shipped "
                              "name such as lopes2019/measurements.csv (optional)",
              "seeds": f"runs per case, an integer in [1, {SEEDS_MAX}] (default 4)",
              "first_seed": "seed of each case's first run, an integer >= 0 (default 1)",
              "note": "free text, ignored"}
CASE_KEYS = {"name": "case name, as the measurement file's `case` column spells it",
             "scenario": "scenario .toml, relative to the study file, or a shipped name",
             "seeds": "this case's own run count (default: [study] seeds)",
             "note": "free text, ignored"}


@dataclass(frozen=True)
class Case:
    name: str
    scenario: Scenario          # with the study's [[effects]] applied
    scenario_path: str
    seeds: int


@dataclass(frozen=True)
class Study:
    name: str
    source: str
    description: str
    measurements: Path | None
    cases: tuple[Case, ...]
    first_seed: int = 1
    effects: tuple = ()          # EffectSpecs added to every case
    material: dict = dataclasses.field(default_factory=dict)   # [material] for every case

    def case(self, name: str) -> Case:
        for c in self.cases:
            if c.name == name:
                return c
        raise KeyError(name)

    def seeds(self, case: Case, count: int | None = None) -> list[int]:
        """The seeds of a case's ensemble: the same for every candidate model, so they compare
        fairly (common random numbers)."""
        n = case.seeds if count is None else count
        return list(range(self.first_seed, self.first_seed + n))

    # the Python API's verbs (orepass_app.api), so a notebook reads study.compare(...)
    @staticmethod
    def load(ref) -> "Study":
        """A study file, or a shipped study name ("quick", "lopes2019")."""
        return load_study(ref)

    def compare(self, measurements=None, **kw):
        """api.compare on this study: a Comparison."""
        from ..api import compare
        return compare(self, measurements, **kw)

    def diagnose(self, measurements=None, candidates=None, **kw):
        """api.diagnose on this study: a Diagnosis."""
        from ..api import diagnose
        return diagnose(self, measurements, candidates, **kw)

    def calibrate(self, measurements=None, **kw):
        """api.calibrate on this study: a Calibration."""
        from ..api import calibrate
        return calibrate(self, measurements, **kw)

    def sweep(self, params: list[str], **kw):
        """api.sweep on this study: a Sweep."""
        from ..api import sweep
        return sweep(self, params, **kw)

    def synth(self, csv, **kw) -> dict:
        """api.synth on this study: measurements written to `csv`, the truth returned."""
        from ..api import synth
        return synth(self, csv, **kw)

    def with_material(self, material: dict[str, float]) -> "Study":
        """The same study with [material] fields changed in every case (calibration)."""
        cases = tuple(dataclasses.replace(c, scenario=c.scenario.with_overrides(
            material=material)) for c in self.cases)
        return dataclasses.replace(self, cases=cases,
                                   material={**dict(self.material), **material})

    def with_effects(self, effects: tuple) -> "Study":
        """The same study with `effects` (EffectSpecs) added to every case, replacing an effect
        of the same name."""
        cases = tuple(dataclasses.replace(c, scenario=dataclasses.replace(
            c.scenario, effects=replace_effects(c.scenario.effects, effects)))
            for c in self.cases)
        return dataclasses.replace(self, cases=cases,
                                   effects=replace_effects(self.effects, effects))


def _int(source: str, where: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise InputError(source, where, f"expected an integer in [{lo}, {hi}], got {value!r}")
    return value


def _str(source: str, where: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InputError(source, where, f"expected a non-empty string, got {value!r}")
    return value


def _check_keys(source: str, where: str, table: dict, allowed: dict) -> None:
    for key in table:
        if key not in allowed:
            raise InputError(source, f"{where}.{key}" if where else key,
                             f"unknown key (allowed: {', '.join(allowed)})")


def _scenario_path(base: Path, name: str, suffix: str = ".toml", source: str = "",
                   where: str = "") -> Path:
    """Relative to the study file first, then a shipped name such as `lopes2019/gravel1`. A
    name the file system would refuse (a NUL byte, over 255 bytes) is an InputError first."""
    check_path(name, where, source)
    local = base / name
    if local.exists():
        return local
    shipped = SCENARIO_DIR / (name if name.endswith(suffix) else f"{name}{suffix}")
    return shipped if shipped.exists() else local


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; every problem is an InputError naming file and field.
    A Study is returned as it is (the API's functions take either)."""
    if isinstance(path, Study):
        return path
    path = check_path(path, "file", str(path))
    if path.is_dir() and not (SCENARIO_DIR / str(path) / "study.toml").is_file():
        raise InputError(str(path), "file", "is a directory, not a study .toml file")
    if not path.is_file():
        shipped = SCENARIO_DIR / str(path) / "study.toml"
        if shipped.is_file():                   # `orepass compare lopes2019`
            path = shipped
        else:
            raise InputError(str(path), "file", "not found (give a study .toml, or a shipped "
                                                "study such as lopes2019 or quick)")
    source = str(path)
    data = read_toml(path, source)
    for key in data:
        if key not in ("study", "cases", "effects", "material"):
            raise InputError(source, key, "unknown section (allowed: [study], [[cases]], "
                                          "[[effects]], [material])")
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise InputError(source, "study", "expected a table [study]")
    _check_keys(source, "study", head, STUDY_KEYS)
    seeds = _int(source, "study.seeds", head.get("seeds", 4), 1, SEEDS_MAX)
    first_seed = _int(source, "study.first_seed", head.get("first_seed", 1), 0, 2**31 - 1)
    meas = head.get("measurements")
    meas_path = _scenario_path(path.parent, _str(source, "study.measurements", meas), ".csv",
                               source, "study.measurements") \
        if meas is not None else None
    effects = parse_effects(data.get("effects", []), source)
    raw_cases = data.get("cases")
    if not isinstance(raw_cases, list) or not raw_cases:
        raise InputError(source, "cases", "missing: a study needs at least one [[cases]] with "
                                          "name and scenario")
    cases, seen = [], set()
    for i, table in enumerate(raw_cases):
        where = f"cases[{i}]"
        if not isinstance(table, dict):
            raise InputError(source, where, "expected a table [[cases]]")
        _check_keys(source, where, table, CASE_KEYS)
        name = _str(source, f"{where}.name", table.get("name"))
        if name in seen:
            raise InputError(source, f"{where}.name", f"case '{name}' is listed twice")
        seen.add(name)
        scen_name = _str(source, f"{where}.scenario", table.get("scenario"))
        scen_path = _scenario_path(path.parent, scen_name, ".toml", source, f"{where}.scenario")
        if not scen_path.is_file():
            raise InputError(source, f"{where}.scenario", f"'{scen_name}' not found next to "
                                                          f"the study or among the shipped "
                                                          f"scenarios")
        scenario = load_scenario(scen_path)
        n = _int(source, f"{where}.seeds", table.get("seeds", seeds), 1, SEEDS_MAX)
        cases.append(Case(name, scenario, str(scen_path), n))
    study = Study(name=head.get("name", path.parent.name), source=source,
                  description=head.get("description", ""), measurements=meas_path,
                  cases=tuple(cases), first_seed=first_seed)
    material = data.get("material", {})
    if material:
        from ..engine.scenario import Material, build_section

        build_section(Material, material, source, "material")     # checks keys and ranges
        study = study.with_material(dict(material))
    return study.with_effects(effects) if effects else study


def study_toml(study: Study, folder: Path, note: str = "") -> str:
    """`study` as a study file to be written into `folder`: its paths relative to that folder
    (a shipped scenario by its shipped name), so the file moves with its folder; `note`
    becomes the leading comment."""
    import tomli_w

    def where(path) -> str:
        path, shipped = Path(path).resolve(), SCENARIO_DIR.resolve()
        if path.is_relative_to(shipped):
            return path.relative_to(shipped).as_posix()
        return Path(os.path.relpath(path, Path(folder).resolve())).as_posix()

    head = dict(name=study.name, description=study.description)
    if study.measurements is not None:
        head["measurements"] = where(study.measurements)
    head["first_seed"] = study.first_seed
    data = dict(study=head, cases=[dict(name=c.name, scenario=where(c.scenario_path),
                                        seeds=c.seeds) for c in study.cases])
    if study.effects:
        data["effects"] = [dict(name=e.name, **e.values) for e in study.effects]
    if study.material:
        data["material"] = {k: float(v) for k, v in study.material.items()}
    return "".join(f"# {ln}\n" for ln in note.splitlines()) + tomli_w.dumps(data)
