"""One run of a scenario: fill, settle, trim, release, flow -> RunResult.

The seed's sequence (Appendix A-C): generate in the feed box, `solve` to equilibrium, delete what
lies above the pass top and the feed-box walls, delete the gate, cycle while a monitor deletes
what fell out. Fill and settle use global viscous damping (PFC's `solve` relies on local
damping); after release there is no numerical damping at all.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, Protocol

import numpy as np

from .. import __version__
from ..errors import InputError
from .geometry import build_geometry, probe_points
from .observers import (ArchDetector, DischargeCounter, Frame, ProbeSampler, SettleMonitor,
                      TunnellingGuard)
from .packing import generate_fill
from .scenario import mm
from .world import World

SETTLE_CHECK_S = 0.05
ARCH_CHECK_S = 0.05
PROGRESS_WALL_S = 0.25


class Recorder(Protocol):
    """What the run loop asks of a recorder (see `recording/run_recording.py`); all calls are batched."""

    period_s: float

    def start(self, world: World, probes: ProbeSampler,
              discharge: DischargeCounter) -> None: ...
    def release(self, fr: Frame, n_particles: int) -> None: ...
    def frame(self, fr: Frame, colour_band: np.ndarray | None) -> None: ...
    def settle_point(self, t: float, ratio: float, ke: float) -> None: ...
    def finish(self, result: "RunResult", probes: ProbeSampler,
               discharge: DischargeCounter) -> None: ...


@dataclass
class Progress:
    phase: str
    sim_time: float
    particles_left: int
    steps_per_s: float


@dataclass
class RunResult:
    scenario: str
    seed: int
    n_particles: int                 # in the pass at release
    n_generated: int
    arched: bool
    arch: dict | None
    flow_velocity: float | None      # m/s, mean of the probes' steady downward speeds
    probes: dict[str, float | None]  # probe id -> steady downward speed, m/s
    discharged_mass: float           # kg
    sim_time: float                  # s, from the start of the fill
    flow_time: float                 # s, since the gate opened
    wall_time: float                 # s
    steps: int
    end_reason: str                  # empty | arched | time_cap | interrupted
    complete: bool
    settle: dict
    probe_detail: dict[str, dict]
    discharge_rate: float | None     # kg/s over the steady part of the discharge
    geometry: dict
    # every probe with a steady speed held it (no ramp beyond observers.STEADY_RISE across
    # its window); None where no probe had a steady window
    flow_steady: bool | None = None
    orepass_version: str = __version__
    series: dict = field(default_factory=dict, repr=False)

    def to_json_dict(self, with_series: bool = False) -> dict:
        d = asdict(self)
        if not with_series:
            d.pop("series")
        return d

    def table(self, table: str = "probes") -> list[dict]:
        """A time series as rows: "probes" (flow_time_s, probe, speed_m_s, solid_fraction) or
        "discharge" (flow_time_s, discharged_kg)."""
        from .. import tables

        makers = dict(probes=tables.probe_rows, discharge=tables.discharge_rows)
        if table not in makers:
            raise ValueError(f"table {table!r} is not one of {', '.join(makers)}")
        return makers[table](self)

    def to_pandas(self, table: str = "probes"):
        """`table(table)` as a pandas DataFrame."""
        from .. import tables

        return tables.to_pandas(self.table(table))


def _every(period_s: float, dt: float) -> int:
    return max(1, int(round(period_s / dt)))


class Simulation:
    """The seed's procedure as separate phases, so tests and benchmarks can stop between them."""

    def __init__(self, scenario, seed: int, *, recorder: Recorder | None = None,
                 on_progress: Callable[[Progress], None] | None = None, fill=None):
        """`fill`: the grains to build the World from instead of the seed's draw (a settled
        state released again, settled.py)."""
        self.wall0 = time.perf_counter()
        self.scenario, self.seed = scenario, seed
        self.recorder, self.on_progress = recorder, on_progress
        rng = np.random.default_rng(seed)
        effects = scenario.make_effects()
        acting = [e for e in effects if not e.is_off]
        material = {k: v for e in acting
                    for k, v in e.material_overrides(scenario.material).items()}
        particles = {k: v for e in acting
                     for k, v in e.particle_overrides(scenario.particles).items()}
        if material or particles:   # a value-type effect (wall_friction) or the grain shape
            scenario = scenario.with_overrides(
                **{k: v for k, v in (("material", material), ("particles", particles)) if v})
            self.scenario = scenario
        self.geom = geom = build_geometry(scenario)
        self.world = world = World(scenario, geom,
                                   generate_fill(scenario, geom, rng) if fill is None else fill,
                                   effects=effects)
        pr, ob = scenario.procedure, scenario.observe
        self.guard = TunnellingGuard(world, f"{scenario.source} (seed {seed})")
        self.probes = ProbeSampler(probe_points(scenario, geom), mm(ob.probe_radius_mm), world)
        self.remove_below = mm(pr.remove_below_mm)
        self.discharge = DischargeCounter(world)
        self.arch = ArchDetector(world, self.discharge, pr.arch_window_s, pr.arch_speed)
        self.settle_monitor = SettleMonitor(world)
        dt = world.dt
        self.n_probe = _every(ob.probe_interval_s, dt)
        self.n_rec = _every(recorder.period_s, dt) if recorder else 0
        self.n_settle, self.n_arch = _every(SETTLE_CHECK_S, dt), _every(ARCH_CHECK_S, dt)
        self.band: np.ndarray | None = None
        self.t_release: float | None = None
        self.n_release: int | None = None
        self.end_reason = "interrupted"
        self.settle_info = dict(converged=False, time=0.0, ratio=None, ke=None)
        self._last_report = (time.perf_counter(), 0)
        if recorder:
            recorder.start(world, self.probes, self.discharge)

    def _report(self, phase: str) -> None:
        now = time.perf_counter()
        t0, s0 = self._last_report
        if self.on_progress and now - t0 >= PROGRESS_WALL_S:
            self._last_report = (now, self.world.steps)
            self.on_progress(Progress(phase, self.world.time, self.world.n_alive,
                                      (self.world.steps - s0) / (now - t0)))

    def _tick(self, phase: str, observers, outflow_every: int = 0) -> None:
        s = self.world.steps
        due = [o for period, o in observers if s % period == 0]
        record = self.recorder is not None and s % self.n_rec == 0
        if not due and not record:
            return
        fr = Frame(self.world, phase, self.t_release)
        if outflow_every and s % outflow_every == 0:
            self.remove_outflow(fr)
        for o in due:
            o.observe(fr)
        if record:
            self.recorder.frame(fr, self.band)

    def settle(self) -> dict:
        """Fill from the feed box and settle, with the gate closed and fill damping on."""
        world, pr, rec = self.world, self.scenario.procedure, self.recorder
        world.set_damping(pr.fill_damping)
        if not math.isnan(pr.fill_friction):
            world.set_friction(pr.fill_friction, pr.fill_friction)
        observers = [(self.n_probe, self.guard)]
        while True:
            if world.steps % self.n_settle == 0 and world.steps > 0:
                self.settle_monitor.before_step()
                world.step()
                ratio, ke = self.settle_monitor.after_step()
                if rec:
                    rec.settle_point(world.time, ratio, ke)
                settled = ratio < pr.settle_ratio and ke < pr.settle_ke
                if (settled and world.time >= pr.settle_min_s) or world.time >= pr.settle_max_s:
                    self.settle_info = dict(converged=bool(settled), time=world.time,
                                            ratio=ratio if math.isfinite(ratio) else None,
                                            ke=ke)
                    return self.settle_info
            else:
                world.step()
            self._tick("settle", observers)
            self._report("settle")

    def trim(self) -> int:
        """Delete what lies above the trim height and the feed-box walls; colour the bands."""
        world, pr = self.world, self.scenario.procedure
        top = self.geom.rise if math.isnan(pr.trim_above_mm) else mm(pr.trim_above_mm)
        st = world.read_state()
        world.remove_particles(st.pid[st.pos[:, 1] > top])
        for name in ("box_left", "box_right"):
            world.remove_wall(name)
        st = world.read_state()
        self.band = np.zeros(len(world.radius), dtype=np.int8)
        self.band[st.pid] = self.geom.band(st.pos[:, 1])
        self.n_release = world.n_alive
        return self.n_release

    def release(self) -> None:
        """Open the gate; damping off. Flow time counts from here."""
        world, mat = self.world, self.scenario.material
        world.set_damping(1.0)
        world.set_friction(mat.friction_particle, mat.friction_wall)
        world.remove_wall("gate")
        self.t_release = world.time
        fr = Frame(world, "flow", self.t_release)
        self.remove_outflow(fr)
        self.probes.observe(fr)
        self.discharge.observe(fr)
        if self.recorder:
            self.recorder.release(fr, self.n_release)
            self.recorder.frame(fr, self.band)  # the pass at the gate's opening: where a
                                                # recording opens (flow_time 0)

    def remove_outflow(self, fr: Frame) -> None:
        """The seed's `monitor`: delete the disks that fell below the outlet, before any
        observer sees the frame (the DischargeCounter counts them, the others see the rest)."""
        st = fr.state
        below = st.pos[:, 1] < self.remove_below
        if below.any():
            self.world.remove_particles(st.pid[below])
            fr.discharge(below)

    def flow(self, cap: float) -> str:
        """Step until empty, arched or `cap` seconds after release; returns the end reason."""
        world, dt = self.world, self.world.dt
        observers = [(self.n_probe, self.guard), (self.n_probe, self.discharge),
                     (self.n_probe, self.probes), (self.n_arch, self.arch)]
        self.end_reason = "time_cap"
        while world.time - self.t_release < cap - 0.5 * dt:
            world.step()
            self._tick("flow", observers, outflow_every=self.n_probe)
            self._report("flow")
            if world.n_alive == 0:
                self.end_reason = "empty"
                break
            if self.arch.arched:
                self.end_reason = "arched"
                break
        return self.end_reason

    def result(self) -> RunResult:
        sc, world, geom, ob = self.scenario, self.world, self.geom, self.scenario.observe
        steady = self.probes.steady_speeds(ob.steady_after_s, ob.steady_fill)
        speeds = [v["speed"] for v in steady.values() if v["speed"] is not None]
        arched = self.arch.arched
        released = self.t_release is not None
        result = RunResult(
            scenario=sc.name, seed=self.seed,
            n_particles=self.n_release if self.n_release is not None else world.n_alive,
            n_generated=len(world.radius), arched=arched, arch=self.arch.arch,
            flow_velocity=None if arched or not speeds else float(np.mean(speeds)),
            probes={str(k): v["speed"] for k, v in steady.items()},
            discharged_mass=self.discharge.mass, sim_time=world.time,
            flow_time=world.time - self.t_release if released else 0.0,
            wall_time=time.perf_counter() - self.wall0, steps=world.steps,
            end_reason=self.end_reason, complete=self.end_reason != "interrupted",
            settle=self.settle_info, probe_detail={str(k): v for k, v in steady.items()},
            discharge_rate=steady_rate(self.discharge.t, self.discharge.cum_mass,
                                       ob.steady_after_s),
            geometry=geom.describe(),
            flow_steady=_all_steady(steady),
            series=dict(probes={str(p.id): dict(t=p.t, speed=p.speed, solid=p.solid)
                                for p in self.probes.series},
                        discharge=dict(t=self.discharge.t, mass=self.discharge.cum_mass),
                        settle=dict(t=self.settle_monitor.t, ratio=self.settle_monitor.ratio,
                                    ke=self.settle_monitor.ke)),
        )
        if self.recorder:
            self.recorder.finish(result, self.probes, self.discharge)
        return result


def run(scenario, seed: int, *, recorder: Recorder | None = None,
        flow_time: float | None = None,
        on_progress: Callable[[Progress], None] | None = None) -> RunResult:
    """Run one scenario with one seed. Same scenario + seed = same result (bar wall_time).

    Ctrl-C ends the run early: the result is still returned, marked `complete: false`.
    """
    if flow_time is not None and not (flow_time > 0 and math.isfinite(flow_time)):
        raise InputError("", "--flow-time", f"{flow_time} must be > 0 s")
    sim = Simulation(scenario, seed, recorder=recorder, on_progress=on_progress)
    cap = scenario.procedure.flow_time_s if flow_time is None else flow_time
    try:
        sim.settle()
        sim.trim()
        sim.release()
        sim.flow(cap)
    except KeyboardInterrupt:
        sim.end_reason = "interrupted"
    return sim.result()


def _all_steady(steady: dict[int, dict]) -> bool | None:
    flags = [v["steady"] for v in steady.values() if v["steady"] is not None]
    return all(flags) if flags else None


def steady_rate(t, mass, after: float) -> float | None:
    """Least-squares slope of cumulative discharged mass after the start-up, kg/s (None when
    too few samples or nothing left in that time); the LAMMPS cross-check uses it too."""
    t, m = np.asarray(t, float), np.asarray(mass, float)
    ok = t >= after
    if ok.sum() < 3 or m[ok][-1] <= m[ok][0]:
        return None
    return float(np.polyfit(t[ok], m[ok], 1)[0])
