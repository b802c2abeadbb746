"""A real Dask cluster: a scheduler and two workers as separate processes on 127.0.0.1.

The ensemble it runs equals the local pool's, run for run; a worker killed in the middle of
an ensemble costs nothing (Dask reschedules its task elsewhere) and no run comes back twice.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("distributed")

from orepass_app import cli  # noqa: E402
from orepass_app.runs.ensemble import run_study  # noqa: E402
from orepass_app.runs.settings import RunSettings  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402

STUDY = '[study]\nname = "d"\nseeds = 3\n[[cases]]\nname = "coarse"\nscenario = "quick/coarse"\n'



def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    def __init__(self, workers: int = 2, worker_env: dict[int, dict] | None = None):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
        quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", str(self.port), "--dashboard-address", ":0"], **quiet)
        self._wait_port()
        self.workers = [subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nworkers",
             "1", "--nthreads", "1", "--dashboard-address", ":0", "--no-nanny"],
            **{**quiet, "env": {**env, **(worker_env or {}).get(k, {})}})
            for k in range(workers)]
        self._wait_workers(workers)

    def _wait_port(self, timeout: float = 30.0) -> None:
        t0 = time.time()
        while time.time() - t0 < timeout:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.2)
        raise RuntimeError("scheduler did not start")

    def _wait_workers(self, n: int, timeout: float = 60.0) -> None:
        from distributed import Client

        with Client(self.address, timeout="20s") as c:
            c.wait_for_workers(n, timeout=timeout)

    def close(self) -> None:
        for p in self.workers + [self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in self.workers + [self.scheduler]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture
def cluster():
    c = Cluster(2)
    yield c
    c.close()


def _study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return load_study(path)


def _strip(results):
    out = []
    for r in results:
        d = r.to_json_dict()
        d.pop("wall_time")
        out.append(d)
    return out


def test_dask_cluster_gives_the_local_pool_results(tmp_path, cluster):
    study = _study(tmp_path)
    local = run_study(study, RunSettings(workers=2))
    remote = run_study(study, RunSettings(executor="dask", address=cluster.address))
    assert _strip(local["coarse"]) == _strip(remote["coarse"])


def test_a_worker_killed_mid_ensemble_costs_no_run(tmp_path, cluster):
    study = _study(tmp_path)
    seen = []
    killed = []

    def on_done(case, done, total):
        seen.append(done)
        if not killed:                       # after the first result, kill one worker
            os.kill(cluster.workers[0].pid, signal.SIGKILL)
            killed.append(True)

    out = run_study(study, RunSettings(executor="dask", address=cluster.address), seeds=6,
                    on_done=on_done)
    assert killed and seen == [1, 2, 3, 4, 5, 6]           # every run once, none twice
    assert [r.seed for r in out["coarse"]] == [1, 2, 3, 4, 5, 6]
    assert all(r.complete for r in out["coarse"])
    again = run_study(study, RunSettings(workers=2), seeds=6)
    assert _strip(out["coarse"]) == _strip(again["coarse"])


def test_an_effect_defined_in_main_reaches_the_dask_workers(tmp_path, cluster):
    """A notebook cell's effect: the workers (separate processes that never saw the cell) get
    the class by value and run exactly what this process runs, braked."""
    import json

    from study_tools import study_with_measurements
    from test_api import INLINE

    study_path, _ = study_with_measurements(tmp_path, name="cell", seeds=2)
    script = tmp_path / "notebook.py"
    script.write_text(INLINE)
    proc = subprocess.run([sys.executable, str(script), str(study_path), cluster.address],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["remote"] == out["here"] and len(out["remote"]) == 2
    assert out["remote"][0] < 0.9 * out["plain"][0]


def test_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    res = CliRunner().invoke(cli.app, ["synth", str(study), "--csv", str(tmp_path / "m.csv"),
                                       "--executor", "dask", "--address",
                                       f"tcp://127.0.0.1:{_free_port()}", "--no-cache"])
    assert res.exit_code == 2 and "cannot reach a Dask scheduler" in res.output, res.output
    res = CliRunner().invoke(cli.app, ["synth", str(study), "--csv", str(tmp_path / "m.csv"),
                                       "--executor", "dask"])
    assert res.exit_code == 2 and "--address: missing" in res.output


def _scheduler_tasks(c) -> int:
    return c.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))


def test_sigterm_stops_a_dask_compare_and_its_tasks(tmp_path, cluster):
    """SIGTERM on `compare --executor dask` is Ctrl-C: exit 143, no traceback, and its tasks
    are cancelled on the cluster (nothing left queued or running for a command that is gone)."""
    from distributed import Client

    from study_tools import study_with_measurements

    study, meas = study_with_measurements(tmp_path, name="d", seeds=12, scenario="quick/coarse")
    env = dict(os.environ, OREPASS_CACHE_DIR=str(tmp_path / "c"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "orepass_app.cli", "compare", str(study), "--measurements",
         str(meas), "--executor", "dask", "--address", cluster.address, "--no-cache"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL))
    with Client(cluster.address, timeout="20s") as c:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and not _scheduler_tasks(c):
            time.sleep(0.2)
        assert proc.poll() is None and _scheduler_tasks(c), "no task reached the cluster"
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 143, (proc.returncode, stderr)
        assert "Traceback" not in stdout + stderr, stderr
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and _scheduler_tasks(c):
            time.sleep(0.2)
        assert _scheduler_tasks(c) == 0, "the command's tasks stayed on the cluster"


def test_a_cluster_of_two_cpu_kinds_is_warned_about_and_cached_apart(tmp_path):
    """One worker with numpy's widest vector loops switched off (NPY_DISABLE_CPU_FEATURES)
    stands in for a machine of another CPU kind: the ensemble warns that its numbers depend on
    which worker ran a run, and its runs are cached under a kind of their own, so a local
    study on the same cache finds none of them."""
    from orepass_app.runs.cache import RunCache
    from orepass_app.runs.float_kind import float_kind

    used = float_kind().split(" ", 1)[1]
    if used == "baseline":
        pytest.skip("numpy dispatches to no SIMD target here: no second kind to make")
    other = {1: {"NPY_DISABLE_CPU_FEATURES": used.split("+")[-1]}}
    c = Cluster(2, worker_env=other)
    try:
        cache = RunCache(tmp_path / "cache")
        with pytest.warns(UserWarning, match="2 CPU kinds"):
            run_study(_study(tmp_path), RunSettings(executor="dask", address=c.address,
                                                    cache=cache), seeds=2)
    finally:
        c.close()
    assert cache.misses == 2
    local = RunCache(tmp_path / "cache")
    run_study(_study(tmp_path), RunSettings(workers=1, cache=local), seeds=2)
    assert local.hits == 0 and local.misses == 2
