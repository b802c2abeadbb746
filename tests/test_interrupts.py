"""A Ctrl-C that Python drops is not lost: the next finished run raises it again.

Python raises KeyboardInterrupt wherever the main thread is when SIGINT comes; inside a
`__del__` it is printed as "Exception ignored" and dropped. Once, in CI, that let an
interrupted calibration run to its end and exit 0."""

from __future__ import annotations

import gc
import os
import signal
from pathlib import Path

import pytest

from orepass_app.cli import terminate
from orepass_app.engine.scenario import load_scenario
from orepass_app.runs import interrupts
from orepass_app.runs.executors import Job, run_jobs
from orepass_app.runs.settings import RunSettings

TINY = Path(__file__).resolve().parent.parent / "scenarios" / "test" / "tiny.toml"


class _InterruptedWhileCollected:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)      # its KeyboardInterrupt is raised in here


@pytest.fixture
def cli_handlers():
    """The command line's handlers, over Python's own Ctrl-C handler (a pytest-xdist worker
    ignores SIGINT, and `install()` leaves an ignored signal ignored)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    terminate.install()
    yield
    terminate.uninstall()
    signal.signal(signal.SIGINT, before)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_ctrl_c_dropped_in_a_destructor_stops_the_next_run(cli_handlers, tmp_path):
    _InterruptedWhileCollected()                 # collected at once: the interrupt is dropped
    gc.collect()
    assert interrupts._pending == [signal.SIGINT]
    with pytest.raises(KeyboardInterrupt):
        run_jobs([Job(load_scenario(TINY), seed=1)], RunSettings(workers=1))


def test_a_dropped_sigterm_is_raised_again_as_sigterm(cli_handlers):
    interrupts.note(signal.SIGTERM)
    with pytest.raises(interrupts.Terminated):
        interrupts.check()


def test_a_command_leaves_ctrl_c_to_python_and_nothing_noted(cli_handlers):
    assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    interrupts.note(signal.SIGINT)
    terminate.uninstall()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not interrupts._pending
    interrupts.check()                           # nothing raised
