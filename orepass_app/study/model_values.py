"""What the model says for one measured quantity: per run, then over an ensemble of seeds.

The same functions serve `compare` (the model against a file) and `synth` (a file from a truth
model), so a synthetic measurement and its model counterpart are computed identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# A probe velocity "at a time" is the mean over this window: a camera or a probe averages
# over a few frames, and one 5 ms sample of a few disks is mostly noise.
TIME_WINDOW_S = 0.02


def run_value(r, quantity: str, probe: int | None, time: float | None) -> tuple[float | None,
                                                                                 str]:
    """The value one run gives, or (None, why) when the run has none (arched, probe empty)."""
    if quantity == "arched":
        return (1.0 if r.arched else 0.0), ""
    if quantity == "flow_velocity":
        v = r.flow_velocity if probe is None else r.probes.get(str(probe))
        if v is None:
            return None, "arched" if r.arched else "no steady flow at the probe"
        return float(v), ""
    if quantity == "discharge_rate":
        if r.discharge_rate is None:
            return (0.0, "") if r.arched else (None, "no steady discharge")
        return float(r.discharge_rate), ""
    if quantity == "discharge_mass":
        d = r.series["discharge"]
        t, m = np.asarray(d["t"], float), np.asarray(d["mass"], float)
        if not len(t):
            return 0.0, ""
        return float(np.interp(time, t, m)), ""      # beyond the end: the final mass
    if quantity == "probe_velocity":
        s = r.series["probes"][str(probe)]
        if time > r.flow_time + 1e-9:
            return (0.0, "") if r.arched else (None, "the pass had emptied")
        t, v = np.asarray(s["t"], float), np.asarray(s["speed"], float)
        near = (np.abs(t - time) <= 0.5 * TIME_WINDOW_S) & np.isfinite(v)
        if not near.any():
            return None, "probe empty"
        return float(v[near].mean()), ""
    raise ValueError(f"unknown quantity {quantity}")


def run_ramp(r, quantity: str, probe: int | None) -> float | None:
    """For a steady-speed value (flow_velocity): the change of speed across the run's window
    over its mean when the flow was not steady there (the value is then the mean of a ramp),
    else None. A run's flow_velocity over all probes takes the probe that changed most."""
    if quantity != "flow_velocity" or r.arched:
        return None
    details = r.probe_detail.values() if probe is None else \
        [r.probe_detail.get(str(probe), {})]
    ramps = [d["rise"] for d in details if d.get("steady") is False]
    return max(ramps, key=abs) if ramps else None


@dataclass(frozen=True)
class EnsembleValue:
    """The model's value over seeds: mean, spread (sd over seeds) and standard error."""

    mean: float | None
    spread: float
    se: float
    valid: int           # seeds that gave a value
    total: int
    why_missing: str     # most common reason when some or all seeds gave none
    ramps: int = 0       # seeds whose steady speed is the mean of a ramp (run_ramp)
    ramp: float | None = None   # their mean change of speed across the window, over the mean


def ensemble_value(results, quantity: str, probe: int | None,
                   time: float | None) -> EnsembleValue:
    vals, whys = [], []
    for r in results:
        v, why = run_value(r, quantity, probe, time)
        (vals.append(v) if v is not None else whys.append(why))
    total = len(results)
    why = max(set(whys), key=whys.count) if whys else ""
    if not vals:
        return EnsembleValue(None, math.nan, math.nan, 0, total, why)
    ramps = [x for x in (run_ramp(r, quantity, probe) for r in results) if x is not None]
    ramp = dict(ramps=len(ramps), ramp=float(np.mean(ramps)) if ramps else None)
    x = np.asarray(vals, float)
    mean = float(x.mean())
    if quantity == "arched":
        # a binomial proportion: the half-count prior keeps 0/K and K/K from claiming certainty
        p = (x.sum() + 0.5) / (len(x) + 1.0)
        return EnsembleValue(mean, float(x.std()), math.sqrt(p * (1 - p) / len(x)), len(x),
                             total, why)
    spread = float(x.std(ddof=1)) if len(x) > 1 else 0.0
    return EnsembleValue(mean, spread, spread / math.sqrt(len(x)), len(x), total, why,
                         **ramp)
