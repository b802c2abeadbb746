"""What a long study command tells its user as it goes, and how it says it was interrupted.

The workflows (compare_study, synth, sweep, diagnose_study, calibrate_study) take a Watcher and
call it; this base class says nothing, the command line's draws progress bars and lines. So
the library decides what happens and when, the interface only how it looks.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Iterator


class Watcher:
    def notice(self, text: str) -> None:
        """Something worth knowing that is not an error (an ignored column)."""

    def line(self, text: str) -> None:
        """One step of a long search: an evaluation, an iteration, a grid point."""

    @contextmanager
    def runs(self, total: int, label: str = "", cases: dict[str, int] | None = None
             ) -> Iterator["RunTrack"]:
        """Around a batch of `total` runs (`cases`: runs per case, for a bar each): yields
        the callbacks that run_study / run_studies / Evaluator take."""
        yield RunTrack()

    def ensemble(self, study, seeds: int | None):
        """`runs` over one study's ensemble, a bar per case."""
        cases = {c.name: len(study.seeds(c, seeds)) for c in study.cases}
        return self.runs(sum(cases.values()), study.name, cases)

    def failed_runs(self, failures: list) -> None:
        """Runs that failed for a physics reason and were left out (executors.FailedRun)."""

    def ready(self, result) -> None:
        """The result is known; the output files are still being written."""


@dataclass
class RunTrack:
    """What a Watcher follows a batch of runs by: `on_done(case, done, total)` per case and
    `on_run(result, cached)` per run; None where it follows nothing."""

    on_done: Callable[[str, int, int], None] | None = None
    on_run: Callable[[object, bool], None] | None = None


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, after the workflow kept what it had: `done` of `total` units (runs, rows,
    candidates, iterations) finished, `partial` the file holding them (None: nothing kept)."""

    def __init__(self, done: int = 0, total: int = 0, partial=None):
        super().__init__(done, total, partial)
        self.done, self.total, self.partial = done, total, partial
