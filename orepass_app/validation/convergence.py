"""Numerical convergence: halve the time step and double the solver iterations, step by step.

The quantities (silo discharge rate; for the seed's smallest grains at plug-flow speed, the
pass's discharge rate, probe speed and packing at release; the arching probability of a narrow
pass; the static load balance of a settled column; the base-load share of a tall Janssen
column, which needs solver iterations more than anything that flows) must change by less than 5% from one rung of the ladder to the next at the default settings;
the default should be the cheapest rung that does. The relative change of a probability is
taken against 1 (an absolute change of 0.05), since P near 0 would make a ratio meaningless.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..runs.executors import Job
from ..engine.scenario import load_scenario
from ..shipped import SCENARIO_DIR
from .base import CheckResult, Context
from .plots import line_plot

LADDER = [(8e-4, 10), (4e-4, 20), (2e-4, 40), (1e-4, 80)]   # (dt_s, iterations)
JANSSEN_COUNT = 1500      # a column about 5 widths tall: the statics that need iterations
TOLERANCE = 0.05
SILO_SEEDS = 4            # silo runs per seed of the others (cheap, and the noisiest rate)


def _cases():
    silo = load_scenario(SCENARIO_DIR / "validation" / "convergence_silo.toml")
    pass_ = load_scenario(SCENARIO_DIR / "validation" / "convergence_pass.toml")
    narrow = load_scenario(SCENARIO_DIR / "test" / "narrow.toml")
    return silo, pass_, narrow


def settled_wall_load(scenario, seed: int, settle_extra_s: float = 0.2, window: int = 400) -> float:
    """Vertical contact force on walls + gate over the column's weight, after settling.

    Damping is switched off first (it would carry part of the weight); the force is averaged
    over `window` steps, so momentum changes average out. Exactly 1 in equilibrium.
    """
    from ..engine.simulation import Simulation

    sim = Simulation(scenario, seed)
    sim.settle()
    w = sim.world
    w.set_damping(1.0)
    for _ in range(int(settle_extra_s / w.dt)):
        w.step()
    fy = 0.0
    for _ in range(window):
        w.step()
        c = w.read_contacts()
        fy += c.impulse[c.b < 0, 1].sum()
    st = w.read_state()
    return float(fy / (window * w.dt) / (w.mass[st.pid].sum() * scenario.solver.gravity))


def measure(dt: float, iterations: int, seeds: int, ctx) -> dict:
    """Silo rate (kg/s), pass flow velocity (m/s), narrow-pass arching probability and the
    static load balance of a settled column (wall + gate load / weight)."""
    silo, pass_, narrow = (s.with_overrides(solver={"dt_s": dt, "iterations": iterations})
                           for s in _cases())
    n_silo = SILO_SEEDS * seeds          # the small silo's rate scatters most between seeds
    jobs = ([Job(silo, k) for k in range(1, n_silo + 1)]
            + [Job(pass_, k) for k in range(1, seeds + 1)]
            + [Job(narrow, k) for k in range(1, 2 * seeds + 1)])
    res = ctx.run_jobs(jobs, f"convergence: dt {dt:g} s, {iterations} iterations")
    silo_r, pass_r = res[:n_silo], res[n_silo:n_silo + seeds]
    narrow_r = res[n_silo + seeds:]
    def mean(values):
        values = [v for v in values if v is not None]
        return float(np.mean(values)) if values else None

    return dict(dt=dt, iterations=iterations,
                silo_rate=mean(r.discharge_rate for r in silo_r),
                pass_rate=mean(r.discharge_rate for r in pass_r),
                pass_speed=mean(r.flow_velocity for r in pass_r),
                pass_packing=mean(r.n_particles for r in pass_r),
                arch_probability=float(np.mean([r.arched for r in narrow_r])),
                load_ratio=settled_wall_load(pass_, seed=2),
                janssen_base=_janssen_base(dt, iterations),
                wall_time=float(sum(r.wall_time for r in res)))


def _janssen_base(dt: float, iterations: int) -> float:
    """Base load / weight of a tall column with its gate lowered slowly (see janssen.py)."""
    from .janssen import column_scenario, measure_column

    sc = column_scenario(JANSSEN_COUNT).with_overrides(solver={"dt_s": dt,
                                                               "iterations": iterations})
    return float(measure_column(sc, seed=1).fraction)


def relative_change(a: dict, b: dict) -> float:
    """Largest change of any quantity from rung a to rung b (probability, load: absolute)."""
    changes = []
    for key in ("silo_rate", "pass_rate", "pass_speed", "pass_packing"):
        if a[key] is None or b[key] is None:
            return float("inf")
        changes.append(abs(b[key] - a[key]) / abs(b[key]))
    changes.append(abs(b["arch_probability"] - a["arch_probability"]))
    changes.append(abs(b["load_ratio"] - a["load_ratio"]))
    changes.append(abs(b["janssen_base"] - a["janssen_base"]))
    return float(max(changes))


def run(ctx: Context) -> list[CheckResult]:
    from ..engine.scenario import Solver
    default = (Solver().dt_s, Solver().iterations)
    seeds = 2 if ctx.quick else 6
    d = LADDER.index(default)
    ladder = LADDER[max(0, d - 1):d + 2] if ctx.quick else LADDER
    rows = []
    for dt, it in ladder:
        ctx.say(f"convergence: dt = {dt:g} s, {it} iterations")
        rows.append(measure(dt, it, seeds, ctx))
    changes = [relative_change(rows[i], rows[i + 1]) for i in range(len(rows) - 1)]
    cheapest = next((i for i, c in enumerate(changes) if c < TOLERANCE), None)
    d_index = next(i for i, (dt, it) in enumerate(ladder) if (dt, it) == default)
    x = [r["dt"] * 1e3 for r in rows]
    plot = line_plot(Path(ctx.out_dir) / "convergence.png", x,
                     {"silo rate / finest": [r["silo_rate"] / rows[-1]["silo_rate"]
                                             for r in rows],
                      "pass rate / finest": [r["pass_rate"] / rows[-1]["pass_rate"]
                                             for r in rows],
                      "pass speed / finest": [r["pass_speed"] / rows[-1]["pass_speed"]
                                              for r in rows],
                      "pass packing / finest": [r["pass_packing"] / rows[-1]["pass_packing"]
                                                for r in rows],
                      "arching probability": [r["arch_probability"] for r in rows],
                      "wall load / weight (settled)": [r["load_ratio"] for r in rows],
                      "Janssen base load / weight": [r["janssen_base"] for r in rows]},
                     xlabel="time step dt (ms), iterations doubled with each halving",
                     ylabel="relative to the finest rung", logx=True,
                     title="Convergence: halve dt, double iterations")
    details = dict(ladder=rows, changes=changes, default=list(default), seeds=seeds,
                   cheapest_converged_rung=None if cheapest is None else list(ladder[cheapest]))
    out = [CheckResult(
        name="convergence.default",
        title=f"Halving dt and doubling iterations from the default (dt = {default[0]:g} s, "
              f"{default[1]} iterations) changes rate, speed and P(arch) by < 5%",
        measured=changes[d_index] if d_index < len(changes) else None, unit="(fraction)",
        band=(0.0, TOLERANCE), reference="numerical convergence requirement of the issue",
        details=details, plots=[plot]),
        CheckResult(
        name="convergence.cheapest",
        title="The default is the cheapest rung of the ladder that converges",
        measured=float(d_index) if cheapest is not None and d_index == cheapest else None,
        unit="(rung index)", band=(float(d_index), float(d_index)),
        reference="the defaults are the cheapest settings that pass",
        notes=("cheapest converged rung: "
               + ("none" if cheapest is None else f"dt = {ladder[cheapest][0]:g} s, "
                                                  f"{ladder[cheapest][1]} iterations")),
        details=details)]
    return out
