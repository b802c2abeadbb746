"""The false-alarm rule on a few draws (slow): data of the plain model, each draw with other
truth seeds and another noise draw, must give "nothing_missing" every time. The rate itself
(>= 10 draws on the quick study, target <= 5%) is benchmarks/diagnose_power.py's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orepass_app.runs.ensemble import run_study
from orepass_app.runs.settings import RunSettings
from orepass_app.study.diagnose import diagnose
from orepass_app.study.evaluate import Evaluator
from orepass_app.study.measurements import Measurements
from orepass_app.study.study_file import load_study
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize

STUDY = ('[study]\nname = "two"\nseeds = 3\n[[cases]]\nname = "tiny"\nscenario = "test/tiny"\n'
         '[[cases]]\nname = "narrow"\nscenario = "test/narrow"\n')


@pytest.mark.slow
@pytest.mark.parametrize("draw", [0, 1, 2])
def test_plain_model_data_raise_no_alarm(tmp_path, draw):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    study = load_study(path)
    settings = RunSettings(workers=2)
    truth = dataclasses.replace(study, first_seed=TRUTH_FIRST_SEED + 1000 * draw)
    rows = synthesize(study, run_study(truth, settings, seeds=4), noise=0.05,
                      rng=np.random.default_rng(draw))
    ev = Evaluator(study, Measurements(f"draw {draw}", tuple(rows)), settings)
    result = diagnose(ev, ["air_drag", "cohesion"], limits="none")
    assert result["verdict"]["status"] == "nothing_missing", (result["baseline"],
                                                              result["verdict"]["text"])
