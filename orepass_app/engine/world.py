"""The pymunk space: walls, disks, the step, and bulk state reads (the engine's one pymunk user).

Conventions fixed here, each because pymunk's game defaults are not granular physics:
- Chipmunk multiplies the two shapes' friction (and elasticity). Particles get sqrt(mu_pp) and
  walls mu_pw / sqrt(mu_pp), so a particle pair sees mu_pp and a particle-wall pair mu_pw.
- Every disk has the mass and moment of inertia of a sphere of its diameter; a polygon has the
  mass of its outline area times two thirds of its sieve size (the rule that gives a disk its
  sphere's mass) and 0.8 times its plate moment (see `grain_shapes.py`).
- Collision slop is a fraction of the smallest diameter (pymunk's 0.1 would be 10 cm in SI).
- The spatial hash (cell about one largest diameter) replaces the default bounding-box tree.
- Each wall is its own static body, so contact impulses say which wall carried them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pymunk
import pymunk.batch as pb

from . import contact_kernels
from .geometry import Vessel, sizes_as_diameters
from .grain_shapes import SPHERE_FACTOR
from .packing import Fill

_BODY_FIELDS = (pb.BodyFields.BODY_ID | pb.BodyFields.ANGLE | pb.BodyFields.POSITION
                | pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY)
_BODY_COLUMNS = 6            # angle, x, y, vx, vy, w: pymunk's order of the fields
_ARB_FIELDS_EFFECTS = (pb.ArbiterFields.BODY_A_ID | pb.ArbiterFields.BODY_B_ID
                       | pb.ArbiterFields.CONTACT_COUNT | pb.ArbiterFields.TOTAL_IMPULSE
                       | pb.ArbiterFields.NORMAL)      # what effects read: no contact point
_ARB_FIELDS = _ARB_FIELDS_EFFECTS | pb.ArbiterFields.POINT_A_1
_SET_FORCE, _SET_TORQUE = pb.BodyFields.FORCE, pb.BodyFields.TORQUE    # pymunk writes force first


@dataclass
class State:
    """Bulk particle state; `pid` indexes the World's per-particle arrays (radius, mass)."""

    pid: np.ndarray        # (N,) int
    pos: np.ndarray        # (N, 2) m
    vel: np.ndarray        # (N, 2) m/s
    angvel: np.ndarray     # (N,) rad/s
    angle: np.ndarray | None = None   # (N,) rad


@dataclass
class Contacts:
    """Active contacts. `b` is a particle id, or -(wall index + 1) for a wall."""

    a: np.ndarray          # (M,) int, always a particle
    b: np.ndarray          # (M,) int
    impulse: np.ndarray    # (M, 2) N s on particle a during the last step
    normal: np.ndarray     # (M, 2) unit contact normal
    point: np.ndarray | None   # (M, 2) m, contact point on a's surface; None in the
                               # effects' read (read_contacts(points=False))

    @property
    def normal_impulse(self) -> np.ndarray:
        """Normal component of the impulse (>= 0 pushes a away from b), N s."""
        return np.abs((self.impulse * self.normal).sum(axis=1))

    def force(self, dt: float) -> np.ndarray:
        return np.hypot(self.impulse[:, 0], self.impulse[:, 1]) / dt


class _BodyCodes:
    """pymunk body id -> particle id (>= 0) or wall code (< 0), for whole arrays at once.

    The ids are addresses, spread over hundreds of MB: a hash table (contact_kernels.id_table)
    small enough to stay in cache maps them. Ids not registered (a body added later, e.g. a
    test segment) map to UNKNOWN, which is neither a particle nor a wall of this World."""

    UNKNOWN = contact_kernels.UNKNOWN

    def __init__(self, ids: np.ndarray, codes: np.ndarray):
        ids = np.asarray(ids, dtype=np.uint64)
        if len(np.unique(ids)) != len(ids) or np.any(ids == 0):
            raise ValueError("body ids must be distinct addresses (never 0)")
        self.tables = contact_kernels.id_table(ids, np.asarray(codes, dtype=np.int64))

    def lookup(self, ids: np.ndarray) -> np.ndarray:
        return contact_kernels.lookup_codes(np.ascontiguousarray(ids, dtype=np.uint64),
                                            *self.tables)


class World:
    """A pymunk space holding one ore pass and its particles."""

    def __init__(self, scenario, geom: Vessel, fill: Fill, effects: Sequence = ()):
        self.scenario, self.geom = scenario, geom
        sol, mat = scenario.solver, scenario.material
        self.dt = sol.dt_s
        d_min, d_max = sizes_as_diameters(scenario.particles)
        space = pymunk.Space()
        space.gravity = (0.0, -sol.gravity)
        space.iterations = sol.iterations
        space.collision_slop = sol.slop_fraction * d_min
        extent = d_max if fill.shapes is None else 2 * float(fill.shapes.circumradius.max())
        space.use_spatial_hash(extent, max(1000, 2 * len(fill.radii)))
        self.space = space

        sq_e = math.sqrt(mat.restitution_particle)
        self.wall_names: list[str] = []
        self._wall_shapes: dict[str, tuple] = {}
        for wall in geom.walls():
            body = pymunk.Body(body_type=pymunk.Body.STATIC)
            a, b = geom.segment(wall)
            seg = pymunk.Segment(body, a, b, geom.thickness)
            seg.elasticity = mat.restitution_wall / sq_e if sq_e > 0 else 0.0
            space.add(body, seg)
            self._wall_shapes[wall.name] = (body, seg)
            self.wall_names.append(wall.name)

        n = len(fill.radii)
        self.radius = fill.radii.astype(float)      # half the sieve size (a disk's radius)
        self.shapes = fill.shapes
        if fill.shapes is None:
            self.mass = mat.density * 4.0 / 3.0 * math.pi * self.radius ** 3
            self.inertia = 0.4 * self.mass * self.radius ** 2
            self.area = math.pi * self.radius ** 2
        else:
            self.area = fill.shapes.area
            self.mass = mat.density * self.area * (4.0 / 3.0) * self.radius   # 2/3 sieve size
            self.inertia = SPHERE_FACTOR * self.mass * fill.shapes.polar_moment / self.area
        self._bodies = []
        for i in range(n):
            body = pymunk.Body(self.mass[i], self.inertia[i])
            body.position = tuple(fill.positions[i])
            shape = self._grain_shape(body, i)
            shape.elasticity = sq_e
            space.add(body, shape)
            self._bodies.append(body)
        self.register_bodies()
        self.alive = np.ones(n, dtype=bool)
        self._n_alive = n
        self.set_friction(mat.friction_particle, mat.friction_wall)
        self._buf = pb.Buffer()
        self._set_buf = pb.Buffer()
        self.steps = 0
        self.time = 0.0
        self.effects = [e for e in effects if not e.is_off]
        self._torque = np.zeros(n)
        self._force = np.zeros((n, 2))
        self._force_added = self._torque_added = False
        for effect in self.effects:
            effect.setup(self)

    def _grain_shape(self, body: pymunk.Body, i: int) -> pymunk.Shape:
        """A Circle for a disk (or a polygon rounded all the way), else a rounded Poly."""
        shapes = self.shapes
        if shapes is None or len(shapes.core[i]) == 0:
            return pymunk.Circle(body, self.radius[i])
        return pymunk.Poly(body, shapes.core[i].tolist(), radius=float(shapes.corner_radius[i]))

    def register_bodies(self) -> None:
        """Build the body id -> particle / wall lookup (again after a deep copy of the World:
        a copied pymunk Body gets a new id)."""
        self._last_layout = None
        walls = [(-(k + 1), self._wall_shapes[name][0].id)
                 for k, name in enumerate(self.wall_names) if name in self._wall_shapes]
        self._ids = _BodyCodes(
            np.array([b.id for b in self._bodies] + [i for _, i in walls], dtype=np.uint64),
            np.array(list(range(len(self._bodies))) + [c for c, _ in walls], dtype=np.int64))
        self._n_walls = len(self.wall_names)
        self._pair_base = len(self._bodies) + self._n_walls   # contact sort key: a * base + b

    # -- stepping -------------------------------------------------------------------------
    def step(self) -> None:
        if self.effects:
            self._apply_effects()
        self.space.step(self.dt)
        self.steps += 1
        self.time = self.steps * self.dt

    def set_friction(self, particle: float, wall: float) -> None:
        """Give each pair its coefficient under Chipmunk's product rule (see module doc)."""
        sq = math.sqrt(particle)
        for body in self._bodies:
            for shape in body.shapes:
                shape.friction = sq
        for _, seg in self._wall_shapes.values():
            seg.friction = wall / sq if sq > 0 else 0.0

    def set_damping(self, kept_per_second: float) -> None:
        """Global viscous damping: fraction of velocity kept after one second (1 = none)."""
        self.space.damping = kept_per_second

    def _apply_effects(self) -> None:
        """Let each effect add forces/torques from the last step's state, then set them all
        with one bulk call (Chipmunk clears forces after every step). Steps on which no
        effect acts (one that refreshes something every few steps) read nothing, and
        forces are written only when an effect added some."""
        acting = [e for e in self.effects if e.acts_on_step(self.steps)]
        if not acting:
            return
        ids, f = self._raw_bodies()
        n_rows = len(ids)
        rows, pid = self._layout(ids)
        st = self._state_from(rows, pid, f)     # copies: the contact read reuses the buffer
        contacts = (self.read_contacts(touching=True, points=False)
                    if any(e.needs_contacts for e in acting) else None)
        self._force_added = self._torque_added = False
        for effect in acting:
            effect.apply(self, st, contacts)
        if self._force_added or self._torque_added:
            self._write_forces(n_rows, rows, pid)

    def _write_forces(self, n_rows: int, rows: np.ndarray, pid: np.ndarray) -> None:
        """Forces and torques added this step, one bulk write of only the fields added to
        (Chipmunk has zeroed both after the last step, so a field left out stays zero)."""
        force, torque = self._force_added, self._torque_added
        out = contact_kernels.body_rows(n_rows, rows, pid, self._force, self._torque, force,
                                        torque)
        fields = (_SET_FORCE | _SET_TORQUE if force and torque else
                  _SET_FORCE if force else _SET_TORQUE)
        self._set_buf.set_float_buf(out)
        pb.set_space_bodies(self.space, fields, self._set_buf)

    def add_torque(self, torque: np.ndarray) -> None:
        """Add torques (N m) for the coming step, one per particle id (effects call this)."""
        if self._torque_added:
            self._torque += torque
        else:
            self._torque[:] = torque
            self._torque_added = True

    def add_force(self, force: np.ndarray) -> None:
        """Add forces (N), shape (n_particles, 2), for the coming step."""
        if self._force_added:
            self._force += force
        else:
            self._force[:] = force
            self._force_added = True

    # -- bulk reads -----------------------------------------------------------------------
    def _codes(self, ids: np.ndarray) -> np.ndarray:
        return self._ids.lookup(ids)

    def _raw_bodies(self) -> tuple[np.ndarray, np.ndarray]:
        """Body ids and (angle, x, y, vx, vy, w) rows in pymunk's order (walls included):
        views of the read buffer, valid until the next read (which reuses its memory)."""
        buf = self._buf
        buf.clear()
        pb.get_space_bodies(self.space, _BODY_FIELDS, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp).view(np.uint64)
        return ids, np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, _BODY_COLUMNS)

    def read_state(self) -> State:
        ids, f = self._raw_bodies()
        return self._state_from(*self._layout(ids), f)

    def _layout(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which rows of a body read are particles, in particle order, and their ids; kept
        while pymunk lists the same bodies in the same order (most steps)."""
        last = self._last_layout
        if last is not None and np.array_equal(last[0], ids):
            return last[1], last[2]
        codes = self._codes(ids)
        keep = np.flatnonzero(codes >= 0)       # static wall bodies are listed too
        rows = keep[np.argsort(codes[keep])]    # stable particle order for the observers
        self._last_layout = (ids.copy(), rows, codes[rows])
        return rows, codes[rows]

    def _state_from(self, rows: np.ndarray, pid: np.ndarray, f: np.ndarray) -> State:
        f = np.take(f, rows, axis=0)    # a copy (the buffer's memory is reused by the next
        # read), and a third of the time of f[rows]: take gathers whole rows
        return State(pid=pid.copy(), pos=f[:, 1:3], vel=f[:, 3:5], angvel=f[:, 5],
                     angle=f[:, 0])

    def read_contacts(self, touching: bool = False, points: bool = True) -> Contacts:
        """Contacts that carried an impulse in the last step; with `touching`, every pair in
        contact (cohesion acts on grains that touch while pulling apart). `points` False
        leaves the contact points out (`point` None): the effects' read, a fifth cheaper.

        Sorted by (a, b): Chipmunk's arbiter set is ordered by memory address, which differs
        between processes, and the effects' sums over contacts must not."""
        buf = self._buf
        buf.clear()
        pb.get_space_arbiters(self.space, _ARB_FIELDS if points else _ARB_FIELDS_EFFECTS, buf)
        ints = np.frombuffer(buf.int_buf(), dtype=np.uintp).reshape(-1, 3)
        f = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 6 if points else 4)
        a, b, impulse, normal, point = contact_kernels.sorted_contacts(
            ints, f, *self._ids.tables, self._pair_base, self._n_walls, touching)
        return Contacts(a=a, b=b, impulse=impulse, normal=normal,
                        point=point if points else None)

    # -- changes --------------------------------------------------------------------------
    def remove_particles(self, pids: np.ndarray) -> None:
        for i in np.asarray(pids, dtype=int):
            if self.alive[i]:
                body = self._bodies[i]
                self.space.remove(body, *body.shapes, *body.constraints)
                self.alive[i] = False
                self._n_alive -= 1

    def remove_wall(self, name: str) -> None:
        body, seg = self._wall_shapes.pop(name)
        self.space.remove(body, seg)

    def body(self, pid: int) -> pymunk.Body:
        """The pymunk body of one particle, for test and validation set-ups (not the hot loop)."""
        return self._bodies[pid]

    def wall(self, name: str) -> tuple[pymunk.Body, pymunk.Segment]:
        """The static body and segment of a wall still present."""
        return self._wall_shapes[name]

    def walls_present(self) -> list[str]:
        return list(self._wall_shapes)

    def lock_rotation(self, pids=None) -> None:
        """Infinite moment of inertia: the disks slide but never roll (a diagnosis tool)."""
        for i in range(len(self._bodies)) if pids is None else pids:
            self._bodies[i].moment = float("inf")

    def has_wall(self, name: str) -> bool:
        return name in self._wall_shapes

    def wall_code(self, name: str) -> int:
        return -(self.wall_names.index(name) + 1)

    @property
    def n_alive(self) -> int:
        return self._n_alive
