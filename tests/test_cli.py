"""The command line: help with units, the scenario list, a real run's result.json, Ctrl-C.

An interrupted run must never leave a result.json that looks complete: either none, or one
marked "complete": false / "end_reason": "interrupted" (see recording/recorded_run.py).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.engine.scenario_doc import REGENERATE, render

REPO = Path(__file__).resolve().parent.parent
RESULT_KEYS = {"scenario", "seed", "n_particles", "arched", "arch", "flow_velocity", "probes",
               "discharged_mass", "sim_time", "wall_time", "steps"}
# Each option's help must name its unit (or say what kind of value it is).
OPTION_WORDS = {"--flow-time": ["seconds", "> 0"], "--seed": ["integer", ">= 0"],
                "--out": ["directory"], "--variant": ["physical", "pfc_literal", "kg/m3"],
                "--spawn": ["flag"], "--serve": ["flag", "port"], "--quiet": ["flag"],
                "--help": ["help"], "--quick": ["flag", "minutes"],
                "--only": ["comma-separated"], "--workers": ["count", "0 = one per core"],
                "--measurements": ["path", "CSV"], "--seeds": ["integer", ">= 1"],
                "--json": ["flag", "JSON"], "--rows": ["count", "0 = all"],
                "--effects-module": ["path", "scenario file"], "--hide": ["EFFECT:param=value"],
                "--noise": ["fraction", "0-1"], "--candidates": ["comma-separated"],
                "--effect": ["EFFECT", "bounds"], "--free": ["comma-separated", "friction_wall"],
                "--max-evals": ["count", ">= 2"], "--no-cache": ["flag", "cache"],
                "--executor": ["local", "dask"], "--address": ["tcp://", "scheduler"],
                "--param": ["NAME=FROM:TO:N", "material.friction_wall"],
                "--ratios": ["D/d", "comma-separated", "[2, 12]"],
                "--angularities": ["comma-separated", "[0, 1]"],
                "--no-recording": ["flag"], "--bind": ["IP address", "127.0.0.1"],
                "--verbose": ["flag"], "--web-port": ["port", "1-65535"],
                "--grpc-port": ["port", "1-65535"], "--memory-limit": ["75%", "4GB"],
                "--vtk": ["flag", "ParaView"], "--format": ["table", "json", "csv", "parquet"],
                "--fail-on-disagreement": ["flag", "code 3"], "--csv": ["path", "CSV"],
                "--limits": ["auto", "all", "none"],
                "--screen": ["flag", "half the seeds", "On by default", "30 BIC", "2 of 17"],
                "--reuse-settle": ["flag", "settled", "full path"],
                "--new-cases": ["flag", "opening", "new runs"],
                "--search": ["bracket", "surface", "half the seeds", "README"]}


def _flat(text: str) -> str:
    """Help text without rich's box drawing and line breaks."""
    for ch in "│╭╮╰╯─┃━":
        text = text.replace(ch, " ")
    return " ".join(text.split())


@pytest.mark.parametrize("command", [[], ["run"], ["demo"], ["scenarios"], ["validate"]])
def test_help_exits_0_and_lists_options(command, orepass):
    proc = orepass(*command, "--help")
    assert proc.returncode == 0, proc.stderr
    flat = _flat(proc.stdout)
    assert "Usage" in flat
    group = typer.main.get_command(cli.app)
    cmd = group.commands[command[0]] if command else group
    for param in cmd.params:
        for name in param.opts:
            if name.startswith("--"):
                assert name in flat, f"{name} missing from {command} --help"
    if command == ["run"]:
        assert "seconds" in flat and "SCENARIO" in flat


def test_every_option_help_says_its_unit():
    group = typer.main.get_command(cli.app)
    for name, cmd in group.commands.items():
        assert cmd.help, f"{name} has no help"
        for param in cmd.params:
            if param.param_type_name == "argument":
                assert param.help, f"{name} {param.name} has no help"
                continue
            opt = param.opts[0]
            assert opt in OPTION_WORDS, f"`{name} {opt}` is new: add its unit words to the test"
            for word in OPTION_WORDS[opt]:
                assert word in (param.help or ""), f"`{name} {opt}` help lacks {word!r}"


def test_rendered_help_shows_what_the_source_says(orepass):
    """Rich reads help text as markup: `:b:` became an emoji (sweep's `a:b:n`) and
    `[[effects]]` a style tag (orepass effects printed "add under []"). The texts as printed."""
    import re

    emoji = re.compile("[\U0001F100-\U0001FAFF\u2600-\u27BF]")
    from typer.testing import CliRunner

    runner = CliRunner()
    for name in typer.main.get_command(cli.app).commands:
        res = runner.invoke(cli.app, [name, "--help"])
        assert res.exit_code == 0 and not emoji.search(res.stdout), (name, res.stdout)
    assert "NAME=FROM:TO:N" in _flat(runner.invoke(cli.app, ["sweep", "--help"]).stdout)
    assert "add under [[effects]] in a scenario" in orepass("effects").stdout


def test_scenarios_lists_shipped(orepass):
    proc = orepass("scenarios")
    assert proc.returncode == 0, proc.stderr
    for name in ("test/tiny", "lopes2019/gravel1"):
        assert name in proc.stdout


def test_run_tiny_writes_result_json(orepass, tmp_path):
    out = tmp_path / "out"
    proc = orepass("run", REPO / "scenarios/test/tiny.toml", "--out", out, "--quiet",
                   "--flow-time", "0.3")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                       # --quiet: no progress bar
    assert len(proc.stdout.strip().splitlines()) == 1, proc.stdout
    result = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(result), RESULT_KEYS - set(result)
    assert result["scenario"] == "test/tiny" and result["seed"] == 1
    assert result["complete"] is True and result["end_reason"] != "interrupted"
    assert result["flow_time"] == pytest.approx(0.3, abs=1e-3)
    assert sorted(p.name for p in out.iterdir()) == ["discharge.csv", "probes.csv",
                                                     "recording.rrd", "result.json"]
    assert (out / "recording.rrd").stat().st_size > 0


def test_sigint_mid_run_leaves_no_complete_looking_result(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text('{"complete": true}')     # stale: must not survive
    proc = subprocess.Popen(
        [sys.executable, "-m", "orepass_app.cli", "run", "lopes2019/gravel1", "--out", out,
         "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # a shell's background job ignores SIGINT and Python keeps that: restore the default
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    from rrd_tools import wait_for_step_loop

    wait_for_step_loop(out, proc)             # mid-run: frames are being recorded
    assert proc.poll() is None, "the run ended before the interrupt; use a longer scenario"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "Traceback" not in stdout + stderr, stderr
    assert "interrupted" in stderr
    if (out / "result.json").exists():
        result = json.loads((out / "result.json").read_text())
        assert result["complete"] is False and result["end_reason"] == "interrupted"
    from rrd_tools import assert_interrupted_output_sound

    assert_interrupted_output_sound(out)


# -- interrupts at chosen places, in process -----------------------------------------------

def _invoke(out: Path, *extra: str):
    return CliRunner().invoke(cli.app, ["run", "test/tiny", "--out", str(out), "--quiet",
                                        "--flow-time", "0.2", *extra])


def _interrupt(*_args, **_kwargs):
    raise KeyboardInterrupt


def test_interrupt_in_recorder_setup_writes_no_result(tmp_path, monkeypatch):
    from orepass_app.recording import run_recording as record
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text('{"complete": true}')
    monkeypatch.setattr(record.RerunRecorder, "__init__", _interrupt)
    res = _invoke(out)
    assert res.exit_code == 130, res.output
    assert "no result.json" in res.output
    assert not (out / "result.json").exists()


def test_interrupt_in_recorder_start_closes_recording(tmp_path, monkeypatch):
    from orepass_app.recording import run_recording as record
    closed = []
    real_close = record.RerunRecorder.close
    monkeypatch.setattr(record.RerunRecorder, "start", _interrupt)
    monkeypatch.setattr(record.RerunRecorder, "close",
                        lambda self: (closed.append(True), real_close(self)))
    res = _invoke(tmp_path)
    assert res.exit_code == 130, res.output
    assert closed == [True]
    assert not (tmp_path / "result.json").exists()


@pytest.mark.parametrize("phase", ["settle", "flow"])
def test_interrupt_in_step_loop_marks_result_incomplete(phase, tmp_path, monkeypatch):
    from orepass_app.engine import simulation as simulate
    if phase == "settle":
        monkeypatch.setattr(simulate.Simulation, "settle", _interrupt)
    else:
        def flow(self, cap):
            self.end_reason = "time_cap"
            raise KeyboardInterrupt
        monkeypatch.setattr(simulate.Simulation, "flow", flow)
    res = _invoke(tmp_path)
    assert res.exit_code == 130, res.output
    result = json.loads((tmp_path / "result.json").read_text())   # valid JSON, no inf/nan
    assert result["complete"] is False and result["end_reason"] == "interrupted"
    assert not list(tmp_path.glob("*.tmp"))


def test_write_json_atomic_cleans_up(tmp_path, monkeypatch):
    from orepass_app.recording.atomic import write_json_atomic

    path = tmp_path / "r.json"
    write_json_atomic(path, {"a": float("inf"), "b": [float("nan"), 1.5]})
    assert json.loads(path.read_text()) == {"a": None, "b": [None, 1.5]}

    def broken_replace(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_json_atomic(tmp_path / "s.json", {"a": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_console_script_errors_are_one_line(tmp_path):
    script = Path(sys.executable).parent / "orepass"
    if not script.exists():
        pytest.skip("orepass console script not installed next to this python")
    proc = subprocess.run([str(script), "run", "test/tiny", "--seed", "-1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--seed" in proc.stderr


def test_format_reference_is_current():
    committed = (REPO / "docs" / "scenario-format.md").read_text(encoding="utf-8")
    assert committed == render(), (
        f"docs/scenario-format.md is stale; regenerate it with `{REGENERATE}`")


def test_format_example_is_a_valid_scenario_equal_to_tiny(tmp_path):
    from orepass_app.engine.scenario_doc import example
    from orepass_app.engine.scenario import load_scenario
    path = tmp_path / "example.toml"
    path.write_text(example())
    tiny = load_scenario(REPO / "scenarios/test/tiny.toml")
    assert load_scenario(path) == dataclasses.replace(tiny, source=str(path))
    # the commented-out [[probes]] block is valid too
    uncommented = "\n".join(line[2:] if line.startswith("# [[probes]]") or
                            line.startswith(("# id =", "# x_mm =", "# y_mm =")) else line
                            for line in example().splitlines())
    path.write_text(uncommented)
    assert len(load_scenario(path).probes) == 1


def test_demo_stops_at_an_interrupted_case(tmp_path, monkeypatch):
    calls = []

    def fake_recorded_run(name, seed, out_dir, **kwargs):
        calls.append(name)
        return type("R", (), dict(arched=False, end_reason="interrupted", complete=False,
                                  flow_velocity=None, discharged_mass=0.0, wall_time=0.0))()
    from orepass_app.study import demo
    monkeypatch.setattr(demo, "recorded_run", fake_recorded_run)
    res = CliRunner().invoke(cli.app, ["demo", "--out", str(tmp_path)])
    assert res.exit_code == 130, res.output
    assert calls == ["lopes2019/gravel2"]


def test_scenarios_reports_a_broken_shipped_file(tmp_path, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text("[particles]\ncount = 0\n")
    good = [("test/tiny", REPO / "scenarios/test/tiny.toml"), ("x/bad", bad)]
    from orepass_app.cli import scenarios
    monkeypatch.setattr(scenarios, "shipped_paths", lambda: iter(good))
    res = CliRunner().invoke(cli.app, ["scenarios"])
    assert res.exit_code == 2
    assert "test/tiny" in res.output and f"{bad}: particles" in res.output
