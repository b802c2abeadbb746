"""How far a batch of runs has got and how long the rest will take.

Counts the runs done of the total, and estimates the time left from the throughput of the runs
computed so far (wall time since the first one was asked for, divided by their count: this
counts the pool's parallelism, which a mean of single runs' wall times would not). Runs taken
from the cache are done but say nothing about speed. Simulated seconds per wall second tell
how fast the physics goes, whatever the run length.
"""

from __future__ import annotations

import time
from typing import Callable


def duration(seconds: float) -> str:
    """`45 s`, `3 min 20 s`, `1 h 05 min`: a time left that a user reads at a glance."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class RunMeter:
    def __init__(self, total: int, clock: Callable[[], float] = time.monotonic):
        self.total, self.clock = total, clock
        self.t0 = clock()
        self.done = self.cached = 0
        self.simulated = 0.0           # simulated seconds of the computed runs

    def add(self, result, cached: bool = False) -> None:
        self.done += 1
        if cached:
            self.cached += 1
        else:
            self.simulated += float(getattr(result, "sim_time", 0.0) or 0.0)

    @property
    def computed(self) -> int:
        return self.done - self.cached

    def elapsed(self) -> float:
        return self.clock() - self.t0

    def eta(self) -> float | None:
        """Seconds left, or None before the first computed run."""
        if self.computed == 0:
            return None
        return max(0, self.total - self.done) * self.elapsed() / self.computed

    def text(self) -> str:
        """`runs 40 of 200 (12 cached), 1 min 10 s, about 4 min 40 s left, 2.3 simulated s
        per wall s`."""
        parts = [f"runs {self.done} of {self.total}"
                 + (f" ({self.cached} cached)" if self.cached else ""), duration(self.elapsed())]
        eta = self.eta()
        if eta is not None and self.done < self.total:
            parts.append(f"about {duration(eta)} left")
        if self.computed and self.elapsed() > 0:
            parts.append(f"{self.simulated / self.elapsed():.2g} simulated s per wall s")
        return ", ".join(parts)


class PlainProgress:
    """Progress as plain lines, for a log or a pipe (a live bar there prints nothing until it
    ends): a line at each tenth of the total and at least every `every_s` seconds."""

    def __init__(self, meter: RunMeter, emit: Callable[[str], None], label: str = "",
                 every_s: float = 30.0):
        self.meter, self.emit, self.label, self.every_s = meter, emit, label, every_s
        self._last_t = meter.clock()
        self._last_tenth = 0

    def __call__(self, result, cached: bool = False) -> None:
        m = self.meter
        m.add(result, cached)
        tenth = 10 * m.done // max(1, m.total)
        now = m.clock()
        if tenth > self._last_tenth or now - self._last_t >= self.every_s or m.done == m.total:
            self._last_tenth, self._last_t = tenth, now
            self.emit((f"{self.label}: " if self.label else "") + m.text())
