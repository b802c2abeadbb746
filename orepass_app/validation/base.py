"""What a validation check returns, and the context it runs in."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class CheckResult:
    """One measured number against a published band; `passed` follows from the two.

    `band` is the inclusive interval the measured value must fall in. A check that cannot
    produce a number (the behaviour never appeared) has `measured = None` and fails.
    """

    name: str                       # short id, e.g. "janssen.K"
    title: str                      # one line for the report
    measured: float | None
    unit: str
    band: tuple[float, float]       # published / required interval
    reference: str                  # what the band stands for, with its source
    details: dict = field(default_factory=dict)   # numbers behind it (curves, fits)
    plots: list[str] = field(default_factory=list)  # PNG names in the output directory
    notes: str = ""

    @property
    def passed(self) -> bool:
        m = self.measured
        return m is not None and math.isfinite(m) and self.band[0] <= m <= self.band[1]

    @property
    def verdict(self) -> str:
        return "pass" if self.passed else "FAIL"

    def to_dict(self) -> dict:
        return dict(name=self.name, title=self.title, measured=self.measured, unit=self.unit,
                    band=list(self.band), reference=self.reference, passed=self.passed,
                    verdict=self.verdict, details=self.details, plots=self.plots,
                    notes=self.notes)


@dataclass
class Context:
    """How a check should run: quick (CI, a few minutes) or full; where to write plots."""

    quick: bool
    out_dir: Path
    workers: int = 2
    progress: object = None         # callable(str) for progress lines, or None
    cache: object = None            # a runs.cache.RunCache: a validation run again reuses runs
    skipped: list = field(default_factory=list)   # (check, reason) of optional checks not run
    watch: object = None            # a study.watch.Watcher that shows each batch's progress

    def run_settings(self):
        """The settings of the checks' scenario runs: this context's pool and cache."""
        from ..runs.settings import RunSettings

        return RunSettings(workers=self.workers, cache=self.cache)

    def run_jobs(self, jobs, label: str) -> list:
        """The jobs through this context's pool and cache, counted by the watcher as they
        finish (runs done of the total, the time left, simulated seconds per wall second: a
        bar on a terminal, plain lines in a log), as compare's and diagnose's runs are."""
        from ..runs.executors import run_jobs
        from ..study.watch import Watcher

        cached: set[int] = set()
        with (self.watch or Watcher()).runs(len(jobs), label) as track:
            on_run = track.on_run
            done = None if on_run is None else (lambda i, r: on_run(r, i in cached))
            return run_jobs(jobs, self.run_settings(), on_done=done, cached=cached)

    def say(self, text: str) -> None:
        if self.progress:
            self.progress(text)
