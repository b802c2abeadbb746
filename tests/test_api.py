"""The Python API (orepass_app.api): what a notebook does, with objects back and nothing printed.

Checked against the command line's own outputs (the same numbers either way), the tables
against the results they come from, the ParaView export read back with meshio (a VTK reader
that is not ours), and an effect defined in `__main__` run on a spawn pool (macOS' and
Windows' start method) against the same runs in one process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import orepass_app as op
from orepass_app.errors import InputError
from orepass_app.recording.vtk_export import read_pvd
from study_tools import study_with_measurements

meshio = pytest.importorskip("meshio")
pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return op.run("test/tiny", seed=3, out_dir=out, vtk=True), out


def test_import_is_light_and_the_api_loads_on_first_use():
    code = ("import sys, orepass_app; assert 'orepass_app.api' not in sys.modules; "
            "orepass_app.run; assert 'orepass_app.api' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        op.nothing  # noqa: B018


def test_run_returns_the_result_the_cli_writes(tiny_run):
    result, out = tiny_run
    assert isinstance(result, op.RunResult)
    on_disk = json.loads((out / "result.json").read_text())
    assert on_disk["flow_velocity"] == result.flow_velocity and on_disk["seed"] == 3
    # same scenario + seed, without a recording: the same run
    again = op.run(op.load_scenario("test/tiny"), seed=3)
    assert again.flow_velocity == result.flow_velocity and again.steps == result.steps


def test_probe_and_discharge_tables_hold_the_series(tiny_run):
    result, out = tiny_run
    probes = result.to_pandas("probes")
    assert list(probes.columns) == ["probe", "flow_time_s", "speed_m_s", "solid_fraction"]
    assert set(probes["probe"]) == {int(k) for k in result.probes}
    one = result.series["probes"][next(iter(result.probes))]
    assert len(probes) == len(result.probes) * len(one["t"])
    discharge = result.to_pandas("discharge")
    # cumulative: never falls, ends at what the run reports discharged
    assert (np.diff(discharge["discharged_kg"]) >= 0).all()
    assert discharge["discharged_kg"].iloc[-1] == pytest.approx(result.discharged_mass)
    csv = pd.read_csv(out / "probes.csv")
    assert len(csv) == len(probes) and csv["flow_time_s"].max() <= result.flow_time + 1e-9
    with pytest.raises(ValueError, match="not one of probes, discharge"):
        result.table("forces")


def test_vtk_time_series_reads_back_with_meshio(tiny_run):
    result, out = tiny_run
    frames = read_pvd(out / "vtk" / "particles.pvd")
    index = pd.read_csv(out / "vtk" / "frames.csv")
    assert len(frames) == len(index) > 10
    times = [t for t, _ in frames]
    assert times == sorted(times) and times[-1] <= result.sim_time + 1e-9
    scenario = op.load_scenario("test/tiny")
    r_min, r_max = (scenario.particles.size_min_mm / 2e3, scenario.particles.size_max_mm / 2e3)
    released = index[index["flow_time_s"].notna()]
    assert released["particles"].iloc[0] == result.n_particles    # the pass at the gate
    for (t, path), n in zip(frames[::5], index["particles"][::5]):
        mesh = meshio.read(path)
        assert len(mesh.points) == n
        radius = mesh.point_data["radius"]
        assert (radius >= r_min - 1e-12).all() and (radius <= r_max + 1e-12).all()
        assert mesh.point_data["velocity"].shape == (n, 3)
        assert np.isfinite(mesh.point_data["velocity"]).all()
    contacts = read_pvd(out / "vtk" / "contacts.pvd")
    mesh = meshio.read(contacts[len(contacts) // 3][1])
    force = mesh.cell_data["force"][0]
    assert len(force) > 0 and (force >= 0).all() and np.isfinite(force).all()
    # a grain-grain contact line joins two centres less than two radii apart (plus overlap)
    lines = mesh.cells_dict["line"]
    grain = mesh.cell_data["wall"][0] == 0
    length = np.linalg.norm(mesh.points[lines[grain, 1]] - mesh.points[lines[grain, 0]], axis=1)
    assert (length < 2 * r_max * 1.05).all()


def test_a_run_without_vtk_clears_an_earlier_runs_frames(tmp_path):
    op.run("test/tiny", seed=1, out_dir=tmp_path, vtk=True, flow_time=0.05)
    assert (tmp_path / "vtk" / "particles.pvd").is_file()
    op.run("test/tiny", seed=1, out_dir=tmp_path, flow_time=0.05)
    assert not (tmp_path / "vtk").exists()


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    return study_with_measurements(tmp_path_factory.mktemp("study"), name="api", seeds=2)


def test_study_compare_matches_the_cli_and_gives_a_table(tiny_study, tmp_path):
    study_path, meas = tiny_study
    study = op.Study.load(study_path)
    cmp = study.compare(meas, workers=1, out_dir=tmp_path / "api")
    assert isinstance(cmp, op.Comparison)
    rows = cmp.to_pandas()
    assert len(rows) == len(cmp.rows) and {"z", "agrees", "time_s"} <= set(rows.columns)
    assert list(rows["line"]) == [r.line for r in cmp.rows]
    from io import StringIO

    from typer.testing import CliRunner

    from orepass_app import cli
    res = CliRunner().invoke(cli.app, ["compare", str(study_path), "--measurements", str(meas),
                                       "--workers", "1", "--format", "csv", "-q"])
    assert res.exit_code == 0 and res.stderr == "", res.output
    cli_rows = pd.read_csv(StringIO(res.stdout))
    assert list(cli_rows["z"].round(9)) == list(rows["z"].round(9))
    files = pd.read_parquet(tmp_path / "api" / "compare.parquet")
    assert list(files["measured"]) == list(rows["measured"])


def test_study_diagnose_returns_a_diagnosis(tiny_study):
    study_path, meas = tiny_study
    dia = op.diagnose(study_path, meas, candidates=["air_drag"], workers=1)
    assert isinstance(dia, op.Diagnosis)
    # measurements from the model itself: nothing missing, no candidate fitted
    assert dia.status == "nothing_missing" and dia.candidates == []
    assert set(dia.data["limits"]["candidates"]) == {"air_drag"}      # what could hide
    table = dia.to_pandas()
    assert list(table["effect"]) == ["(baseline)"]
    assert table["score"][0] == pytest.approx(dia.baseline["score"])


def test_runner_keywords_and_settings_are_one_or_the_other(tiny_study):
    study_path, meas = tiny_study
    with pytest.raises(TypeError, match="not both"):
        op.compare(study_path, meas, settings=op.RunSettings(workers=1), workers=1)
    with pytest.raises(InputError, match="start_method"):
        op.compare(study_path, meas, start_method="teleport")


INLINE = textwrap.dedent('''
    import json, sys
    import numpy as np
    import orepass_app as op
    from orepass_app.effects import EffectSpec

    @op.register
    class NotebookBrake(op.Effect):          # defined in __main__, as in a notebook cell
        name = "notebook_brake"
        params = {"c": op.Param(off=0.0, lo=0.0, hi=50.0, unit="1/s", meaning="drag")}
        needs_contacts = False

        def apply(self, world, bodies, contacts):
            force = np.zeros((len(world.radius), 2))
            force[bodies.pid] = -self.values["c"] * world.mass[bodies.pid, None] * bodies.vel
            world.add_force(force)

    if __name__ == "__main__":      # argv: STUDY [DASK_ADDRESS]
        from orepass_app.runs.ensemble import run_study
        study = op.load_study(sys.argv[1]).with_effects((EffectSpec.of("notebook_brake",
                                                                        {"c": 8.0}),))
        remote = (dict(executor="dask", address=sys.argv[2]) if len(sys.argv) > 2
                  else dict(workers=2, start_method="spawn"))
        out = {}
        for where, kw in (("remote", remote), ("here", dict(workers=1))):
            runs = run_study(study, op.run_settings(cache=False, **kw), seeds=2)
            out[where] = [r.flow_velocity for rs in runs.values() for r in rs]
        plain = run_study(op.load_study(sys.argv[1]), op.run_settings(workers=1, cache=False),
                          seeds=1)
        out["plain"] = [r.flow_velocity for rs in plain.values() for r in rs]
        print(json.dumps(out))
''')


def test_an_effect_defined_in_main_reaches_a_spawn_pool(tiny_study, tmp_path):
    study_path, _ = tiny_study
    script = tmp_path / "notebook.py"
    script.write_text(INLINE)
    proc = subprocess.run([sys.executable, str(script), str(study_path)], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, PYTHONWARNINGS="error"))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["remote"] == out["here"]                 # same runs on the pool and here
    assert out["remote"][0] < 0.9 * out["plain"][0]         # and braked


def test_a_redefined_main_effect_is_a_new_cache_key():
    """A notebook cell run again with other physics under the same name, or with another
    value of a constant it reads, must not hit the runs of the first definition."""
    from orepass_app.effects import Effect, Param, register
    from orepass_app.effects.base import _REGISTRY, inline_digest

    def define(body: str, k: float = 1.0):
        ns = {"Effect": Effect, "Param": Param, "__name__": "__main__", "K": k}
        exec(textwrap.dedent(f"""
            class Cell(Effect):
                name = "cell_effect"
                params = {{"c": Param(off=0.0, lo=0.0, hi=1.0, unit="-", meaning="x")}}
                def apply(self, world, bodies, contacts):
                    {body}
        """), ns)
        return register(ns["Cell"])

    try:
        define("pass")
        first = inline_digest(["cell_effect"])
        assert inline_digest(["cell_effect"]) == first          # the same class: the same key
        define("world.add_force(None)")
        assert len(first) == 1 and inline_digest(["cell_effect"]) != first
        define("return K")
        with_k = inline_digest(["cell_effect"])
        define("return K", k=2.0)
        assert inline_digest(["cell_effect"]) != with_k
        assert inline_digest(["air_drag"]) == []        # a built-in has a name, not a body
    finally:
        _REGISTRY.pop("cell_effect", None)


def test_a_notebook_cell_run_twice_may_register_its_effect_again():
    """In a fresh kernel the first thing registered may be the user's own effect: it must not
    count as built-in (which would refuse the cell run a second time)."""
    code = textwrap.dedent('''
        import orepass_app as op
        from orepass_app.effects import available
        for _ in range(2):                   # the same cell, run twice, a run between
            @op.register
            class Mine(op.Effect):
                name = "mine"
                params = {"c": op.Param(off=0.0, lo=0.0, hi=1.0, unit="-", meaning="x")}
            available()                      # what a run does: the built-ins load
        assert available()["mine"] is Mine and "air_drag" in available()
    ''')
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_show_serves_the_web_viewer_on_loopback_in_an_iframe(tmp_path):
    """The web viewer inside rerun-sdk serves the file on 127.0.0.1, shown in an IFrame,
    whatever `served` says (kept for old calls; rerun-notebook's widget is gone); the viewer
    process ends when stopped; a missing recording is an InputError."""
    import urllib.request

    from orepass_app.recording.viewer_process import stop
    from test_network_bind import _wait_listening

    run = op.run("test/tiny", 1, out_dir=tmp_path / "run", flow_time=0.05)
    assert run.complete
    for kw in ({}, {"served": False}, {"served": True}):
        frame = op.show(tmp_path / "run", **kw)
        try:
            port = int(frame.src.split(":")[2].split("/")[0])
            assert _wait_listening(port) == {"127.0.0.1"}, kw
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as reply:
                assert reply.status == 200 and b"<html" in reply.read().lower()
            assert "?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in frame.src
            grpc = int(frame.src.rsplit("%3A", 1)[1].split("%2F")[0])   # ...%3A<port>%2Fproxy
            assert _wait_listening(grpc) == {"127.0.0.1"}, kw      # the recording's server
            assert "<iframe" in frame._repr_html_()
        finally:
            stop(frame.server)
        assert frame.server.poll() is not None                     # stopped, not orphaned
    with pytest.raises(InputError, match="no such file"):
        op.show(tmp_path / "nowhere.rrd")
