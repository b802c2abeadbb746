"""SIGTERM takes the path Ctrl-C takes, and exits 143 instead of 130; neither is lost.

A batch system, `timeout`, `kill` or a container stop ends a command with SIGTERM, whose
default action kills Python at once: no partial result.json, a recording cut mid-chunk, pool
workers left running. The handler below raises `interrupts.Terminated`, a KeyboardInterrupt,
so every "what Ctrl-C keeps" path (the step loop ending the run early, the result marked
`"complete": false`, the recording closed, the workers terminated) runs unchanged; the exit
code then says which signal it was (128 + 15).

Only the process that installed the handler takes this path: a forked child (a pool worker)
inherits the handler, and there SIGTERM goes back to its default and kills it, which is what
the pool's `terminate()` means.

Both handlers also note the signal (runs/interrupts.py), so an interrupt that Python dropped
(raised inside a `__del__` or a C callback) is raised again when the next run finishes.
"""

from __future__ import annotations

import os
import signal
import threading

from ..runs import interrupts

EXIT_TERMINATED = 128 + signal.SIGTERM

_owner: list[int] = []          # the pid that installed the handler
_replaced: list = []            # the SIGINT handler that `install()` replaced


def _on_sigterm(signum, frame):
    if not _owner or os.getpid() != _owner[0]:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)   # a forked worker: die as asked
        os.kill(os.getpid(), signal.SIGTERM)
        return
    interrupts.note(signum)
    raise interrupts.Terminated(f"signal {signum}")


def _on_sigint(signum, frame):
    interrupts.note(signum)
    raise KeyboardInterrupt


def install() -> None:
    """Take SIGTERM as Ctrl-C in this process, and note both (the main thread only can set
    handlers). A signal the caller chose to ignore stays ignored."""
    interrupts.reset()
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        _replaced[:] = [signal.default_int_handler]
        signal.signal(signal.SIGINT, _on_sigint)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_IGN:
        return
    _owner[:] = [os.getpid()]
    signal.signal(signal.SIGTERM, _on_sigterm)


def uninstall() -> None:
    """At the end of a command run in-process (a test, a notebook): Ctrl-C is Python's
    again and nothing stays noted for the next call."""
    interrupts.reset()
    if _replaced and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _replaced.pop())


def received() -> bool:
    """SIGTERM came (and not only Ctrl-C)."""
    return interrupts.terminated()


def exit_code(code: int, interrupted: int) -> int:
    """The interrupted exit code `interrupted` becomes 143 when SIGTERM caused it."""
    return EXIT_TERMINATED if code == interrupted and received() else code
