"""`orepass effects`, `orepass synth` and user effects loaded with --effects-module.

The user effect in docs/examples/fluid_drag.py (shown in the README) is checked against its
formula, loads only when asked, and reaches the worker processes of a pool.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from orepass_app import cli
from orepass_app.effects import available, load_effects_module
from orepass_app.study.measurements import load_measurements
from orepass_app.study.study_file import load_study

REPO = Path(__file__).resolve().parent.parent
USER_EFFECT = REPO / "docs" / "examples" / "fluid_drag.py"
SMALL = '[study]\nname = "s"\nseeds = 2\n[[cases]]\nname = "coarse"\nscenario = "quick/coarse"\n'


def test_effects_json_lists_every_builtin_with_bounds():
    res = CliRunner().invoke(cli.app, ["effects", "--json"])
    assert res.exit_code == 0, res.output
    data = {e["name"]: e for e in json.loads(res.output)}
    assert {"rolling_resistance", "plate_friction", "cohesion", "wall_friction",
            "air_drag"} <= set(data)
    assert data["wall_friction"]["kind"] == "parameter"
    assert data["cohesion"]["params"]["gamma"] == dict(
        off=0.0, lo=0.0, hi=0.3, unit="N/m", meaning=available()["cohesion"].params[
            "gamma"].meaning)


def test_user_effect_loads_only_on_request_and_is_listed():
    before = CliRunner().invoke(cli.app, ["effects", "--json"])
    if "fluid_drag" not in available():          # not yet loaded in this test process
        assert "fluid_drag" not in before.output
    res = CliRunner().invoke(cli.app, ["effects", "--effects-module", str(USER_EFFECT)])
    assert res.exit_code == 0 and "fluid_drag" in res.output


def test_user_effect_is_in_the_readme_verbatim_and_under_40_lines():
    code = USER_EFFECT.read_text()
    assert len(code.splitlines()) < 40
    assert code.strip() in (REPO / "README.md").read_text()


def test_user_effect_follows_its_formula():
    """A free grain under F = -c m v and gravity: v(t) = (g / c)(1 - exp(-c t))."""
    from orepass_app.engine.geometry import build_geometry
    from orepass_app.engine.packing import Fill
    from orepass_app.engine.scenario import scenario_from_dict
    from orepass_app.engine.world import World

    load_effects_module(USER_EFFECT)
    s = scenario_from_dict({"geometry": {"width_mm": 400.0, "run_mm": 0.0, "rise_mm": 400.0},
                            "particles": {"size_min_mm": 10, "size_max_mm": 10, "count": 1},
                            "effects": [{"name": "fluid_drag", "c": 5.0}]}, "drag-test")
    geom = build_geometry(s)
    world = World(s, geom, Fill(positions=np.array([[0.2, 0.3]]), radii=np.array([0.005])),
                  effects=s.make_effects())
    world.remove_wall("gate")
    for _ in range(int(0.5 / world.dt)):
        world.step()
    v = -float(world.read_state().vel[0, 1])
    assert v == pytest.approx(9.81 / 5.0 * (1 - math.exp(-5.0 * world.time)), rel=3e-3)


def test_synth_writes_a_valid_file_and_hides_the_truth_beside_it(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(SMALL)
    out = tmp_path / "m.csv"
    res = CliRunner().invoke(cli.app, ["synth", str(study), "--hide", "fluid_drag:c=5",
                                       "--effects-module", str(USER_EFFECT), "--noise",
                                       "0.05", "--csv", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    meas = load_measurements(out, load_study(study))
    assert len(meas.rows) > 20
    assert "fluid_drag" not in out.read_text()               # the file does not give it away
    truth = json.loads((tmp_path / "m.csv.truth.json").read_text())
    assert truth["hidden"] == [{"effect": "fluid_drag", "params": {"c": 5.0}}]
    assert truth["noise"] == 0.05 and truth["seeds"] == {"coarse": 2}
    # drag slows the grains: the synthetic flow is slower than the plain model's
    # --out is a folder, as in every command: DIR/measurements.csv and its truth
    res = CliRunner().invoke(cli.app, ["synth", str(study), "--out", str(tmp_path / "plain")])
    assert res.exit_code == 0, res.output
    plain = tmp_path / "plain" / "measurements.csv"
    assert (tmp_path / "plain" / "measurements.csv.truth.json").is_file()
    v = {f: next(m.value for m in load_measurements(f, load_study(study)).rows
                 if m.quantity == "flow_velocity" and m.probe is None) for f in (out, plain)}
    assert v[out] < 0.8 * v[plain]


@pytest.mark.parametrize("spec, expected", [
    ("magic:x=1", "unknown effect 'magic'"),
    ("cohesion:gamma=9", "cohesion.gamma = 9 is outside the physical range [0, 0.3] N/m"),
    ("cohesion:g=0.1", "unknown parameter 'g' of cohesion (allowed: gamma)"),
    ("cohesion:gamma=lots", "'lots' for cohesion.gamma is not a number"),
])
def test_synth_bad_hide_is_one_line_and_exit_2(tmp_path, spec, expected):
    study = tmp_path / "study.toml"
    study.write_text(SMALL)
    res = CliRunner().invoke(cli.app, ["synth", str(study), "--hide", spec, "--csv",
                                       str(tmp_path / "m.csv")])
    assert res.exit_code == 2 and expected in res.output, res.output
    assert len([ln for ln in res.output.splitlines() if ln.strip()]) == 1
    assert re.match(r"^error: ", res.output)
