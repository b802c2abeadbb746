"""`orepass run` on a disk that fills up, under a file-size limit, or killed mid-run.

A recording that could not be written is an error (exit 74, one line), not a warning, and
result.json then says `"complete": false`; a result.json that cannot be written leaves the
previous result.json and recording.rrd as they were; a run killed mid-way (SIGKILL: no
handler runs) leaves the previous pair too. Each in a subprocess, in tmp_path: the limit
(RLIMIT_FSIZE, `ulimit -f`) is set in the child only, and Python ignores SIGXFSZ, so a write
past it fails with EFBIG ("File too large") instead of killing the process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EXIT_OUTPUT = 74
OLD_RESULT = '{"scenario": "old", "complete": true}\n'
OLD_RECORDING = b"the previous run's recording\n"


def one_line(proc, code: int, *needles) -> str:
    """Exit `code`, one line on stderr holding every needle, no traceback."""
    err = proc.stderr.strip()
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "\n" not in err and err.startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    for needle in needles:
        assert needle in err, f"{needle!r} not in: {err}"
    return err


def _old_outputs(out: Path) -> None:
    out.mkdir()
    (out / "result.json").write_text(OLD_RESULT)
    (out / "recording.rrd").write_bytes(OLD_RECORDING)


def _limit(size: int):
    def preexec() -> None:
        import resource
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return preexec


def _run(out: Path, *, preexec=None, code: str | None = None, scenario="test/tiny"):
    args = ["run", str(scenario), "--out", str(out), "--quiet", "--flow-time", "0.3"]
    cmd = ([sys.executable, "-c", code, *args] if code
           else [sys.executable, "-m", "orepass_app.cli", *args])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, preexec_fn=preexec,
                          cwd=out.parent)


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.suffix in (".tmp", ".partial"))


def test_a_recording_over_the_file_size_limit_is_an_error_and_not_complete(tmp_path):
    """64 kB: result.json (about 1.5 kB) fits, the recording (hundreds of kB) does not."""
    out = tmp_path / "out"
    _old_outputs(out)
    proc = _run(out, preexec=_limit(64 * 1024))
    one_line(proc, EXIT_OUTPUT, "recording.rrd", "not written", "complete")
    result = json.loads((out / "result.json").read_text())
    assert result["complete"] is False
    assert "recording.rrd" in result["recording_error"]
    assert result["scenario"] == "test/tiny"          # the run's numbers are kept
    assert (out / "recording.rrd").read_bytes() == OLD_RECORDING
    assert _leftovers(out) == []


# the disk fills up just as result.json is written: the limit is set at that moment
FULL_AT_RESULT = """
import resource, sys
from orepass_app.recording import recorded_run
real = recorded_run.write_temp
def full(*args, **kwargs):
    resource.setrlimit(resource.RLIMIT_FSIZE, (100, 100))
    return real(*args, **kwargs)
recorded_run.write_temp = full
from orepass_app.cli import app
app(args=sys.argv[1:], prog_name="orepass")
"""


def test_a_result_json_that_cannot_be_written_keeps_the_previous_pair(tmp_path):
    out = tmp_path / "out"
    _old_outputs(out)
    proc = _run(out, code=FULL_AT_RESULT)
    one_line(proc, EXIT_OUTPUT, "result.json", "cannot be written", "File too large",
             "unchanged")
    assert (out / "result.json").read_text() == OLD_RESULT
    assert (out / "recording.rrd").read_bytes() == OLD_RECORDING
    assert _leftovers(out) == []


def test_a_run_killed_mid_way_leaves_the_previous_recording_and_result(tmp_path, tiny_with):
    """SIGKILL (the OOM killer, a power cut of the process): nothing of orepass runs after
    it, yet the previous pair is whole, because the new recording has its own name."""
    slow = tiny_with("settle_min_s = 0.2", "settle_min_s = 60.0").rename(tmp_path / "slow.toml")
    slow.write_text(slow.read_text().replace("settle_max_s = 1.5", "settle_max_s = 80.0"))
    out = tmp_path / "out"
    _old_outputs(out)
    proc = subprocess.Popen([sys.executable, "-m", "orepass_app.cli", "run", str(slow),
                             "--out", str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        partial = out / "recording.rrd.partial"
        while time.monotonic() < deadline and proc.poll() is None and not (
                partial.exists() and partial.stat().st_size > 0):
            time.sleep(0.2)
        time.sleep(1.0)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert (out / "result.json").read_text() == OLD_RESULT
    assert (out / "recording.rrd").read_bytes() == OLD_RECORDING


OLD_COMPARE_RRD = b"the previous comparison's recording\n"


def test_a_compare_recording_over_the_file_size_limit_is_an_error_and_the_table_is_kept(
        tmp_path):
    """compare's recording (the case's run: hundreds of kB) cannot be written under a 64 kB
    limit, while compare.json (a few kB) can: exit 74 naming compare.rrd, compare.json whole,
    no compare.rrd (the earlier one is stale: it went first) and no .partial left. Before, a
    traceback, and compare.json, written after the recording, was lost."""
    from study_tools import CLI, study_with_measurements

    study, meas = study_with_measurements(tmp_path, name="limit", seeds=1)
    env = dict(os.environ, OREPASS_CACHE_DIR=str(tmp_path / "cache"))
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "compare.rrd").write_bytes(OLD_COMPARE_RRD)
    proc = subprocess.run([*CLI, "compare", study, "--measurements", meas, "--workers", "1",
                           "--out", out], capture_output=True, text=True, timeout=300, env=env,
                          preexec_fn=_limit(64 * 1024))
    assert proc.returncode == EXIT_OUTPUT, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr and "ERROR" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]         # after the progress bar: one line
    assert last.startswith("error: ") and "compare.rrd" in last, proc.stderr
    assert "without rerun's footer" in last and "not renamed" in last, last
    assert json.loads((out / "compare.json").read_text())["rows"]
    assert not (out / "compare.rrd").exists()
    assert _leftovers(out) == []
