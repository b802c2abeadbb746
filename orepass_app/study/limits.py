"""Detection limits: how large an effect these data could have missed.

"Nothing is missing" says only that the model agrees within the noise; an effect too weak to
move the score out of its band would have gone unnoticed. For each candidate parameter, going
out from `off` over the same grid the search uses, the first value at which the model would
no longer agree (its score above the band, or a measured line failing) bounds what the data
exclude: the value where the score crosses the band's top, or the first line's |z| crosses
its failing level, is interpolated between the last agreeing grid point and that one (in the
search's coordinate: log for a parameter that acts over decades). No grid point noticed: the effect is not excluded even at its physical bound.

After an "explained" verdict the other candidates are scanned with the explanation in place
(the question is then "what else could hide beside it"), which costs a grid per candidate.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from .compare import Comparison
from ..effects import EffectSpec, get_effect


def limit_grid(name: str, grid: Callable) -> list[tuple[str, float]]:
    """The (parameter, value) points a candidate's scan needs: per parameter, its search
    grid with the other parameters off (so a diagnosis's first round is the same points)."""
    cls = get_effect(name)
    return [(key, x) for key, p in cls.params.items() for x in grid(p)]


def scan_models(name: str, grid: Callable, with_effects: Sequence[EffectSpec] = ()
                ) -> list[tuple[tuple, None]]:
    """The models `limit_grid` asks for, as Evaluator.many takes them."""
    cls = get_effect(name)
    off = {k: p.off for k, p in cls.params.items()}
    return [((*with_effects, EffectSpec.of(name, {**off, key: x})), None)
            for key, x in limit_grid(name, grid)]


def _agrees(cmp: Comparison, band_hi: float) -> bool:
    return cmp.score is not None and cmp.score <= band_hi and all(r.agrees for r in cmp.rows)


def _crossing(x0: float, s0: float, x1: float, s1: float, level: float, log: bool) -> float:
    """Where the score, linear in the search coordinate between two points, reaches `level`."""
    if s1 == s0:
        return x0
    t = min(1.0, max(0.0, (level - s0) / (s1 - s0)))
    if log and x0 > 0 and x1 > 0:
        return math.exp(math.log(x0) + t * (math.log(x1) - math.log(x0)))
    return x0 + t * (x1 - x0)


def _side(points: list[tuple[float, Comparison]], off: float, base: Comparison,
          band_hi: float, bound: float, log: bool) -> dict:
    """One direction away from `off`: the largest value not excluded. Between the last
    agreeing point and the first noticed one, the first of the crossings: the score through
    the band's top, or a line's |z| through its failing level (Comparison.z_fail)."""
    prev_x, prev = off, base
    for x, cmp in points:
        if _agrees(cmp, band_hi):
            prev_x, prev = x, cmp
            continue
        found = []                                   # (value, why)
        if cmp.score is not None and prev.score is not None and cmp.score > band_hi:
            found.append((_crossing(prev_x, prev.score, x, cmp.score, band_hi, log),
                          "the score leaves the band"))
        for r0, r1 in zip(prev.rows, cmp.rows):
            if r0.agrees and not r1.agrees and r0.z is not None and r1.z is not None:
                found.append((_crossing(prev_x, abs(r0.z), x, abs(r1.z), cmp.z_fail, log),
                              f"line {r1.line} fails"))
        value, why = min(found) if found else (prev_x, "the model stops agreeing")
        return dict(value=value, at_bound=False, noticed_at=x, basis=why)
    return dict(value=bound, at_bound=True, noticed_at=None,
                basis="not excluded even at the physical bound")


def limits_of(name: str, grid: Callable, comparisons: Sequence[Comparison],
              base: Comparison, band_hi: float) -> dict[str, dict]:
    """Per parameter of candidate `name`, the limit on each side of `off` (`above`, and
    `below` for an inner `off`), from the comparisons of `scan_models` in order."""
    cls = get_effect(name)
    it = iter(comparisons)
    out: dict[str, dict] = {}
    for key, p in cls.params.items():
        xs = grid(p)
        cmps = [next(it) for _ in xs]
        up = sorted(((x, c) for x, c in zip(xs, cmps) if x > p.off), key=lambda t: t[0])
        down = sorted(((x, c) for x, c in zip(xs, cmps) if x < p.off), key=lambda t: -t[0])
        entry = dict(unit=p.unit, off=p.off)
        if p.off < p.hi:
            entry["above"] = _side(up, p.off, base, band_hi, p.hi, p.acts_over_decades)
        if p.off > p.lo:
            entry["below"] = _side(down, p.off, base, band_hi, p.lo, False)
        out[key] = entry
    return out


def limits_sentence(limits: dict[str, dict], beside: str | None = None) -> str:
    """"Would go unnoticed in these data: cohesion gamma up to about 0.05 N/m; ..." """
    parts = []
    for name, params in limits.items():
        for key, e in params.items():
            unit = f" {e['unit']}" if e["unit"] and e["unit"] != "-" else ""
            sides = []
            for side, word in (("below", "down to"), ("above", "up to")):
                if side in e:
                    s = e[side]
                    sides.append(f"{word} its bound {s['value']:.3g}{unit} (not excluded even "
                                 f"there)" if s["at_bound"] else
                                 f"{word} about {s['value']:.3g}{unit}")
            parts.append(f"{name} {key} {' and '.join(sides)}")
    if not parts:
        return ""
    where = f" beside {beside}" if beside else ""
    return f" Would go unnoticed{where} in these data: " + "; ".join(parts) + "."
