"""`orepass sweep` as one batch: every grid point's runs go to the pool (or a Dask cluster) at
once, the rows are those of each point run on its own, and Ctrl-C keeps the points whose runs
had all come back."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from orepass_app.runs import ensemble
from orepass_app.runs.settings import RunSettings
from orepass_app.study import sweep
from orepass_app.study.study_file import load_study
from orepass_app.study.watch import Interrupted

STUDY = '[study]\nname = "s"\nseeds = 2\n[[cases]]\nname = "tiny"\nscenario = "test/tiny"\n'
AXES = ["material.friction_wall=0.3:0.7:2"]


def _study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


def test_one_batch_gives_the_rows_of_each_point_on_its_own(tmp_path, monkeypatch):
    path = _study(tmp_path)
    axes = [sweep.parse_axis(a) for a in AXES]
    calls = []
    real = ensemble.run_studies

    def counting(studies, *args, **kw):
        calls.append(len(studies))
        return real(studies, *args, **kw)

    monkeypatch.setattr(ensemble, "run_studies", counting)
    settings = RunSettings(workers=2)
    data = sweep.run_sweep(path, axes, settings)
    assert calls == [2], "both grid points in one batch"
    study = load_study(path)
    alone = []
    for point in sweep.grid(axes):
        ens = real([sweep.apply_point(study, axes, point)], settings)[0]
        alone += [dict(point=point, case=c, **sweep.summarise(rs)) for c, rs in ens.items()]
    assert data["rows"] == alone and data["complete"]
    assert [r["point"]["material.friction_wall"] for r in data["rows"]] == [0.3, 0.7]


def test_ctrl_c_keeps_the_points_whose_runs_all_came_back(tmp_path, monkeypatch):
    path = _study(tmp_path)
    axes = [sweep.parse_axis(a) for a in AXES]
    run = SimpleNamespace(flow_velocity=1.0, discharge_rate=2.0, arched=False,
                          discharged_mass=3.0)

    def interrupted(studies, settings, *, seeds=None, failures=None, on_run=None,
                    on_result=None, **kw):
        on_result(0, "tiny", 0, run)        # point 0: both seeds back
        on_result(1, "tiny", 2, run)        # point 1: one of two
        on_result(0, "tiny", 1, run)
        raise KeyboardInterrupt

    monkeypatch.setattr(ensemble, "run_studies", interrupted)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(Interrupted) as exc:
        sweep.run_sweep(path, axes, RunSettings(workers=1), out_dir=out)
    kept = json.loads((out / "sweep.partial.json").read_text())
    assert not kept["complete"] and exc.value.done == 1
    assert [r["point"] for r in kept["rows"]] == [{"material.friction_wall": 0.3}]
    assert kept["rows"][0]["runs"] == 2 and kept["rows"][0]["flow_velocity"] == 1.0
