"""One job, (scenario, seed), run where it lands: what decides a run's result besides the engine.

Kept apart from executors.py (the pool, Dask, retries, ordering) so that the run cache's code
digest (cache.RESULT_CODE) covers this and not the scheduling: an edit of how runs are spread
over workers must not throw away every cached run.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..engine.simulation import RunResult, run


@dataclass(frozen=True)
class Job:
    scenario: object          # a Scenario
    seed: int
    flow_time: float | None = None
    # released from the settled state of this Scenario (same seed) instead of settling its
    # own (engine/settled.py); settle_key: that settle's run key, set by run_jobs
    settle_from: object = None
    settle_key: str | None = None


@dataclass(frozen=True)
class FailedRun:
    """A run that left the valid range (tunnelling, blow-up): reported, never averaged."""

    scenario: str
    seed: int
    error: str
    complete: bool = False


def run_job(job: Job) -> RunResult | FailedRun:
    """One run; a PhysicsError becomes a FailedRun, so the rest of the study goes on."""
    from ..errors import PhysicsError

    try:
        if job.settle_from is not None:
            from ..engine.settled import run_released

            return run_released(job.scenario, job.seed, job.settle_from, job.settle_key,
                                job.flow_time)
        return run(job.scenario, job.seed, flow_time=job.flow_time)
    except PhysicsError as exc:
        return FailedRun(job.scenario.name, job.seed, str(exc))


def run_job_with_effects(job: Job, modules: tuple[str, ...], inline: bytes = b"") -> RunResult:
    """A job on a Dask worker: register the user effect files (same paths there) and the
    `__main__` effects (by value) first."""
    from ..effects import load_effect_modules
    from ..effects.base import register_inline

    load_effect_modules(modules)
    register_inline(inline)
    return run_job(job)
