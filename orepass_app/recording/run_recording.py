"""Everything Rerun: one recording per run, batched (one call per entity per frame).

Entities (timelines `sim_time` and `step`, and from the gate's opening `flow_time`, seconds
since it opened; SI units, y up as in the simulation):
  /pass                                  a static y-flip, so the 2D view (y down) shows y up
  /pass/walls                            the walls present (the feed box and gate until removed)
  /pass/probes                           measurement circles, labelled with their ids (static)
  /pass/particles                        disks: Points2D with true radii (m); polygons:
                                         LineStrips2D, each grain's true outline at its
                                         orientation; the seed's colour bands after the trim
                                         (band 0 yellow, band 1 blue), plus a `particle_id`
                                         column (the ids result.json uses)
  /pass/contacts                         force chains: one line per contact, width/colour ~ force
                                         (polygons: centre -> contact point -> centre)
  /pass/velocities                       optional arrows (vector = velocity x VELOCITY_SCALE_S)
  /pass/arch                             the arch's disks and chain, once found
  /probes/<id>/velocity                  mean downward speed in each circle, m/s
  /discharge/mass                        cumulative discharged mass, kg
  /settle/unbalanced_ratio, /settle/kinetic_energy   the settling diagnostic
  /events                                text log (gate opened, arch formed and where, end)
  /summary                               the result as a markdown table (static)

Per frame the recorder makes one `log` call per scene entity and one `send_columns` call per
series entity (the samples gathered since the previous frame), whatever the particle count.
"""

from __future__ import annotations

import inspect
import math
import warnings
from pathlib import Path
from urllib.parse import quote

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

try:    # writes a file sink's footer while leaving streaming sinks (the gRPC server) open
    from rerun_bindings import finalize_deferred_sinks as _finalize_files
except ImportError:                     # pragma: no cover - older or newer rerun-sdk
    _finalize_files = None

from ..errors import InputError
from .rrd_whole import rrd_problem
from .viewer_process import (GRPC_PORT, LOCALHOST, WEB_PORT, check_bind, port_free,
                             serve_web_viewer, spawn_viewer, url_host)
from .viewer_process import stop as stop_process
from ..engine.observers import DischargeCounter, Frame, ProbeSampler
from ..engine.world import World

FILL_COLOUR = (230, 200, 40)            # the seed's `plot add ball yellow`
BAND_COLOURS = np.array([[230, 200, 40], [60, 90, 160]], dtype=np.uint8)   # band 0, band 1
WALL_COLOUR = (170, 170, 170)           # light grey: the viewer's background is near black
PROBE_COLOUR = (200, 40, 160)
ARCH_COLOUR = (230, 30, 30)
VELOCITY_SCALE_S = 0.05                 # an arrow is the distance covered in 50 ms
FLUSH_TIMEOUT_S = 30.0
# draw order in the 2D view (higher is drawn on top): force chains over the disks
DRAW_WALLS, DRAW_PARTICLES, DRAW_CONTACTS, DRAW_VELOCITIES, DRAW_PROBES, DRAW_ARCH = (
    20.0, 30.0, 35.0, 36.0, 38.0, 40.0)

# Recorders whose gRPC server must outlive `close()` (see `RerunRecorder.close`).
_SERVING: list = []


def blueprint(bounds: tuple | None = None, flow: tuple[float, float] | None = None
              ) -> rrb.Blueprint:
    """The 2D view of the pass beside the plots and the text panels. `bounds`: the view's
    (x range, y range) in the viewer's frame, fitted to the pass (pass_bounds), so the feed
    box above it does not shrink the pass to a strip before the release; `flow`: the
    simulated seconds from the release to the end, which the time panel selects and plays in
    a loop, so the recording opens on the flow rather than on its last, empty frame. The
    time panel shows seconds (sim_time), not step numbers."""
    view = dict(visual_bounds=rrb.VisualBounds2D(x_range=bounds[0], y_range=bounds[1])
                ) if bounds else {}
    panel = dict(timeline="sim_time")
    if flow is not None:
        panel.update(_loop_over(*flow))
    return rrb.Blueprint(
        rrb.Horizontal(
            # origin "/" so the y-flip logged on /pass applies to everything drawn
            rrb.Spatial2DView(origin="/", contents="/pass/**", name="ore pass", **view),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/probes", name="probe downward speed (m/s)",
                                   plot_legend=rrb.PlotLegend(visible=True)),
                rrb.TimeSeriesView(origin="/discharge", name="discharged mass (kg)"),
                rrb.Tabs(
                    rrb.TextLogView(origin="/events", name="events"),
                    rrb.TimeSeriesView(origin="/settle/unbalanced_ratio",
                                       name="settling: mean unbalanced force ratio"),
                    rrb.TimeSeriesView(origin="/settle/kinetic_energy",
                                       name="settling: kinetic energy (J/kg)"),
                    rrb.TextDocumentView(origin="/summary", name="summary"),
                ),
                row_shares=[3, 2, 2],
            ),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(state="collapsed", **panel),
        collapse_panels=True,
    )


# rerun-sdk 0.46 took `play_state` out of rrb.TimePanel (0.41 has it); without it the
# selection is still made and looped, and the viewer decides whether it plays
_PANEL_PLAY_STATE = "play_state" in inspect.signature(rrb.TimePanel.__init__).parameters


def _loop_over(t0: float, t1: float) -> dict:
    """rrb.TimePanel keywords: select [t0, t1] s on the panel's timeline, loop over it and
    (where this rerun-sdk can say so) play it."""
    panel = dict(time_selection=_time_range(t0, t1), loop_mode="selection")
    if _PANEL_PLAY_STATE:
        panel["play_state"] = "playing"
    return panel


def _time_range(t0: float, t1: float):
    """A selection on a duration timeline, in its nanoseconds."""
    from rerun.encodings import AbsoluteTimeRange

    return AbsoluteTimeRange(min=int(t0 * 1e9), max=int(t1 * 1e9))


def pass_bounds(geom, margin: float = 0.08) -> tuple[list[float], list[float]]:
    """The pass without its feed box, in the viewer's frame (y flipped: /pass is logged with
    y down), with `margin` of its height around it."""
    pts = np.array([p for wall in geom.walls(with_box=False) for p in (wall.a, wall.b)])
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    pad = margin * max(x1 - x0, y1 - y0)
    return [float(x0 - pad), float(x1 + pad)], [float(-y1 - pad), float(-y0 + pad)]


def force_style(force: np.ndarray, d_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Line radius and colour per contact: thicker and redder with force (relative to mean)."""
    mean = float(force.mean()) if len(force) else 1.0
    rel = force / mean if mean > 0 else force
    radii = (0.08 * d_min * np.clip(rel, 0.1, 4.0)).astype(np.float32)
    t = np.clip(rel / 3.0, 0.0, 1.0)
    colours = np.column_stack([40 + 215 * t, 60 * (1 - t), 255 * (1 - t)]).astype(np.uint8)
    return radii, colours


def contact_segments(pid: np.ndarray, pos: np.ndarray, a: np.ndarray, b: np.ndarray,
                     point: np.ndarray, n_total: int,
                     through_point: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(M', 2, 2) segments centre-to-centre (or centre-to-contact point for a wall) and the
    mask of the contacts kept (those whose first particle is in the state). With
    `through_point`, (M', 3, 2) strips centre -> contact point -> centre: a polygon's contact
    point is off the line between the centres."""
    row = np.full(n_total, -1, dtype=np.int64)
    row[pid] = np.arange(len(pid))
    ia = row.take(a)
    ib = np.where(b >= 0, row.take(np.clip(b, 0, n_total - 1)), -1)
    ok = ia >= 0
    ia, ib = ia[ok], ib[ok]
    seg = np.empty((len(ia), 3 if through_point else 2, 2))
    seg[:, 0] = np.take(pos, ia, axis=0)        # np.take: ~10x faster than pos[ia] here
    seg[:, -1] = np.where((ib >= 0)[:, None], np.take(pos, np.maximum(ib, 0), axis=0),
                          point[ok])
    if through_point:
        seg[:, 1] = point[ok]
    return seg, ok


def padded_outlines(outlines) -> np.ndarray:
    """(N, Q, 2) closed outlines in the body frame, each padded to the longest by repeating
    its first point, so a frame's grains go to Rerun as one array."""
    q = max(len(o) for o in outlines) + 1
    out = np.empty((len(outlines), q, 2))
    for i, o in enumerate(outlines):
        out[i, :len(o)] = o
        out[i, len(o):] = o[0]
    return out


def placed_outlines(body_frame: np.ndarray, pos: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Outlines rotated by each grain's angle and moved to its position."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x, y = body_frame[:, :, 0], body_frame[:, :, 1]
    return np.stack([c * x - s * y + pos[:, 0:1], s * x + c * y + pos[:, 1:2]], axis=-1)


class RerunRecorder:
    """Attached to a run like an OpenMM reporter; writes `path` and optionally streams live.

    `spawn`: also stream to a native viewer started on this machine. `serve`: also host a gRPC
    server on `bind`:`grpc_port` and the web viewer on `bind`:`web_port`; the server keeps
    the recording for late browsers after `close()` until the process ends (see `close`).
    Both listen on `bind` only, 127.0.0.1 unless the caller says otherwise: a recording is
    nobody else's business (viewer_process.py says how: rerun 0.46's serve_web_viewer and
    spawn take no address).
    """

    def __init__(self, path: str | Path, *, fps: float = 30.0, contacts: bool = True,
                 velocities: bool = False, spawn: bool = False, serve: bool = False,
                 recording_id: str | None = None, app_id: str = "orepass",
                 grpc_port: int = GRPC_PORT, web_port: int = WEB_PORT,
                 stream: rr.RecordingStream | None = None, prefix: str = "",
                 bind: str = LOCALHOST, memory_limit: str = "75%"):
        if not (fps > 0 and math.isfinite(fps)):
            raise ValueError(f"fps must be a positive number, got {fps}")
        self.path = Path(path)
        self.prefix = prefix.rstrip("/")
        self.period_s = 1.0 / fps
        self.contacts, self.velocities = contacts, velocities
        self.serving = serve
        self.web_url: str | None = None
        self._closed = False
        self.flush_error: str | None = None     # what the last failed flush said
        self._web = self._viewer = None     # the web viewer's and native viewer's processes
        bind = check_bind(bind)
        host = url_host(bind)
        if serve:
            for port in (grpc_port, web_port):
                if not port_free(port, bind):
                    raise InputError("--serve", "port", f"port {port} is already in use (another "
                                                        f"viewer or run?); stop it and retry")
        self._sent: dict[str, int] = {}
        self._t_release = 0.0
        self._discharge: DischargeCounter | None = None
        self._owned = stream is None
        if stream is not None:          # a run inside a larger recording (orepass compare)
            self.rec = stream
            return
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id)
        if self.path.is_symlink():      # a link named like the recording: never write through
            self.path.unlink()
        sinks: list = [rr.FileSink(str(self.path))]
        if spawn:
            port = grpc_port + 1 if serve else grpc_port
            self._viewer = spawn_viewer(bind, port, memory_limit)   # rr.spawn: every interface
            sinks.append(rr.GrpcSink(f"rerun+http://{host}:{port}/proxy"))
        if serve:
            sinks.append(rr.GrpcServerSink(bind_ip=bind, port=grpc_port))
        self.rec.set_sinks(*sinks, default_blueprint=blueprint())
        if serve:
            proxy = f"rerun+http://{host}:{grpc_port}/proxy"
            try:        # rr.serve_web_viewer would listen on every interface
                self._web = serve_web_viewer(bind, web_port, proxy)
            except InputError:
                self.rec.disconnect()
                raise
            self.web_url = f"http://{host}:{web_port}/?url={quote(proxy, safe='')}"

    # -- run loop hooks -------------------------------------------------------------------
    def start(self, world: World, probes: ProbeSampler, discharge: DischargeCounter) -> None:
        self.world, self._discharge, self._probes = world, discharge, probes
        rec = self.rec
        rec.log(self.prefix + "/pass", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        ang = np.linspace(0, 2 * math.pi, 49)
        circles = [np.column_stack([p.x + probes.radius * np.cos(ang),
                                    p.y + probes.radius * np.sin(ang)]) for p in probes.series]
        rec.log(self.prefix + "/pass/probes", rr.LineStrips2D(circles, radii=0.0015, colors=PROBE_COLOUR,
                                                labels=[str(p.id) for p in probes.series],
                                                draw_order=DRAW_PROBES), static=True)
        for p in probes.series:
            rec.log(f"{self.prefix}/probes/{p.id}/velocity", rr.SeriesLines(names=f"probe {p.id}"),
                    static=True)
        rec.log(self.prefix + "/discharge/mass", rr.SeriesLines(names="discharged mass (kg)"), static=True)
        rec.log(self.prefix + "/settle/unbalanced_ratio",
                rr.SeriesLines(names="mean unbalanced force / mean contact force"), static=True)
        rec.log(self.prefix + "/settle/kinetic_energy", rr.SeriesLines(names="kinetic energy per mass (J/kg)"),
                static=True)
        self._d_min = float(2 * world.radius.min()) if len(world.radius) else 0.01
        self._outlines = (padded_outlines(world.shapes.outline)
                          if world.shapes is not None and len(world.radius) else None)
        self.rec.reset_time()       # a case after another in one stream starts clean
        self.rec.set_time("sim_time", duration=world.time)
        self.rec.set_time("step", sequence=world.steps)
        self._bounds = pass_bounds(world.geom)
        if self._owned:
            rr.send_blueprint(blueprint(self._bounds), recording=self.rec)
        self._log_walls()

    def _log_walls(self) -> None:
        """The walls present now (the gate and the feed box disappear when removed)."""
        geom, w = self.world.geom, self.world
        strips = [[wall.a, wall.b] for wall in geom.walls() if w.has_wall(wall.name)]
        self.rec.log(self.prefix + "/pass/walls", rr.LineStrips2D(strips, radii=geom.thickness,
                                                    colors=WALL_COLOUR, draw_order=DRAW_WALLS))

    def _time(self, fr: Frame) -> None:
        if fr.t_flow is None:       # fill and settle: no flow_time (nor a previous case's)
            self.rec.reset_time()
        self.rec.set_time("sim_time", duration=fr.t)
        self.rec.set_time("step", sequence=fr.step)
        if fr.t_flow is not None:       # after the release: seconds since the gate opened
            self.rec.set_time("flow_time", duration=fr.t_flow)

    def frame(self, fr: Frame, colour_band: np.ndarray | None) -> None:
        """One frame: particles, contacts, (velocities), and the new series samples."""
        rec, st, w = self.rec, fr.state, self.world
        self._time(fr)
        colours = (BAND_COLOURS[colour_band[st.pid]] if colour_band is not None
                   else np.array([FILL_COLOUR], np.uint8))
        if self._outlines is None:
            grains = rr.Points2D(st.pos, radii=w.radius[st.pid], colors=colours,
                                 draw_order=DRAW_PARTICLES)
        else:
            grains = rr.LineStrips2D(placed_outlines(self._outlines[st.pid], st.pos, st.angle),
                                     radii=0.06 * self._d_min, colors=colours,
                                     draw_order=DRAW_PARTICLES)
        rec.log(self.prefix + "/pass/particles", grains,
                rr.AnyValues(particle_id=st.pid.astype(np.int64)))
        if self.contacts:
            c = fr.contacts
            segments, ok = contact_segments(st.pid, st.pos, c.a, c.b, c.point, len(w.radius),
                                            through_point=self._outlines is not None)
            radii, cols = force_style(c.force(w.dt)[ok], self._d_min)
            rec.log(self.prefix + "/pass/contacts", rr.LineStrips2D(segments, radii=radii, colors=cols,
                                                      draw_order=DRAW_CONTACTS))
        if self.velocities:
            rec.log(self.prefix + "/pass/velocities",
                    rr.Arrows2D(vectors=st.vel * VELOCITY_SCALE_S, origins=st.pos,
                                radii=0.1 * self._d_min, draw_order=DRAW_VELOCITIES))
        self._flush_series()

    def _flush_series(self) -> None:
        """Send the probe and discharge samples gathered since the last frame, one call each."""
        for p in self._probes.series:
            self._send(f"/probes/{p.id}/velocity", p.t, p.speed)
        d = self._discharge
        self._send("/discharge/mass", d.t, d.cum_mass)

    def _send(self, entity: str, t: list, v: list) -> None:
        k = self._sent.get(entity, 0)
        n = min(len(t), len(v))
        if n <= k:
            return
        tt = np.asarray(t[k:n], float) + self._t_release
        vv = np.asarray(v[k:n], float)
        ok = np.isfinite(vv) & np.isfinite(tt)
        if ok.any():
            steps = np.rint(tt[ok] / self.world.dt).astype(np.int64)
            self.rec.send_columns(self.prefix + entity,
                                  indexes=[rr.TimeColumn("sim_time", duration=tt[ok]),
                                           rr.TimeColumn("step", sequence=steps),
                                           rr.TimeColumn("flow_time",
                                                         duration=tt[ok] - self._t_release)],
                                  columns=rr.Scalars.columns(scalars=vv[ok]))
        self._sent[entity] = n

    def release(self, fr: Frame, n_particles: int) -> None:
        """The gate opened: series times from here on count from `fr.t`."""
        self._t_release = fr.t
        self._time(fr)
        self._log_walls()
        self.event(fr, f"gate opened at t = {fr.t:.3f} s with {n_particles} particles in the "
                       f"pass")

    def settle_point(self, t: float, ratio: float, ke: float) -> None:
        self.rec.reset_time()
        self.rec.set_time("sim_time", duration=t)
        self.rec.set_time("step", sequence=self.world.steps)
        if math.isfinite(ratio):
            self.rec.log(self.prefix + "/settle/unbalanced_ratio", rr.Scalars(ratio))
        if math.isfinite(ke):
            self.rec.log(self.prefix + "/settle/kinetic_energy", rr.Scalars(ke))

    def event(self, fr: Frame, text: str, level: str = "INFO") -> None:
        self._time(fr)
        self.rec.log(self.prefix + "/events", rr.TextLog(text, level=level))

    def finish(self, result, probes: ProbeSampler, discharge: DischargeCounter) -> None:
        rec = self.rec
        rec.set_time("sim_time", duration=result.sim_time)
        rec.set_time("step", sequence=result.steps)
        self._flush_series()                    # the samples after the last frame
        if result.arch:
            a = result.arch
            pids = np.asarray(a["particles"], dtype=np.int64)
            st = self.world.read_state()
            row = np.full(len(self.world.radius), -1, dtype=np.int64)
            row[st.pid] = np.arange(len(st.pid))
            rows = row[pids]
            pts, radii = st.pos[rows[rows >= 0]], self.world.radius[pids[rows >= 0]]
            rec.log(self.prefix + "/pass/arch",
                    rr.Points2D(pts, radii=radii * 1.05, colors=ARCH_COLOUR,
                                draw_order=DRAW_ARCH),
                    rr.LineStrips2D([pts], radii=0.15 * self._d_min, colors=ARCH_COLOUR,
                                    draw_order=DRAW_ARCH))
            rec.log(self.prefix + "/events", rr.TextLog(
                f"arch of {len(pids)} particles formed at height {a['height']:.3f} m "
                f"({a['axial_position']:.3f} m along the pass, y {a['y_min']:.3f} to "
                f"{a['y_max']:.3f} m), x = {a['x']:.3f} m; flow stopped "
                f"{result.flow_time:.2f} s after the gate opened", level="WARN"))
        elif result.arched:
            rec.log(self.prefix + "/events", rr.TextLog(
                "flow stopped (arched) but no wall-to-wall chain of contacts was found",
                level="WARN"))
        fv = "-" if result.flow_velocity is None else f"{result.flow_velocity:.4f} m/s"
        rec.log(self.prefix + "/events", rr.TextLog(f"run ended: {result.end_reason}; flow velocity {fv}; "
                                      f"discharged {result.discharged_mass:.3f} kg",
                                      level="INFO"))    # explicit: else the viewer shows the
                                                        # previous row's level at this time
        rec.log(self.prefix + "/summary", rr.TextDocument(summary_markdown(result), media_type="text/markdown"),
                static=True)
        if self._owned and result.flow_time > 0:    # open on the flow, played in a loop
            rr.send_blueprint(blueprint(self._bounds, (self._t_release, result.sim_time)),
                              recording=rec)

    # -- lifetime -------------------------------------------------------------------------
    def _flush(self) -> None:
        """Flush; a live viewer that went away must not stop the run (the file is separate)."""
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:
            self.flush_error = str(exc)
            if "file" in str(exc).lower():      # the file sink: file_problem() says so, as an error
                return
            warnings.warn(f"Rerun: {exc} (live view only; {self.path} is still written)",
                          RuntimeWarning, stacklevel=3)

    def close(self, *, stop_serving: bool = False) -> None:
        """Complete the .rrd (flush, footer) and close it; safe to call twice.

        With `serve`, the gRPC server stays up after the file is closed, so a browser opened
        later still gets the whole recording, until the process ends or
        `close(stop_serving=True)`. A spawned viewer keeps what it received.
        """
        if not self._owned:             # the owner of the stream closes it
            self._closed = True
            return
        if self._closed:
            if stop_serving and self in _SERVING:
                _SERVING.remove(self)
                self.rec.disconnect()
                self._stop_web()
            return
        self._closed = True
        self._flush()
        if _finalize_files is not None:
            _finalize_files(recording=self.rec.to_native())  # footer now, whatever follows
            if self.serving and not stop_serving:
                _SERVING.append(self)                        # keep the server (and its data)
                self.world = self._probes = self._discharge = None   # but not the run
                return
        self.rec.disconnect()
        self._stop_web()

    def file_problem(self) -> str | None:
        """After `close()`: why the .rrd is not a whole recording, or None if it is (the
        footer check of rrd_whole.py; a flush that failed is named too)."""
        if not self._owned or _finalize_files is None:
            return None
        return rrd_problem(self.path, self.flush_error)

    def _stop_web(self) -> None:
        if self._web is not None:
            stop_process(self._web)
            self._web = None

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def summary_markdown(result) -> str:
    rows = [("scenario", result.scenario), ("seed", result.seed),
            ("particles at release", result.n_particles), ("arched", result.arched),
            ("flow velocity (m/s)", result.flow_velocity),
            ("discharged mass (kg)", f"{result.discharged_mass:.4f}"),
            ("end", result.end_reason), ("simulated time (s)", f"{result.sim_time:.3f}"),
            ("steps", result.steps)]
    if result.arch:
        rows.append(("arch height (m)", f"{result.arch['height']:.3f}"))
    lines = ["| quantity | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    lines += ["", "| probe | steady downward speed (m/s) |", "|---|---|"]
    lines += [f"| {k} | {'-' if v is None else f'{v:.4f}'} |" for k, v in result.probes.items()]
    return "\n".join(lines)
