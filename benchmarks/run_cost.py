"""What one whole run costs with each diagnosis candidate, against the same run without it.

benchmarks/effects_cost.py times a step of the released flow; a diagnosis pays for whole runs:
the fill and settle too (where every built-in candidate but air drag acts, and where polygons
take longer to come to rest), on every case of the study. This runs each case of the quick
study once per seed, plain and with each default candidate at the value the confusion
benchmark hides (grain shape at angularity 0.5), in one process, one after the other, and
reports CPU seconds per run. The first run of the process is made twice (the compiled contact
kernels load on first use) and its first timing thrown away.

    .venv/bin/python benchmarks/run_cost.py [--seeds 2]

Output: results/run_cost.json and a table (CPU s per run summed over the cases, and its ratio
to the plain model, per candidate).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, ROOT, machine_info, write_json  # noqa: E402

from orepass_app.effects import EffectSpec  # noqa: E402
from orepass_app.engine.simulation import run  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402

CANDIDATES = ["plate_friction:mu_p=0.01", "wall_friction:scale=0.6",
              "rolling_resistance:mu_r=0.2", "cohesion:gamma=0.15", "air_drag:c_d=1.0",
              "grain_shape:angularity=0.5"]


def measure(seeds: int = 2, log=print) -> dict:
    study = load_study(ROOT / "scenarios" / "quick" / "study.toml")
    first = study.cases[0]
    run(first.scenario, study.seeds(first)[0])          # warm-up: load the compiled kernels
    rows = []
    for spec in [None, *CANDIDATES]:
        st = study if spec is None else study.with_effects((EffectSpec.parse(spec, "--"),))
        per_case = {}
        for case in st.cases:
            cpu, settle = [], []
            for seed in study.seeds(case)[:seeds]:
                t = time.process_time()
                result = run(case.scenario, seed)
                cpu.append(time.process_time() - t)
                settle.append(result.settle.get("time"))
            per_case[case.name] = dict(cpu_s=sum(cpu) / len(cpu), settle_s=settle)
        total = sum(c["cpu_s"] for c in per_case.values())
        rows.append(dict(candidate=spec or "none", cpu_s=total, cases=per_case))
        ratio = total / rows[0]["cpu_s"]
        log(f"{spec or 'none':30s} {total:6.2f} CPU s per run of every case (x{ratio:.2f}); "
            + ", ".join(f"{k} {v['cpu_s']:.2f}" for k, v in per_case.items()))
    for r in rows:
        r["ratio"] = r["cpu_s"] / rows[0]["cpu_s"]
    return dict(rows=rows, seeds=seeds, study="quick")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="seeds per case (1 or more)")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds {args.seeds}: at least 1")
    out = measure(args.seeds, log=lambda s: print(s, flush=True))
    write_json(RESULTS / "run_cost.json", dict(out, machine=machine_info()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
