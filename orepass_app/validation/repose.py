"""Angle of repose, with and without rolling resistance: the drained heaps of a silo.

A flat-bottomed silo drains through its central orifice until the flow stops; on each side the
disks left on the floor slope down to the orifice at the drained angle of repose. The surface
(the highest disk top in each column one diameter wide) is fitted by a straight line between
the orifice edge and the wall, two diameters away from each. Expected: the angle rises with the
rolling coefficient (Zhou et al. 2002, Physica A "Rolling friction in the dynamic simulation of
sandpile formation"; Ai et al. 2011 Powder Technology; PFC's rolling-resistance repose example);
frictional disks without rolling resistance roll down to a shallow slope. The seed states a
repose angle of 35 deg for its gneiss with friction 0.7; the check reports which mu_r the disks
need for that.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..engine.scenario import load_scenario
from ..shipped import SCENARIO_DIR
from ..engine.simulation import Simulation
from .base import CheckResult, Context
from .plots import line_plot

SEED_ANGLE = 35.0


def heap_angle(positions: np.ndarray, radii: np.ndarray, geom) -> float:
    """Mean slope angle (deg) of the two drained heaps, orifice edge to wall."""
    d = 2 * float(radii.mean())
    x, top = positions[:, 0], positions[:, 1] + radii
    o0, o1 = geom.orifice_x
    angles = []
    for lo, hi in ((2 * d, o0 - 2 * d), (o1 + 2 * d, geom.width - 2 * d)):
        edges = np.arange(lo, hi + 1e-12, d)
        if len(edges) < 4:
            continue
        centres, heights = [], []
        for e0, e1 in zip(edges[:-1], edges[1:]):
            sel = (x >= e0) & (x < e1)
            if sel.any():
                centres.append((e0 + e1) / 2)
                heights.append(float(top[sel].max()))
        if len(centres) >= 3:
            slope = np.polyfit(centres, heights, 1)[0]
            angles.append(math.degrees(math.atan(abs(slope))))
    return float(np.mean(angles)) if angles else float("nan")


def drained(scenario, seed: int) -> Simulation:
    """The silo filled, settled, opened and drained until the flow stops (or its time cap)."""
    sim = Simulation(scenario, seed)
    sim.settle()
    sim.trim()
    sim.release()
    sim.flow(scenario.procedure.flow_time_s)
    return sim


def drained_angle(mu_r: float, seed: int) -> float:
    base = load_scenario(SCENARIO_DIR / "validation" / "repose_heap.toml")
    sim = drained(base if mu_r == 0 else _with_rolling(base, mu_r), seed)
    st = sim.world.read_state()
    return heap_angle(st.pos, sim.world.radius[st.pid], sim.geom)


def _with_rolling(scenario, mu_r: float):
    import dataclasses
    from ..effects import EffectSpec
    return dataclasses.replace(scenario, effects=(EffectSpec.of("rolling_resistance",
                                                                {"mu_r": mu_r}),))


def _job(args):
    return drained_angle(*args)


def run(ctx: Context) -> list[CheckResult]:
    from ..runs.executors import pool_map

    mus = [0.0, 0.1, 0.3] if ctx.quick else [0.0, 0.05, 0.1, 0.2, 0.3, 0.5]
    seeds = [1] if ctx.quick else [1, 2]
    args = [(m, s) for m in mus for s in seeds]
    ctx.say(f"repose: {len(args)} heaps")
    angles = pool_map(_job, args, ctx.workers)
    by_mu = {m: float(np.mean([a for (mm, _), a in zip(args, angles) if mm == m])) for m in mus}
    curve = [by_mu[m] for m in mus]
    plot = line_plot(Path(ctx.out_dir) / "repose.png", mus, {"heap angle": curve},
                     xlabel="rolling resistance mu_r", ylabel="angle of repose (deg)",
                     title="Angle of repose against rolling resistance (friction 0.7)",
                     band=(SEED_ANGLE - 5, SEED_ANGLE + 5), band_label="the seed's 35 deg +- 5")
    rank = float(np.corrcoef(np.argsort(np.argsort(mus)), np.argsort(np.argsort(curve)))[0, 1])
    rises = curve[-1] - curve[0]
    need = float(np.interp(SEED_ANGLE, curve, mus)) if curve[0] < SEED_ANGLE < curve[-1] and \
        np.all(np.diff(curve) > 0) else None
    details = dict(mu_r=mus, angle_deg=curve, seeds=seeds, mu_r_for_35deg=need)
    return [
        CheckResult(name="repose.rises_with_rolling", unit="deg",
                    title="The angle of repose rises with the rolling coefficient "
                          f"(mu_r {mus[0]} to {mus[-1]})",
                    measured=rises, band=(3.0, 90.0),
                    reference="Zhou et al. 2002; PFC rolling-resistance repose example: a clear "
                              "rise (> 3 deg) over the range", details=details, plots=[plot],
                    notes=f"rank correlation {rank:.2f}"),
        CheckResult(name="repose.seed_angle_without_rolling", unit="deg",
                    title="Without rolling resistance, disks with friction 0.7 reach the "
                          "seed's 35 deg repose", measured=curve[0],
                    band=(SEED_ANGLE - 5, SEED_ANGLE + 5),
                    reference="Lopes et al. (seed): repose 35 deg for friction 0.7",
                    details=details, plots=[plot],
                    notes="" if need is None else f"mu_r = {need:.2f} gives 35 deg"),
    ]
