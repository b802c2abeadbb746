"""What each built-in effect costs per step, against the same flow without it.

The seed's pass with ~1,000 disks is filled, settled and released once, without effects. For
each effect, copies of that released state (`_common.simulation_copy`) get the effect attached
(its `setup`, e.g. plate friction's per-run state, then `apply` before every step), and the
copies with and without it step the same number of flow steps, alternately (A B B A), timed
around `World.step` (pymunk's step plus the effects' bulk numpy work and contact read).

    .venv/bin/python benchmarks/effects_cost.py [--n 1000] [--steps 400] [--reps 5]

Output: results/effects_cost.json and a table (ms/step, ratio to no effect). benchmarks/
throughput.py runs the same measurement after its own (`--no-effects` skips it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (RESULTS, filled_pass_scenario, machine_info, simulation_copy,  # noqa
                     write_json)

from orepass_app.effects import available  # noqa: E402
from orepass_app.engine.simulation import Simulation  # noqa: E402

# a moderate value of each effect's first parameter (what the confusion benchmark hides)
VALUES = {"rolling_resistance": 0.2, "plate_friction": 0.01, "cohesion": 0.15,
          "air_drag": 1.0}


def time_steps(sim, steps: int) -> tuple[float, float]:
    """ms per World.step, and of it ms inside Chipmunk's space.step (the rest is orepass's
    effect code: state and contact reads, numpy, the force write)."""
    world = sim.world
    space_step, inside = world.space.step, [0.0]

    def timed(dt):
        t = time.process_time()
        space_step(dt)
        inside[0] += time.process_time() - t

    world.space.step = timed
    t0 = time.process_time()
    for _ in range(steps):
        world.step()
    total = time.process_time() - t0
    del world.space.step
    return total / steps * 1e3, inside[0] / steps * 1e3


def measure(n: int = 1000, steps: int = 400, reps: int = 5, log=print) -> dict:
    """Per effect: ms per World.step without and with it, on copies of one released pass."""
    base = Simulation(filled_pass_scenario(n), 1)
    base.settle()
    base.trim()
    base.release()
    rows = []
    for name, value in VALUES.items():
        cls = available()[name]
        times = {"without": [], "with": []}
        for _ in range(reps):
            for kind in ("without", "with", "with", "without"):
                sim = simulation_copy(base)
                if kind == "with":
                    effect = cls(**{next(iter(cls.params)): value})
                    effect.setup(sim.world)
                    sim.world.effects.append(effect)
                times[kind].append(time_steps(sim, steps))
        w_o, w_ = np.array(times["without"]), np.array(times["with"])
        # one ratio per repetition (its two copies with against its two without, measured
        # side by side): the machine's speed drifts between repetitions, and the median of
        # these ratios follows it less than a ratio of means over the whole run would
        per_rep = w_[:, 0].reshape(reps, 2).mean(1) / w_o[:, 0].reshape(reps, 2).mean(1)
        without, without_in = w_o.mean(axis=0)
        with_, with_in = w_.mean(axis=0)
        rows.append(dict(effect=name, value=value, ms_without=without, ms_with=with_,
                         ratio=float(np.median(per_rep)),
                         ratio_range=[float(per_rep.min()), float(per_rep.max())],
                         ms_chipmunk_without=without_in, ms_chipmunk_with=with_in,
                         ms_effect_code=with_ - with_in,
                         code_share=(with_ - with_in) / without))
        log(f"{name:20s} {value:>6g}: {without:.3f} -> {with_:.3f} ms/step "
            f"(x{rows[-1]['ratio']:.2f}, {per_rep.min():.2f}-{per_rep.max():.2f} over "
            f"{reps} repetitions); inside Chipmunk {without_in:.3f} -> {with_in:.3f}, "
            f"orepass's effect code {with_ - with_in:.3f} (+{rows[-1]['code_share']:.0%} of "
            f"a plain step)")
    return dict(rows=rows, n_disks=base.n_release, steps=steps, reps=reps)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    out = measure(args.n, args.steps, args.reps, log=lambda s: print(s, flush=True))
    write_json(RESULTS / "effects_cost.json", dict(out, machine=machine_info()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
