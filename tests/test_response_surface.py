"""The surface search's fit from a coarse grid (study/response_surface.py), on comparisons
whose truth is known: each measured value responds smoothly, and not quadratically, to the
parameter (a tanh in log mu_p over two decades, as a friction that starts to hold a flow back);
the grid is diagnose's own for plate friction plus the baseline at 0.

What is checked: without noise the minimum is the truth (interpolation error only); with the
grid's values drawn on two seeds (their spreads estimated from those two, as compare's are)
and the measurements with their own noise, the stated one sigma covers the truth as often as a one-sigma interval should (the test fails if the sigma is
too small, and if it is so large that the fits lie ten times closer than it says); a value a
grid point cannot give does not move the minimum; and the same grid gives the same sigma.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orepass_app.effects import get_effect
from orepass_app.study.compare import Comparison, Row, normal_equivalent_z
from orepass_app.study.diagnose import GRID_POINTS, search_grid
from orepass_app.study.response_surface import surface_fit

TRUE_MU = 0.012
VALUES = 12
FULL_SEEDS = 4
GRID_SEEDS = 2
COHESION_TWIN = 0.15   # the gamma at which the stand-in cohesion makes the data
ROLLING_TWIN = 0.3     # the mu_r at which the stand-in rolling resistance comes nearest
SPREAD = 0.03          # seed-to-seed sd of each value, relative (a quick pass's probes: 2-5%)
NOISE = 0.02           # the measurements' relative sigma, as synth --noise 0.02


def _grid() -> list[float]:
    return [0.0] + search_grid(get_effect("plate_friction").params["mu_p"], GRID_POINTS)


def _response(mu: float, i: int) -> float:
    """Value i at mu_p: a plateau, a fall around 0.005-0.03, another plateau (m/s)."""
    centre, depth = 0.008 + 0.001 * (i % 7), 0.25 + 0.02 * (i % 5)
    x = math.log((mu + 1e-4) / centre)
    return (0.4 + 0.01 * i) * (1 - depth * (1 + math.tanh(x)) / 2)


def _comparison(samples: list[list[float]], measured: list[float], seeds: int,
                missing: int | None = None) -> Comparison:
    """A comparison as compare makes it from each value's per-seed samples: their mean, and
    the spread estimated from them (one sample: spread 0, as a run with one valid seed)."""
    rows = []
    for i, (s, y) in enumerate(zip(samples, measured)):
        m = float(np.mean(s))
        spread = float(np.std(s, ddof=1)) if len(s) > 1 else 0.0
        se = spread / math.sqrt(len(s))
        sigma = NOISE * y
        model = None if i == missing else m
        z = None if model is None else normal_equivalent_z(m - y, sigma, None, se, len(s))
        rows.append(Row(case="c", quantity="flow_velocity", probe=i, time=None, measured=y,
                        sigma=sigma, n=None, model=model, model_spread=spread, model_se=se,
                        seeds_valid=len(s) if model is not None else 0, seeds=seeds,
                        residual=None if model is None else m - y, z=z,
                        agrees=z is not None and abs(z) < 3, phase="steady flow",
                        height=None, height_fraction=None, line=10 + i))
    zs = [r.z for r in rows if r.z is not None]
    return Comparison(study="s", measurements="m", rows=rows,
                      score=float(np.mean(np.square(zs))), n_scored=len(zs), band=(0.5, 1.6),
                      failures=[], seeds={"c": seeds})


def _samples(x: float, seeds: int, rng: np.random.Generator | None) -> list[list[float]]:
    """Each value's per-seed results at parameter x (without noise: all equal)."""
    return [[_response(x, i) * (1 + (0 if rng is None else rng.normal(0, SPREAD)))
             for _ in range(seeds)] for i in range(VALUES)]


def _fit(rng: np.random.Generator | None, missing_at: int | None = None, scale: float = 1.0,
         valid: dict[int, int] | None = None):
    """The fit from diagnose's grid plus the baseline; `valid`: grid point -> the seeds that
    gave a value there (the others' runs failed)."""
    xs = _grid()
    truth = [scale * _response(TRUE_MU, i) for i in range(VALUES)]
    measured = [y + (0 if rng is None else rng.normal(0, NOISE * y)) for y in truth]
    cmps = []
    for k, x in enumerate(xs):
        seeds = FULL_SEEDS if k == 0 else GRID_SEEDS
        samples = [s[:(valid or {}).get(k, seeds)] for s in _samples(x, seeds, rng)]
        cmps.append(_comparison(samples, measured, seeds, 3 if k == missing_at else None))
    return surface_fit(xs, cmps, {"c": FULL_SEEDS}, log_ok=True)


def test_without_noise_the_minimum_is_the_truth():
    fit = _fit(None)
    assert fit.interval[0] < TRUE_MU < fit.interval[1]
    assert fit.value == pytest.approx(TRUE_MU, rel=0.08)       # a quadratic through a tanh


def test_one_sigma_covers_the_truth_as_often_as_it_should():
    """The grid's spreads are estimated from its two seeds, as compare's are. Nominal: 68%
    within one sigma, 95% within two; 100 draws put a share within +-0.09 (2 sd) of it. The
    interpolation's bias and the chi-square's heavier tails allow a little more on the low
    side. Without pooling each point's variance with its neighbours' this came out at 58% and
    87% (300 draws), with it 62% and 90%."""
    rng = np.random.default_rng(7)
    fits = [_fit(rng) for _ in range(100)]
    assert all(math.isfinite(f.sigma) for f in fits)
    pulls = np.array([(f.value - TRUE_MU) / f.sigma for f in fits])
    assert 0.56 <= np.mean(np.abs(pulls) <= 1) <= 0.85, np.mean(np.abs(pulls) <= 1)
    assert np.mean(np.abs(pulls) <= 2) >= 0.86, np.mean(np.abs(pulls) <= 2)
    assert np.std(pulls) > 0.3          # a sigma ten times too large would pass the above
    assert np.median([abs(f.value / TRUE_MU - 1) for f in fits]) < 0.35


def test_a_point_with_one_valid_seed_does_not_claim_an_exact_mean():
    """One valid seed has no spread (0): alone it would make that point's mean exact and
    its z as large as any residual. Pooled with its neighbours' variance, the fit and sigma
    barely move from the all-valid grid's."""
    from orepass_app.study.response_surface import _Table

    rng = np.random.default_rng(5)
    xs = _grid()
    measured = [_response(TRUE_MU, i) for i in range(VALUES)]
    cmps = [_comparison([s[:1] if k == 3 else s for s in _samples(x, GRID_SEEDS, rng)],
                        measured, GRID_SEEDS) for k, x in enumerate(xs)]
    table = _Table(cmps, {"c": FULL_SEEDS})
    assert np.all(table.var[:, 3] > 0) and np.all(table.se2[:, 3] > 0)
    assert np.allclose(table.se2[:, 3], table.var[:, 3])        # its mean is of one seed


def test_a_flat_chi_square_still_gives_a_sigma_the_width_of_the_flat():
    """A value that hardly responds (the quick study and rolling resistance): no parabola is
    convex there; the sigma is half the width where chi-square is within 1 of its minimum
    (here the whole interval); a bowl keeps its parabola's sigma."""
    from orepass_app.study.response_surface import _curvature_sigma

    u = np.linspace(0.0, 2.0, 121)
    dome = 10.4 - 0.4 * (u - 1.0) ** 2          # its least-squares parabola is concave
    assert _curvature_sigma(u, dome, 10.0) == pytest.approx(1.0)
    bowl = 10 + (u - 1.0) ** 2 / 0.3 ** 2
    assert _curvature_sigma(u, bowl, 10.0) == pytest.approx(0.3, rel=1e-6)


def test_a_value_a_grid_point_cannot_give_moves_the_fit_only_inside_its_window():
    """A probe the model has emptied at the top of the grid (mu_p 0.1) is no reason to stop
    interpolating it where the fit lies (between 0.0037 and 0.033): the fit is the same to
    the last bit; missing inside the window, the value keeps its nearest point's z there."""
    clean = _fit(None)
    assert _fit(None, missing_at=5).value == clean.value
    assert _fit(None, missing_at=2).value == pytest.approx(clean.value, rel=0.1)


def test_a_fit_at_the_top_of_the_range_is_the_bound_itself():
    """exp(log(0.1)) is 0.1 and an ulp: a value out of the parameter's bounds, which the
    effect refuses. Data slower than any plate friction makes them: the fit is the interval's
    end exactly."""
    from orepass_app.effects import EffectSpec

    fit = _fit(None, scale=0.5)           # slower than the strongest plate friction makes it
    assert fit.value == 0.1 and fit.interval[1] == 0.1
    EffectSpec.of("plate_friction", {"mu_p": fit.value})      # within its bounds


def test_the_predicted_z_at_a_grid_point_is_compares():
    """At a point of its own seed count the surface's z of each value is compare's: the
    Welch-Student z of a value with n trials, the binomial one (half-count prior) of arching,
    so the interpolation predicts the number that will be evaluated."""
    from orepass_app.study.response_surface import _Table

    seeds, rows = 3, []
    for i, (quantity, model, measured) in enumerate([("flow_velocity", 0.41, 0.40),
                                                     ("flow_velocity", 0.30, 0.36),
                                                     ("arched", 1 / 3, 0.8),
                                                     ("arched", 0.0, 0.1)]):
        sigma, n = (0.01, 5) if quantity != "arched" else (0.1, 10)
        if quantity == "arched":
            p = (model * seeds + 0.5) / (seeds + 1)
            spread, se = math.sqrt(model * (1 - model)), math.sqrt(p * (1 - p) / seeds)
            z = (model - measured) / math.hypot(sigma, se)
        else:
            spread = 0.02
            se = spread / math.sqrt(seeds)
            z = normal_equivalent_z(model - measured, sigma, n, se, seeds)
        rows.append(Row(case="c", quantity=quantity, probe=None, time=None, measured=measured,
                        sigma=sigma, n=n, model=model, model_spread=spread, model_se=se,
                        seeds_valid=seeds, seeds=seeds, residual=model - measured, z=z,
                        agrees=True, phase="steady flow", height=None, height_fraction=None,
                        line=5 + i))
    cmp = Comparison(study="s", measurements="m", rows=rows, score=1.0, n_scored=4,
                     band=(0.5, 1.6), failures=[], seeds={"c": seeds})
    t = _Table([cmp], {"c": seeds})
    got = t.z2(t.mean, t.var, np.array([0]), np.ones(4, bool))[:, 0]
    assert got == pytest.approx([r.z ** 2 for r in rows], rel=1e-12)


def test_the_array_z_is_the_scalar_z():
    from orepass_app.study.compare import normal_equivalent_z_array

    rng = np.random.default_rng(11)
    cases = [(0.0, 0.0, None, 0.0, 1), (0.3, 0.0, 5, 0.0, 1), (0.3, 0.1, 1, 0.0, 4),
             (-40.0, 0.01, 3, 0.02, 2), (0.2, 0.1, None, math.nan, 3)]
    cases += [(rng.normal(0, 3), abs(rng.normal()), [None, 1, 2, 5][rng.integers(4)],
               abs(rng.normal()), int(rng.integers(1, 8))) for _ in range(300)]
    for r, s_, n, se, k in cases:
        a = normal_equivalent_z(r, s_, n, se, k)
        b = float(normal_equivalent_z_array(np.array([r]), np.array([s_]), [n], se * se, k)[0])
        assert a == pytest.approx(b, rel=1e-12, abs=1e-300, nan_ok=True), (r, s_, n, se, k)


def test_the_same_grid_gives_the_same_fit_and_sigma():
    a, b = _fit(np.random.default_rng(3)), _fit(np.random.default_rng(3))
    assert (a.value, a.sigma, a.chi2) == (b.value, b.sigma, b.chi2)


def test_too_few_or_unordered_points_are_refused():
    cmp = _comparison([[0.4, 0.4]] * VALUES, [0.4] * VALUES, 2)
    with pytest.raises(ValueError):
        surface_fit([0.1, 0.2], [cmp, cmp], {"c": 4}, log_ok=True)
    with pytest.raises(ValueError):
        surface_fit([0.3, 0.1, 0.2], [cmp, cmp, cmp], {"c": 4}, log_ok=True)


class _Smooth:
    """An evaluator on the values above: plate friction reproduces them at TRUE_MU; wall
    friction only scales the baseline's values (it cannot make the fall's shape); air drag
    (in the screening's test) makes every value faster; cohesion is plate friction's twin
    (the same response at gamma = COHESION_TWIN); rolling resistance is a twin off by
    `rolling_off` (every value that much faster at mu_r = ROLLING_TWIN). Its
    `screening()` view runs GRID_SEEDS; every batch is logged with its seeds."""

    def __init__(self, seeds: int = FULL_SEEDS, log: list | None = None,
                 rolling_off: float = 0.0):
        self.seeds, self.rolling_off = seeds, rolling_off
        self.batches: list[tuple[int, list]] = [] if log is None else log
        self.measured = [_response(TRUE_MU, i) for i in range(VALUES)]

    def __call__(self, effects=()):
        return self.many([(effects, None)])[0]

    def screening(self, reused: bool = True):
        return _Smooth(GRID_SEEDS, self.batches, self.rolling_off)

    def many(self, models):
        self.batches.append((self.seeds, [tuple(e) for e, _ in models]))
        out = []
        for effects, _ in models:
            means = [_response(0.0, i) for i in range(VALUES)]
            for e in effects:
                v = dict(e.values)
                if e.name == "plate_friction":
                    means = [_response(v["mu_p"], i) for i in range(VALUES)]
                elif e.name == "air_drag":          # only ever faster: far behind
                    means = [m * (1 + 0.3 * (1 + v["c_d"])) for m in means]
                elif e.name == "cohesion":          # plate friction's twin: a close call
                    means = [_response(v["gamma"] * TRUE_MU / COHESION_TWIN, i)
                             for i in range(VALUES)]
                elif e.name == "rolling_resistance":     # a twin off by rolling_off
                    means = [_response(v["mu_r"] * TRUE_MU / ROLLING_TWIN, i)
                             * (1 + self.rolling_off * (-1) ** i) for i in range(VALUES)]
                else:
                    means = [m * (0.9 + 0.1 * v["scale"]) for m in means]
            samples = [[m * (1 + SPREAD * (-1) ** j) for j in range(self.seeds)]
                       for m in means]           # their mean exact, a spread of about SPREAD
            cmp = _comparison(samples, self.measured, self.seeds)
            for r in cmp.rows:
                r.agrees = r.z is not None and abs(r.z) <= cmp.z_fail
            out.append(cmp)
        return out


def test_a_diagnosis_by_the_surface_asks_each_grid_once_at_half_the_seeds_then_two_points():
    """The baseline on all seeds; then on half of them the baseline again (one more point of
    every response, on the grid's own seeds) and every candidate's grid, as one batch; then,
    on all seeds, the surface's minimum and the minimum of the surface through it: at most
    two points per candidate (the bracket search asks 4-6 more, each on all seeds). The
    candidate that can make the data is named."""
    from orepass_app.study.diagnose import diagnose

    ev = _Smooth()
    res = diagnose(ev, ["plate_friction", "wall_friction"], limits="none", search="surface")
    seeds = [s for s, _ in ev.batches]
    sizes = [len(b) for _, b in ev.batches]
    assert seeds[:3] == [FULL_SEEDS, GRID_SEEDS, GRID_SEEDS] and ev.batches[1][1] == [()]
    assert set(seeds[3:]) == {FULL_SEEDS} and sizes[:3] == [1, 1, 2 * GRID_POINTS]
    assert sizes[3] == 2 and sum(sizes[3:]) <= 4, ev.batches
    v = res["verdict"]
    assert v["status"] == "explained" and v["effect"] == "plate_friction", v
    asked = [m[0].values["mu_p"] for _, b in ev.batches[3:] for m in b
             if m and m[0].name == "plate_friction"]
    assert v["params"]["mu_p"] in asked
    assert v["params"]["mu_p"] == pytest.approx(TRUE_MU, rel=0.08)
    best = res["candidates"][0]
    assert best["effect"] == "plate_friction" and math.isfinite(best["uncertainty"]["mu_p"])
    grid = [p for p in best["path"] if p["seeds"] == GRID_SEEDS]
    assert len(grid) == GRID_POINTS and len(best["path"]) - len(grid) == len(asked)
    assert best["surface"]["interval"]["mu_p"][0] < TRUE_MU < best["surface"]["interval"]["mu_p"][1]
    assert "close_call" not in res          # wall friction is far behind: no refit


def test_a_close_call_between_the_two_best_is_fitted_again_by_the_bracket():
    """Two candidates that both make the data (within CLOSE_DBIC): both are fitted again by
    the bracket search on all the seeds, so the verdict between them compares fits made the
    same way; their fits and BICs are then the bracket search's own, the surface's fits are
    kept in the record, and the third candidate, far behind, keeps its surface fit."""
    from orepass_app.study.diagnose import CLOSE_DBIC, GOLDEN, REFINE_STEPS, diagnose

    names = ["plate_friction", "cohesion", "wall_friction"]
    partial: dict = {}
    res = diagnose(_Smooth(), names, limits="none", search="surface",
                   partial=partial, screen=False)
    rec = res["close_call"]
    assert sorted(c["effect"] for c in res["candidates"]) == sorted(names)     # none twice
    assert sorted(c["effect"] for c in partial["candidates"]) == sorted(names)
    assert partial["searching"] == {} and partial["close_call"] == rec
    assert "A close call" in res["verdict"]["text"]
    assert sorted(rec["refitted"]) == ["cohesion", "plate_friction"] and rec["dbic"] == CLOSE_DBIC
    assert sorted(f["effect"] for f in rec["surface_fits"]) == ["cohesion", "plate_friction"]
    bracket = diagnose(_Smooth(), names, limits="none", search="bracket")
    by = {c["effect"]: c for c in res["candidates"]}
    ref = {c["effect"]: c for c in bracket["candidates"]}
    for n in rec["refitted"]:
        assert by[n]["params"] == ref[n]["params"] and by[n]["bic"] == ref[n]["bic"], n
        assert by[n]["surface"] is None
        assert {p["seeds"] for p in by[n]["path"]} == {FULL_SEEDS}, n
    assert by["wall_friction"]["surface"] is not None
    # the bracket's resolution: three golden-section steps between the grid points 0.1 and 0.3
    assert by["cohesion"]["params"]["gamma"] == pytest.approx(COHESION_TWIN,
                                                              abs=0.2 * GOLDEN ** REFINE_STEPS)


def test_a_screening_by_the_surface_uses_its_grids_and_fits_only_the_front_runners():
    """With --screen the surface search judges each candidate by the minimum its half-seed
    grid's surface predicts (not its best grid point), on the grids it runs anyway: each
    grid asked once, and the candidates far behind (air drag, every value faster; wall
    friction, which only scales the values, and the best fit explains) get no point on all
    the seeds; the verdict is the same as without screening."""
    from orepass_app.study.diagnose import diagnose

    names = ["plate_friction", "wall_friction", "air_drag"]
    ev = _Smooth()
    res = diagnose(ev, names, limits="none", search="surface", screen=True)
    half = [b for s, b in ev.batches if s == GRID_SEEDS]
    assert [len(b) for b in half] == [1, 3 * GRID_POINTS]          # the baseline, the grids
    full = [m[0].name for s, b in ev.batches[1:] if s == FULL_SEEDS for m in b if m]
    assert "air_drag" not in full and "wall_friction" not in full and "plate_friction" in full
    rec = res["screening"]
    assert rec["by"] == "surface" and rec["seeds"] == GRID_SEEDS and rec["keep"] == 1
    kept = {c["effect"]: c["kept"] for c in rec["candidates"]}
    assert kept == {"plate_friction": True, "wall_friction": False, "air_drag": False}
    first = rec["candidates"][0]
    assert first["effect"] == "plate_friction"
    assert first["params"]["mu_p"] == pytest.approx(TRUE_MU, rel=0.1)   # the surface's minimum
    assert "response surface" in res["verdict"]["text"]
    plain = diagnose(_Smooth(), names, limits="none", search="surface", screen=False)
    assert (res["verdict"]["effect"], res["verdict"]["params"]) == \
        (plain["verdict"]["effect"], plain["verdict"]["params"])


def test_the_surface_screening_is_on_by_default_and_keeps_what_lies_within_its_margin():
    """By default the surface search screens (the bracket search does not), with the margin
    of SURFACE_SCREEN_DBIC: a third candidate predicted about 20 BIC behind (where the old
    margin of 10 dropped a hidden cohesion the full fits put 4.2 behind) is still fitted on
    all the seeds; one about 40 behind gets no point there, and the verdict says so."""
    from orepass_app.study.diagnose import SCREEN_DBIC, SURFACE_SCREEN_DBIC, diagnose

    names = ["plate_friction", "cohesion", "wall_friction", "rolling_resistance"]
    seen = {}
    for off in (0.04, 0.06):
        ev = _Smooth(rolling_off=off)
        res = diagnose(ev, names, limits="none", search="surface")
        rec = res["screening"]
        assert rec["by"] == "surface" and rec["dbic"] == SURFACE_SCREEN_DBIC
        by = {c["effect"]: c for c in rec["candidates"]}
        full = {m[0].name for s, b in ev.batches[1:] if s == FULL_SEEDS for m in b if m}
        seen[off] = by["rolling_resistance"]["dbic"], by["rolling_resistance"]["kept"], full
        assert not by["wall_friction"]["kept"] and "wall_friction" not in full
        assert res["verdict"]["effect"] in ("plate_friction", "cohesion")
    near, kept_near, full_near = seen[0.04]
    far, kept_far, full_far = seen[0.06]
    assert SCREEN_DBIC < near < SURFACE_SCREEN_DBIC < far, seen
    assert kept_near and "rolling_resistance" in full_near
    assert not kept_far and "rolling_resistance" not in full_far
    assert "rolling_resistance (+" in res["verdict"]["text"]
    assert "screening" not in diagnose(_Smooth(), names, limits="none", search="bracket")


def test_a_candidate_screened_out_by_a_misleading_surface_is_fitted_after_all():
    """Two decoys look perfect on the half-seed grids and fail on all the seeds, and the
    hidden plate friction looks worse there than it is (40 BIC behind, third): the
    screening drops it, the decoys' fits show their predictions were far too good, so the
    best BIC fitted is far above what was predicted, and plate friction comes back, is fitted
    on all the seeds and named (as in the walkthrough, where the surface put rolling
    resistance first, 72 BIC too low, and the hidden effect second)."""
    from orepass_app.study.diagnose import SURFACE_SCREEN_DBIC, diagnose

    class _Misleading(_Smooth):
        def screening(self, reused: bool = True):
            return _Misleading(GRID_SEEDS, self.batches, self.rolling_off)

        def many(self, models):
            out = super().many(models)
            if self.seeds != GRID_SEEDS:
                return out
            for i, (effects, _) in enumerate(models):
                names = {e.name for e in effects}
                if names & {"rolling_resistance", "cohesion"}:     # the decoys: perfect
                    samples = [[m * (1 + SPREAD * (-1) ** j) for j in range(self.seeds)]
                               for m in self.measured]
                elif "plate_friction" in names:                   # the truth, looking worse
                    mu = dict(next(iter(effects)).values)["mu_p"]
                    samples = [[_response(mu, k) * (1 + 0.06 * (-1) ** k)
                                * (1 + SPREAD * (-1) ** j) for j in range(self.seeds)]
                               for k in range(VALUES)]
                else:
                    continue
                out[i] = _comparison(samples, self.measured, self.seeds)
            return out

        def __init__(self, seeds=FULL_SEEDS, log=None, rolling_off=0.5):
            super().__init__(seeds, log, rolling_off)     # on all seeds: a poor twin

    names = ["plate_friction", "cohesion", "wall_friction", "rolling_resistance"]
    ev = _Misleading()
    lines: list[str] = []
    res = diagnose(ev, names, limits="none", search="surface", progress=lines.append)
    rec = res["screening"]
    by = {c["effect"]: c for c in rec["candidates"]}
    assert by["plate_friction"]["dbic"] > SURFACE_SCREEN_DBIC, rec      # dropped at first
    assert by["plate_friction"]["reinstated"] and by["plate_friction"]["kept"]
    # wall friction too: its prediction (87 behind the decoys') lies below their fits, as the
    # decision saw them (each prediction plus its error)
    errors = rec["prediction_errors"]
    decoys = [by[n]["bic"] + errors[n] for n in ("cohesion", "rolling_resistance")]
    assert by["wall_friction"]["bic"] < min(decoys)
    assert by["wall_friction"]["reinstated"]
    listed = [c["effect"] for c in res["candidates"]]
    assert sorted(listed) == sorted(names)                          # each one once
    assert rec["prediction_errors"]["rolling_resistance"] > SURFACE_SCREEN_DBIC
    full = [m[0].name for s, b in ev.batches[1:] if s == FULL_SEEDS for m in b if m]
    assert "plate_friction" in full
    v = res["verdict"]
    assert v["status"] == "explained" and v["effect"] == "plate_friction", v["text"]
    assert "fitted after all" in v["text"] and any("fitted after all" in x for x in lines)


def test_the_safety_net_moves_a_dropped_prediction_by_the_most_pessimistic_error():
    """`reinstated` on a screening record and the kept ones' fits. A front-runner flattered by
    30 and another predicted 30 too pessimistic: the best fit is the second's (95), and a
    candidate dropped 34 behind the best prediction, moved by -30, lies within 10 of it: it
    comes back (compared as predicted it would not: 134 against 105). Predictions pessimistic
    alike bring none back. A grid screening (the bracket's) is never second-guessed."""
    from orepass_app.study.diagnose import Candidate, reinstated

    def record(preds: dict, by: str = "surface") -> dict:
        top = min(preds.values())
        return dict(by=by, candidates=[dict(effect=n, bic=b, dbic=b - top, kept=b - top < 30)
                                       for n, b in preds.items()])

    def fit(name: str, bic: float) -> Candidate:
        return Candidate(effect=name, kind="physics", params={}, uncertainty={}, score=1.0,
                         chi2=bic, bic=bic, evidence=-bic / 2, fixes=[], leaves=[], breaks=[],
                         path=[], at_bound=[])

    rec = record(dict(a=100.0, b=125.0, c=134.0, d=160.0))
    assert reinstated(rec, [fit("a", 130.0), fit("b", 95.0)]) == ["c"]
    assert rec["prediction_errors"] == dict(a=30.0, b=-30.0)
    by = {c["effect"]: c for c in rec["candidates"]}
    assert by["c"]["kept"] and by["c"].get("reinstated") and not by["d"]["kept"]
    alike = record(dict(a=100.0, b=105.0, c=131.0))
    assert reinstated(alike, [fit("a", 80.0), fit("b", 85.0)]) == []
    grid = record(dict(a=100.0, b=125.0, c=134.0), by="grid")
    assert reinstated(grid, [fit("a", 130.0), fit("b", 95.0)]) == []


def test_the_surface_screenings_runner_up_is_fitted_only_when_no_fit_explains():
    """`needed_runner_up`: the surface screening keeps the best and what lies within its
    margin; the best dropped one is fitted after all only when no fit explains the data and
    fewer than SCREEN_KEEP are fitted; a grid screening (the bracket's) keeps its two best
    anyway and is not asked."""
    from orepass_app.study.diagnose import (SCREEN_KEEP, Candidate, needed_runner_up,
                                            screen_keep)

    def record(by: str = "surface") -> dict:
        return dict(by=by, candidates=[dict(effect="a", bic=100.0, kept=True),
                                       dict(effect="b", bic=146.0, kept=False),
                                       dict(effect="c", bic=170.0, kept=False)])

    def fit(name: str) -> Candidate:
        return Candidate(effect=name, kind="physics", params={}, uncertainty={}, score=1.0,
                         chi2=1.0, bic=1.0, evidence=-0.5, fixes=[], leaves=[], breaks=[],
                         path=[], at_bound=[])

    assert screen_keep(True) == 1 and screen_keep(False) == SCREEN_KEEP == 2
    rec = record()
    assert needed_runner_up(rec, [fit("a")], lambda c: True) == []       # the best explains
    assert not rec["candidates"][1]["kept"]
    assert needed_runner_up(rec, [fit("a")], lambda c: False) == ["b"]   # the next, not c
    assert rec["candidates"][1]["kept"] and rec["candidates"][1]["runner_up"]
    assert needed_runner_up(rec, [fit("a"), fit("b")], lambda c: False) == []   # two fitted
    assert needed_runner_up(record("grid"), [fit("a")], lambda c: False) == []


def test_a_diagnosis_fits_the_runner_up_it_dropped_when_the_best_is_no_explanation():
    """End to end on the stand-in landscape, with the hidden plate friction left out of the
    candidates: the surface screening keeps rolling resistance (a twin, every value 5% off)
    and drops wall friction and air drag far behind; rolling resistance scores above the band,
    so the runner-up, wall friction, is fitted after all (air drag is not), and the verdict,
    "unexplained", says so. With plate
    friction offered it explains, and the runner-up dropped is never fitted."""
    from orepass_app.study.diagnose import SURFACE_SCREEN_DBIC, diagnose

    names = ["rolling_resistance", "wall_friction", "air_drag"]
    ev = _Smooth(rolling_off=0.05)
    lines: list[str] = []
    res = diagnose(ev, names, limits="none", search="surface", progress=lines.append)
    by = {c["effect"]: c for c in res["screening"]["candidates"]}
    order = [c["effect"] for c in res["screening"]["candidates"]]
    assert order == ["rolling_resistance", "wall_friction", "air_drag"]
    assert by["wall_friction"]["dbic"] > SURFACE_SCREEN_DBIC
    assert by["wall_friction"]["runner_up"] and by["wall_friction"]["kept"]
    assert not by["air_drag"]["kept"] and not by["wall_friction"].get("reinstated")
    full = {m[0].name for s, b in ev.batches[1:] if s == FULL_SEEDS for m in b if m}
    assert full == {"rolling_resistance", "wall_friction"}
    assert res["verdict"]["status"] == "unexplained", res["verdict"]["text"]
    assert "runner-up" in res["verdict"]["text"] and any("runner-up" in x for x in lines)
    ev = _Smooth(rolling_off=0.05)
    res = diagnose(ev, ["plate_friction"] + names, limits="none", search="surface")
    assert res["verdict"]["effect"] == "plate_friction"
    assert not any(c.get("runner_up") for c in res["screening"]["candidates"])
    full = {m[0].name for s, b in ev.batches[1:] if s == FULL_SEEDS for m in b if m}
    assert "air_drag" not in full and "wall_friction" not in full


def test_the_best_fit_that_is_no_explanation_is_fitted_again_with_the_best_that_is():
    """The best candidate by BIC, inside its bounds, that leaves a line failing or scores
    above the band, and an explanation behind it, however far (here 30): both are fitted
    again by the bracket, since the verdict hinges on how well the best was fitted. Not when
    the best sits at its bound (no better fit can move a bound), when it explains the data,
    or when nothing behind it does; within CLOSE_DBIC the two best, as always."""
    from orepass_app.study.diagnose import CLOSE_DBIC, Candidate, _close_call

    def fit(name: str, bic: float, leaves=(), score=1.0, at_bound=()) -> Candidate:
        return Candidate(effect=name, kind="physics", params={}, uncertainty={}, score=score,
                         chi2=bic, bic=bic, evidence=-bic / 2, fixes=[], leaves=list(leaves),
                         breaks=[], path=[], at_bound=list(at_bound))

    def explains(c: Candidate) -> bool:
        return not c.leaves and c.score <= 1.3 and not c.at_bound

    top, shape, rolling = fit("a", 100.0, leaves=[138]), fit("b", 130.0), fit("c", 140.0)
    assert _close_call([shape, rolling, top], explains) == ["a", "b"]
    assert _close_call([fit("a", 100.0, score=1.5), shape], explains) == ["a", "b"]
    assert _close_call([top, fit("b", 130.0, leaves=[138]), rolling], explains) == ["a", "c"]
    assert _close_call([fit("a", 100.0, leaves=[138], at_bound=["x"]), shape], explains) == []
    assert _close_call([fit("a", 100.0), shape], explains) == []
    assert _close_call([top, fit("b", 130.0, leaves=[138])], explains) == []
    assert _close_call([top, shape], None) == []            # the rule of the two best only
    near = fit("b", 100.0 + CLOSE_DBIC - 1)
    assert _close_call([fit("a", 100.0), near], explains) == ["a", "b"]


def test_a_best_fit_leaving_a_line_is_refitted_and_then_named():
    """End to end on the stand-in landscape, with chaos played by a rule: one line the
    baseline fails also fails (|z| just beyond the failing level) at every plate friction
    value the bracket search would not ask for, so the surface's fit leaves it failing, and
    rolling resistance, a twin off by 4% and 15 BIC behind (more than CLOSE_DBIC), is the only
    explanation. The verdict hinges on plate friction's fit: both are fitted again by the
    bracket, plate friction's refit fixes the line, and plate friction is named."""
    from orepass_app.study.diagnose import CLOSE_DBIC, diagnose

    names = ["plate_friction", "rolling_resistance"]
    bracket = diagnose(_Smooth(rolling_off=0.04), names, limits="none", search="bracket")
    pf = next(c for c in bracket["candidates"] if c["effect"] == "plate_friction")
    lucky = {p["params"]["mu_p"] for p in pf["path"]}

    class _Chaotic(_Smooth):
        def many(self, models):
            out = super().many(models)
            for (effects, _), cmp in zip(models, out):
                e = effects[0] if effects else None
                if e is None or (e.name == "plate_friction" and e.values["mu_p"] not in lucky):
                    cmp.rows[0].z, cmp.rows[0].agrees = 1.05 * cmp.z_fail, False
            return out

        def screening(self, reused: bool = True):
            return _Chaotic(GRID_SEEDS, self.batches, self.rolling_off)

    res = diagnose(_Chaotic(rolling_off=0.04), names, limits="none", search="surface",
                   screen=False)
    rec = res["close_call"]
    surface = {f["effect"]: f for f in rec["surface_fits"]}
    assert surface["rolling_resistance"]["bic"] - surface["plate_friction"]["bic"] > CLOSE_DBIC
    assert surface["plate_friction"]["params"]["mu_p"] not in lucky     # it left the line
    assert sorted(rec["refitted"]) == sorted(names)
    v = res["verdict"]
    assert v["status"] == "explained" and v["effect"] == "plate_friction", v
    assert v["params"]["mu_p"] == pf["params"]["mu_p"]          # the bracket's fit
    assert not next(c for c in res["candidates"] if c["effect"] == "plate_friction")["leaves"]


def test_an_interrupt_during_the_close_call_keeps_every_fit_made():
    """Ctrl-C while the bracket's grids of a close call run: the surface fits of the two best
    are still in `partial` (replaced only when their refit's evaluation comes back), with the
    record of the close call, so an interrupted diagnosis lists every candidate it fitted."""
    from orepass_app.study.diagnose import diagnose

    class _StopAtTheRefit(_Smooth):
        def many(self, models):
            if self.seeds == FULL_SEEDS and len(models) >= 2 * GRID_POINTS:   # two grids
                raise KeyboardInterrupt
            return super().many(models)

    names = ["plate_friction", "cohesion", "wall_friction"]
    partial: dict = {}
    with pytest.raises(KeyboardInterrupt):
        diagnose(_StopAtTheRefit(), names, limits="none", search="surface", partial=partial,
                 screen=False)
    assert sorted(c["effect"] for c in partial["candidates"]) == sorted(names)
    assert all(c["surface"] is not None for c in partial["candidates"])
    assert sorted(partial["close_call"]["refitted"]) == ["cohesion", "plate_friction"]
