"""Ctrl-C in the middle of a calibration, then the same command again: it resumes from the
cached runs and ends with exactly the result of a calibration never interrupted."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from orepass_app.study.diagnose import GRID_POINTS

REPO = Path(__file__).resolve().parent.parent
USER_EFFECT = REPO / "docs" / "examples" / "fluid_drag.py"
STUDY = '[study]\nname = "r"\nseeds = 2\n[[cases]]\nname = "coarse"\nscenario = "quick/coarse"\n'


def _cli(args, cache: Path, **kw):
    env = dict(os.environ, OREPASS_CACHE_DIR=str(cache))
    # SIGINT back to its default in the child: a CI runner started in the background
    # ignores it, and the child would inherit that (Python then installs no Ctrl-C handler)
    return subprocess.Popen([sys.executable, "-m", "orepass_app.cli", *map(str, args)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            **kw)


def _synth_measurements(tmp_path: Path) -> tuple[Path, Path]:
    """The study file and measurements from it with fluid_drag c = 5 hidden."""
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    meas = tmp_path / "m.csv"
    synth = _cli(["synth", study, "--hide", "fluid_drag:c=5", "--effects-module", USER_EFFECT,
                  "--seeds", "3", "--csv", meas], tmp_path / "c0")
    assert synth.wait(timeout=300) == 0, synth.stderr.read()
    return study, meas


def test_interrupted_calibrate_resumes_to_the_uninterrupted_result(tmp_path):
    study, meas = _synth_measurements(tmp_path)

    def calibrate(out: Path, cache: Path):
        return _cli(["calibrate", study, "--measurements", meas, "--effect", "fluid_drag",
                     "--effects-module", USER_EFFECT, "--max-evals", "8", "--out", out,
                     "--workers", "2"], cache)

    # interrupted after the third iteration's line, then run again with the same cache
    proc = calibrate(tmp_path / "a", tmp_path / "c1")
    seen = 0
    t0 = time.time()
    for line in proc.stderr:
        seen += line.startswith("[iteration")
        if seen == 3:
            proc.send_signal(signal.SIGINT)
            break
        assert time.time() - t0 < 300
    assert proc.wait(timeout=120) == 130
    assert not (tmp_path / "a" / "calibrate.json").exists()
    assert (tmp_path / "a" / "calibrate.rrd.partial").exists()
    again = calibrate(tmp_path / "a", tmp_path / "c1")
    _, err = again.communicate(timeout=600)
    assert again.returncode == 0, err
    resumed = json.loads((tmp_path / "a" / "calibrate.json").read_text())
    # the first three iterations came from the cache: far fewer runs were simulated
    fresh = calibrate(tmp_path / "b", tmp_path / "c2")
    _, err = fresh.communicate(timeout=600)
    assert fresh.returncode == 0, err
    straight = json.loads((tmp_path / "b" / "calibrate.json").read_text())
    assert resumed["best"] == straight["best"]
    assert [h["values"] for h in resumed["history"]] == [h["values"] for h in straight["history"]]
    assert resumed["cache_hits"] >= 3 * 2 and straight["cache_hits"] == 0
    # and the calibration did its job on the hidden drag: the error falls
    running = [min(h["chi2"] for h in straight["history"][:i + 1])
               for i in range(len(straight["history"]))]
    assert running == sorted(running, reverse=True)
    # (only that it falls: how far in 8 evaluations depends on the runs, which follow the
    # CPU's floating-point paths; it halved on an Intel Xeon, fell 5% on an AMD EPYC)
    assert straight["best"]["score"] < straight["start"]["score"]


def test_interrupted_diagnose_keeps_each_candidates_search_so_far(tmp_path):
    study, meas = _synth_measurements(tmp_path)
    proc = _cli(["diagnose", study, "--measurements", meas, "--candidates",
                 "air_drag,fluid_drag", "--effects-module", USER_EFFECT, "--out",
                 tmp_path / "d"], tmp_path / "c1")
    t0 = time.time()
    grid = 0
    for line in proc.stderr:        # both candidates' grids are one batch, then the refining
        grid += "] air_drag" in line or "] fluid_drag" in line
        if grid == 2 * GRID_POINTS:
            proc.send_signal(signal.SIGINT)
            break
        assert time.time() - t0 < 300
    assert proc.wait(timeout=120) == 130
    partial = json.loads((tmp_path / "d" / "diagnose.partial.json").read_text())
    assert partial["complete"] is False and partial["verdict"] is None
    base = partial["baseline"]                      # the plain model disagrees: fits began
    assert base["failing"] or base["score"] > base["band_99"][1]
    assert "candidates" not in partial              # none had finished its search
    assert sorted(partial["searching"]) == ["air_drag", "fluid_drag"]
    assert all(len(path) >= GRID_POINTS for path in partial["searching"].values())
    assert not (tmp_path / "d" / "diagnose.json").exists()
