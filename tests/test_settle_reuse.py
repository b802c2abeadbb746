"""Settle once, release many times (engine/settled.py): a released run is the same whatever
process settled it, keeps the settle it came from, only a model whose added effects leave a
settled bed as it is gets released, and a diagnosis that steers by released runs names the
same effect, with the same value within the noise, as one that settles every model (the slow
test; its user drag declares `acts_while_settling = False` there, as air drag does)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from orepass_app.api import load_scenario
from orepass_app.effects import EffectSpec
from orepass_app.engine import settled
from orepass_app.engine.simulation import run
from orepass_app.runs.cache import job_key
from orepass_app.runs.executors import Job, run_jobs
from orepass_app.runs.settings import RunSettings

TINY = load_scenario("test/tiny")
DRAG = dataclasses.replace(TINY, effects=(EffectSpec.of("air_drag", {"c_d": 1.5}),))


def _numbers(r) -> tuple:
    return (r.flow_velocity, tuple(sorted(r.probes.items())), r.discharged_mass, r.steps,
            r.n_particles)


def test_released_runs_are_the_same_whatever_process_settled_them():
    """Two variants (the base again, air drag) of two seeds: in this process, and on two
    worker processes that each settle on their own: identical numbers."""
    jobs = [Job(sc, seed, settle_from=TINY) for sc in (TINY, DRAG) for seed in (1, 2)]
    here = run_jobs(jobs, RunSettings(workers=1))
    pool = run_jobs(jobs, RunSettings(workers=2))
    assert [_numbers(r) for r in here] == [_numbers(r) for r in pool]
    assert all(r.settle["reused"] for r in here)
    assert _numbers(here[0]) != _numbers(here[2])          # the drag changed the flow


def test_a_released_run_starts_from_the_settle_of_its_base():
    """Same grains in the pass at release, the same settle record and clock as the full run
    of that seed; only the flow runs again (from the same bed, so it stays close)."""
    full = run(TINY, 3)
    again = settled.run_released(TINY, 3, TINY, "test-key")
    assert again.n_particles == full.n_particles and again.n_generated == full.n_generated
    assert {k: v for k, v in again.settle.items() if k != "reused"} == full.settle
    assert again.sim_time - again.flow_time == pytest.approx(full.sim_time - full.flow_time)
    assert again.flow_velocity == pytest.approx(full.flow_velocity, rel=0.15)


@pytest.mark.parametrize("name, values", [("grain_shape", {"angularity": 0.5}),
                                          ("cohesion", {"gamma": 0.1}),
                                          ("plate_friction", {"mu_p": 0.01}),
                                          ("wall_friction", {"scale": 0.8})])
def test_a_model_whose_effect_acts_while_settling_settles_again(name, values):
    """Only an effect that leaves a settled bed as it is (air drag) is released from a settle
    made without it; the others (and a changed material) settle with it, as always."""
    model = dataclasses.replace(TINY, effects=(EffectSpec.of(name, values),))
    assert settled.reusable(DRAG, TINY) and not settled.reusable(model, TINY)
    assert not settled.reusable(TINY.with_overrides(material={"friction_wall": 0.5}), TINY)
    with pytest.raises(ValueError, match="cannot be released"):
        settled.run_released(model, 1, TINY, "k")


def test_a_released_run_has_its_own_cache_key():
    assert job_key(DRAG, 1, None) != job_key(DRAG, 1, None, settle_from=TINY)
    assert job_key(DRAG, 1, None) == job_key(DRAG, 1, None, settle_from=None)


@pytest.mark.slow
def test_a_diagnosis_steered_by_released_runs_agrees_with_the_full_path(tmp_path):
    """The hidden user drag of tests/test_diagnose.py on the tiny pass: steered by released
    runs, the diagnosis names the same effect, and its fitted rate lies within twice the
    larger fit uncertainty (or 15 %) of the full path's."""
    from orepass_app.effects import load_effects_module
    from orepass_app.study.diagnose import diagnose
    from orepass_app.study.evaluate import Evaluator
    from test_diagnose import TINY_STUDY, USER_EFFECT, _synth

    load_effects_module(USER_EFFECT)
    study, meas = _synth(tmp_path, effects=(EffectSpec.of("fluid_drag", {"c": 5.0}),),
                         seeds=3, study_text=TINY_STUDY)
    out = {}
    for reuse in (False, True):
        ev = Evaluator(study, meas, RunSettings(workers=2), reuse_settle=reuse)
        out[reuse] = diagnose(ev, ["air_drag", "fluid_drag"], limits="none")
    full, fast = out[False], out[True]
    assert fast["verdict"]["status"] == full["verdict"]["status"] == "explained"
    assert fast["verdict"]["effect"] == full["verdict"]["effect"] == "fluid_drag"
    c_full, c_fast = full["verdict"]["params"]["c"], fast["verdict"]["params"]["c"]
    sigmas = [r["candidates"][0]["uncertainty"]["c"] for r in (full, fast)]
    tol = max(0.15 * c_full, 2 * max((s for s in sigmas if math.isfinite(s)), default=0.0))
    assert abs(c_fast - c_full) <= tol, (c_fast, c_full, sigmas)
