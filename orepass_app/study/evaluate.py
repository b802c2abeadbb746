"""One model structure + parameter values -> its comparison with the measurements.

Diagnosis and calibration both ask "how well does the study with these effects fit?" many
times. Every evaluation runs the same seeds (common random numbers), so two candidates differ
by their physics, not by their luck, and a value asked for twice is computed once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Sequence

from ..effects import EffectSpec
from .compare import Comparison, compare
from .scatter import pilot_scatter
from ..runs.ensemble import run_studies
from ..runs.settings import RunSettings


SCREEN_MIN_SEEDS = 2     # a screening ensemble still measures its own scatter


def model_key(effects, material) -> tuple:
    """One model, whatever the order its effects or material values were given in."""
    key = tuple(sorted(effects))
    mat = tuple(sorted((k, float(v)) for k, v in (material or {}).items()))
    return key, mat


@dataclass
class Evaluator:
    study: object
    measurements: object
    settings: RunSettings = RunSettings()
    seeds: int | None = None
    on_batch_run: Callable[[object, bool], None] | None = None   # (run, cached): progress
    cache: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)   # executors.FailedRun of every evaluation
    runs: int = 0
    scatter: object = None          # scatter.Scatter of the one-seed cases, once measured
    _piloted: bool = False
    _parent: "Evaluator | None" = None   # a screening view counts its runs there too
    # release the models whose added effects leave a settled bed as it is from the
    # baseline's settled state (settled.reusable); `full_path()` is this evaluator without it
    reuse_settle: bool = False

    def __call__(self, effects: Sequence[EffectSpec] = (),
                 material: dict[str, float] | None = None) -> Comparison:
        return self.many([(effects, material)])[0]

    def many(self, models: Sequence[tuple[Sequence[EffectSpec], dict | None]]
             ) -> list[Comparison]:
        """The comparison of each (effects, material) model; the runs of every model not
        evaluated before go to the pool as one batch (`run_studies`)."""
        self._pilot()
        keys = [self._key(effects, material) for effects, material in models]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        studies = [self._study(*k) for k in todo]
        if todo:
            bases = [self.study if self.reuse_settle and k != ((), ()) else None
                     for k in todo]
            batch = run_studies(studies, self.settings, seeds=self.seeds,
                                failures=self.failures,
                                on_run=self.on_batch_run, released_from=bases)
            for k, study, ensembles in zip(todo, studies, batch):
                self._count(sum(len(v) for v in ensembles.values()))
                self.cache[k] = compare(study, self.measurements, ensembles, self.scatter)
        return [self.cache[k] for k in keys]

    def _pilot(self) -> None:
        """Once, before the first evaluation: the one-seed cases' scatter (scatter.py)."""
        if not self._piloted:
            self._piloted = True
            self.scatter = pilot_scatter(self.study, self.measurements, self.settings,
                                         self.seeds, failures=self.failures)
            self._count(self.scatter.runs if self.scatter else 0)

    def _count(self, runs: int) -> None:
        self.runs += runs
        if self._parent is not None:
            self._parent._count(runs)

    def full_path(self) -> "Evaluator":
        """This evaluator, or where it releases from the baseline's settle, a view that
        settles every model with its own effects (what a verdict's numbers come from)."""
        if not self.reuse_settle:
            return self
        return dataclasses.replace(self, reuse_settle=False, cache={}, runs=0, _parent=self)

    def screening(self, reused: bool = True) -> "Evaluator | None":
        """A cheaper view for a first look (diagnose's screening and the surface search's
        grids): the same study, measurements and settings on the first half of the seeds (at
        least SCREEN_MIN_SEEDS, so every case keeps a spread of its own). Those seeds are this
        evaluator's first ones, so its later runs of the same models come from the run cache.
        None when that saves nothing: a case with fewer seeds than twice the minimum, or,
        where the screened runs are `reused` by later full evaluations of the same models, no
        run cache (they would run again)."""
        fewest = min(len(self.study.seeds(c, self.seeds)) for c in self.study.cases)
        seeds = max(SCREEN_MIN_SEEDS, fewest // 2)
        if (reused and self.settings.cache is None) or seeds >= fewest:
            return None
        return dataclasses.replace(self, seeds=seeds, cache={}, runs=0, scatter=None,
                                   _piloted=True, _parent=self)

    def ensembles(self, effects: Sequence[EffectSpec] = (), on=None) -> dict[str, list]:
        """The runs of one model, per case: through the run cache, so a model evaluated before
        costs nothing (without the cache they run again). `on`: other cases to run the same
        model on (a Study: new_cases.py's variants), counted as this evaluator's runs."""
        study = self._study(*self._key(effects, None), base=on)
        runs = run_studies([study], self.settings, seeds=self.seeds, failures=self.failures,
                           on_run=self.on_batch_run if on is not None else None)[0]
        if on is not None:
            self._count(sum(len(v) for v in runs.values()))
        return runs

    def runs_per_model(self) -> int:
        """Runs one new model costs: every case over its seeds."""
        return sum(len(self.study.seeds(c, self.seeds)) for c in self.study.cases)

    _key = staticmethod(model_key)

    def _study(self, key: tuple, mat: tuple, base=None):
        """The model (effects `key`, material `mat`) on this study's cases, or on `base`'s."""
        base = self.study if base is None else base
        study = base.with_effects(key) if key else base
        return study.with_material(dict(mat)) if mat else study
