"""`orepass compare --out DIR` -> DIR/compare.rrd: the comparison where the user sees it.

Entities (timeline `flow_time`, seconds since the gate opened, shared by the compared series
and the representative runs, which also keep their own `sim_time` / `step`):
  /summary/table, /summary/failures           markdown: the table worst first; the sentences
  /bars/<quantity>/measured, .../model       one bar per case (cases in study order), measured
                                             left (grey), model right (orange)
  /cases/<case>/probe_velocity/<probe>/{model,measured}   ensemble mean over seeds (line),
                                             measured values (points)
  /cases/<case>/discharge_mass/{model,measured}
  /cases/<case>/run/...                      the case's representative run (its first seed,
                                             run by the caller), as `orepass run` records it
  /cases/<case>/run/pass/residuals           each measured probe marked by its worst residual: colour
                                             green (|z| <= 2), orange (<= 3), red (fails);
                                             label: probe, z, direction
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..study.compare import LABELS, Comparison
from ..engine.geometry import build_geometry, probe_points
from .atomic import atomic_path
from .rrd_whole import flush_file_sink, rrd_problem
from ..engine.scenario import mm

MEASURED_COLOUR, MODEL_COLOUR = (180, 180, 180), (240, 140, 40)
GREEN, ORANGE, RED = (60, 200, 90), (240, 170, 40), (230, 40, 40)
BAR_QUANTITIES = ("flow_velocity", "arched", "discharge_rate")


def z_colour(z: float | None, z_fail: float) -> tuple[int, int, int]:
    """Green within 2, orange up to the file's failing level, red beyond it or no value."""
    if z is None or abs(z) > z_fail:
        return RED
    return GREEN if abs(z) <= 2.0 else ORANGE


def table_markdown(cmp: Comparison, limit: int = 200) -> str:
    lines = ["| case | quantity | probe | time s | measured ± sigma | model ± spread | residual "
             "| z | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for r in cmp.rows[:limit]:
        model = "-" if r.model is None else f"{r.model:.4g} ± {r.model_spread:.2g}"
        res = "-" if r.residual is None else f"{r.residual:+.3g}"
        z = "-" if r.z is None else f"{r.z:+.1f}"
        lines.append(f"| {r.case} | {r.quantity} | {'' if r.probe is None else r.probe} | "
                     f"{'' if r.time is None else f'{r.time:g}'} | {r.measured:.4g} ± "
                     f"{r.sigma:.2g} | {model} | {res} | {z} | "
                     f"{'agrees' if r.agrees else 'fails'} |")
    if len(cmp.rows) > limit:
        lines.append(f"| ... {len(cmp.rows) - limit} more rows in compare.json | | | | | | | | |")
    score = "-" if cmp.score is None else f"{cmp.score:.2f}"
    lines += ["", f"**score** (chi-square per measured value): {score} over {cmp.n_scored} "
                  f"values; 99% band if the model agrees: {cmp.band[0]:.2f}-{cmp.band[1]:.2f}"]
    return "\n".join(lines)


def failures_markdown(cmp: Comparison) -> str:
    lines = [f"- {f['sentence']}" for f in cmp.failures]
    if cmp.systematic:
        lines.append(f"- The score {cmp.score:.2f} lies above the 99% band "
                     f"({cmp.band[1]:.2f}): the model disagrees with the data as a whole.")
    return "\n".join(lines) or ("The model agrees with every measured value "
                                 f"(|z| <= {cmp.z_fail:.3g}).")


def _mean_series(results, probe: str) -> tuple[np.ndarray, np.ndarray]:
    """The ensemble mean of one probe's speed over time (samples share the probe cadence)."""
    series = [r.series["probes"][probe] for r in results]
    n = max(len(s["t"]) for s in series)
    t = np.asarray(next(s["t"] for s in series if len(s["t"]) == n), float)
    v = np.full((len(series), n), np.nan)
    for i, s in enumerate(series):
        v[i, :len(s["speed"])] = np.asarray(s["speed"], float)
    counts = np.isfinite(v).sum(axis=0)        # a probe empty in every seed: nan, no warning
    mean = np.where(counts > 0, np.nansum(v, axis=0) / np.maximum(counts, 1), np.nan)
    return t, mean


def _send(rec, entity: str, t, v) -> None:
    t, v = np.asarray(t, float), np.asarray(v, float)
    ok = np.isfinite(t) & np.isfinite(v)
    if ok.any():
        rec.send_columns(entity, indexes=[rr.TimeColumn("flow_time", duration=t[ok])],
                         columns=rr.Scalars.columns(scalars=v[ok]))


def _log_case_series(rec, case: str, cmp: Comparison, results) -> None:
    rows = [r for r in cmp.rows if r.case == case]
    for probe in sorted({r.probe for r in rows if r.quantity == "probe_velocity"}):
        base = f"/cases/{case}/probe_velocity/{probe}"
        rec.log(f"{base}/model", rr.SeriesLines(colors=MODEL_COLOUR,
                                                 names=f"probe {probe} model"), static=True)
        rec.log(f"{base}/measured", rr.SeriesPoints(colors=MEASURED_COLOUR,
                                                     names=f"probe {probe} measured",
                                                     marker_sizes=4.0), static=True)
        _send(rec, f"{base}/model", *_mean_series(results, str(probe)))
        meas = sorted((r.time, r.measured) for r in rows
                      if r.quantity == "probe_velocity" and r.probe == probe)
        _send(rec, f"{base}/measured", [m[0] for m in meas], [m[1] for m in meas])
    mass_rows = sorted((r.time, r.measured) for r in rows if r.quantity == "discharge_mass")
    base = f"/cases/{case}/discharge_mass"
    rec.log(f"{base}/model", rr.SeriesLines(colors=MODEL_COLOUR, names="model (mean of seeds)"),
            static=True)
    rec.log(f"{base}/measured", rr.SeriesPoints(colors=MEASURED_COLOUR, names="measured",
                                                 marker_sizes=4.0), static=True)
    t_end = max(r.flow_time for r in results)
    grid = np.linspace(0.0, t_end, 200)
    model = np.mean([np.interp(grid, r.series["discharge"]["t"] or [0.0],
                               r.series["discharge"]["mass"] or [0.0]) for r in results],
                    axis=0)
    _send(rec, f"{base}/model", grid, model)
    _send(rec, f"{base}/measured", [m[0] for m in mass_rows], [m[1] for m in mass_rows])


def _log_residual_markers(rec, case_obj, cmp: Comparison) -> None:
    """Each probe at its place in the pass, coloured and labelled by its worst residual."""
    geom = build_geometry(case_obj.scenario)
    pts, colours, labels = [], [], []
    for pid, x, y in probe_points(case_obj.scenario, geom):
        rows = [r for r in cmp.rows if r.case == case_obj.name and r.probe == pid]
        if not rows:                    # not measured: the run's own probe ring shows it
            continue
        pts.append((x, y))
        worst = max(rows, key=lambda r: math.inf if r.z is None else abs(r.z))
        colours.append(z_colour(worst.z, cmp.z_fail))
        z = "no model value" if worst.z is None else f"z {worst.z:+.1f}"
        n_fail = sum(not r.agrees for r in rows)
        labels.append(f"{pid}: {z}, {n_fail}/{len(rows)} fail"
                      + (f" ({worst.direction})" if n_fail else ""))
    if not pts:
        return
    radius = mm(case_obj.scenario.observe.probe_radius_mm) * 0.6
    rec.log(f"/cases/{case_obj.name}/run/pass/residuals",
            rr.Points2D(pts, radii=radius, colors=colours, labels=labels, draw_order=50.0,
                        show_labels=True), static=True)


def _bar_quantities(cmp: Comparison) -> list[str]:
    return [q for q in BAR_QUANTITIES
            if any(r.quantity == q and r.probe is None for r in cmp.rows)]


def _log_bars(rec, study, cmp: Comparison) -> None:
    """One bar pair per measured case at the case's index in the study (unmeasured cases
    leave a gap, never a zero bar); a missing model value is left out too."""
    names = [c.name for c in study.cases]
    for q in _bar_quantities(cmp):
        meas_x, meas, mod_x, mod = [], [], [], []
        for i, case in enumerate(names):
            hit = [r for r in cmp.rows if r.case == case and r.quantity == q and r.probe is None]
            if hit:
                meas_x.append(i - 0.2)
                meas.append(hit[0].measured)
                if hit[0].model is not None:
                    mod_x.append(i + 0.2)
                    mod.append(hit[0].model)
        rec.log(f"/bars/{q}/measured", rr.BarChart(meas, abscissa=meas_x,
                                                   widths=[0.38] * len(meas),
                                                   color=MEASURED_COLOUR), static=True)
        if mod:
            rec.log(f"/bars/{q}/model", rr.BarChart(mod, abscissa=mod_x,
                                                    widths=[0.38] * len(mod),
                                                    color=MODEL_COLOUR), static=True)


def compare_blueprint(study, cmp: Comparison, flow_end: float | None = None
                      ) -> rrb.Blueprint:
    """A summary tab, then a tab per case: its representative run (the view fitted to its
    pass) beside the measured and model series. `flow_end`: the longest representative run's
    flow time, s; the time panel then selects the flow and plays it in a loop, so the
    recording opens on the flow, not on its last frame."""
    from ..engine.geometry import build_geometry
    from .run_recording import _loop_over, pass_bounds

    tabs = [rrb.Horizontal(
        rrb.Vertical(rrb.TextDocumentView(origin="/summary/failures", name="where it fails"),
                     rrb.TextDocumentView(origin="/summary/table", name="table, worst first"),
                     row_shares=[1, 3]),
        rrb.Vertical(*[rrb.BarChartView(origin=f"/bars/{q}", name=f"{LABELS[q]}: measured "
                                        f"(grey) vs model (orange); x = case "
                                        + ", ".join(f"{i} {c.name}"
                                                    for i, c in enumerate(study.cases)))
                       for q in _bar_quantities(cmp)]),
        name="summary")]
    for case in study.cases:
        quantities = {r.quantity for r in cmp.rows if r.case == case.name}
        plots = []
        if "probe_velocity" in quantities:
            plots.append(rrb.TimeSeriesView(
                origin=f"/cases/{case.name}/probe_velocity",
                name="probe velocity (m/s): model line, measured points"))
        plots.append(rrb.TimeSeriesView(origin=f"/cases/{case.name}/discharge_mass",
                                        name="discharged mass (kg): model line"
                                        + (", measured points" if "discharge_mass" in quantities
                                           else "")))
        plots.append(rrb.TimeSeriesView(origin=f"/cases/{case.name}/run/probes",
                                        name="representative run: probe speeds (m/s)",
                                        plot_legend=rrb.Corner2D.RightTop))
        x_range, y_range = pass_bounds(build_geometry(case.scenario))
        tabs.append(rrb.Horizontal(
            rrb.Spatial2DView(origin=f"/cases/{case.name}/run",
                              contents=f"/cases/{case.name}/run/pass/**",
                              name=f"{case.name}: run and residuals",
                              visual_bounds=rrb.VisualBounds2D(x_range=x_range,
                                                               y_range=y_range)),
            rrb.Vertical(*plots), name=case.name))
    # flow_time: the measured series, the model's and the runs share it (seconds since the
    # gate opened); the time panel opens on it
    panel = dict(timeline="flow_time", state="collapsed")
    if flow_end:
        panel.update(_loop_over(0.0, flow_end))
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(**panel), collapse_panels=True)


@contextmanager
def compare_recording(path: Path, study, cmp: Comparison,
                      ensembles: dict) -> Iterator[Callable[[object], object]]:
    """Write the comparison into `path` (named `path.partial` until the block ends without an
    error); yields `run_recorder(case)`, a run recorder that streams into this recording under
    /cases/<case>/run, for the representative runs the caller makes (this writer runs no
    simulation)."""
    from .run_recording import RerunRecorder

    rec = rr.RecordingStream("orepass", recording_id=f"compare-{study.name}")

    def run_recorder(case):
        return RerunRecorder(path, fps=case.scenario.recording.fps,
                             contacts=case.scenario.recording.contacts, stream=rec,
                             prefix=f"/cases/{case.name}/run")

    with atomic_path(path, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
        rec.set_sinks(rr.FileSink(str(tmp)), default_blueprint=compare_blueprint(study, cmp))
        try:
            rec.log("/summary/table", rr.TextDocument(table_markdown(cmp),
                                                      media_type="text/markdown"), static=True)
            rec.log("/summary/failures", rr.TextDocument(failures_markdown(cmp),
                                                         media_type="text/markdown"),
                    static=True)
            _log_bars(rec, study, cmp)
            for case in study.cases:
                _log_case_series(rec, case.name, cmp, ensembles[case.name])
                _log_residual_markers(rec, case, cmp)
            yield run_recorder
            ends = [ensembles[c.name][0].flow_time for c in study.cases if ensembles[c.name]]
            if ends and max(ends) > 0:      # the representative runs are these first seeds
                rr.send_blueprint(compare_blueprint(study, cmp, max(ends)), recording=rec)
            flush_file_sink(rec)
        finally:
            rec.disconnect()
