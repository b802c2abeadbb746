"""Observers: read bulk state at their own cadence and turn it into results.

Like OpenMM reporters / HOOMD triggers, each observer has a period in steps; the step loop
reads the state once for all observers due on that step (see `engine/simulation.py`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import PhysicsError

from .world import Contacts, State, World


class Frame:
    """What the observers due on one step see; state and contacts are read once, on demand."""

    def __init__(self, world: World, phase: str, t_release: float | None):
        self.world, self.phase = world, phase
        self.t, self.step = world.time, world.steps
        self.t_flow = None if t_release is None else world.time - t_release
        self._state: State | None = None
        self._contacts: Contacts | None = None
        self.discharged = np.empty(0, dtype=int)   # ids the simulation removed on this step

    @property
    def state(self) -> State:
        if self._state is None:
            self._state = self.world.read_state()
        return self._state

    def discharge(self, below: np.ndarray) -> None:
        """The simulation removed the disks where `below` (a mask over `state`) from the world:
        they become `discharged`, and the observers see only the others."""
        st = self.state
        self.discharged = st.pid[below]
        self._state = State(**{f.name: getattr(st, f.name)[~below] for f in fields(st)})

    @property
    def contacts(self) -> Contacts:
        if self._contacts is None:
            self._contacts = self.world.read_contacts()
        return self._contacts


class TunnellingGuard:
    """Stops the run with an error if any centre lies beyond a wall face by over half a radius."""

    def __init__(self, world: World, label: str):
        self.world, self.label = world, label
        self.checks = 0

    def observe(self, fr: Frame) -> None:
        st, w = fr.state, self.world
        depth = w.geom.outside_depth(st.pos, gate_open=not w.has_wall("gate"),
                                     box_present=w.has_wall("box_left"))
        bad = depth > 0.5 * w.radius[st.pid]
        self.checks += 1
        if bad.any():
            i = int(np.argmax(depth - 0.5 * w.radius[st.pid]))
            x, y = st.pos[i]
            raise PhysicsError(
                f"{self.label}: particle {int(st.pid[i])} (r = {w.radius[st.pid[i]] * 1e3:.2f} mm)"
                f" left the walls at t = {fr.t:.4f} s, position ({x * 1e3:.1f}, {y * 1e3:.1f}) "
                f"mm, {depth[i] * 1e3:.2f} mm beyond a wall face, speed "
                f"{np.hypot(*st.vel[i]):.2f} m/s; {int(bad.sum())} particle(s) out. "
                f"Reduce solver.dt_s or raise solver.iterations.")


@dataclass
class ProbeSeries:
    """Samples of one measurement circle: mean downward speed and solid fraction over time."""

    id: int
    x: float
    y: float
    t: list = field(default_factory=list)        # time since release, s
    speed: list = field(default_factory=list)    # mean -vy of the disks inside, m/s (nan: empty)
    solid: list = field(default_factory=list)    # disk area inside / circle area
    count: list = field(default_factory=list)


class ProbeSampler:
    """PFC-style measurement circles: average the velocity of the disks whose centre is inside."""

    def __init__(self, points: list[tuple[int, float, float]], radius: float, world: World):
        self.radius = radius
        self.series = [ProbeSeries(i, x, y) for i, x, y in points]
        self.centres = np.array([[x, y] for _, x, y in points]).reshape(-1, 2)
        self.world = world

    def observe(self, fr: Frame) -> None:
        st = fr.state
        area = self.world.area[st.pid]
        for k, ps in enumerate(self.series):
            d2 = ((st.pos - self.centres[k]) ** 2).sum(axis=1)
            inside = d2 <= self.radius ** 2
            n = int(inside.sum())
            ps.t.append(fr.t_flow)
            ps.count.append(n)
            ps.speed.append(float(-st.vel[inside, 1].mean()) if n else math.nan)
            ps.solid.append(float(area[inside].sum() / (math.pi * self.radius ** 2)))

    def steady_speeds(self, steady_after: float, steady_fill: float) -> dict[int, dict]:
        """Mean speed per probe after the start-up, while the probe is still filled, and
        whether it was steady there: `rise` is the change of speed across that window (a
        least-squares line) over the mean speed; beyond STEADY_RISE the mean is that of a
        flow still speeding up (or slowing down), not a steady speed."""
        out = {}
        for ps in self.series:
            t, v, s = np.array(ps.t, float), np.array(ps.speed, float), np.array(ps.solid, float)
            full0 = s[0] if len(s) else 0.0
            ok = (t >= steady_after) & (s >= steady_fill * full0) & np.isfinite(v) & (full0 > 0)
            speed = float(v[ok].mean()) if ok.any() else None
            rise = _rise(t[ok], v[ok])
            out[ps.id] = dict(speed=speed, samples=int(ok.sum()), solid_at_release=float(full0),
                              rise=rise, steady=None if rise is None else abs(rise) <= STEADY_RISE)
        return out


# A speed that changes by more than this fraction of its mean across its steady window is
# not steady (a 1 s window of a pass in free fall at 2 m/s would change by ~5 m/s)
STEADY_RISE = 0.2


def _rise(t: np.ndarray, v: np.ndarray) -> float | None:
    """Change of speed across the window (slope x duration) relative to the mean speed; None
    for fewer than 3 samples or a mean speed of about 0 (no flow to call steady or not)."""
    if len(t) < 3 or t[-1] <= t[0]:
        return None
    mean = float(np.mean(v))
    if abs(mean) < 1e-3:
        return None
    slope = float(np.polyfit(t, v, 1)[0])
    return slope * float(t[-1] - t[0]) / mean


class DischargeCounter:
    """Counts what the simulation removed below the outlet (Frame.discharged): mass, number."""

    def __init__(self, world: World):
        self.world = world
        self.mass = 0.0
        self.count = 0
        self.t: list[float] = []
        self.cum_mass: list[float] = []
        self.last_out_time = 0.0

    def observe(self, fr: Frame) -> None:
        out = fr.discharged
        if len(out):
            self.mass += float(self.world.mass[out].sum())
            self.count += len(out)
            self.last_out_time = fr.t_flow
        self.t.append(fr.t_flow)
        self.cum_mass.append(self.mass)


class ArchDetector:
    """Arched: nothing discharged for a window while disks remain and barely move."""

    def __init__(self, world: World, discharge: DischargeCounter, window: float, speed: float):
        self.world, self.discharge = world, discharge
        self.window, self.speed = window, speed
        self.arched = False
        self.arch: dict | None = None

    def observe(self, fr: Frame) -> None:
        st = fr.state
        if len(st.pid) == 0 or fr.t_flow - self.discharge.last_out_time < self.window:
            return
        if float(np.hypot(st.vel[:, 0], st.vel[:, 1]).mean()) > self.speed:
            return
        self.arched = True
        self.arch = find_arch(self.world, st, fr.contacts)


def find_arch(world: World, st: State, contacts: Contacts) -> dict | None:
    """The lowest chain of touching disks that spans from the left wall to the right wall.

    Disks are added from the bottom up (union-find); the first height at which the two walls
    connect through contacts holds the arch, and a shortest path between them is its chain.
    """
    left, right = (world.wall_code(name) for name in world.geom.arch_walls)
    pos = dict(zip(st.pid.tolist(), st.pos.tolist()))
    adj: dict[int, set] = {}
    for a, b in zip(contacts.a.tolist(), contacts.b.tolist()):
        if a in pos and (b in pos or b in (left, right)):
            adj.setdefault(a, set()).add(b)
            adj.setdefault(b, set()).add(a)
    parent: dict[int, int] = {}

    def root(u):
        while parent[u] != u:
            parent[u] = parent[parent[u]]
            u = parent[u]
        return u

    parent[left], parent[right] = left, right
    added: set[int] = set()
    for pid in sorted(pos, key=lambda p: pos[p][1]):
        parent[pid] = pid
        added.add(pid)
        for nb in adj.get(pid, ()):
            if nb in added or nb in (left, right):
                parent[root(nb)] = root(pid)
        if root(left) == root(right):
            chain = _shortest_path(adj, left, right, added)
            ys = [pos[p][1] for p in chain]
            xs = [pos[p][0] for p in chain]
            return dict(particles=chain, height=float(np.mean(ys)), y_min=float(min(ys)),
                        y_max=float(max(ys)), x=float(np.mean(xs)),
                        axial_position=float(np.mean(ys)) / world.geom.rise * world.geom.length)
    return None


def _shortest_path(adj, src, dst, allowed) -> list[int]:
    prev = {src: None}
    queue = [src]
    for u in queue:
        if u == dst:
            break
        for v in sorted(adj.get(u, ())):
            if v not in prev and (v in allowed or v == dst):
                prev[v] = u
                queue.append(v)
    path, u = [], prev.get(dst)
    while u is not None and u != src:
        path.append(int(u))
        u = prev[u]
    return path[::-1]


class SettleMonitor:
    """PFC's `solve` criterion: mean unbalanced force over mean contact force, and KE per mass.

    The unbalanced force needs two velocity reads one step apart: the monitor asks the loop for
    one extra step (`observe` then `after_step`), removing the global damping's share.
    """

    def __init__(self, world: World):
        self.world = world
        self.t: list[float] = []
        self.ratio: list[float] = []
        self.ke: list[float] = []
        self._before: State | None = None

    def before_step(self) -> None:
        self._before = self.world.read_state()

    def after_step(self) -> tuple[float, float]:
        w, b = self.world, self._before
        st = w.read_state()
        same = np.array_equal(b.pid, st.pid)
        keep = self.world.space.damping ** w.dt
        m = w.mass[st.pid]
        if same and len(st.pid):
            dv = st.vel - b.vel * keep
            unbal = m * np.hypot(dv[:, 0], dv[:, 1]) / w.dt
            c = w.read_contacts()
            fc = c.force(w.dt)
            ratio = float(unbal.mean() / fc.mean()) if len(fc) and fc.mean() > 0 else math.inf
        else:
            ratio = math.inf
        v2 = (st.vel ** 2).sum(axis=1)
        ke = float(0.5 * (m * v2).sum() / m.sum()) if len(m) else 0.0
        self.t.append(w.time)
        self.ratio.append(ratio)
        self.ke.append(ke)
        return ratio, ke

