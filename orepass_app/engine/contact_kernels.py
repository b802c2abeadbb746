"""Compiled loops over contacts: the contact read's sort and the contact effects' sums.

Per step, a contact effect used to cost about 40 numpy calls on ~1,000 rows (a few
microseconds each, most of it call overhead), so rolling resistance and cohesion made a step
nearly twice as dear as a plain one. Here each job is one numba-compiled loop instead.

Every loop does the arithmetic of the numpy code it replaced, operation by operation and in
the same order (the sums run over the a side of every contact in contact order, then over
the b side, as `np.bincount` on the concatenated sides did; no fastmath, so no fused
multiply-adds), so trajectories are the same to the bit: tests/test_world_bookkeeping.py checks
each against that numpy reference. Compiled once per machine (`cache=True` keeps the machine
code beside the module, or in numba's user cache where that is not writable).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

UNKNOWN = np.iinfo(np.int64).min      # an id that is neither a particle nor a wall


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)    # Fibonacci hashing: 2^64 / golden ratio


@njit(cache=True)
def _slot(x, bits):
    """The home slot of id x in a table of 2^bits: the top bits of x times the golden
    constant (mod 2^64), which mix every bit of x, so aligned addresses spread evenly."""
    return (x * _GOLDEN) >> (np.uint64(64) - bits)


@njit(cache=True)
def id_table(ids, codes):
    """An open-addressing hash table (linear probing, at most a quarter full) of pymunk body
    ids (uint64 addresses, never 0) -> particle id or wall code. Returns (keys, values, bits);
    an empty slot holds id 0 and UNKNOWN. Small enough to stay in cache, unlike a table over
    the address range (millions of entries), so a lookup costs a few ns, not a cache miss."""
    bits = np.uint64(4)
    while (np.uint64(1) << bits) < 4 * len(ids):
        bits += np.uint64(1)
    size = 1 << int(bits)
    keys = np.zeros(size, np.uint64)
    values = np.full(size, UNKNOWN, np.int64)
    mask = np.uint64(size - 1)
    for i in range(len(ids)):
        h = _slot(ids[i], bits)
        while keys[h] != 0 and keys[h] != ids[i]:
            h = (h + np.uint64(1)) & mask
        keys[h], values[h] = ids[i], codes[i]
    return keys, values, bits


@njit(cache=True)
def _code(x, keys, values, bits):
    """One id's particle id or wall code (id_table), UNKNOWN where not registered."""
    mask = np.uint64(len(keys) - 1)
    h = _slot(x, bits)
    while keys[h] != x and keys[h] != 0:
        h = (h + np.uint64(1)) & mask
    return values[h] if keys[h] == x and x != 0 else UNKNOWN


@njit(cache=True)
def lookup_codes(ids, keys, values, bits):
    """`_code` of every id of a contiguous array, in its shape."""
    flat = ids.reshape(-1)
    res = np.empty(len(flat), np.int64)
    for i in range(len(flat)):
        res[i] = _code(flat[i], keys, values, bits)
    return res.reshape(ids.shape)


@njit(cache=True)
def sorted_contacts(ints, f, keys, values, bits, pair_base, n_walls, touching):
    """Arbiter rows (body ids, contact count; impulse, normal and, with 6 columns, point) ->
    the contacts that touch (and, unless `touching`, carried an impulse) between bodies of
    this World (`id_table`), particle first, ordered by (a, b). Returns a, b, impulse,
    normal, point (0 rows without the point columns); impulse and normal flipped where the
    bodies were swapped, so that they act on a and point from a to b."""
    m = len(ints)
    ca = np.empty(m, np.int64)
    cb = np.empty(m, np.int64)
    key = np.empty(m, np.int64)
    first = np.empty(m, np.int64)
    row = np.empty(m, np.int64)
    live_count = 0
    for i in range(m):
        ca[i] = _code(ints[i, 0], keys, values, bits)
        cb[i] = _code(ints[i, 1], keys, values, bits)
        live = ints[i, 2] > 0 and ca[i] != UNKNOWN and cb[i] != UNKNOWN
        if live and not touching:
            live = f[i, 0] != 0 or f[i, 1] != 0
        if live:
            a, b = (cb[i], ca[i]) if ca[i] < 0 else (ca[i], cb[i])
            key[live_count] = a * pair_base + (b + n_walls)
            first[live_count] = a
            row[live_count] = i
            live_count += 1
    order = _by_key(key[:live_count], first[:live_count], row[:live_count],
                    pair_base - n_walls)
    a = np.empty(live_count, np.int64)
    b = np.empty(live_count, np.int64)
    impulse = np.empty((live_count, 2))
    normal = np.empty((live_count, 2))
    with_point = f.shape[1] == 6
    point = np.empty((live_count if with_point else 0, 2))
    for j in range(live_count):
        i = order[j]
        sign = 1.0
        if ca[i] < 0:
            a[j], b[j], sign = cb[i], ca[i], -1.0
        else:
            a[j], b[j] = ca[i], cb[i]
        impulse[j, 0], impulse[j, 1] = f[i, 0] * sign, f[i, 1] * sign
        normal[j, 0], normal[j, 1] = f[i, 2] * sign, f[i, 3] * sign
        if with_point:
            point[j, 0], point[j, 1] = f[i, 4], f[i, 5]
    return a, b, impulse, normal, point


@njit(cache=True)
def _by_key(key, a, row, n_a):
    """`row` ordered by `key` = a * pair_base + (b + n_walls), a in [0, n_a): a counting sort
    by a (a prefix sum over the particles), then insertion by key within each particle's few
    contacts. Every key is unique (one shape per body: one arbiter per pair), so this is the
    order np.lexsort((b, a)) gives. Why not np.argsort: right after a step, with the branch
    predictor and caches cold, numba's quicksort of 750 keys took 50 us, a third of a contact
    effect's own cost; this is linear and nearly branch-free."""
    m = len(key)
    start = np.zeros(n_a + 1, np.int64)
    for j in range(m):
        start[a[j] + 1] += 1
    for k in range(n_a):
        start[k + 1] += start[k]
    fill = start[:n_a].copy()
    sorted_key = np.empty(m, np.int64)
    order = np.empty(m, np.int64)
    for j in range(m):
        k = a[j]
        lo, pos = start[k], fill[k]
        fill[k] = pos + 1
        while pos > lo and sorted_key[pos - 1] > key[j]:
            sorted_key[pos], order[pos] = sorted_key[pos - 1], order[pos - 1]
            pos -= 1
        sorted_key[pos], order[pos] = key[j], row[j]
    return order


@njit(cache=True)
def rolling_torques(a, b, impulse, normal, radius, inertia, w, mu_r, dt):
    """Per particle, the sum of the rolling-resistance moments of its contacts
    (rolling_resistance.py has the law): +M on a, -M on b for a particle pair."""
    n = len(radius)
    count = np.zeros(n, np.int64)
    for i in range(len(a)):
        count[a[i]] += 1
        if b[i] >= 0:
            count[b[i]] += 1
    m = np.empty(len(a))
    for i in range(len(a)):
        ai, bi = a[i], b[i]
        ra, ia = radius[ai], inertia[ai]
        if bi >= 0:
            rb, ib = radius[bi], inertia[bi]
            r_eff = ra * rb / (ra + rb)
            i_eff = ia * ib / (ia + ib)
            w_rel = w[ai] - w[bi]
            share = max(count[ai], count[bi])
        else:
            r_eff, i_eff = ra, ia
            w_rel = w[ai] - 0.0
            share = max(count[ai], 1)
        fn = abs(impulse[i, 0] * normal[i, 0] + impulse[i, 1] * normal[i, 1]) / dt
        stop = i_eff * abs(w_rel) / (dt * share)
        m[i] = -np.sign(w_rel) * min(mu_r * r_eff * fn, stop)
    return _pair_sum(m, a, b, n)


@njit(cache=True)
def cohesion_forces(a, b, normal, radius, gamma):
    """Per particle, the sum of the capillary pull-off forces of its contacts (cohesion.py
    has the law), along the normal from a to b: +F on a, -F on b for a particle pair."""
    n = len(radius)
    pair = 2 * math.pi * gamma * 2       # the factors in the order pull_off_force applies them
    wall = 4 * math.pi * gamma
    fx = np.empty(len(a))
    fy = np.empty(len(a))
    for i in range(len(a)):
        ra = radius[a[i]]
        if b[i] >= 0:
            rb = radius[b[i]]
            f = pair * ra * rb / (ra + rb)
        else:
            f = wall * ra
        fx[i], fy[i] = f * normal[i, 0], f * normal[i, 1]
    out = np.empty((n, 2))
    out[:, 0] = _pair_sum(fx, a, b, n)
    out[:, 1] = _pair_sum(fy, a, b, n)
    return out


@njit(cache=True)
def plate_friction_forces(a, b, impulse, normal, pid, vel, mass, gx, gy, dt, mu_p, last_j,
                          have_last):
    """Per particle, the plates' Coulomb force for the coming step (plate_friction.py has the
    law): against the momentum the grain would have at its end without the plates (its
    velocity, the step's gravity, and its contacts' impulse predicted as the mean of the last
    two steps'), stopping it where the cap mu_p * sum |J_n| allows, else sliding at the cap.
    `last_j` (n, 2) holds the step before's contact impulses (used where `have_last`) and is
    overwritten with the last step's."""
    n = len(mass)
    load = np.zeros(n)
    jx = np.zeros(n)
    jy = np.zeros(n)
    for k in range(len(a)):
        ix, iy = impulse[k, 0], impulse[k, 1]
        jn = abs(ix * normal[k, 0] + iy * normal[k, 1])
        i = a[k]
        load[i] += jn
        jx[i] += ix
        jy[i] += iy
        j = b[k]
        if j >= 0:
            load[j] += jn
            jx[j] -= ix
            jy[j] -= iy
    out = np.zeros((n, 2))
    for r in range(len(pid)):
        i = pid[r]
        qx, qy = jx[i], jy[i]
        if have_last:
            qx, qy = 0.5 * (qx + last_j[i, 0]), 0.5 * (qy + last_j[i, 1])
        last_j[i, 0], last_j[i, 1] = jx[i], jy[i]
        px = mass[i] * (vel[r, 0] + gx * dt) + qx
        py = mass[i] * (vel[r, 1] + gy * dt) + qy
        p = math.hypot(px, py)
        cap = mu_p * load[i]
        keep = cap / p if p > cap else 1.0      # the share of the momentum the plates take
        out[i, 0] = -px * keep / dt
        out[i, 1] = -py * keep / dt
    return out


@njit(cache=True)
def _pair_sum(values, a, b, n):
    """sum of values over each particle's a sides in contact order, then of -values over its
    b sides (particle pairs only): the order of np.bincount on the two sides concatenated."""
    out = np.zeros(n)
    for i in range(len(a)):
        out[a[i]] += values[i]
    for i in range(len(a)):
        if b[i] >= 0:
            out[b[i]] += -values[i]
    return out


@njit(cache=True)
def body_rows(n_rows, rows, pid, force, torque, with_force, with_torque):
    """The rows pymunk's bulk write takes, in its body order (walls' rows zero): particle
    pid[i]'s force (2 columns) and / or torque (1) in row rows[i], force first, flattened."""
    width = 2 * with_force + with_torque
    out = np.zeros((n_rows, width))
    for i in range(len(rows)):
        r, p = rows[i], pid[i]
        if with_force:
            out[r, 0], out[r, 1] = force[p, 0], force[p, 1]
        if with_torque:
            out[r, width - 1] = torque[p]
    return out.reshape(-1)
