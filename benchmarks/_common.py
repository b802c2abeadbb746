"""Shared pieces of the benchmarks: the filled pass at a chosen size, a raw copy, machine info.

The pass is always the seed's (scenarios/lopes2019/gravel1.toml: 120 mm wide, 75.06 deg, 2 m);
only the particle sizes change, so the disk count in the pass at release scales as 1/d^2.
All three size ranges keep the seed's 2:1 ratio of largest to smallest diameter:

    ~1,000 disks   9.5-19 mm   (gravel1 as shipped: 1,400 generated, ~1,065 left after the trim)
    ~4,000 disks   5-10 mm     (5,300 generated)
    ~16,000 disks  2.5-5 mm    (21,000 generated)

The counts generated are ~1.3x what the pass holds, as in gravel1, so the pass is full at
release and the trim deletes what lies above its top.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np
import pymunk
import pymunk.batch as pb

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"
RESULTS = BENCH / "results"
GRAVEL1 = ROOT / "scenarios" / "lopes2019" / "gravel1.toml"

# target N -> particle overrides (sizes are diameters, as in gravel1)
SIZES = {
    1000: dict(size_min_mm=9.5, size_max_mm=19.0, count=1400),
    4000: dict(size_min_mm=5.0, size_max_mm=10.0, count=5300),
    16000: dict(size_min_mm=2.5, size_max_mm=5.0, count=21000),
}
# Settling is only the way to a filled pass here; cap it so the 16,000 case stays affordable.
SETTLE_MAX_S = 4.0


def filled_pass_scenario(n: int):
    """gravel1's geometry and material with the particle sizes of the N-disk case."""
    from orepass_app.engine.scenario import load_scenario

    sc = load_scenario(GRAVEL1)
    return sc.with_overrides(particles=SIZES[n],
                             procedure=dict(settle_max_s=SETTLE_MAX_S))


# -- pymunk's Space.copy is quadratic -----------------------------------------------------------
# pymunk 7.3.1 pickles each cached arbiter with `arbiter._arbiter_to_dict(arb, space)`, which
# rebuilds a dict of *every* body and shape of the space to look up the arbiter's two shapes:
# O(arbiters x bodies). At 16,000 disks (~25,000 arbiters, 21,000 bodies) one copy takes minutes.
# `fast_space_copy()` patches, in this process only, that lookup to use one shape map built once
# per copy, by handing the original function a stand-in space that holds just the two shapes.
# The pickled data are unchanged (checked: the copies step bit-identically).
_SHAPES: dict | None = None


class _TwoShapes:
    bodies = ()

    def __init__(self, shapes):
        self.shapes = shapes


def fast_space_copy() -> None:
    import pymunk.space as ps

    if getattr(ps, "_orepass_bench_patched", False):
        return
    orig_to_dict, orig_getstate = ps._arbiter_to_dict, ps.Space.__getstate__

    def to_dict(arb, space):
        if _SHAPES is None:
            return orig_to_dict(arb, space)
        return orig_to_dict(arb, _TwoShapes((_SHAPES[arb.a], _SHAPES[arb.b])))

    def getstate(self):
        global _SHAPES
        _SHAPES = {s._shape: s for s in self.shapes}
        try:
            return orig_getstate(self)
        finally:
            _SHAPES = None

    ps._arbiter_to_dict = to_dict
    ps.Space.__getstate__ = getstate
    ps._orepass_bench_patched = True


def raw_copy(world, spatial_hash: bool = True) -> pymunk.Space:
    """A copy of the World's space with the same spatial hash.

    pymunk's Space.__getstate__ (used by Space.copy) keeps iterations, gravity, damping, slop,
    bodies, shapes and cached arbiters, but not the broad phase: the copy comes back with the
    default bounding-box tree. So the spatial hash is set again with World's own parameters
    (cell = largest diameter, count = max(1000, 2 x generated)), see world.py.
    """
    space = world.space.copy()
    if not spatial_hash:
        return space
    d_max = 2.0 * float(world.radius.max())
    space.use_spatial_hash(d_max, max(1000, 2 * len(world.radius)))
    return space


class KillPlane:
    """The DischargeCounter's removal, for a raw space: bodies below `below` are removed."""

    def __init__(self, space: pymunk.Space, below: float):
        self.space, self.below = space, below
        self.by_id = {b.id: b for b in space.bodies if b.body_type == pymunk.Body.DYNAMIC}
        self.buf = pb.Buffer()
        self.removed = 0

    def apply(self) -> None:
        buf = self.buf
        buf.clear()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID | pb.BodyFields.POSITION, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        y = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 2)[:, 1]
        for bid in ids[y < self.below].tolist():
            body = self.by_id.pop(int(bid), None)
            if body is not None:                 # static walls are listed too; skip them
                self.space.remove(body, *body.shapes)
                self.removed += 1

    @property
    def n_alive(self) -> int:
        return len(self.by_id)


def n_contacts(space: pymunk.Space) -> int:
    """Touching pairs (arbiters with at least one contact point)."""
    buf = pb.Buffer()
    pb.get_space_arbiters(space, pb.ArbiterFields.CONTACT_COUNT, buf)
    counts = np.frombuffer(buf.int_buf(), dtype=np.uintp)
    return int((counts > 0).sum())


def machine_info() -> dict:
    import rerun

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return dict(cpus=os.cpu_count(), cpu=cpu, python=platform.python_version(),
                pymunk=pymunk.version, rerun=rerun.__version__, numpy=np.__version__,
                commit=commit, load_avg=list(os.getloadavg()))


def _clean(o):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def screening_record(result: dict, hidden: str | None) -> dict | None:
    """What a diagnosis's screening did (None without one): the kept candidates, the order by
    BIC there and, with an effect hidden, its place, distance and whether it was kept (the
    check that screening never drops the true effect)."""
    if not result.get("screening"):
        return None
    scr = result["screening"]["candidates"]
    out = dict(seeds=result["screening"]["seeds"], kept=[c["effect"] for c in scr if c["kept"]],
               order=[(c["effect"], c["dbic"]) for c in scr])
    if hidden:
        place = [c["effect"] for c in scr].index(hidden)
        out.update(true_place=place + 1, true_dbic=scr[place]["dbic"],
                   true_kept=scr[place]["kept"])
    return out


def read_entries(path: Path) -> list[dict]:
    """A resumable benchmark's entries so far (none if it has not run)."""
    return json.loads(path.read_text())["entries"] if path.exists() else []


def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def simulation_copy(sim, recorder=None):
    """A deep copy of a Simulation at its current state, with `recorder` attached instead.

    A Rerun stream cannot be copied, so the copy gets a fresh recorder, started and told of
    the release like the original's. Two things World.__init__ set up do not survive the copy
    and are rebuilt here (orepass has no World.copy yet):
    - the broad phase: the copied space comes back with the default tree, so the spatial hash
      is set again with World's parameters;
    - the body-id -> particle lookup: a copied pymunk Body gets a new `id`.
    """
    import copy

    from orepass_app.engine.observers import Frame
    from orepass_app.engine.simulation import _every

    w = sim.world
    memo = {id(sim.recorder): None, id(sim.on_progress): None}
    for obj in (w, *getattr(w, "effects", ())):       # pymunk.batch buffers cannot be copied
        for v in vars(obj).values():
            if isinstance(v, pb.Buffer):
                memo[id(v)] = pb.Buffer()
    c = copy.deepcopy(sim, memo=memo)
    cw = c.world
    d_max = 2.0 * float(cw.radius.max())
    cw.space.use_spatial_hash(d_max, max(1000, 2 * len(cw.radius)))
    cw.register_bodies()
    c.recorder = recorder
    c.n_rec = _every(recorder.period_s, cw.dt) if recorder else 0
    if recorder:
        recorder.start(cw, c.probes, c.discharge)
        if c.t_release is not None:
            recorder.release(Frame(cw, "flow", c.t_release), c.n_release)
    return c


class RawSide:
    """A raw copy stepped `m` steps at a time; wall and thread-CPU time of the steps only."""

    def __init__(self, space, dt: float, first_step: int, n_probe: int, below: float):
        self.space, self.dt, self.n_probe = space, dt, n_probe
        self.kill = KillPlane(space, below)
        self.step_no = first_step
        self.wall = self.cpu = 0.0

    def run(self, m: int) -> float:
        step, wall, cpu, dt = self.space.step, time.perf_counter, time.thread_time, self.dt
        acc_w = acc_c = 0.0
        for _ in range(m):
            t, c = wall(), cpu()
            step(dt)
            acc_w += wall() - t
            acc_c += cpu() - c
            self.step_no += 1
            if self.step_no % self.n_probe == 0:
                self.kill.apply()
        self.wall += acc_w
        self.cpu += acc_c
        return acc_w


class OrepassSide:
    """A Simulation copy advanced with its own flow loop; time in space.step kept apart."""

    def __init__(self, sim):
        self.sim, w = sim, sim.world
        self.t0 = w.time - sim.t_release
        space_step, clock = w.space.step, time.perf_counter
        self.inside = 0.0

        def timed_step(dt):                     # instance attribute: World.step calls it
            t = clock()
            space_step(dt)
            self.inside += clock() - t

        w.space.step = timed_step
        self.done = 0
        self.wall = self.cpu = 0.0
        self.reason = ""

    def run(self, m: int, flush: bool) -> float:
        sim, w = self.sim, self.sim.world
        cap = self.t0 + (self.done + m) * w.dt
        t, c = time.perf_counter(), time.process_time()
        self.reason = sim.flow(cap)
        if flush and sim.recorder is not None:
            sim.recorder.rec.flush()
        el = time.perf_counter() - t
        self.wall += el
        self.cpu += time.process_time() - c
        self.done += m
        return el

def lockstep(sim, op_sim, k: int, chunk: int, below: float) -> dict:
    """Time k steps of a raw copy of `sim`'s space against k flow steps of `op_sim` (a
    simulation_copy of `sim`), in alternating chunks so both see the same machine load.

    The raw copy gets the kill plane at op_sim's probe cadence (n_probe), as the
    DischargeCounter does; the recorder, if any, is flushed inside the last orepass chunk.
    """
    import gc

    w = sim.world
    raw = RawSide(raw_copy(w), w.dt, w.steps, op_sim.n_probe, below)
    op = OrepassSide(op_sim)
    s0 = op_sim.world.steps
    gc.collect()
    ratios = []
    n_chunks = math.ceil(k / chunk)
    for ci in range(n_chunks):
        m = min(chunk, k - ci * chunk)
        last = ci == n_chunks - 1
        if ci % 2 == 0:
            r = raw.run(m)
            o = op.run(m, flush=last)
        else:
            o = op.run(m, flush=last)
            r = raw.run(m)
        ratios.append(o / r)
    steps = op_sim.world.steps - s0
    ow = op_sim.world
    out = dict(steps=steps, chunks=n_chunks, raw_ms=raw.wall / k * 1e3,
               raw_cpu_ms=raw.cpu / k * 1e3, orepass_ms=op.wall / k * 1e3,
               orepass_cpu_ms=op.cpu / k * 1e3, orepass_step_ms=op.inside / k * 1e3,
               ratio=op.wall / raw.wall, chunk_ratios=ratios,
               ratio_cpu=op.cpu / raw.cpu, ratio_inline=op.wall / op.inside,
               end_reason=op.reason,
               end=dict(raw=dict(disks=raw.kill.n_alive, contacts=n_contacts(raw.space)),
                        orepass=dict(disks=ow.n_alive, contacts=n_contacts(ow.space))),
               raw_wall_s=raw.wall, orepass_wall_s=op.wall, raw_cpu_s=raw.cpu,
               orepass_cpu_s=op.cpu, orepass_step_s=op.inside)
    if steps != k:
        out["warning"] = f"orepass ran {steps} steps, not {k} ({op.reason})"
    return out


def _thue_morse(i: int) -> int:
    """0 1 1 0 1 0 0 1 ...: over 2^k chunks both kinds get equal sums of t^0 .. t^(k-1), so a
    drift of the step cost up to degree k-1 in time cancels (ABBA cancels only degree 1)."""
    return bin(i).count("1") % 2


def interleaved(op_sim, k: int, chunk: int, null: bool = False, warmup: int = 0) -> dict:
    """Raw stepping and the orepass flow loop on ONE space, in chunks R O O R O R R O ...

    `op_sim` (a simulation_copy) is advanced k steps in all. In R chunks its space gets bare
    `space.step(dt)` calls (timed one by one); the step counter, the DischargeCounter's removal
    at its cadence and nothing else are done between them, untimed. In O chunks
    `op_sim.flow(cap)` runs with everything attached. Both kinds of chunk step the same
    instance along one trajectory, so memory layout cannot favour either; the Thue-Morse order
    cancels a smooth drift of the step cost as the pass drains. Chunks are one recorder period
    long, so every O chunk holds one recorder frame. Effects (none in the lopes2019 cases) are
    skipped in R chunks. `null`: O chunks are raw too (the method's own noise floor).
    `warmup`: steps of ordinary, untimed flow first, past the sharpest change of the step cost
    (the column dilates right after the gate opens; ABBA cancels only a linear drift).
    """
    from orepass_app.engine.observers import Frame

    w = op_sim.world
    space, dt = w.space, w.dt
    step, wall, cpu = space.step, time.perf_counter, time.thread_time
    t_rel = op_sim.t_release
    inside = [0.0]

    def timed_step(dt_):                        # World.step calls it in O chunks only
        t = wall()
        step(dt_)
        inside[0] += wall() - t

    if warmup:
        op_sim.flow((w.time - t_rel) + warmup * dt)
    done = 0
    sides = dict(raw=dict(wall=0.0, cpu=0.0, steps=0), orepass=dict(wall=0.0, cpu=0.0, steps=0))
    n_chunks = math.ceil(k / chunk)
    reason = ""
    for ci in range(n_chunks):
        m = min(chunk, k - ci * chunk)
        kind = "raw" if _thue_morse(ci) == 0 else "orepass"
        last = ci == n_chunks - 1
        if kind == "raw" or null:
            acc_w = acc_c = 0.0
            for _ in range(m):
                t, c = wall(), cpu()
                step(dt)
                acc_w += wall() - t
                acc_c += cpu() - c
                w.steps += 1
                w.time = w.steps * dt
                if w.steps % op_sim.n_probe == 0:
                    fr = Frame(w, "flow", t_rel)
                    op_sim.remove_outflow(fr)       # as the flow loop does, untimed
                    op_sim.discharge.observe(fr)
        else:
            space.step = timed_step
            t, c = wall(), time.process_time()
            reason = op_sim.flow((w.time - t_rel) + m * dt)
            if last and op_sim.recorder is not None:
                op_sim.recorder.rec.flush()
            acc_w, acc_c = wall() - t, time.process_time() - c
            del space.step
        s = sides[kind]
        s["wall"] += acc_w
        s["cpu"] += acc_c
        s["steps"] += m
        done += m
    if op_sim.recorder is not None and _thue_morse(n_chunks - 1) == 0:   # last chunk was raw
        t = wall()
        op_sim.recorder.rec.flush()
        sides["orepass"]["wall"] += wall() - t
    r, o = sides["raw"], sides["orepass"]
    if null:
        inside[0] = o["wall"]
    return dict(steps=done, chunks=n_chunks, raw_steps=r["steps"], orepass_steps=o["steps"],
                raw_ms=r["wall"] / r["steps"] * 1e3, raw_cpu_ms=r["cpu"] / r["steps"] * 1e3,
                orepass_ms=o["wall"] / o["steps"] * 1e3,
                orepass_cpu_ms=o["cpu"] / o["steps"] * 1e3,
                ratio=(o["wall"] / o["steps"]) / (r["wall"] / r["steps"]),
                ratio_cpu=(o["cpu"] / o["steps"]) / (r["cpu"] / r["steps"]),
                orepass_step_ms=inside[0] / o["steps"] * 1e3,
                ratio_inline=o["wall"] / inside[0],
                end_reason=reason, end=dict(disks=w.n_alive, contacts=n_contacts(space)),
                raw_wall_s=r["wall"], orepass_wall_s=o["wall"], raw_cpu_s=r["cpu"],
                orepass_cpu_s=o["cpu"], orepass_step_s=inside[0])
