"""Progress over a batch of runs: counts, the time left from the throughput, plain lines for
a log."""

from __future__ import annotations

from types import SimpleNamespace

from orepass_app.study.run_meter import PlainProgress, RunMeter, duration


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _run(sim_time: float = 2.0):
    return SimpleNamespace(sim_time=sim_time)


def test_time_left_is_the_remaining_runs_at_the_throughput_so_far():
    clock = Clock()
    m = RunMeter(10, clock)
    assert m.eta() is None                       # nothing computed yet: no estimate
    m.add(_run(), cached=True)                   # a cache hit: done, but not a speed sample
    assert m.eta() is None
    clock.t += 30
    m.add(_run())
    m.add(_run())                                # 2 computed in 30 s (a pool of 2)
    assert m.eta() == 7 * 30 / 2
    assert m.text() == ("runs 3 of 10 (1 cached), 30 s, about 1 min 45 s left, "
                        "0.13 simulated s per wall s")


def test_durations_read_at_a_glance():
    assert [duration(s) for s in (4.4, 200, 3725)] == ["4 s", "3 min 20 s", "1 h 02 min"]


def test_plain_lines_at_each_tenth_and_after_a_silence():
    clock, lines = Clock(), []
    progress = PlainProgress(RunMeter(40, clock), lines.append, "compare", every_s=30)
    for _ in range(3):                           # 3 of 40: under a tenth, no time passed
        progress(_run())
    assert lines == []
    progress(_run())                             # 4 of 40: the first tenth
    assert len(lines) == 1 and lines[0].startswith("compare: runs 4 of 40")
    clock.t += 31                                # half a minute without a tenth
    progress(_run())
    assert len(lines) == 2
    for _ in range(35):
        progress(_run())
    assert lines[-1].startswith("compare: runs 40 of 40") and "left" not in lines[-1]
    assert len(lines) == 2 + 9                   # one per further tenth, the last included
