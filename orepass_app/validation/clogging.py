"""Clogging: the arching probability of a 2D orifice over many seeds, and Hambley's rule.

Silo (scenarios/validation/clog_silo.toml: 200 mm = 20 d wide, filled to 400 mm, 9-11 mm
disks, d = 10 mm the mean diameter). The orifice runs from about 2.5 to 6 d, N seeds each. A
clog is the arch detector's verdict (`RunResult.arched`: nothing discharged for
arch_window_s = 0.5 s while the bed is at rest); the flow lasts flow_time_s = 2 s, so every clog
that forms within t_obs = 1.5 s of the opening is seen. P(clog) is the fraction of seeds that
clogged within t_obs, with a Wilson score 95% interval.

Published behaviour.
- To, Lai & Pak (2001), "Jamming of granular flow in a two-dimensional hopper", PRL 86, 71
  (monodisperse metal disks): the jamming probability falls sharply with the opening, jamming
  being almost certain below about 3 diameters and rare above about 5-6 (the bands of the
  issue; the same authors' Physica A 315, 174 (2002) abstract: "a sharp decrease at some range
  of" the opening). Checks: P(clog) >= 0.8 at D/d = 3 (the top of the 2.5-3 range) and
  P(clog) <= 0.2 at the smallest D/d >= 5.5 tested. The measured value is the point estimate
  k/n: the Wilson interval is reported beside it, and a lower-bound rule would fail any
  sample of fewer than 16 seeds even if every seed clogged (the Wilson lower bound of 15/15 is
  0.796),
  so it would test the sample size, not the engine.
- Thomas & Durian (2015), "Fraction of clogging configurations sampled by granular hopper
  flow", PRL 114, 178001 (arXiv:1410.0933): the fraction F of flowing configurations that
  precede a clog decays "exponentially in hole width raised to the power of the system
  dimensionality", with no sharp clogging transition. In 2D the mean number of grains
  discharged before a clog is then <s> = 1/F ~ exp(c (D/d)^2). Our observable: with a constant
  clogging chance per grain that passes (the same model; Tang, Sagdiphour & Behringer 2009 found
  the survival time exponential in 2D hoppers), the maximum-likelihood <s> from runs that clog
  (s grains each) and runs that do not (censored at the grains passed by t_obs) is
  (all grains passed) / (number of clogs). Its log is fitted against (D/d)^2, weighted by the
  number of clogs behind each point (the relative error of <s> is about 1/sqrt(clogs)); the
  report gives c, the weighted R^2, and for comparison the residual of the power-law divergence
  <s> ~ (D_c - D)^-gamma of Zuriguel et al. 2005 (a sharp threshold D_c). Checks: c > 0 and
  R^2 >= 0.9. Every run starts from a settled, static fill, so s counts from the opening of the
  gate, not from the restart of a previous avalanche as in the experiments.

Ore pass (scenarios/validation/clog_pass.toml): the seed's pass shortened to 600 mm (same
120 mm width and 75.06 deg angle), the particle size varied at D/d = 2.5, 4 and 6, d = the
largest diameter (the seed's convention, 120 mm / d_max), the size range ratio 19/25 of gravel2,
and enough disks to fill it. P(arch) with Wilson intervals against Hambley (1987), "Design of
ore pass systems for underground mines", CIM Bulletin 80 (897), as tabulated e.g. by
mininglife.com: D/d > 5 "very low; almost certain flow", 3 < D/d < 5 "often; flow uncertain",
D/d < 3 "very high; almost certain no flow". Hambley's categories are words; the bands are
their translation with the same thresholds as the silo: "almost certain" = P >= 0.8 (no flow)
or P <= 0.2 (flow), "often; flow uncertain" = P(arch) in [0.2, 0.8].
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..engine.geometry import check_scenario_geometry, sizes_as_diameters
from ..runs.executors import Job
from ..engine.scenario import Scenario, load_scenario, mm
from ..shipped import SCENARIO_DIR
from .base import CheckResult, Context
from .plots import save_figure
from .beverloo import fill_count, mass_at, mean_diameter, mean_grain_mass

SILO = SCENARIO_DIR / "validation" / "clog_silo.toml"
PASS = SCENARIO_DIR / "validation" / "clog_pass.toml"
QUICK_RATIOS = (3.0, 3.5, 4.0, 4.5, 5.5)
FULL_RATIOS = (2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0)
QUICK_SEEDS, FULL_SEEDS = 8, 30
HAMBLEY_RATIOS = (2.5, 4.0, 6.0)
HAMBLEY_QUICK_SEEDS, HAMBLEY_FULL_SEEDS = 8, 30
HAMBLEY_SIZE_RATIO = 19.0 / 25.0              # d_min / d_max of gravel2
PASS_PACKING_GUESS, PASS_OVERFILL = 0.80, 1.3  # only to choose the count (the excess is trimmed)
Z95 = 1.959963984540054
ALMOST_CERTAIN = 0.8                          # P >= 0.8: "almost certain"; P <= 0.2: "rare"
TO_LAI_PAK = "To, Lai & Pak 2001, PRL 86:71 (2D hopper, disks)"
THOMAS_DURIAN = "Thomas & Durian 2015, PRL 114:178001 (arXiv:1410.0933)"
HAMBLEY = "Hambley 1987, CIM Bulletin 80(897): interlocking arches vs D/d"


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion k/n (95% by default)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


# -- scenarios -------------------------------------------------------------------------------

def silo_case(base: Scenario, ratio: float) -> Scenario:
    d_mm = mean_diameter(base) * 1e3
    sc = base.with_overrides(geometry=dict(orifice_mm=ratio * d_mm),
                             particles=dict(count=fill_count(base, base.geometry.rise_mm)))
    check_scenario_geometry(sc)
    return dataclasses.replace(sc, name=f"{base.name}_D{ratio:g}d")


def pass_case(base: Scenario, ratio: float) -> Scenario:
    """The short pass with disks of largest diameter width / ratio (the seed's D/d)."""
    g = base.geometry
    d_max = g.width_mm / ratio
    d_min = d_max * HAMBLEY_SIZE_RATIO
    disk_area = math.pi / 4.0 * (d_min ** 2 + d_min * d_max + d_max ** 2) / 3.0
    count = int(math.ceil(PASS_OVERFILL * g.width_mm * g.rise_mm * PASS_PACKING_GUESS / disk_area))
    sc = base.with_overrides(particles=dict(size_min_mm=d_min, size_max_mm=d_max, count=count,
                                            size_is="diameter"))
    check_scenario_geometry(sc)
    return dataclasses.replace(sc, name=f"{base.name}_Dd{ratio:g}")


# -- statistics ------------------------------------------------------------------------------

def clog_time(result) -> float | None:
    """Time of the last discharge before a clog (s after opening), None if it did not clog."""
    if not result.arched:
        return None
    t = np.asarray(result.series["discharge"]["t"], float)
    m = np.asarray(result.series["discharge"]["mass"], float)
    grew = np.nonzero(np.diff(m) > 0)[0]
    return float(t[grew[-1] + 1]) if len(grew) else 0.0


def clog_stats(results, sc: Scenario, t_obs: float) -> dict:
    """P(clog within t_obs) with its Wilson interval, and the grains passed before a clog.

    <s> is the maximum-likelihood mean of a geometric (constant chance per grain) number of
    grains before a clog, with runs that did not clog censored at the grains passed by t_obs:
    (all grains passed) / (clogs). Its 95% interval is the Poisson (chi-square) one.
    """
    from scipy.stats import chi2

    m_grain = mean_grain_mass(sc)
    n = len(results)
    clogged = [r for r in results if r.arched]
    k = len(clogged)
    s_clog = [r.discharged_mass / m_grain for r in clogged]
    s_free = [mass_at(r, t_obs) / m_grain for r in results if not r.arched]
    exposure = float(sum(s_clog) + sum(s_free))
    lo, hi = wilson_interval(k, n)
    out = dict(n=n, clogs=k, p=k / n if n else None, ci95=[lo, hi],
               s_before_clog=[round(s, 1) for s in s_clog],
               s_median=float(np.median(s_clog)) if s_clog else None,
               grains_passed_unclogged=[round(s, 1) for s in s_free],
               exposure_grains=exposure,
               clog_times_s=[clog_time(r) for r in clogged],
               end_reasons=sorted({r.end_reason for r in results}),
               mean_grain_mass_kg=m_grain)
    if k:
        out["mean_s"] = exposure / k
        out["mean_s_ci95"] = [2 * exposure / chi2.ppf(0.975, 2 * k + 2),
                              2 * exposure / chi2.ppf(0.025, 2 * k)]
    else:
        out["mean_s"] = None
        out["mean_s_lower95"] = exposure / -math.log(0.05)   # no clog in `exposure` grains
    return out


def fit_thomas_durian(ratios, stats: list[dict]) -> dict | None:
    """ln <s> = a + c (D/d)^2, weighted by the clogs behind each <s>; and a threshold form."""
    pts = [(r, s["mean_s"], s["clogs"]) for r, s in zip(ratios, stats)
           if s["mean_s"] is not None and s["mean_s"] > 0]
    if len(pts) < 3:
        return None
    x = np.array([p[0] for p in pts], float)
    y = np.log([p[1] for p in pts])
    w = np.sqrt([p[2] for p in pts])                       # 1 / sigma(ln <s>)
    (c, a), cov = np.polyfit(x ** 2, y, 1, w=w, cov="unscaled")
    pred = a + c * x ** 2
    ybar = np.average(y, weights=w ** 2)
    ss_res = float((w ** 2 * (y - pred) ** 2).sum())
    ss_tot = float((w ** 2 * (y - ybar) ** 2).sum())
    out = dict(c=float(c), c_err=float(math.sqrt(cov[0, 0])), a=float(a),
               r2=1.0 - ss_res / ss_tot if ss_tot > 0 else None, weighted_ss_res=ss_res,
               ratios=x.tolist(), ln_mean_s=y.tolist(), weights=w.tolist())
    out["threshold_form"] = _fit_threshold(x, y, w)
    return out


def _fit_threshold(x, y, w) -> dict | None:
    """ln <s> = A - gamma ln(Dc/d - D/d) (Zuriguel et al. 2005), Dc above every clogging D."""
    from scipy.optimize import curve_fit

    if len(x) < 4:
        return None

    def f(xx, A, gamma, xc):
        return A - gamma * np.log(np.clip(xc - xx, 1e-9, None))

    try:
        popt, _ = curve_fit(f, x, y, p0=(y.min(), 1.0, x.max() + 1.0), sigma=1 / w,
                            bounds=([-50, 0.0, x.max() + 1e-3], [50, 50, x.max() + 50]),
                            maxfev=20000)
    except (RuntimeError, ValueError):
        return None
    ss = float((w ** 2 * (y - f(x, *popt)) ** 2).sum())
    return dict(A=float(popt[0]), gamma=float(popt[1]), Dc_over_d=float(popt[2]),
                weighted_ss_res=ss)


# -- the check -----------------------------------------------------------------------------------

def run(ctx: Context) -> list[CheckResult]:
    silo, pass_ = load_scenario(SILO), load_scenario(PASS)
    ratios = QUICK_RATIOS if ctx.quick else FULL_RATIOS
    seeds = range(1, (QUICK_SEEDS if ctx.quick else FULL_SEEDS) + 1)
    hseeds = range(1, (HAMBLEY_QUICK_SEEDS if ctx.quick else HAMBLEY_FULL_SEEDS) + 1)
    jobs, keys = [], []
    for ratio in sorted(ratios, reverse=True):            # flowing runs (the costliest) first
        sc = silo_case(silo, ratio)
        for seed in seeds:
            jobs.append(Job(sc, seed))
            keys.append(("silo", ratio))
    for ratio in sorted(HAMBLEY_RATIOS, reverse=True):
        sc = pass_case(pass_, ratio)
        for seed in hseeds:
            jobs.append(Job(sc, seed))
            keys.append(("pass", ratio))
    ctx.say(f"clogging: {len(jobs)} runs ({len(ratios)} silo orifices x {len(seeds)} seeds, "
            f"{len(HAMBLEY_RATIOS)} pass sizes x {len(hseeds)} seeds)")
    results = ctx.run_jobs(jobs, "clogging")
    groups: dict[tuple, list] = {}
    for key, r in zip(keys, results):
        groups.setdefault(key, []).append(r)

    t_obs = silo.procedure.flow_time_s - silo.procedure.arch_window_s
    silo_stats = [clog_stats(groups[("silo", q)], silo_case(silo, q), t_obs) for q in ratios]
    for q, s in zip(ratios, silo_stats):
        s["ratio"] = q
    td = fit_thomas_durian(ratios, silo_stats)
    table = {f"{q:g}": dict(p=s["p"], ci95=[round(v, 3) for v in s["ci95"]],
                            clogs=s["clogs"], n=s["n"], mean_s=s["mean_s"])
             for q, s in zip(ratios, silo_stats)}
    common = dict(solver=dataclasses.asdict(silo.solver), t_obs_s=t_obs,
                  mean_diameter_m=mean_diameter(silo),
                  silo_width_m=mm(silo.geometry.width_mm),
                  fill_height_m=mm(silo.geometry.rise_mm), seeds=len(seeds),
                  table=table, per_ratio=silo_stats, thomas_durian=td)
    out_dir = Path(ctx.out_dir)
    silo_plot = _plot_silo(out_dir / "clogging_silo.png", ratios, silo_stats, td)

    small = [q for q in ratios if 2.5 <= q <= 3.0]
    large = [q for q in ratios if q >= 5.5]
    q_small = max(small) if small else None
    q_large = min(large) if large else None
    by_q = dict(zip(ratios, silo_stats))
    table_txt = "; ".join(f"D/d {q:g}: {s['clogs']}/{s['n']} = {s['p']:.2f} "
                          f"[{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}]"
                          for q, s in zip(ratios, silo_stats))
    results_out = [
        CheckResult(
            name="clogging.small_orifice",
            title=f"Silo P(clog within {t_obs:g} s) at D/d = {q_small:g} (seeds: "
                  f"{len(seeds)}) is at least 0.8",
            measured=None if q_small is None else by_q[q_small]["p"], unit="(fraction)",
            band=(ALMOST_CERTAIN, 1.0),
            reference=f"jamming almost certain below about 3 d ({TO_LAI_PAK})",
            details=common, plots=[silo_plot],
            notes=f"point estimate k/n; Wilson 95% intervals: {table_txt}"),
        CheckResult(
            name="clogging.large_orifice",
            title=f"Silo P(clog within {t_obs:g} s) at D/d = {q_large:g} is at most 0.2",
            measured=None if q_large is None else by_q[q_large]["p"], unit="(fraction)",
            band=(0.0, 1.0 - ALMOST_CERTAIN),
            reference=f"jamming rare above about 5-6 d ({TO_LAI_PAK})",
            details=dict(table=table, t_obs_s=t_obs), plots=[silo_plot],
            notes=f"point estimate k/n; {table_txt}"),
    ]
    td_note = ("fewer than 3 orifices clogged at least once: no fit" if td is None else
               f"ln<s> = {td['a']:.2f} + c (D/d)^2 over D/d = "
               f"{', '.join(f'{q:g}' for q in td['ratios'])}: c = {td['c']:.3f} +- "
               f"{td['c_err']:.3f}, weighted R^2 = {td['r2']:.3f}"
               + ("" if not td.get("threshold_form") else
                  f"; threshold form (Dc - D)^-gamma: Dc/d = "
                  f"{td['threshold_form']['Dc_over_d']:.2f}, gamma = "
                  f"{td['threshold_form']['gamma']:.2f}, weighted SS "
                  f"{td['threshold_form']['weighted_ss_res']:.3g} vs "
                  f"{td['weighted_ss_res']:.3g} for exp(c (D/d)^2)"))
    results_out += [
        CheckResult(
            name="clogging.thomas_durian_c",
            title="Mean grains before a clog grow as exp(c (D/d)^2): c > 0",
            measured=None if td is None else td["c"], unit="", band=(0.0, math.inf),
            reference=f"{THOMAS_DURIAN}: F ~ exp(-c (D/d)^dim), no sharp threshold",
            details=dict(thomas_durian=td, per_ratio=[{k: s[k] for k in (
                "ratio", "clogs", "n", "mean_s", "exposure_grains", "s_median")}
                for s in silo_stats]),
            plots=[silo_plot], notes=td_note),
        CheckResult(
            name="clogging.thomas_durian_fit",
            title="ln <s> is straight in (D/d)^2 (weighted R^2 >= 0.9)",
            measured=None if td is None else td["r2"], unit="(R^2)", band=(0.9, 1.0),
            reference=f"{THOMAS_DURIAN}", details=dict(thomas_durian=td), plots=[silo_plot],
            notes=td_note),
    ]

    # Hambley: the short ore pass
    hstats = {}
    for q in HAMBLEY_RATIOS:
        rs = groups[("pass", q)]
        k = sum(r.arched for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        sc = pass_case(pass_, q)
        d0, d1 = sizes_as_diameters(sc.particles)
        hstats[f"{q:g}"] = dict(
            ratio=q, n=len(rs), arched=k, p=k / len(rs), ci95=[lo, hi],
            d_max_mm=d1 * 1e3, d_min_mm=d0 * 1e3, count_generated=sc.particles.count,
            n_in_pass=[r.n_particles for r in rs],
            arched_without_spanning_chain=sum(r.arched and not r.arch for r in rs),
            arch_heights_m=[round(r.arch["height"], 3) for r in rs if r.arched and r.arch],
            end_reasons={e: sum(r.end_reason == e for r in rs)
                         for e in sorted({r.end_reason for r in rs})},
            flow_time_s=[round(r.flow_time, 2) for r in rs])
    hplot = _plot_hambley(out_dir / "clogging_hambley.png", hstats)
    bands = {2.5: ((ALMOST_CERTAIN, 1.0), "D/d < 3: very high, almost certain no flow"),
             4.0: ((1 - ALMOST_CERTAIN, ALMOST_CERTAIN), "3 < D/d < 5: often, flow uncertain"),
             6.0: ((0.0, 1 - ALMOST_CERTAIN), "D/d > 5: very low, almost certain flow")}
    htxt = "; ".join(f"D/d {v['ratio']:g}: {v['arched']}/{v['n']} = {v['p']:.2f} "
                     f"[{v['ci95'][0]:.2f}, {v['ci95'][1]:.2f}]" for v in hstats.values())
    for q in HAMBLEY_RATIOS:
        band, words = bands[q]
        v = hstats[f"{q:g}"]
        results_out.append(CheckResult(
            name=f"clogging.hambley_{q:g}",
            title=f"Short seed pass (0.6 m, 75.06 deg, 120 mm), D/d = {q:g} "
                  f"(d = largest size {v['d_max_mm']:.1f} mm): P(arch) in Hambley's band",
            measured=v["p"], unit="(fraction arched)", band=band,
            reference=f"{HAMBLEY}: {words} (band: the words as probabilities, see clogging.py)",
            details=dict(hambley=hstats, solver=dataclasses.asdict(pass_.solver),
                         pass_rise_m=mm(pass_.geometry.rise_mm),
                         pass_run_m=mm(pass_.geometry.run_mm)),
            plots=[hplot], notes=f"point estimate; Wilson 95%: {htxt}"))
    return results_out


# -- plots ------------------------------------------------------------------------------------

def _plot_silo(path: Path, ratios, stats, td) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    p = np.array([s["p"] for s in stats])
    lo = np.array([s["ci95"][0] for s in stats])
    hi = np.array([s["ci95"][1] for s in stats])
    a1.errorbar(ratios, p, yerr=[p - lo, hi - p], fmt="o-", capsize=3,
                label="P(clog), Wilson 95%")
    a1.fill_between([min(ratios) - 0.3, 3.0], ALMOST_CERTAIN, 1.0, color="tab:red", alpha=0.12,
                    label="To et al.: almost certain < 3 d")
    a1.fill_between([5.5, max(max(ratios), 5.5) + 0.3], 0.0, 1 - ALMOST_CERTAIN,
                    color="tab:green", alpha=0.15, label="rare above 5-6 d")
    a1.set_ylim(-0.02, 1.02)
    a1.set_xlabel("orifice D / d")
    a1.set_ylabel("fraction of seeds clogged")
    a1.set_title("2D silo: clogging probability")
    a1.legend(fontsize=7)
    xs = [q for q, s in zip(ratios, stats) if s["mean_s"]]
    ys = [s["mean_s"] for s in stats if s["mean_s"]]
    if xs:
        err = np.array([[s["mean_s"] - s["mean_s_ci95"][0], s["mean_s_ci95"][1] - s["mean_s"]]
                        for s in stats if s["mean_s"]]).T
        a2.errorbar(np.square(xs), ys, yerr=err, fmt="o", capsize=3, label="<s> (MLE, 95%)")
    lows = [(q, s["mean_s_lower95"]) for q, s in zip(ratios, stats) if s["mean_s"] is None]
    if lows:
        a2.plot([q * q for q, _ in lows], [v for _, v in lows], "^", color="tab:gray",
                label="no clog: 95% lower bound")
    if td is not None:
        xx = np.linspace(min(td["ratios"]) ** 2, max(ratios) ** 2, 100)
        a2.plot(xx, np.exp(td["a"] + td["c"] * xx), "-",
                label=f"exp fit c = {td['c']:.3f}, R^2 = {td['r2']:.2f}")
    a2.set_yscale("log")
    a2.set_xlabel("(D / d)^2")
    a2.set_ylabel("grains discharged before a clog")
    a2.set_title("Thomas & Durian form")
    a2.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    return save_figure(fig, path)


def _plot_hambley(path: Path, hstats: dict) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    q = np.array([v["ratio"] for v in hstats.values()])
    p = np.array([v["p"] for v in hstats.values()])
    lo = np.array([v["ci95"][0] for v in hstats.values()])
    hi = np.array([v["ci95"][1] for v in hstats.values()])
    ax.fill_between([1.5, 3.0], ALMOST_CERTAIN, 1.0, color="tab:red", alpha=0.12,
                    label="Hambley: no flow (< 3)")
    ax.fill_between([3.0, 5.0], 1 - ALMOST_CERTAIN, ALMOST_CERTAIN, color="tab:orange",
                    alpha=0.12, label="often (3-5)")
    ax.fill_between([5.0, 7.0], 0.0, 1 - ALMOST_CERTAIN, color="tab:green", alpha=0.15,
                    label="flow (> 5)")
    ax.errorbar(q, p, yerr=[p - lo, hi - p], fmt="o", capsize=4, color="k",
                label="short seed pass, Wilson 95%")
    ax.set_xlim(1.5, 7.0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("D / d (120 mm / largest size)")
    ax.set_ylabel("fraction of seeds arched")
    ax.set_title("Ore pass interlocking arches vs Hambley (1987)")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)
