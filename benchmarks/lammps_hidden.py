"""Hidden-effect measurements made by another engine: LAMMPS granular with its own rolling
resistance (`rolling sds`) and cohesion (`jkr`) laws, for orepass's loop to find.

The cross-engine study (scenarios/crossengine: the short test pass and a small silo, 6-8 mm
disks) runs in LAMMPS (orepass_app/validation/lammps_engine.py: Hertz-Mindlin contacts stepped
explicitly, orepass's own fill for each seed, the same probes and rules) TRIALS times per case
for each set. The contacts are stiff, E = YOUNGS (1 GPa; the steps grow as sqrt(E), 10x those
at the 10 MPa of the validation's cross-engine check): at 10 MPa the plain set flowed faster
than orepass's rigid contacts (silo +15%) and orepass's baseline failed it (score 3.40 over 60
values, band 0.59-1.53); at 1 GPa it agrees at the study's 4 seeds (1.47), not quite at 8
(1.98: LAMMPS's silo still flows 11% faster). The sets are:
- plain: Hertz-Mindlin with viscoelastic damping (the damping jkr takes too, so the three sets
  differ by their effect only; its prefactor gives the scenario's restitution at 1 m/s);
- rolling: plus `rolling sds` with mu_roll = ROLLING_MU (k_roll 1000 N/m, gamma_roll 0.5 N s/m);
- cohesion: the `jkr` normal law with surface energy w = SURFACE_ENERGY.
Each set is written as `orepass synth` writes (each value every trial gives; the value is the
mean over the trials, sigma their standard error, n the trials; no noise added) to
scenarios/crossengine/lammps_<set>.csv, its header saying how it was made; the runs' details go
to benchmarks/results/lammps_hidden.json. The trials' seeds start at synth's TRUTH_FIRST_SEED,
away from the model's.

How LAMMPS's parameters map onto orepass's (what a diagnosis should come near, not equal, since
the laws differ):
- rolling: LAMMPS caps the rolling moment at mu_roll R_eff F_n and reaches the cap through a
  spring; orepass's rolling_resistance caps it at mu_r R_eff F_n at once: mu_r = mu_roll.
- cohesion: equal pull-off forces. JKR pulls up to 3 pi w R_eff, and beyond contact until the
  pull-off distance; orepass's capillary bridge 2 pi gamma R* = 4 pi gamma R_eff while the grains
  touch: gamma = 3 w / 4.

    python benchmarks/lammps_hidden.py [--trials 8] [--workers 2] [--sets plain,rolling,cohesion]
                                       [--youngs 1e9] [--out DIR]

Needs the `.[lammps]` extra; the CSVs are shipped, so nothing else does. Resumable: a set whose
CSV exists is skipped (--force to make it again).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import RESULTS, machine_info, write_json  # noqa: E402

from orepass_app.study.measurements import write_measurements  # noqa: E402
from orepass_app.study.study_file import load_study  # noqa: E402
from orepass_app.study.synth import TRUTH_FIRST_SEED, synthesize  # noqa: E402
from orepass_app.validation import lammps_engine as le  # noqa: E402

STUDY = ROOT / "scenarios" / "crossengine" / "study.toml"
ROLLING_MU = 0.3
YOUNGS = 1.0e9                # Pa: contacts near orepass's rigid ones (module doc)
SURFACE_ENERGY = 0.2          # J/m2: gamma = 0.15 N/m in orepass's cohesion
SETS = {
    "plain": (le.LammpsSettings(damping="viscoelastic"), {}),
    "rolling": (le.LammpsSettings(damping="viscoelastic", rolling_mu=ROLLING_MU),
                {"rolling_resistance": {"mu_r": ROLLING_MU}}),
    "cohesion": (le.LammpsSettings(damping="viscoelastic", surface_energy=SURFACE_ENERGY),
                 {"cohesion": {"gamma": 0.75 * SURFACE_ENERGY}}),
}


def make_set(study, name: str, trials: int, workers: int, lammps: str,
             youngs: float, out_dir: Path) -> dict:
    """Run one set in LAMMPS (contacts of Young's modulus `youngs`, Pa) and write its CSV to
    `out_dir`; returns what the JSON keeps of it."""
    settings, mapped = SETS[name]
    settings = dataclasses.replace(settings, youngs_modulus=youngs)
    seeds = list(range(TRUTH_FIRST_SEED, TRUTH_FIRST_SEED + trials))
    jobs = [(case, le.LammpsJob(case.scenario, seed, settings=settings))
            for case in study.cases for seed in seeds]
    t0 = time.perf_counter()
    results = le.run_lammps_jobs([j for _, j in jobs], workers=workers)
    wall = time.perf_counter() - t0
    ensembles = {c.name: [r for (case, _), r in zip(jobs, results) if case.name == c.name]
                 for c in study.cases}
    rows = synthesize(study, ensembles)
    path = out_dir / f"lammps_{name}.csv"
    law = {k: v for k, v in dataclasses.asdict(settings).items()
           if k in ("youngs_modulus", "poisson", "damping", "rolling_mu", "rolling_stiffness",
                    "rolling_damping", "surface_energy", "dt_fraction")}
    write_measurements(path, rows, header_comment=(
        f"Made by {lammps}, not by orepass: benchmarks/lammps_hidden.py, set "
        f"{name!r}.\n"
        f"Each value: the mean over {trials} trials (seeds {seeds[0]}-{seeds[-1]}) per case; "
        f"sigma: their standard error; n: the trials.\n"
        f"LAMMPS contact law: {law}.\n"
        f"orepass's nearest parameters: {mapped or 'none (the plain model)'}.\n"
        "Mapping: mu_r = mu_roll (both cap the rolling moment at mu R_eff F_n); gamma = 3 w / 4 "
        "(equal pull-off forces, 3 pi w R_eff in JKR, 4 pi gamma R_eff in orepass)."))
    runs = [dict(case=case.name, seed=job.seed, arched=r.arched, end=r.end_reason,
                 flow_velocity=r.flow_velocity, discharge_rate=r.discharge_rate,
                 n_particles=r.n_particles, wall_s=r.wall_time, lost=r.lost,
                 escaped=r.escaped_flow + r.escaped_settle)
            for (case, job), r in zip(jobs, results)]
    for case in study.cases:
        v = [r["flow_velocity"] for r in runs if r["case"] == case.name
             and r["flow_velocity"] is not None]
        print(f"  {name} {case.name}: flow velocity {np.mean(v):.4f} +- "
              f"{np.std(v, ddof=1) / np.sqrt(len(v)):.4f} m/s over {len(v)} of {trials} "
              f"trials", flush=True)
    shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    return dict(set=name, csv=str(shown), rows=len(rows), trials=trials,
                law=law, orepass_nearest=mapped, wall_s=wall, runs=runs,
                contact_model=results[0].contact_model)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--youngs", type=float, default=YOUNGS,
                    help="the contacts' Young's modulus, Pa (1e6-1e10; the steps grow as its "
                         "square root)")
    ap.add_argument("--out", type=Path, default=STUDY.parent,
                    help="where the CSVs and lammps_hidden.json go (a pilot: elsewhere than "
                         "the shipped scenarios/crossengine)")
    args = ap.parse_args()
    if not 1e6 <= args.youngs <= 1e10:
        print(f"--youngs: {args.youngs:g} Pa is outside 1e6-1e10", file=sys.stderr)
        return 2
    ok, why = le.check_in_subprocess()
    if not ok:
        print(f"LAMMPS is not available ({why}): pip install -e '.[lammps]'", file=sys.stderr)
        return 2
    study = load_study(STUDY)
    args.out.mkdir(parents=True, exist_ok=True)
    out = (RESULTS if args.out == STUDY.parent else args.out) / "lammps_hidden.json"
    done = json.loads(out.read_text())["sets"] if out.exists() else {}
    for name in args.sets.split(","):
        if name not in SETS:
            print(f"--sets: {name!r} is not one of {', '.join(SETS)}", file=sys.stderr)
            return 2
        if (args.out / f"lammps_{name}.csv").exists() and name in done and not args.force:
            print(f"{name}: already made (--force to make it again)")
            continue
        print(f"{name}: {args.trials} trials x {len(study.cases)} cases in LAMMPS", flush=True)
        done[name] = make_set(study, name, args.trials, args.workers, why, args.youngs,
                              args.out)
        write_json(out, dict(sets=done, lammps=why, machine=machine_info()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
