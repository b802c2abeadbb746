"""The Rerun recording, read back with Rerun's own reader (`rerun.chunk.RrdReader`).

One tiny run (module fixture) is recorded through a counting proxy of the RecordingStream; its
.rrd is compared with result.json. A narrow pass that arches is recorded too. The live paths
(`spawn`, `serve`) are constructed against loopback servers only.
"""

from __future__ import annotations

import json
import math
import shutil
import socket
import subprocess
import sys
import time
import tomllib
import urllib.request
from collections import Counter
from pathlib import Path

import numpy as np

from orepass_app.engine.geometry import build_geometry
import pytest
import rerun as rr

from orepass_app.recording import run_recording as record
from orepass_app.engine.geometry import BAND_HEIGHT
from orepass_app.recording.run_recording import BAND_COLOURS, FILL_COLOUR, RerunRecorder
from orepass_app.engine.scenario import load_scenario, scenario_from_dict
from orepass_app.engine.simulation import run
from rrd_tools import Rrd

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "test" / "tiny.toml"
PER_FRAME = ("/pass/particles", "/pass/contacts", "/pass/velocities", "/discharge/mass")


# -- helpers ------------------------------------------------------------------------------
class CountingStream:
    """Wraps a RecordingStream; notes every log/send_columns call with the current `step`."""

    def __init__(self, inner):
        self._inner = inner
        self.calls: list[tuple[str, str, int | None, bool]] = []
        self._step: int | None = None

    def set_time(self, timeline, **kw):
        if timeline == "step":
            self._step = kw.get("sequence")
        return self._inner.set_time(timeline, **kw)

    def log(self, entity, *args, static=False, **kw):
        self.calls.append(("log", entity, self._step, static))
        return self._inner.log(entity, *args, static=static, **kw)

    def send_columns(self, entity, *args, **kw):
        self.calls.append(("send_columns", entity, self._step, False))
        return self._inner.send_columns(entity, *args, **kw)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _rgb(packed: np.ndarray) -> np.ndarray:
    """Rerun's packed 0xRRGGBBAA colours -> (N, 3) uint8."""
    packed = np.asarray(packed, dtype=np.uint32)
    return np.column_stack([(packed >> 24) & 255, (packed >> 16) & 255,
                            (packed >> 8) & 255]).astype(np.uint8)


def _tiny_dict() -> dict:
    return tomllib.loads(TINY.read_text(encoding="utf-8"))


def _record(scenario, seed, path, **rec_kw):
    """Run with a recorder whose stream is wrapped in a CountingStream; write result.json."""
    fps = rec_kw.pop("fps", scenario.recording.fps)
    recorder = RerunRecorder(path / "recording.rrd", fps=fps, **rec_kw)
    counter = CountingStream(recorder.rec)
    recorder.rec = counter
    try:
        result = run(scenario, seed, recorder=recorder)
    finally:
        recorder.close()
    (path / "result.json").write_text(json.dumps(result.to_json_dict(with_series=True)))
    return result, recorder, counter


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny")
    scenario = load_scenario(TINY)
    result, recorder, counter = _record(scenario, 1, path)
    data = json.loads((path / "result.json").read_text())
    return dict(scenario=scenario, result=result, json=data, recorder=recorder,
                calls=counter.calls, rrd=Rrd(path / "recording.rrd"),
                path=path / "recording.rrd")


def arching_scenario():
    """A pass 24 mm wide for 8-10 mm disks (D/d 2.4). The disks are generated in one column:
    a packed column jams at the bend between the feed box and the pass while filling, so the
    pass would hold only the few disks that got through. Measured over seeds 1-8: 8/8 arch
    with friction 0.7; 0/8 at 30 or 36 mm wide; 2/8 at 24 mm with friction 0.3."""
    d = _tiny_dict()
    d["geometry"]["width_mm"] = 24.0
    d["particles"].update(size_min_mm=8.0, size_max_mm=10.0, count=150,
                          gen_x_min_mm=80.0 + 12.0 - 6.0, gen_x_max_mm=80.0 + 12.0 + 6.0)
    d["procedure"].update(flow_time_s=1.5, settle_min_s=0.5, settle_max_s=3.0)
    d["observe"]["probe_radius_mm"] = 9.0
    return scenario_from_dict(d, "test_recording:arching")


@pytest.fixture(scope="module")
def arched(tmp_path_factory):
    path = tmp_path_factory.mktemp("arched")
    result, recorder, counter = _record(arching_scenario(), 1, path, velocities=True)
    return dict(result=result, recorder=recorder, calls=counter.calls,
                rrd=Rrd(path / "recording.rrd"))


def _first_frame_after(rrd: Rrd, t: float):
    """(time, positions, radii, colours, particle ids) of the first particle frame after t."""
    rows = [r for r in rrd.rows("/pass/particles", "Points2D:positions") if r[0] > t + 1e-9]
    t0 = rows[0][0]

    def at(comp):
        return [r[2] for r in rrd.rows("/pass/particles", comp) if abs(r[0] - t0) < 1e-9][0]

    return (t0, np.array(at("Points2D:positions"), float), np.array(at("Points2D:radii"), float),
            _rgb(at("Points2D:colors")), np.array(at("particle_id"), int))


def _last_frame_before(rrd: Rrd, t: float):
    rows = [r for r in rrd.rows("/pass/particles", "Points2D:positions") if r[0] < t - 1e-9]
    t0 = rows[-1][0]
    ids = [r[2] for r in rrd.rows("/pass/particles", "particle_id") if abs(r[0] - t0) < 1e-9][0]
    cols = [r[2] for r in rrd.rows("/pass/particles", "Points2D:colors")
            if abs(r[0] - t0) < 1e-9][0]
    return t0, np.array(rows[-1][2], float), np.array(ids, int), _rgb(cols)


# -- the recording matches result.json ------------------------------------------------------
def test_file_is_complete_with_footer(tiny):
    store = tiny["rrd"].reader.store()           # LazyStore needs the footer/manifest
    assert len(store) > 0
    assert len(tiny["rrd"].reader.recordings()) == 1


def test_rerun_rrd_verify(tiny):
    cli = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(cli).exists():
        pytest.skip("no `rerun` command")
    check = subprocess.run([cli, "rrd", "verify", str(tiny["path"])], capture_output=True,
                           text=True, timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr


def test_entities_and_timelines(tiny):
    rrd, res = tiny["rrd"], tiny["json"]
    want = {"/pass/walls", "/pass/particles", "/pass/contacts", "/pass/probes", "/discharge/mass",
            "/settle/unbalanced_ratio", "/settle/kinetic_energy", "/events", "/summary"}
    want |= {f"/probes/{pid}/velocity" for pid in res["probes"]}
    assert want <= set(rrd.chunks), want - set(rrd.chunks)
    assert "/pass/velocities" not in rrd.chunks          # off by default
    assert "/pass/arch" not in rrd.chunks                # this run does not arch
    assert {"sim_time", "step"} <= rrd.timelines
    for entity in ("/pass/particles", "/discharge/mass", "/probes/10/velocity",
                   "/settle/unbalanced_ratio"):
        timed = [c for c in rrd.chunks[entity] if not c.is_static]
        assert all({"sim_time", "step"} <= set(c.timeline_names) for c in timed), entity


def test_discharged_mass(tiny):
    t, step, m = tiny["rrd"].scalars("/discharge/mass")
    res = tiny["json"]
    assert m[-1] == pytest.approx(res["discharged_mass"], rel=1e-12)
    assert np.all(np.diff(m) >= 0) and np.all(np.diff(t) > 0)
    series = res["series"]["discharge"]
    t_release = res["sim_time"] - res["flow_time"]
    np.testing.assert_allclose(m, series["mass"], rtol=1e-12)
    np.testing.assert_allclose(t, np.array(series["t"]) + t_release, atol=1e-9)
    dt = tiny["scenario"].solver.dt_s
    np.testing.assert_array_equal(step, np.rint(t / dt).astype(int))


def test_probe_series_and_steady_means(tiny):
    rrd, res, ob = tiny["rrd"], tiny["json"], tiny["scenario"].observe
    t_release = res["sim_time"] - res["flow_time"]
    compared = 0
    for pid, steady in res["probes"].items():
        s = res["series"]["probes"][pid]
        ts, v = np.array(s["t"], float), np.array(s["speed"], float)
        solid = np.array(s["solid"], float)
        fin = np.isfinite(v)
        t_log, _, v_log = rrd.scalars(f"/probes/{pid}/velocity")
        assert len(v_log) == fin.sum(), pid
        np.testing.assert_allclose(v_log, v[fin], rtol=1e-12)
        np.testing.assert_allclose(t_log, ts[fin] + t_release, atol=1e-9)
        # the steady window as observe.ProbeSampler.steady_speeds defines it
        ok = (ts >= ob.steady_after_s) & (solid >= ob.steady_fill * solid[0]) & fin
        window = (ts[fin] >= ob.steady_after_s) & (solid[fin] >= ob.steady_fill * solid[0])
        assert window.sum() == ok.sum() == res["probe_detail"][pid]["samples"]
        if steady is None:
            assert ok.sum() == 0
            continue
        assert float(v_log[window].mean()) == pytest.approx(steady, rel=1e-9)
        compared += 1
    assert compared >= 2
    assert res["flow_velocity"] == pytest.approx(
        np.mean([v for v in res["probes"].values() if v is not None]))


def test_particles_true_radii_and_ids_after_release(tiny):
    rrd, res, world = tiny["rrd"], tiny["json"], tiny["recorder"].world
    t_release = res["sim_time"] - res["flow_time"]
    t0, pos, radii, _, ids = _first_frame_after(rrd, t_release)
    assert t0 - t_release <= 1.0 / tiny["scenario"].recording.fps + 1e-9
    assert len(ids) == len(pos) == len(radii) == res["n_particles"]
    np.testing.assert_allclose(radii, world.radius[ids], rtol=1e-6)     # float32 in the file
    p = tiny["scenario"].particles                                       # diameters, mm
    assert radii.min() >= p.size_min_mm / 2 * 1e-3 * (1 - 1e-6)
    assert radii.max() <= p.size_max_mm / 2 * 1e-3 * (1 + 1e-6)
    assert radii.std() > 0                                               # not one radius


def test_colours_follow_the_seed_bands(tiny):
    rrd, res = tiny["rrd"], tiny["json"]
    t_release = res["sim_time"] - res["flow_time"]
    # before the trim: one fill colour
    _, pos_b, ids_b, fill = _last_frame_before(rrd, t_release)
    assert (fill == np.array(FILL_COLOUR, np.uint8)).all()
    # bands are set from the positions at the trim; the last settle frame is within 1/fps of
    # it and the pile had settled, so only disks near a band boundary may differ
    _, pos, _, colours, ids = _first_frame_after(rrd, t_release)
    y_before = dict(zip(ids_b.tolist(), pos_b[:, 1].tolist()))
    y = np.array([y_before[i] for i in ids])
    geom = tiny["recorder"].world.geom
    h = getattr(geom, "band_height", BAND_HEIGHT)
    band = geom.band(y)
    clear = np.abs(y / h - np.rint(y / h)) * h > 2e-3
    np.testing.assert_array_equal(colours[clear], BAND_COLOURS[band[clear]])
    assert set(band[clear].tolist()) == {0, 1}                           # both bands present
    assert (colours[y < h - 2e-3] == BAND_COLOURS[0]).all()              # band 0 yellow
    assert (colours[(y > h + 2e-3) & (y < 2 * h - 2e-3)] == BAND_COLOURS[1]).all()  # 1 blue


def test_frame_cadence(tiny):
    rrd, res, sc = tiny["rrd"], tiny["json"], tiny["scenario"]
    times = sorted({r[0] for r in rrd.rows("/pass/particles", "Points2D:positions")})
    t_release = res["sim_time"] - res["flow_time"]
    assert any(abs(t - t_release) < 1e-9 for t in times)   # the pass as the gate opens
    times = [t for t in times if abs(t - t_release) > 1e-9]
    assert abs(len(times) - res["sim_time"] * sc.recording.fps) <= 2
    gaps = np.diff(times)
    assert gaps.max() - gaps.min() < 1e-9                  # one frame every n steps
    assert gaps.mean() == pytest.approx(1.0 / sc.recording.fps, rel=0.02)


def test_other_fps_changes_the_cadence(tmp_path):
    sc = load_scenario(TINY).with_overrides(procedure={"flow_time_s": 0.05,
                                                       "settle_min_s": 0.1,
                                                       "settle_max_s": 0.1})
    result, _, _ = _record(sc, 1, tmp_path, fps=10.0, contacts=False)
    rrd = Rrd(tmp_path / "recording.rrd")
    times = sorted({r[0] for r in rrd.rows("/pass/particles", "Points2D:positions")})
    assert abs(len(times) - result.sim_time * 10.0) <= 2
    assert "/pass/contacts" not in rrd.chunks


def test_contacts_one_line_each(tiny):
    rrd = tiny["rrd"]
    strips = rrd.rows("/pass/contacts", "LineStrips2D:strips")
    radii = rrd.rows("/pass/contacts", "LineStrips2D:radii")
    colours = rrd.rows("/pass/contacts", "LineStrips2D:colors")
    assert len(strips) == len(radii) == len(colours) > 0
    busiest = max(range(len(strips)), key=lambda i: len(strips[i][2]))
    s, r = strips[busiest][2], np.array(radii[busiest][2])
    assert len(s) > 100 and len(s) == len(r) == len(colours[busiest][2])
    assert all(len(seg) == 2 for seg in s)                 # one segment per contact
    assert r.min() > 0 and r.max() > r.min()               # width varies with force


def test_walls_events_summary_probes(tiny):
    rrd, res = tiny["rrd"], tiny["json"]
    walls = rrd.rows("/pass/walls", "LineStrips2D:strips")
    names = [w.name for w in tiny["recorder"].world.geom.walls()]
    kept = [n for n in names if n not in ("gate", "box_left", "box_right")]
    assert [len(w[2]) for w in walls] == [len(names), len(kept)]   # gate + box go at release
    texts = rrd.texts("/events", "TextLog:text")
    # every entry has its own level (a missing one shows the previous row's level)
    assert len(rrd.rows("/events", "TextLog:level")) == len(texts)
    assert any("gate opened" in t and str(res["n_particles"]) in t for t in texts)
    assert any(t.startswith("run ended: " + res["end_reason"]) for t in texts)
    summary = rrd.texts("/summary", "TextDocument:text")
    assert len(summary) == 1 and f"{res['discharged_mass']:.4f}" in summary[0]
    labels = rrd.rows("/pass/probes", "LineStrips2D:labels", static=True)[0][2]
    assert labels == list(res["probes"])
    ratio = rrd.scalars("/settle/unbalanced_ratio")[2]
    assert len(ratio) >= 2
    if res["settle"]["ratio"] is not None and math.isfinite(res["settle"]["ratio"]):
        assert ratio[-1] == pytest.approx(res["settle"]["ratio"], rel=1e-12)
    ke = rrd.scalars("/settle/kinetic_energy")[2]
    assert ke[-1] == pytest.approx(res["settle"]["ke"], rel=1e-12)
    flip = rrd.rows("/pass", "Transform3D:scale", static=True)
    assert flip and list(flip[0][2][0]) == [1.0, -1.0, 1.0]


def test_blueprint_is_sent(tiny):
    """The default layout, then one fitted to the pass (the run's start), then the last, which
    also selects the flow on the time panel and plays it in a loop (the run's end)."""
    reader, res = tiny["rrd"].reader, tiny["json"]
    bps = reader.blueprints()
    assert len(bps) == 3
    assert {bp.application_id for bp in bps} == {reader.recordings()[0].application_id}
    def chunks(bp):
        return [c.to_record_batch() for c in reader.stream(store=bp).to_chunks()]

    last = [bp for bp in bps if any("TimePanelBlueprint:time_selection" in rb.schema.names
                                    for rb in chunks(bp))]
    assert len(last) == 1
    views, panel, bounds = {}, {}, []
    for rb in chunks(last[0]):
        names = rb.schema.names
        if "ViewBlueprint:class_identifier" in names:
            kind = rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
            origin = rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views.setdefault(kind, []).append(origin)
        for name in names:
            if name.startswith("TimePanelBlueprint:"):
                panel[name.split(":")[1]] = rb.column(name).to_pylist()[0][0]
            if name == "VisualBounds2D:range":
                bounds.append(rb.column(name).to_pylist()[0][0])
    assert panel["timeline"] == "sim_time" and panel["loop_mode"] == 2      # Selection
    t_release = res["sim_time"] - res["flow_time"]
    sel = panel["time_selection"]
    assert sel["min"] == pytest.approx(t_release * 1e9, abs=1e3)
    assert sel["max"] == pytest.approx(res["sim_time"] * 1e9, abs=1e3)
    (x0, x1), (y0, y1) = bounds[0]["x_range"], bounds[0]["y_range"]
    top = build_geometry(tiny["scenario"]).rise
    # the view holds the pass (y is flipped: /pass is logged y down) and little above it,
    # not the feed box standing on its top
    assert -1.2 * top < y0 < -top and 0 < y1 < 0.2 * top
    assert views["2D"] == ["/"]
    assert {"/probes", "/discharge", "/settle/unbalanced_ratio",
            "/settle/kinetic_energy"} <= set(views["TimeSeries"])
    assert x0 < 0 < x1
    assert views["TextLog"] == ["/events"] and views["TextDocument"] == ["/summary"]


# -- batching: one call per entity per frame -------------------------------------------------
def _per_frame_counts(calls):
    """Calls per (entity, step) for the per-frame entities, and the frame steps."""
    per = Counter((e, s) for _, e, s, static in calls
                  if not static and (e in PER_FRAME or e.startswith("/probes/")))
    frames = {s for _, e, s, static in calls if e == "/pass/particles" and not static}
    return per, frames


def test_one_call_per_entity_per_frame(tiny, arched):
    """Per frame: one call per per-frame entity, so the count per frame is the number of
    entities (particles, contacts, arrows if on, discharge, one per probe), not of disks."""
    per_frame = []
    for run_ in (tiny, arched):
        per, frames = _per_frame_counts(run_["calls"])
        assert len(frames) > 10
        assert max(per.values()) == 1                        # never two calls per frame
        entities = {e for e, _ in per}
        by_frame = Counter(s for _, s in per)
        assert max(by_frame.values()) <= len(entities)
        assert sum(by_frame.values()) <= len(frames) * len(entities)
        per_frame.append(len(entities))
        settle = Counter(s for _, e, s, static in run_["calls"]
                         if e == "/settle/unbalanced_ratio" and not static)
        assert max(settle.values()) == 1
        assert sum(1 for c in run_["calls"] if c[1] == "/events") <= 4
    # 450 vs 150 disks generated, the same entities (+1: arrows are on in the arched run)
    assert tiny["result"].n_generated >= 3 * arched["result"].n_generated
    assert len(tiny["result"].probes) == len(arched["result"].probes)
    assert per_frame[0] + 1 == per_frame[1]
    arrows = [c for c in arched["calls"] if c[1] == "/pass/velocities"]
    assert len(arrows) == len(_per_frame_counts(arched["calls"])[1])


def test_contact_segments_matches_the_dict_version():
    rng = np.random.default_rng(3)
    n_total = 50
    pid = np.sort(rng.choice(n_total, 30, replace=False))
    pos = rng.random((30, 2))
    a = rng.choice(n_total, 80)
    b = np.where(rng.random(80) < 0.3, -rng.integers(1, 4, 80), rng.choice(n_total, 80))
    point = rng.random((80, 2))
    seg, ok = record.contact_segments(pid, pos, a, b, point, n_total)
    # the previous implementation, per contact in Python
    centre = dict(zip(pid.tolist(), range(len(pid))))
    ia = np.array([centre.get(x, -1) for x in a.tolist()])
    ib = np.array([centre.get(x, -1) for x in b.tolist()])
    keep = ia >= 0
    start = pos[ia[keep]]
    end = np.where((ib[keep] >= 0)[:, None], pos[np.maximum(ib[keep], 0)], point[keep])
    np.testing.assert_array_equal(ok, keep)
    np.testing.assert_array_equal(seg, np.stack([start, end], axis=1))
    empty, ok0 = record.contact_segments(pid, pos, a[:0], b[:0], point[:0], n_total)
    assert empty.shape == (0, 2, 2) and ok0.shape == (0,)


# -- an arched run ---------------------------------------------------------------------------
def test_arch_is_highlighted_with_its_height(arched):
    res, rrd = arched["result"], arched["rrd"]
    assert res.arched and res.arch, "the narrow pass did not arch (see arching_scenario)"
    assert "/pass/arch" in rrd.chunks
    (t, _, pts), = rrd.rows("/pass/arch", "Points2D:positions")
    assert t == pytest.approx(res.sim_time) and len(pts) == len(res.arch["particles"])
    assert np.mean(np.array(pts)[:, 1]) == pytest.approx(res.arch["height"], abs=1e-6)
    levels = [r[2][0] for r in rrd.rows("/events", "TextLog:level")]
    texts = rrd.texts("/events", "TextLog:text")
    assert len(levels) == len(texts) and levels.count("WARN") == 1
    warn = [tx for tx in texts if "arch" in tx]
    assert any(f"height {res.arch['height']:.3f} m" in tx for tx in warn), warn
    assert "/pass/velocities" in rrd.chunks


# -- close(), spawn and serve ----------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log_a_little(recorder):
    for i in range(20):
        recorder.rec.set_time("sim_time", duration=i * 0.01)
        recorder.rec.log("/discharge/mass", rr.Scalars(float(i)))


def _n_scalars(path):
    return sum(c.num_rows for c in rr.chunk.RrdReader(path).store().stream().to_chunks()
               if c.entity_path == "/discharge/mass")


def test_close_twice_and_context_manager(tmp_path):
    with RerunRecorder(tmp_path / "a.rrd") as recorder:
        _log_a_little(recorder)
    recorder.close()
    assert _n_scalars(tmp_path / "a.rrd") == 20


def test_spawn_streams_to_the_viewer(tmp_path, monkeypatch):
    port = _free_port()
    started = {}

    def fake_spawn(bind, port, memory_limit):   # a gRPC server on loopback: the viewer
        started.update(bind=bind, port=port, memory_limit=memory_limit)
        viewer = rr.RecordingStream("fake-viewer")
        viewer.set_sinks(rr.GrpcServerSink(bind_ip=bind, port=port))
        started["viewer"] = viewer

    monkeypatch.setattr(record, "spawn_viewer", fake_spawn)
    recorder = RerunRecorder(tmp_path / "s.rrd", spawn=True, grpc_port=port,
                             memory_limit="2GB")
    try:
        assert started["port"] == port and started["bind"] == "127.0.0.1"
        assert started["memory_limit"] == "2GB"
        _log_a_little(recorder)
    finally:
        recorder.close()
        started["viewer"].disconnect()
    assert _n_scalars(tmp_path / "s.rrd") == 20


def test_spawned_viewer_gone_does_not_break_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(record, "spawn_viewer", lambda bind, port, limit: None)   # nothing listens
    recorder = RerunRecorder(tmp_path / "g.rrd", spawn=True, grpc_port=_free_port())
    _log_a_little(recorder)
    with pytest.warns(RuntimeWarning, match="live view only"):
        recorder.close()
    assert _n_scalars(tmp_path / "g.rrd") == 20


def test_serve_answers_on_loopback_and_survives_close(tmp_path):
    if not (record.port_free(record.GRPC_PORT) and record.port_free(record.WEB_PORT)):
        pytest.skip("ports 9876/9090 are taken")
    recorder = RerunRecorder(tmp_path / "w.rrd", serve=True)
    try:
        assert recorder.web_url.startswith("http://127.0.0.1:9090/")
        _log_a_little(recorder)
        deadline = time.monotonic() + 10
        while True:
            try:
                with urllib.request.urlopen("http://127.0.0.1:9090/", timeout=2) as resp:
                    assert resp.status == 200 and b"<html" in resp.read(4096).lower()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        recorder.close()                                  # the file is complete ...
        assert _n_scalars(tmp_path / "w.rrd") == 20
        with socket.create_connection(("127.0.0.1", record.GRPC_PORT), timeout=2):
            pass                                          # ... and the server still answers
    finally:
        recorder.close(stop_serving=True)
    assert recorder not in record._SERVING


def test_serve_refuses_a_taken_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(Exception, match=f"port {port} is already in use"):
            RerunRecorder(tmp_path / "x.rrd", serve=True, grpc_port=port,
                          web_port=_free_port())


def test_bad_fps():
    with pytest.raises(ValueError):
        RerunRecorder("/nonexistent/x.rrd", fps=0.0)
