"""Many runs at once: a process pool over (scenario, seed) jobs, results in job order.

Scenarios and results are plain dataclasses, so jobs pickle to worker processes; the result of a
job does not depend on which worker ran it or in what order (each run seeds its own generator).
A worker killed from outside (the OOM killer) costs at most its own run: the unfinished jobs
run again in a fresh pool (`_run_on_pools`).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import replace
from typing import Callable, Sequence

from ..engine.simulation import RunResult
from . import interrupts
from .job import FailedRun, Job, run_job, run_job_with_effects
from .settings import RunSettings


def _init_worker(paths: tuple[str, ...], inline: bytes = b"") -> None:
    """Pool worker initializer: the user effect files and the `__main__` effects (sent by
    value, effects.base.inline_blob) registered first. Ctrl-C is the parent's to handle: a worker that took it too
    would die mid-task and break the pool (BrokenProcessPool instead of a clean stop).
    SIGTERM back to its default: the parent's handler (cli/terminate.py) is inherited by a
    forked worker, and the parent's `terminate()` of its workers must kill them."""
    import signal

    from ..effects import load_effect_modules
    from ..effects.base import register_inline

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    load_effect_modules(paths)
    register_inline(inline)


def dask_client(address: str):
    """A client of an existing Dask distributed scheduler, or an InputError naming it."""
    from ..errors import InputError

    try:
        from distributed import Client
    except ImportError:
        raise InputError("", "--executor", "dask needs the `distributed` package: pip install "
                                           "-e '.[dask]'") from None
    try:
        return Client(address, timeout="10s")     # the default client while it lives
    except (OSError, TimeoutError, ValueError) as exc:    # ValueError: an unparsable address
        raise InputError("", "--address", f"cannot reach a Dask scheduler at {address} "
                                          f"({type(exc).__name__}: {exc})") from None


@contextmanager
def _cluster(settings: RunSettings):
    """The Dask client for executor "dask" (one connection for a whole run_jobs: its CPU kind
    and its runs), else None."""
    if settings.executor != "dask":
        yield None
        return
    client = dask_client(settings.address)
    try:
        yield client
    finally:
        client.close()


def _run_on_dask(jobs: Sequence[Job], todo: list[int], settings: RunSettings, finished,
                 client) -> None:
    """Submit to the cluster; a task whose worker dies is rescheduled by Dask on another one
    (and `retries` covers a worker lost while reporting), each result is taken once."""
    from distributed import as_completed as dask_completed

    from ..effects.base import inline_blob

    inline = inline_blob()
    futures = {client.submit(run_job_with_effects, jobs[i], settings.effect_modules,
                             inline, pure=False, retries=2): i for i in todo}
    try:
        for fut in dask_completed(list(futures)):
            finished(futures[fut], fut.result())
    except BaseException:
        client.cancel(list(futures))
        raise


def run_jobs(jobs: Sequence[Job], settings: RunSettings = RunSettings(),
             on_done: Callable[[int, RunResult], None] | None = None,
             cached: set[int] | None = None) -> list[RunResult]:
    """Run every job as `settings` say; one worker runs in this process. Results come back in
    job order; `on_done(index, result)` is called as each job finishes (progress bars),
    cached ones first (their indices are added to `cached`, if given, before). With a cache,
    finished runs are looked up before and stored as soon as they finish, so an interrupted
    ensemble keeps what it did. The executor "dask" runs them
    on the Dask distributed cluster at the settings' address instead of local processes: the
    same results, since a run depends only on its scenario and seed."""
    with _cluster(settings) as client:
        return _run_jobs(jobs, settings, on_done, cached, client)


def _run_jobs(jobs: Sequence[Job], settings: RunSettings, on_done, cached, client
              ) -> list[RunResult]:
    """run_jobs on the settings' executor; `client`: the Dask client, or None (local)."""
    from .cache import job_key
    from .float_kind import cluster_float_kind, float_kind

    cache, workers = settings.cache, settings.processes
    results: list[RunResult | None] = [None] * len(jobs)
    # the floating-point kind of the machines that will run the jobs (float_kind.py)
    kind = float_kind() if client is None else cluster_float_kind(client)
    jobs = [j if j.settle_from is None else
            replace(j, settle_key=job_key(j.settle_from, j.seed, None, settings.effect_modules,
                                          kind=kind))
            for j in jobs]
    keys = [job_key(j.scenario, j.seed, j.flow_time, settings.effect_modules, j.settle_from,
                    kind=kind) for j in jobs] if cache else []
    todo = []
    for i, job in enumerate(jobs):
        hit = cache.get(keys[i]) if cache else None
        if hit is not None:
            results[i] = hit
            if cached is not None:
                cached.add(i)
            if on_done:
                on_done(i, hit)
        else:
            todo.append(i)

    def finished(i: int, result: RunResult) -> None:
        interrupts.check()      # a Ctrl-C that Python dropped on its way stops us here
        if not isinstance(result, FailedRun) and not result.complete:
            # Ctrl-C reached the run (run() ends it early): the ensemble stops here too, and
            # the cut-short run is neither cached nor averaged
            raise KeyboardInterrupt
        results[i] = result
        if cache and not isinstance(result, FailedRun):
            cache.put(keys[i], result)
        if on_done:
            on_done(i, result)

    if client is not None:
        if todo:
            _run_on_dask(jobs, todo, settings, finished, client)
        return results
    inline = _inline_or_none(workers, len(todo))
    if inline is None:
        for i in todo:
            finished(i, run_job(jobs[i]))
        return results
    _run_on_pools(jobs, todo, settings, finished, workers, inline)
    return results


def _inline_or_none(workers: int, jobs: int) -> bytes | None:
    """The `__main__` effects for the pool's workers, or None: run in this process (one
    worker or one job, or an effect that cannot be pickled, said in a warning)."""
    import warnings

    from ..effects.base import inline_blob
    from ..errors import InputError

    if workers <= 1 or jobs <= 1:
        return None
    try:
        return inline_blob()
    except InputError as exc:
        warnings.warn(f"{exc.problem}: running the {jobs} runs in this process instead of "
                      f"{workers} workers", stacklevel=3)
        return None


WORKER_DIED = ("its worker process died twice (killed by a signal: out of memory, or the "
               "run crashed the interpreter)")


def _run_on_pools(jobs: Sequence[Job], todo: list[int], settings: RunSettings, finished,
                  workers: int, inline: bytes = b"") -> None:
    """The jobs on a local process pool. A worker killed from outside (the OOM killer's
    SIGKILL, a segfault) breaks the whole pool: every job not yet finished raises
    BrokenProcessPool, and concurrent.futures cannot tell which job was on the dead worker.
    So what finished is kept, and the rest run again in a fresh pool; if that pool breaks
    too, each remaining job runs alone in a pool of its own, and the one whose worker dies
    again becomes a FailedRun: only its own run is lost."""
    left = _run_pool(jobs, todo, settings, finished, min(workers, len(todo)), inline)
    if left:
        left = _run_pool(jobs, left, settings, finished, min(workers, len(left)), inline)
    for i in left:
        if _run_pool(jobs, [i], settings, finished, 1, inline):
            finished(i, FailedRun(jobs[i].scenario.name, jobs[i].seed, WORKER_DIED))


def _run_pool(jobs: Sequence[Job], todo: list[int], settings: RunSettings, finished,
              workers: int, inline: bytes = b"") -> list[int]:
    """One pool over `todo`; returns the jobs left unfinished because a worker died."""
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context(settings.start_method)
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                               initargs=(settings.effect_modules, inline), mp_context=context)
    done: set[int] = set()
    try:
        futures = {pool.submit(run_job, jobs[i]): i
                   for i in sorted(todo, key=lambda i: -_expected_cost(jobs[i]))}
        for fut in as_completed(futures):
            try:
                result = fut.result()
            except BrokenProcessPool:
                continue                # a worker died: this job is run again
            finished(futures[fut], result)
            done.add(futures[fut])
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()
    return [i for i in todo if i not in done]


def _expected_cost(job: Job) -> float:
    """A run's cost, roughly: grains times simulated time (steps). The pool takes the dearest
    first, so a batch does not end waiting for one long run that started last. A run
    released from a settled state (settled.py) pays for its flow only, mostly."""
    sc = job.scenario
    flow = sc.procedure.flow_time_s if job.flow_time is None else job.flow_time
    settle = 0.0 if job.settle_from is not None else sc.procedure.settle_max_s
    return sc.particles.count * (settle + flow) / sc.solver.dt_s


def _stop(pool: ProcessPoolExecutor) -> None:
    """Ctrl-C (or an error): stop now, not after the runs in flight; what finished is kept
    (and cached); the workers' half-done runs are dropped with them."""
    procs = list(getattr(pool, "_processes", {}).values())
    for proc in procs:
        proc.terminate()
    for proc in procs:              # reaped, so none outlives the command (no orphans)
        proc.join(timeout=5)
    # the pool's manager thread sees its workers gone and ends; not waiting for it let the
    # interpreter's exit hook write to the pool's closed wake-up pipe (a traceback after a
    # SIGTERM)
    pool.shutdown(wait=not any(p.is_alive() for p in procs), cancel_futures=True)


def pool_map(fn: Callable, args: Sequence, workers: int) -> list:
    """`[fn(a) for a in args]` on a process pool (in this process for one worker): for the
    validation's own jobs (heaps, columns) that are not runs. A `with ProcessPoolExecutor`
    block would wait for every queued job on Ctrl-C or SIGTERM; this stops at once."""
    workers = max(1, min(workers, len(args)))
    if workers == 1:
        return [fn(a) for a in args]
    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        out = list(pool.map(fn, args))
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()
    return out


def check_reachable(settings: RunSettings) -> None:
    """With executor "dask", connect to the scheduler once and let go: an address nobody
    answers at is an InputError here, before a command deletes its earlier output, not after.
    Nothing to check for the local pool."""
    if settings.executor == "dask":
        dask_client(settings.address).close()
