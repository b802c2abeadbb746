"""Would a first screening stage on fewer grid points keep the hidden effect?

The surface screening judges each candidate by the minimum its five-point half-seed grid's
response surface predicts (diagnose.py). A first stage on three of those points, with the
other two only for the front-runners, would save each dropped candidate's two points; this
measures what it would cost in evidence. For every entry of a confusion benchmark's results
that named an effect, the same measurements are made again (synth, the entry's replicate),
every default candidate's grid is evaluated on the screening's seeds, and each candidate is
judged by the surface through the points of each subset: the hidden effect's place and BIC
distance behind the best, against SURFACE_SCREEN_DBIC.

The points are the same runs as a diagnosis's grid, so through the run cache this is nearly
free after the confusion benchmark on the same engine code; from a cold cache it costs the
model's grids (300 runs) and each entry's truth runs (20).

    python benchmarks/screening_stages.py
    python benchmarks/screening_stages.py --confusion results/diagnose_confusion_surface_keep1.json
    python benchmarks/screening_stages.py --report

Results: results/screening_stages.json (an entry per confusion entry, written as each one
finishes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import RESULTS, machine_info, write_json  # noqa: E402
from diagnose_confusion import entry_evaluator  # noqa: E402
from orepass_app.effects import default_candidates  # noqa: E402
from orepass_app.study import diagnose as dg  # noqa: E402
from orepass_app.study.evaluate import Evaluator  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402

OUT = RESULTS / "screening_stages.json"
CONFUSION = RESULTS / "diagnose_confusion_surface_keep1.json"
# which of the five grid points (by index, lowest value first) each subset keeps
SUBSETS = {"all five": (0, 1, 2, 3, 4), "ends and middle": (0, 2, 4), "inner three": (1, 2, 3)}


def grids(ev: Evaluator) -> tuple:
    """Every default candidate's grid on the screening's seeds, as diagnose's surface search
    asks for it: (models, their candidates, their comparisons, the SurfaceSearch)."""
    many = dg._remembered(dg._as_batch(ev))
    ask, surface = dg._search_on("surface", ev, many, ev(()))
    models, owner = dg.grid_models(default_candidates())
    return models, owner, ask(models), surface


def ranking(grid: tuple, subset: tuple[int, ...]) -> list[tuple[str, float]]:
    """Every default candidate by the BIC its subset's surface predicts: (name, distance
    behind the best), best first."""
    models, owner, cmps, surface = grid
    names = default_candidates()
    keep = [i for i in range(len(models)) if i % dg.GRID_POINTS in subset]
    best = dg.surface_grid_best([models[i] for i in keep], [owner[i] for i in keep],
                                [cmps[i] for i in keep], surface.baseline, surface.full_seeds)
    order = sorted(names, key=lambda n: best[n][0])
    return [(n, best[n][0] - best[order[0]][0]) for n in order]


def one(study, entry: dict, workers: int) -> dict:
    """The hidden effect's place on each subset's surface, for one confusion entry (its
    measurements made again as the confusion benchmark makes them, at its defaults)."""
    hidden, rep = entry["hidden"], entry["replicate"]
    ev, effects = entry_evaluator(study, hidden, rep, seeds=3, truth_seeds=4, noise=0.02,
                                  workers=workers)
    true = effects[0].name
    out = dict(hidden=hidden, replicate=rep, subsets={})
    grid = grids(ev)
    for label, subset in SUBSETS.items():
        order = ranking(grid, subset)
        names = [n for n, _ in order]
        out["subsets"][label] = dict(place=names.index(true) + 1, dbic=dict(order)[true],
                                     order=order)
    return out


def report(entries: list[dict]) -> str:
    lines = [f"{'hidden':28s} rep " + "".join(f"{k:>18s}" for k in SUBSETS)]
    for e in entries:
        lines.append(f"{e['hidden']:28s} {e['replicate']:3d} " + "".join(
            f"{'%d, %+.1f' % (s['place'], s['dbic']):>18s}" for s in e["subsets"].values()))
    for label in SUBSETS:
        d = [e["subsets"][label]["dbic"] for e in entries]
        dropped = sum(x >= dg.SURFACE_SCREEN_DBIC for x in d)
        lines.append(f"{label}: the hidden effect at most {max(d):.1f} behind; beyond the "
                     f"margin of {dg.SURFACE_SCREEN_DBIC:g} in {dropped} of {len(d)}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--confusion", type=Path, default=CONFUSION,
                    help="a confusion benchmark's results (its entries that named an effect)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--report", action="store_true", help="print the table of --out only")
    a = ap.parse_args()
    data = json.loads(a.out.read_text()) if a.out.exists() else dict(entries=[])
    if not a.report:
        study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
        done = {(e["hidden"], e["replicate"]) for e in data["entries"]}
        todo = [e for e in json.loads(a.confusion.read_text())["entries"]
                if e["hidden"] != "none" and e["status"] == "explained"
                and (e["hidden"], e["replicate"]) not in done]
        for k, entry in enumerate(todo):
            print(f"[{k + 1} of {len(todo)}] {entry['hidden']}, replicate {entry['replicate']}",
                  flush=True)
            data["entries"].append(one(study, entry, a.workers))
            data["machine"] = machine_info()
            write_json(a.out, data)
    print(report(data["entries"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
