"""`--serve` on the commands that write recordings after their runs (demo, compare, diagnose,
calibrate): once the files are whole, the Rerun web viewer serves them on --bind until Ctrl-C.

Why after, not live as `orepass run --serve` streams: these recordings are written at the end
(compare reruns one seed per case into compare.rrd; diagnose and calibrate log their
evaluations), so a browser opened during the runs would see nothing. The ports and the address
are checked before the runs start, so a busy port costs no minutes of work.
"""

from __future__ import annotations

import inspect
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from ..errors import InputError
from .base import exit_codes
from ..recording.viewer_process import GRPC_PORT, WEB_PORT
from .option_groups import keyword, with_signature

WebPort = Annotated[int, typer.Option(
    "--web-port", min=1, max=65535, help="The web viewer's port with --serve (1-65535).")]
GrpcPort = Annotated[int, typer.Option(
    "--grpc-port", min=1, max=65535, help="The recording's gRPC port with --serve (1-65535).")]
Bind = Annotated[str, typer.Option(
    "--bind", help="The address --serve listens on (an IP address; default 127.0.0.1: this "
                   "machine only; 0.0.0.0: every network interface, so anyone who reaches "
                   "this machine can watch).")]

_OPTIONS = (
    keyword("serve", False, Annotated[bool, typer.Option(
        "--serve", help="When the recordings are written, serve them in the Rerun web viewer on "
                        "http://127.0.0.1:9090 (--web-port; gRPC on --grpc-port, 9876), "
                        "listening on --bind only, until Ctrl-C (flag).")]),
    keyword("web_port", WEB_PORT, WebPort),
    keyword("grpc_port", GRPC_PORT, GrpcPort),
    keyword("bind", "127.0.0.1", Bind),
)


@dataclass(frozen=True)
class ServeRequest:
    """Where the finished recordings will be served; checked when the command starts."""

    bind: str
    web_port: int
    grpc_port: int

    @classmethod
    def checked(cls, bind: str, web_port: int, grpc_port: int) -> "ServeRequest":
        from ..recording.viewer_process import check_bind, port_free

        bind = check_bind(bind)
        if web_port == grpc_port:
            raise InputError("", "--grpc-port", f"{grpc_port} is --web-port too: the viewer's "
                                                f"page and the recording need two ports")
        for option, port in (("--web-port", web_port), ("--grpc-port", grpc_port)):
            if not port_free(port, bind):
                raise InputError("", option, f"port {port} is already in use (another viewer "
                                             f"or run?); stop it or choose another (1-65535)")
        return cls(bind, web_port, grpc_port)

    def files(self, paths) -> None:
        """Serve the recordings `paths` (the ones that exist) until Ctrl-C or the viewer ends."""
        from ..recording.viewer_process import serve_recording_files, stop

        existing = [Path(p) for p in paths if Path(p).is_file()]
        if not existing:
            typer.echo("--serve: no recording was written, nothing to serve", err=True)
            return
        with exit_codes():
            proc, url = serve_recording_files(existing, self.bind, self.web_port,
                                              self.grpc_port)
        # started with SIGINT ignored (a shell's background job), Ctrl-C cannot stop us: say
        # what can, rather than promise a Ctrl-C that does nothing
        stop_how = ("press Ctrl-C to stop" if signal.getsignal(signal.SIGINT) is not
                    signal.SIG_IGN else f"Ctrl-C is ignored here; stop with kill {os.getpid()}")
        typer.echo(f"serving {len(existing)} recording(s) at {url} ; {stop_how}", err=True)
        try:
            while proc.poll() is None:
                time.sleep(0.5)
            typer.echo(f"the web viewer stopped (code {proc.returncode})", err=True)
        except KeyboardInterrupt:
            pass
        finally:
            stop(proc)


def needs_out(serve: ServeRequest | None, out_dir) -> None:
    """compare and diagnose write their recording only with --out: --serve needs one."""
    if serve is not None and out_dir is None:
        raise InputError("", "--serve", "needs --out DIR: the recording to serve is written "
                                        "there")


def with_serve(command):
    """Decorator: --serve, --web-port, --grpc-port and --bind added to the command, which gets
    `serve`: a checked ServeRequest with --serve, else None (checked before any run)."""
    own = [p for name, p in inspect.signature(command, eval_str=True).parameters.items()
           if name != "serve"]

    def with_serve_request(*args, serve: bool = False, web_port: int = WEB_PORT,
                           grpc_port: int = GRPC_PORT, bind: str = "127.0.0.1", **kwargs):
        request = None
        if serve:
            with exit_codes():
                request = ServeRequest.checked(bind, web_port, grpc_port)
        return command(*args, serve=request, **kwargs)

    return with_signature(with_serve_request, command, own + list(_OPTIONS))
