"""How the commands show progress on stderr: bars for runs and ensembles, lines for searches."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from ..errors import printable
from ..study.run_meter import PlainProgress, RunMeter, duration
from ..study.watch import RunTrack, Watcher
from .base import cell, echo_error, err
from .verbosity import QUIET, VERBOSE, level, say


class ConsoleWatcher(Watcher):
    """The library's Watcher on the terminal; `on_ready(result)` renders a result as soon as
    it is known (before the output files are written)."""

    def __init__(self, on_ready: Callable | None = None):
        self.on_ready = on_ready
        self.was_ready = False

    def notice(self, text: str) -> None:
        say(f"notice: {printable(text)}")

    def line(self, text: str) -> None:
        say(text)

    @contextmanager
    def runs(self, total: int, label: str = "", cases: dict[str, int] | None = None
             ) -> Iterator[RunTrack]:
        """On a terminal, live bars: one per case and one over all runs with the time left;
        in a log or a pipe, plain lines (a live bar there shows nothing until it ends)."""
        meter = RunMeter(total)
        if level() == QUIET:
            yield RunTrack()
            return
        if not err.is_terminal:
            plain = PlainProgress(meter, lambda t: typer.echo(t, err=True), printable(label))
            yield RunTrack(on_run=_each_run(plain))
            return
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} runs"), TimeElapsedColumn(),
                      TextColumn("{task.fields[meter]}"), console=err) as bar:
            tasks = {c: bar.add_task(cell(c), total=n, meter="")
                     for c, n in (cases or {}).items()}
            whole = bar.add_task(cell(label or "runs"), total=total, meter="") \
                if len(tasks) != 1 else next(iter(tasks.values()))

            def on_run(result, cached: bool = False) -> None:
                meter.add(result, cached)
                eta = meter.eta()
                bar.update(whole, completed=meter.done,
                           meter="" if eta is None else f"about {duration(eta)} left")

            yield RunTrack(on_done=lambda case, done, n: bar.update(tasks[case],
                                                                    completed=done)
                           if case in tasks else None,
                           on_run=_each_run(on_run, lambda t: bar.console.print(cell(t))))

    def failed_runs(self, failures: list) -> None:
        for f in failures:
            echo_error(f"run failed and left out: {f.scenario} seed {f.seed}: {f.error}")

    def ready(self, result) -> None:
        self.was_ready = True
        if self.on_ready is not None:
            self.on_ready(result)


def _each_run(on_run: Callable, echo: Callable = lambda t: typer.echo(t, err=True)
              ) -> Callable:
    """`on_run`, and with --verbose a line per finished run first."""
    if level() < VERBOSE:
        return on_run

    def each(result, cached: bool = False) -> None:
        echo(run_line(result, cached))
        on_run(result, cached)
    return each


def run_line(result, cached: bool = False) -> str:
    """One finished run in a line (--verbose)."""
    if not hasattr(result, "end_reason"):           # an executors.FailedRun
        return f"  {result.scenario} seed {result.seed}: failed ({result.error})"
    fv = "" if result.flow_velocity is None else f", flow velocity {result.flow_velocity:.3f} m/s"
    return (f"  {result.scenario} seed {result.seed}: {result.end_reason}{fv}, "
            + ("from the cache" if cached else f"{result.wall_time:.1f} s"))


@contextmanager
def run_progress() -> Iterator[Callable]:
    """Yields `on_start` for recording.recorded_run: a bar per run (phase, simulated time,
    particles left, steps per second; filling up over the flow time once the gate opens)."""
    columns = [TextColumn("[bold]{task.description}"), BarColumn(),
               TextColumn("{task.fields[phase]} t={task.fields[t]:.2f} s"),
               TextColumn("{task.fields[left]} particles"),
               TextColumn("{task.fields[rate]:.0f} steps/s"), TimeElapsedColumn()]
    with Progress(*columns, console=err, disable=level() == QUIET) as bar:
        def on_start(scenario, cap: float, web_url: str | None):
            if web_url:
                typer.echo(f"web viewer: {web_url}", err=True)
            task = bar.add_task(scenario.name, total=None, phase="fill", t=0.0,
                                left=scenario.particles.count, rate=0.0)
            t_settle, phase = [None], [None]

            def on_progress(p) -> None:
                if level() == VERBOSE and p.phase != phase[0]:
                    bar.console.print(f"  {cell(scenario.name)}: {p.phase} from t = "
                                      f"{p.sim_time:.3f} s, {p.particles_left} particles")
                    phase[0] = p.phase
                if p.phase == "flow" and t_settle[0] is None:
                    t_settle[0] = p.sim_time
                    bar.update(task, total=cap)
                done = p.sim_time - t_settle[0] if t_settle[0] is not None else None
                bar.update(task, completed=done, phase=p.phase, t=p.sim_time,
                           left=p.particles_left, rate=p.steps_per_s)
            return on_progress

        yield on_start
