"""The hang-up chart's recording: OUT/hangup.rrd.

Entities (timeline `D_over_d_x100`, the pass width over the largest size times 100, so the
series' x axis reads 250, 300, 400 ... for D/d 2.5, 3, 4 ...):
  /chart/<shape>/p, .../ci_low, .../ci_high   P(hang-up) and its Wilson 95 % bounds per shape
  /chart/hambley/<band>                       Hambley's band limits (P from, P to) over its D/d
  /table                                      markdown: every point with its interval
  /arched_run/...                             one arched run replayed in this process (same
                                              scenario and seed, so the same run), as
                                              `orepass run` records it: the outlines, the
                                              force chains and the arch chain at the end
"""

from __future__ import annotations

import re
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import rerun as rr
import rerun.blueprint as rrb

from .atomic import atomic_path
from .rrd_whole import flush_file_sink, rrd_problem

SHAPE_COLOURS = [(60, 120, 220), (230, 120, 30), (40, 170, 90), (200, 60, 160)]
BAND_COLOURS = {"no flow": (220, 60, 60), "uncertain": (230, 160, 40), "flow": (60, 180, 90)}


def entity_name(label: str) -> str:
    """A curve label as an entity path part: 'angular (a = 0.8)' -> 'angular_a_0.8'."""
    return re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9.]+", "_", label)).strip("_")


def table_markdown(table: dict) -> str:
    lines = ["| shape | D/d | hung / runs | P(hang-up) | Wilson 95 % | Hambley | in band |",
             "|---|---|---|---|---|---|---|"]
    for c in table["curves"]:
        for p in c["points"]:
            pv = "-" if p["p"] is None else f"{p['p']:.2f}"
            lines.append(f"| {c['label']} | {p['ratio']:g} | {p['hung']} / {p['n']} | {pv} | "
                         f"[{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}] | {p['hambley']} | "
                         f"{'-' if p['in_band'] is None else ('yes' if p['in_band'] else 'no')}"
                         f" |")
    shown = table.get("recorded_run")
    lines += ["", f"Hang-up: {table['hang_up']}; d = {table['d']}; {table['reference']}.",
              "" if shown is None else f"Replayed: {shown['scenario']}, seed {shown['seed']}."]
    return "\n".join(lines)


def hangup_blueprint(table: dict, with_run: bool) -> rrb.Blueprint:
    views = [rrb.Vertical(rrb.TimeSeriesView(origin="/chart", name="P(hang-up) vs D/d x 100"),
                          rrb.TextDocumentView(origin="/table", name="table"),
                          row_shares=[2, 1])]
    if with_run:
        views.append(rrb.Spatial2DView(origin="/arched_run", contents="/arched_run/pass/**",
                                       name="an arched run"))
    return rrb.Blueprint(rrb.Horizontal(*views), collapse_panels=True)


def _log_curves(rec, table: dict) -> None:
    for i, c in enumerate(table["curves"]):
        base = f"/chart/{entity_name(c['label'])}"
        colour = SHAPE_COLOURS[i % len(SHAPE_COLOURS)]
        rec.log(f"{base}/p", rr.SeriesLines(colors=colour, names=f"{c['label']}: P"),
                static=True)
        for side in ("ci_low", "ci_high"):
            rec.log(f"{base}/{side}", rr.SeriesPoints(colors=colour, marker_sizes=3.0,
                                                      names=f"{c['label']}: {side}"),
                    static=True)
        for p in c["points"]:
            if p["p"] is None:
                continue
            rec.set_time("D_over_d_x100", sequence=int(round(100 * p["ratio"])))
            rec.log(f"{base}/p", rr.Scalars(p["p"]))
            rec.log(f"{base}/ci_low", rr.Scalars(p["ci95"][0]))
            rec.log(f"{base}/ci_high", rr.Scalars(p["ci95"][1]))
    ratios = [p["ratio"] for c in table["curves"] for p in c["points"]]
    lo_q, hi_q = min(ratios), max(ratios)
    for b in table["bands"]:
        q0 = max(b["ratio_from"], lo_q)
        q1 = min(b["ratio_to"] if b["ratio_to"] is not None else hi_q, hi_q)
        if q0 > q1:
            continue
        entity = f"/chart/hambley/{entity_name(b['name'])}"
        rec.log(entity, rr.SeriesLines(colors=[BAND_COLOURS[b["name"]]] * 2, widths=[3.0, 3.0],
                                       names=[f"Hambley {b['name']}: P from",
                                              f"Hambley {b['name']}: P to"]), static=True)
        for q in (q0, q1):
            rec.set_time("D_over_d_x100", sequence=int(round(100 * q)))
            rec.log(entity, rr.Scalars(b["p_band"]))


@contextmanager
def hangup_recording(path: Path, table: dict, with_run: bool) -> Iterator[Callable]:
    """Write the chart's recording; yields `recorder_for(scenario)`, a run recorder that streams
    into the same recording under /arched_run (the caller runs the arched job with it: a
    writer never simulates). The file appears under its name only when complete."""
    from .run_recording import RerunRecorder

    path = Path(path)
    with atomic_path(path, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
        rec = rr.RecordingStream("orepass", recording_id="hangup")
        rec.set_sinks(rr.FileSink(str(tmp)),
                      default_blueprint=hangup_blueprint(table, with_run))
        try:
            rec.log("/table", rr.TextDocument(table_markdown(table),
                                              media_type="text/markdown"), static=True)
            _log_curves(rec, table)
            yield lambda sc: RerunRecorder(path, fps=sc.recording.fps,
                                           contacts=sc.recording.contacts, stream=rec,
                                           prefix="/arched_run")
            flush_file_sink(rec)
        finally:
            rec.disconnect()
