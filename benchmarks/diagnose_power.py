"""How often does diagnose cry wolf, and how strong must an effect be to be found?

Two parts on the quick study, both resumable (entries are appended to the JSON as they finish
and skipped when there):

- false alarms: nothing hidden; each draw takes other truth seeds (synth.TRUTH_FIRST_SEED +
  1000 x draw) and another noise draw; a verdict other than nothing_missing is a false alarm.
  Target: at most 5%. The rate is given with its Wilson 95% interval (10 draws with none
  bound it only below 28%). Whether a draw is an alarm is decided by its baseline, so no
  candidate is fitted there unless --fit-alarms asks what the alarm would name.
- detection: each effect hidden at three strengths, several replicates each; "found" means
  the verdict names the hidden effect. The smallest strength found in at least 80% of the
  replicates is reported per effect, and the rates go to a PNG.
- screening: every detection entry whose candidates were fitted, diagnosed again with
  screening (diagnose --screen) on the same data: whether the screening kept the hidden
  effect, whether the verdict is the same, and the runs each costs from a cold cache. Nearly
  free through the run cache (the screening's seeds are the first of the full ensemble), so
  it checks screening on every strength the detection part ran (results in
  diagnose_power_screened.json).
- grids: for the same entries, the hidden effect's place when every candidate is judged by
  its coarse grid's best point, at the full seeds and at the screening's half (what any
  grid screening could see; diagnose_power_grids.json).
- surface_grids: for the same entries, the hidden effect's place when every candidate is
  judged by the minimum its half-seed grid's response surface predicts, and whether the
  screening on it (diagnose --search surface --screen) keeps the hidden effect
  (diagnose_power_surface_grids.json; from the run cache).
- surface: the same entries (or those of --draw-ids) diagnosed by both searches, the bracket
  (what the detection entries were made with; a replay from the run cache, so nearly free)
  and the surface (diagnose's default since: its grid's runs are the first half of the
  bracket's, so it costs the final evaluations): verdicts, fits and their sigmas side by
  side, and per candidate the chi-square the surface predicted against the one evaluated
  (diagnose_power_surface.json).

The model's runs do not depend on the measurements, so through the run cache the entries
share them; a draw costs its truth runs (and, in detection or with --fit-alarms, the fits).

    python benchmarks/diagnose_power.py --part false_alarms --draws 10
    python benchmarks/diagnose_power.py --part detection --replicates 3
    python benchmarks/diagnose_power.py --part screening
    python benchmarks/diagnose_power.py --part detection --screen-check   # both as it goes
    python benchmarks/diagnose_power.py --part grids   # the hidden effect's place on the grids
    python benchmarks/diagnose_power.py --part surface_grids   # ... on their surfaces
    python benchmarks/diagnose_power.py --part surface --draw-ids 0   # both searches
    python benchmarks/diagnose_power.py --part surface --draw-ids 0 --redo-surface
    python benchmarks/diagnose_power.py --part surface --draw-ids 0 --surface-screen
    python benchmarks/diagnose_power.py --report
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import read_entries, screening_record, write_json  # noqa: E402
from orepass_app.effects import EffectSpec, default_candidates  # noqa: E402
from orepass_app.runs.cache import RunCache  # noqa: E402
from orepass_app.runs.ensemble import run_study  # noqa: E402
from orepass_app.runs.settings import RunSettings  # noqa: E402
from orepass_app.study.compare import FAMILY_FAIL  # noqa: E402
from orepass_app.study.diagnose import diagnose  # noqa: E402
from orepass_app.study.evaluate import Evaluator  # noqa: E402
from orepass_app.study.measurements import Measurements  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize  # noqa: E402
from orepass_app.validation.clogging import wilson_interval  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "diagnose_power.json"
SCREENED = ROOT / "benchmarks" / "results" / "diagnose_power_screened.json"
GRIDS = ROOT / "benchmarks" / "results" / "diagnose_power_grids.json"
SURFACE = ROOT / "benchmarks" / "results" / "diagnose_power_surface.json"
SURFACE_SCREENED = ROOT / "benchmarks" / "results" / "diagnose_power_surface_screened.json"
SURFACE_GRIDS = ROOT / "benchmarks" / "results" / "diagnose_power_surface_grids.json"
PNG = ROOT / "docs" / "validation" / "diagnose_power.png"
# three strengths per effect, about a factor 2 apart, from about the detection limit at 5%
# noise (README "What the data could miss") upwards, inside the bounds (a fit at a bound is
# never an explanation). The first run's strengths (plate friction 0.0025-0.01, from the
# confusion matrix at 2% noise) all went unnoticed; their entries stay in the results.
STRENGTHS = {"plate_friction": ("mu_p", (0.01, 0.02, 0.04)),
             "wall_friction": ("scale", (0.8, 0.6, 0.4)),
             "rolling_resistance": ("mu_r", (0.25, 0.5, 0.8)),
             "cohesion": ("gamma", (0.1, 0.2, 0.27))}
FOUND_SHARE = 0.8
# the failing-line rule an entry was judged by: a line failed beyond |z| 3 until the level
# grew with the number of values (compare.z_fail); entries from before carry no `rule`
RULE = f"sidak {FAMILY_FAIL:g}"
OLD_RULE = "fixed 3"


def _rule(entry: dict) -> str:
    return entry.get("rule", OLD_RULE)


def draw_evaluator(study, hidden: tuple, draw: int, noise: float, seeds: int | None,
                   truth_seeds: int, workers: int) -> Evaluator:
    """The model against one draw's synthetic data: truth seeds TRUTH_FIRST_SEED + 1000 x
    draw, noise seeded by the draw, the model's runs through the run cache."""
    truth = dataclasses.replace(study.with_effects(hidden) if hidden else study,
                                first_seed=TRUTH_FIRST_SEED + 1000 * draw)
    settings = RunSettings(workers=workers, cache=RunCache())
    rows = synthesize(study, run_study(truth, settings, seeds=truth_seeds), noise=noise,
                      rng=np.random.default_rng(draw))
    return Evaluator(study, Measurements(f"draw {draw}", tuple(rows)), settings, seeds=seeds)


def one_draw(study, hidden: tuple, draw: int, noise: float, seeds: int | None,
             truth_seeds: int, workers: int, fit: bool = True,
             screen: bool = False, search: str = "bracket") -> dict:
    """One synth + diagnose. `fit` False: no candidate is fitted, so a baseline that fails
    ends "unexplained" at once; whether a draw is an alarm is decided by the baseline alone
    (nothing_missing or not), so the false-alarm rate needs no fits. `screen`: diagnose
    --screen (the entry then records the screening). `search`: diagnose's (the detection
    entries were made by the bracket search, so that stays this part's default)."""
    t0 = time.perf_counter()
    ev = draw_evaluator(study, hidden, draw, noise, seeds, truth_seeds, workers)
    result = diagnose(ev, default_candidates() if fit else [], limits="none",
                      progress=lambda s: print(f"    {s}", flush=True), screen=screen,
                      search=search)
    v = result["verdict"]
    named = next((c for c in result["candidates"] if c["effect"] == v["effect"]), None)
    out = dict(status=v["status"], diagnosed=v["effect"], params=v["params"], text=v["text"],
               baseline_score=result["baseline"]["score"],
               failing=result["baseline"]["failing"], runs=ev.runs,
               worst_z=result["baseline"]["worst_z"], z_fail=result["baseline"]["z_fail"],
               wall_s=time.perf_counter() - t0, search=search,
               uncertainty=named["uncertainty"] if named else {},
               candidates=[dict(effect=c["effect"], params=c["params"], chi2=c["chi2"],
                                bic=c["bic"], uncertainty=c["uncertainty"],
                                predicted_chi2=(c.get("surface") or {}).get("predicted_chi2"),
                                grid_chi2=(c.get("surface") or {}).get("grid_chi2"))
                           for c in result["candidates"]])
    record = screening_record(result, hidden[0].name if hidden else None)
    if record:
        out["screening"] = record
    return out


def _label(hidden: tuple) -> str:
    return "none" if not hidden else ",".join(
        f"{e.name}:" + ",".join(f"{k}={v:g}" for k, v in e.values.items()) for e in hidden)


def plan(part: str, draws: list[int], replicates: int, effects: list[str]) -> list[tuple]:
    """(part, hidden effects, draw or replicate, (parameter, value) hidden or None)."""
    if part == "false_alarms":
        return [("false_alarms", (), d, None) for d in draws]
    out = []
    for name in effects:
        key, values = STRENGTHS[name]
        for value in values:
            for r in range(replicates):
                out.append(("detection", (EffectSpec.of(name, {key: value}),), r, (key, value)))
    return out


def _false_alarm_lines(fa: list[dict], title: str) -> list[str]:
    k = sum(e["status"] != "nothing_missing" for e in fa)
    lo, hi = wilson_interval(k, len(fa))
    lines = [f"{title}: {k} of {len(fa)} draws ({100 * k / len(fa):.1f}%, Wilson 95% "
             f"{100 * lo:.1f}-{100 * hi:.1f}%; target <= 5%)"]
    for e in fa:
        if e["status"] != "nothing_missing":
            lines.append(f"    draw {e['draw']}: {e['status']} {e['diagnosed'] or ''} "
                         f"(baseline {e['baseline_score']:.2f}, failing {e['failing']})")
    return lines


def report(entries: list[dict]) -> str:
    """The current rule's figures; the false alarms of the old rule too, and how the draws
    it judged fare now (the same draws, so not an independent test of the new rule: the draws
    beyond them are)."""
    lines = []
    old = {e["draw"] for e in entries if e["part"] == "false_alarms" and _rule(e) == OLD_RULE}
    for rule in (OLD_RULE, RULE):
        fa = [e for e in entries if e["part"] == "false_alarms" and _rule(e) == rule]
        if not fa:
            continue
        lines += _false_alarm_lines(fa, f"false alarms, rule {rule}")
        if rule == RULE and old:
            for name, part in (("the old rule's draws", [e for e in fa if e["draw"] in old]),
                               ("new draws", [e for e in fa if e["draw"] not in old])):
                if part:
                    lines += ["  " + x for x in _false_alarm_lines(part, name)[:1]]
            # an old draw judged nothing_missing stays so: the new level is higher, so it
            # fails a subset of the lines, and the score and its band are the same
            judged = {e["draw"] for e in fa}
            carried = [e for e in entries if e["part"] == "false_alarms"
                       and _rule(e) == OLD_RULE and e["draw"] not in judged
                       and e["status"] == "nothing_missing"]
            lines += ["  " + _false_alarm_lines(fa + carried, f"all draws ({len(carried)} "
                                                "old nothing_missing carried over)")[0]]
    det = [e for e in entries if e["part"] == "detection" and _rule(e) == RULE]
    for name in dict.fromkeys(e["effect"] for e in det):
        rows = [e for e in det if e["effect"] == name]
        rates = []
        for value in sorted({e["value"] for e in rows}):
            at = [e for e in rows if e["value"] == value]
            found = sum(e["diagnosed"] == name for e in at)
            rates.append((value, found, len(at)))
            lines.append(f"{name} {value:g}: found {found} of {len(at)}")
        smallest = [v for v, f, n in rates if n and f / n >= FOUND_SHARE]
        lines.append(f"{name}: smallest strength found >= {FOUND_SHARE:.0%}: "
                     f"{min(smallest, key=lambda v: abs(v - _off(name))) if smallest else 'none'}")
    runs = sum(e["runs"] for e in entries)
    lines.append(f"{len(entries)} diagnoses, {runs} runs, "
                 f"{sum(e['wall_s'] for e in entries) / 60:.0f} min")
    return "\n".join(lines)


def fitted_entries(entries: list[dict]) -> list[dict]:
    """The detection entries of the current rule whose candidates were fitted (a baseline
    inside the band fits none, so a screening could not change its verdict)."""
    return [e for e in entries if e["part"] == "detection" and _rule(e) == RULE
            and e["status"] != "nothing_missing"]


def _hidden(entry: dict) -> tuple:
    return (EffectSpec.of(entry["effect"], {entry["param"]: entry["value"]}),)


def replay_fitted(entries: list[dict], done: list[dict], path: Path, one, label: str) -> None:
    """`one(study, entry)` for every fitted detection entry not in `done` yet, appended to
    `done` and written to `path` as each finishes (resumable)."""
    study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
    have = {(d["hidden"], d["draw"]) for d in done}
    for entry in fitted_entries(entries):
        if (entry["hidden"], entry["draw"]) not in have:
            print(f"{label}: hidden {entry['hidden']}, draw {entry['draw']}", flush=True)
            done.append(one(study, entry))
            write_json(path, dict(entries=done))


def screening_check(study, entry: dict, args) -> dict:
    """`entry`'s draw diagnosed again with screening, beside what the full fit said."""
    got = one_draw(study, _hidden(entry), entry["draw"], entry["noise"], args.seeds,
                   args.truth_seeds, args.workers, screen=True)
    same = (got["status"], got["diagnosed"], got["params"]) == \
        (entry["status"], entry["diagnosed"], entry["params"])
    print(f"  -> {got['status']} {got['diagnosed'] or ''}, same verdict: {same} "
          f"({got['wall_s']:.0f} s)", flush=True)
    return dict(hidden=entry["hidden"], draw=entry["draw"], effect=entry["effect"],
                value=entry["value"], same_verdict=same,
                full=dict(status=entry["status"], diagnosed=entry["diagnosed"],
                          params=entry["params"], runs=entry["runs"]), **got)


def grid_ranking(study, entry: dict, args) -> dict:
    """Where the hidden effect ranks on the candidates' coarse grids (the best grid point's
    BIC), at the full seeds and at the screening's half: whether a grid can screen at all."""
    from orepass_app.study.diagnose import grid_best, grid_models

    ev = draw_evaluator(study, _hidden(entry), entry["draw"], entry["noise"], args.seeds,
                        args.truth_seeds, args.workers)
    models, owner = grid_models(default_candidates())
    out = dict(hidden=entry["hidden"], draw=entry["draw"], effect=entry["effect"])
    for label, view in (("full", ev), ("half", ev.screening())):
        best = {n: b for n, (b, _, _) in grid_best(models, owner, view.many(models)).items()}
        order = sorted(best, key=best.get)
        out[label] = dict(place=order.index(entry["effect"]) + 1,
                          dbic=best[entry["effect"]] - best[order[0]],
                          order=[(n, best[n] - best[order[0]]) for n in order])
    return out


def surface_grid_ranking(study, entry: dict, args) -> dict:
    """Where the hidden effect ranks when every candidate is judged by the minimum its
    half-seed grid's response surface predicts for the full seeds (what `diagnose --search
    surface --screen` judges by), and which candidates that screening keeps."""
    from orepass_app.study.diagnose import (front_runners, grid_models, screen_margin,
                                            surface_grid_best)

    ev = draw_evaluator(study, _hidden(entry), entry["draw"], entry["noise"], args.seeds,
                        args.truth_seeds, args.workers)
    half = ev.screening(reused=False)
    models, owner = grid_models(default_candidates())
    cmps = half.many(models + [((), None)])
    full_seeds = {c.name: len(study.seeds(c, ev.seeds)) for c in study.cases}
    best = surface_grid_best(models, owner, cmps[:-1], cmps[-1], full_seeds)
    order = sorted(best, key=lambda n: best[n][0])
    top = best[order[0]][0]
    kept = front_runners(order, {n: best[n][0] - top for n in order}, screen_margin(True))
    return dict(hidden=entry["hidden"], draw=entry["draw"], effect=entry["effect"],
                place=order.index(entry["effect"]) + 1, dbic=best[entry["effect"]][0] - top,
                kept=kept, true_kept=entry["effect"] in kept,
                order=[(n, best[n][0] - top, best[n][1]) for n in order])


def surface_grid_report(ranks: list[dict]) -> str:
    """The hidden effect's place on the surfaces, and what diagnose's screening keeps at its
    current margin (judged again from each entry's stored distances, so a changed margin
    needs no new run; the entries' own "kept" are those of the margin they were made with)."""
    from orepass_app.study.diagnose import front_runners, screen_margin

    if not ranks:
        return "surface grid ranking: no entry yet"
    margin = screen_margin(True)
    places = [r["place"] for r in ranks]
    kept = [front_runners([n for n, _, _ in r["order"]], {n: d for n, d, _ in r["order"]},
                          margin) for r in ranks]
    true_kept = sum(r["effect"] in k for r, k in zip(ranks, kept))
    return (f"on the half-seed grids' response surfaces the hidden effect came first in "
            f"{places.count(1)} of {len(ranks)} entries (places: {', '.join(map(str, places))}; "
            f"largest distance behind the best {max(r['dbic'] for r in ranks):.1f} BIC); the "
            f"screening at its margin of {margin:g} BIC kept it in {true_kept} of {len(ranks)}, "
            f"keeping {np.mean([len(k) for k in kept]):.1f} of {len(ranks[0]['order'])} "
            f"candidates on average")


def both_searches(study, entry: dict, args, kept: dict | None = None) -> dict:
    """`entry`'s draw diagnosed by the bracket search (a replay from the run cache, or its
    result `kept` from an earlier replay: the bracket's code has not changed) and by the
    surface search."""
    out = dict(hidden=entry["hidden"], draw=entry["draw"], effect=entry["effect"],
               value=entry["value"])
    old = (kept or {}).get((entry["hidden"], entry["draw"]))
    if old is not None:
        out["bracket"] = old
    for search in ("bracket", "surface")[old is not None:]:
        out[search] = one_draw(study, _hidden(entry), entry["draw"], entry["noise"],
                               args.seeds, args.truth_seeds, args.workers, search=search,
                               screen=search == "surface" and args.surface_screen)
        print(f"  {search}: {out[search]['status']} {out[search]['diagnosed'] or ''} "
              f"{out[search]['params']} ({out[search]['wall_s']:.0f} s)", flush=True)
    out["stored_verdict_replayed"] = (out["bracket"]["status"], out["bracket"]["diagnosed"]) \
        == (entry["status"], entry["diagnosed"])
    return out


def surface_report(pairs: list[dict]) -> str:
    """Verdicts and fits of the two searches, and how well the surface predicted each
    candidate's evaluated chi-square."""
    if not pairs:
        return "surface: no entry yet"
    same = [p for p in pairs if (p["bracket"]["status"], p["bracket"]["diagnosed"])
            == (p["surface"]["status"], p["surface"]["diagnosed"])]
    lines = [f"surface against bracket: the same verdict in {len(same)} of {len(pairs)} "
             f"entries; runs from a cold cache {sum(p['surface']['runs'] for p in pairs)} "
             f"against {sum(p['bracket']['runs'] for p in pairs)}"]
    gaps = []
    for p in pairs:
        b, s = p["bracket"], p["surface"]
        text = f"    {p['hidden']} draw {p['draw']}: bracket {b['status']} {b['diagnosed'] or ''}"
        for label, d in (("", b), ("; surface", s)):
            if label:
                text += f"{label} {d['status']} {d['diagnosed'] or ''}"
            for k, x in d["params"].items():
                sig = d["uncertainty"].get(k)
                text += f" {k} {x:.4g}" + (f" +- {sig:.2g}" if sig is not None else "")
        lines.append(text)
        gaps += [c["chi2"] - c["predicted_chi2"] for c in s.get("candidates", [])
                 if c.get("predicted_chi2") is not None]
    if gaps:
        g = np.array(gaps)
        lines.append(f"evaluated minus predicted chi-square over {len(g)} candidates: median "
                     f"{np.median(g):+.1f}, 90% within {np.percentile(np.abs(g), 90):.1f}, "
                     f"largest {g[np.argmax(np.abs(g))]:+.1f}")
    return "\n".join(lines)


def grid_report(ranks: list[dict]) -> str:
    if not ranks:
        return "grid ranking: no entry yet"
    lines = []
    for label in ("full", "half"):
        places = [r[label]["place"] for r in ranks]
        lines.append(f"on the coarse grids at the {label} seeds the hidden effect came first in "
                     f"{places.count(1)} of {len(ranks)} entries (places: "
                     f"{', '.join(map(str, places))}; largest distance behind the best "
                     f"{max(r[label]['dbic'] for r in ranks):.1f} BIC)")
    return "\n".join(lines)


def screening_report(checks: list[dict]) -> str:
    if not checks:
        return "screening: no entry checked yet"
    kept = [c for c in checks if c["screening"]["true_kept"]]
    same = [c for c in checks if c["same_verdict"]]
    full, screened = sum(c["full"]["runs"] for c in checks), sum(c["runs"] for c in checks)
    lines = [f"screening kept the hidden effect in {len(kept)} of {len(checks)} fitted "
             f"detection entries (its place there: "
             f"{', '.join(str(c['screening']['true_place']) for c in checks)}); the verdict was "
             f"the same in {len(same)}; runs from a cold cache {screened} against {full} "
             f"without screening ({screened / full:.2f}x)"]
    for c in checks:
        if not c["same_verdict"] or not c["screening"]["true_kept"]:
            lines.append(f"    {c['hidden']} draw {c['draw']}: full {c['full']['status']} "
                         f"{c['full']['diagnosed'] or ''}, screened {c['status']} "
                         f"{c['diagnosed'] or ''} (hidden effect {c['screening']['true_place']}"
                         f"., dBIC {c['screening']['true_dbic']:+.1f})")
    return "\n".join(lines)


def _off(name: str) -> float:
    from orepass_app.effects import get_effect

    return get_effect(name).params[STRENGTHS[name][0]].off


def _complete(det: list[dict], name: str, replicates: int) -> bool:
    """Every strength of the effect has its replicates (a curve of fewer would mislead)."""
    return all(sum(e["effect"] == name and e["value"] == v for e in det) >= replicates
               for v in STRENGTHS[name][1])


def plot(entries: list[dict], replicates: int) -> None:
    """The detection curves of the effects whose strengths all have their replicates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    det = [e for e in entries if e["part"] == "detection" and _rule(e) == RULE]
    names = [n for n in STRENGTHS if _complete(det, n, replicates)]
    if not names:
        print(f"no PNG yet: no effect has {replicates} replicates at each of its strengths")
        return
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3), squeeze=False)
    for ax, name in zip(axes[0], names):
        rows = [e for e in det if e["effect"] == name]
        xs = sorted({e["value"] for e in rows})
        share = [np.mean([e["diagnosed"] == name for e in rows if e["value"] == x]) for x in xs]
        ax.plot(xs, share, "o-")
        ax.axhline(FOUND_SHARE, color="grey", lw=0.8, ls="--")
        ax.set(title=name, xlabel=STRENGTHS[name][0], ylabel="found", ylim=(-0.05, 1.05))
    fig.tight_layout()
    fig.savefig(PNG, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("false_alarms", "detection", "screening", "grids",
                                       "surface", "surface_grids"),
                    default="false_alarms")
    ap.add_argument("--draws", type=int, default=10, help="false alarms: draws 0 to N-1")
    ap.add_argument("--draw-ids", type=int, nargs="*", default=None,
                    help="false alarms: these draws instead (e.g. the old rule's alarms, or "
                         "new draws beyond those done)")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--effects", nargs="*", default=list(STRENGTHS))
    ap.add_argument("--seeds", type=int, default=None, help="model seeds per case "
                                                             "(default: the study's 4)")
    ap.add_argument("--truth-seeds", type=int, default=4)
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--fit-alarms", action="store_true", help="false alarms: fit every "
                    "candidate where the baseline fails, to see what the alarm would name")
    ap.add_argument("--screen-check", action="store_true", help="detection: diagnose each "
                    "fitted entry again with screening (the screening part, while its runs "
                    "are in the cache)")
    ap.add_argument("--redo-surface", action="store_true", help="surface: diagnose the "
                    "entries already in its results again by the surface search, keeping "
                    "their bracket side (after a change to the surface search alone)")
    ap.add_argument("--surface-screen", action="store_true", help="surface: the surface "
                    "search with its screening (diagnose --search surface --screen); results "
                    "in diagnose_power_surface_screened.json")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    entries, checks, ranks = read_entries(RESULTS), read_entries(SCREENED), read_entries(GRIDS)
    pairs, surface_ranks = read_entries(SURFACE), read_entries(SURFACE_GRIDS)
    if args.part == "surface" and not args.report:
        chosen = [e for e in entries if args.draw_ids is None or e["draw"] in args.draw_ids]
        kept = {(p["hidden"], p["draw"]): p["bracket"] for p in pairs}
        path = SURFACE
        if args.surface_screen:     # its own file; the bracket sides replayed so far kept
            path = SURFACE_SCREENED
            pairs = read_entries(path)
        elif args.redo_surface:     # the surface's code changed: its side again, not the bracket's
            pairs = []
        replay_fitted(chosen, pairs, path, lambda st, e: both_searches(st, e, args, kept),
                      "surface")
        print(surface_report(pairs))
        return 0
    if args.part == "surface_grids" and not args.report:
        replay_fitted(entries, surface_ranks, SURFACE_GRIDS,
                      lambda st, e: surface_grid_ranking(st, e, args), "surface grids")
        print(surface_grid_report(surface_ranks))
        return 0
    if args.part == "grids" and not args.report:
        replay_fitted(entries, ranks, GRIDS, lambda st, e: grid_ranking(st, e, args), "grids")
        print(grid_report(ranks))
        return 0
    if args.part == "screening" and not args.report:
        replay_fitted(entries, checks, SCREENED, lambda st, e: screening_check(st, e, args),
                      "screening")
        print(screening_report(checks))
        return 0
    if not args.report:
        study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
        done = {(e["part"], e["hidden"], e["draw"]) for e in entries if _rule(e) == RULE}
        draws = list(range(args.draws)) if args.draw_ids is None else args.draw_ids
        for part, hidden, draw, named in plan(args.part, draws, args.replicates, args.effects):
            label = _label(hidden)
            if (part, label, draw) in done:
                continue
            print(f"{part}: hidden {label}, draw {draw}", flush=True)
            entry = dict(part=part, hidden=label, draw=draw, noise=args.noise, rule=RULE,
                         **one_draw(study, hidden, draw, args.noise, args.seeds,
                                    args.truth_seeds, args.workers,
                                    fit=bool(hidden) or args.fit_alarms))
            if named:
                entry.update(effect=hidden[0].name, param=named[0], value=named[1])
            entries.append(entry)
            print(f"  -> {entry['status']} {entry['diagnosed'] or ''} "
                  f"({entry['wall_s']:.0f} s)", flush=True)
            write_json(RESULTS, dict(entries=entries))
            if args.screen_check and fitted_entries([entry]):
                # right after the full fit its runs are all in the cache: nearly free
                checks.append(screening_check(study, entry, args))
                write_json(SCREENED, dict(entries=checks))
    plot(entries, args.replicates)
    print(report(entries))
    print(screening_report(checks))
    print(grid_report(ranks))
    print(surface_grid_report(surface_ranks))
    print(surface_report(pairs))
    print("with the surface's screening: " + surface_report(read_entries(SURFACE_SCREENED)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
