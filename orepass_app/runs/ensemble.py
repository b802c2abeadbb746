"""Run every case of a study over its seeds (one process pool for all cases), or of several
studies in one batch.

Results depend only on (scenario, seed), never on the worker or the order, so a pool run and a
single-process run give identical numbers.
"""

from __future__ import annotations

from typing import Callable, Sequence

from ..errors import PhysicsError
from .executors import FailedRun, Job, run_jobs
from .settings import RunSettings


def run_study(study, settings: RunSettings = RunSettings(), *, seeds: int | None = None,
              on_done: Callable[[str, int, int], None] | None = None,
              failures: list | None = None,
              on_run: Callable[[object, bool], None] | None = None) -> dict[str, list]:
    """{case name: [RunResult per seed]}; `seeds` overrides every case's count.

    `on_done(case, done, total)` is called as each run finishes (one progress bar per case).
    A run that fails for a physics reason (executors.FailedRun: scenario, seed, message) is left
    out of its case and appended to `failures`; the rest of the study goes on. A case left
    with no run at all is a PhysicsError naming every failed seed.
    """
    def per_case(_k: int, case: str, done: int, total: int) -> None:
        if on_done:
            on_done(case, done, total)

    return run_studies([study], settings, seeds=seeds, on_done=per_case,
                       failures=failures, on_run=on_run)[0]


def run_studies(studies: Sequence, settings: RunSettings = RunSettings(), *,
                seeds: int | None = None,
                on_done: Callable[[int, str, int, int], None] | None = None,
                failures: list | None = None,
                on_run: Callable[[object, bool], None] | None = None,
                on_result: Callable[[int, str, int, object], None] | None = None,
                released_from: Sequence | None = None) -> list[dict[str, list]]:
    """`run_study` of several studies (the grid points of a diagnosis or a sweep) as one
    batch: every run of every study goes to the pool at once, so no study waits for the
    slowest run of the one before it. Results are those of `run_study` on each, in order.

    `on_done(k, case, done, total)` counts the runs of case `case` of study k; `on_run(result,
    cached)` is called with each finished run (the cache's first), for a progress line over
    the batch. `on_result(k, case, i, result)` hands over each finished run of study k with
    its place i in the batch (what a caller interrupted mid-batch can still summarise).
    `released_from[k]`, if given and not None: a study whose cases (in the same order) study
    k's runs are released from, settled once instead of per model (engine/settled.py), where
    the case's model allows it (`settled.reusable`).
    """
    from ..engine.settled import reusable

    jobs, owner = [], []
    for k, study in enumerate(studies):
        base = released_from[k] if released_from else None
        for c, case in enumerate(study.cases):
            origin = None if base is None else base.cases[c].scenario
            if origin is not None and not reusable(case.scenario, origin):
                origin = None
            for seed in study.seeds(case, seeds):
                jobs.append(Job(case.scenario, seed, settle_from=origin))
                owner.append((k, case.name))
    totals = {key: owner.count(key) for key in set(owner)}
    done = dict.fromkeys(totals, 0)
    hits: set[int] = set()

    def progress(i: int, result) -> None:
        done[owner[i]] += 1
        if on_done:
            on_done(*owner[i], done[owner[i]], totals[owner[i]])
        if on_run:
            on_run(result, i in hits)
        if on_result:
            on_result(*owner[i], i, result)

    results = run_jobs(jobs, settings, on_done=progress, cached=hits)
    out = [{c.name: [] for c in study.cases} for study in studies]
    failed = [{c.name: [] for c in study.cases} for study in studies]
    for (k, name), r in zip(owner, results):
        (failed if isinstance(r, FailedRun) else out)[k][name].append(r)
    for runs, lost in zip(out, failed):
        if failures is not None:
            failures.extend(r for v in lost.values() for r in v)
        for name, ok in runs.items():
            if not ok:
                raise PhysicsError(f"case {name}: every run failed: "
                                   + "; ".join(f"seed {f.seed}: {f.error}"
                                               for f in lost[name]))
    return out
