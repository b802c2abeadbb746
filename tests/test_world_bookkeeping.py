"""The World's bulk bookkeeping: body ids to particles, contact order, effect-free steps.

Fast, exact checks: the effects' sums depend on these being right, and a wrong lookup shows up
only as slightly wrong probe averages, never as an error."""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb
import pytest

from orepass_app.effects.base import Effect, Param
from orepass_app.engine import contact_kernels as ck
from orepass_app.engine.simulation import Simulation
from orepass_app.engine.scenario import load_scenario
from orepass_app.shipped import resolve_scenario
from orepass_app.effects.cohesion import pull_off_force
from orepass_app.engine import world as wm
from orepass_app.engine.world import _BodyCodes


@pytest.fixture(scope="module")
def released():
    sim = Simulation(load_scenario(resolve_scenario("quick/medium")), 1)
    sim.settle()
    sim.trim()
    sim.release()
    for _ in range(100):
        sim.world.step()
    return sim


def test_id_lookup_of_close_and_far_addresses_and_unknown_ids():
    """Close addresses and addresses spread over terabytes: the hash table maps every
    registered id to its code and anything else (0, neighbours, the extremes) to UNKNOWN."""
    rng = np.random.default_rng(3)
    near = np.uint64(2**33) + np.uint64(64) * rng.permutation(5000)[:500].astype(np.uint64)
    far = np.unique(rng.integers(1, 2**40, 500).astype(np.uint64)) * np.uint64(64)
    for ids in (near, far):
        codes = np.concatenate([np.arange(len(ids) - 3), [-1, -2, -3]])
        lut = _BodyCodes(ids, codes)
        got = lut.lookup(ids[::-1].copy())
        np.testing.assert_array_equal(got, codes[::-1])
        strangers = np.concatenate([ids[:5] + np.uint64(16), ids[:5] - np.uint64(64 * 10**6),
                                    np.array([0, 2**63, 2**64 - 1], dtype=np.uint64)])
        strangers = strangers[~np.isin(strangers, ids)]
        assert np.all(lut.lookup(strangers) == _BodyCodes.UNKNOWN)


def test_a_body_added_after_the_world_is_no_particle_and_no_contact_partner(released):
    """A joint to the space's static body brings that body into the body list; a test segment
    adds its own. Neither may come back as a (duplicate) particle in the state."""
    world = released.world
    body = pymunk.Body(body_type=pymunk.Body.STATIC)
    world.space.add(body, pymunk.Segment(body, (5.0, 5.0), (5.1, 5.0), 0.001))
    joint = pymunk.PivotJoint(world.body(0), world.space.static_body, (0.0, 0.0),
                              tuple(world.body(0).position))
    joint.max_force = 0.0           # holds nothing: it is here for the static body it lists
    world.space.add(joint)
    st = world.read_state()
    assert len(np.unique(st.pid)) == len(st.pid) == world.n_alive
    assert set(st.pid.tolist()) == set(np.flatnonzero(world.alive).tolist())
    # a disk resting on a hand-made segment: that contact is not one of this World's
    pid = int(st.pid[0])
    world.body(pid).position = (5.05, 5.0 + world.radius[pid] + 0.0005)
    world.body(pid).velocity = (0.0, 0.0)
    for _ in range(5):
        world.step()
    c = world.read_contacts(touching=True)
    assert not np.any((c.a == pid) & (c.b < 0))
    assert np.all(c.b >= -len(world.wall_names))


def test_contacts_come_sorted_by_particle_then_partner_with_the_particle_first(released):
    c = released.world.read_contacts(touching=True)
    assert len(c.a) > 100 and np.all(c.a >= 0)
    np.testing.assert_array_equal(np.lexsort((c.b, c.a)), np.arange(len(c.a)))
    # the normal points from a to b: for particle pairs, b's centre lies that way
    st = released.world.read_state()
    pos = np.zeros((len(released.world.radius), 2))
    pos[st.pid] = st.pos
    pp = c.b >= 0
    towards = ((pos[c.b[pp]] - pos[c.a[pp]]) * c.normal[pp]).sum(axis=1)
    assert np.all(towards > 0)


class _EveryFifthStep(Effect):
    """An effect that refreshes something every fifth step (a cap, a table) and does nothing
    in between."""

    name = "every_fifth_step"
    params = {"k": Param(off=0.0, lo=0.0, hi=1.0, unit="-", meaning="unused")}

    def acts_on_step(self, step: int) -> bool:
        return step % 5 == 0

    def apply(self, world, bodies, contacts) -> None:
        world.add_torque(np.zeros(len(world.radius)))


def test_an_effect_that_acts_every_few_steps_reads_nothing_in_between(released, monkeypatch):
    world = released.world
    effect = _EveryFifthStep(k=0.5)
    world.effects.append(effect)
    reads = []
    monkeypatch.setattr(world, "read_contacts", lambda touching=False, points=True:
                        reads.append(1) or type(world).read_contacts(world, touching, points))
    try:
        start = world.steps
        for _ in range(20):
            world.step()
        due = sum(1 for k in range(start, start + 20) if effect.acts_on_step(k))
        assert len(reads) == due == 4
    finally:
        world.effects.remove(effect)



# The numpy code the compiled contact loops replaced, verbatim: the loops must give its
# numbers to the bit, so that every figure made with effects before them still stands.

def _reference_contacts(world, touching):
    buf = world._buf
    buf.clear()
    pb.get_space_arbiters(world.space, wm._ARB_FIELDS, buf)
    ints = np.frombuffer(buf.int_buf(), dtype=np.uintp).reshape(-1, 3)
    f = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 6)
    codes = world._codes(ints[:, :2].astype(np.uint64))
    ca, cb = codes[:, 0], codes[:, 1]
    live = (ints[:, 2] > 0) & (ca != _BodyCodes.UNKNOWN) & (cb != _BodyCodes.UNKNOWN)
    if not touching:
        live &= (f[:, 0] != 0) | (f[:, 1] != 0)
    swap = ca < 0
    a = np.where(swap, cb, ca)
    b = np.where(swap, ca, cb)
    key = a * world._pair_base + (b + world._n_walls)
    key[~live] = np.iinfo(np.int64).max
    order = np.argsort(key)[:np.count_nonzero(live)]
    f = f[order]
    sign = np.where(swap[order], -1.0, 1.0)[:, None]
    return a[order], b[order], f[:, 0:2] * sign, f[:, 2:4] * sign, f[:, 4:6].copy()


def _reference_pair_sum(values, c, n):
    pp = c.b >= 0
    both = np.concatenate([c.a, c.b[pp]])
    v = np.concatenate([values, -values[pp]])
    if v.ndim == 1:
        return np.bincount(both, v, n)
    return np.stack([np.bincount(both, v[:, k], n) for k in range(v.shape[1])], axis=1)


def _reference_rolling(world, w, c, mu_r):
    dt = world.dt
    a, b = c.a, c.b
    pp = b >= 0
    bi = np.where(pp, b, 0)
    ra, rb = world.radius[a], world.radius[bi]
    r_eff = np.where(pp, ra * rb / (ra + rb), ra)
    ia, ib = world.inertia[a], world.inertia[bi]
    i_eff = np.where(pp, ia * ib / (ia + ib), ia)
    w_rel = w[a] - np.where(pp, w[bi], 0.0)
    fn = np.abs(c.normal_impulse) / dt
    n = len(world.radius)
    count = np.bincount(a, minlength=n) + np.bincount(bi[pp], minlength=n)
    share = np.maximum(count[a], np.where(pp, count[bi], 1))
    stop = i_eff * np.abs(w_rel) / (dt * share)
    m = -np.sign(w_rel) * np.minimum(mu_r * r_eff * fn, stop)
    return _reference_pair_sum(m, c, n)


def _reference_cohesion(world, c, gamma):
    a, b = c.a, c.b
    pp = b >= 0
    f = np.where(pp, pull_off_force(gamma, world.radius[a], world.radius[np.where(pp, b, 0)]),
                 pull_off_force(gamma, world.radius[a]))
    return _reference_pair_sum(f[:, None] * c.normal, c, len(world.radius))


@pytest.mark.parametrize("touching", [False, True])
@pytest.mark.parametrize("points", [True, False])
def test_compiled_contact_read_equals_the_numpy_read_to_the_bit(released, touching, points):
    """Sorted, filtered, particle first, impulse and normal flipped with the swap: the same
    arrays as the numpy code gave, on a packed pass whose space also holds a body this World
    does not know (a hand-made segment and its static body: left out). The
    effects' read (no points) gives the same contacts without the point."""
    world = released.world
    got = world.read_contacts(touching=touching, points=points)
    want = _reference_contacts(world, touching)
    assert len(got.a) > 100
    assert (got.point is None) == (not points)
    for g, w in zip((got.a, got.b, got.impulse, got.normal, got.point), want):
        if g is not None:
            assert g.shape == w.shape and g.dtype == w.dtype and np.array_equal(g, w)


def test_compiled_rolling_and_cohesion_sums_equal_the_numpy_ones_to_the_bit(released):
    """Rolling resistance's moments and cohesion's pull-off forces, summed per particle: to the
    bit what the numpy code gave, with angular velocities spread over decades (so that both
    the cap and the stop term bind) and some exactly zero (sign 0), at several strengths."""
    world = released.world
    c = world.read_contacts(touching=True)
    rng = np.random.default_rng(11)
    n = len(world.radius)
    w = rng.normal(size=n) * 10.0 ** rng.uniform(-4, 2, size=n)
    w[rng.random(n) < 0.1] = 0.0
    for mu_r in (0.05, 0.3, 1.0):
        want = _reference_rolling(world, w, c, mu_r)
        got = ck.rolling_torques(c.a, c.b, c.impulse, c.normal, world.radius, world.inertia,
                                 w, mu_r, world.dt)
        assert np.count_nonzero(want) > 100 and np.array_equal(got, want)
    for gamma in (0.01, 0.15, 0.3):
        want = _reference_cohesion(world, c, gamma)
        got = ck.cohesion_forces(c.a, c.b, c.normal, world.radius, gamma)
        assert got.shape == want.shape and np.array_equal(got, want)


def _reference_plate_sums(world, c):
    """Each particle's sum of |J_n| and of its contacts' impulses, added contact by contact,
    a's side then b's (negated): np.add.at on the interleaved sides is sequential."""
    n = len(world.radius)
    pp = c.b >= 0
    jn = np.abs(c.impulse[:, 0] * c.normal[:, 0] + c.impulse[:, 1] * c.normal[:, 1])
    side = np.stack([c.a, np.where(pp, c.b, n)], axis=1).reshape(-1)   # n: a dropped slot
    sign = np.stack([np.ones(len(c.a)), -np.ones(len(c.a))], axis=1).reshape(-1)
    load, j = np.zeros(n + 1), np.zeros((n + 1, 2))
    np.add.at(load, side, np.repeat(jn, 2))
    np.add.at(j, side, np.repeat(c.impulse, 2, axis=0) * sign[:, None])
    return load[:n], j[:n]


def _reference_plate_friction(world, c, pid, vel, mu_p, last_j=None):
    """The plates' law in numpy (the contact impulse predicted as the mean of the last two
    steps', or the last one's alone without `last_j`); also which grains slide (the rest are
    stopped whole)."""
    n, dt = len(world.radius), world.dt
    load, j = _reference_plate_sums(world, c)
    if last_j is not None:
        j = 0.5 * (j + last_j)
    gx, gy = world.space.gravity
    v = np.zeros((n, 2))
    v[pid] = vel
    px = world.mass * (v[:, 0] + gx * dt) + j[:, 0]
    py = world.mass * (v[:, 1] + gy * dt) + j[:, 1]
    p = np.hypot(px, py)
    cap = mu_p * load
    keep = np.where(p > cap, cap / np.where(p > 0, p, 1.0), 1.0)
    out = np.zeros((n, 2))
    out[pid, 0] = (-px * keep / dt)[pid]
    out[pid, 1] = (-py * keep / dt)[pid]
    return out, (p > cap)[pid]


def test_compiled_plate_friction_equals_its_numpy_law_to_the_bit(released):
    """The plates' forces on a packed pass, with velocities near the ones the plates stop
    whole (the contacts' and gravity's push cancelled) and off them by 1e-8 to 1 m/s, so that
    some grains are held and others slide at the cap: the compiled loop gives the numpy law's
    numbers to the bit, at several strengths, on a first step and on one with the step
    before's impulses (which it then replaces with the last step's)."""
    world = released.world
    c = world.read_contacts(touching=True)
    st = world.read_state()
    _, j = _reference_plate_sums(world, c)
    g = np.asarray(world.space.gravity)
    rng = np.random.default_rng(5)
    held = -(g * world.dt + j[st.pid] / world.mass[st.pid, None])
    vel = held + rng.normal(size=held.shape) * 10.0 ** rng.uniform(-8, 0, (len(st.pid), 1))
    before = j.copy()              # the step before's impulses: half the grains' changed
    changed = rng.random(len(j)) < 0.5
    before[changed] *= 1.0 + 0.1 * rng.normal(size=(changed.sum(), 2))
    for mu_p in (0.002, 0.02, 0.1):
        for have_last in (False, True):
            last = before.copy()
            want, sliding = _reference_plate_friction(world, c, st.pid, vel, mu_p,
                                                      before if have_last else None)
            got = ck.plate_friction_forces(c.a, c.b, c.impulse, c.normal, st.pid, vel,
                                           world.mass, g[0], g[1], world.dt, mu_p, last,
                                           have_last)
            assert 10 < sliding.sum() < len(st.pid) - 10       # both regimes are exercised
            assert got.shape == want.shape and np.array_equal(got, want)
            assert np.array_equal(last[st.pid], j[st.pid])


@pytest.mark.parametrize("columns", [0, 2])
def test_contact_sums_equal_to_the_bit_bincount_on_a_then_add_at_on_b(released, columns):
    """Rolling resistance and cohesion add each contact's moment or force to a and its opposite
    to b in one compiled loop over a's sides, then b's. That gives, to the bit, what bincount
    on a followed by np.add.at on b gave (the order every figure made with effects was computed
    in): checked on the contacts of a packed pass, with values spread over decades."""
    world = released.world
    c = world.read_contacts(touching=True)
    pp = c.b >= 0
    pairs = c.a * (len(world.radius) + len(world.wall_names)) + c.b
    assert len(np.unique(pairs)) == len(pairs) and pp.sum() > 100   # one arbiter per pair
    rng = np.random.default_rng(7)
    shape = (len(c.a),) + ((columns,) if columns else ())
    values = rng.normal(size=shape) * 10.0 ** rng.uniform(-6, 2, size=shape)
    n = len(world.radius)
    if columns:
        want = np.stack([np.bincount(c.a, values[:, k], n) for k in range(columns)], axis=1)
    else:
        want = np.bincount(c.a, values, n)
    np.add.at(want, c.b[pp], -values[pp])
    got = (ck._pair_sum(values, c.a, c.b, n) if not columns else
           np.stack([ck._pair_sum(values[:, k].copy(), c.a, c.b, n) for k in range(columns)],
                    axis=1))
    assert got.shape == want.shape and np.array_equal(got, want)
