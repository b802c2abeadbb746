"""`orepass diagnose --out DIR` -> DIR/diagnose.rrd: how each candidate's fit went.

Entities (timeline `evaluation`, the order in which the search ran the model):
  /search/<effect>/score       the score of every evaluation of that candidate
  /search/<effect>/<param>     the parameter value tried
  /final/score                 bars: baseline first, then each candidate's fitted score
  /verdict                     markdown: the verdict and the ranking
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from .atomic import atomic_path
from .rrd_whole import flush_file_sink, rrd_problem


def verdict_markdown(result: dict) -> str:
    v, base = result["verdict"], result["baseline"]
    lines = [f"**{v['status']}**: {v['text']}", "",
             "| candidate | fitted | score | BIC |", "|---|---|---|---|",
             f"| (none) | | {base['score']:.2f} | {base['bic']:.1f} |"]
    for c in result["candidates"]:
        fitted = ", ".join(f"{k} = {x:.4g}" for k, x in c["params"].items())
        lines.append(f"| {c['effect']} | {fitted} | {c['score']:.2f} | {c['bic']:.1f} |")
    return "\n".join(lines)


def write_diagnose_recording(path: Path, result: dict) -> Path:
    names = [c["effect"] for c in result["candidates"]]
    blueprint = rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.TextDocumentView(origin="/verdict", name="verdict"),
                     rrb.BarChartView(origin="/final", name="score: baseline, then "
                                      + ", ".join(names))),
        rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/search/{n}", name=f"{n}: search")
                       for n in names])), collapse_panels=True)
    rec = rr.RecordingStream("orepass", recording_id="diagnose")
    with atomic_path(path, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
        rec.set_sinks(rr.FileSink(str(tmp)), default_blueprint=blueprint)
        try:
            rec.log("/verdict", rr.TextDocument(verdict_markdown(result),
                                                media_type="text/markdown"), static=True)
            scores = [result["baseline"]["score"]] + [c["score"] for c in result["candidates"]]
            rec.log("/final/score", rr.BarChart(scores), static=True)
            k = 0
            for c in result["candidates"]:
                for step in c["path"]:
                    rec.set_time("evaluation", sequence=k)
                    rec.log(f"/search/{c['effect']}/score", rr.Scalars(step["score"]))
                    for p, x in step["params"].items():
                        rec.log(f"/search/{c['effect']}/{p}", rr.Scalars(x))
                    k += 1
            flush_file_sink(rec)
        finally:
            rec.disconnect()
    return Path(path)
