"""The Python API: what the command line does, as functions that return objects and print
nothing (for notebooks and scripts; the `orepass` commands are built on these).

    import orepass_app as op

    result = op.run("quick/medium", seed=1)          # a RunResult
    result.to_pandas("probes")                       # its probe time series
    study = op.Study.load("quick")
    cmp = study.compare("m.csv", seeds=2)            # a Comparison; cmp.to_pandas()
    dia = study.diagnose("m.csv", candidates=["plate_friction", "air_drag"])
    dia.verdict["text"], dia.to_pandas()

Every function that runs ensembles takes the runner's settings as keywords: `workers` (0 =
one per core, 1 = this process), `cache` (True: the run cache of `orepass cache info`; False:
every run afresh; or a RunCache), `executor` / `address` (a Dask cluster), `effect_modules`
(user effect files), `start_method` (the pool's; None = the platform's), or a ready
`settings=RunSettings(...)`. An effect class defined and registered in a notebook cell goes to
the worker processes by value (effects.base.inline_blob), whatever the start method.

Bad input raises orepass_app.errors.InputError (its message names the file, the field and
the allowed range), a run that left the valid range PhysicsError; Ctrl-C raises
KeyboardInterrupt after the finished runs are cached.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from . import tables
from .engine.scenario import Scenario
from .engine.simulation import RunResult
from .errors import InputError
from .runs.settings import RunSettings
from .study.compare import Comparison
from .study.study_file import Study
from .study.watch import Watcher

__all__ = ["Calibration", "Comparison", "Diagnosis", "RunResult", "RunSettings", "Scenario",
           "Study", "Sweep", "calibrate", "compare", "diagnose", "load_measurements",
           "load_scenario", "load_study", "run", "run_settings", "show", "sweep", "synth"]


def run_settings(settings: RunSettings | None = None, *, workers: int = 0,
                 cache=True, executor: str = "local", address: str | None = None,
                 effect_modules=(), start_method: str | None = None) -> RunSettings:
    """The runner's settings from keywords (checked; user effect files loaded), or
    `settings` as given."""
    import dataclasses

    from .runs.cache import RunCache

    if settings is not None:
        return settings
    built = RunSettings.from_options(workers=workers, executor=executor, address=address,
                                     use_cache=cache is not False,
                                     effect_modules=effect_modules)
    if cache is not True and cache is not False:
        built = dataclasses.replace(built, cache=cache if isinstance(cache, RunCache) else
                                    RunCache(cache))        # a RunCache, or its folder
    return dataclasses.replace(built, start_method=start_method) if start_method else built


def load_scenario(ref: str | Path | Scenario) -> Scenario:
    """A scenario file, or a shipped name such as "lopes2019/gravel1" (`orepass scenarios`)."""
    from .engine.scenario import load_scenario as load
    from .shipped import resolve_scenario

    return ref if isinstance(ref, Scenario) else load(resolve_scenario(str(ref)))


def load_study(ref: str | Path | Study) -> Study:
    """A study file, or a shipped study name ("quick", "lopes2019")."""
    from .study.study_file import load_study as load

    return load(ref)


def load_measurements(path: str | Path, study: str | Path | Study):
    """A measurement CSV, checked against the study's cases and probes."""
    from .study.measurements import load_measurements as load

    return load(path, load_study(study))


def run(scenario: str | Path | Scenario, seed: int = 1, *, flow_time: float | None = None,
        out_dir: str | Path | None = None, vtk: bool = False,
        on_progress=None) -> RunResult:
    """One run: fill, settle, release, flow. With `out_dir`: result.json, recording.rrd and
    the series tables there, as `orepass run` writes them (`vtk`: and a ParaView time series
    in out_dir/vtk). Same scenario + seed = same result."""
    if out_dir is None:
        if vtk:
            raise ValueError("vtk=True needs out_dir: the VTK files go to out_dir/vtk")
        from .engine.simulation import run as simulate

        return simulate(load_scenario(scenario), seed, flow_time=flow_time,
                        on_progress=on_progress)
    from .recording.recorded_run import recorded_run

    return recorded_run(load_scenario(scenario), seed, Path(out_dir), flow_time=flow_time,
                        vtk=vtk, on_start=(lambda *_: on_progress) if on_progress else None)


def _settings(settings: RunSettings | None, runner: dict) -> RunSettings:
    if settings is not None and runner:
        raise TypeError(f"give settings= or the runner keywords ({', '.join(runner)}), not "
                        f"both")
    return run_settings(settings, **runner)


def compare(study: str | Path | Study, measurements=None, *, seeds: int | None = None,
            out_dir: str | Path | None = None, watch: Watcher | None = None,
            settings: RunSettings | None = None, **runner) -> Comparison:
    """Every case over its seeds against the measurements (default: the study's file).
    `out_dir`: compare.json, compare.csv, compare.parquet and compare.rrd there."""
    from .study.compare_study import compare_study

    return compare_study(study, measurements, _settings(settings, runner), seeds=seeds,
                         out_dir=_folder(out_dir), watch=watch or Watcher())


@dataclass
class _Answer:
    """A workflow's JSON answer (`data`, as its command writes it), with its rows as a table:
    `rows` is the tables.py function that makes them."""

    data: dict = field(repr=False)
    rows = None

    def table(self) -> list[dict]:
        return type(self).rows(self.data)

    def to_pandas(self):
        """`table()` as a pandas DataFrame."""
        return tables.to_pandas(self.table())

    def to_json_dict(self) -> dict:
        return self.data


@dataclass(repr=False)
class Diagnosis(_Answer):
    """`diagnose`'s answer: the baseline, the candidates best first, the verdict; a row per
    candidate and fitted parameter (the baseline first)."""

    rows = staticmethod(tables.diagnosis_rows)

    @property
    def verdict(self) -> dict:
        return self.data["verdict"]

    @property
    def status(self) -> str:
        """nothing_missing | explained | unexplained"""
        return self.data["verdict"]["status"]

    @property
    def baseline(self) -> dict:
        return self.data["baseline"]

    @property
    def candidates(self) -> list[dict]:
        return self.data["candidates"]

    def __repr__(self) -> str:
        return f"Diagnosis({self.status}: {self.verdict['text']})"


def diagnose(study: str | Path | Study, measurements=None, candidates: list[str] | None = None,
             *, seeds: int | None = None, out_dir: str | Path | None = None,
             watch: Watcher | None = None, settings: RunSettings | None = None,
             limits: str = "auto", screen: bool | None = None, reuse_settle: bool = False,
             new_cases: bool = False, search: str = "surface", **runner) -> Diagnosis:
    """Which effect is missing: each candidate (default: every physics and value effect)
    fitted within its bounds, ranked by BIC, and a verdict. `limits`: "auto" scans every
    candidate after a nothing_missing verdict for the largest value the data could miss,
    "all" also the others beside an explanation, "none" never. `screen`: with more than two
    candidates, a first look on half the seeds, then the full fit of the front-runners only.
    None (the default): on with the surface search, which judges each candidate by the minimum
    its grid's response surface predicts and fits in full every one within 30 BIC of the best
    (the hidden effect came at most 19.0 behind in 54 diagnoses), off with the bracket search,
    whose screening by the best grid point dropped the true effect in 2 of 17.
    `reuse_settle`: models whose added effects leave a settled bed as it is (air drag) are
    released from the baseline's settled state instead of settling their own; each fitted
    candidate is evaluated again by the full path for the verdict. `new_cases`: where the
    two best are close, also run both on the study's cases at other openings (x0.75, x1.5)
    and rank what those new cases would show. `search`: "surface" (the default: each
    candidate fitted from its grid on half the seeds, then two points on all of them; the two
    best, when within 10 BIC, fitted again by the bracket) or "bracket" (the search before
    it: the coarse grid refined by golden-section steps on all the seeds, about 2.2 times the
    runs; see the README)."""
    from .study.diagnose_study import diagnose_study

    return Diagnosis(diagnose_study(study, measurements, candidates,
                                    _settings(settings, runner), seeds=seeds,
                                    out_dir=_folder(out_dir), watch=watch or Watcher(),
                                    limits=limits, screen=screen,
                                    reuse_settle=reuse_settle, new_cases=new_cases,
                                    search=search))


@dataclass(repr=False)
class Calibration(_Answer):
    """`calibrate`'s answer: the start, the best values; a row per iteration (the values
    tried, score and chi-square)."""

    rows = staticmethod(tables.history_rows)

    @property
    def best(self) -> dict:
        return self.data["best"]

    @property
    def start(self) -> dict:
        return self.data["start"]

    @property
    def calibrated_study(self) -> Path:
        return Path(self.data["calibrated_study"])

    def __repr__(self) -> str:
        return (f"Calibration({self.best['values']}, score {self.start['score']} -> "
                f"{self.best['score']})")


def calibrate(study: str | Path | Study, measurements=None, *, effects=(), free=(),
              out_dir: str | Path, seeds: int | None = None, max_evals: int = 30,
              watch: Watcher | None = None, settings: RunSettings | None = None,
              **runner) -> Calibration:
    """Fit the parameters of `effects` ("NAME" or "NAME:param=start", or EffectSpecs) and the
    [material] fields `free`; out_dir gets calibrated.toml, calibrate.json and calibrate.rrd."""
    from .study.calibrate_study import calibrate_study

    specs = _specs(effects, "effects")
    return Calibration(calibrate_study(study, measurements, specs, list(free),
                                       _settings(settings, runner),
                                       out_dir=Path(out_dir), seeds=seeds,
                                       max_evals=max_evals, watch=watch or Watcher()))


@dataclass
class Sweep(_Answer):
    """`sweep`'s answer: a row per grid point and case, the ensemble's summary."""

    rows = staticmethod(tables.sweep_rows)


def sweep(study: str | Path | Study, params: list[str], *, seeds: int | None = None,
          out_dir: str | Path | None = None, watch: Watcher | None = None,
          settings: RunSettings | None = None, **runner) -> Sweep:
    """A what-if grid: `params` like ["cohesion.gamma=0:0.2:3"] (NAME=FROM:TO:N)."""
    from .study.sweep import parse_axis, run_sweep

    axes = [parse_axis(p) for p in params]
    return Sweep(run_sweep(study, axes, _settings(settings, runner), seeds=seeds,
                           out_dir=_folder(out_dir), watch=watch or Watcher()))


def synth(study: str | Path | Study, csv: str | Path, *, hide=(), noise: float = 0.0,
          seeds: int | None = None, noise_seed: int = 0, watch: Watcher | None = None,
          settings: RunSettings | None = None, **runner) -> dict:
    """Measurements from a truth model with the `hide` effects added, written to `csv` (the
    truth beside it as CSV.truth.json); returns the truth."""
    from .study.synth import write_synthetic_measurements

    return write_synthetic_measurements(study, _specs(hide, "hide"), Path(csv),
                                        _settings(settings, runner), noise=noise,
                                        seeds=seeds, noise_seed=noise_seed,
                                        watch=watch or Watcher())


def show(recording: str | Path, *, width: int | str = "auto", height: int = 640,
         served: bool | None = None):
    """A recording (an .rrd, or a run folder holding recording.rrd) in Rerun's viewer inline
    in a notebook; returns what the notebook displays as the cell's output: an IPython IFrame
    (its `server` attribute: the viewer process).

    The web viewer that ships inside rerun-sdk serves the file on 127.0.0.1 (as `--serve`
    does, on free ports) and the IFrame shows it. The server lives as long as this Python
    process (the notebook's kernel): stopped when it exits, killed by Linux if it dies.
    Not rerun-notebook's widget: that package must be the SDK's exact version, and the
    package index this project is built from has none for rerun-sdk 0.46. `served` is kept
    for calls written for the widget and ignored: the viewer is always the served one."""
    del served                                  # always served (see above)
    path = Path(recording)
    path = path / "recording.rrd" if path.is_dir() else path
    if not path.is_file():
        raise InputError(str(path), "recording", "no such file (an .rrd, or a run folder "
                                                 "holding recording.rrd)")
    return _served_frame(path, width, height)


def _served_frame(path: Path, width, height):
    """The web viewer of rerun-sdk serving `path` on free loopback ports, in an IFrame (its
    `server` attribute: the viewer process)."""
    from IPython.display import IFrame

    from .recording.viewer_process import LOCALHOST, free_port, serve_recording_files

    proc, url = serve_recording_files([path], LOCALHOST, free_port(), free_port())
    frame = IFrame(url, width="100%" if width == "auto" else width, height=height)
    frame.server = proc
    return frame


def _specs(effects, where: str) -> tuple:
    from .effects import EffectSpec

    return tuple(e if isinstance(e, EffectSpec) else EffectSpec.parse(str(e), where)
                 for e in effects)


def _folder(path) -> Path | None:
    return None if path is None else Path(path)
