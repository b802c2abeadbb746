"""Ctrl-C and SIGTERM are never lost between runs.

Python raises KeyboardInterrupt wherever the main thread is when the signal comes. If that is
inside a `__del__`, a weakref callback or a C library's callback, Python prints "Exception
ignored" and drops it, and the command goes on as if nothing had been asked (seen once in CI:
a calibration interrupted after its third iteration ran to its end and exited 0). So the
command line's signal handlers note each signal here, and `check()`, called as each run
finishes, raises it again.
"""

from __future__ import annotations

import signal

_pending: list[int] = []        # the signals received since `reset()`


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would raise KeyboardInterrupt."""


def note(signum: int) -> None:
    _pending.append(signum)


def reset() -> None:
    """At the start of a command (one process may run several: tests, a notebook)."""
    _pending.clear()


def terminated() -> bool:
    return signal.SIGTERM in _pending


def interrupt() -> KeyboardInterrupt:
    """The exception a noted signal means: Terminated for SIGTERM, else KeyboardInterrupt."""
    return Terminated(f"signal {signal.SIGTERM}") if terminated() else KeyboardInterrupt()


def check() -> None:
    """Raise the interrupt again if a signal came whose exception something swallowed."""
    if _pending:
        raise interrupt()
