"""Command-line conventions a script relies on: --quiet/--verbose on every command, shell
completion, --format for the tables, an exit code that says "the model fails the data",
--out a folder everywhere (synth's file is --csv)."""

from __future__ import annotations

import csv
import io
import warnings

import pytest
import typer
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.cli.base import EXIT_DISAGREES
from orepass_app.cli.formats import chosen_format
from orepass_app.cli.synth import synth_target
from orepass_app.errors import InputError
from study_tools import study_with_measurements


def _commands():
    """(path, click command) of every command, the cache subcommands included."""
    group = typer.main.get_command(cli.app)
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            for sub, c in command.commands.items():
                yield f"{name} {sub}", c
        else:
            yield name, command


def test_every_command_takes_quiet_and_verbose():
    names = []
    for path, command in _commands():
        opts = {o for p in command.params for o in p.opts}
        assert {"--quiet", "-q", "--verbose", "-v"} <= opts, path
        names.append(path)
    assert {"run", "compare", "diagnose", "calibrate", "synth", "sweep", "validate",
            "cache info"} <= set(names)


def test_quiet_and_verbose_together_is_a_usage_error():
    res = CliRunner().invoke(cli.app, ["cache", "info", "-q", "-v"])
    assert res.exit_code == 2 and "exclude each other" in res.stderr


def test_shell_completion_script_is_offered():
    res = CliRunner().invoke(cli.app, ["--show-completion", "bash"], prog_name="orepass")
    assert res.exit_code == 0 and "complete" in res.output and "orepass" in res.output


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A one-case study on test/tiny (2 seeds) and its own measurements, plus a copy whose
    flow velocities are tripled: data the model must fail."""
    tmp = tmp_path_factory.mktemp("conv")
    study, meas = study_with_measurements(tmp, name="conv", seeds=2)
    rows = list(csv.reader(io.StringIO(meas.read_text())))
    head = next(i for i, r in enumerate(rows) if r and r[0] == "case")
    q, v = rows[head].index("quantity"), rows[head].index("value")
    for r in rows[head + 1:]:
        if r and r[q] == "flow_velocity":
            r[v] = str(3 * float(r[v]))
    bad = tmp / "bad.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return study, meas, bad


def test_compare_exit_code_tells_a_failing_model_only_when_asked(tiny, orepass):
    study, meas, bad = tiny
    args = ["compare", str(study), "--workers", "1", "-q"]
    # the real process's exit code (OrepassApp's own exit path), then the rest in-process
    failing = orepass(*args, "--measurements", bad, "--fail-on-disagreement")
    assert failing.returncode == EXIT_DISAGREES, failing.stderr
    assert "fails" in failing.stdout                                    # the table still shows
    ran = CliRunner().invoke(cli.app, [*args, "--measurements", str(bad)])
    assert ran.exit_code == 0, ran.output                               # ran fine
    agreeing = CliRunner().invoke(cli.app, [*args, "--measurements", str(meas),
                                            "--fail-on-disagreement"])
    assert agreeing.exit_code == 0, agreeing.output


def test_diagnose_csv_rows_and_its_exit_code(tiny):
    study, meas, bad = tiny
    res = CliRunner().invoke(cli.app, ["diagnose", str(study), "--measurements", str(meas),
                                       "--workers", "1", "--format", "csv", "--candidates",
                                       "air_drag", "--fail-on-disagreement", "-q",
                                       "--limits", "none"])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(io.StringIO(res.stdout)))
    assert [r["effect"] for r in rows] == ["(baseline)"]        # nothing missing: no fits
    assert res.stderr == ""


def test_verbose_says_each_run_and_quiet_says_nothing(tiny):
    study, meas, _ = tiny
    args = ["compare", str(study), "--measurements", str(meas), "--workers", "1"]
    loud = CliRunner().invoke(cli.app, [*args, "-v"])
    assert loud.exit_code == 0, loud.output
    assert loud.stderr.count("test/tiny seed ") == 2       # one line per run of the 2 seeds
    quiet = CliRunner().invoke(cli.app, [*args, "-q"])
    assert quiet.exit_code == 0 and quiet.stderr == "" and "score" in quiet.stdout


def test_parquet_to_a_terminal_is_refused(monkeypatch):
    monkeypatch.setattr("sys.stdout.isatty", lambda: True)
    with pytest.raises(InputError, match="parquet is binary"):
        chosen_format("parquet", False)
    assert chosen_format("table", True) == "json"            # --json is --format json
    with pytest.raises(InputError, match="not one of table, json, csv, parquet"):
        chosen_format("xlsx", False)


def test_synth_out_is_a_folder_and_csv_names_the_file(tmp_path):
    assert synth_target(tmp_path / "d", None) == tmp_path / "d" / "measurements.csv"
    assert (tmp_path / "d").is_dir()
    assert synth_target(None, tmp_path / "x.csv") == tmp_path / "x.csv"
    with pytest.raises(InputError, match="one of them"):
        synth_target(None, None)
    with warnings.catch_warnings(record=True) as caught:        # the old use still works
        warnings.simplefilter("always")
        assert synth_target(tmp_path / "old.csv", None) == tmp_path / "old.csv"
    assert any("use --csv" in str(w.message) for w in caught)


def test_a_bad_viewer_memory_limit_is_one_line(tmp_path):
    res = CliRunner().invoke(cli.app, ["run", "test/tiny", "--out", str(tmp_path / "r"),
                                       "--memory-limit", "lots"])
    assert res.exit_code == 2 and "--memory-limit" in res.stderr
    assert not (tmp_path / "r").exists()
