"""The `rerun` executable, started by orepass with `--bind`, for `--serve` and `--spawn`.

Why not rerun's Python API: in rerun-sdk 0.46.1 (as in 0.41), `rr.serve_web_viewer(web_port,
open_browser, connect_to)` has no address parameter and listens on 0.0.0.0 (every network
interface), and `rr.spawn(port, ...)` starts the viewer without `--bind`, whose default is
0.0.0.0 too. Of the sinks only `rr.GrpcServerSink(bind_ip=...)` takes an address. (0.46's
`rr.Viewer.spawn(extra_args=...)` could pass `--bind` to a native viewer; the web viewer's page
still has no such call.) The `rerun` executable that ships with the SDK takes `--bind` for
both, so orepass starts it itself:

- the web viewer: `rerun --serve-web --bind ADDR --web-viewer-port W URL` serves only the
  viewer's page (given a URL it starts no gRPC server of its own); the data stays in this
  process's `GrpcServerSink`, bound to the same address. It lives as long as this process
  (stopped at exit; on Linux the kernel kills it if this process dies first).
- the native viewer: `rerun --bind ADDR --port P ...`, detached like `rr.spawn`'s: it is the
  user's window and stays open after the run.

Either way a process that does not come up within a few seconds is an InputError naming the
option, not a hang.
"""

from __future__ import annotations

import atexit
import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..errors import InputError

LOCALHOST = "127.0.0.1"
GRPC_PORT, WEB_PORT = 9876, 9090     # rerun's own defaults
START_TIMEOUT_S = 10.0


def viewer_executable() -> str | None:
    """The `rerun` viewer binary itself: the one rerun-sdk ships in `rerun_cli` (the `rerun`
    on PATH is a Python wrapper that runs it as a child, which stopping the wrapper would
    orphan), else `rerun` on PATH or next to this Python (a venv not on PATH)."""
    try:
        import rerun_cli

        bundled = Path(rerun_cli.__file__).with_name("rerun")
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return str(bundled)
    except ImportError:                 # pragma: no cover - a rerun without the CLI wheel
        pass
    found = shutil.which("rerun")
    if found:
        return found
    here = Path(sys.executable).with_name("rerun")
    return str(here) if here.exists() else None


def check_bind(bind: str) -> str:
    """An IP address to listen on, or an InputError naming --bind."""
    try:
        return str(ipaddress.ip_address(bind))
    except ValueError:
        raise InputError("", "--bind", f"'{bind}' is not an IP address (127.0.0.1: this "
                                       f"machine only; 0.0.0.0: every interface)") from None


def connect_host(bind: str) -> str:
    """Where a client on this machine reaches a server bound to `bind`."""
    addr = ipaddress.ip_address(bind)
    if addr.is_unspecified:
        return LOCALHOST if addr.version == 4 else "::1"
    return bind


def url_host(bind: str) -> str:
    host = connect_host(bind)
    return f"[{host}]" if ":" in host else host


def _die_with_parent() -> None:          # pragma: no cover - runs in the child
    """Linux: the kernel kills the child when orepass dies, however it dies."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)      # PR_SET_PDEATHSIG
    except Exception:
        pass


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def _start(cmd: list[str], host: str, port: int, option: str, **popen) -> subprocess.Popen:
    log = tempfile.TemporaryFile()      # the child's stderr: read only if it fails to start
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=log, **popen)
    except OSError as exc:
        log.close()
        raise InputError(option, "viewer", f"could not start {cmd[0]}: "
                                           f"{exc.strerror or exc}") from None
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                log.seek(0)
                err = log.read().decode(errors="replace")
                last = [ln for ln in err.strip().splitlines() if ln.strip()][-1:] or ["-"]
                raise InputError(option, "viewer", f"the Rerun viewer exited at start "
                                                   f"(code {proc.returncode}): {last[0]}")
            if _listening(host, port):
                return proc
            time.sleep(0.1)
        stop(proc)
        raise InputError(option, "viewer", f"the Rerun viewer did not listen on "
                                           f"{host}:{port} within {START_TIMEOUT_S:g} s")
    finally:
        log.close()                     # the child keeps its own descriptor


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)        # its own session: the viewer and any child of it
    except (ProcessLookupError, PermissionError):
        pass


def stop(proc: subprocess.Popen) -> None:
    """End a started viewer process and its children (the viewer may ignore SIGTERM for a
    while: then SIGKILL)."""
    if proc.poll() is None:
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait(timeout=5)


def free_port(bind: str = LOCALHOST) -> int:
    """A port nothing listens on now (the kernel's pick), for a server started next."""
    with socket.socket() as s:
        s.bind((bind, 0))
        return s.getsockname()[1]


def port_free(port: int, bind: str = LOCALHOST) -> bool:
    """Whether a server could listen on `bind`:`port` (and on the loopback and wildcard
    addresses, which a server on the same port elsewhere would hold)."""
    for host in dict.fromkeys((bind, LOCALHOST, "0.0.0.0")):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
            except OSError:
                return False
    return True


def web_viewer_command(exe: str, bind: str, web_port: int, connect_to: str) -> list[str]:
    return [exe, "--serve-web", "--bind", bind, "--web-viewer-port", str(web_port), connect_to]


def file_server_command(exe: str, paths, bind: str, web_port: int,
                        grpc_port: int) -> list[str]:
    return [exe, "--serve-web", *map(str, paths), "--bind", bind, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port)]


def native_viewer_command(exe: str, bind: str, port: int,
                          memory_limit: str = "75%") -> list[str]:
    return [exe, "--bind", bind, "--port", str(port), "--memory-limit", memory_limit,
            "--server-memory-limit", "1GiB", "--hide-welcome-screen", "--expect-data-soon"]


def check_memory_limit(text: str) -> str:
    """A viewer memory limit as rerun reads it: a share of the RAM ("75%", 1-100) or a size
    ("4GB", "512MiB"); an InputError naming --memory-limit otherwise."""
    import re

    t = text.strip()
    pct = re.fullmatch(r"(\d+(?:\.\d+)?)%", t)
    if pct and 0 < float(pct.group(1)) <= 100:
        return t
    if not pct and re.fullmatch(r"\d+(?:\.\d+)?\s*([KMGT]i?B|B)", t, re.IGNORECASE):
        return t.replace(" ", "")
    raise InputError("", "--memory-limit", f"{text!r} is neither a share of the RAM (1-100%, "
                                           f"e.g. 75%) nor a size (e.g. 4GB, 512MiB)")


def serve_web_viewer(bind: str, web_port: int, connect_to: str) -> subprocess.Popen:
    """The web viewer's page on `bind:web_port`, pointed at `connect_to`; stopped at exit."""
    exe = viewer_executable()
    if exe is None:
        raise InputError("--serve", "web viewer", "the `rerun` executable was not found (it "
                                                  "comes with rerun-sdk: pip install "
                                                  "rerun-sdk)")
    proc = _start(web_viewer_command(exe, bind, web_port, connect_to), connect_host(bind),
                  web_port, "--serve", preexec_fn=_die_with_parent, start_new_session=True)
    atexit.register(stop, proc)
    return proc


def serve_recording_files(paths, bind: str, web_port: int,
                          grpc_port: int) -> tuple[subprocess.Popen, str]:
    """Written recordings served by the `rerun` executable itself (its gRPC server holds
    them, its web server the viewer), on `bind` only; returns the process (stopped at exit)
    and the URL that opens them."""
    from urllib.parse import quote

    exe = viewer_executable()
    if exe is None:
        raise InputError("--serve", "web viewer", "the `rerun` executable was not found (it "
                                                  "comes with rerun-sdk: pip install "
                                                  "rerun-sdk)")
    proc = _start(file_server_command(exe, paths, bind, web_port, grpc_port),
                  connect_host(bind), web_port, "--serve", preexec_fn=_die_with_parent,
                  start_new_session=True)
    atexit.register(stop, proc)
    host = url_host(bind)
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return proc, f"http://{host}:{web_port}/?url={quote(proxy, safe='')}"


def spawn_viewer(bind: str, port: int, memory_limit: str = "75%") -> subprocess.Popen:
    """A native viewer listening on `bind:port`, detached: it stays open after the run."""
    exe = viewer_executable()
    if exe is None:
        raise InputError("--spawn", "viewer", "the `rerun` executable was not found (it comes "
                                              "with rerun-sdk: pip install rerun-sdk)")
    return _start(native_viewer_command(exe, bind, port, memory_limit), connect_host(bind),
                  port, "--spawn",
                  start_new_session=True)
