"""A case the user has not run yet that would tell the two front-runners apart.

next_measurement ranks what the study's own cases can give. When none of that separates the
two best candidates well, a new case may: the opening is what a laboratory changes most
easily (a pass's width, which is its gate's length; a silo's orifice) and what the flow
depends on most (Beverloo's law). Effects part with it: wall friction and plate friction
hold a narrow pass more, cohesion and rolling resistance matter more where few grains span the
opening, and a narrower opening is closer to arching. Each case of the study is run again at
WIDTH_FACTORS times its opening, both models at their fits, on the study's seeds, and every
quantity of those new cases is scored by next_measurement's separation (the same noise, taken
from the user's file).

It costs runs the diagnosis did not make (2 models x cases x factors x seeds), so it is asked
for (`diagnose --new-cases`), never done by default.
"""

from __future__ import annotations

import dataclasses

from ..engine.geometry import check_scenario_geometry, sizes_as_diameters
from ..errors import InputError
from . import next_measurement as nm

WIDTH_FACTORS = (0.75, 1.5)      # a narrower and a wider opening than each case's own


def opening(scenario) -> tuple[str, float]:
    """The geometry field that sets where the grains leave, and its value (mm): a silo's
    orifice, an ore pass's width (the gate spans it)."""
    g = scenario.geometry
    return ("orifice_mm", g.orifice_mm) if g.kind == "silo" else ("width_mm", g.width_mm)


def variant_study(study):
    """The study's cases at each WIDTH_FACTORS times their opening, named like
    `silo@orifice37.5mm`; a variant the geometry cannot take (an orifice as wide as the silo,
    an opening under the largest grain) is left out."""
    cases = []
    for case in study.cases:
        field, value = opening(case.scenario)
        d_max = sizes_as_diameters(case.scenario.particles)[1] * 1e3
        for factor in WIDTH_FACTORS:
            new = round(value * factor, 1)
            if new <= d_max:
                continue
            sc = case.scenario.with_overrides(geometry={field: new})
            try:
                check_scenario_geometry(sc)
            except InputError:
                continue
            name = f"{case.name}@{field[:-3]}{new:g}mm"
            cases.append(dataclasses.replace(
                case, name=name, scenario=dataclasses.replace(sc, name=f"{sc.name} {name}")))
    return dataclasses.replace(study, cases=tuple(cases))


def planned_runs(study, seeds: int | None) -> int:
    """What proposing new cases costs: both models on every variant."""
    vs = variant_study(study)
    return 2 * sum(len(vs.seeds(c, seeds)) for c in vs.cases)


def propose(evaluate, names: tuple[str, str], models: tuple, top: int = 10) -> dict | None:
    """Both models (`models`: their effects) run on the variant cases; their quantities
    ranked by separation, best first. None when the study has no variant to offer."""
    vs = variant_study(evaluate.study)
    if not vs.cases:
        return None
    runs = [evaluate.ensembles(effects, on=vs) for effects in models]
    found = nm.rank(vs, evaluate.measurements, names, *runs, top=top)
    return dict(factors=list(WIDTH_FACTORS), cases=[c.name for c in vs.cases],
                rows=found["rows"])


def sentence(proposed: dict, found: dict) -> str:
    """Whether a new case parts the two further than any measurement of the study's own
    cases, and which."""
    if not proposed["rows"]:
        return ""
    best = proposed["rows"][0]
    here = max((r["separation"] for r in found["rows"]), default=0.0)
    factors = ", ".join(f"x{f:g}" for f in proposed["factors"])
    if best["separation"] <= here:
        return (f" No case at another opening ({factors}) parts them further (best there "
                f"{best['separation']:.1f} sigma).")
    return (f" A new case would part them further: {nm.describe(best)} "
            f"({best['model_a']:.3g} against {best['model_b']:.3g} {best['unit']}, "
            f"{best['separation']:.1f} sigma).").replace("  ", " ")
