"""Fit chosen parameters to the measurements with a real optimiser; keep the error per iteration.

GrainLearning's shape: data + parameter bounds + a callback that runs simulations. The
objective is chi-square over the measured values; every evaluation uses the same seeds, so the
objective is deterministic (common random numbers) though rough where the DEM is chaotic.
scipy's bounded Brent (one parameter) or Powell method (several) works on the unit cube
(geometric coordinates for parameters whose "off" value is their lower bound of 0, which act
over decades), with tolerances coarse enough that it does not chase the roughness. One
effect parameter alone is first evaluated on diagnose's coarse grid, and Brent searches only
the bracket around its best point (`coarse_grid`): the objective has more than one minimum.

Noise: a DEM is chaotic, so even with common seeds chi-square jumps between neighbouring
values (measured: a factor 2 between c and c + 1e-13 on one case with 3 seeds). The single
best evaluation is then partly luck. After the optimiser, a quadratic response surface is
fitted by least squares through the evaluations nearest the best, and the calibrated value is
its minimum, evaluated once more (response-surface methodology; Box & Wilson 1951): the value
is the noise-averaged optimum, and its score is that of a fresh evaluation, not the luckiest
one. Each evaluation is reported (`on_iteration`) so the error can be watched falling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .diagnose import GRID_POINTS, search_grid
from .objective import chi2_total
from ..effects import EffectSpec, get_effect
from ..errors import InputError
from ..engine.scenario import Material

FREE_MATERIAL = ("friction_particle", "friction_wall", "restitution_particle",
                 "restitution_wall")
LOG_FLOOR = 1e-3           # geometric coordinate spans [hi * LOG_FLOOR, hi]


@dataclass(frozen=True)
class FreeParam:
    """One fitted value: an effect's parameter or a [material] field."""

    effect: str | None        # None: a material field
    name: str
    lo: float
    hi: float
    start: float
    geometric: bool

    @property
    def label(self) -> str:
        return f"{self.effect}.{self.name}" if self.effect else f"material.{self.name}"

    def to_unit(self, x: float) -> float:
        if self.geometric:
            lo = self.hi * LOG_FLOOR
            return math.log(max(x, lo) / lo) / math.log(self.hi / lo)
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, float(u)))
        if self.geometric:
            lo = self.hi * LOG_FLOOR
            return lo * (self.hi / lo) ** u
        return self.lo + u * (self.hi - self.lo)


def effect_params(spec_name: str, starts: dict[str, float]) -> list[FreeParam]:
    cls = get_effect(spec_name)
    out = []
    for k, p in cls.params.items():
        start = starts.get(k, math.sqrt(p.hi * p.hi * LOG_FLOOR) if p.acts_over_decades
                           else 0.5 * (p.lo + p.hi) if p.off in (p.lo, p.hi) else p.off)
        out.append(FreeParam(cls.name, k, p.lo, p.hi, start, p.acts_over_decades))
    return out


def material_params(names: list[str], study) -> list[FreeParam]:
    fields = Material.__dataclass_fields__
    out = []
    for name in names:
        if name not in FREE_MATERIAL:
            raise InputError("", "--free", f"'{name}' cannot be freed (allowed: "
                                           f"{', '.join(FREE_MATERIAL)})")
        meta = fields[name].metadata
        start = getattr(study.cases[0].scenario.material, name)
        out.append(FreeParam(None, name, meta["lo"], min(meta["hi"], 1.5 if "friction" in name
                                                         else 1.0), start, False))
    return out


def split(free: list[FreeParam], values: list[float]) -> tuple[tuple, dict]:
    """(effects, one EffectSpec per fitted effect; material {field: value})."""
    effects: dict[str, dict[str, float]] = {}
    material: dict[str, float] = {}
    for fp, x in zip(free, values):
        if fp.effect:
            effects.setdefault(fp.effect, {})[fp.name] = x
        else:
            material[fp.name] = x
    # an effect at its "off" values is left out: the same physics (World drops it), and the
    # same runs as the model without it, which compare and diagnose have cached
    specs = (EffectSpec.of(name, p) for name, p in effects.items())
    return tuple(s for s in specs if not s.make().is_off), material


def coarse_grid(free: list[FreeParam], max_evals: int) -> list[float] | None:
    """Diagnose's coarse grid (`diagnose.search_grid`) of the one fitted effect parameter,
    where the budget holds the start, the grid and two steps of the search (scipy's bounded
    Brent takes two evaluations at least); None otherwise (several values, a [material]
    field, or too few evaluations)."""
    if len(free) != 1 or free[0].effect is None or max_evals < GRID_POINTS + 3:
        return None
    fp = free[0]
    return search_grid(get_effect(fp.effect).params[fp.name], GRID_POINTS)


def _bracket(points: list[tuple[float, float]]) -> tuple[float, float]:
    """The unit interval between the neighbours of the lowest of (u, chi2) points."""
    pts = sorted(dict(points).items())
    i = min(range(len(pts)), key=lambda k: pts[k][1])
    return pts[max(i - 1, 0)][0], pts[min(i + 1, len(pts) - 1)][0]


def calibrate(evaluate: Callable, free: list[FreeParam], *, max_evals: int = 40,
              on_iteration: Callable[[int, dict, object], None] | None = None,
              start: list[float] | None = None, grid: list[float] | None = None) -> dict:
    """Minimise chi-square over `free`; returns the best values, the history and scores.

    With `grid` (one parameter: `coarse_grid`), the start and then every grid point are
    evaluated first and the bounded search runs only between the neighbours of the best of
    them. Bounded Brent over the whole range would otherwise settle in whichever local
    minimum its first golden-section points fall near (measured on LAMMPS's JKR data: 0.021
    where the grid's best was 0.100), and a diagnosis just made has these runs in the cache."""
    from scipy.optimize import minimize, minimize_scalar

    history: list[dict] = []
    starts = start if start is not None else [fp.start for fp in free]

    def objective(u) -> float:
        return at([fp.from_unit(x) for fp, x in zip(free, np.atleast_1d(u))])

    def at(values: list[float]) -> float:
        """chi-square at exactly these values (a grid point as diagnose asked for it: a
        value through the unit coordinate and back may differ in its last digit, which makes
        other runs, not the cached ones)."""
        effects, material = split(free, values)
        cmp = evaluate(effects, material)
        chi = chi2_total(cmp)
        history.append(dict(iteration=len(history), values={fp.label: v for fp, v
                                                            in zip(free, values)},
                            score=cmp.score, chi2=chi, scored=cmp.n_scored,
                            values_measured=len(cmp.rows)))
        if on_iteration:
            on_iteration(len(history) - 1, history[-1], cmp)
        return chi

    u0 = [fp.to_unit(x) for fp, x in zip(free, starts)]
    tried = [(u0[0], at(list(starts)))]              # the starting point, iteration 0
    within = None
    if grid:
        tried += [(free[0].to_unit(x), at([x])) for x in grid]
        lo, hi = within = _bracket(tried)
        if hi > lo:
            minimize_scalar(objective, bounds=(lo, hi), method="bounded",
                            options=dict(xatol=0.01, maxiter=max_evals - len(tried)))
    elif len(free) == 1:
        minimize_scalar(objective, bounds=(0.0, 1.0), method="bounded",
                        options=dict(xatol=0.01, maxiter=max_evals - 1))
    else:
        minimize(objective, u0, method="Powell", bounds=[(0.0, 1.0)] * len(free),
                 options=dict(xtol=0.02, ftol=1e-3, maxfev=max_evals - 1))
    lucky = min(history, key=lambda h: h["chi2"])
    u_s = surrogate_minimum(free, history, within)
    best = lucky
    if u_s is not None:
        objective(u_s)
        best = history[-1]
    return dict(best=best, luckiest=lucky, history=history, start=history[0],
                free=[dict(label=fp.label, lo=fp.lo, hi=fp.hi, start=fp.start)
                      for fp in free], grid=grid)


def score_text(entry: dict) -> str:
    """An evaluation's score, saying when some measured values had no model value (an arch
    where the data flow): the score then covers fewer values and can fall while the fit gets
    worse; chi-square, the objective, counts each missing one as z = MISSING_Z."""
    text = "none" if entry["score"] is None else f"{entry['score']:.3f}"
    n, scored = entry.get("values_measured"), entry.get("scored")
    if n is None or scored is None or scored == n:
        return text
    return f"{text} on {scored} of {n} values (chi-square {entry['chi2']:.1f})"


def surrogate_minimum(free: list[FreeParam], history: list[dict],
                      within: tuple[float, float] | None = None) -> list[float] | None:
    """Minimum of a least-squares quadratic in unit coordinates through the evaluations
    nearest the best (6 for one parameter, 2 per coefficient for more), only those inside
    `within` (one parameter's searched bracket) if given; None when it is not convex or has
    too few points."""
    d = len(free)
    n_coef = (d + 1) * (d + 2) // 2
    pts = [([fp.to_unit(h["values"][fp.label]) for fp in free], h["chi2"]) for h in history
           if math.isfinite(h["chi2"]) and h["chi2"] < 1e5]
    if within is not None:
        # the coarse grid's points beyond the bracket span decades: chi^2 there is no
        # parabola (measured: a minimum at c = 2.5 where the bracket's points say 4-5)
        pts = [p for p in pts if within[0] - 1e-12 <= p[0][0] <= within[1] + 1e-12]
    if len(pts) < n_coef + 1:
        return None
    best_u = np.array(min(pts, key=lambda p: p[1])[0])
    pts.sort(key=lambda p: float(np.sum((np.array(p[0]) - best_u) ** 2)))
    # only the neighbourhood: chi^2 over the whole range (decades, in log coordinates) is not
    # a parabola, and far points drag the minimum away (measured: 4.3 against a true 5.0)
    pts = pts[:max(n_coef + 3, 2 * n_coef)]
    U = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])

    def features(u):
        u = np.atleast_2d(u)
        cols = [np.ones(len(u))] + [u[:, i] for i in range(d)]
        cols += [u[:, i] * u[:, j] for i in range(d) for j in range(i, d)]
        return np.column_stack(cols)

    coef, *_ = np.linalg.lstsq(features(U), y, rcond=None)
    b = coef[1:1 + d]
    H = np.zeros((d, d))
    k = 1 + d
    for i in range(d):
        for j in range(i, d):
            H[i, j] += coef[k] if i == j else coef[k] / 2
            H[j, i] = H[i, j] if i != j else H[i, j]
            k += 1
    H2 = 2 * H
    if np.any(np.linalg.eigvalsh(H2) <= 0):
        return None
    u_min = np.linalg.solve(H2, -b)
    lo, hi = U.min(axis=0), U.max(axis=0)     # trust the surface only where it was sampled
    return [float(x) for x in np.clip(u_min, lo, hi)]
