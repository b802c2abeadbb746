"""Detection limits: the largest value of each candidate these data could not have noticed.

On stand-in landscapes (a score that rises with the parameter, no runs) the limit is where the
score crosses the band's top, interpolated in the search's coordinate between the two grid
points that bracket it; on real runs (the 450-disk test pass, a user drag effect) data of the
plain model give "nothing_missing" with a limit, and the model at half that limit agrees with
the data as the sentence says, while the first grid point past it does not.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from orepass_app.effects import EffectSpec, Param, load_effects_module
from orepass_app.study.compare import Z_FAIL
from orepass_app.study.diagnose import GRID_POINTS, search_grid, diagnose
from orepass_app.study.limits import limits_of, limits_sentence, scan_models

BAND_HI = 2.0


def _cmp(score, failing=()):
    """A stand-in comparison: two lines whose z-scores give chi-square = 2 x score."""
    z = math.sqrt(score)
    rows = [SimpleNamespace(line=7, agrees=7 not in failing, z=z),
            SimpleNamespace(line=8, agrees=8 not in failing, z=z)]
    return SimpleNamespace(score=score, rows=rows, n_scored=2, z_fail=Z_FAIL)


def grid(p):
    return search_grid(p, GRID_POINTS)


def test_a_decades_parameter_is_limited_where_the_score_crosses_the_band():
    # air_drag c_d: off 0 = lo, up to 1.5, searched geometrically: 1.5/81 ... 1.5
    models = scan_models("air_drag", grid)
    xs = [dict(m[0][-1].values)["c_d"] for m in models]
    assert xs == pytest.approx([1.5 / 81, 1.5 / 27, 1.5 / 9, 0.5, 1.5])
    score = lambda x: 1.0 + 4.0 * x                  # noqa: E731 - crosses 2.0 at 0.25
    lim = limits_of("air_drag", grid, [_cmp(score(x)) for x in xs], _cmp(1.0), BAND_HI)
    above = lim["c_d"]["above"]
    assert "below" not in lim["c_d"] and not above["at_bound"]
    assert above["noticed_at"] == pytest.approx(0.5)
    # between the bracketing grid points 1/6 and 1/2, log-interpolated: (1/6) * 3 ** 0.25
    t = (BAND_HI - score(1.5 / 9)) / (score(0.5) - score(1.5 / 9))
    assert above["value"] == pytest.approx(math.exp(math.log(1.5 / 9) + t * math.log(3)))
    assert 1.5 / 9 < above["value"] < 0.5
    assert "air_drag c_d up to about 0.219" in limits_sentence({"air_drag": lim})


def test_an_inner_off_has_a_limit_on_each_side_and_a_flat_one_reaches_its_bound(monkeypatch):
    import orepass_app.study.limits as limits

    p = Param(off=1.0, lo=0.3, hi=1.7, unit="-", meaning="")
    xs = grid(p)
    assert min(xs) < 1.0 < max(xs)
    monkeypatch.setattr(limits, "get_effect",        # a stand-in effect with an inner off
                        lambda name: SimpleNamespace(params={"scale": p}))
    # noticed below 1 (the score climbs as the value falls), never above it
    cmps = [_cmp(1.0 + 5 * max(0.0, 1.0 - x)) for x in xs]
    lim = limits_of("s", grid, cmps, _cmp(1.0), BAND_HI)["scale"]
    below, above = lim["below"], lim["above"]
    assert above["at_bound"] and above["value"] == 1.7
    assert not below["at_bound"] and below["value"] == pytest.approx(0.8)   # 1 + 5(1-x) = 2
    text = limits_sentence({"wall": {"scale": lim}})
    assert "down to about 0.8" in text and "up to its bound 1.7 (not excluded even there)" in text


def test_a_line_that_fails_inside_the_band_limits_where_its_z_crosses():
    models = scan_models("air_drag", grid)
    xs = [dict(m[0][-1].values)["c_d"] for m in models]
    cmps = [_cmp(1.2), _cmp(1.3), _cmp(1.4, failing=(8,)), _cmp(3.0), _cmp(5.0)]
    cmps[2].rows[1].z = 2 * Z_FAIL                # line 8 fails, the score stays in the band
    cmps[1].rows[1].z = 0.5 * Z_FAIL
    above = limits_of("air_drag", grid, cmps, _cmp(1.0), BAND_HI)["c_d"]["above"]
    assert above["basis"] == "line 8 fails" and above["noticed_at"] == pytest.approx(xs[2])
    # |z| 0.5 -> 2 x Z_FAIL from xs[1] to xs[2]: a third of the way, in log coordinates
    assert above["value"] == pytest.approx(xs[1] * (xs[2] / xs[1]) ** (1 / 3))


class _Rising:
    """A stand-in Evaluator: the plain model agrees (score 1); each effect's score rises with
    its parameter; every model asked for is logged."""

    def __init__(self):
        self.asked = []

    def __call__(self, effects=()):
        return self.many([(effects, None)])[0]

    def many(self, models):
        out = []
        for effects, _ in models:
            self.asked.append(tuple(effects))
            s = 1.0 + sum(4.0 * sum(dict(e.values).values()) for e in effects)
            out.append(_cmp(s))
        return out


def test_nothing_missing_scans_each_candidate_in_one_batch_and_says_what_could_hide():
    ev, lines = _Rising(), []
    result = diagnose(ev, ["air_drag", "plate_friction"], progress=lines.append, search="bracket")
    assert len(lines) == 2 * GRID_POINTS and lines[0].startswith("limits: air_drag c_d=0.01852: ")
    assert result["verdict"]["status"] == "nothing_missing" and result["candidates"] == []
    lim = result["limits"]["candidates"]
    assert set(lim) == {"air_drag", "plate_friction"} and result["limits"]["beside"] is None
    assert len(ev.asked) == 1 + 2 * GRID_POINTS        # the baseline and two grids, no more
    assert "Would go unnoticed in these data: air_drag c_d up to about" in \
        result["verdict"]["text"]
    none = _Rising()
    assert "limits" not in diagnose(none, ["air_drag"], limits="none")
    assert len(none.asked) == 1


def test_after_an_explanation_the_others_are_scanned_beside_it_only_when_asked():
    class Explained(_Rising):
        def many(self, models):      # the baseline fails; plate friction at 0.02 fixes it
            out = []
            for effects, _ in models:
                self.asked.append(tuple(effects))
                v = {e.name: dict(e.values) for e in effects}
                s = 9.0 if "plate_friction" not in v else \
                    1.0 + 400.0 * abs(v["plate_friction"]["mu_p"] - 0.02)
                s += 4.0 * v.get("air_drag", {}).get("c_d", 0.0)
                out.append(_cmp(s, failing=(8,) if s > BAND_HI else ()))
            return out

    plain = diagnose(Explained(), ["air_drag", "plate_friction"], search="bracket")
    assert plain["verdict"]["status"] == "explained" and "limits" not in plain
    ev = Explained()
    full = diagnose(ev, ["air_drag", "plate_friction"], limits="all", search="bracket")
    assert full["verdict"]["effect"] == "plate_friction"
    assert full["limits"]["beside"] == "plate_friction"
    assert set(full["limits"]["candidates"]) == {"air_drag"}
    # the scan carries the explanation: every air_drag point asked beside plate friction
    scans = [m for m in ev.asked if len(m) == 2]
    assert len(scans) == GRID_POINTS and all(m[0].name == "plate_friction" for m in scans)
    assert "Would go unnoticed beside plate_friction in these data: air_drag c_d" in \
        full["verdict"]["text"]


def test_plain_data_on_real_runs_give_a_limit_the_model_below_it_meets(tmp_path):
    """The tiny test pass, 2 seeds, data of the plain model; candidate: the user's linear
    drag (docs/examples/fluid_drag.py, c in 1/s)."""
    from orepass_app.runs.settings import RunSettings
    from orepass_app.study.evaluate import Evaluator
    from test_diagnose import REPO, TINY_STUDY, _synth

    load_effects_module(REPO / "docs" / "examples" / "fluid_drag.py")
    study, meas = _synth(tmp_path, seeds=3, study_text=TINY_STUDY)
    ev = Evaluator(study, meas, RunSettings(workers=2))
    result = diagnose(ev, ["fluid_drag"])
    assert result["verdict"]["status"] == "nothing_missing", result["verdict"]
    above = result["limits"]["candidates"]["fluid_drag"]["c"]["above"]
    assert not above["at_bound"], "a drag of 50/s must show in a flow of 0.6 s"
    band_hi = result["baseline"]["band_99"][1]
    half = ev((EffectSpec.of("fluid_drag", {"c": above["value"] / 2}),))
    assert half.score <= band_hi and all(r.agrees for r in half.rows)
    past = ev((EffectSpec.of("fluid_drag", {"c": above["noticed_at"]}),))
    assert past.score > band_hi or not all(r.agrees for r in past.rows)
    assert f"fluid_drag c up to about {above['value']:.3g} 1/s" in result["verdict"]["text"]
