"""Many runs at once: a process pool over (scenario, seed) jobs, results in job order.

Scenarios and results are plain dataclasses, so jobs pickle to worker processes; the result of a
job does not depend on which worker ran it or in what order (each run seeds its own generator).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Callable, Sequence

from .simulate import RunResult, run


@dataclass(frozen=True)
class Job:
    scenario: object          # a Scenario
    seed: int
    flow_time: float | None = None


def _load_user_effects(paths: tuple[str, ...]) -> None:
    """Worker initializer: register the user effect files the parent loaded."""
    from .effects import load_effects_module

    for path in paths:
        load_effects_module(path)


def _run_job(job: Job) -> RunResult:
    return run(job.scenario, job.seed, flow_time=job.flow_time)


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_jobs(jobs: Sequence[Job], workers: int | None = None,
             on_done: Callable[[int, RunResult], None] | None = None,
             cache=None) -> list[RunResult]:
    """Run every job; `workers=1` runs in this process. Results come back in job order;
    `on_done(index, result)` is called as each job finishes (progress bars), cached ones
    first. With a `cache` (cache.RunCache), finished runs are looked up before and stored as
    soon as they finish, so an interrupted ensemble keeps what it did."""
    from .cache import job_key

    workers = default_workers() if workers is None else workers
    results: list[RunResult | None] = [None] * len(jobs)
    keys = [job_key(j.scenario, j.seed, j.flow_time) for j in jobs] if cache else []
    todo = []
    for i, job in enumerate(jobs):
        hit = cache.get(keys[i]) if cache else None
        if hit is not None:
            results[i] = hit
            if on_done:
                on_done(i, hit)
        else:
            todo.append(i)

    def finished(i: int, result: RunResult) -> None:
        results[i] = result
        if cache:
            cache.put(keys[i], result)
        if on_done:
            on_done(i, result)

    if workers <= 1 or len(todo) <= 1:
        for i in todo:
            finished(i, _run_job(jobs[i]))
        return results
    from .effects.base import LOADED_MODULES

    with ProcessPoolExecutor(max_workers=min(workers, len(todo)), initializer=_load_user_effects,
                             initargs=(tuple(LOADED_MODULES),)) as pool:
        futures = {pool.submit(_run_job, jobs[i]): i for i in todo}
        try:
            for fut in as_completed(futures):
                finished(futures[fut], fut.result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
        return results
