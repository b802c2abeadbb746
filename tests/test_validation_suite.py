"""The validation report: verdicts follow from the numbers; broken checks are failures."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from orepass_app.validation import suite
from orepass_app.validation.base import CheckResult, Context

# Engine configuration is ours to get right: these checks must pass in CI (the issue), while
# the literature comparisons only have to report their verdicts truthfully.
MUST_PASS = ("contact.", "convergence.default", "janssen.saturation")


def verdict_from_numbers(check: dict) -> bool:
    m, (lo, hi) = check["measured"], check["band"]
    return m is not None and math.isfinite(m) and lo <= m <= hi


@pytest.mark.parametrize("measured, expected", [(0.5, True), (0.3, True), (0.8, True),
                                                (0.29, False), (0.81, False), (None, False),
                                                (float("nan"), False)])
def test_verdict_is_computed_from_value_and_band(measured, expected):
    r = CheckResult(name="x", title="x", measured=measured, unit="", band=(0.3, 0.8),
                    reference="test")
    assert r.passed is expected
    assert r.verdict == ("pass" if expected else "FAIL")


def test_a_check_that_cannot_run_is_reported_as_failed(tmp_path, monkeypatch):
    monkeypatch.setattr(suite, "CHECKS", ["no_such_check"])
    monkeypatch.setattr(suite, "OPTIONAL_CHECKS", [])
    results = suite.run_suite(Context(quick=True, out_dir=tmp_path))
    assert len(results) == 1 and not results[0].passed
    assert "ModuleNotFoundError" in results[0].notes


def test_report_files_agree_with_the_results(tmp_path):
    results = [CheckResult("a.ok", "inside", 0.5, "m", (0.0, 1.0), "ref"),
               CheckResult("b.bad", "outside", 2.0, "m", (0.0, 1.0), "ref"),
               CheckResult("c.none", "never seen", None, "", (0.0, 1.0), "ref")]
    ctx = Context(quick=True, out_dir=tmp_path)
    paths = suite.write_report(results, ctx, wall=1.0)
    data = json.loads(paths["json"].read_text())
    assert [c["passed"] for c in data["checks"]] == [True, False, False]
    for c in data["checks"]:
        assert c["passed"] == verdict_from_numbers(c)
    md = paths["md"].read_text()
    assert "1 of 3 checks pass; 2 fail" in md
    assert "| FAIL | outside (`b.bad`)" in md and "| pass | inside (`a.ok`)" in md
    assert paths["rrd"].stat().st_size > 0 and not list(tmp_path.glob("*.tmp"))


def _validate(out, *only):
    """`orepass validate --quick [--only ...]` in a subprocess; its validation.json."""
    args = ["--only", ",".join(only)] if only else []
    proc = subprocess.run([sys.executable, "-m", "orepass_app.cli", "validate", "--quick",
                           *args, "--out", str(out)], capture_output=True, text=True,
                          timeout=3600)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    return proc, json.loads((out / "validation.json").read_text())


def test_validate_cli_writes_a_report_whose_verdicts_follow_from_its_numbers(tmp_path):
    """The command end to end on the fastest check (contact, seconds): the exit code says
    whether all pass, the report lists each verdict, and the contact coefficients pass. The
    other engine-configuration checks are covered by tests/test_physics.py (convergence) and
    tests/test_validation_janssen.py (saturation); the whole quick suite is the slow test
    below (18 minutes on an idle 2-core machine)."""
    proc, data = _validate(tmp_path, "contact")
    assert {c["name"].split(".")[0] for c in data["checks"]} == {"contact"}
    assert (proc.returncode == 0) == all(c["passed"] for c in data["checks"])
    md = (tmp_path / "validation.md").read_text()
    for c in data["checks"]:
        assert c["passed"] == verdict_from_numbers(c), c["name"]
        assert f"| {c['verdict']} | " in md and f"(`{c['name']}`)" in md
    failing = [f"{c['name']}: {c['measured']} not in {c['band']}" for c in data["checks"]
               if not c["passed"]]
    assert not failing, failing


@pytest.mark.slow
def test_quick_suite_verdicts_follow_from_their_numbers(tmp_path):
    """`orepass validate --quick` runs every check; each verdict matches its number and band;
    the engine-configuration checks (contact coefficients per pair, convergence at the default
    settings, Janssen saturation) pass."""
    proc, data = _validate(tmp_path)
    names = {c["name"].split(".")[0] for c in data["checks"]}
    assert set(suite.CHECKS) <= names
    crashed = [f"{c['name']}: {c['notes']}" for c in data["checks"] if c["name"].endswith(".error")]
    assert not crashed, crashed           # a check that raised is a bug, not a measurement
    for c in data["checks"]:
        assert c["passed"] == verdict_from_numbers(c), c["name"]
        assert c["verdict"] == ("pass" if c["passed"] else "FAIL")
    assert (proc.returncode == 0) == all(c["passed"] for c in data["checks"])
    md = (tmp_path / "validation.md").read_text()
    for c in data["checks"]:
        assert f"| {c['verdict']} | " in md and f"(`{c['name']}`)" in md
    engine = [c for c in data["checks"] if c["name"].startswith(MUST_PASS)]
    assert len(engine) >= 3
    failing = [f"{c['name']}: {c['measured']} not in {c['band']}" for c in engine
               if not c["passed"]]
    assert not failing, failing


class _Stop(Exception):
    pass


# beverloo (a 28 s bed fill comes first) and angular (heaps first, and it reports a check
# that raised as failed) take the same ctx.run_settings(); these three stop in seconds
@pytest.mark.parametrize("check", ["convergence", "clogging", "table2"])
def test_every_scenario_run_of_a_check_goes_through_the_validation_cache(check, tmp_path,
                                                                          monkeypatch):
    """So an interrupted `orepass validate` started again reuses its finished runs: each
    check's runs reach run_jobs with the context's cache (stopped there, nothing is run), and
    through the context, which shows their progress."""
    import importlib

    from orepass_app.runs import executors
    from orepass_app.runs.cache import RunCache

    module = importlib.import_module(f"orepass_app.validation.{check}")
    seen = []

    def capture(jobs, settings, *args, **kwargs):
        seen.append(settings)
        raise _Stop

    assert not hasattr(module, "run_jobs"), "a check's runs go through ctx.run_jobs"
    monkeypatch.setattr(executors, "run_jobs", capture)
    cache = RunCache(tmp_path / "cache")
    ctx = Context(quick=True, out_dir=tmp_path, workers=1, cache=cache)
    with pytest.raises(_Stop):
        module.run(ctx)
    assert seen and all(s.cache is cache and s.processes == 1 for s in seen)


def test_a_checks_runs_are_counted_as_they_finish_cached_ones_as_such(tmp_path):
    """validate's progress: Context.run_jobs hands every finished run to the watcher's
    RunTrack (what prints runs done of the total and the time left), once each, in a batch
    of the jobs' size; the same jobs again come from the cache and say so."""
    from contextlib import contextmanager

    from orepass_app.engine.scenario import load_scenario
    from orepass_app.runs.cache import RunCache
    from orepass_app.runs.executors import Job
    from orepass_app.shipped import resolve_scenario
    from orepass_app.study.watch import RunTrack, Watcher

    batches = []

    class Recorder(Watcher):
        @contextmanager
        def runs(self, total, label="", cases=None):
            seen = []
            batches.append((label, total, seen))
            yield RunTrack(on_run=lambda result, cached=False: seen.append(
                (result.seed, cached)))

    sc = load_scenario(resolve_scenario("test/tiny")).with_overrides(
        particles={"count": 120}, procedure={"flow_time_s": 0.1, "settle_max_s": 0.4})
    ctx = Context(quick=True, out_dir=tmp_path, workers=1, cache=RunCache(tmp_path / "c"),
                  watch=Recorder())
    jobs = [Job(sc, seed) for seed in (1, 2)]
    first = ctx.run_jobs(jobs, "check")
    again = ctx.run_jobs(jobs, "check")
    assert [r.seed for r in first] == [r.seed for r in again] == [1, 2]
    assert [(b[0], b[1]) for b in batches] == [("check", 2), ("check", 2)]
    assert sorted(batches[0][2]) == [(1, False), (2, False)]
    assert sorted(batches[1][2]) == [(1, True), (2, True)]
