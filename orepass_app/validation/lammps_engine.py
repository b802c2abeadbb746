"""The same silo or ore pass in LAMMPS granular (soft-sphere Hertz-Mindlin), for cross-checks.

Optional: needs the PyPI packages `lammps` (built with the GRANULAR package) and `mpich`. Nothing
else in orepass imports this module, and nothing here is needed to run orepass.

What is the same as orepass (`engine.simulation.run`):
- the particles: `packing.generate_fill` with the same seed gives the same start positions and
  radii; each disk has a sphere's mass (rho 4/3 pi r^3; LAMMPS `atom_style sphere` keeps sphere
  mass and I = 0.4 m r^2 in 2D) and the scenario's density;
- the walls: the inner faces of `geometry.Vessel.walls()` (ore pass: gate, the two inclined
  walls; silo: floor with the orifice, vertical walls; the feed box above the top), each a
  `fix wall/gran/region` on a slab obstacle whose inner face is the orepass wall face;
- the procedure: fill and settle with the gate closed under viscous damping (the same decay rate
  per second as `procedure.fill_damping`), with `procedure.fill_friction` if set; delete what lies
  above the trim height, remove the feed box; open the gate, damping off, the material's friction;
  flow for `procedure.flow_time_s`, deleting what falls below `procedure.remove_below_mm`;
- the measurements: orepass's own `observe.ProbeSampler` (same circles, same steady-speed rule),
  the same least-squares discharge rate after `observe.steady_after_s`, the same arch rule
  (nothing discharged for `procedure.arch_window_s` while the mean speed is below
  `procedure.arch_speed`).

What differs (on purpose: that is what the cross-check tests): contacts are soft Hertz-Mindlin
with viscoelastic damping set from the restitution (`damping coeff_restitution`), integrated
explicitly (velocity Verlet) at a time step set by the Rayleigh limit, where pymunk uses hard
contacts solved by sequential impulses. Settling ends on the kinetic-energy criterion
(`procedure.settle_ke`, after `settle_min_s`, at most `settle_max_s`); PFC's force ratio is not
computed here.

Contact stiffness. Real rock (E ~ 50 GPa) would need dt ~ 1e-7 s. A soft E keeps the step large
while overlaps stay small: with E = 1e7 Pa, nu = 0.3, the static overlap under the weight of a
0.3 m column of 7 mm disks is about 1% of a diameter. The Rayleigh time
    t_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766),  G = E / (2 (1 + nu))
is 2.7e-4 s for R = 3 mm, rho = 2630 kg/m3; the step is `dt_fraction` (0.15) of t_R of the
smallest disk, i.e. 4e-5 s for the 6-8 mm test pass. The Hertz contact time of a 1 m/s impact
of two such disks is about 7e-4 s, resolved by ~18 steps.
"""

from __future__ import annotations

import ctypes
import functools
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Sequence

import numpy as np

from ..engine.geometry import Vessel, build_geometry, probe_points, sizes_as_diameters
from ..engine.observers import ProbeSampler
from ..engine.packing import generate_fill
from ..engine.simulation import steady_rate
from ..engine.scenario import mm

SETTLE_CHECK_S = 0.05      # as engine.simulation.SETTLE_CHECK_S
ARCH_CHECK_S = 0.05        # as engine.simulation.ARCH_CHECK_S
N_TYPES = 8                # radius bins, so the fill damping can scale with each disk's mass


@dataclass(frozen=True)
class LammpsSettings:
    """The LAMMPS contact model and step; not in the scenario (orepass has no soft contacts)."""

    youngs_modulus: float = 1.0e7     # Pa, particles and walls
    poisson: float = 0.3
    dt_fraction: float = 0.15         # time step as a fraction of the smallest disk's t_R
    skin_fraction: float = 0.25       # neighbour skin, in smallest diameters
    tangential_damping: float = 1.0   # x_gamma_t of `tangential mindlin NULL x mu`
    # LAMMPS's own laws for what orepass's rolling_resistance and cohesion stand in for, to
    # make hidden-effect data with another engine (benchmarks/lammps_hidden.py); 0 = off.
    # `rolling sds`: a spring-dashpot-slider on the rolling displacement whose moment is
    # capped at mu_roll R_eff F_n (orepass: mu_r R_eff F_n, applied at once, no spring).
    rolling_mu: float = 0.0
    rolling_stiffness: float = 1000.0  # k_roll, N/m
    rolling_damping: float = 0.5      # gamma_roll, N s/m
    # the `jkr` normal law (Johnson-Kendall-Roberts): surface energy gamma in J/m2, pull-off
    # force 3 pi gamma R_eff, acting beyond contact until the pull-off distance (orepass's
    # capillary cohesion: 4 pi gamma R_eff while touching, no range)
    surface_energy: float = 0.0
    # the normal damping law: coeff_restitution (restitution exact at every speed; LAMMPS
    # allows it with Hertz only) or viscoelastic (Brilliantov; the one jkr takes too), whose
    # prefactor is set so that two grains of the mean size meeting head-on at
    # DAMPING_REF_SPEED rebound with the scenario's restitution (viscoelastic_prefactor)
    damping: str = "coeff_restitution"


def rayleigh_time(radius: float, density: float, youngs: float, poisson: float) -> float:
    """Rayleigh wave time of a sphere, the usual stability limit of Hertzian DEM, s."""
    shear = youngs / (2.0 * (1.0 + poisson))
    return math.pi * radius * math.sqrt(density / shear) / (0.1631 * poisson + 0.8766)


DAMPING_REF_SPEED = 1.0     # m/s: a grain's impact speed in a flowing pass


@functools.lru_cache(maxsize=None)      # a pure function, asked per wall at settle and release
def viscoelastic_prefactor(e: float, radius: float, density: float, youngs: float,
                           poisson: float, speed: float = DAMPING_REF_SPEED) -> float:
    """eta_n0 (1/(m s)) of LAMMPS's `damping viscoelastic` that gives restitution `e` to a
    head-on impact of two equal spheres at `speed`: the contact integrated in 1D
    (m* d'' = -4/3 E* R*^0.5 d^1.5 - eta_n0 sqrt(R* d) m* d') and eta_n0 found by bisection
    (e falls as eta_n0 grows)."""
    r_eff, e_eff = radius / 2, youngs / (2 * (1 - poisson ** 2))
    m_eff = density * 4 / 3 * math.pi * radius ** 3 / 2
    k = 4 / 3 * e_eff * math.sqrt(r_eff) / m_eff
    t_c = 2.87 * (m_eff ** 2 / (r_eff * (4 / 3 * e_eff) ** 2 * speed)) ** 0.2  # Hertz time
    dt = t_c / 4000

    def rebound(eta: float) -> float:
        d, v = 0.0, speed
        for _ in range(40000):
            a = -k * d ** 1.5 - eta * math.sqrt(r_eff * d) * v
            v += a * dt
            d += v * dt
            if d <= 0.0:
                return max(0.0, -v / speed)
        return 0.0

    lo, hi = 0.0, 1.0
    while rebound(hi) > e:
        hi *= 4
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rebound(mid) > e else (lo, mid)
    return 0.5 * (lo + hi)


def time_step(scenario, settings: LammpsSettings) -> float:
    d_min, _ = sizes_as_diameters(scenario.particles)
    return settings.dt_fraction * rayleigh_time(d_min / 2, scenario.material.density,
                                                settings.youngs_modulus, settings.poisson)


# -- finding the library ------------------------------------------------------------------------

_LOADED: tuple[bool, str] | None = None


def _preload_mpi() -> None:
    """The `lammps` wheel links libmpi.so.12, which the `mpich` wheel puts in <prefix>/lib: a
    directory the loader does not search. Load it by path first (RTLD_GLOBAL), so the dynamic
    loader finds it by soname when liblammps is opened."""
    for base in (sys.prefix, sys.base_prefix, os.environ.get("CONDA_PREFIX", "")):
        if not base:
            continue
        lib = Path(base) / "lib" / "libmpi.so.12"
        if lib.exists():
            try:
                ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
                return
            except OSError:
                continue


def new_lammps():
    """A LAMMPS instance writing no log and no screen output (raises ImportError/OSError)."""
    _preload_mpi()
    from lammps import lammps

    return lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])


def available() -> tuple[bool, str]:
    """(True, version) when LAMMPS with pair granular and fix wall/gran/region runs here, else
    (False, the reason). Creates one instance in this process (and so initialises MPI here:
    call it in a worker process, see `check_in_subprocess`, before forking other workers)."""
    global _LOADED
    if _LOADED is not None:
        return _LOADED
    try:
        lmp = new_lammps()
    except ImportError as exc:
        _LOADED = (False, f"the Python package `lammps` is not installed ({exc}); "
                          f"install it with `pip install lammps mpich`")
        return _LOADED
    except Exception as exc:  # OSError from the loader, LAMMPS errors
        _LOADED = (False, f"LAMMPS did not start: {type(exc).__name__}: {exc}")
        return _LOADED
    try:
        missing = [f"{kind} {style}" for kind, style in
                   (("pair", "granular"), ("fix", "wall/gran/region"))
                   if not lmp.has_style(kind, style)]
        if not lmp.has_package("GRANULAR") or missing:
            _LOADED = (False, f"LAMMPS {lmp.version()} lacks the GRANULAR package "
                              f"({', '.join(missing) or 'GRANULAR'} missing)")
        else:
            _LOADED = (True, f"LAMMPS {lmp.version()} with GRANULAR")
    finally:
        lmp.close()
    return _LOADED


def _worker_pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes forked from this one before it ever loads LAMMPS: each initialises its
    own MPI (a singleton), and this process stays free of MPI, so later forks (orepass's
    `runs.executors.run_jobs`) stay safe. Forking, unlike spawning, does not re-import
    `__main__`."""
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


def check_in_subprocess() -> tuple[bool, str]:
    """`available()` asked in a worker process, so this process never loads MPI."""
    try:
        with _worker_pool(1) as pool:
            return pool.submit(available).result(timeout=120)
    except Exception as exc:
        return False, f"the availability check failed: {type(exc).__name__}: {exc}"


# -- the result ---------------------------------------------------------------------------------

@dataclass
class LammpsResult:
    """What `engine.simulation.RunResult` reports, from LAMMPS, plus the contact model and guard counts."""

    scenario: str
    seed: int
    n_generated: int
    n_particles: int                 # in the vessel at release
    arched: bool
    flow_velocity: float | None      # m/s, mean of the probes' steady downward speeds
    probes: dict[str, float | None]  # probe id -> steady downward speed, m/s
    probe_detail: dict[str, dict]    # probe id -> its steady window (as RunResult's)
    discharge_rate: float | None     # kg/s, least-squares slope after steady_after_s
    discharged_mass: float           # kg
    mass_at_release: float           # kg
    sim_time: float                  # s, from the start of the fill
    flow_time: float                 # s, since the gate opened
    wall_time: float                 # s, everything (setup, settle, flow)
    wall_settle: float
    wall_flow: float
    steps: int
    dt: float
    end_reason: str                  # empty | arched | time_cap | stopped
    settle: dict
    escaped_settle: int              # centres beyond a wall face by > r/2 while the gate was shut
    escaped_flow: int                # disks that went through a side wall after release
    spilled: int                     # disks that went over the top of a wall after release
    lost: int                        # atoms LAMMPS lost through its box
    max_outside_settle_mm: float     # deepest centre beyond a wall face while the gate was shut
    discharged_before_release: int   # centres below the gate before it opened (must be 0)
    settled_gate_overlap_mm: float   # deepest disk into the gate / floor face after settling
    settled_side_overlap_mm: float   # deepest disk into a side-wall face after settling
    contact_model: dict
    series: dict = field(default_factory=dict, repr=False)

    @property
    def speed(self) -> float:
        """Simulated seconds per wall-clock second, whole run."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.nan

    def to_json_dict(self, with_series: bool = False) -> dict:
        d = asdict(self)
        d["speed"] = self.speed
        if not with_series:
            d.pop("series")
        return d


# -- geometry -----------------------------------------------------------------------------------

def _wall_region(name: str, wall, slab: float, zlim: float) -> str:
    """A LAMMPS region (side out) for one wall: a slab whose inner face is the wall's face.

    Horizontal faces become blocks, others prisms with horizontal ends (tilt xy along the wall).
    """
    (ax, ay), (bx, by) = wall.a, wall.b
    ox, oy = wall.outward
    if abs(by - ay) < 1e-12:                                     # floor or gate
        x0, x1 = sorted((ax, bx))
        y0, y1 = (ay - slab, ay) if oy < 0 else (ay, ay + slab)
        return (f"region {name} block {x0:.9g} {x1:.9g} {y0:.9g} {y1:.9g} "
                f"{-zlim:g} {zlim:g} side out units box")
    (lx, ly), (hx, hy) = sorted(((ax, ay), (bx, by)), key=lambda p: p[1])
    along = math.hypot(hx - lx, hy - ly)
    sin_t = abs(hy - ly) / along                                 # wall's angle to horizontal
    h = slab / sin_t * (1.0 if ox > 0 else -1.0)                 # horizontal slab width
    x0, x1 = sorted((lx, lx + h))
    return (f"region {name} prism {x0:.9g} {x1:.9g} {ly:.9g} {hy:.9g} {-zlim:g} {zlim:g} "
            f"{hx - lx:.9g} 0 0 side out units box")


def _contact_args(s: LammpsSettings, e: float, mu: float, scenario) -> str:
    """A pair_coeff / wall/gran model: Hertz-Mindlin from the material, or JKR where a
    surface energy is set, with rolling sds where a rolling coefficient is. Restitution `e`
    is LAMMPS's own coefficient (coeff_restitution) or sets the viscoelastic prefactor."""
    E, nu = s.youngs_modulus, s.poisson
    if s.damping == "coeff_restitution":
        if s.surface_energy > 0:
            raise ValueError("LAMMPS takes no coeff_restitution damping with the jkr law: "
                             "set LammpsSettings(damping='viscoelastic')")
        eta = e
    elif s.damping == "viscoelastic":
        d_min, d_max = sizes_as_diameters(scenario.particles)
        eta = viscoelastic_prefactor(e, (d_min + d_max) / 4, scenario.material.density, E, nu)
    else:
        raise ValueError(f"damping {s.damping!r}: coeff_restitution or viscoelastic")
    normal = (f"jkr {E:g} {eta:.6g} {nu:g} {s.surface_energy:g}" if s.surface_energy > 0
              else f"hertz/material {E:g} {eta:.6g} {nu:g}")
    args = (f"{normal} damping {s.damping} "
            f"tangential mindlin NULL {s.tangential_damping:g} {mu:g}")
    if s.rolling_mu > 0:
        args += f" rolling sds {s.rolling_stiffness:g} {s.rolling_damping:g} {s.rolling_mu:g}"
    return args


# -- the run ------------------------------------------------------------------------------------

class LammpsSimulation:
    """The seed's procedure in LAMMPS, phase by phase (mirrors `engine.simulation.Simulation`)."""

    def __init__(self, scenario, seed: int, settings: LammpsSettings | None = None):
        self.wall0 = time.perf_counter()
        self.scenario, self.seed = scenario, seed
        self.settings = s = settings or LammpsSettings()
        self.geom: Vessel = build_geometry(scenario)
        fill = generate_fill(scenario, self.geom, np.random.default_rng(seed))
        self.radius = fill.radii.astype(float)
        mat, pr, ob = scenario.material, scenario.procedure, scenario.observe
        self.mass = mat.density * 4.0 / 3.0 * math.pi * self.radius ** 3
        self.dt = time_step(scenario, s)
        self.n_probe = max(1, round(ob.probe_interval_s / self.dt))
        self.n_settle = max(1, round(SETTLE_CHECK_S / self.dt))
        self.n_arch = max(1, round(ARCH_CHECK_S / self.dt))
        self.steps = 0
        self.lost = 0
        self.escaped_settle = self.escaped_flow = self.spilled = 0
        self._been_above: set[int] = set()
        self._escaped: set[int] = set()
        self.max_outside_settle = 0.0
        self.below_before_release = 0
        self.settled_overlap = (math.nan, math.nan)
        self.end_reason = "stopped"
        self.settle_info = dict(converged=False, time=0.0, ke=None)
        self.t_release: float | None = None
        self.release_step = 0
        self.n_release = 0
        self.mass_release = 0.0
        self.discharged = SimpleNamespace(mass=0.0, count=0, t=[], cum_mass=[],
                                          last_out_time=0.0)
        self.wall_settle = self.wall_flow = 0.0
        self._fresh = True                 # the next run needs LAMMPS's setup (`pre yes`)
        self.lmp = new_lammps()
        self._build(fill)
        self.probes = ProbeSampler(probe_points(scenario, self.geom), mm(ob.probe_radius_mm),
                                   SimpleNamespace(radius=self.radius,
                                                   area=math.pi * self.radius ** 2))
        self.remove_below = mm(pr.remove_below_mm)

    @property
    def time(self) -> float:
        return self.steps * self.dt

    # -- setup --------------------------------------------------------------------------------
    def _build(self, fill) -> None:
        sc, s, geom = self.scenario, self.settings, self.geom
        mat, pr = sc.material, sc.procedure
        d_min, d_max = sizes_as_diameters(sc.particles)
        self.slab = slab = max(2.0 * d_max, geom.thickness)
        walls = geom.walls(with_box=True)
        xs = [p[0] for w in walls for p in (w.a, w.b)]
        ys = [p[1] for w in walls for p in (w.a, w.b)]
        top = max(ys + [float(fill.positions[:, 1].max())])
        pad = slab + 2 * d_max
        xlo, xhi = min(xs) - pad, max(xs) + pad
        ylo = min(ys + [mm(sc.procedure.remove_below_mm)]) - max(0.3, 20 * d_max)
        yhi = top + 0.5 * (top - min(ys)) + pad
        zlim = 10.0 * (xhi - xlo + yhi - ylo)
        edges = np.linspace(self.radius.min(), self.radius.max() * (1 + 1e-9), N_TYPES + 1)
        self.types = np.clip(np.searchsorted(edges, self.radius, side="right"), 1, N_TYPES)
        L = self.lmp
        L.commands_string(f"""
            units si
            dimension 2
            atom_style sphere
            atom_modify map array
            boundary f f p
            comm_modify vel yes
            region box block {xlo:.9g} {xhi:.9g} {ylo:.9g} {yhi:.9g} -{d_max:g} {d_max:g}
            create_box {N_TYPES} box
            thermo_modify lost ignore
            neighbor {s.skin_fraction * d_min:g} bin
            neigh_modify delay 0 every 1 check yes
            timestep {self.dt:.9g}
        """)
        n = len(self.radius)
        ids = list(range(1, n + 1))
        xyz = np.column_stack([fill.positions, np.zeros(n)]).ravel().tolist()
        L.create_atoms(n, ids, self.types.tolist(), xyz)
        # per-atom size and mass, by id (atom_modify map array)
        cmds = []
        for i in range(n):
            cmds.append(f"set atom {i + 1} diameter {2 * self.radius[i]:.17g} "
                        f"density {mat.density:.17g}")
        L.commands_list(cmds)
        got = self._read()
        want = self.mass[got["id"] - 1]
        if not np.allclose(got["mass"], want, rtol=1e-6):
            raise RuntimeError("LAMMPS did not give the disks a sphere's mass "
                               f"(max error {np.max(np.abs(got['mass'] / want - 1)):.2e})")
        self._walls = {}
        for w in walls:
            L.command(_wall_region(f"r_{w.name}", w, slab, zlim))
        L.commands_string(f"""
            fix grav all gravity {sc.solver.gravity:.9g} vector 0 -1 0
            fix nve all nve/sphere
            fix twod all enforce2d
        """)
        mu = mat.friction_particle if math.isnan(pr.fill_friction) else pr.fill_friction
        mu_w = mat.friction_wall if math.isnan(pr.fill_friction) else pr.fill_friction
        self._set_contacts(mu, mu_w, [w.name for w in walls])
        # fill damping: velocity kept per second = fill_damping, for every disk (gamma ~ mass,
        # per radius bin), rotation likewise (gamma ~ I = 0.4 m r^2)
        lam = -math.log(pr.fill_damping)
        r_t = np.array([self.radius[self.types == k].mean() if (self.types == k).any()
                        else self.radius.mean() for k in range(1, N_TYPES + 1)])
        m_t = mat.density * 4 / 3 * math.pi * r_t ** 3
        i_t = 0.4 * m_t * r_t ** 2
        ref_m, ref_i = m_t.mean(), i_t.mean()
        L.command(f"fix visc all viscous {lam * ref_m:.9g} "
                  + " ".join(f"scale {k + 1} {m_t[k] / ref_m:.9g}" for k in range(N_TYPES)))
        L.command(f"fix vrot all viscous/sphere {lam * ref_i:.9g} "
                  + " ".join(f"scale {k + 1} {i_t[k] / ref_i:.9g}" for k in range(N_TYPES)))

    def _set_contacts(self, mu: float, mu_w: float, wall_names: Sequence[str]) -> None:
        """pair_coeff for particles, one wall/gran/region fix per wall (re-created)."""
        s, mat = self.settings, self.scenario.material
        e_p = max(mat.restitution_particle, 1e-3)   # coeff_restitution needs e > 0
        e_w = max(mat.restitution_wall, 1e-3)
        L = self.lmp
        if not self._walls:                          # first call: before any wall fix exists
            L.command("pair_style granular")
        L.command("pair_coeff * * " + _contact_args(s, e_p, mu, self.scenario))
        for name in wall_names:
            if name in self._walls:
                L.command(f"unfix w_{name}")
            L.command(f"fix w_{name} all wall/gran/region granular "
                      + _contact_args(s, e_w, mu_w, self.scenario)
                      + f" region r_{name}")
            self._walls[name] = True
        self._fresh = True

    def _remove_wall(self, name: str) -> None:
        if self._walls.pop(name, None):
            self.lmp.command(f"unfix w_{name}")
            self._fresh = True

    # -- state --------------------------------------------------------------------------------
    def _read(self) -> dict:
        L = self.lmp
        n = L.extract_global("nlocal")
        ids = np.array(L.numpy.extract_atom("id")[:n], dtype=np.int64)
        x = np.array(L.numpy.extract_atom("x")[:n, :2], dtype=float)
        v = np.array(L.numpy.extract_atom("v")[:n, :2], dtype=float)
        m = np.array(L.numpy.extract_atom("rmass")[:n], dtype=float)
        return dict(id=ids, pos=x, vel=v, mass=m)

    def _run(self, steps: int) -> None:
        if steps <= 0:
            return
        L = self.lmp
        n0 = L.get_natoms()
        L.command(f"run {steps} pre {'yes' if self._fresh else 'no'} post no")
        self._fresh = False
        self.steps += steps
        self.lost += n0 - L.get_natoms()

    def _delete(self, ids: np.ndarray) -> None:
        if len(ids):
            L = self.lmp
            L.command("group gone id " + " ".join(str(int(i)) for i in ids))
            L.command("delete_atoms group gone compress no")
            L.command("group gone delete")
            self._fresh = True

    def _overlaps(self, st: dict) -> tuple[float, float]:
        """Deepest overlap (m) of a disk with the gate/floor face (y = 0) and with the side-wall
        faces, inside the vessel: small and positive when the LAMMPS walls stand on orepass's
        wall faces (a wall misplaced by its thickness would show -thickness)."""
        r = self.radius[st["id"] - 1]
        y = st["pos"][:, 1]
        inside = (y >= 0) & (y <= self.geom.rise)
        if not inside.any():
            return math.nan, math.nan
        side = self.geom.outside_depth(st["pos"], gate_open=False, box_present=False)
        return float((r - y)[inside].max()), float((side + r)[inside].max())

    def _outside(self, st: dict, gate_open: bool, box_present: bool) -> np.ndarray:
        depth = self.geom.outside_depth(st["pos"], gate_open=gate_open, box_present=box_present)
        return depth - 0.5 * self.radius[st["id"] - 1]

    # -- phases -------------------------------------------------------------------------------
    def settle(self) -> dict:
        """Fill and settle with the gate shut: until KE per kg < settle_ke after settle_min_s,
        or settle_max_s."""
        pr = self.scenario.procedure
        t0 = time.perf_counter()
        while True:
            self._run(self.n_settle)
            st = self._read()
            over = self._outside(st, gate_open=False, box_present=True)
            if len(over):
                self.escaped_settle = max(self.escaped_settle, int((over > 0).sum()))
                depth = over + 0.5 * self.radius[st["id"] - 1]
                self.max_outside_settle = max(self.max_outside_settle, float(depth.max()))
                self.below_before_release = max(self.below_before_release,
                                                int((st["pos"][:, 1] < 0).sum()))
            m = st["mass"]
            ke = float(0.5 * (m * (st["vel"] ** 2).sum(axis=1)).sum() / m.sum()) if len(m) else 0
            t = self.time
            if (ke < pr.settle_ke and t >= pr.settle_min_s) or t >= pr.settle_max_s:
                self.settle_info = dict(converged=bool(ke < pr.settle_ke), time=t, ke=ke)
                self.settled_overlap = self._overlaps(st)
                break
        self.wall_settle = time.perf_counter() - t0
        return self.settle_info

    def trim(self) -> int:
        pr = self.scenario.procedure
        top = self.geom.rise if math.isnan(pr.trim_above_mm) else mm(pr.trim_above_mm)
        st = self._read()
        self._delete(st["id"][st["pos"][:, 1] > top])
        for name in ("box_left", "box_right"):
            self._remove_wall(name)
        st = self._read()
        self.n_release = len(st["id"])
        self.mass_release = float(st["mass"].sum())
        return self.n_release

    def release(self) -> None:
        mat = self.scenario.material
        L = self.lmp
        L.command("unfix visc")
        L.command("unfix vrot")
        self._set_contacts(mat.friction_particle, mat.friction_wall,
                           [n for n in self._walls if n != "gate"])
        self._remove_wall("gate")
        self.t_release, self.release_step = self.time, self.steps
        self._observe(self._read())

    def _observe(self, st: dict) -> dict:
        """Probes and discharge counter, as orepass's ProbeSampler and DischargeCounter."""
        t_flow = self.time - self.t_release
        self.probes.observe(SimpleNamespace(state=SimpleNamespace(
            pid=st["id"] - 1, pos=st["pos"], vel=st["vel"]), t_flow=t_flow))
        out = st["pos"][:, 1] < self.remove_below
        d = self.discharged
        if out.any():
            d.mass += float(st["mass"][out].sum())
            d.count += int(out.sum())
            d.last_out_time = t_flow
            self._delete(st["id"][out])
            st = {k: v[~out] for k, v in st.items()}
        d.t.append(t_flow)
        d.cum_mass.append(d.mass)
        return st

    def _spill(self, st: dict) -> dict:
        """Side-wall guard after release. A disk outside a side-wall face that has been above
        the vessel's top since the release went over the top, not through a wall: the stored
        elastic energy of the soft column can lift a disk at the top over the lip onto the top
        end of a wall slab, whence it rolls off outside. Such disks are deleted and counted in
        `spilled` (in orepass the tunnelling guard would stop the run); any other disk outside a
        face went through a wall and counts in `escaped_flow`."""
        self._been_above.update(st["id"][st["pos"][:, 1] > self.geom.rise].tolist())
        over = self._outside(st, gate_open=True, box_present=False) > 0
        if not over.any():
            return st
        spilled = over & np.isin(st["id"], list(self._been_above))
        self._escaped.update(st["id"][over & ~spilled].tolist())
        self.escaped_flow = len(self._escaped)
        if spilled.any():
            self.spilled += int(spilled.sum())
            self._delete(st["id"][spilled])
        keep = ~over
        return {k: v[keep] for k, v in st.items()}

    def flow(self, cap: float) -> str:
        pr = self.scenario.procedure
        t0 = time.perf_counter()
        self.end_reason = "time_cap"
        next_arch = self.n_arch
        while self.time - self.t_release < cap - 0.5 * self.dt:
            self._run(self.n_probe)
            st = self._spill(self._observe(self._read()))
            if len(st["id"]) == 0:
                self.end_reason = "empty"
                break
            if self.steps - self.release_step >= next_arch:
                next_arch += self.n_arch
                t_flow = self.time - self.t_release
                speed = float(np.hypot(st["vel"][:, 0], st["vel"][:, 1]).mean())
                if (t_flow - self.discharged.last_out_time >= pr.arch_window_s
                        and speed <= pr.arch_speed):
                    self.end_reason = "arched"
                    break
        self.wall_flow = time.perf_counter() - t0
        return self.end_reason

    def result(self) -> LammpsResult:
        sc, ob, s = self.scenario, self.scenario.observe, self.settings
        steady = self.probes.steady_speeds(ob.steady_after_s, ob.steady_fill)
        speeds = [v["speed"] for v in steady.values() if v["speed"] is not None]
        arched = self.end_reason == "arched"
        d = self.discharged
        wall = time.perf_counter() - self.wall0
        return LammpsResult(
            scenario=sc.name, seed=self.seed, n_generated=len(self.radius),
            n_particles=self.n_release, arched=arched,
            flow_velocity=None if arched or not speeds else float(np.mean(speeds)),
            probes={str(k): v["speed"] for k, v in steady.items()},
            probe_detail={str(k): v for k, v in steady.items()},
            discharge_rate=steady_rate(d.t, d.cum_mass, ob.steady_after_s),
            discharged_mass=d.mass, mass_at_release=self.mass_release,
            sim_time=self.time, flow_time=(self.time - self.t_release
                                           if self.t_release is not None else 0.0),
            wall_time=wall, wall_settle=self.wall_settle, wall_flow=self.wall_flow,
            steps=self.steps, dt=self.dt, end_reason=self.end_reason, settle=self.settle_info,
            escaped_settle=self.escaped_settle, escaped_flow=self.escaped_flow,
            spilled=self.spilled, lost=self.lost,
            max_outside_settle_mm=self.max_outside_settle * 1e3,
            discharged_before_release=self.below_before_release,
            settled_gate_overlap_mm=self.settled_overlap[0] * 1e3,
            settled_side_overlap_mm=self.settled_overlap[1] * 1e3,
            contact_model=dict(
                normal="jkr" if s.surface_energy > 0 else "hertz/material",
                surface_energy_J_m2=s.surface_energy,
                rolling=dict(model="sds", mu=s.rolling_mu, k_N_m=s.rolling_stiffness,
                             gamma_N_s_m=s.rolling_damping) if s.rolling_mu > 0 else None,
                E_Pa=s.youngs_modulus, nu=s.poisson,
                damping=s.damping,
                restitution=(sc.material.restitution_particle, sc.material.restitution_wall),
                tangential="mindlin", friction=(sc.material.friction_particle,
                                                sc.material.friction_wall),
                dt_s=self.dt, dt_over_rayleigh=s.dt_fraction, wall_slab_m=self.slab),
            series=dict(discharge=dict(t=list(d.t), mass=list(d.cum_mass)),
                        probes={str(p.id): dict(t=p.t, speed=p.speed, solid=p.solid)
                                for p in self.probes.series}),
        )

    def close(self) -> None:
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None


def run_lammps(scenario, seed: int, *, settings: LammpsSettings | None = None,
               flow_time: float | None = None) -> LammpsResult:
    """One scenario, one seed, in LAMMPS: fill, settle, trim, release, flow."""
    sim = LammpsSimulation(scenario, seed, settings)
    try:
        sim.settle()
        sim.trim()
        sim.release()
        sim.flow(scenario.procedure.flow_time_s if flow_time is None else flow_time)
        return sim.result()
    finally:
        sim.close()


@dataclass(frozen=True)
class LammpsJob:
    scenario: object
    seed: int
    flow_time: float | None = None
    settings: LammpsSettings | None = None


def _run_job(job: LammpsJob) -> LammpsResult:
    return run_lammps(job.scenario, job.seed, settings=job.settings, flow_time=job.flow_time)


def run_lammps_jobs(jobs: Sequence[LammpsJob], workers: int = 1) -> list[LammpsResult]:
    """Every job in worker processes (MPI stays out of this process), in job order."""
    if not jobs:
        return []
    with _worker_pool(max(1, min(workers, len(jobs)))) as pool:
        return list(pool.map(_run_job, jobs))
