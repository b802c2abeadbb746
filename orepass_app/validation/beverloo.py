"""Beverloo: the discharge rate of a flat-bottomed 2D silo against the orifice width.

Formula. The 2D form of Beverloo's law (Beverloo, Leniger & van de Velde 1961; in 2D the rate
per unit depth goes as the orifice width to the power 3/2 instead of 5/2):

    W = C rho_2D sqrt(g) (D - k d)^(3/2)

W is the mass discharge rate (kg/s), D the orifice width, d the mean disk diameter (the fill is
uniform in diameter between the scenario's bounds, 9-11 mm: d = 10 mm), k the "empty annulus"
offset in diameters and C a discharge coefficient of order one (free fall from an arch of
radius D/2 through an orifice full at bulk density gives C = 1).

Density. Every disk carries the mass of a sphere of its diameter (world.py), so the 2D bulk
density is defined to match: rho_2D = mass per unit area of the packed bed, in kg/m^2,
**measured** on the settled, trimmed fill (sum of the sphere masses of the disks whose centres
lie in the silo, divided by width x fill height), not derived from an assumed packing fraction.
The rate per unit depth of a real quasi-2D cell would be the same expression with rho_2D
replaced by (mass per area of one layer); only the product C rho_2D is measured here, so C is
defined for this rho_2D.

Set-up (scenarios/validation/beverloo_silo.toml). The silo is 420 mm = 42 d wide: the rate is
independent of the silo width L when L > 2.5 D and L > D + 30 d (Nedderman, as quoted by
Mankoc et al. 2007), which holds up to D = 12 d. It is filled to 2 widths (840 mm): the bed
stays above 1.2 widths until the end of the measuring window even at D = 12 d (reported per run
as `H_end_widths`). The rate is the least-squares slope of the cumulative discharged mass over
the same window for every run, [steady_after_s, flow_time_s] = [0.4, 1.2] s after the gate
opens (the rate overshoots for about 0.3 s after opening).

Clogs. Below about 5 d the pymunk silo clogs within the first few tens of grains (see
clogging.py), so the sweep starts at 5 d (full) or 6 d (quick) instead of the 3 d of some
experiments. A run that clogged (the arch detector) has no steady rate: it is excluded from the
fit and listed in the details and notes.

Fill height (Mankoc et al. 2007): "when the thickness of the layer is greater than a value close
to 1.2 times the diameter of the silo, the pressure at the bottom of the silo saturates due to
the Janssen effect and hence, the flow rate remains about constant". The check fills the same
silo to 1.2, 1.6 and 2.0 widths at D = 7.5 d and compares the rates over one common window,
0.4-0.8 s after opening (short, so that the 1.2-width fill is still about one width deep at its
end; reported as H_at_window_end_widths). D = 7.5 d rather than a smaller orifice because the
flow at 6 d is already intermittent in this engine (a passing partial arch slowed one 1.2-width
run by 18% over the window), which is clogging physics, not a height effect. The band is 10%
of the mean rate for the spread (max - min) / mean of the per-height means.

Sources and bands.
- k: the issue gives 1-2 diameters as the published 2D range. Mankoc, Janda, Arevalo, Pastor,
  Zuriguel, Garcimartin & Maza (2007), "The flow rate of granular materials through an orifice",
  Granular Matter 9, 407 (arXiv:0707.4550) fit Beverloo's law to 2D experiments and simulations
  as well as 3D, and show that k depends on the range of orifices fitted; the stored copy that
  could be read here shows their introduction only, so the band is the issue's, not a number
  quoted from their 2D table.
- C: no 2D value with rho_2D defined as above was found in the sources read; the band
  [0.5, 1.5] is the free-fall-arch estimate C = 1 within a factor of 2 either way (the exit
  density is below the bulk density and the exit speed is not uniform over the orifice, which
  lower C; the fitted k offsets it upward). It says "order one", no more.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
from pathlib import Path

import numpy as np

from ..engine.geometry import check_scenario_geometry, sizes_as_diameters
from ..runs.executors import Job
from ..engine.scenario import Scenario, load_scenario, mm
from ..shipped import SCENARIO_DIR
from .base import CheckResult, Context
from .plots import save_figure

SCENARIO = SCENARIO_DIR / "validation" / "beverloo_silo.toml"
QUICK_RATIOS = (6.0, 7.5, 9.5, 12.0)          # D / d
FULL_RATIOS = (5.0, 5.5, 6.0, 6.5, 7.5, 9.0, 10.5, 12.0)
QUICK_SEEDS, FULL_SEEDS = 1, 3
HEIGHT_QUICK_SEEDS, HEIGHT_FULL_SEEDS = 2, 3
FILL_WIDTHS = 2.0                             # fill height of the sweep, in silo widths
HEIGHT_RATIO = 7.5                            # orifice of the fill-height test, D / d
HEIGHT_WINDOW = (0.4, 0.8)                    # s after opening, the same for every fill
HEIGHTS = (1.2, 1.6, 2.0)                     # fill heights tested, in silo widths
K_BAND = (1.0, 2.0)
C_BAND = (0.5, 1.5)
HEIGHT_TOL = 0.10
EXPONENT = 1.5                                # 2D Beverloo
# Only to decide how many disks to generate (the excess above the fill height is trimmed);
# rho_2D itself is measured on the settled bed.
PACKING_GUESS, OVERFILL = 0.84, 1.15

MANKOC = ("Mankoc et al. 2007, Granular Matter 9:407 (arXiv:0707.4550): Beverloo's law in "
          "2D and 3D")


# -- scenario helpers --------------------------------------------------------------------------

def mean_diameter(sc: Scenario) -> float:
    """Mean disk diameter in m (diameters are uniform between the bounds)."""
    d0, d1 = sizes_as_diameters(sc.particles)
    return 0.5 * (d0 + d1)


def mean_grain_mass(sc: Scenario) -> float:
    """Mean sphere mass of the generated disks, kg: rho pi/6 E[d^3], d uniform in [d0, d1]."""
    d0, d1 = sizes_as_diameters(sc.particles)
    e_d3 = d0 ** 3 if d1 == d0 else (d1 ** 4 - d0 ** 4) / (4.0 * (d1 - d0))
    return sc.material.density * math.pi / 6.0 * e_d3


def fill_count(sc: Scenario, height_mm: float) -> int:
    """Disks to generate so that the settled bed overfills `height_mm` (then trimmed)."""
    d0, d1 = (x * 1e3 for x in sizes_as_diameters(sc.particles))
    disk_area = math.pi / 4.0 * (d0 * d0 + d0 * d1 + d1 * d1) / 3.0       # E[pi d^2 / 4]
    return int(math.ceil(OVERFILL * sc.geometry.width_mm * height_mm * PACKING_GUESS
                         / disk_area))


def silo_case(base: Scenario, ratio: float, fill_widths: float) -> Scenario:
    """The silo with an orifice of `ratio` mean diameters, filled to `fill_widths` widths."""
    d_mm = mean_diameter(base) * 1e3
    h_mm = fill_widths * base.geometry.width_mm
    sc = base.with_overrides(geometry=dict(orifice_mm=ratio * d_mm, rise_mm=h_mm),
                             particles=dict(count=fill_count(base, h_mm)))
    check_scenario_geometry(sc)
    return dataclasses.replace(sc, name=f"{base.name}_D{ratio:g}d_H{fill_widths:g}W")


# -- measurements ------------------------------------------------------------------------------

def measure_bed(sc: Scenario, seed: int) -> dict:
    """Settle and trim one fill; its 2D bulk density (kg/m^2) from the disks' sphere masses."""
    from ..engine.simulation import Simulation

    sim = Simulation(sc, seed)
    info = sim.settle()
    n = sim.trim()
    w, g = sim.world, sim.geom
    st = w.read_state()
    W, H = g.width, g.rise
    r = w.radius[st.pid]
    m = w.mass[st.pid]
    y_top = float((st.pos[:, 1] + r).max()) if n else 0.0
    filled = bool(n) and float(st.pos[:, 1].max()) >= H - 2.0 * float(r.max())
    h_bed = H if filled else y_top
    d = mean_diameter(sc)
    margin = 3.0 * d
    box = ((st.pos[:, 0] > margin) & (st.pos[:, 0] < W - margin)
           & (st.pos[:, 1] > margin) & (st.pos[:, 1] < h_bed - margin))
    box_area = (W - 2 * margin) * (h_bed - 2 * margin)
    return dict(seed=seed, scenario=sc.name, n_disks=int(n), mass_kg=float(m.sum()),
                width_m=W, fill_height_m=h_bed, filled_to_trim=filled,
                rho_2d=float(m.sum() / (W * h_bed)),
                rho_2d_interior=float(m[box].sum() / box_area),
                solid_fraction=float((math.pi * r ** 2).sum() / (W * h_bed)),
                settle=info)


def _bed_worker(sc: Scenario, seed: int, queue) -> None:
    try:
        queue.put(measure_bed(sc, seed))
    except Exception as exc:     # reported, not swallowed
        queue.put(dict(error=f"{type(exc).__name__}: {exc}"))


def window_rate(result, t0: float, t1: float) -> float | None:
    """Least-squares slope (kg/s) of the cumulative discharged mass over [t0, t1] after opening."""
    t = np.asarray(result.series["discharge"]["t"], float)
    m = np.asarray(result.series["discharge"]["mass"], float)
    ok = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if ok.sum() < 3 or m[ok][-1] <= m[ok][0]:
        return None
    return float(np.polyfit(t[ok], m[ok], 1)[0])


def mass_at(result, t: float) -> float:
    """Cumulative discharged mass (kg) at time t after opening."""
    tt = np.asarray(result.series["discharge"]["t"], float)
    m = np.asarray(result.series["discharge"]["mass"], float)
    return float(np.interp(t, tt, m)) if len(tt) else 0.0


# -- fits -------------------------------------------------------------------------------------

def beverloo_rate(D, C: float, k: float, *, rho: float, d: float, g: float,
                  exponent: float = EXPONENT):
    """W = C rho_2D sqrt(g) (D - k d)^exponent (zero where D <= k d)."""
    D = np.asarray(D, float)
    return C * rho * math.sqrt(g) * np.clip(D - k * d, 0.0, None) ** exponent


def fit_beverloo(D, W, *, rho: float, d: float, g: float) -> dict:
    """Least-squares C and k of the 2D law (exponent 3/2) with scipy's curve_fit.

    Start values from the straight line W^(2/3) = (C rho sqrt g)^(2/3) (D - k d).
    """
    from scipy.optimize import curve_fit

    D, W = np.asarray(D, float), np.asarray(W, float)
    if len(np.unique(D)) < 2:
        raise ValueError("need at least two orifice widths")
    slope, icpt = np.polyfit(D, W ** (1.0 / EXPONENT), 1)
    k_lin = -icpt / (slope * d)
    c_lin = slope ** EXPONENT / (rho * math.sqrt(g))
    k_max = D.min() / d - 1e-6

    def f(x, C, k):
        return beverloo_rate(x, C, k, rho=rho, d=d, g=g)

    p0 = (max(c_lin, 1e-3), min(k_lin, k_max - 0.05))
    popt, pcov = curve_fit(f, D, W, p0=p0, bounds=([0.0, -20.0], [np.inf, k_max]))
    perr = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(2, np.inf)
    pred = f(D, *popt)
    ss_res = float(((W - pred) ** 2).sum())
    ss_tot = float(((W - W.mean()) ** 2).sum())
    return dict(C=float(popt[0]), k=float(popt[1]), C_err=float(perr[0]), k_err=float(perr[1]),
                r2=1.0 - ss_res / ss_tot if ss_tot > 0 else None,
                rel_rms=float(np.sqrt(np.mean(((W - pred) / W) ** 2))),
                n_points=int(len(D)), n_widths=int(len(np.unique(D))),
                linearised=dict(C=float(c_lin), k=float(k_lin)))


def fit_free_exponent(D, W, *, rho: float, d: float, g: float, start: dict) -> dict | None:
    """C, k and the exponent all free (2D expectation 3/2); None if the fit does not converge."""
    from scipy.optimize import curve_fit

    D, W = np.asarray(D, float), np.asarray(W, float)
    k_max = D.min() / d - 1e-6

    def f(x, C, k, beta):
        return beverloo_rate(x, C, k, rho=rho, d=d, g=g, exponent=beta)

    try:
        popt, pcov = curve_fit(f, D, W, p0=(start["C"], min(start["k"], k_max - 0.05), EXPONENT),
                               bounds=([0.0, -20.0, 0.5], [np.inf, k_max, 3.0]), maxfev=20000)
    except (RuntimeError, ValueError):
        return None
    perr = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(3, np.inf)
    return dict(C=float(popt[0]), k=float(popt[1]), exponent=float(popt[2]),
                C_err=float(perr[0]), k_err=float(perr[1]), exponent_err=float(perr[2]))


# -- the check -----------------------------------------------------------------------------------

def _jobs(base: Scenario, ratios, seeds, height_seeds) -> tuple[list[Job], list[tuple]]:
    jobs, keys = [], []
    for ratio in sorted(ratios, reverse=True):          # the costliest (fastest drain) first
        for seed in seeds:
            jobs.append(Job(silo_case(base, ratio, FILL_WIDTHS), seed))
            keys.append(("sweep", ratio, FILL_WIDTHS, seed))
    for h in sorted(HEIGHTS, reverse=True):
        for seed in height_seeds:
            if h == FILL_WIDTHS and HEIGHT_RATIO in ratios and seed in seeds:
                continue                                 # the sweep run is this case
            jobs.append(Job(silo_case(base, HEIGHT_RATIO, h), seed, HEIGHT_WINDOW[1]))
            keys.append(("height", HEIGHT_RATIO, h, seed))
    return jobs, keys


def _bed_density(sc: Scenario, seed: int, jobs: list[Job], ctx: Context):
    """Run the ensemble and, alongside it in one more process, measure the settled bed."""
    if ctx.run_settings().processes <= 1:
        return measure_bed(sc, seed), ctx.run_jobs(jobs, "beverloo")
    mpc = mp.get_context()
    queue = mpc.Queue()
    proc = mpc.Process(target=_bed_worker, args=(sc, seed, queue), daemon=True)
    proc.start()                     # before the pool, so that no thread exists at either fork
    try:
        results = ctx.run_jobs(jobs, "beverloo")
        bed = queue.get(timeout=600)
    finally:
        proc.join(timeout=10)
    if "error" in bed:
        raise RuntimeError(f"bed density measurement failed: {bed['error']}")
    return bed, results


def run(ctx: Context) -> list[CheckResult]:
    base = load_scenario(SCENARIO)
    d, g = mean_diameter(base), base.solver.gravity
    W_silo = mm(base.geometry.width_mm)
    ratios = QUICK_RATIOS if ctx.quick else FULL_RATIOS
    seeds = list(range(1, (QUICK_SEEDS if ctx.quick else FULL_SEEDS) + 1))
    height_seeds = list(range(1, (HEIGHT_QUICK_SEEDS if ctx.quick else HEIGHT_FULL_SEEDS) + 1))
    jobs, keys = _jobs(base, ratios, seeds, height_seeds)
    ctx.say(f"beverloo: {len(jobs)} silo runs ({len(ratios)} orifices x {len(seeds)} seeds + "
            f"fill heights) and one bed-density fill")
    bed, results = _bed_density(silo_case(base, HEIGHT_RATIO, FILL_WIDTHS), seeds[0], jobs,
                                ctx)
    rho = bed["rho_2d"]
    t0, t1 = base.observe.steady_after_s, base.procedure.flow_time_s
    m_grain = mean_grain_mass(base)

    rows = []
    for (kind, ratio, h, seed), job, r in zip(keys, jobs, results):
        flowing = not r.arched and r.end_reason == "time_cap"
        rate = window_rate(r, t0, t1) if flowing and kind == "sweep" else None
        rate_h = window_rate(r, *HEIGHT_WINDOW) if flowing else None
        h_fill = mm(job.scenario.geometry.rise_mm)
        rows.append(dict(kind=kind, ratio=ratio, D_m=ratio * d, fill_widths=h, seed=seed,
                         arched=bool(r.arched), end_reason=r.end_reason, rate=rate,
                         rate_height_window=rate_h,
                         rate_runresult=r.discharge_rate,
                         discharged_kg=r.discharged_mass, n_released=r.n_particles,
                         n_expected=rho * W_silo * h_fill / m_grain,
                         H_end_widths=(h_fill - mass_at(r, t1 if kind == "sweep" else
                                                        HEIGHT_WINDOW[1]) / (rho * W_silo))
                         / W_silo,
                         settle_converged=bool(r.settle.get("converged")),
                         wall_time_s=round(r.wall_time, 1)))
    sweep = [row for row in rows if row["kind"] == "sweep"]
    used = [row for row in sweep if row["rate"] is not None]
    excluded = [dict(ratio=row["ratio"], seed=row["seed"], end_reason=row["end_reason"],
                     discharged_kg=round(row["discharged_kg"], 4))
                for row in sweep if row["rate"] is None]
    per_width = {}
    for ratio in sorted(ratios):
        rs = [row["rate"] for row in used if row["ratio"] == ratio]
        per_width[f"{ratio:g}"] = dict(n=len(rs), mean=float(np.mean(rs)) if rs else None,
                                       std=float(np.std(rs, ddof=1)) if len(rs) > 1 else None)

    fit, free = None, None
    if len({row["ratio"] for row in used}) >= 3:
        fit = fit_beverloo([row["D_m"] for row in used], [row["rate"] for row in used],
                           rho=rho, d=d, g=g)
        if fit["n_widths"] >= 5:
            free = fit_free_exponent([row["D_m"] for row in used], [row["rate"] for row in used],
                                     rho=rho, d=d, g=g, start=fit)
    excl_note = (f"{len(excluded)} of {len(sweep)} sweep runs clogged or had no steady rate and "
                 f"are excluded from the fit: "
                 + ", ".join(f"D = {e['ratio']:g} d seed {e['seed']} ({e['end_reason']})"
                             for e in excluded)) if excluded else "no sweep run clogged"

    # fill-height independence: the same orifice, the same window
    heights = {}
    for h in HEIGHTS:
        rs = [row for row in rows if row["ratio"] == HEIGHT_RATIO and row["fill_widths"] == h]
        rs = [row for row in rs if row["seed"] in height_seeds]
        ok = [row["rate_height_window"] for row in rs if row["rate_height_window"] is not None]
        heights[f"{h:g}"] = dict(
            rates=ok, seeds=[row["seed"] for row in rs], mean=float(np.mean(ok)) if ok else None,
            H_at_window_end_widths=[round((row["fill_widths"] * W_silo - mass_at(
                r, HEIGHT_WINDOW[1]) / (rho * W_silo)) / W_silo, 3)
                for row, r in zip(rows, results) if row in rs],
            n_clogged=sum(row["rate_height_window"] is None for row in rs))
    means = [v["mean"] for v in heights.values()]
    spread = (float((max(means) - min(means)) / np.mean(means))
              if all(m is not None for m in means) else None)

    out_dir = Path(ctx.out_dir)
    plots = [_plot_rates(out_dir / "beverloo_rate.png", rows, fit, rho=rho, d=d, g=g),
             _plot_heights(out_dir / "beverloo_fill_height.png", results, rows, heights,
                           window=HEIGHT_WINDOW)]
    common = dict(solver=dataclasses.asdict(base.solver), rho_2d=bed, mean_diameter_m=d, g=g,
                  window_s=[t0, t1],
                  silo_width_m=W_silo, fill_widths=FILL_WIDTHS, seeds=seeds,
                  ratios=list(ratios), per_width=per_width, fit=fit, fit_free_exponent=free,
                  excluded=excluded, runs=rows,
                  rho_2d_from_counts=float(np.mean([row["n_released"] for row in sweep])
                                           * m_grain / (W_silo * FILL_WIDTHS * W_silo)))
    fit_note = (f"rho_2D = {rho:.3f} kg/m^2 measured on the settled fill (seed {seeds[0]}, "
                f"{bed['n_disks']} disks, solid fraction {bed['solid_fraction']:.3f}); d = "
                f"{d * 1e3:g} mm; window {t0:g}-{t1:g} s. {excl_note}.")
    if fit is not None:
        fit_note += (f" Fit over {fit['n_points']} runs at {fit['n_widths']} widths: C = "
                     f"{fit['C']:.3f} +- {fit['C_err']:.3f}, k = {fit['k']:.2f} +- "
                     f"{fit['k_err']:.2f}, R^2 = {fit['r2']:.4f}.")
        if free is not None:
            fit_note += f" With the exponent free: {free['exponent']:.2f} +- {free['exponent_err']:.2f}."
    else:
        fit_note += " Fewer than 3 orifice widths flowed: no fit."
    return [
        CheckResult(
            name="beverloo.k",
            title=f"2D Beverloo W = C rho_2D sqrt(g) (D - k d)^3/2 over D = "
                  f"{min(ratios):g}-{max(ratios):g} d: offset k",
            measured=None if fit is None else fit["k"], unit="d", band=K_BAND,
            reference=f"k of 1-2 diameters for 2D silos (the issue's range; {MANKOC})",
            details=common, plots=plots, notes=fit_note),
        CheckResult(
            name="beverloo.C",
            title="2D Beverloo discharge coefficient C (rho_2D = measured mass per area of the bed)",
            measured=None if fit is None else fit["C"], unit="", band=C_BAND,
            reference="free-fall-arch estimate C = 1 within a factor 2 (no published 2D C with "
                      "this rho_2D found); see beverloo.py",
            details=dict(fit=fit, rho_2d=rho), plots=plots[:1], notes=fit_note),
        CheckResult(
            name="beverloo.fill_height",
            title=f"Rate independent of the fill height: D = {HEIGHT_RATIO:g} d, fills of "
                  + ", ".join(f"{h:g}" for h in HEIGHTS) + " silo widths, same window",
            measured=spread, unit="(max-min)/mean", band=(0.0, HEIGHT_TOL),
            reference=f"rate constant once the fill exceeds about 1.2 silo widths ({MANKOC}, "
                      "Janssen saturation)",
            details=dict(heights=heights, window_s=list(HEIGHT_WINDOW), orifice_ratio=HEIGHT_RATIO,
                         solver=dataclasses.asdict(base.solver)),
            plots=plots[1:],
            notes=f"rates over {HEIGHT_WINDOW[0]:g}-{HEIGHT_WINDOW[1]:g} s, seeds "
                  f"{height_seeds}; fill heights are those at the gate's opening, "
                  "H_at_window_end_widths the bed height at the window's end (from the mass "
                  "discharged); per-height means: " + ", ".join(
                      f"{h} W: {v['mean']:.4f} kg/s" if v["mean"] is not None else f"{h} W: none"
                      for h, v in heights.items())),
    ]


# -- plots ------------------------------------------------------------------------------------

def _plot_rates(path: Path, rows, fit, *, rho, d, g) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    sweep = [r for r in rows if r["fill_widths"] == FILL_WIDTHS]
    ok = [r for r in sweep if r["rate"] is not None]
    bad = [r for r in sweep if r["rate"] is None]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    x = np.array([r["ratio"] for r in ok])
    y = np.array([r["rate"] for r in ok])
    a1.plot(x, y, "o", label="runs (steady rate)")
    if bad:
        a1.plot([r["ratio"] for r in bad], [0.0] * len(bad), "rx", label="clogged (excluded)")
    a2.plot(x, y ** (1 / EXPONENT), "o")
    if fit is not None:
        xs = np.linspace(fit["k"], max(x.max(), 1.0) * 1.05, 200)
        ys = beverloo_rate(xs * d, fit["C"], fit["k"], rho=rho, d=d, g=g)
        a1.plot(xs, ys, "-", label=f"fit C = {fit['C']:.2f}, k = {fit['k']:.2f}")
        a2.plot(xs, ys ** (1 / EXPONENT), "-", label="fit (straight: exponent 3/2)")
        a2.axvline(fit["k"], color="0.5", ls=":", label=f"k = {fit['k']:.2f}")
    a1.set_xlabel("orifice D / d")
    a1.set_ylabel("discharge rate W (kg/s)")
    a1.set_title("2D Beverloo: rate against orifice width")
    a2.set_xlabel("orifice D / d")
    a2.set_ylabel("W^(2/3)  (kg/s)^(2/3)")
    a2.set_title("linearised: crosses zero at D = k d")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    a2.set_xlim(left=0)
    a2.set_ylim(bottom=0)
    return save_figure(fig, path)


def _plot_heights(path: Path, results, rows, heights, *, window) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for row, r in zip(rows, results):
        if row["ratio"] != HEIGHT_RATIO or row["fill_widths"] not in HEIGHTS:
            continue
        t = r.series["discharge"]["t"]
        m = r.series["discharge"]["mass"]
        a1.plot(t, m, label=f"fill {row['fill_widths']:g} W, seed {row['seed']}")
    for t in window:
        a1.axvline(t, color="0.5", ls=":")
    a1.set_xlabel("time since opening (s)")
    a1.set_ylabel("discharged mass (kg)")
    a1.set_title(f"D = {HEIGHT_RATIO:g} d: discharge (window dotted)")
    a1.legend(fontsize=7)
    hs = [float(h) for h in heights]
    for h, v in zip(hs, heights.values()):
        a2.plot([h] * len(v["rates"]), v["rates"], "o", color="tab:blue", mfc="none")
    ms = [v["mean"] for v in heights.values()]
    if all(m is not None for m in ms):
        mean = float(np.mean(ms))
        a2.plot(hs, ms, "s-", color="tab:orange", label="mean")
        a2.axhspan(mean * (1 - HEIGHT_TOL / 2), mean * (1 + HEIGHT_TOL / 2), color="tab:green",
                   alpha=0.15, label="+-5% (10% spread band)")
    a2.set_xlabel("fill height at opening (silo widths)")
    a2.set_ylabel("rate over the window (kg/s)")
    a2.set_title("rate against fill height")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    return save_figure(fig, path)
