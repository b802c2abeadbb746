"""`--serve` on demo, compare, diagnose and calibrate: the written recordings in the web viewer.

The ports and the address are checked before any run (a busy port costs no minutes); once the
recordings are written, the `rerun` executable serves them on --bind only (read from the
kernel, as test_network_bind does) until Ctrl-C, and stops with the command.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
import urllib.request

import pytest
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.recording import viewer_process
from study_tools import CLI, study_with_measurements
from test_network_bind import _free_port, _wait_listening, listening

needs_rerun = pytest.mark.skipif(viewer_process.viewer_executable() is None,
                                 reason="no rerun executable")


def _page(port: int) -> str:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as reply:
        assert reply.status == 200
        return reply.read().decode(errors="replace")


@pytest.mark.parametrize("command", ["demo", "compare", "diagnose", "calibrate"])
def test_every_command_that_writes_a_recording_takes_serve(command):
    res = CliRunner().invoke(cli.app, [command, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for option in ("--serve", "--web-port", "--grpc-port", "--bind"):
        assert option in res.output, (command, option)


def test_a_busy_port_stops_the_command_before_any_run(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text('[study]\nname = "s"\nseeds = 1\n[[cases]]\nname = "tiny"\n'
                     'scenario = "test/tiny"\n')
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = CliRunner().invoke(cli.app, ["calibrate", str(study), "--effect", "air_drag",
                                           "--out", str(tmp_path / "out"), "--serve",
                                           "--web-port", str(port)])
    assert res.exit_code == 2, res.output
    assert f"--web-port: port {port} is already in use" in res.output
    assert not (tmp_path / "out").exists(), "a run started although the port was busy"


@pytest.mark.parametrize("args, words", [
    (["--web-port", "9000", "--grpc-port", "9000"], "--grpc-port: 9000 is --web-port too"),
    (["--bind", "localhost:1"], "--bind: 'localhost:1' is not an IP address"),
])
def test_bad_serve_options_are_one_line(tmp_path, args, words):
    res = CliRunner().invoke(cli.app, ["compare", "quick", "--out", str(tmp_path / "o"),
                                       "--serve", *args])
    assert res.exit_code == 2 and words in res.output, res.output


def test_serve_without_a_recording_folder_is_refused(tmp_path):
    res = CliRunner().invoke(cli.app, ["compare", "quick", "--serve"])
    assert res.exit_code == 2 and "--serve: needs --out" in res.output, res.output


@needs_rerun
def test_written_recordings_are_served_on_loopback_and_stop_with_the_server(tmp_path):
    import rerun as rr

    rrd = tmp_path / "a.rrd"
    rec = rr.RecordingStream("orepass_test")
    rec.save(str(rrd))
    rec.log("grains", rr.Points2D([[0.0, 0.0], [0.1, 0.2]], radii=0.01))
    rec.flush()
    rec.disconnect()
    web, grpc = _free_port(), _free_port()
    proc, url = viewer_process.serve_recording_files([rrd], "127.0.0.1", web, grpc)
    try:
        assert _wait_listening(web) == {"127.0.0.1"}, listening(web)
        assert _wait_listening(grpc) == {"127.0.0.1"}, listening(grpc)
        assert "<html" in _page(web).lower()
        assert url == (f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"
                       f"{grpc}%2Fproxy")
    finally:
        viewer_process.stop(proc)
    assert proc.poll() is not None and not listening(web) and not listening(grpc)


@needs_rerun
def test_compare_serves_its_recording_until_ctrl_c(tmp_path):
    study, meas = study_with_measurements(tmp_path, name="served", seeds=1)
    web, grpc = _free_port(), _free_port()
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, "compare", str(study), "--measurements", str(meas), "--out",
                             str(out), "--workers", "1", "--serve", "--web-port", str(web),
                             "--grpc-port", str(grpc)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, OREPASS_CACHE_DIR=str(tmp_path / "c1")),
                            # a test runner started as a shell's background job ignores
                            # SIGINT, and so would the child: Ctrl-C back to its default
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line, deadline = "", time.monotonic() + 240
        while "serving" not in line and time.monotonic() < deadline and proc.poll() is None:
            line = proc.stderr.readline()
        assert "serving 1 recording(s) at http://127.0.0.1:" in line, (line, proc.poll())
        assert (out / "compare.rrd").is_file() and (out / "compare.json").is_file()
        assert _wait_listening(web) == {"127.0.0.1"}
        assert "<html" in _page(web).lower()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, proc.stderr.read()
    deadline = time.monotonic() + 10
    while listening(web) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not listening(web), "the web viewer outlived the command"
