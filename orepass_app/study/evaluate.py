"""One model structure + parameter values -> its comparison with the measurements.

Diagnosis and calibration both ask "how well does the study with these effects fit?" many
times. Every evaluation runs the same seeds (common random numbers), so two candidates differ
by their physics, not by their luck, and a value asked for twice is computed once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

from ..effects import EffectSpec
from .compare import Comparison, compare
from .scatter import pilot_scatter
from ..runs.ensemble import run_studies
from ..runs.settings import RunSettings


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
            batch = run_studies(studies, self.settings, seeds=self.seeds,
                                failures=self.failures,
                                on_run=self.on_batch_run)
            for k, study, ensembles in zip(todo, studies, batch):
                self.runs += sum(len(v) for v in ensembles.values())
                self.cache[k] = compare(study, self.measurements, ensembles, self.scatter)
        return [self.cache[k] for k in keys]

    def _pilot(self) -> None:
        """Once, before the first evaluation: the one-seed cases' scatter (scatter.py)."""
        if not self._piloted:
            self._piloted = True
            self.scatter = pilot_scatter(self.study, self.measurements, self.settings,
                                         self.seeds, failures=self.failures)
            self.runs += self.scatter.runs if self.scatter else 0

    def ensembles(self, effects: Sequence[EffectSpec] = ()) -> dict[str, list]:
        """The runs of one model, per case: through the run cache, so a model evaluated before
        costs nothing (without the cache they run again)."""
        study = self._study(*self._key(effects, None))
        return run_studies([study], self.settings, seeds=self.seeds, failures=self.failures)[0]

    def runs_per_model(self) -> int:
        """Runs one new model costs: every case over its seeds."""
        return sum(len(self.study.seeds(c, self.seeds)) for c in self.study.cases)

    @staticmethod
    def _key(effects, material) -> tuple:
        key = tuple(sorted(effects))                # the same model, whatever the order
        mat = tuple(sorted((k, float(v)) for k, v in (material or {}).items()))
        return key, mat

    def _study(self, key: tuple, mat: tuple):
        study = self.study.with_effects(key) if key else self.study
        return study.with_material(dict(mat)) if mat else study
