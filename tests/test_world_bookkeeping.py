"""The World's bulk bookkeeping: body ids to particles, contact order, effect-free steps.

Fast, exact checks: the effects' sums depend on these being right, and a wrong lookup shows up
only as slightly wrong probe averages, never as an error."""

from __future__ import annotations

import numpy as np
import pymunk
import pytest

from orepass_app.effects import available
from orepass_app.effects.base import contact_sum
from orepass_app.engine.simulation import Simulation
from orepass_app.engine.scenario import load_scenario
from orepass_app.shipped import resolve_scenario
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


def test_id_lookup_by_table_and_by_sorted_search_and_unknown_ids():
    """Close addresses get the table, addresses spread over terabytes the sorted search; both
    map every registered id to its code and anything else to UNKNOWN."""
    rng = np.random.default_rng(3)
    near = np.uint64(2**33) + np.uint64(64) * rng.permutation(5000)[:500].astype(np.uint64)
    far = np.unique(rng.integers(1, 2**40, 500).astype(np.uint64)) * np.uint64(64)
    for ids, has_table in ((near, True), (far, False)):
        codes = np.concatenate([np.arange(len(ids) - 3), [-1, -2, -3]])
        lut = _BodyCodes(ids, codes)
        assert (lut._table is not None) == has_table
        got = lut.lookup(ids[::-1].copy())
        np.testing.assert_array_equal(got, codes[::-1])
        strangers = np.concatenate([ids[:5] + np.uint64(16), ids[:5] - np.uint64(64 * 10**6),
                                    np.array([0, 2**63, 2**64 - 1], dtype=np.uint64)])
        strangers = strangers[~np.isin(strangers, ids)]
        assert np.all(lut.lookup(strangers) == _BodyCodes.UNKNOWN)


def test_a_body_added_after_the_world_is_no_particle_and_no_contact_partner(released):
    """Plate friction's joints bring the space's static body into the body list; a test segment
    adds its own. Neither may come back as a (duplicate) particle in the state."""
    world = released.world
    body = pymunk.Body(body_type=pymunk.Body.STATIC)
    world.space.add(body, pymunk.Segment(body, (5.0, 5.0), (5.1, 5.0), 0.001))
    effect = available()["plate_friction"](mu_p=0.01)
    effect.setup(world)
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


def test_an_effect_that_acts_every_few_steps_reads_nothing_in_between(released, monkeypatch):
    world = released.world
    effect = available()["plate_friction"](mu_p=0.01)
    effect.setup(world)
    world.effects.append(effect)
    reads = []
    monkeypatch.setattr(world, "read_contacts", lambda touching=False: reads.append(1) or
                        type(world).read_contacts(world, touching))
    try:
        start = world.steps
        for _ in range(20):
            world.step()
        due = sum(1 for k in range(start, start + 20) if effect.acts_on_step(k))
        assert len(reads) == due == 4
    finally:
        world.effects.remove(effect)



@pytest.mark.parametrize("columns", [0, 2])
def test_contact_sums_equal_to_the_bit_bincount_on_a_then_add_at_on_b(released, columns):
    """Rolling resistance and cohesion add each contact's moment or force to a and its opposite
    to b with one bincount over both sides. That gives, to the bit, what bincount on a
    followed by np.add.at on b gave (the order every figure made with effects was computed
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
    got = contact_sum(values, c, n)
    assert got.shape == want.shape and np.array_equal(got, want)
