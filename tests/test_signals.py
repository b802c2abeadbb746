"""SIGTERM (a batch system's stop, `timeout`, `kill`) does what Ctrl-C does, and exits 143.

In a subprocess, as tests/test_cli.py does for Ctrl-C: a run long enough to be stopped in its
step loop, then SIGTERM; the partial result is kept and marked, the recording is closed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXIT_TERMINATED = 143


def _start(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "orepass_app.cli", *map(str, args)], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
        # the test runner may run with SIGTERM or SIGINT ignored (a shell's background job)
        # or handled: give the child the defaults
        preexec_fn=_default_signals)


def _default_signals() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sigterm_mid_run_keeps_the_partial_result_and_exits_143(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text('{"complete": true}')     # stale: must not survive
    proc = _start("run", "lopes2019/gravel1", "--out", out, "--quiet")
    from rrd_tools import wait_for_step_loop

    wait_for_step_loop(out, proc)                               # mid-run: frames recorded
    assert proc.poll() is None, "the run ended before the signal; use a longer scenario"
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_TERMINATED, (proc.returncode, stderr)
    assert "Traceback" not in stdout + stderr, stderr
    assert "interrupted" in stderr
    result = json.loads((out / "result.json").read_text())
    assert result["complete"] is False and result["end_reason"] == "interrupted"
    from rrd_tools import assert_interrupted_output_sound

    assert_interrupted_output_sound(out)


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for_pool(proc, n: int = 2, seconds: float = 120) -> list[int]:
    """The pids of the command's pool workers, once `n` of them run."""
    deadline = time.monotonic() + seconds
    workers: list[int] = []
    while time.monotonic() < deadline and proc.poll() is None and len(workers) < n:
        workers = _children(proc.pid)
        time.sleep(0.2)
    assert len(workers) >= n and proc.poll() is None, "no pool seen"
    return workers


def _kill_left(pids) -> None:
    """Never leave a test's orphans running."""
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, EXIT_TERMINATED), (signal.SIGINT, 130)])
def test_a_signal_stops_an_ensemble_and_its_workers(tmp_path, sig, code):
    """SIGTERM as Ctrl-C: the parent stops, its pool workers are terminated and reaped."""
    from study_tools import study_with_measurements

    study, meas = study_with_measurements(tmp_path, name="term", seeds=6)
    proc = _start("compare", study, "--measurements", meas, "--workers", "2", "--no-cache",
                  "--out", tmp_path / "cmp")
    workers = _wait_for_pool(proc)
    time.sleep(1.0)
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == code, (proc.returncode, stderr)
        assert "Traceback" not in stdout + stderr, stderr
        time.sleep(1.0)
        assert [w for w in workers if _alive(w)] == [], "pool workers outlived the command"
    finally:
        _kill_left([proc.pid, *workers])


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigterm_stops_validate_at_once_with_its_workers(tmp_path):
    """validate's own pools (drained heaps here; Janssen's columns alike) stop at the signal.
    Before, a `with ProcessPoolExecutor` block waited for every queued heap (about 20 s each)
    before the command could exit."""
    proc = _start("validate", "--quick", "--only", "repose", "--workers", "2", "--out",
                  tmp_path / "v")
    workers = _wait_for_pool(proc)
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        stdout, stderr = proc.communicate(timeout=60)
        waited = time.monotonic() - t0
        assert proc.returncode == EXIT_TERMINATED, (proc.returncode, stderr)
        assert "Traceback" not in stdout + stderr, stderr
        assert waited < 10, f"validate took {waited:.0f} s to stop"
        time.sleep(1.0)
        assert [w for w in workers if _alive(w)] == [], "pool workers outlived the command"
    finally:
        _kill_left([proc.pid, *workers])
