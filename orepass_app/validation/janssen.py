"""Janssen: the load on the base of a vertical column saturates with the fill height.

Janssen (1895; English translation and comment: Sperl, Granular Matter 2006,
arXiv:cond-mat/0511618) balanced a horizontal slice of a column whose walls carry part of the
weight by friction. In a 2D slot of width D with wall friction mu_w on both walls and a
horizontal-to-vertical stress ratio K, the base force (per unit depth) of a column of height H is

    F(H) = rho_b g D lambda (1 - exp(-H / lambda)),   lambda = D / (2 mu_w K),

so with W = rho_b g D H the weight of the column, F / W = (lambda / H) (1 - exp(-H / lambda)):
1 (hydrostatic) for a low fill, lambda / H once the column is a few lambda tall. Janssen assumes
a uniform vertical stress across the slot, a constant K and wall friction mobilised to mu_w.

The check fills a vertical pass (scenarios/validation/janssen_column.toml, D = 18 disk
diameters) with several particle counts (H from about 0.5 D to 5 D), settles each fill with the
gate closed (engine.simulation.Simulation.settle: fill damping on), turns the damping off and lowers the
gate at 5 mm/s (quasi-static: v / sqrt(g d) = 0.016), so that the column slides down the walls
and their friction is mobilised, as in the piston protocols of experiments and DEM studies of
the Janssen column (e.g. "Discrete element simulations of floor pressure due to a granular
material", web.njit.edu/~sac3/Granular.html: "in order to activate frictional forces at the
wall contacts either the piston (or equivalently the cylinder wall) is slowly displaced"). With
the gate at rest the base load of a poured rigid-disk column is set by its history and can even
exceed the weight (the "reverse Janssen effect" of arXiv:2408.09927); that is why the gate moves.

Measured, time-averaged over 0.2 s (500 samples of the contact impulses):
- F / W on the gate for each fill (W from the World's masses; H = 2 x the height of the mass
  centre above the gate face), fitted with Janssen's curve (one parameter, lambda);
- K = D / (2 mu_w lambda) with the scenario's mu_w (how experiments report K);
- the base load fraction at the highest fill (saturation: the walls carry the rest);
- K measured directly as a stress ratio: sum of wall normal forces over 2/D times the height
  integral of the vertical load carried across each horizontal section (weight above minus the
  wall friction above), and the wall friction actually mobilised, sum F_t / sum F_n.

The band K in [0.3, 0.8]: Janssen's K lies between the active (Rankine 1857) value
(1 - sin phi) / (1 + sin phi) and the at-rest (Jaky 1944) value 1 - sin phi (see e.g.
Pipatpongsa et al., J. Applied Mechanics JSCE 12, 2009, on Jaky's relation), which for the
internal friction angles of frictional disk packings (phi of 20 to 30 deg) span 0.33 to 0.66.
Experiments confirm Janssen's description in cylinders (Cambau et al., arXiv:1308.5833).

What pymunk gives (default solver, dt 0.4 ms and 10 iterations; seeds 1-3): lambda = 1.75 D
(quick) to 2.0 D (full), so K = 0.41 to 0.36 with mu_w = 0.7, inside the band; but the walls
mobilise only 0.22-0.27 of their 0.7 (a quarter to a third of the wall contacts slide, the
other disks roll along the walls: pymunk has no rolling resistance), and the stress ratio
measured directly is 0.94, outside the band. Janssen's slice balance holds with the friction
actually carried: D / (2 lambda) = 0.25-0.29 against mu_mobilised K_stress = 0.21-0.25. The
rolling_resistance effect (mu_r 0.1 or 0.3) changes neither much (mobilisation 0.37-0.40,
K_stress 0.89). With rotation locked (full mode, diagnosis only) the walls mobilise about 90% of
mu_w. So the K from the fit is in the band for a reason Janssen did not assume; the check
reports both numbers. The tallest fill (5.6 D, full mode) is not converged at 10 iterations:
with 20 its F/W falls from 0.43 to 0.31 and its wall mobilisation rises from 0.23 to 0.38 of
mu_w (dt 0.2 ms with 10 or 20 iterations agrees with the 20-iteration value); full mode
reports this in janssen.saturation.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, asdict
from pathlib import Path

import numpy as np
import pymunk

from ..engine.scenario import Scenario, load_scenario
from ..shipped import SCENARIO_DIR
from ..engine.simulation import Simulation
from ..runs.executors import pool_map
from .base import CheckResult, Context
from .plots import save_figure

SCENARIO = SCENARIO_DIR / "validation" / "janssen_column.toml"
QUICK_COUNTS = (150, 400, 800, 1500)
FULL_COUNTS = (150, 250, 400, 600, 800, 1000, 1250, 1500, 1800)
QUICK_SEEDS = (1, 2)
FULL_SEEDS = (1, 2, 3)
GATE_SPEED = 0.005        # m/s, gate lowered to mobilise the wall friction
MOBILISE_S = 0.1          # s of gate motion before measuring
MEASURE_S = 0.2           # s averaged
SAMPLE_EVERY = 10         # steps between contact reads
PACKING = 0.8             # 2D packing fraction used only to size the pass for a count
K_BAND = (0.3, 0.8)
SATURATION_BAND = (0.0, 0.5)
SIDE_WALLS = ("left", "right", "box_left", "box_right")


def column_scenario(count: int, base: Scenario | None = None) -> Scenario:
    """The Janssen pass with `count` disks, its rise just above their settled height."""
    base = base or load_scenario(SCENARIO)
    if base.geometry.run_mm != 0:
        raise ValueError("the Janssen column needs vertical walls (geometry.run_mm = 0)")
    p = base.particles
    k = 2.0 if p.size_is == "radius" else 1.0
    a, b = k * p.size_min_mm, k * p.size_max_mm
    area = count * math.pi / 4 * (a * a + a * b + b * b) / 3          # mm^2, mean d^2
    rise = max(50.0, 1.1 * area / (PACKING * base.geometry.width_mm))
    return base.with_overrides(geometry={"rise_mm": rise}, particles={"count": count})


@dataclass
class Column:
    """One settled column, its loads time-averaged while the gate moves down."""

    count: int
    seed: int
    D: float                 # m
    H: float                 # m, 2 x mass-centre height above the gate face
    weight: float            # N, sum of m g
    base: float              # N, vertical force on the gate
    side: float              # N, vertical (friction) force on the side walls
    side_normal: float       # N, sum of the side walls' normal forces
    vertical_integral: float  # N m, height integral of the vertical load across sections
    mu_wall: float           # the scenario's wall friction
    sliding_share: float     # share of wall contacts at the Coulomb limit (>= 0.98 mu_w F_n)
    max_ratio: float         # largest |F_t| / (mu_w F_n) of any wall contact (Coulomb: <= 1)
    locked: bool
    settle_converged: bool
    wall_time: float

    @property
    def fraction(self) -> float:
        return self.base / self.weight

    @property
    def mu_mobilised(self) -> float:
        return self.side / self.side_normal if self.side_normal > 0 else math.nan

    @property
    def K_stress(self) -> float:
        """Mean wall normal stress over mean vertical stress: N_total D / (2 int F_v dy)."""
        return self.side_normal * self.D / (2 * self.vertical_integral)

    @property
    def balance(self) -> float:
        return (self.base + self.side) / self.weight


def _vertical_integral(world, st, c, F, side, y0: float, grid: int = 200) -> float:
    """Integral over height of the vertical load carried across each horizontal section."""
    y = st.pos[:, 1] - y0
    ys = np.linspace(0.0, float(y.max()), grid)
    w = world.scenario.solver.gravity * world.mass[st.pid]
    order = np.argsort(y)
    above_w = np.concatenate([np.cumsum(w[order][::-1])[::-1], [0.0]])
    weight_above = above_w[np.searchsorted(y[order], ys)]
    yc = c.point[side, 1] - y0
    o2 = np.argsort(yc)
    above_f = np.concatenate([np.cumsum(F[side, 1][o2][::-1])[::-1], [0.0]])
    friction_above = above_f[np.searchsorted(yc[o2], ys)]
    fv = weight_above - friction_above
    return float(np.sum(0.5 * (fv[1:] + fv[:-1]) * np.diff(ys)))


def measure_column(scenario: Scenario, seed: int, lock_rotation: bool = False) -> Column:
    """Settle, lower the gate slowly, time-average the loads on gate and side walls."""
    import time

    t0 = time.perf_counter()
    sim = Simulation(scenario, seed)
    info = sim.settle()
    world = sim.world
    world.set_damping(1.0)
    if lock_rotation:
        world.lock_rotation()
        for pid in range(len(world.radius)):
            world.body(pid).angular_velocity = 0.0
    gate_body, _ = world.wall("gate")
    gate_body.body_type = pymunk.Body.KINEMATIC
    gate_body.velocity = (0.0, -GATE_SPEED)
    gate = world.wall_code("gate")
    sides = [world.wall_code(n) for n in SIDE_WALLS if world.has_wall(n)]
    for _ in range(int(round(MOBILISE_S / world.dt))):
        world.step()
    mu_w = scenario.material.friction_wall
    base = side = normal = vint = 0.0
    n = n_wall = n_sliding = 0
    max_ratio = 0.0
    for k in range(int(round(MEASURE_S / world.dt))):
        world.step()
        if k % SAMPLE_EVERY:
            continue
        c = world.read_contacts()
        st = world.read_state()
        F = c.impulse / world.dt
        on_side = np.isin(c.b, sides)
        base += F[c.b == gate, 1].sum()
        side += F[on_side, 1].sum()
        normal += np.abs(F[on_side, 0]).sum()
        vint += _vertical_integral(world, st, c, F, on_side, gate_body.position.y)
        fn, ft = np.abs(F[on_side, 0]), np.abs(F[on_side, 1])
        loaded = fn > 0
        ratio = (ft[loaded] / (mu_w * fn[loaded]) if mu_w > 0     # frictionless walls: no
                 else np.zeros(0))                                 # Coulomb ratio to report
        n_wall += len(ratio)
        n_sliding += int((ratio >= 0.98).sum())
        max_ratio = max(max_ratio, float(ratio.max(initial=0.0)))
        n += 1
    st = world.read_state()
    m = world.mass[st.pid]
    y_cm = float((m * st.pos[:, 1]).sum() / m.sum()) - gate_body.position.y
    return Column(count=scenario.particles.count, seed=seed, D=sim.geom.width, H=2 * y_cm,
                  weight=float(m.sum()) * scenario.solver.gravity, base=float(base / n),
                  side=float(side / n), side_normal=float(normal / n),
                  vertical_integral=float(vint / n),
                  mu_wall=mu_w, sliding_share=n_sliding / max(1, n_wall),
                  max_ratio=max_ratio, locked=lock_rotation,
                  settle_converged=bool(info["converged"]),
                  wall_time=time.perf_counter() - t0)


def _job(args) -> Column:
    count, seed, locked, base = args
    return measure_column(column_scenario(count, base), seed, locked)


def measure_columns(counts, seeds, lock_rotation: bool = False, workers: int = 1,
                    base: Scenario | None = None) -> list[Column]:
    """All (count, seed) columns, in parallel processes when workers > 1. `base` replaces
    the shipped janssen_column scenario (e.g. with an effect added)."""
    base = base or load_scenario(SCENARIO)
    jobs = sorted(((c, s, lock_rotation, base) for c in counts for s in seeds),
                  key=lambda j: (-j[0], j[1]))
    out = pool_map(_job, jobs, workers)
    return sorted(out, key=lambda c: (c.count, c.seed))


# -- Janssen's law --------------------------------------------------------------------------

def janssen_fraction(H, lam):
    """Base load over column weight: (lambda / H) (1 - exp(-H / lambda))."""
    H = np.asarray(H, float)
    return lam / H * -np.expm1(-H / lam)


def fit_length(H, fraction) -> tuple[float, float]:
    """Least-squares Janssen length lambda (m) and its one-sigma error from F/W vs H."""
    from scipy.optimize import curve_fit

    H, f = np.asarray(H, float), np.asarray(fraction, float)
    p, cov = curve_fit(janssen_fraction, H, f, p0=[float(np.median(H))],
                       bounds=(1e-6, 1e3))
    return float(p[0]), float(math.sqrt(cov[0, 0])) if np.isfinite(cov[0, 0]) else math.nan


def janssen_K(lam: float, D: float, mu_w: float) -> float:
    return D / (2 * mu_w * lam)


def marginal_fractions(columns: list[Column]) -> tuple[np.ndarray, np.ndarray]:
    """Share of each added layer's weight that reaches the base, dF/dW between successive
    fills (seed-averaged; the first interval starts from the empty pass), at the mid-heights:
    1 throughout for a liquid, exp(-H / lambda) for Janssen."""
    counts = sorted({c.count for c in columns})
    F = np.array([0.0] + [np.mean([c.base for c in columns if c.count == k]) for k in counts])
    W = np.array([0.0] + [np.mean([c.weight for c in columns if c.count == k])
                          for k in counts])
    H = np.array([0.0] + [np.mean([c.H for c in columns if c.count == k]) for k in counts])
    return 0.5 * (H[1:] + H[:-1]), np.diff(F) / np.diff(W)


def analyse(columns: list[Column]) -> dict:
    """The fit and every number the check reports, from measured columns."""
    H = np.array([c.H for c in columns])
    f = np.array([c.fraction for c in columns])
    D, mu_w = columns[0].D, columns[0].mu_wall
    lam, lam_err = fit_length(H, f)
    top = max(c.count for c in columns)
    high = [c for c in columns if c.count == top]
    w_side = np.array([c.side_normal for c in columns])
    mu_mob = float(sum(c.side for c in columns) / w_side.sum())
    K_stress = float(np.average([c.K_stress for c in columns], weights=H))
    h_mid, marginal = marginal_fractions(columns)
    return dict(
        D=D, mu_wall=mu_w, lam=lam, lam_err=lam_err, lam_over_D=lam / D,
        K=janssen_K(lam, D, mu_w),
        K_err=janssen_K(lam, D, mu_w) * lam_err / lam,
        K_mobilised=janssen_K(lam, D, mu_mob), mu_mobilised=mu_mob,
        mobilisation=mu_mob / mu_w, K_stress=K_stress,
        sliding_share=float(np.mean([c.sliding_share for c in columns])),
        max_coulomb_ratio=float(max(c.max_ratio for c in columns)),
        saturation=float(np.mean([c.fraction for c in high])),
        H_top_over_D=float(np.mean([c.H for c in high])) / D,
        fit_rms=float(np.sqrt(np.mean((f - janssen_fraction(H, lam)) ** 2))),
        marginal_H_over_D=(h_mid / D).tolist(), marginal=marginal.tolist(),
        marginal_drop=float(marginal[0] / marginal[-1]) if marginal[-1] > 0 else math.inf,
        balance=[float(c.balance) for c in columns],
        columns=[dict(asdict(c), fraction=c.fraction, H_over_D=c.H / D,
                      mu_mobilised=c.mu_mobilised, K_stress=c.K_stress) for c in columns])


def solver_check(columns: list[dict], again: list[Column], iterations: int) -> dict:
    """Seed-averaged F/W and wall mobilisation of the refilled counts, at both settings."""
    counts = sorted({c.count for c in again})

    def mean(rows, key, k):
        return float(np.mean([r[key] for r in rows if r["count"] == k]))

    redo = [dict(asdict(c), fraction=c.fraction, mobilisation=c.mu_mobilised / c.mu_wall)
            for c in again]
    base = [dict(c, mobilisation=c["mu_mobilised"] / c["mu_wall"]) for c in columns]
    return dict(iterations=iterations, counts=counts,
                H_over_D=[mean(redo, "H", k) / again[0].D for k in counts],
                fraction=[mean(base, "fraction", k) for k in counts],
                fraction_doubled=[mean(redo, "fraction", k) for k in counts],
                mobilisation=[mean(base, "mobilisation", k) for k in counts],
                mobilisation_doubled=[mean(redo, "mobilisation", k) for k in counts])


# -- the check ------------------------------------------------------------------------------

REF_K = ("Janssen 1895 (transl. Sperl 2006, arXiv:cond-mat/0511618): lambda = D / (2 mu_w K); "
         "K between Rankine's active (1 - sin phi)/(1 + sin phi) and Jaky's 1 - sin phi for "
         "phi = 20-30 deg")


def run(ctx: Context) -> list[CheckResult]:
    counts, seeds = (QUICK_COUNTS, QUICK_SEEDS) if ctx.quick else (FULL_COUNTS, FULL_SEEDS)
    workers = max(1, min(ctx.workers, os.cpu_count() or 1))
    ctx.say(f"janssen: {len(counts) * len(seeds)} columns, H up to about 5 D")
    a = analyse(measure_columns(counts, seeds, workers=workers))
    locked = None
    solver_note = ""
    if not ctx.quick:
        base = load_scenario(SCENARIO)
        finer = base.with_overrides(solver={"iterations": 2 * base.solver.iterations})
        ctx.say("janssen: the two tallest fills again with twice the solver iterations")
        top = sorted(counts)[-2:]
        again = measure_columns(top, seeds, workers=workers, base=finer)
        a["iterations_doubled"] = solver_check(a["columns"], again, finer.solver.iterations)
        d = a["iterations_doubled"]
        solver_note = (f"; with {d['iterations']} solver iterations instead of "
                       f"{base.solver.iterations} the tallest fill's F/W is "
                       f"{d['fraction_doubled'][-1]:.2f} (defaults {d['fraction'][-1]:.2f}), "
                       f"its wall mobilisation {d['mobilisation_doubled'][-1]:.2f} "
                       f"({d['mobilisation'][-1]:.2f})")
        ctx.say("janssen: all fills with rotation locked (no rolling at the walls), "
                "twice the iterations")
        locked = analyse(measure_columns(counts, seeds[:1], lock_rotation=True,
                                         workers=workers, base=finer))
        a["rotation_locked"] = {k: v for k, v in locked.items() if k != "columns"}
    plots = []
    try:
        plots = [plot(a, locked, Path(ctx.out_dir) / "janssen.png")]
    except ImportError:
        pass
    why = (f"wall friction mobilised: {a['mu_mobilised']:.2f} of mu_w = {a['mu_wall']:g} "
           f"({100 * a['mobilisation']:.0f}%): only {100 * a['sliding_share']:.0f}% of the wall "
           f"contacts slide, the other disks roll along the walls (no rolling resistance)")
    summary = {k: v for k, v in a.items() if k != "columns"}
    return [
        CheckResult(
            name="janssen.K", title="Janssen coefficient K from the fitted saturation length",
            measured=a["K"], unit="", band=K_BAND, reference=REF_K, details=a, plots=plots,
            notes=(f"lambda = {a['lam_over_D']:.2f} D +- {a['lam_err'] / a['D']:.2f} D with the "
                   f"scenario's mu_w = {a['mu_wall']:g}; {why}; with the friction actually "
                   f"mobilised K = {a['K_mobilised']:.2f}")),
        CheckResult(
            name="janssen.saturation",
            title="Base load fraction of the tallest column (the walls carry the rest)",
            measured=a["saturation"], unit="F/W", band=SATURATION_BAND,
            reference=("Janssen: F/W = (lambda/H)(1 - exp(-H/lambda)) <= 0.5 at H >= 4.7 D "
                       "for mu_w K >= 0.17, i.e. every K in [0.3, 0.8] at mu_w = 0.7; a liquid "
                       "gives 1"),
            details=summary, plots=plots,
            notes=(f"H = {a['H_top_over_D']:.2f} D; the share of an added layer's weight that "
                   f"reaches the base falls from {a['marginal'][0]:.2f} to "
                   f"{a['marginal'][-1]:.2f} between the lowest and highest fills"
                   + solver_note)),
        CheckResult(
            name="janssen.K_stress",
            title="Janssen coefficient K measured as the wall-to-vertical stress ratio",
            measured=a["K_stress"], unit="", band=K_BAND, reference=REF_K,
            details=summary, plots=plots,
            notes=(f"{why}; Janssen's mechanics still hold: D / (2 lambda) = "
                   f"{a['D'] / (2 * a['lam']):.3f} against mu_mobilised K_stress = "
                   f"{a['mu_mobilised'] * a['K_stress']:.3f}"
                   + ("" if locked is None else
                      f"; with rotation locked (twice the iterations) K = {locked['K']:.2f}, "
                      f"K_stress = {locked['K_stress']:.2f}, mobilisation "
                      f"{100 * locked['mobilisation']:.0f}%"))),
    ]


def plot(a: dict, locked: dict | None, path: Path) -> str:
    """F/W against H/D with Janssen's fit and the K band; K and mobilisation per column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    D, mu = a["D"], a["mu_wall"]
    cols = a["columns"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    hh = np.linspace(0.05, 1.05 * max(c["H_over_D"] for c in cols), 200) * D
    lo = janssen_fraction(hh, D / (2 * mu * K_BAND[1]))
    hi = janssen_fraction(hh, D / (2 * mu * K_BAND[0]))
    ax1.fill_between(hh / D, lo, hi, color="tab:green", alpha=0.15,
                     label=f"Janssen, K in [{K_BAND[0]}, {K_BAND[1]}], mu_w = {mu:g}")
    ax1.plot(hh / D, janssen_fraction(hh, a["lam"]), color="tab:blue",
             label=f"fit: lambda = {a['lam_over_D']:.2f} D (K = {a['K']:.2f})")
    ax1.plot([c["H_over_D"] for c in cols], [c["fraction"] for c in cols], "o",
             color="tab:blue", label="gate load, rotating disks")
    if locked:
        lc = locked["columns"]
        ax1.plot(hh / D, janssen_fraction(hh, locked["lam"]), color="tab:red", lw=1)
        ax1.plot([c["H_over_D"] for c in lc], [c["fraction"] for c in lc], "s",
                 color="tab:red",
                 label=f"rotation locked, 2x iterations (K = {locked['K']:.2f})")
    if "iterations_doubled" in a:
        d = a["iterations_doubled"]
        ax1.plot(d["H_over_D"], d["fraction_doubled"], "D", mfc="none", color="k",
                 label=f"mean of the seeds at {d['iterations']} iterations")
    ax1.axhline(1.0, color="grey", lw=0.8, ls="--", label="hydrostatic")
    ax1.set_xlabel("fill height H / D")
    ax1.set_ylabel("base load / column weight")
    ax1.set_ylim(0, 1.15)
    ax1.set_title("Janssen column (gate lowered at 5 mm/s)")
    ax2.plot([c["H_over_D"] for c in cols], [c["K_stress"] for c in cols], "o",
             color="tab:purple", label="K measured (stress ratio)")
    ax2.plot([c["H_over_D"] for c in cols], [c["mu_mobilised"] / mu for c in cols], "^",
             color="tab:orange", label="wall friction mobilised / mu_w")
    ax2.axhspan(*K_BAND, color="tab:green", alpha=0.15, label="K band")
    ax2.set_xlabel("fill height H / D")
    ax2.set_ylim(0, 1.4)
    ax2.set_title("stress ratio and wall friction")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path)
