"""Angular grains against published granular physics: repose, Hambley, silo clogging, Janssen.

Polygon grains (`[particles] shape = "polygon"`, engine/grain_shapes.py: sieve size = minimum
Feret width, angularity a in [0, 1], 0 = disks, 1 = sharp corners) take every test the disks
failed for want of shape (issue 12). The angularity is the scenario default 0.8 unless a check
sweeps it: the lead's prototype found the drained heap steepest there, and 0.8 leaves corner
radii of a tenth of the sieve size, the rounding of crushed rock's edges.

Repose (scenarios/validation/repose_heap.toml, friction 0.7, no rolling resistance, the heaps
that stay beside the orifice of a drained silo, validation/repose.py's protocol). A polygon's top
is the highest point of its outline at its orientation, not its centre plus half its sieve size.
- `angular.repose_rise`: the drained angle at a = 0.8 minus the disks', at least REPOSE_MARGIN
  (10 deg). Published: shape, not only contact friction, sets the angle of repose (Buchholtz &
  Poschel 1994, Physica A 202:390, arXiv:cond-mat/9309032: "the angle of repose of the pile is
  determined by the shape of the grains"); angularity acts like rolling resistance (Estrada,
  Azema, Radjai & Taboada 2011, PRE 84:011306, arXiv:1105.4418: the effect of rolling
  resistance "can explicitly be identified with that of the number of sides in a regular
  polygonal particle"); the shear strength rises with the distortion from a disk (CEGEO,
  Saint-Cyr et al. 2012, EPL 98:44008, arXiv:1208.0499; pentagons vs disks: Azema, Radjai,
  Peyroux & Saussine 2007, PRE 76:011301, arXiv:0709.2241). The margin: the seed-to-seed
  standard deviation of one drained heap is about 1-3 deg (measured, reported in the details),
  so a difference of two heaps scatters by about 1.4-4 deg; 10 deg is 2.5 of the worst of these
  and 7 of the typical one, well clear of chance; the lead's prototype difference is 35 deg.
- `angular.repose_seed_angle`: the angularity at which the seed's 35 deg is reached (linear
  interpolation of the seed-mean curve at its first upward crossing); the check is that it
  lies in [0, 1] (Lopes et al., the seed: repose 35 deg for friction 0.7).

Hambley (validation/clogging.py's short seed pass, D/d 2.5, 4, 6 with d the largest size, via
study/hangup.py): `angular.hambley_<D/d>`, P(arch) of a = 0.8 polygons in the band of Hambley's
words (P >= 0.8 "no flow", 0.2-0.8 "often", <= 0.2 "flow"), with Wilson 95 % intervals; the
notes compare the disks (the committed full report: 26/30, 3/30, 0/30 arched).

Silo clogging (validation/clogging.py's silo, d = the mean sieve size, full mode only). I found
no published 2D clogging study of polygons or pentagons in the sources I could search (the
pentagon work found is on tapped deposits, Vidales, Pugnaloni & Ippolito 2008,
arXiv:0710.1612, where pentagons form fewer arches than disks, and on shear strength, above).
The nearest published result is for ellipses: Tang & Behringer 2016, EPL 114:34002 (2D hopper,
ellipses of aspect ratio 2 vs disks): "the alignment of contacting ellipses enhances the
probability of forming stable arches". So the checks compare polygons with disks, run here on
the same silo and seeds (polygons over D/d 4-9, disks 4-7: polygons still clog at 7):
- `angular.silo_shift`: D50, the D/d at which P(clog within t_obs) falls through 0.5
  (interpolated), polygons minus disks, must be > 0 (polygons clog at larger openings);
- `angular.silo_thomas_durian`: the mean number of grains before a clog of the polygons grows
  as exp(c (D/d)^2), c > 0 (Thomas & Durian 2015, as clogging.py; their model, a constant
  chance per passing grain to precede a clog, does not depend on shape). A polygon's grain
  count uses its own mean mass (outline area x 2/3 sieve size, `mass_factor`), not the disk's.

Janssen (validation/janssen.py's column, full mode only): `angular.janssen_K_stress`, the
wall-to-vertical stress ratio measured directly, and `angular.janssen_K`, the K of the fitted
saturation length, for polygons, against janssen.py's band K in [0.3, 0.8] (Rankine's active
value to Jaky's at-rest 1 - sin phi for phi = 20-30 deg); the disks measure K_stress 0.97. The
notes give Jaky's 1 - sin phi for phi = the polygons' drained repose angle, when measured.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..engine.scenario import Scenario, load_scenario
from ..runs.executors import FailedRun, Job, pool_map
from ..shipped import SCENARIO_DIR
from ..study.hangup import (DEFAULT_RATIOS, hangup_chart, plot_chart, point, run_hangup,
                            shaped)
from .base import CheckResult, Context
from .clogging import (HAMBLEY, HAMBLEY_FULL_SEEDS, HAMBLEY_RATIOS, SILO, THOMAS_DURIAN,
                       clog_stats, fit_thomas_durian, silo_case)
from .plots import plt, save_figure
from .repose import SEED_ANGLE, drained, heap_angle

ANGULARITY = 0.8                          # the scenario default
REPOSE_SCENARIO = SCENARIO_DIR / "validation" / "repose_heap.toml"
REPOSE_QUICK = ((0.0, ANGULARITY), (1,))
REPOSE_FULL = ((0.0, 0.2, 0.4, 0.6, 0.8, 1.0), (1, 2, 3))
REPOSE_MARGIN = 10.0                      # deg, see the module docstring
HAMBLEY_QUICK_SEEDS = 2
# D/d per shape: polygons still clogged 10 of 16 times at D/d 7, so their range goes on to 9
SILO_RATIOS = {0.0: (4.0, 5.0, 6.0, 7.0), ANGULARITY: (4.0, 5.0, 6.0, 7.0, 8.0, 9.0)}
SILO_SEEDS = 16
JANSSEN_COUNTS = (150, 400, 800, 1500)
JANSSEN_SEEDS = (1, 2)
DISKS_COMMITTED = {2.5: "26/30 = 0.87 [0.70, 0.95]", 4.0: "3/30 = 0.10 [0.03, 0.26]",
                   6.0: "0/30 = 0.00 [0.00, 0.11]"}
BUCHHOLTZ = "Buchholtz & Poschel 1994 (arXiv:cond-mat/9309032): shape sets the repose angle"
ESTRADA = "Estrada et al. 2011 (arXiv:1105.4418): angularity acts as rolling resistance"
SEED_REF = "Lopes et al. (seed): repose 35 deg for friction 0.7"
TANG_BEHRINGER = ("Tang & Behringer 2016, EPL 114:34002 (2D hopper, ellipses vs disks: "
                  "non-circular grains form stable arches more easily)")


# -- pure helpers (tested in tests/test_angular_validation.py) --------------------------------

def first_crossing(x, y, level: float, rising: bool = True) -> float | None:
    """x where y first crosses `level` (upwards, or downwards with rising=False), linearly
    interpolated between the two samples around it; x[0] if y starts on the far side
    already; None if it never gets there."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    s = 1.0 if rising else -1.0
    over = s * (y - level) >= 0
    if not over.any():
        return None
    i = int(np.argmax(over))
    if i == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[i - 1], x[i], y[i - 1], y[i]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))


def grain_tops(world, state) -> np.ndarray:
    """Highest point of each grain now: a disk's centre plus its radius, a polygon's outline
    rotated by its angle."""
    if world.shapes is None:
        return state.pos[:, 1] + world.radius[state.pid]
    tops = np.empty(len(state.pid))
    for j, (pid, ang) in enumerate(zip(state.pid, state.angle)):
        o = world.shapes.outline[pid]
        tops[j] = state.pos[j, 1] + float((math.sin(ang) * o[:, 0]
                                           + math.cos(ang) * o[:, 1]).max())
    return tops


def mass_factor(particles, n: int = 4000) -> float:
    """Mean polygon mass over the disk's of the same sieve size: mean outline area over
    pi d^2 / 4 (both carry rho A 2 d / 3), from `n` outlines drawn as a fill draws them."""
    from ..engine.grain_shapes import generate_shapes

    if particles.shape != "polygon" or particles.angularity == 0:
        return 1.0
    sh = generate_shapes(np.random.default_rng(0), np.ones(n), particles)
    return float(sh.area.mean() / (math.pi / 4))


def rescale_grains(stats: dict, factor: float) -> dict:
    """clogging.clog_stats counts grains with the disk's mass; divide by the polygon factor."""
    out = dict(stats)
    for key in ("s_median", "exposure_grains", "mean_s", "mean_s_lower95"):
        if out.get(key) is not None:
            out[key] = out[key] / factor
    for key in ("s_before_clog", "grains_passed_unclogged", "mean_s_ci95"):
        if out.get(key) is not None:
            out[key] = [v / factor for v in out[key]]
    out["mean_grain_mass_kg"] = stats["mean_grain_mass_kg"] * factor
    out["mass_factor"] = factor
    return out


def rank_correlation(x, y) -> float:
    """Spearman's rank correlation (ties broken by order)."""
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    return float(np.corrcoef(rx, ry)[0, 1])


# -- repose ----------------------------------------------------------------------------------

def drained_heap(angularity: float, seed: int) -> dict:
    """One drained heap of repose_heap.toml with disks (a = 0) or polygons of angularity a."""
    sim = drained(shaped(load_scenario(REPOSE_SCENARIO), angularity), seed)
    st = sim.world.read_state()
    r = sim.world.radius[st.pid]
    tops = grain_tops(sim.world, st)
    # repose.heap_angle reads a grain's top as y + r and d as 2 mean(r): hand it the true tops
    angle = heap_angle(np.column_stack([st.pos[:, 0], tops - r]), r, sim.geom)
    return dict(angularity=angularity, seed=seed, angle=angle, grains_left=int(len(st.pid)))


def _heap_job(args) -> dict:
    return drained_heap(*args)


def repose_checks(ctx: Context) -> tuple[list[CheckResult], dict]:
    angularities, seeds = REPOSE_QUICK if ctx.quick else REPOSE_FULL
    args = [(a, s) for a in sorted(angularities, reverse=True) for s in seeds]
    ctx.say(f"angular: {len(args)} drained heaps (angularity {angularities}, seeds {seeds})")
    heaps = pool_map(_heap_job, args, ctx.workers)
    by_a = {a: [h["angle"] for h in heaps if h["angularity"] == a] for a in angularities}
    mean = [float(np.mean(by_a[a])) for a in angularities]
    sd = [float(np.std(by_a[a], ddof=1)) if len(by_a[a]) > 1 else None for a in angularities]
    rise = mean[angularities.index(ANGULARITY)] - mean[0]
    a35 = first_crossing(angularities, mean, SEED_ANGLE)
    known_sd = [s for s in sd if s is not None]
    details = dict(angularity=list(angularities), seeds=list(seeds), angle_deg=mean,
                   angle_sd_deg=sd, heaps=heaps, margin_deg=REPOSE_MARGIN,
                   largest_seed_sd_deg=max(known_sd) if known_sd else None,
                   angularity_for_35deg=a35, friction=0.7, rolling_resistance=0.0)
    plot = _plot_repose(Path(ctx.out_dir) / "angular_repose.png", angularities, by_a, mean, a35)
    sd_txt = ("one seed: no scatter measured here" if not known_sd else
              f"seed-to-seed sd up to {max(known_sd):.1f} deg over {len(seeds)} seeds")
    curve_txt = ", ".join(f"a {a:g}: {m:.1f}" for a, m in zip(angularities, mean))
    return [
        CheckResult(
            name="angular.repose_rise", unit="deg",
            title=f"Drained heap angle of a = {ANGULARITY:g} polygons above the disks' "
                  f"(friction 0.7, no rolling resistance) by >= {REPOSE_MARGIN:g} deg",
            measured=rise, band=(REPOSE_MARGIN, 90.0),
            reference=f"{BUCHHOLTZ}; {ESTRADA}; margin > 2.5 sd of a two-heap difference",
            details=details, plots=[plot],
            notes=f"angle (deg) {curve_txt}; rank correlation with angularity "
                  f"{rank_correlation(angularities, mean):.2f}; {sd_txt}"),
        CheckResult(
            name="angular.repose_seed_angle", unit="(angularity)",
            title="The seed's 35 deg repose is reached at some angularity in [0, 1] "
                  "(friction 0.7, no rolling resistance)",
            measured=a35, band=(0.0, 1.0), reference=SEED_REF, details=details, plots=[plot],
            notes=("never reached: " if a35 is None else
                   f"35 deg at angularity {a35:.2f} (interpolated); ") + curve_txt),
    ], details


def _plot_repose(path: Path, angularities, by_a: dict, mean, a35) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    err = [np.std(by_a[a], ddof=1) if len(by_a[a]) > 1 else 0.0 for a in angularities]
    ax.axhspan(SEED_ANGLE - 5, SEED_ANGLE + 5, color="tab:green", alpha=0.15,
               label="the seed's 35 deg +- 5")
    ax.errorbar(angularities, mean, yerr=err, fmt="o-", capsize=4,
                label=f"drained heap, mean +- sd over {len(by_a[angularities[0]])} seed(s)")
    for a in angularities:
        ax.plot([a] * len(by_a[a]), by_a[a], ".", color="tab:gray", alpha=0.6)
    if a35 is not None:
        ax.axvline(a35, color="tab:green", ls="--", lw=1, label=f"35 deg at a = {a35:.2f}")
    ax.set_xlabel("angularity (0 = disks, 1 = sharp corners)")
    ax.set_ylabel("angle of repose (deg)")
    ax.set_title("Angle of repose against angularity (friction 0.7)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


# -- Hambley ---------------------------------------------------------------------------------

def hambley_checks(ctx: Context) -> list[CheckResult]:
    out = Path(ctx.out_dir)
    if ctx.quick:
        ctx.say(f"angular: Hambley, a = {ANGULARITY:g} polygons, "
                f"{HAMBLEY_QUICK_SEEDS} seeds per D/d")
        table, _, _ = run_hangup(HAMBLEY_RATIOS, HAMBLEY_QUICK_SEEDS, (ANGULARITY,),
                                 settings=ctx.run_settings())
        plot = plot_chart(table, out / "angular_hangup.png",
                          title="Hang-up chart (quick): short seed pass, angular grains")
    else:
        ratios = tuple(sorted(set(DEFAULT_RATIOS) | set(HAMBLEY_RATIOS)))
        ctx.say(f"angular: hang-up chart, disks and a = {ANGULARITY:g}, D/d {ratios}, "
                f"{HAMBLEY_FULL_SEEDS} seeds")
        chart = hangup_chart(ratios, HAMBLEY_FULL_SEEDS, (0.0, ANGULARITY), out,
                             ctx.run_settings(), name="angular_hangup")
        table, plot = chart.table, chart.png.name
    results = []
    for q in HAMBLEY_RATIOS:
        v = point(table, ANGULARITY, q)
        disks = (f"disks here {point(table, 0.0, q)['hung']}/{point(table, 0.0, q)['n']}"
                 if any(c["angularity"] == 0.0 for c in table["curves"]) else "")
        words = next(b["words"] for b in table["bands"] if b["name"] == v["hambley"])
        results.append(CheckResult(
            name=f"angular.hambley_{q:g}", unit="(fraction arched)",
            title=f"Short seed pass, D/d = {q:g}, a = {ANGULARITY:g} polygons "
                  f"({v['n']} seeds): P(arch) in Hambley's band",
            measured=v["p"], band=tuple(v["band"]),
            reference=f"{HAMBLEY}: {words} (band: the words as probabilities, clogging.py)",
            details=dict(point=v, table=table), plots=[plot],
            notes=f"{v['hung']}/{v['n']} arched, Wilson 95% [{v['ci95'][0]:.2f}, "
                  f"{v['ci95'][1]:.2f}]; disks in the committed full report "
                  f"{DISKS_COMMITTED[q]}" + (f"; {disks}" if disks else "")))
    return results


# -- silo clogging ---------------------------------------------------------------------------

def silo_checks(ctx: Context) -> list[CheckResult]:
    silo = load_scenario(SILO)
    t_obs = silo.procedure.flow_time_s - silo.procedure.arch_window_s
    shapes = (0.0, ANGULARITY)
    jobs, keys = [], []
    for a in sorted(shapes, reverse=True):
        for q in sorted(SILO_RATIOS[a], reverse=True):
            sc = silo_case(shaped(silo, a), q)
            sc = dataclasses.replace(sc, name=f"{sc.name}_a{a:g}")
            for seed in range(1, SILO_SEEDS + 1):
                jobs.append(Job(sc, seed))
                keys.append((a, q))
    ctx.say(f"angular: silo clogging, {len(jobs)} runs (disks and a = {ANGULARITY:g}, "
            f"D/d {SILO_RATIOS[0.0]} and {SILO_RATIOS[ANGULARITY]}, {SILO_SEEDS} seeds)")
    results = ctx.run_jobs(jobs, "angular: silo clogging")
    per: dict[float, list[dict]] = {}
    failed = {}
    for a in shapes:
        factor = mass_factor(shaped(silo, a).particles)
        rows = []
        for q in SILO_RATIOS[a]:
            rs = [r for k, r in zip(keys, results) if k == (a, q)]
            ok = [r for r in rs if not isinstance(r, FailedRun)]
            failed[(a, q)] = len(rs) - len(ok)
            s = rescale_grains(clog_stats(ok, silo_case(shaped(silo, a), q), t_obs), factor)
            s["ratio"] = q
            rows.append(s)
        per[a] = rows
    fits = {a: fit_thomas_durian(SILO_RATIOS[a], per[a]) for a in shapes}
    d50 = {a: first_crossing(SILO_RATIOS[a], [np.nan if s["p"] is None else s["p"]
                                           for s in per[a]], 0.5, rising=False)
           for a in shapes}
    d50_range = {a: (first_crossing(SILO_RATIOS[a], [s["ci95"][0] for s in per[a]], 0.5, False),
                     first_crossing(SILO_RATIOS[a], [s["ci95"][1] for s in per[a]], 0.5, False))
                 for a in shapes}
    shift = None if None in d50.values() else d50[ANGULARITY] - d50[0.0]
    table = {f"{'disks' if a == 0 else f'a={a:g}'} D/d {s['ratio']:g}":
             dict(p=s["p"], ci95=[round(v, 3) for v in s["ci95"]], clogs=s["clogs"], n=s["n"],
                  mean_s=s["mean_s"], failed=failed[(a, s["ratio"])])
             for a in shapes for s in per[a]}
    details = dict(t_obs_s=t_obs, ratios={f"{a:g}": list(SILO_RATIOS[a]) for a in shapes},
                   seeds=SILO_SEEDS, table=table,
                   d50=d50, d50_from_wilson_bounds=d50_range, thomas_durian=fits,
                   per_ratio={f"{a:g}": per[a] for a in shapes})
    plot = _plot_silo(Path(ctx.out_dir) / "angular_silo.png", per, fits)
    disks = {s["ratio"]: s for s in per[0.0]}
    txt = "; ".join(f"D/d {s['ratio']:g}: "
                    + (f"disks {disks[s['ratio']]['clogs']}/{disks[s['ratio']]['n']}, "
                       if s["ratio"] in disks else "")
                    + f"polygons {s['clogs']}/{s['n']}" for s in per[ANGULARITY])

    def fmt(x):
        return "not crossed" if x is None else f"{x:.2f}"

    d50_txt = (f"D50 disks {fmt(d50[0.0])} (Wilson bounds {fmt(d50_range[0.0][0])}-"
               f"{fmt(d50_range[0.0][1])}), polygons {fmt(d50[ANGULARITY])} "
               f"({fmt(d50_range[ANGULARITY][0])}-{fmt(d50_range[ANGULARITY][1])})")
    td = fits[ANGULARITY]
    td_txt = ("fewer than 3 openings clogged: no fit" if td is None else
              f"polygons c = {td['c']:.3f} +- {td['c_err']:.3f}, weighted R^2 = "
              f"{td['r2']:.3f}" + ("" if fits[0.0] is None else
                                   f"; disks here c = {fits[0.0]['c']:.3f}, R^2 = "
                                   f"{fits[0.0]['r2']:.3f}"))
    return [
        CheckResult(
            name="angular.silo_shift", unit="d",
            title=f"2D silo: polygons (a = {ANGULARITY:g}) clog at larger openings than disks "
                  f"(D50 where P(clog within {t_obs:g} s) = 0.5, polygons minus disks > 0)",
            measured=shift, band=(1e-9, math.inf),
            reference=f"no 2D polygon clogging study found; nearest: {TANG_BEHRINGER}",
            details=details, plots=[plot], notes=f"{d50_txt}; {txt}"),
        CheckResult(
            name="angular.silo_thomas_durian", unit="",
            title="Polygons: mean grains before a clog grow as exp(c (D/d)^2), c > 0",
            measured=None if td is None else td["c"], band=(1e-9, math.inf),
            reference=f"{THOMAS_DURIAN}: F ~ exp(-c (D/d)^dim), a shape-free model",
            details=dict(thomas_durian=fits, t_obs_s=t_obs), plots=[plot], notes=td_txt),
    ]


def _plot_silo(path: Path, per: dict, fits: dict) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for i, (a, rows) in enumerate(per.items()):
        label = "disks" if a == 0 else f"polygons a = {a:g}"
        q = np.array([s["ratio"] for s in rows]) + 0.05 * (i - 0.5)
        p = np.array([s["p"] for s in rows])
        lo, hi = np.array([s["ci95"] for s in rows]).T
        a1.errorbar(q, p, yerr=[p - lo, hi - p], fmt="o-", capsize=3, label=label)
        ok = [s for s in rows if s["mean_s"]]
        if ok:
            err = np.array([[s["mean_s"] - s["mean_s_ci95"][0],
                             s["mean_s_ci95"][1] - s["mean_s"]] for s in ok]).T
            a2.errorbar([s["ratio"] ** 2 for s in ok], [s["mean_s"] for s in ok], yerr=err,
                        fmt="o", capsize=3, label=f"{label}: <s> (95%)")
        if fits.get(a):
            xx = np.linspace(min(fits[a]["ratios"]) ** 2, max(fits[a]["ratios"]) ** 2, 50)
            a2.plot(xx, np.exp(fits[a]["a"] + fits[a]["c"] * xx), "-", lw=1,
                    label=f"{label}: c = {fits[a]['c']:.3f}")
    a1.axhline(0.5, color="grey", lw=0.8, ls="--")
    a1.set_ylim(-0.02, 1.02)
    a1.set_xlabel("orifice D / d (d = mean sieve size)")
    a1.set_ylabel("P(clog), Wilson 95%")
    a1.set_title("2D silo: clogging, disks vs polygons")
    a2.set_yscale("log")
    a2.set_xlabel("(D / d)^2")
    a2.set_ylabel("grains discharged before a clog")
    a2.set_title("Thomas & Durian form")
    for ax in (a1, a2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path)


# -- Janssen ---------------------------------------------------------------------------------

def janssen_checks(ctx: Context, repose: dict | None) -> list[CheckResult]:
    from . import janssen

    base = shaped(load_scenario(janssen.SCENARIO), ANGULARITY)
    ctx.say(f"angular: Janssen column, a = {ANGULARITY:g} polygons, "
            f"{len(JANSSEN_COUNTS) * len(JANSSEN_SEEDS)} columns")
    a = janssen.analyse(janssen.measure_columns(JANSSEN_COUNTS, JANSSEN_SEEDS,
                                                workers=ctx.workers, base=base))
    jaky = ""
    if repose and ANGULARITY in repose["angularity"]:
        phi = repose["angle_deg"][repose["angularity"].index(ANGULARITY)]
        jaky = (f"; Jaky 1 - sin phi = {1 - math.sin(math.radians(phi)):.2f} for phi = the "
                f"polygons' drained repose angle {phi:.1f} deg")
    why = (f"wall friction mobilised {a['mu_mobilised']:.2f} of mu_w = {a['mu_wall']:g} "
           f"({100 * a['mobilisation']:.0f}%), {100 * a['sliding_share']:.0f}% of the wall "
           f"contacts sliding; disks: K_stress 0.97, mobilisation 39% (committed report)")
    summary = {k: v for k, v in a.items() if k != "columns"}
    plot = _plot_janssen(Path(ctx.out_dir) / "angular_janssen.png", a)
    return [
        CheckResult(
            name="angular.janssen_K_stress",
            title=f"Janssen K as the wall-to-vertical stress ratio, a = {ANGULARITY:g} polygons",
            measured=a["K_stress"], unit="", band=janssen.K_BAND, reference=janssen.REF_K,
            details=a, plots=[plot], notes=why + jaky),
        CheckResult(
            name="angular.janssen_K",
            title=f"Janssen K from the fitted saturation length, a = {ANGULARITY:g} polygons",
            measured=a["K"], unit="", band=janssen.K_BAND, reference=janssen.REF_K,
            details=summary, plots=[plot],
            notes=f"lambda = {a['lam_over_D']:.2f} D +- {a['lam_err'] / a['D']:.2f} D; "
                  f"tallest fill F/W {a['saturation']:.2f} at H = {a['H_top_over_D']:.1f} D; "
                  f"with the friction mobilised K = {a['K_mobilised']:.2f}" + jaky),
    ]


def _plot_janssen(path: Path, a: dict) -> str:
    from .janssen import K_BAND

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    cols = a["columns"]
    ax.axhspan(*K_BAND, color="tab:green", alpha=0.15, label=f"K band {K_BAND}")
    ax.axhline(0.97, color="tab:blue", ls="--", lw=1, label="disks: K_stress 0.97")
    ax.plot([c["H_over_D"] for c in cols], [c["K_stress"] for c in cols], "o",
            color="tab:orange", label="polygons: K_stress per column")
    ax.plot([c["H_over_D"] for c in cols], [c["mu_mobilised"] / c["mu_wall"] for c in cols],
            "^", color="tab:purple", label="polygons: wall friction mobilised / mu_w")
    ax.axhline(a["K"], color="tab:orange", lw=1, label=f"polygons: K from the fit {a['K']:.2f}")
    ax.set_xlabel("fill height H / D")
    ax.set_ylim(0, 1.4)
    ax.set_title(f"Janssen column, a = {ANGULARITY:g} polygons")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


# -- the check -------------------------------------------------------------------------------

def run(ctx: Context) -> list[CheckResult]:
    results, repose = repose_checks(ctx)
    results += hambley_checks(ctx)
    if ctx.quick:
        ctx.skipped.append(("angular.silo_*, angular.janssen_*",
                            "full mode only (about 30 min of runs)"))
        return results
    results += silo_checks(ctx)
    results += janssen_checks(ctx, repose)
    return results
