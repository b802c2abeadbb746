"""The run cache: a second run of a study simulates nothing; a damaged entry is recomputed;
any change to what determines a run misses; the CLI manages it."""

from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.effects import EffectSpec
from orepass_app.runs.cache import RunCache, job_key
from orepass_app.runs.ensemble import run_study
from orepass_app.runs.float_kind import float_kind
from orepass_app.runs.settings import RunSettings
from orepass_app.engine.scenario import load_scenario
from orepass_app.study.study_file import load_study

USER_EFFECT = Path(__file__).resolve().parent.parent / "docs" / "examples" / "fluid_drag.py"
STUDY = '[study]\nname = "c"\nseeds = 2\n[[cases]]\nname = "coarse"\nscenario = "quick/coarse"\n'


def _study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return load_study(path)


def _strip(results):
    out = []
    for r in results:
        d = r.to_json_dict()
        d.pop("wall_time")
        out.append(d)
    return out


def test_second_run_simulates_nothing_and_gives_the_same_results(tmp_path):
    study = _study(tmp_path)
    cache = RunCache(tmp_path / "cache")
    first = run_study(study, RunSettings(workers=2, cache=cache))
    assert (cache.hits, cache.misses) == (0, 2) and len(cache.entries()) == 2
    again = RunCache(tmp_path / "cache")
    done = []
    second = run_study(study, RunSettings(workers=2, cache=again),
                       on_done=lambda *a: done.append(a))
    assert (again.hits, again.misses) == (2, 0) and len(done) == 2
    assert _strip(first["coarse"]) == _strip(second["coarse"])
    assert [r.wall_time for r in first["coarse"]] == [r.wall_time for r in second["coarse"]]


def test_truncated_or_altered_entry_is_detected_and_recomputed(tmp_path):
    study = _study(tmp_path)
    cache = RunCache(tmp_path / "cache")
    first = run_study(study, RunSettings(workers=1, cache=cache))
    a, b = cache.entries()
    a.write_bytes(a.read_bytes()[:200])                     # truncated
    data = bytearray(b.read_bytes())
    data[-10] ^= 0xFF                                       # one byte altered
    b.write_bytes(bytes(data))
    again = RunCache(tmp_path / "cache")
    second = run_study(study, RunSettings(workers=1, cache=again))
    assert again.rejected == 2 and again.hits == 0 and again.misses == 2
    assert _strip(first["coarse"]) == _strip(second["coarse"])
    assert RunCache(tmp_path / "cache").get(job_key(study.cases[0].scenario, 1, None))


def test_any_change_misses_the_cache(tmp_path):
    sc = load_scenario("scenarios/quick/coarse.toml")
    base = job_key(sc, 1, None)
    variants = [job_key(sc, 2, None), job_key(sc, 1, 0.5),
                job_key(sc.with_overrides(material={"friction_wall": 0.69}), 1, None),
                job_key(sc.with_overrides(solver={"iterations": 21}), 1, None),
                job_key(dataclasses.replace(sc, effects=(EffectSpec.of("cohesion",
                                                                       {"gamma": 0.1}),)),
                        1, None),
                job_key(dataclasses.replace(sc, effects=(EffectSpec.of("cohesion",
                                                                       {"gamma": 0.1000001}),)),
                        1, None),
                job_key(sc, 1, None, (str(USER_EFFECT),))]
    assert len({base, *variants}) == 1 + len(variants)
    assert job_key(dataclasses.replace(sc, source="/elsewhere/coarse.toml"), 1, None) == base


def test_the_cpu_kind_is_part_of_a_runs_identity():
    """The same run on a machine whose numpy takes other float64 loops (AVX-512 or not) has
    other last digits: its key differs; this machine's kind is the default."""
    sc = load_scenario("scenarios/quick/coarse.toml")
    assert job_key(sc, 1, None) == job_key(sc, 1, None, kind=float_kind())
    assert job_key(sc, 1, None, kind="x86_64 X86_V3") != job_key(
        sc, 1, None, kind="x86_64 X86_V3+X86_V4+AVX512_ICL")


def test_the_cpu_kind_is_what_numpy_dispatches_to():
    """numpy told to leave out its widest SIMD target (as on a CPU without it) is another
    kind; the architecture leads the name."""
    here = float_kind()
    assert here.split(" ")[0] == platform.machine()
    used = here.split(" ", 1)[1]
    if used == "baseline":
        pytest.skip("numpy dispatches to no SIMD target here")
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=used.split("+")[-1])
    out = subprocess.run([sys.executable, "-c", "from orepass_app.runs.float_kind import "
                          "float_kind; print(float_kind())"], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() != here and out.stdout.startswith(platform.machine())


def test_cache_info_and_clear(tmp_path, monkeypatch):
    monkeypatch.setenv("OREPASS_CACHE_DIR", str(tmp_path / "c"))
    run_study(_study(tmp_path), RunSettings(workers=1, cache=RunCache()))
    res = CliRunner().invoke(cli.app, ["cache", "info"])
    assert res.exit_code == 0 and "2 runs" in res.output and str(tmp_path / "c") in res.output
    res = CliRunner().invoke(cli.app, ["cache", "clear"])
    assert res.exit_code == 0 and "2 runs deleted" in res.output
    assert RunCache().entries() == []


def test_a_run_that_fails_for_physics_is_reported_and_the_rest_goes_on(tmp_path, monkeypatch):
    from orepass_app.runs import job as runner
    from orepass_app.errors import PhysicsError

    real = runner.run

    def flaky(scenario, seed, **kw):
        if seed == 2:
            raise PhysicsError(f"{scenario.name} (seed {seed}): particle 7 left the walls")
        return real(scenario, seed, **kw)

    monkeypatch.setattr(runner, "run", flaky)
    study = _study(tmp_path)
    failures = []
    cache = RunCache(tmp_path / "cache")
    out = run_study(study, RunSettings(workers=1, cache=cache), seeds=3, failures=failures)
    assert [r.seed for r in out["coarse"]] == [1, 3]
    assert [(f.scenario, f.seed) for f in failures] == [("quick/coarse", 2)]
    assert "left the walls" in failures[0].error
    assert len(cache.entries()) == 2                    # a failure is never cached


def test_sweep_runs_a_grid_and_reuses_the_cache(tmp_path):
    import json

    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    args = ["sweep", str(path), "--param", "material.friction_wall=0.3:0.7:2", "--seeds", "2",
            "--json"]
    res = CliRunner().invoke(cli.app, args)
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)["rows"]
    assert [r["point"]["material.friction_wall"] for r in rows] == [0.3, 0.7]
    slow, fast = rows[1]["flow_velocity"], rows[0]["flow_velocity"]
    assert fast > slow                  # less wall friction: the plug slides out faster
    cache = RunCache()
    before = len(cache.entries())
    assert CliRunner().invoke(cli.app, args).exit_code == 0
    assert len(cache.entries()) == before      # the second sweep simulated nothing new


@pytest.mark.parametrize("param, expected", [
    ("cohesion.gamma=0:9:3", "leaves the physical range [0, 0.3]"),
    ("material.density=1:2:2", "not a material field to sweep"),
    ("magic.x=0:1:2", "not an effect parameter"),
    ("cohesion.gamma=0:0.1", "expected NAME=a:b:n"),
])
def test_sweep_bad_param_is_one_line(tmp_path, param, expected):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    res = CliRunner().invoke(cli.app, ["sweep", str(path), "--param", param])
    assert res.exit_code == 2 and expected in res.output, res.output


def test_the_cache_key_covers_the_code_that_decides_a_run_and_not_the_cli():
    """Every package module the engine and the effects import is in the key's code digest
    (a change there must invalidate cached runs); the CLI, the study layer and the recordings
    are not (an edit of a help text threw away every cached run)."""
    import ast

    from orepass_app.runs.cache import result_code_files

    root = Path(__file__).resolve().parent.parent / "orepass_app"
    covered = {f.relative_to(root).as_posix() for f in result_code_files()}
    for f in [*(root / "engine").glob("*.py"), *(root / "effects").glob("*.py")]:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 2 and node.module:
                mod = node.module.replace(".", "/")
                assert f"{mod}.py" in covered or any(c.startswith(mod + "/") for c in covered), \
                    f"{f.name} imports orepass_app.{node.module}, which the key leaves out"
    assert "engine/simulation.py" in covered and "effects/grain_shape.py" in covered
    assert not any(c.startswith(("cli/", "study/", "recording/")) for c in covered)
