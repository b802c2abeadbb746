"""Settle once, release many times: a settled, trimmed pass kept as plain arrays, and runs
released from it with effects added (`diagnose --reuse-settle`).

Why plain arrays and not a copy of the pymunk space: a space copy pickles every cached
contact and is quadratic in pymunk 7 (minutes at 16,000 grains), and a state rebuilt from
numbers is the same whatever process or order made it. What the rebuilt World lacks is the
contact solver's warm start (the last step's impulses), so a released run is not the settled
run continued: it is a run of its own, with a cache key of its own.

The rule for effects that act while settling: a model is released from the baseline's settle
only where every effect it adds leaves a settled bed as it is (`Effect.acts_while_settling`
False: air drag, a force that needs motion). Every other model settles with its own effects,
as always (`reusable`). Released, an effect acts from the gate's opening. Why not release
everything: with cohesion (0.15 N/m) hidden in data made by the full path, cohesion released
from a plain settle scored 1.19 and 1.69 at the grid points around the hidden value (0.1,
0.3 N/m) and 1.01 at best, against 0.80-0.85 for the best points of grain shape, air drag and
wall friction: over 30 BIC behind on about 168 values, so a screening steered by it would drop the
true effect (benchmarks/results/confusion_reuse_cohesion_screening.txt). Cohesion shapes the
bed the flow starts from. diagnose evaluates each fitted candidate by the full path in any
case.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .packing import Fill
from .simulation import RunResult, Simulation

MEMO_STATES = 48          # settled states a process keeps (a few MB each at 1,500 grains)


@dataclass
class SettledState:
    """Everything a released run needs of the settle that came before it."""

    fill: Fill                  # the seed's grains; positions as settled
    alive: np.ndarray           # (N,) bool: still in the pass after the trim
    angle: np.ndarray           # (N,) rad
    vel: np.ndarray             # (N, 2) m/s
    angvel: np.ndarray          # (N,) rad/s
    walls: tuple[str, ...]      # walls still present (the gate, the pass)
    steps: int
    time: float                 # s since the fill began
    settle_info: dict
    settle_series: tuple        # (t, ratio, ke) lists of the settle monitor
    band: np.ndarray
    n_release: int


def reusable(scenario, base) -> bool:
    """Whether `scenario` (the base with effects added) can be released from the base's
    settled state: the same grains, geometry, material and procedure, and every added effect
    one that leaves a settled bed as it is (`Effect.acts_while_settling` False)."""
    from ..effects import get_effect

    same = ("geometry", "particles", "material", "procedure", "solver", "observe")
    if not all(getattr(scenario, f) == getattr(base, f) for f in same):
        return False
    added = set(scenario.effects) - set(base.effects)
    return set(base.effects) <= set(scenario.effects) and not any(
        get_effect(spec.name).acts_while_settling for spec in added)


def settle(base, seed: int) -> SettledState:
    """Fill, settle and trim the base scenario (its own effects acting, as always)."""
    sim = Simulation(base, seed)
    sim.settle()
    sim.trim()
    w = sim.world
    n = len(w.radius)
    st = w.read_state()
    pos, angle = np.zeros((n, 2)), np.zeros(n)
    vel, angvel = np.zeros((n, 2)), np.zeros(n)
    pos[st.pid], angle[st.pid], vel[st.pid], angvel[st.pid] = st.pos, st.angle, st.vel, \
        st.angvel
    fill = Fill(positions=pos, radii=w.radius.copy(), shapes=w.shapes)
    mon = sim.settle_monitor
    return SettledState(fill=fill, alive=w.alive.copy(), angle=angle, vel=vel, angvel=angvel,
                        walls=tuple(w.walls_present()), steps=w.steps, time=w.time,
                        settle_info=dict(sim.settle_info),
                        settle_series=(list(mon.t), list(mon.ratio), list(mon.ke)),
                        band=sim.band.copy(), n_release=sim.n_release)


def released(scenario, seed: int, state: SettledState) -> Simulation:
    """A Simulation of `scenario` at the end of `state`'s settle, ready for `release()`:
    the World built from the settled grains with `scenario`'s effects and material."""
    sim = Simulation(scenario, seed, fill=state.fill)
    w = sim.world
    for pid in np.flatnonzero(state.alive):
        body = w.body(int(pid))
        body.angle = float(state.angle[pid])
        body.velocity = tuple(state.vel[pid])
        body.angular_velocity = float(state.angvel[pid])
    w.remove_particles(np.flatnonzero(~state.alive))
    for name in w.walls_present():
        if name not in state.walls:
            w.remove_wall(name)
    w.steps, w.time = state.steps, state.time
    sim.settle_info = dict(state.settle_info)
    mon = sim.settle_monitor
    mon.t, mon.ratio, mon.ke = (list(x) for x in state.settle_series)
    sim.band, sim.n_release = state.band.copy(), state.n_release
    return sim


_MEMO: "OrderedDict[str, SettledState]" = OrderedDict()


def settled_state(base, seed: int, key: str) -> SettledState:
    """The base's settled state for `seed`, settled once per process (`key`: the base run's
    cache key) and kept for the next variants."""
    state = _MEMO.get(key)
    if state is None:
        state = settle(base, seed)
        _MEMO[key] = state
        while len(_MEMO) > MEMO_STATES:
            _MEMO.popitem(last=False)
    else:
        _MEMO.move_to_end(key)
    return state


def run_released(scenario, seed: int, base, key: str,
                 flow_time: float | None = None) -> RunResult:
    """One run of `scenario` released from the settle of `base` (same seed)."""
    if not reusable(scenario, base):
        raise ValueError(f"{scenario.name} cannot be released from the settle of {base.name}")
    sim = released(scenario, seed, settled_state(base, seed, key))
    cap = scenario.procedure.flow_time_s if flow_time is None else flow_time
    try:
        sim.release()
        sim.flow(cap)
    except KeyboardInterrupt:
        sim.end_reason = "interrupted"
    result = sim.result()
    return dataclasses.replace(result, settle=dict(result.settle, reused=True))
