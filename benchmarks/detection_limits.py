"""What can these data miss? Detection limits on the quick study, checked against effects
hidden below them.

For each entry: `synth` measurements from the quick study (4 truth seeds, 5% noise) with
nothing hidden or with an effect hidden at a strength the plain model's score does not notice,
then `diagnose` with the candidates cohesion and rolling_resistance on the model's own seeds
(limits "auto": after nothing_missing each candidate is scanned on its search grid). The check:
a hidden strength that gives "nothing_missing" should lie below the limit the verdict states
for that effect. The model's runs do not depend on the measurements, so through the run cache
the entries share them. Entries are appended to the JSON as they finish (resumable).

    python benchmarks/detection_limits.py            # nothing, cohesion 0.066, rolling 0.35
    python benchmarks/detection_limits.py --report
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

from _common import read_entries, write_json  # noqa: E402
from orepass_app.effects import EffectSpec  # noqa: E402
from orepass_app.runs.cache import RunCache  # noqa: E402
from orepass_app.runs.ensemble import run_study  # noqa: E402
from orepass_app.runs.settings import RunSettings  # noqa: E402
from orepass_app.study.diagnose import diagnose  # noqa: E402
from orepass_app.study.evaluate import Evaluator  # noqa: E402
from orepass_app.study.measurements import Measurements  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "detection_limits.json"
# the strengths the issue found unnoticed on this study at 5% noise
DEFAULT_HIDDEN = ["none", "cohesion:gamma=0.066", "rolling_resistance:mu_r=0.35"]
CANDIDATES = ["cohesion", "rolling_resistance"]


def one_entry(study, hidden: str, seeds: int | None, truth_seeds: int, noise: float,
              workers: int) -> dict:
    t0 = time.perf_counter()
    effects = () if hidden == "none" else (EffectSpec.parse(hidden, "--hidden"),)
    truth = dataclasses.replace(study.with_effects(effects) if effects else study,
                                first_seed=TRUTH_FIRST_SEED)
    settings = RunSettings(workers=workers, cache=RunCache())
    rows = synthesize(study, run_study(truth, settings, seeds=truth_seeds), noise=noise,
                      rng=np.random.default_rng(0))
    meas = Measurements(f"synth({hidden})", tuple(rows))
    ev = Evaluator(study, meas, settings, seeds=seeds)
    result = diagnose(ev, CANDIDATES, progress=lambda s: print(f"    {s}", flush=True))
    v = result["verdict"]
    entry = dict(hidden=hidden, status=v["status"], diagnosed=v["effect"], text=v["text"],
                 baseline_score=result["baseline"]["score"],
                 band_99=result["baseline"]["band_99"], limits=result.get("limits"),
                 runs=ev.runs, wall_s=time.perf_counter() - t0)
    if effects and result.get("limits"):
        e = effects[0]
        key = hidden.split(":", 1)[1].split("=", 1)[0]     # the parameter the entry names
        value = dict(e.values)[key]
        lim = result["limits"]["candidates"][e.name][key]["above"]
        entry["hidden_below_limit"] = value <= lim["value"]
    return entry


def report(entries: list[dict]) -> str:
    lines = []
    for e in entries:
        lines.append(f"{e['hidden']}: {e['status']} (score {e['baseline_score']:.2f}, band "
                     f"{e['band_99'][0]:.2f}-{e['band_99'][1]:.2f}; {e['runs']} runs, "
                     f"{e['wall_s'] / 60:.1f} min)")
        for name, params in ((e.get("limits") or {}).get("candidates") or {}).items():
            for key, lim in params.items():
                a = lim["above"]
                lines.append(f"    {name}.{key} unnoticed up to "
                             f"{'its bound ' if a['at_bound'] else 'about '}{a['value']:.3g} "
                             f"{lim['unit']} ({a['basis']})")
        if "hidden_below_limit" in e:
            lines.append(f"    hidden strength below the stated limit: {e['hidden_below_limit']}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hidden", nargs="*", default=DEFAULT_HIDDEN)
    ap.add_argument("--seeds", type=int, default=None, help="model seeds per case "
                                                             "(default: the study's 4)")
    ap.add_argument("--truth-seeds", type=int, default=4)
    ap.add_argument("--noise", type=float, default=0.05)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    entries = read_entries(RESULTS)
    if not args.report:
        study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
        done = {e["hidden"] for e in entries}
        for hidden in args.hidden:
            if hidden in done:
                continue
            print(f"hidden {hidden}", flush=True)
            entries.append(one_entry(study, hidden, args.seeds, args.truth_seeds, args.noise,
                                     args.workers))
            print(f"  -> {entries[-1]['status']} ({entries[-1]['wall_s']:.0f} s)", flush=True)
            write_json(RESULTS, dict(entries=entries, settings=vars(args)))
    print(report(entries))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
