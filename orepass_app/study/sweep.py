"""What-if grids: every combination of chosen parameter values, each run over the study's seeds.

A parameter is `effect.param` (the effect is added to every case at that value) or
`material.field` (friction, restitution: the [material] value of every case). Values are
`a:b:n`, n evenly spaced values from a to b inclusive, checked against the physical bounds.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..effects import EffectSpec, available
from ..errors import InputError
from ..engine.scenario import Material
from .watch import Interrupted, Watcher


@dataclass(frozen=True)
class Axis:
    kind: str            # effect | material
    owner: str           # effect name, or "material"
    name: str
    values: tuple[float, ...]

    @property
    def label(self) -> str:
        return f"{self.owner}.{self.name}"


def parse_axis(text: str) -> Axis:
    """`NAME=a:b:n` with NAME effect.param or material.field."""
    where = "--param"
    name, eq, spec = text.partition("=")
    owner, dot, field = name.strip().partition(".")
    parts = spec.split(":")
    if not eq or not dot or len(parts) != 3:
        raise InputError("", where, f"'{text}': expected NAME=a:b:n with NAME effect.param or "
                                    f"material.field, e.g. cohesion.gamma=0:0.1:5")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise InputError("", where, f"'{text}': a and b must be numbers, n an integer") from None
    if n < 1 or n > 100 or a > b or not (math.isfinite(a) and math.isfinite(b)):
        raise InputError("", where, f"'{text}': need a <= b and 1 <= n <= 100")
    if owner == "material":
        fields = Material.__dataclass_fields__
        if field not in fields or field == "density":
            raise InputError("", where, f"'{field}' is not a material field to sweep (allowed: "
                             f"{', '.join(f for f in fields if f != 'density')})")
        lo, hi = fields[field].metadata["lo"], fields[field].metadata["hi"]
        kind = "material"
    else:
        effects = available()
        if owner not in effects or field not in effects[owner].params:
            raise InputError("", where, f"'{name}' is not an effect parameter (see `orepass "
                                        f"effects`)")
        p = effects[owner].params[field]
        lo, hi = p.lo, p.hi
        kind = "effect"
    if a < lo or b > hi:
        raise InputError("", where, f"{name} from {a:g} to {b:g} leaves the physical range "
                                    f"[{lo:g}, {hi:g}]")
    values = tuple(float(x) for x in np.linspace(a, b, n)) if n > 1 else (a,)
    return Axis(kind, owner, field, values)


def grid(axes: list[Axis]) -> list[dict[str, float]]:
    return [dict(zip([ax.label for ax in axes], combo))
            for combo in itertools.product(*[ax.values for ax in axes])]


def apply_point(study, axes: list[Axis], point: dict[str, float]):
    effects: dict[str, dict[str, float]] = {}
    material: dict[str, float] = {}
    for ax in axes:
        if ax.kind == "effect":
            effects.setdefault(ax.owner, {})[ax.name] = point[ax.label]
        else:
            material[ax.name] = point[ax.label]
    if effects:
        study = study.with_effects(tuple(EffectSpec.of(n, p) for n, p in effects.items()))
    return study.with_material(material) if material else study


def summarise(results: list) -> dict:
    """Per case: arching fraction, flow velocity and discharge rate over the seeds."""
    fv = [r.flow_velocity for r in results if r.flow_velocity is not None]
    rate = [r.discharge_rate for r in results if r.discharge_rate is not None]
    return dict(runs=len(results), arched=float(np.mean([r.arched for r in results])),
                flow_velocity=float(np.mean(fv)) if fv else None,
                flow_velocity_sd=float(np.std(fv, ddof=1)) if len(fv) > 1 else None,
                discharge_rate=float(np.mean(rate)) if rate else None,
                discharged_mass=float(np.mean([r.discharged_mass for r in results])))


def run_sweep(study_ref, axes: list[Axis], settings, *, seeds: int | None = None,
              out_dir: Path | None = None, watch: Watcher = Watcher()) -> dict:
    """`orepass sweep`: every grid point's ensemble, summarised per case; with `out_dir`,
    sweep.json (or, on Ctrl-C, the rows so far in sweep.partial.json and Interrupted)."""
    from ..recording.atomic import prepare_out_dir, write_json_atomic
    from ..runs.ensemble import run_studies
    from ..runs.executors import FailedRun, check_reachable
    from .study_file import load_study

    study = load_study(study_ref)
    if out_dir is not None:
        check_reachable(settings)           # before sweep.json goes, not after
        prepare_out_dir(out_dir, "sweep.json", "sweep.csv", "sweep.parquet")
    points = grid(axes)
    rows: list[dict] = []

    def data(complete: bool) -> dict:
        return dict(study=study.source, axes=[a.label for a in axes], rows=rows,
                    complete=complete)

    studies = [apply_point(study, axes, point) for point in points]
    per_point = [{c.name: len(st.seeds(c, seeds)) for c in st.cases} for st in studies]
    arrived: dict[tuple[int, str], dict[int, object]] = {}

    def keep(k: int, case: str, i: int, result) -> None:
        arrived.setdefault((k, case), {})[i] = result

    def summarised(k: int) -> list[dict] | None:
        """Point k's rows once every run of every case has come back, else None."""
        got = {c: arrived.get((k, c), {}) for c in per_point[k]}
        if any(len(got[c]) < n for c, n in per_point[k].items()):
            return None
        ok = {c: [r for _, r in sorted(got[c].items()) if not isinstance(r, FailedRun)]
              for c in per_point[k]}
        return [dict(point=points[k], case=c, **summarise(rs)) for c, rs in ok.items() if rs]

    runs = sum(sum(n.values()) for n in per_point)
    watch.line(f"{len(points)} grid point(s) x {len(study.cases)} case(s): {runs} runs as one "
               f"batch")
    failures: list = []
    try:
        with watch.runs(runs, "sweep") as track:
            batch = run_studies(studies, settings, seeds=seeds, failures=failures,
                                on_run=track.on_run, on_result=keep)
    except KeyboardInterrupt:
        rows += [row for k in range(len(points)) for row in (summarised(k) or [])]
        partial = None if out_dir is None else out_dir / "sweep.partial.json"
        if partial is not None:
            write_json_atomic(partial, data(False))
        raise Interrupted(len(rows), len(points) * len(study.cases), partial) from None
    watch.failed_runs(failures)
    rows += [dict(point=point, case=c, **summarise(rs))
             for point, ens in zip(points, batch) for c, rs in ens.items()]
    if out_dir is not None:
        from ..tables import sweep_rows, write_tables

        write_json_atomic(out_dir / "sweep.json", data(True))
        write_tables(out_dir, "sweep", sweep_rows(data(True)))
    return data(True)
