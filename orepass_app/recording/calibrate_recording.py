"""`orepass calibrate --out DIR` -> DIR/calibrate.rrd: the error falling, iteration by iteration.

Entities (timeline `iteration`, one step per model evaluation):
  /score                       chi-square per measured value
  /params/<effect.param>       each fitted value's path
  /cases/<case>/model          bars: the model's value for each measured row of the case (in
                               file order), updated every iteration
  /cases/<case>/measured       bars: the measured values (static), beside the model's
  /summary                     markdown: start, best, the calibrated study written
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from .rrd_whole import flush_file_sink


class CalibrateRecorder:
    """Writes the recording to `path` as the iterations come; the caller gives it a temporary
    name (recording.atomic) and renames it once the calibration is complete."""

    def __init__(self, path: Path, study, labels: list[str]):
        self.rec = rr.RecordingStream("orepass", recording_id=f"calibrate-{study.name}")
        cases = [c.name for c in study.cases]
        blueprint = rrb.Blueprint(rrb.Horizontal(
            rrb.Vertical(rrb.TimeSeriesView(origin="/score", name="score (chi2 per value)"),
                         rrb.TimeSeriesView(origin="/params", name="fitted values"),
                         rrb.TextDocumentView(origin="/summary", name="summary")),
            rrb.Vertical(*[rrb.BarChartView(origin=f"/cases/{c}", name=f"{c}: measured "
                                            f"(grey, left) vs model (orange, right), per row")
                           for c in cases])), collapse_panels=True)
        self.rec.set_sinks(rr.FileSink(str(path)), default_blueprint=blueprint)
        for label in labels:
            self.rec.log(f"/params/{label}", rr.SeriesLines(names=label), static=True)
        self._measured_logged = False

    def iteration(self, k: int, entry: dict, cmp) -> None:
        rec = self.rec
        rec.set_time("iteration", sequence=k)
        if entry["score"] is not None:
            rec.log("/score", rr.Scalars(entry["score"]))
        for label, v in entry["values"].items():
            rec.log(f"/params/{label}", rr.Scalars(v))
        by_case: dict[str, list] = {}
        for r in sorted(cmp.rows, key=lambda r: r.line):
            by_case.setdefault(r.case, []).append(r)
        for case, rows in by_case.items():
            x = list(range(len(rows)))
            if not self._measured_logged:
                rec.log(f"/cases/{case}/measured",
                        rr.BarChart([r.measured for r in rows], abscissa=[i - 0.2 for i in x],
                                    widths=[0.38] * len(x), color=(180, 180, 180)),
                        static=True)
            rec.log(f"/cases/{case}/model",
                    rr.BarChart([r.model if r.model is not None else 0.0 for r in rows],
                                abscissa=[i + 0.2 for i in x], widths=[0.38] * len(x),
                                color=(240, 140, 40)))
        self._measured_logged = True

    def close(self, summary: str) -> None:
        self.rec.log("/summary", rr.TextDocument(summary, media_type="text/markdown"),
                     static=True)
        flush_file_sink(self.rec)
        self.rec.disconnect()
