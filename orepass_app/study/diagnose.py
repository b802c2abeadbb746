"""Which physical effect is missing? Calibrate each candidate, rank them by evidence.

For every candidate effect its parameters are fitted within their physical bounds, all on the
same seeds (common random numbers). The default search ("surface") runs a coarse grid over the
bounds and the baseline on half the seeds, interpolates every measured value's response
through the three points around the best and takes the minimum of the chi-square that
response predicts at the full seeds (response_surface.py); that point is evaluated on all the
seeds, added, and the minimum of the surface through it evaluated too (`_Search._refined`).
Without that second point it named plate friction for a hidden cohesion on the confusion
benchmark and its fits lay 16-33% low (the interpolation over a factor-3 grid is biased,
benchmarks/surface_interpolation.py). When the two best lie within CLOSE_DBIC, both are
fitted again by the bracket search (`_close_call`): the verdict between them then compares
fits made the same way (without it a hidden cohesion came out "unexplained", a wall friction
at its bound 4.2 BIC ahead, where the bracket names cohesion 6.7 ahead). So are the best and
the best explanation behind it when the best is no explanation for want of fit (a line it
leaves failing, a score above the band; not a bound): a hidden plate friction fitted 26% low
had left the wide pass's upper probe empty, and grain shape 10.8 BIC behind was named. The
bracket search ("bracket", the default before) refines the best grid point's bracket by
golden-section steps on chi-square itself, all on all the seeds: about 1,100 runs for a
default diagnosis of the quick study (825 with three seeds), against about 505 for the
surface search when the call is clear, and 385 with its screening (below).
Candidates are ranked by the
Bayesian information criterion, BIC = chi^2 + k ln N (k fitted parameters, N measured values;
Schwarz 1978), which penalises every added parameter; a BIC difference under 2 is "not worth
more than a bare mention" (Kass & Raftery 1995), so two candidates that close cannot be told
apart on this study and the verdict says so.

Verdicts: "nothing_missing" (the model without effects agrees within the noise),
"explained" (a candidate beats the baseline's BIC by at least 2, brings the score into the
band an agreeing model reaches, fixes every failing line and sits inside its physical bounds:
a fit at a bound is flagged, never an explanation), "unexplained" (no candidate does:
something outside the library is missing). A candidate that is a value rather than physics
(wall_friction) is reported as "nothing is missing, a value is off"; one that is a solver
artefact (local_damping, offered only when asked for) as "matched only numerically".

Screening (`screen`, more than SCREEN_KEEP candidates; on by default with the surface search,
off with the bracket): first a look at every candidate's coarse grid on half the seeds
(Evaluator.screening; at least 2 seeds per case), then the full search only for the
front-runners: the SCREEN_KEEP best by the screening's BIC (the surface search's: the best, and
its runner-up only when no fit explains the data, `needed_runner_up`) and every candidate
within the search's margin of the best. The surface search judges each candidate by the minimum
its grid's response surface predicts for the full seeds, on the grids it runs anyway, so its
screening costs no run and saves each dropped candidate's two points on all the seeds; its
margin is SURFACE_SCREEN_DBIC (30). Why 30: over 49 diagnoses that fitted a hidden effect (29
of the detection benchmark, benchmarks/diagnose_power.py --part surface_grids, and 10 of the
confusion benchmark over three replicates twice, with plate friction as joints, among them the
README walkthrough's data then, 10.7 behind, and as a force) the hidden effect's predicted
place was at most 18.7 BIC behind the best (a hidden cohesion at 2% noise, which the full fits
put 4.2 behind: the surface's minimum from half the seeds missed by 14.5; 19.0 since, in five
more replicates of plate friction, benchmarks/screening_stages.py); at the old margin of 10
that cohesion was dropped. At 30 the worst case keeps 11 BIC to spare, and on the detection
entries it still drops 3.8 of 6 candidates on average (benchmarks/diagnose_power.py --report).
A safety net on top (`reinstated`): when the kept candidates' fits show the predictions were
off (a fit far worse than its prediction flattered the front-runners), a dropped candidate
whose prediction, moved by the most pessimistic of those errors (or by none, if none was
pessimistic), lies within SCREEN_DBIC of the best BIC fitted is fitted after all. The bracket
search's screening judges by the best grid point, which dropped the hidden effect in 2 of 17
(3rd, up to 32 BIC behind: the grid points straddle the value); its margin stays SCREEN_DBIC
and it is asked for only. The screened runs are the first seeds of the full ones; the dropped
candidates and their screening BIC are in the result ("screening") and the verdict's text.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from .compare import Comparison, chi2_band
from .objective import bic, chi2_total
from .response_surface import surface_fit
from ..effects import EffectSpec, get_effect

GRID_POINTS = 5          # coarse grid per parameter (geometric from the bound when off = lo)
REFINE_STEPS = 3         # golden-section steps between the best grid point's neighbours
BIC_INDISTINCT = 2.0     # Kass & Raftery: a difference below 2 is not worth a mention
BIC_MARGIN = 2.0         # ... so an explanation must beat the baseline by at least that
BOUND_TOLERANCE = 0.02   # a fit within 2% of the range from a bound sits at the bound
GOLDEN = (math.sqrt(5) - 1) / 2
SCREEN_KEEP = 2          # front-runners always fitted in full after screening
SCREEN_DBIC = 10.0       # ... and every candidate this close to the screening's best
SURFACE_SCREEN_DBIC = 30.0   # ... that close by the surface's prediction (module doc)
CLOSE_DBIC = 10.0        # surface search: two best this close are fitted again by the bracket
SEARCHES = ("surface", "bracket")   # the default first (module doc)



@dataclass
class Candidate:
    effect: str
    kind: str                           # physics | parameter | numerical
    params: dict[str, float]
    uncertainty: dict[str, float]
    score: float                        # chi-square per measured value at the fit
    chi2: float
    bic: float
    evidence: float                     # -BIC / 2: a log-evidence; higher is better
    fixes: list[int]                    # lines of the measurement file failing before, not now
    leaves: list[int]                   # lines still failing
    breaks: list[int]                   # lines agreeing before, failing now
    path: list[dict] = field(default_factory=list)   # every evaluation: params, score
    at_bound: list[str] = field(default_factory=list)  # parameters fitted at a bound
    # the surface search's own prediction for the fit (its chi-square at the full seeds, the
    # interval searched), to set against the evaluation's chi2: how far the grid alone sees
    surface: dict | None = None

    def to_json_dict(self) -> dict:
        return asdict(self)


def search_grid(p, n: int) -> list[float]:
    """Geometric from the bound away from `off` when the parameter acts over decades
    (Param.acts_over_decades), linear on both sides of an inner `off`. `off` itself is left
    out when it is a bound: the baseline has measured it already."""
    lo, hi, off = p.lo, p.hi, p.off
    if p.acts_over_decades:
        return [hi / 3 ** (n - 1 - i) for i in range(n)]
    if off <= lo:
        return [lo + (hi - lo) * (i + 1) / n for i in range(n)]
    if off >= hi:
        return [lo + (hi - lo) * i / n for i in range(n)]
    left = list(np.linspace(lo, off, n // 2 + 1)[:-1])
    right = list(np.linspace(off, hi, n - n // 2 + 1)[1:])
    return [float(x) for x in left + right]


def _uncertainty(us: list[float], chis: list[float], u_best: float, log: bool) -> float:
    """One sigma from the curvature of chi^2 (delta chi^2 = 1): a least-squares parabola
    through every evaluation in the bracket (the objective is noisy, DEM being chaotic, so
    three points would fit the noise), in the search coordinate (log for a geometric grid);
    nan where chi^2 is flat or not convex there."""
    if len(set(us)) < 3:
        return math.nan
    a, b, _ = np.polyfit(us, chis, 2)
    if a <= 0:
        return math.nan
    sigma_u = 1 / math.sqrt(a)
    return float(math.exp(u_best) * sigma_u) if log else float(sigma_u)


def fit_effect(name: str, evaluate: Callable, start: dict[str, float] | None = None,
               progress: Callable[[str], None] | None = None) -> tuple[dict, dict, list]:
    """Bracketing search per parameter (coordinate-wise for several); returns (params,
    uncertainty, path). One candidate alone; `fit_effects` runs several as one batch."""
    return fit_effects([name], _as_batch(evaluate), progress=progress,
                       starts={name: start or {}})[name]


def _as_batch(evaluate: Callable) -> Callable:
    """`evaluate.many` (the Evaluator: one batch of runs), or one call per model for a plain
    evaluate function."""
    return getattr(evaluate, "many", None) or \
        (lambda models: [evaluate(effects) for effects, _ in models])


def planned_evaluations(name: str, search: str = SEARCHES[0]) -> int:
    """At most this many evaluations fit candidate `name` (grid and refinement per parameter;
    fewer where a refinement point repeats one already computed), not counting the final one
    at the fit (which the bracket search has usually made already)."""
    per_param = GRID_POINTS + 2 if search == "surface" else GRID_POINTS + 2 * REFINE_STEPS
    return len(get_effect(name).params) * per_param


@dataclass
class SurfaceSearch:
    """What the surface search needs besides a candidate's grid: the baseline's comparison
    (the effect at its off values, one more point of its response) and the seeds per case the
    fit will be evaluated on."""
    baseline: Comparison | None
    full_seeds: dict[str, int]
    fits: dict = field(default_factory=dict)     # candidate -> {param: SurfaceFit}, as made
    grid_fits: dict = field(default_factory=dict)   # the same from the grid alone (the first)
    # evaluates on all the seeds: the surface's minimum, then the minimum of the surface
    # through it (one refinement); None: the grid's surface alone
    full_many: Callable | None = None


def fit_effects(names: list[str], evaluate_many: Callable,
                progress: Callable[[str], None] | None = None,
                starts: dict[str, dict] | None = None,
                searching: dict | None = None,
                surface: SurfaceSearch | None = None) -> dict[str, tuple[dict, dict, list]]:
    """Every candidate's search in lockstep: the points all of them need next are evaluated
    as one batch (`Evaluator.many`), so the pool (or a Dask cluster) always holds the whole
    round, not one point's runs. Each search asks for the same points in the same order as
    it would alone, so the fits are those of one candidate at a time. `searching`, if given,
    holds each unfinished candidate's path so far (what an interrupt keeps). `surface`: fit
    each candidate by the surface search (its grid through `evaluate_many`, its two further
    points through `surface.full_many`) instead of refining the grid's bracket."""
    searches = {n: _Search(n, (starts or {}).get(n), surface) for n in names}
    asked = {n: s.steps.send(None) for n, s in searches.items()}     # the first grids
    fitted: dict[str, tuple[dict, dict, list]] = {}
    while asked:
        order = [(n, values) for n, points in asked.items() for values in points]
        models = [((EffectSpec.of(n, values),), None) for n, values in order]
        full = [searches[n].on_full for n, _ in order]
        cmps = [None] * len(order)
        for flag, many in ((False, evaluate_many), (True, surface and surface.full_many)):
            at = [i for i, f in enumerate(full) if f == flag]
            if at:
                for i, cmp in zip(at, many([models[i] for i in at])):
                    cmps[i] = cmp
        answers: dict[str, list] = {n: [] for n in asked}
        for (n, _), cmp in zip(order, cmps):
            answers[n].append(cmp)
        for n in list(asked):
            try:
                asked[n] = searches[n].steps.send(answers[n])
            except StopIteration as done:
                fitted[n] = done.value
                del asked[n]
            if searching is not None:
                searching.pop(n, None)
                if n in asked:
                    searching[n] = list(searches[n].path)
        if progress:                # after `searching` holds them: what a line shows is kept
            for (n, values), cmp in zip(order, cmps):
                progress(f"{n} {', '.join(f'{k}={v:.4g}' for k, v in values.items())}: "
                         f"score {_score(cmp)}")
    return fitted


class _Search:
    """One candidate's bracketing search. `steps` is a generator: it yields the list of
    parameter sets it needs next, is sent their comparisons, and returns (params,
    uncertainty, path). Per parameter (coordinate-wise for several): a coarse grid over the
    bounds, then golden-section refinement between the best grid point's neighbours,
    reusing every value already computed; or, with `surface`, the response surface's minimum
    and the minimum of the surface through it (`_refined`)."""

    def __init__(self, name: str, start: dict[str, float] | None,
                 surface: SurfaceSearch | None = None):
        self.name = name
        self.path: list[dict] = []
        self.surface = surface
        self.on_full = False          # the points asked next go to surface.full_many
        self.steps = self._steps(start or {})

    def _chi(self, values: dict, cmp: Comparison) -> float:
        self.path.append(dict(params=dict(values), score=cmp.score, chi2=chi2_total(cmp),
                              seeds=min((getattr(cmp, "seeds", None) or {0: None}).values())))
        return chi2_total(cmp)

    def _surface(self, key: str, params: dict, xs: list[float], cmps: list) -> tuple:
        """The surface search's (value, sigma) for parameter `key` from its grid `xs`; the
        baseline is one more point where every other parameter is at its off value."""
        cls = get_effect(self.name)
        p = cls.params[key]
        points = list(zip(xs, cmps))
        others_off = all(params[k] == q.off for k, q in cls.params.items() if k != key)
        if self.surface.baseline is not None and others_off and p.off not in xs:
            points.append((p.off, self.surface.baseline))
        points.sort(key=lambda t: t[0])
        fit = surface_fit([x for x, _ in points], [c for _, c in points],
                          self.surface.full_seeds, p.acts_over_decades)
        self.surface.fits.setdefault(self.name, {})[key] = fit
        self.surface.grid_fits.setdefault(self.name, {}).setdefault(key, fit)
        return fit.value, fit.sigma

    def _refined(self, key: str, params: dict, xs: list[float], cmps: list):
        """The surface's minimum evaluated on all the seeds, that point added to the grid and
        the minimum of the surface through it evaluated too (the interpolation then spans
        less than a grid step); the better evaluated of the two (or of any point evaluated
        on the same seeds), and the second's sigma."""
        v1, s1 = self._surface(key, params, xs, cmps)
        if self.surface.full_many is None:
            return v1, s1
        # where the grid itself ran on all the seeds (a study too small for a half-seed
        # view), its points compete with the two as evaluated: the same seeds, the same noise
        full_grid = all(dict(getattr(c, "seeds", None) or {}) == self.surface.full_seeds
                        for c in cmps)
        tried = [(chi2_total(c), x) for x, c in zip(xs, cmps)] if full_grid else []
        self.on_full = True
        (first,) = yield [{**params, key: v1}]
        tried.append((self._chi({**params, key: v1}, first), v1))
        nodes = [(x, c) for x, c in zip(xs, cmps) if x != v1] + [(v1, first)]
        v2, s2 = self._surface(key, params, [x for x, _ in nodes], [c for _, c in nodes])
        p = get_effect(self.name).params[key]
        if abs(v2 - v1) > 1e-9 * (p.hi - p.lo):
            (second,) = yield [{**params, key: v2}]
            tried.append((self._chi({**params, key: v2}, second), v2))
        self.on_full = False
        return min(tried)[1], s2

    def _steps(self, start: dict[str, float]):
        cls = get_effect(self.name)
        params = {k: p.off for k, p in cls.params.items()}
        params.update(start)
        sigma: dict[str, float] = {}
        for key, p in cls.params.items():
            xs = search_grid(p, GRID_POINTS)
            points = [{**params, key: x} for x in xs]
            cmps = yield points
            trial = {x: self._chi(v, c) for x, v, c in zip(xs, points, cmps)}
            if self.surface is not None:
                params[key], sigma[key] = yield from self._refined(key, params, xs, cmps)
                continue
            i = int(np.argmin([trial[x] for x in xs]))
            a = xs[i - 1] if i > 0 else (p.off if p.off < xs[0] else xs[0])
            b = xs[i + 1] if i + 1 < len(xs) else xs[i]
            log = p.acts_over_decades and a > 0
            f = (lambda u: math.exp(u)) if log else (lambda u: u)
            u_a, u_b = (math.log(a), math.log(b)) if log else (a, b)
            lo_u, hi_u = u_a, u_b
            c, d = u_b - GOLDEN * (u_b - u_a), u_a + GOLDEN * (u_b - u_a)
            for _ in range(REFINE_STEPS):
                need = [x for x in dict.fromkeys((f(c), f(d))) if x not in trial]
                if need:
                    points = [{**params, key: x} for x in need]
                    cmps = yield points
                    trial.update({x: self._chi(v, cm) for x, v, cm in zip(need, points, cmps)})
                if trial[f(c)] < trial[f(d)]:
                    u_b, d = d, c
                    c = u_b - GOLDEN * (u_b - u_a)
                else:
                    u_a, c = c, d
                    d = u_a + GOLDEN * (u_b - u_a)
            best = min(trial, key=trial.get)
            params[key] = float(best)
            g = (lambda x: math.log(x)) if log else (lambda x: x)
            near = [(g(x), v) for x, v in trial.items() if x > 0 or not log
                    if lo_u - 1e-12 <= g(x) <= hi_u + 1e-12]
            sigma[key] = _uncertainty([u for u, _ in near], [v for _, v in near], g(best),
                                      log)
        return params, sigma, self.path


def _lines(cmp: Comparison, agrees: bool) -> set[int]:
    return {r.line for r in cmp.rows if r.agrees == agrees}


LIMITS = ("auto", "all", "none")   # auto: after nothing_missing; all: after explained too


def diagnose(evaluate: Callable, candidates: list[str],
             progress: Callable[[str], None] | None = None,
             partial: dict | None = None, limits: str = "auto",
             screen: bool | None = None, new_cases: bool = False,
             search: str = SEARCHES[0]) -> dict:
    """The baseline, every candidate fitted and ranked, and the verdict (JSON-ready).

    `partial`, if given, is filled as the work goes (the baseline, each candidate's search
    path so far under "searching", then the fitted candidates), so an interrupted diagnosis
    can still show what it has. An `evaluate` with a `many` method (the Evaluator) gets each
    round of every candidate's search as one batch. `limits` (LIMITS): when to scan the
    candidates for the largest value these data could miss (limits.py). `screen`: a first
    look at every candidate before the full search of the front-runners (module doc; None:
    on with the surface search, whose screening runs nothing of its own, off with the
    bracket, whose screening by the best grid point can drop the true effect).
    `new_cases`: where the next measurement is ranked, also run the two best on the study's
    cases at other openings (new_cases.py). `search` (SEARCHES): how each candidate is fitted
    (module doc)."""
    if search not in SEARCHES:
        raise ValueError(f"search {search!r} is not one of {', '.join(SEARCHES)}")
    screen = screening_on(screen, search)
    partial = {} if partial is None else partial
    candidates = list(dict.fromkeys(candidates))        # a name given twice is one candidate
    base = evaluate(())
    n = len(base.rows)
    band = chi2_band(base.n_scored)
    base_failing = _lines(base, False)
    out = []
    agrees = base.score is not None and base.score <= band[1] and not base_failing
    baseline = dict(score=base.score, chi2=chi2_total(base), bic=bic(base, 0),
                    evidence=-bic(base, 0) / 2, values=n, band_99=list(band),
                    failing=sorted(base_failing), z_fail=base.z_fail,
                    worst_z=max((abs(r.z) for r in base.rows if r.z is not None), default=None))
    partial["baseline"] = baseline
    many = _remembered(_as_batch(evaluate))
    names = [] if agrees else candidates           # nothing to explain: no fitting needed
    screening = None
    ask, surface = _search_on(search, evaluate, many, base) if names else (many, None)
    if screen and len(names) > SCREEN_KEEP:
        names, screening = screen_candidates(names, evaluate, many, progress, surface,
                                             ask if surface is not None else None)
        partial["screening"] = screening
    fits = fit_effects(names, ask, progress=progress, surface=surface,
                       searching=partial.setdefault("searching", {}))
    # each fit evaluated by the full path (every model settled with its own effects), where
    # the search went by the released one (Evaluator.reuse_settle)
    full = getattr(evaluate, "full_path", lambda: evaluate)()
    confirm = many if full is evaluate else _remembered(_as_batch(full))
    finals = _evaluated(names, fits, confirm, base_failing, surface, partial, out)
    record = dict(dbic=CLOSE_DBIC, refitted=[], surface_fits=[])

    def explains(c: Candidate) -> bool:
        return _why_not(c, baseline, band) is None

    refitted = record["refitted"]
    # until neither asks for more: a screened-out candidate that the fits' own prediction
    # errors bring back near the best, and the two best fitted again by the bracket, until
    # both are (a refit can move a third up, or move the best fit and so what comes back)
    while True:
        back, why = _fit_after_all(screening, out, explains)
        if back:
            if progress:
                progress(f"screening: {' and '.join(back)} fitted after all ({why})")
            more = fit_effects(back, ask, progress=progress, surface=surface,
                               searching=partial["searching"])
            finals.update(_evaluated(back, more, confirm, base_failing, surface, partial,
                                     out))
            continue
        close = [] if surface is None else [n for n in _close_call(out, explains)
                                            if n not in refitted]
        if not close:
            break
        record["surface_fits"] += [dict(effect=c.effect, params=c.params, score=c.score,
                                        bic=c.bic) for c in out if c.effect in close]
        refitted += close
        partial["close_call"] = record
        if progress:
            progress(f"close call: {' and '.join(close)} fitted again by the bracket search")
        out[:] = [c for c in out if c.effect not in close]
        refits = fit_effects(close, many, progress=progress, searching=partial["searching"])
        finals.update(_evaluated(close, refits, confirm, base_failing, None, partial, out))
    out.sort(key=lambda c: c.bic)
    result = dict(baseline=baseline, candidates=[c.to_json_dict() for c in out],
                  verdict=verdict(baseline, out, band))
    if screening is not None:
        result["screening"] = screening
        result["verdict"]["text"] += screening_sentence(screening)
    if refitted:
        result["close_call"] = record
        result["verdict"]["text"] += (f" A close call: {' and '.join(refitted)} fitted by the "
                                      "bracket search.")
    _add_limits(result, limits, confirm, base, candidates, band[1], out, finals, progress)
    _add_next_measurement(result, evaluate, out, new_cases)
    return result


def screening_on(screen: bool | None, search: str) -> bool:
    """Whether a diagnosis with `search` screens: as asked, or by default with the surface
    search only (module doc)."""
    return search == "surface" if screen is None else screen


def screen_margin(by_surface: bool) -> float:
    """The BIC margin within which a screened candidate is fitted in full (module doc)."""
    return SURFACE_SCREEN_DBIC if by_surface else SCREEN_DBIC


def front_runners(order: list[str], dbic: dict[str, float], margin: float,
                  keep: int = SCREEN_KEEP) -> list[str]:
    """The candidates a screening keeps: the `keep` first of `order` (best first) and every
    one whose BIC lies within `margin` of the best (`dbic`: its distance)."""
    return [n for i, n in enumerate(order) if i < keep or dbic[n] < margin]


def screen_keep(by_surface: bool) -> int:
    """How many of the screening's best are fitted whatever their distance: SCREEN_KEEP for
    the grid's screening; one for the surface's, whose runner-up is fitted only when no fit
    explains the data (`needed_runner_up`)."""
    return 1 if by_surface else SCREEN_KEEP


def needed_runner_up(record: dict, fitted: list[Candidate],
                     explains: Callable[[Candidate], bool]) -> list[str]:
    """The best screened-out candidate, to fit after all (marked so in `record`), when no
    candidate fitted explains the data and fewer than SCREEN_KEEP are fitted: the surface
    screening's runner-up, beyond its margin, is fitted only where the verdict can hang on
    it. Where the best explains, a runner-up more than SURFACE_SCREEN_DBIC behind on the
    surface could displace it only through a prediction off by that much, which the fit of
    the best shows (`reinstated`). Measured: fitting it always cost 40 of the 410 runs of the
    README's diagnosis (grain shape, 46 BIC behind, at 2.3 times a plain run's cost)."""
    if record.get("by") != "surface" or len(fitted) >= SCREEN_KEEP \
            or any(explains(c) for c in fitted):
        return []
    done = {c.effect for c in fitted}
    nxt = next((c for c in record["candidates"] if not c["kept"] and c["effect"] not in done),
               None)
    if nxt is None:
        return []
    nxt["kept"] = nxt["runner_up"] = True
    return [nxt["effect"]]


def _fit_after_all(screening: dict | None, fitted: list[Candidate],
                   explains: Callable[[Candidate], bool]) -> tuple[list[str], str]:
    """The screened-out candidates to fit now, and why: those the fits' prediction errors
    bring back (`reinstated`), else the runner-up when no fit explains (`needed_runner_up`)."""
    if screening is None:
        return [], ""
    if back := reinstated(screening, fitted):
        return back, (f"within {SCREEN_DBIC:g} BIC of the best fit, given the predictions' "
                      "errors")
    if runner := needed_runner_up(screening, fitted, explains):
        return runner, "the screening's runner-up: no candidate fitted explains the data"
    return [], ""


def _evaluated(names: list[str], fits: dict, confirm: Callable, base_failing: set,
               surface: SurfaceSearch | None, partial: dict,
               out: list[Candidate]) -> dict[str, Comparison]:
    """Each fit's evaluation on all the seeds, appended to `out` (and to `partial`) as a
    Candidate; the comparisons by name. Until they come back `partial["searching"]` keeps the
    searches, so an interrupt there loses nothing."""
    partial.setdefault("searching", {}).update({n: list(fits[n][2]) for n in names})
    finals = confirm([((EffectSpec.of(n, fits[n][0]),), None) for n in names])
    for name, cmp in zip(names, finals):
        params, sigma, path = fits[name]
        failing = _lines(cmp, False)
        b = bic(cmp, len(params))
        out.append(Candidate(effect=name, kind=get_effect(name).kind(),
                             params=params, uncertainty=sigma, score=cmp.score,
                             chi2=chi2_total(cmp), bic=b, evidence=-b / 2,
                             fixes=sorted(base_failing - failing),
                             leaves=sorted(base_failing & failing),
                             breaks=sorted(failing - base_failing), path=path,
                             at_bound=bounds_reached(name, params),
                             surface=_surface_record(surface, name)))
        # a refit replaces its surface fit here only now: an interrupt before keeps that one
        partial["candidates"] = [c for c in partial.get("candidates", [])
                                 if c["effect"] != name] + [out[-1].to_json_dict()]
        partial["searching"].pop(name, None)
    return dict(zip(names, finals))


def _close_call(fitted: list[Candidate],
                explains: Callable[[Candidate], bool] | None = None) -> list[str]:
    """The candidates to fit again by the bracket search on all the seeds, so that the
    verdict between them is decided by fits made the same way:
    - the two best by BIC when they lie within CLOSE_DBIC (under Kass & Raftery's "very
      strong"). The surface search's own candidates differ in how many evaluations each had
      and on which seeds its grid ran, and the best of more noisy evaluations is the luckier
      one: on the confusion benchmark its wall-friction fit at the bound scored 0.615 where
      the bracket's scored 0.701, and the verdict turned from cohesion to "unexplained";
    - the best by BIC and the best that `explains` the data, when the best is inside its
      bounds and yet no explanation (a line it leaves failing, a score above the band): the
      verdict then hinges on how well the best was fitted. On the confusion benchmark a
      hidden plate friction (0.01) was fitted by the surface at 0.0074, 10.8 BIC ahead of
      grain shape but with the wide pass's upper probe emptied, and grain shape was named;
      the bracket's fit of the same data (0.0111) fixes every line.
    diagnose asks again after a refit, which can move a third candidate up (a chain past the
    two is rare and not in diagnose_study's planned count)."""
    ranked = sorted(fitted, key=lambda c: c.bic)
    if len(ranked) < 2:
        return []
    if ranked[1].bic - ranked[0].bic < CLOSE_DBIC:
        return [ranked[0].effect, ranked[1].effect]
    top = ranked[0]
    if explains is None or top.at_bound or explains(top):
        return []
    runner = next((c for c in ranked[1:] if explains(c)), None)
    return [] if runner is None else [top.effect, runner.effect]


def _surface_record(surface: SurfaceSearch | None, name: str) -> dict | None:
    """A candidate's surface fit as JSON: per parameter the interval searched, and the
    chi-square the surface predicted at the fit (the last parameter's: the whole fit's); and
    what the grid alone predicted, before any point on all the seeds (what a screening on
    the surface would judge by)."""
    fits = None if surface is None else surface.fits.get(name)
    if not fits:
        return None
    last = list(fits.values())[-1]
    grid = list(surface.grid_fits[name].values())[-1]
    return dict(predicted_chi2=last.chi2, grid_chi2=grid.chi2, grid_value=grid.value,
                interval={k: list(f.interval) for k, f in fits.items()})


def _search_on(search: str, evaluate, many: Callable, base: Comparison) -> tuple:
    """(evaluate_many, surface) for fit_effects: the surface search's grids, and the baseline
    as one more point of them, on half the seeds where the evaluator offers that
    (`screening(reused=False)`; the same seeds at every point, so the points differ by their
    physics, not their luck); the bracket search on all of them."""
    if search != "surface":
        return many, None
    cheap = getattr(evaluate, "screening", lambda **_: None)(reused=False)
    if cheap is None:
        return many, SurfaceSearch(base, dict(base.seeds), full_many=many)
    ask = _remembered(_as_batch(cheap))
    return ask, SurfaceSearch(ask([((), None)])[0], dict(base.seeds), full_many=many)


def _remembered(many: Callable) -> Callable:
    """`many` with every model's comparison kept, so a model asked for again (a screened grid
    point the full search asks for on the same seeds, a fit's final point) costs nothing
    even with a plain evaluate function."""
    from .evaluate import model_key

    seen: dict = {}

    def ask(models):
        new = {model_key(*m): m for m in models if model_key(*m) not in seen}
        if new:
            seen.update(zip(new, many(list(new.values()))))
        return [seen[model_key(*m)] for m in models]

    return ask


def grid_models(names: list[str]) -> tuple[list, list[str]]:
    """Every candidate's coarse grid (the first points its search asks for) as models for
    `Evaluator.many`, and the candidate each belongs to."""
    models, owner = [], []
    for n in names:
        cls = get_effect(n)
        off = {k: p.off for k, p in cls.params.items()}
        for key, p in cls.params.items():
            for x in search_grid(p, GRID_POINTS):
                models.append(((EffectSpec.of(n, {**off, key: x}),), None))
                owner.append(n)
    return models, owner


def grid_best(models: list, owner: list[str], cmps: list[Comparison]
              ) -> dict[str, tuple[float, dict, float | None]]:
    """Per candidate, its best grid point by BIC: (BIC, the point's values, its score)."""
    best: dict[str, tuple] = {}
    for n, (effects, _), cmp in zip(owner, models, cmps):
        b = bic(cmp, len(get_effect(n).params))
        if n not in best or b < best[n][0]:
            best[n] = (b, dict(effects[0].values), cmp.score)
    return best


def surface_grid_best(models: list, owner: list[str], cmps: list[Comparison],
                      baseline: Comparison | None, full_seeds: dict[str, int]
                      ) -> dict[str, tuple[float, dict, float | None]]:
    """Per candidate, the best its grid's response surface predicts for the full seeds (the
    surface search's first look, response_surface.py): (BIC, the values there, the predicted
    score). The baseline is one more point of each parameter's grid, at its off value."""
    by: dict[tuple, list] = {}
    for n, (effects, _), cmp in zip(owner, models, cmps):
        cls = get_effect(n)
        values = dict(effects[0].values)
        key = next((k for k, q in cls.params.items() if values[k] != q.off),
                   next(iter(cls.params)))
        by.setdefault((n, key), []).append((values[key], values, cmp))
    best: dict[str, tuple] = {}
    for (n, key), points in by.items():
        p = get_effect(n).params[key]
        off = {k: q.off for k, q in get_effect(n).params.items()}
        if baseline is not None and all(x != p.off for x, _, _ in points):
            points = points + [(p.off, off, baseline)]
        points.sort(key=lambda t: t[0])
        fit = surface_fit([x for x, _, _ in points], [c for _, _, c in points], full_seeds,
                          p.acts_over_decades)
        k = len(get_effect(n).params)
        rows = len(points[0][2].rows)
        b = fit.chi2 + k * math.log(max(1, rows))
        if n not in best or b < best[n][0]:
            best[n] = (b, {**points[0][1], **off, key: fit.value}, fit.chi2 / max(1, rows))
    return best


def screen_candidates(names: list[str], evaluate, many: Callable,
                      progress: Callable[[str], None] | None = None,
                      surface: "SurfaceSearch | None" = None,
                      cheap_many: Callable | None = None) -> tuple[list, dict]:
    """The front-runners (module doc) and the screening's record: each candidate's best grid
    point, its score and BIC at the screening's seeds, kept or not. On half the seeds where
    the evaluator offers it (`screening()`), else on all of them (then the full search's grid
    is already known). With `surface` (the surface search's: its baseline on the half seeds
    and the full seeds' counts) each candidate is judged by the minimum its grid's response
    surface predicts instead of its best grid point, on the grid runs the surface search
    makes anyway (`cheap_many`, its half-seed view)."""
    cheap = None
    if cheap_many is not None:
        ask = cheap_many
    else:
        cheap = getattr(evaluate, "screening", lambda: None)()
        ask = many if cheap is None else _remembered(_as_batch(cheap))
    models, owner = grid_models(names)
    cmps = ask(models)
    seeds = None if cheap is None else cheap.seeds
    if cheap_many is not None and surface is not None and surface.baseline is not None:
        seeds = min(surface.baseline.seeds.values())
    if progress:
        at = "" if seeds is None else f" at {seeds} seeds"
        for n, (effects, _), cmp in zip(owner, models, cmps):
            values = ", ".join(f"{k}={v:.4g}" for k, v in effects[0].values.items())
            progress(f"screening{at}: {n} {values}: score {_score(cmp)}")
    best = grid_best(models, owner, cmps) if surface is None else \
        surface_grid_best(models, owner, cmps, surface.baseline, surface.full_seeds)
    order = sorted(names, key=lambda n: best[n][0])
    top = best[order[0]][0]
    margin, keep = screen_margin(surface is not None), screen_keep(surface is not None)
    kept = front_runners(order, {n: best[n][0] - top for n in order}, margin, keep)
    record = dict(seeds=seeds, keep=keep, dbic=margin,
                  by="grid" if surface is None else "surface",
                  candidates=[dict(effect=n, params=best[n][1], score=best[n][2],
                                   bic=best[n][0], dbic=best[n][0] - top, kept=n in kept)
                              for n in order])
    return [n for n in names if n in kept], record


def reinstated(record: dict, fitted: list[Candidate]) -> list[str]:
    """The screened-out candidates to fit after all, marked so in `record` (a surface
    screening's only). The fits of the kept ones show how far the predictions were off: each
    one's BIC against the BIC its grid's surface predicted. A dropped candidate comes back
    when its prediction, moved by the most pessimistic of those errors, lies within
    SCREEN_DBIC of the best BIC fitted, not of the best predicted: in the walkthrough the
    surface put rolling resistance first and the hidden plate friction 10.7 behind, and the
    full fits put plate friction 95 ahead (rolling resistance's prediction was 72 too low).
    The error of a dropped candidate is not known, so it is taken as the most pessimistic
    seen, and never as worse than none: predictions too pessimistic alike bring none back,
    while predictions that flattered every front-runner alike can bring back what lies within
    10 BIC of their fits. The net errs on the side of fitting more (it first acted in the
    README walkthrough, where both front-runners' fits came out worse than predicted)."""
    if record.get("by") != "surface":
        return []
    predicted = {c["effect"]: c["bic"] for c in record["candidates"]}
    errors = {c.effect: c.bic - predicted[c.effect] for c in fitted if c.effect in predicted}
    if not errors:
        return []
    record["prediction_errors"] = errors
    slack = min(0.0, *errors.values())
    best = min(c.bic for c in fitted)
    back = [c for c in record["candidates"]
            if not c["kept"] and c["bic"] + slack < best + SCREEN_DBIC]
    for c in back:
        c["kept"] = c["reinstated"] = True
    return [c["effect"] for c in back]


def screening_sentence(record: dict) -> str:
    """What the verdict says of the candidates the screening dropped ("" if none)."""
    dropped = [c for c in record["candidates"] if not c["kept"]]
    back = [c["effect"] for c in record["candidates"] if c.get("reinstated")]
    runner = [c["effect"] for c in record["candidates"] if c.get("runner_up")]
    seeds = "all the seeds" if record["seeds"] is None else f"{record['seeds']} seeds"
    grid = "coarse grid's response surface" if record.get("by") == "surface" else "coarse grid"
    text = "" if not dropped else (
        f" Screened out on their {grid} at {seeds} (BIC at least "
        f"{record['dbic']:g} behind the best there): "
        + ", ".join(f"{c['effect']} (+{c['dbic']:.1f})" for c in dropped) + ".")
    if back:
        text += (f" Screened out at first but fitted after all, the predictions' errors "
                 f"bringing them near the best fit: {', '.join(back)}.")
    if runner:
        text += (f" Fitted after all as the screening's runner-up, no fit explaining the "
                 f"data: {', '.join(runner)}.")
    return text


def _add_next_measurement(result: dict, evaluate, ranked: list[Candidate],
                          new_cases: bool = False) -> None:
    """result["next_measurement"] and a sentence, when the two best candidates are close
    (dBIC under next_measurement.CLOSE_DBIC) or nothing explains the data: the quantities
    that would separate them best, from the runs at each one's fit (next_measurement.py);
    with `new_cases`, also those of new cases at other openings (new_cases.py, new runs).
    Needs an evaluator that can hand back runs (the Evaluator)."""
    from . import new_cases as nc
    from . import next_measurement as nm

    v = result["verdict"]
    if len(ranked) < 2 or not hasattr(evaluate, "ensembles"):
        return
    a, b = ranked[0], ranked[1]
    if v["status"] != "unexplained" and b.bic - a.bic >= nm.CLOSE_DBIC:
        return
    models = [(EffectSpec.of(c.effect, c.params),) for c in (a, b)]
    runs = [evaluate.ensembles(m) for m in models]
    found = nm.rank(evaluate.study, evaluate.measurements, (a.effect, b.effect), *runs)
    found["dbic"] = b.bic - a.bic
    result["next_measurement"] = found
    v["text"] += nm.sentence(found)
    proposed = nc.propose(evaluate, (a.effect, b.effect), models) if new_cases else None
    if proposed:
        found["new_cases"] = proposed
        v["text"] += nc.sentence(proposed, found)


def _add_limits(result: dict, when: str, many: Callable, base: Comparison,
                candidates: list[str], band_hi: float, fitted: list[Candidate],
                finals: dict[str, Comparison],
                progress: Callable[[str], None] | None = None) -> None:
    """result["limits"] and the verdict's sentence: after nothing_missing every candidate
    scanned from the baseline (its search grid: the runs a first search round would make);
    after explained (`when` "all") the others scanned beside the explanation."""
    from .limits import limits_of, limits_sentence, scan_models

    v = result["verdict"]
    grid = lambda p: search_grid(p, GRID_POINTS)    # noqa: E731 - the search's own grid
    if v["status"] == "nothing_missing" and when in ("auto", "all"):
        origin, beside, others = base, (), list(candidates)
    elif v["status"] == "explained" and when == "all":
        best = next(c for c in fitted if c.effect == v["effect"])
        origin = finals[best.effect]
        beside = (EffectSpec.of(best.effect, best.params),)
        others = [n for n in candidates if n != best.effect]
    else:
        return
    models = [scan_models(n, grid, beside) for n in others]
    flat = [m for ms in models for m in ms]
    cmps = many(flat)
    if progress:
        for (effects, _), cmp in zip(flat, cmps):
            e = effects[-1]
            values = ", ".join(f"{k}={x:.4g}" for k, x in e.values.items())
            progress(f"limits: {e.name} {values}: score {_score(cmp)}")
    found, i = {}, 0
    for n, ms in zip(others, models):
        found[n] = limits_of(n, grid, cmps[i:i + len(ms)], origin, band_hi)
        i += len(ms)
    result["limits"] = dict(beside=v["effect"] if beside else None, candidates=found)
    v["text"] += limits_sentence(found, v["effect"] if beside else None)


def bounds_reached(name: str, params: dict[str, float]) -> list[str]:
    """The parameters fitted at a physical bound (the one away from `off`, or either for an
    inner `off`), within BOUND_TOLERANCE of the range: the data ask for more than the bounds
    allow, so the effect at that value is not an explanation, only a direction."""
    cls = get_effect(name)
    out = []
    for key, value in params.items():
        p = cls.params[key]
        far = [b for b in (p.lo, p.hi) if b != p.off]
        if any(abs(value - b) <= BOUND_TOLERANCE * (p.hi - p.lo) for b in far):
            out.append(key)
    return out


def _why_not(c: Candidate, baseline: dict, band: tuple[float, float]) -> str | None:
    """Why candidate `c` does not explain the data (None if it does): each rule of verdict()."""
    gain = baseline["bic"] - c.bic
    if c.at_bound:
        return (f"it needs more than its physical bounds allow ({', '.join(c.at_bound)} at the "
                f"bound)")
    if gain < BIC_MARGIN:
        return (f"it improves the BIC by {gain:.1f}, under the {BIC_MARGIN:g} that earns a "
                f"parameter")
    if c.score is None or c.score > band[1]:
        return f"its score {_score(c)} stays above the band (at most {band[1]:.2f})"
    if c.leaves:
        level = baseline.get("z_fail")
        where = (f" (beyond |z| {level:.3g}, the level for {baseline['values']} values)"
                 if level and baseline.get("values") else "")
        return (f"line(s) {', '.join(map(str, c.leaves))} of the measurement file still "
                f"fail{where}")
    return None


def verdict(baseline: dict, ranked: list[Candidate], band: tuple[float, float]) -> dict:
    """"explained" needs all of: the best BIC by at least BIC_MARGIN below the baseline's
    (noise alone moves a fit by less: Kass & Raftery's "positive" evidence), a score inside
    the band, every failing line fixed, and no parameter at its physical bound. The first
    candidate in BIC order that meets them all is the explanation; one ranked above it that
    does not is named with its reason. But where one ranked above it sits at its physical
    bound and beats it by BIC_MARGIN or more, the data ask for that effect beyond its bounds
    (or for something else), and the best of the rest is no explanation: "unexplained",
    naming both (measured: cohesion hidden at 0.2-0.27 N/m, fitted at its bound 0.3 and
    22-35 BIC ahead, had left grain shape "explained")."""
    within = baseline["score"] is not None and baseline["score"] <= band[1] \
        and not baseline["failing"]
    if within:
        return dict(status="nothing_missing", effect=None, params={}, indistinguishable=[],
                    text="The model without added effects agrees with the measurements "
                         "within their noise: nothing is missing.")
    if not ranked:
        return dict(status="unexplained", effect=None, params={}, indistinguishable=[],
                    text="No candidate was tried: what is missing is outside the candidates "
                         "offered.")
    why = {c.effect: _why_not(c, baseline, band) for c in ranked}
    fit = [c for c in ranked if why[c.effect] is None]
    if not fit:
        top = ranked[0]
        return dict(status="unexplained", effect=None, params={}, closest=top.effect,
                    at_bound=top.at_bound, indistinguishable=[],
                    text=f"No candidate explains the measurements (best: {top.effect} with "
                         f"{_values(top)}, score {_score(top)}: {why[top.effect]}): "
                         f"something outside the library is missing.")
    best = fit[0]
    values = _values(best)
    capped = [c for c in ranked if c.at_bound and c.bic <= best.bic - BIC_MARGIN]
    if capped:
        top = capped[0]
        return dict(status="unexplained", effect=None, params={}, closest=top.effect,
                    at_bound=top.at_bound, within_bounds=best.effect, indistinguishable=[],
                    text=f"No candidate explains the measurements within its physical bounds: "
                         f"{top.effect} fits better ({_values(top)}, score {_score(top)}) "
                         f"but {why[top.effect].removeprefix('it ')}; the best inside its "
                         f"bounds, {best.effect} "
                         f"with {values} (score {_score(best)}), is {best.bic - top.bic:.1f} "
                         f"BIC behind it, too far to be the explanation. {top.effect} beyond "
                         f"its bounds, or something outside the library, is missing.")
    if best.kind == "parameter":
        text = (f"Nothing is missing, a value is off: {best.effect} with {values} "
                f"(score {baseline['score']:.2f} -> {best.score:.2f}).")
    elif best.kind == "numerical":
        text = (f"Matched only numerically: {best.effect} with {values} (score "
                f"{baseline['score']:.2f} -> {best.score:.2f}) is a solver artefact, not "
                f"physics; no physical candidate offered explains the measurements as well.")
    else:
        text = (f"Missing: {best.effect} with {values} (score {baseline['score']:.2f} -> "
                f"{best.score:.2f}).")
    above = [c for c in ranked if c.bic < best.bic]
    if above:
        text += " Ranked above it but not an explanation: " + "; ".join(
            f"{c.effect} ({why[c.effect]})" for c in above) + "."
    similar = [c.effect for c in fit[1:] if c.bic - best.bic < BIC_INDISTINCT]
    if similar:
        text += (f" {best.effect} and {', '.join(similar)} cannot be told apart on this "
                 f"study (BIC within {BIC_INDISTINCT:g}): measure what separates them.")
    return dict(status="explained", effect=best.effect, params=best.params,
                kind=best.kind, indistinguishable=similar, text=text)


def _values(c: Candidate) -> str:
    """`k = v +- sigma`; no sigma where it is unknown (nan, or null read back from JSON)."""
    def known(u) -> bool:
        return isinstance(u, (int, float)) and math.isfinite(u)

    return ", ".join(f"{k} = {v:.4g}" + (f" +- {c.uncertainty[k]:.2g}"
                                         if known(c.uncertainty.get(k)) else "")
                     for k, v in c.params.items())


def _score(c) -> str:
    """A candidate's or a comparison's score, "none" where nothing was scored."""
    return "none" if c.score is None else f"{c.score:.2f}"
