"""Steady means steady: a probe speed still rising across its window is flagged, not passed off
as a steady speed, and compare says so.

Physics: a silo discharges at a constant rate while the orifice is far below the free surface
(Beverloo: the rate does not depend on the fill height), so its probe speeds hold; the quick
pass drains as a whole and speeds up until it is empty (the issue's 3-5 m/s ramps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from orepass_app.engine.observers import STEADY_RISE, _rise
from orepass_app.engine.scenario import load_scenario
from orepass_app.engine.simulation import run
from orepass_app.study.model_values import ensemble_value

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def test_rise_is_the_change_across_the_window_over_the_mean():
    t = np.linspace(0.0, 1.0, 50)
    assert _rise(t, 1.0 + 0.5 * t) == pytest.approx(0.5 / 1.25)
    assert _rise(t, np.full(50, 2.0)) == pytest.approx(0.0, abs=1e-12)
    assert _rise(t[:2], t[:2]) is None                  # too few samples to tell
    assert _rise(t, np.zeros(50)) is None               # no flow: neither steady nor not


def test_a_draining_pass_is_flagged_and_a_silo_is_steady(tmp_path):
    ramp = run(load_scenario(SCENARIOS / "quick" / "coarse.toml"), 1)
    assert ramp.flow_steady is False
    rising = [d for d in ramp.probe_detail.values() if d["steady"] is False]
    assert rising and all(d["rise"] > STEADY_RISE for d in rising)      # speeding up
    ev = ensemble_value([ramp], "flow_velocity", None, None)
    assert ev.mean == ramp.flow_velocity and ev.ramps == 1 and ev.ramp > STEADY_RISE
    # a silo's flow never speeds up like the pass's; in some seeds it slows near the end of
    # its window (seeds 1 and 2 on an AMD EPYC, where seed 1 was steady on an Intel Xeon: the
    # chaotic runs follow the CPU's floating-point paths), so three seeds, at least one steady
    silos = [run(load_scenario(SCENARIOS / "quick" / "silo.toml"), s) for s in (1, 2, 3)]
    assert all(d["rise"] is None or d["rise"] <= STEADY_RISE
               for silo in silos for d in silo.probe_detail.values())
    steady = [silo for silo in silos if silo.flow_steady]
    assert steady and ensemble_value(steady[:1], "flow_velocity", None, None).ramps == 0
    # compare's row and its sentence say that the model's "steady" speed is a ramp's mean
    from orepass_app.study.compare import compare
    from orepass_app.study.measurements import Measurement, Measurements
    from orepass_app.study.study_file import load_study

    (tmp_path / "s.toml").write_text('[study]\nname = "s"\nseeds = 1\n[[cases]]\n'
                                     'name = "coarse"\nscenario = "quick/coarse"\n')
    far = Measurement("coarse", "flow_velocity", None, None, ramp.flow_velocity / 3, 0.01,
                      None, 2)
    cmp = compare(load_study(tmp_path / "s.toml"), Measurements("m.csv", (far,)),
                  {"coarse": [ramp]})
    row, = cmp.rows
    assert row.ramp_seeds == 1 and "mean of a ramp" in row.note
    assert "not steady in the model" in cmp.failures[0]["sentence"]
