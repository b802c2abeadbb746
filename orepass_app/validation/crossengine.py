"""Cross-engine check: the same silo and ore pass in orepass (pymunk) and LAMMPS granular.

Optional: runs only where the `lammps` package (with `mpich`) is installed; otherwise `run`
returns no checks and sets the module's `SKIP_REASON` ("LAMMPS not available: ..."), which is not
a failure of the physics. Never required by CI.

Both engines start from the same fill (same seed, `packing.generate_fill`), the same walls, the
same procedure and the same measurement code (see `lammps_engine`); only the contact model
differs: pymunk's hard disks with sequential impulses against soft Hertz-Mindlin spheres with
viscoelastic damping. A disagreement beyond the bands below therefore points at the contact
model or at pymunk's solver, not at the set-up.

Bands (our judgement, stated so it can be argued with):
- Rates and mean probe speeds, LAMMPS / orepass within a factor 1.25 either way [0.8, 1.25]. The
  contact laws differ (Mindlin tangential elasticity against Coulomb impulses, viscoelastic
  damping set from the restitution against an impulse coefficient, soft overlaps of ~1% of a
  diameter against pymunk's slop), the settled packings differ (the soft fill holds a few more
  disks), and the seed-to-seed scatter of one run is ~10%, so a few seeds leave ~5% noise per
  engine. 25% is still far tighter than the factor ~10 between either engine and the seed's
  measured speed (README, "Results so far"): it says whether the fast plug flow is an artefact
  of pymunk.
- Arching of the shipped narrow pass (D/d = 2.5): |P_LAMMPS - P_orepass| within two standard
  errors of two binomial proportions (and at least 1/n, one trial's worth).
- Arching transition: the pass width at which P(arch) falls through 1/2 (interpolated on a
  ladder of widths, same fills), LAMMPS / orepass within [0.95, 1.05]. For near-equal disks the
  transition is sharp and mostly geometric (D/d ~ 3), so the contact law should move it little;
  5% is about 1.5 mm, 1.5 rungs of the ladder.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..engine.geometry import sizes_as_diameters
from ..runs.executors import Job
from ..engine.scenario import load_scenario
from ..shipped import SCENARIO_DIR
from .base import CheckResult, Context
from .plots import bar_plot, line_plot

RATIO_BAND = (0.8, 1.25)
ARCH_WIDTH_BAND = (0.95, 1.05)
ARCH_WIDTHS_MM = {True: [33.0, 34.0, 35.0, 36.0], False: [32.0, 33.0, 34.0, 35.0, 36.0, 37.0]}
ARCH_COUNT = 140                   # disks generated for the ladder: the pass fills to its top
SEED_PASS_FLOW_S = 1.0             # full mode: the seed's pass, first second after release
ENGINES = ("orepass", "lammps")
SKIP_REASON: str | None = None     # set by run(): why no checks were run, or None


def _cases(quick: bool) -> dict:
    """name -> (scenario, seeds, flow-time cap or None). The same seeds (so the same fills) in
    both engines. Full mode adds the seed's pass (gravel1, 19-9.5 mm) for its first second."""
    silo = load_scenario(SCENARIO_DIR / "validation" / "convergence_silo.toml")
    tiny = load_scenario(SCENARIO_DIR / "test" / "tiny.toml")
    narrow = load_scenario(SCENARIO_DIR / "test" / "narrow.toml")
    n = 3 if quick else 8
    cases = dict(silo=(silo, list(range(1, n + 1)), None),
                 tiny=(tiny, list(range(1, n + 1)), None),
                 narrow=(narrow, list(range(1, (4 if quick else 16) + 1)), None))
    n_arch = 4 if quick else 12
    for w in ARCH_WIDTHS_MM[quick]:
        sc = narrow.with_overrides(geometry={"width_mm": w}, particles={"count": ARCH_COUNT})
        cases[f"width{w:g}"] = (sc, list(range(1, n_arch + 1)), None)
    if not quick:
        gravel1 = load_scenario(SCENARIO_DIR / "lopes2019" / "gravel1.toml")
        cases["gravel1"] = (gravel1, [1, 2], SEED_PASS_FLOW_S)
    return cases


def _mean(values) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def _ratio(a, b) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def _speed(r) -> float:
    return r.sim_time / r.wall_time if r.wall_time > 0 else math.nan


def _nan(x) -> float:
    return math.nan if x is None else x


def _summary(results) -> dict:
    probe_ids = sorted({k for r in results for k in r.probes}, key=int)
    return dict(
        rate=_mean(r.discharge_rate for r in results),
        flow_velocity=_mean(r.flow_velocity for r in results),
        probes={k: _mean(r.probes.get(k) for r in results) for k in probe_ids},
        arched=float(np.mean([r.arched for r in results])),
        n_particles=_mean(r.n_particles for r in results),
        sim_s_per_wall_s=_mean(_speed(r) for r in results),
        wall_time_s=float(sum(r.wall_time for r in results)),
        per_seed=[dict(seed=r.seed, rate=r.discharge_rate, flow_velocity=r.flow_velocity,
                       arched=r.arched, n_particles=r.n_particles, end=r.end_reason,
                       sim_time=r.sim_time, wall_time=r.wall_time) for r in results])


def half_crossing(widths, p) -> float | None:
    """Width at which P(arch) first falls through 1/2, going wider (linear interpolation)."""
    for (w0, p0), (w1, p1) in zip(zip(widths, p), zip(widths[1:], p[1:])):
        if p0 >= 0.5 > p1:
            return float(w0 + (p0 - 0.5) / (p0 - p1) * (w1 - w0))
    return None


def _discharge_curve(results, grid: np.ndarray) -> list[float]:
    """Mean cumulative discharged mass on a common time grid (flat after a run ends)."""
    curves = []
    for r in results:
        d = r.series.get("discharge", {})
        t, m = np.asarray(d.get("t", []), float), np.asarray(d.get("mass", []), float)
        curves.append(np.interp(grid, t, m) if len(t) else np.zeros_like(grid))
    return np.mean(curves, axis=0).tolist()


def _load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _f(x) -> str:
    return "none" if x is None else f"{x:.4g}"


def run(ctx: Context) -> list[CheckResult]:
    global SKIP_REASON
    SKIP_REASON = None
    from . import lammps_engine as le

    ok, why = le.check_in_subprocess()
    if not ok:
        SKIP_REASON = f"LAMMPS not available: {why}"
        ctx.say(f"  skip  crossengine: {SKIP_REASON}")
        return []
    ctx.say(f"crossengine: {why}")
    cases = _cases(ctx.quick)
    by: dict[str, dict[str, list]] = {}
    load = {}
    for name, (sc, seeds, cap) in cases.items():
        # one case at a time, orepass then LAMMPS: both engines see about the same machine load
        load[name] = [_load()]
        ctx.say(f"crossengine: {name}: {len(seeds)} runs in each engine")
        op = ctx.run_jobs([Job(sc, seed, flow_time=cap) for seed in seeds],
                          f"crossengine: {name}, orepass")
        lm = le.run_lammps_jobs([le.LammpsJob(sc, seed, flow_time=cap) for seed in seeds],
                                workers=ctx.workers)
        load[name].append(_load())
        by[name] = dict(orepass=op, lammps=lm)
    summ = {name: {eng: _summary(rs) for eng, rs in d.items()} for name, d in by.items()}
    lm_all = [r for d in by.values() for r in d["lammps"]]
    settings = le.LammpsSettings()
    common = dict(
        lammps=why, contact_model=lm_all[0].contact_model,
        lammps_dt_s={name: by[name]["lammps"][0].dt for name in cases},
        rayleigh_time_s={name: le.rayleigh_time(
            sizes_as_diameters(sc.particles)[0] / 2, sc.material.density,
            settings.youngs_modulus, settings.poisson) for name, (sc, _, _) in cases.items()},
        orepass_dt_s={name: c[0].solver.dt_s for name, c in cases.items()},
        sim_s_per_wall_s={name: {eng: summ[name][eng]["sim_s_per_wall_s"] for eng in ENGINES}
                          for name in cases},
        wall_time_s={name: {eng: summ[name][eng]["wall_time_s"] for eng in ENGINES}
                     for name in cases},
        seeds={name: c[1] for name, c in cases.items()},
        load_average_1min=load, cpu_count=os.cpu_count(), workers=ctx.workers,
        speed_note="simulated seconds per wall-clock second of one run in one process, settle "
                   "included; other load on the machine slows both engines alike")
    plots = _plots(Path(ctx.out_dir), cases, by, summ)

    def ratio_check(case: str, key: str, what: str, unit: str) -> CheckResult:
        o, l_ = summ[case]["orepass"][key], summ[case]["lammps"][key]
        sp = {eng: summ[case][eng]["sim_s_per_wall_s"] for eng in ENGINES}
        return CheckResult(
            name=f"crossengine.{case}_{'rate' if key == 'rate' else 'speed'}",
            title=f"{what}, {cases[case][0].name}: LAMMPS Hertz-Mindlin / orepass "
                  f"(mean of {len(cases[case][1])} seeds, same fills)",
            measured=_ratio(l_, o), unit="(ratio)", band=RATIO_BAND,
            reference="two contact models on the same fill agree within 25% (crossengine doc)",
            details=dict(common, quantity=key, unit=unit, orepass=summ[case]["orepass"],
                         lammps=summ[case]["lammps"],
                         probe_ratios={k: _ratio(summ[case]["lammps"]["probes"].get(k), v)
                                       for k, v in summ[case]["orepass"]["probes"].items()}),
            plots=[p for p in (plots.get("rates"), plots.get(f"{case}_probes"),
                               plots.get(f"{case}_discharge"), plots.get("speed")) if p],
            notes=(f"orepass {_f(o)} {unit}, LAMMPS {_f(l_)} {unit}; simulated s per wall s: "
                   f"orepass {_f(sp['orepass'])}, LAMMPS {_f(sp['lammps'])}"))

    results = [ratio_check("silo", "rate", "Silo discharge rate", "kg/s"),
               ratio_check("silo", "flow_velocity", "Silo mean probe speed", "m/s"),
               ratio_check("tiny", "rate", "Pass discharge rate", "kg/s"),
               ratio_check("tiny", "flow_velocity", "Pass mean probe speed", "m/s")]
    if "gravel1" in cases:
        results += [ratio_check("gravel1", "rate", "Seed pass discharge rate, first second",
                                "kg/s"),
                    ratio_check("gravel1", "flow_velocity",
                                "Seed pass mean probe speed, first second", "m/s")]

    n_o, n_l = len(by["narrow"]["orepass"]), len(by["narrow"]["lammps"])
    p_o, p_l = summ["narrow"]["orepass"]["arched"], summ["narrow"]["lammps"]["arched"]
    p_bar = (p_o * n_o + p_l * n_l) / (n_o + n_l)
    tol = max(1.0 / min(n_o, n_l), 2.0 * math.sqrt(p_bar * (1 - p_bar) * (1 / n_o + 1 / n_l)))
    results.append(CheckResult(
        name="crossengine.arching",
        title=f"Arching fraction of {cases['narrow'][0].name} (D/d 2.5): |LAMMPS - orepass| "
              f"({n_o} seeds each, same fills)",
        measured=abs(p_l - p_o), unit="(fraction)", band=(0.0, round(tol, 4)),
        reference="within two standard errors of two binomial proportions (>= 1/n)",
        details=dict(common, orepass=summ["narrow"]["orepass"],
                     lammps=summ["narrow"]["lammps"],
                     tiny_arched={eng: summ["tiny"][eng]["arched"] for eng in ENGINES}),
        plots=[p for p in (plots.get("arch_width"), plots.get("speed")) if p],
        notes=f"P(arch): orepass {p_o:.2f}, LAMMPS {p_l:.2f}; the non-arching tiny pass: "
              f"orepass {summ['tiny']['orepass']['arched']:.2f}, "
              f"LAMMPS {summ['tiny']['lammps']['arched']:.2f}"))

    ladder = [n for n in cases if n.startswith("width")]
    widths = [cases[n][0].geometry.width_mm for n in ladder]
    p_arch = {eng: [summ[n][eng]["arched"] for n in ladder] for eng in ENGINES}
    w50 = {eng: half_crossing(widths, p_arch[eng]) for eng in ENGINES}
    d_mean = float(np.mean(sizes_as_diameters(cases["narrow"][0].particles))) * 1e3
    results.append(CheckResult(
        name="crossengine.arch_width",
        title="Pass width at which P(arch) falls through 1/2 (11-12 mm disks): LAMMPS / orepass",
        measured=_ratio(w50["lammps"], w50["orepass"]), unit="(ratio)", band=ARCH_WIDTH_BAND,
        reference="a mostly geometric transition moves little with the contact law "
                  "(crossengine doc)",
        details=dict(common, widths_mm=widths, p_arch=p_arch, width_half_mm=w50,
                     d_over_d_half={eng: None if w50[eng] is None else w50[eng] / d_mean
                                    for eng in ENGINES},
                     n_particles={eng: [summ[n][eng]["n_particles"] for n in ladder]
                                  for eng in ENGINES}),
        plots=[p for p in (plots.get("arch_width"),) if p],
        notes="width at P = 1/2: " + ", ".join(
            f"{eng} {_f(w50[eng])} mm" for eng in ENGINES)
              + ("" if all(w50.values()) else " (no crossing inside the ladder)")))

    guard = {k: sum(getattr(r, k) for r in lm_all)
             for k in ("escaped_settle", "escaped_flow", "lost", "discharged_before_release")}
    results.append(CheckResult(
        name="crossengine.lammps_walls",
        title="LAMMPS walls hold the fill: disks beyond a wall face (gate shut, or side walls "
              "after release) or lost from the box, all runs",
        measured=float(sum(guard.values())), unit="disks", band=(0.0, 0.0),
        reference="the LAMMPS geometry is the orepass geometry (set-up check)",
        details=dict(common, **guard,
                     spilled_over_the_top=sum(r.spilled for r in lm_all),
                     spilled_runs=[dict(case=n, seed=r.seed, spilled=r.spilled)
                                   for n, d in by.items() for r in d["lammps"] if r.spilled],
                     failed_runs=[dict(case=n, seed=r.seed, **{k: getattr(r, k) for k in guard})
                                  for n, d in by.items() for r in d["lammps"]
                                  if any(getattr(r, k) for k in guard)],
                     deepest_beyond_face_mm=max(r.max_outside_settle_mm for r in lm_all)),
        notes=("" if not any(r.spilled for r in lm_all) else
               f"{sum(r.spilled for r in lm_all)} disk(s) went over the top of a wall after "
               f"release (lifted by the soft column's elastic rebound), not through it: deleted, "
               f"not counted")))
    return results


def _plots(out_dir: Path, cases, by, summ) -> dict[str, str]:
    flowing = [n for n in ("silo", "tiny", "gravel1") if n in cases]
    plots = dict(
        rates=bar_plot(out_dir / "crossengine_rates.png", flowing,
                       {eng: [summ[n][eng]["rate"] or 0.0 for n in flowing] for eng in ENGINES},
                       ylabel="steady discharge rate (kg/s)", logy="gravel1" in cases,
                       title="Discharge rate: orepass (pymunk) vs LAMMPS (Hertz-Mindlin)"),
        speed=bar_plot(out_dir / "crossengine_speed.png", list(cases),
                       {eng: [summ[n][eng]["sim_s_per_wall_s"] or 0.0 for n in cases]
                        for eng in ENGINES},
                       ylabel="simulated s per wall-clock s", logy=True,
                       title="Engine speed (one process per run, settle included)"))
    for case in flowing:
        ids = [k for k in summ[case]["orepass"]["probes"]
               if any(summ[case][eng]["probes"].get(k) is not None for eng in ENGINES)]
        if ids:
            plots[f"{case}_probes"] = line_plot(
                out_dir / f"crossengine_{case}_probes.png", [int(k) for k in ids],
                {eng: [_nan(summ[case][eng]["probes"].get(k)) for k in ids] for eng in ENGINES},
                xlabel="probe id (from the outlet up)", ylabel="steady downward speed (m/s)",
                title=f"Probe speeds, {cases[case][0].name}")
        t_end = max(r.flow_time for eng in ENGINES for r in by[case][eng])
        grid = np.linspace(0.0, t_end, 81)
        plots[f"{case}_discharge"] = line_plot(
            out_dir / f"crossengine_{case}_discharge.png", grid.tolist(),
            {eng: _discharge_curve(by[case][eng], grid) for eng in ENGINES},
            xlabel="time since the gate opened (s)", ylabel="discharged mass (kg)",
            title=f"Cumulative discharge, {cases[case][0].name}")
    ladder = [n for n in cases if n.startswith("width")]
    if ladder:
        plots["arch_width"] = line_plot(
            out_dir / "crossengine_arch_width.png",
            [cases[n][0].geometry.width_mm for n in ladder],
            {eng: [summ[n][eng]["arched"] for n in ladder] for eng in ENGINES},
            xlabel="pass width (mm), 11-12 mm disks", ylabel="P(arch)",
            title="Arching probability against width")
    return plots
