"""Can diagnose name what was hidden? Hidden effects x strengths x truth seeds on the quick
study -> the confusion matrix (hidden against diagnosed) and the recovery error.

For each entry: `synth` measurements from the quick study with one effect hidden (truth seeds
from synth.TRUTH_FIRST_SEED + 1000 x replicate, noise 2%), then `diagnose` with every built-in
effect as a candidate on the model's own seeds. The model's runs do not depend on the
measurements, so through the run cache (orepass_app/cache.py) the entries share them. Entries
are appended to the JSON as they finish, so an interrupted sweep resumes where it stopped
(entries already there are skipped).

    python benchmarks/diagnose_confusion.py                        # the default sweep
    python benchmarks/diagnose_confusion.py --hidden plate_friction:mu_p=0.01 --replicates 2
    python benchmarks/diagnose_confusion.py --report                # print the matrix only
    python benchmarks/diagnose_confusion.py --screen --results results/x.json   # screening
    python benchmarks/diagnose_confusion.py --reuse-settle ...      # diagnose --reuse-settle
    python benchmarks/diagnose_confusion.py --search bracket --results results/b.json

The defaults are diagnose's (the surface search with its screening; `--no-screen` without).
Each entry records whether it screened; when it did, also the screening: which candidates it
kept, and the hidden effect's place and BIC distance there (the check that screening never
drops the true effect; the report counts the drops).

A hidden effect that leaves no mark above the noise should come back "nothing_missing": that is
the right answer for it, and the matrix shows it as such.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orepass_app.runs.cache import RunCache  # noqa: E402
from orepass_app.study.diagnose import SEARCHES, diagnose, screening_on  # noqa: E402
from orepass_app.effects import EffectSpec, default_candidates  # noqa: E402
from orepass_app.runs.ensemble import run_study  # noqa: E402
from orepass_app.runs.settings import RunSettings  # noqa: E402
from orepass_app.study.evaluate import Evaluator  # noqa: E402
from orepass_app.study.measurements import Measurements  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import machine_info, screening_record, write_json  # noqa: E402

# the default results of each search and screening (a file holds one such setting's entries)
RESULTS = {("bracket", False): ROOT / "benchmarks" / "results" / "diagnose_confusion.json",
           ("surface", False): ROOT / "benchmarks" / "results" /
           "diagnose_confusion_surface_closecall.json",
           ("surface", True): ROOT / "benchmarks" / "results" /
           "diagnose_confusion_surface_screen30.json"}
DEFAULT_HIDDEN = ["none", "plate_friction:mu_p=0.01", "wall_friction:scale=0.6",
                  "rolling_resistance:mu_r=0.2", "cohesion:gamma=0.15", "air_drag:c_d=1.0"]


def entry_evaluator(study, hidden: str, replicate: int, seeds: int, truth_seeds: int,
                    noise: float, workers: int, reuse_settle: bool = False) -> tuple:
    """An entry's measurements (synth with `hidden`, the replicate's truth seeds and noise)
    and the Evaluator of the model against them: (evaluator, the hidden effects)."""
    effects = () if hidden == "none" else (EffectSpec.parse(hidden, "--hidden"),)
    truth = dataclasses.replace(study.with_effects(effects) if effects else study,
                                first_seed=TRUTH_FIRST_SEED + 1000 * replicate)
    # the model's runs are the same in every entry: computed once, through the cache
    settings = RunSettings(workers=workers, cache=RunCache())
    rows = synthesize(study, run_study(truth, settings, seeds=truth_seeds),
                      noise=noise, rng=np.random.default_rng(replicate))
    meas = Measurements(f"synth({hidden}, replicate {replicate})", tuple(rows))
    return Evaluator(study, meas, settings, seeds=seeds, reuse_settle=reuse_settle), effects


def one_entry(study, hidden: str, replicate: int, seeds: int, truth_seeds: int,
              noise: float, workers: int, screen: bool = False,
              reuse_settle: bool = False, search: str = SEARCHES[0]) -> dict:
    t0 = time.perf_counter()
    ev, effects = entry_evaluator(study, hidden, replicate, seeds, truth_seeds, noise,
                                  workers, reuse_settle)
    # no detection-limit scan: what it costs and finds is benchmarks/detection_limits.py's
    result = diagnose(ev, default_candidates(),
                      progress=lambda s: print(f"    {s}", flush=True), screen=screen,
                      limits="none", search=search)
    v = result["verdict"]
    named = next((c for c in result["candidates"] if c["effect"] == v["effect"]), None)
    entry = dict(hidden=hidden, replicate=replicate, status=v["status"], diagnosed=v["effect"],
                 params=v["params"], search=search, screen=screen,
                 uncertainty=named["uncertainty"] if named else {},
                 indistinguishable=v.get("indistinguishable", []),
                 text=v["text"], baseline_score=result["baseline"]["score"],
                 ranking=[(c["effect"], c["params"], c["score"], c["bic"])
                          for c in result["candidates"]],
                 runs=ev.runs, wall_s=time.perf_counter() - t0,
                 close_call=result.get("close_call"))
    if effects:
        true_name, true_values = effects[0].name, effects[0].values
        if v["effect"] == true_name:
            entry["recovery_error"] = {k: v["params"][k] / x - 1 for k, x in true_values.items()}
    record = screening_record(result, effects[0].name if effects else None)
    if record:
        entry["screening"] = record
    return entry


def setting(entry: dict) -> tuple[str, bool | None]:
    """(search, screen) an entry was made with. An entry from before the "screen" key counts
    as screened if it records a screening, as unscreened if it fitted candidates without one,
    and as unknown (None: it matches either) if it fitted nothing."""
    screen = entry.get("screen")
    if screen is None and ("screening" in entry or entry.get("ranking")):
        screen = "screening" in entry
    return entry.get("search", "bracket"), screen


def report(entries: list[dict]) -> str:
    hidden = sorted({e["hidden"] for e in entries}, key=lambda h: (h != "none", h))
    outcomes = ["nothing_missing"] + default_candidates() + ["unexplained"]
    short = {o: o.replace("_", " ")[:14] for o in outcomes}
    lines = ["hidden \\ diagnosed".ljust(32) + "".join(short[o].rjust(16) for o in outcomes)]
    for h in hidden:
        row = [e for e in entries if e["hidden"] == h]
        counts = {o: 0 for o in outcomes}
        for e in row:
            counts[e["diagnosed"] if e["status"] == "explained" else e["status"]] += 1
        lines.append(h.ljust(32) + "".join(str(counts[o]).rjust(16) for o in outcomes))
    rec = [(e["hidden"], err) for e in entries for err in e.get("recovery_error", {}).values()]
    lines.append("")
    for h, err in rec:
        lines.append(f"recovery error {h}: {100 * err:+.0f}%")
    for e in entries:
        search = e.get("search", "bracket")
        if e["diagnosed"] in (e.get("close_call") or {}).get("refitted", []):
            search = "bracket"                  # a close call: the fit is the bracket's
        for k, s in e.get("uncertainty", {}).items():
            if s is not None and e["params"].get(k):
                lines.append(f"{e['hidden']}: {k} = {e['params'][k]:.4g} +- {s:.2g} "
                             f"({search} search)")
    amb = [e for e in entries if e.get("indistinguishable")]
    for e in amb:
        lines.append(f"{e['hidden']}: {e['diagnosed']} indistinguishable from "
                     f"{', '.join(e['indistinguishable'])}")
    screened = [e["screening"] for e in entries if "true_kept" in e.get("screening", {})]
    if screened:
        dropped = sum(not s["true_kept"] for s in screened)
        lines.append(f"screening dropped the hidden effect in {dropped} of {len(screened)} "
                     f"entries (its place there: "
                     f"{', '.join(str(s['true_place']) for s in screened)})")
    wall = sum(e["wall_s"] for e in entries)
    lines.append(f"{len(entries)} diagnoses, {sum(e['runs'] for e in entries)} runs, "
                 f"{wall / 60:.0f} min")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hidden", nargs="*", default=DEFAULT_HIDDEN)
    ap.add_argument("--replicates", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=3, help="model seeds per case")
    ap.add_argument("--truth-seeds", type=int, default=4)
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--screen", action=argparse.BooleanOptionalAction, default=None,
                    help="screen the candidates before the full fits (diagnose --screen; "
                         "by default as there: on with the surface search, off with the "
                         "bracket)")
    ap.add_argument("--reuse-settle", action="store_true",
                    help="steer the search by runs released from the baseline's settle "
                         "(diagnose --reuse-settle)")
    ap.add_argument("--search", choices=SEARCHES, default=SEARCHES[0],
                    help="how diagnose fits each candidate (diagnose --search; default: "
                         "diagnose's)")
    ap.add_argument("--results", type=Path, default=None,
                    help="the JSON to resume and write (default: the search's own in "
                         "benchmarks/results)")
    args = ap.parse_args()
    args.screen = screening_on(args.screen, args.search)
    out = args.results or RESULTS.get((args.search, args.screen))
    if out is None:
        ap.error(f"no default results file for the {args.search} search with screening "
                 f"{'on' if args.screen else 'off'}: give --results")
    entries = json.loads(out.read_text())["entries"] if out.exists() else []
    if not args.report:
        study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
        done = {(e["hidden"], e["replicate"]) for e in entries}
        other = {(s, c) for s, c in map(setting, entries) if c is not None} - \
            {(args.search, args.screen)}
        if other:
            said = ", ".join(f"the {s} search with screening {'on' if c else 'off'}"
                             for s, c in sorted(other))
            ap.error(f"{out} holds entries of {said}; give --results another file for "
                     "this one")
        for rep in range(args.replicates):
            for hidden in args.hidden:
                if (hidden, rep) in done:
                    continue
                print(f"hidden {hidden}, replicate {rep}", flush=True)
                entries.append(one_entry(study, hidden, rep, args.seeds, args.truth_seeds,
                                         args.noise, args.workers, args.screen,
                                         args.reuse_settle, args.search))
                print(f"  -> {entries[-1]['status']} {entries[-1]['diagnosed']} "
                      f"{entries[-1]['params']} ({entries[-1]['wall_s']:.0f} s)", flush=True)
                settings = {k: str(v) if isinstance(v, Path) else v
                            for k, v in vars(args).items()}
                write_json(out, dict(entries=entries, settings=settings,
                                     machine=machine_info()))
    print(report(entries))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
