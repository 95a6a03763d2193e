"""Neighbour lists and boundaries against a brute-force all-pairs oracle.

The oracle (numpy) enumerates every periodic image (shift by -L, 0, +L on periodic axes) and
every mirror image (each choice of symmetric axes and walls, corners included) of every alive
particle and keeps the (i, source j, mirror pattern) triples with distance < radius. The
neighbour list, filtered with ``dist < radius`` from ``pair_geometry``, must give exactly that set
(no duplicates), with the same pair vectors.
"""

from __future__ import annotations

import dataclasses
import itertools
import pathlib
import tomllib
import types
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from nauticle_jax import _jaxmd
from nauticle_jax.domain import BOUNDARY_KINDS, Domain
from nauticle_jax.neighbours import (
    NeighbourList,
    NeighbourSpec,
    allocate,
    extended_positions,
    gather,
    mirror_patterns,
    pair_geometry,
    placement_room,
    rebuild,
    update,
    update_for_moves,
    update_placed,
)

pair_geometry_jit = jax.jit(pair_geometry, static_argnums=0)
update_jit = jax.jit(update, static_argnums=0)


# ------------------------------------------------------------------------------------ oracle
def oracle_pairs(domain: Domain, r, radius, alive=None, with_dist=False):
    """{(i, j, code): r_ji} for all alive i, alive j and images with |r_ji| < radius.

    ``code`` is a per-axis tuple: 0 = not mirrored, -1 = mirrored about lower, +1 = about upper.
    With ``with_dist`` the values are ``(r_ji, |r_ji|)``.
    """
    r = np.asarray(r, np.float64)
    n, d = r.shape
    alive = np.ones(n, bool) if alive is None else np.asarray(alive, bool)
    lo, hi, length = map(np.asarray, (domain.lower, domain.upper, domain.length))
    codes = list(
        itertools.product(*[(0, -1, 1) if b == "symmetric" else (0,) for b in domain.boundary])
    )
    shifts = list(
        itertools.product(*[(-1, 0, 1) if b == "periodic" else (0,) for b in domain.boundary])
    )
    live = alive[:, None] & alive[None, :]
    out = {}
    for code in codes:
        y = r.copy()
        for a, c in enumerate(code):
            if c < 0:
                y[:, a] = 2 * lo[a] - y[:, a]
            elif c > 0:
                y[:, a] = 2 * hi[a] - y[:, a]
        for shift in shifts:
            yy = y + np.asarray(shift) * length
            diff = yy[None, :, :] - r[:, None, :]  # (i, j, d): x_j - x_i
            dist = np.sqrt(np.sum(diff**2, axis=-1))
            ok = (dist < radius) & live
            if not any(code):
                ok &= ~np.eye(n, dtype=bool)
            for i, j in zip(*np.nonzero(ok)):
                key = (int(i), int(j), code)
                assert key not in out, f"oracle found {key} twice (box too small for the radius)"
                out[key] = (diff[i, j], dist[i, j]) if with_dist else diff[i, j]
    return out


def ghost_codes(nl: NeighbourList, domain: Domain):
    """Per ghost slot, the mirror pattern code decoded from ghost_sign and ghost_offset."""
    sign = np.asarray(nl.ghost_sign)
    off = np.asarray(nl.ghost_offset)
    lo2 = 2 * np.asarray(domain.lower)
    codes = np.where(sign > 0, 0, np.where(np.isclose(off, lo2[None, :]), -1, 1))
    return [tuple(int(c) for c in row) for row in codes]


def list_pairs(spec: NeighbourSpec, nl: NeighbourList, r):
    """{(i, j, code): r_ji} from the neighbour list, filtered with dist < radius (no duplicates)."""
    r_ji, dist, mask = (np.asarray(a) for a in pair_geometry_jit(spec, nl, jnp.asarray(r)))
    idx = np.asarray(nl.idx)
    n = idx.shape[0]
    src = np.asarray(nl.ghost_src)
    gcodes = ghost_codes(nl, spec.domain)
    zero = (0,) * spec.domain.dim
    out = {}
    for i, k in zip(*np.nonzero(mask & (dist < spec.radius))):
        j = int(idx[i, k])
        key = (int(i), j, zero) if j < n else (int(i), int(src[j - n]), gcodes[j - n])
        assert key not in out, f"neighbour list holds {key} twice"
        out[key] = r_ji[i, k]
    return out


AMBIGUOUS = 1e-9  # pairs this close to the radius may fall either side under rounding


def assert_matches_oracle(spec, nl, r, alive=None, atol=1e-9):
    """The list's pairs within the radius equal the oracle's (pairs whose distance is within
    AMBIGUOUS of the radius are left out of both sets). Returns the oracle's pairs."""
    assert not bool(nl.did_overflow)
    wide = oracle_pairs(spec.domain, r, spec.radius + AMBIGUOUS, alive, with_dist=True)
    near = {k for k, (_, dd) in wide.items() if dd >= spec.radius - AMBIGUOUS}
    expected = {k: v for k, (v, dd) in wide.items() if k not in near and dd < spec.radius}
    got = {k: v for k, v in list_pairs(spec, nl, r).items() if k not in near}
    missing = sorted(set(expected) - set(got))[:5]
    extra = sorted(set(got) - set(expected))[:5]
    assert not missing and not extra, f"missing {missing}, extra {extra}"
    keys = sorted(expected)
    np.testing.assert_allclose(
        np.array([got[k] for k in keys]).reshape(-1),
        np.array([expected[k] for k in keys]).reshape(-1),
        atol=atol,
    )
    return expected


# ------------------------------------------------------------------------------------ scenes
CONFIGS = {
    # name: (lower, upper, boundary, radius, skin, n_random, lattice dx)
    "1d-periodic": ((0.0,), (2.0,), ("periodic",), 0.2, 0.05, 40, 0.07),
    "1d-symmetric": ((-1.0,), (1.0,), ("symmetric",), 0.2, 0.05, 40, 0.07),
    "1d-cutoff": ((0.0,), (2.0,), ("cutoff",), 0.2, 0.05, 40, 0.07),
    "2d-periodic|symmetric": (
        (-0.5, 0.0),
        (1.0, 1.2),
        ("periodic", "symmetric"),
        0.2,
        0.05,
        120,
        0.08,
    ),
    "2d-symmetric|cutoff": ((-0.5, 0.0), (1.0, 1.2), ("symmetric", "cutoff"), 0.2, 0.05, 120, 0.08),
    # 0.6 < 3 cells of 0.25: jax-md falls back to all-pairs candidates
    "2d-allpairs-periodic|symmetric": (
        (0.0, 0.0),
        (0.6, 0.6),
        ("periodic", "symmetric"),
        0.2,
        0.05,
        60,
        0.08,
    ),
    "3d-symmetric|cutoff|periodic": (
        (0.1, -0.2, 0.0),
        (1.1, 0.8, 0.9),
        ("symmetric", "cutoff", "periodic"),
        0.22,
        0.04,
        150,
        0.12,
    ),
    "3d-symmetric": ((0.1, -0.2, 0.0), (1.1, 0.8, 0.9), ("symmetric",) * 3, 0.22, 0.04, 150, 0.12),
}


def make_spec(name, capacity_multiplier=1.25):
    lower, upper, boundary, radius, skin, _, _ = CONFIGS[name]
    return NeighbourSpec(Domain(lower, upper, boundary), radius, skin, capacity_multiplier)


def random_positions(name, seed=0):
    """Uniform points, one point near every corner (within 0.6*radius of each wall) and, last,
    one point exactly on the lower face of axis 0 (it coincides with its own mirror ghost)."""
    lower, upper, _, radius, _, n, _ = CONFIGS[name]
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lower), np.asarray(upper)
    pts = [rng.uniform(lo, hi, (n, lo.size))]
    for corner in itertools.product((0, 1), repeat=lo.size):
        c = np.where(np.asarray(corner) == 0, lo, hi)
        inward = np.where(np.asarray(corner) == 0, 1.0, -1.0)
        pts.append((c + inward * rng.uniform(0.05, 0.6, lo.size) * radius)[None, :])
    on_face = rng.uniform(lo, hi)
    on_face[0] = lo[0]
    pts.append(on_face[None, :])
    return np.concatenate(pts)


def lattice_positions(name, dx=None, lower=None, upper=None):
    """Cell-centred lattice lower + (k + 1/2) dx filling the box (half a spacing from walls)."""
    cfg = CONFIGS[name]
    lo = np.asarray(cfg[0] if lower is None else lower)
    hi = np.asarray(cfg[1] if upper is None else upper)
    dx = cfg[6] if dx is None else dx
    counts = np.floor((hi - lo) / dx + 1e-9).astype(int)
    axes = [lo[a] + (np.arange(counts[a]) + 0.5) * dx for a in range(lo.size)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in grid], axis=1)


def scene(name):
    """A cell-centred lattice (equal spacings, full cells) followed by the random points."""
    return np.concatenate([lattice_positions(name), random_positions(name)])


# ------------------------------------------------------------------------------------ 1. oracle
@pytest.mark.parametrize("name", list(CONFIGS))
def test_matches_oracle(name):
    """Random and lattice positions share one scene per box (one allocation: compile time)."""
    spec = make_spec(name)
    r = scene(name)
    nl = allocate(spec, r)
    n = r.shape[0]
    patterns = mirror_patterns(spec.domain)
    assert nl.idx.dtype == jnp.int32 and nl.ghost_src.dtype == jnp.int32
    assert nl.idx.shape[0] == n and nl.ghost_sign.shape == (nl.ghost_capacity, spec.domain.dim)
    if not patterns:
        assert nl.ghost_capacity == 0
    assert int(nl.ghost_count) <= nl.ghost_capacity
    # the sentinel is N + G, every other entry a real index or a used ghost slot
    idx = np.asarray(nl.idx)
    assert idx.min() >= 0 and idx.max() <= n + nl.ghost_capacity
    used = np.asarray(nl.ghost_src) < n
    assert used.sum() == int(nl.ghost_count)
    ghost_refs = idx[(idx >= n) & (idx < n + nl.ghost_capacity)] - n
    assert used[ghost_refs].all()
    expected = assert_matches_oracle(spec, nl, r)
    assert len(expected) > 0
    if patterns:  # the scene really exercises mirrors, corners included
        mirrored_axes = [sum(c != 0 for c in key[2]) for key in expected]
        assert max(mirrored_axes) == min(spec.domain.dim, sum(spec.domain.symmetric_axes))


def test_ghost_positions_are_mirrors():
    spec = make_spec("3d-symmetric")
    r = scene("3d-symmetric")
    nl = allocate(spec, r)
    x_ext = np.asarray(extended_positions(spec, nl, jnp.asarray(r)))
    n, g = r.shape[0], nl.ghost_capacity
    assert x_ext.shape == (n + g + 1, 3)
    np.testing.assert_array_equal(x_ext[:n], r)
    src = np.asarray(nl.ghost_src)
    used = src < n
    codes = np.asarray(ghost_codes(nl, spec.domain))[used]  # (n_used, 3)
    lo, hi = np.asarray(spec.domain.lower), np.asarray(spec.domain.upper)
    x = r[src[used]]
    wall = np.where(codes < 0, lo, hi)
    mirrored = np.where(codes != 0, 2 * wall - x, x)
    np.testing.assert_allclose(x_ext[n : n + g][used], mirrored, atol=1e-12)
    # Domain.mirror gives the same images, pattern by pattern
    for code in {tuple(int(c) for c in row) for row in codes}:
        sel = np.all(codes == np.asarray(code), axis=1)
        np.testing.assert_allclose(
            np.asarray(spec.domain.mirror(jnp.asarray(x[sel]), code)),
            x_ext[n : n + g][used][sel],
            atol=1e-12,
        )
    # each ghost's source is within radius + skin of the walls it is mirrored about
    assert np.all(np.where(codes != 0, np.abs(x - wall) < spec.reach, True))
    # and every such (particle, pattern) got exactly one slot: 26 patterns in 3-D
    patterns = np.asarray(mirror_patterns(spec.domain))
    assert patterns.shape == (26, 3)
    pat = patterns[:, None, :]
    near_lo, near_hi = (r - lo)[None] < spec.reach, (hi - r)[None] < spec.reach
    near = np.where(pat < 0, near_lo, np.where(pat > 0, near_hi, True)).all(axis=-1)
    assert int(nl.ghost_count) == near.sum() == used.sum()
    want = {(int(p), tuple(int(c) for c in patterns[k])) for k, p in zip(*np.nonzero(near))}
    have = {(int(p), tuple(int(c) for c in code)) for p, code in zip(src[used], codes)}
    assert want == have


# ------------------------------------------------------------------------------------ 2. skin
@pytest.mark.parametrize("name", ["3d-symmetric|cutoff|periodic"])
def test_updates_in_scan_follow_oracle(name):
    spec = make_spec(name, capacity_multiplier=2.0)
    dom = spec.domain
    r0 = random_positions(name, seed=1)
    n, d = r0.shape
    rng = np.random.default_rng(7)
    big = [False, False, True, False, False, True, False]
    steps = []
    for is_big in big:
        u = rng.normal(size=(n, d))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        steps.append(u * (1.5 if is_big else 0.2) * spec.skin)
    steps = jnp.asarray(np.stack(steps))
    nl0 = allocate(spec, r0)

    @jax.jit
    def run(r, alive, nl, steps):
        def body(carry, dr):
            r, alive, nl, jumps = carry
            r, alive, jump = dom.wrap(r + dr, alive)
            nl = update(spec, nl, r, alive)
            return (r, alive, nl, jumps + jump), (r, alive, nl)

        carry = (r, alive, nl, jnp.zeros_like(r, dtype=jnp.int32))
        return jax.lax.scan(body, carry, steps)

    (_, _, _, jumps), (rs, alives, nls) = run(jnp.asarray(r0), jnp.ones(n, bool), nl0, steps)
    assert not bool(jnp.any(nls.did_overflow))
    prev_ref, prev_alive = np.asarray(nl0.reference), np.ones(n, bool)
    n_checked = 0
    for t in range(len(big)):
        nl_t = jax.tree_util.tree_map(lambda x, t=t: x[t], nls)
        r_t, alive_t = np.asarray(rs[t]), np.asarray(alives[t])
        rebuilt = not np.array_equal(np.asarray(nl_t.reference), prev_ref)
        assert rebuilt == (big[t] or not np.array_equal(alive_t, prev_alive)), t
        if rebuilt:
            np.testing.assert_array_equal(np.asarray(nl_t.reference), r_t)
        prev_ref, prev_alive = np.asarray(nl_t.reference), alive_t
        n_checked += len(assert_matches_oracle(spec, nl_t, r_t, alive_t))
    assert n_checked > 0
    # periodic jumps reconstruct the unwrapped trajectory on periodic axes
    per = np.asarray(dom.periodic_axes)
    unwrapped = np.asarray(rs[-1]) + np.asarray(jumps) * np.asarray(dom.length)
    free = r0 + np.asarray(steps).sum(axis=0)
    alive_end = np.asarray(alives[-1])
    np.testing.assert_allclose(unwrapped[alive_end][:, per], free[alive_end][:, per], atol=1e-12)


# ------------------------------------------------------------------------------------ 3. gather
@pytest.mark.parametrize("name", ["2d-periodic|symmetric", "3d-symmetric"])
def test_gather_applies_mirror_transforms(name):
    spec = make_spec(name)
    r = scene(name)  # the scene of test_matches_oracle: its allocation is cached
    n, d = r.shape
    nl = allocate(spec, r)
    rng = np.random.default_rng(5)
    scalar = rng.normal(size=n)
    vector = rng.normal(size=(n, d))
    matrix = rng.normal(size=(n, d, d))
    g = jax.jit(gather, static_argnames="parity")
    got_s, got_sp = np.asarray(g(nl, scalar)), np.asarray(g(nl, scalar, parity=True))
    got_v, got_vp = np.asarray(g(nl, vector)), np.asarray(g(nl, vector, parity=True))
    got_m = np.asarray(g(nl, matrix))
    assert got_v.shape == (n, nl.capacity, d) and got_m.shape == (n, nl.capacity, d, d)
    idx = np.asarray(nl.idx)
    src = np.asarray(nl.ghost_src)
    codes = ghost_codes(nl, spec.domain)
    valid = idx < nl.sentinel
    is_ghost = valid & (idx >= n)
    slot = np.where(is_ghost, idx - n, 0)
    jj = np.where(is_ghost, src[slot], np.where(valid, idx, 0))  # source particle of each entry
    code_arr = np.asarray(codes, dtype=int).reshape(-1, d) if codes else np.zeros((1, d), int)
    s = np.where(is_ghost[..., None], np.where(code_arr[slot] != 0, -1.0, 1.0), 1.0)  # (n, K, d)
    par = np.prod(s, axis=-1)
    z = valid.astype(float)
    np.testing.assert_allclose(got_s, z * scalar[jj])
    np.testing.assert_allclose(got_sp, z * par * scalar[jj])
    np.testing.assert_allclose(got_v, z[..., None] * s * vector[jj])
    np.testing.assert_allclose(got_vp, (z * par)[..., None] * s * vector[jj])
    np.testing.assert_allclose(
        got_m, z[..., None, None] * s[..., :, None] * s[..., None, :] * matrix[jj]
    )
    assert np.all(got_m[~valid] == 0) and np.all(got_v[~valid] == 0)
    assert is_ghost.sum() > 0
    assert np.sum(s[is_ghost] < 0, axis=-1).max() == sum(
        spec.domain.symmetric_axes
    )  # corners checked
    # a ghost across the lower wall of a symmetric axis a flips exactly the normal component
    a = spec.domain.symmetric_axes.index(True)
    sel = [
        (i, k)
        for i, k in zip(*np.nonzero(idx >= n))
        if idx[i, k] < nl.sentinel and codes[idx[i, k] - n][a] == -1
    ]
    assert sel
    i, k = sel[0]
    jj = src[idx[i, k] - n]
    s = np.array([-1.0 if c else 1.0 for c in codes[idx[i, k] - n]])
    assert got_v[i, k, a] == -vector[jj, a]
    np.testing.assert_array_equal(got_v[i, k] == vector[jj], s > 0)


# ------------------------------------------------------------------------------------ 4. overflow
def test_overflow_of_neighbour_columns_then_reallocate():
    name = "2d-periodic|symmetric"
    spec = NeighbourSpec(Domain((0.0, 0.0), (1.0, 1.0), ("periodic", "symmetric")), 0.12, 0.03)
    r = lattice_positions(name, dx=0.1, lower=(0.0, 0.0), upper=(1.0, 1.0))  # 4 neighbours each
    nl = allocate(spec, r)
    assert_matches_oracle(spec, nl, r)
    k_sparse = nl.capacity
    dense = 0.5 + 0.5 * (r - 0.5)  # spacing 0.05: each row needs ~3x more columns
    nl2 = update_jit(spec, nl, jnp.asarray(dense))
    assert bool(nl2.did_overflow)
    nl3 = update_jit(spec, nl2, jnp.asarray(r))  # harmless positions: the flag is sticky
    assert bool(nl3.did_overflow)
    nl4 = allocate(spec, dense)
    assert not bool(nl4.did_overflow) and nl4.capacity > k_sparse
    expected = assert_matches_oracle(spec, nl4, dense)
    counts = np.bincount([key[0] for key in expected], minlength=r.shape[0])
    assert counts.max() > k_sparse


def test_overflow_of_ghost_slots_then_reallocate():
    spec = NeighbourSpec(Domain((0.0, 0.0), (1.0, 1.0), ("symmetric", "symmetric")), 0.12, 0.03)
    cluster = np.stack(np.meshgrid([0.4, 0.5, 0.6], [0.4, 0.5, 0.6], indexing="ij"), -1).reshape(
        -1, 2
    )
    nl = allocate(spec, cluster)
    assert nl.ghost_capacity == 0 and int(nl.ghost_count) == 0
    assert_matches_oracle(spec, nl, cluster)
    corner = cluster - 0.38  # now at 0.02 .. 0.22: near both walls of the corner
    nl2 = update_jit(spec, nl, jnp.asarray(corner))
    assert bool(nl2.did_overflow)
    assert int(nl2.ghost_count) > nl2.ghost_capacity == 0
    nl3 = allocate(spec, corner)
    assert not bool(nl3.did_overflow)
    assert nl3.ghost_capacity >= int(nl3.ghost_count) == int(nl2.ghost_count) > 0
    expected = assert_matches_oracle(spec, nl3, corner)
    assert any(key[2] == (-1, -1) for key in expected)


# ------------------------------------------------------------------------------------ 5. dead
@pytest.mark.parametrize("name", ["3d-symmetric|cutoff|periodic"])
def test_dead_particles_are_never_neighbours(name):
    spec = make_spec(name, capacity_multiplier=1.5)
    r = random_positions(name, seed=4)
    n = r.shape[0]
    rng = np.random.default_rng(11)
    alive = rng.uniform(size=n) > 0.3
    r_nan = r.copy()
    r_nan[~alive] = np.nan  # dead slots may hold garbage
    nl = allocate(spec, r_nan, alive)

    def check(nl, alive):
        idx = np.asarray(nl.idx)
        src = np.asarray(nl.ghost_src)
        assert np.all(idx[~alive] == nl.sentinel)  # empty rows
        real = idx[idx < n]
        assert alive[real].all()
        ghosts = idx[(idx >= n) & (idx < nl.sentinel)] - n
        assert alive[src[ghosts]].all()
        assert alive[src[src < n]].all()

    check(nl, alive)
    assert_matches_oracle(spec, nl, r, alive)
    # kill more particles (and revive a few) without moving: update must rebuild
    alive2 = alive.copy()
    alive2[: n // 4] = False
    alive2[np.nonzero(~alive)[0][:3]] = True
    nl2 = update_jit(spec, nl, jnp.asarray(r), jnp.asarray(alive2))
    check(nl2, alive2)
    assert_matches_oracle(spec, nl2, r, alive2)
    # all dead: empty list
    nl3 = update_jit(spec, nl, jnp.asarray(r), jnp.zeros(n, bool))
    assert np.all(np.asarray(nl3.idx) == nl3.sentinel) and int(nl3.ghost_count) == 0


def test_wrap_periodic_symmetric_cutoff():
    dom = Domain((0.0, -1.0, 0.0), (2.0, 1.0, 1.0), ("periodic", "symmetric", "cutoff"))
    r = np.array(
        [
            [2.5, 0.5, 0.5],  # x jumps +1 -> 0.5
            [-2.5, 0.5, 0.5],  # x jumps -2 -> 1.5
            [4.0, 1.2, 0.5],  # x jumps +2 -> 0; y reflects about 1 -> 0.8
            [1.0, -1.3, 0.5],  # y reflects about -1 -> -0.7
            [1.0, 0.0, 1.0],  # z == upper on a cutoff axis: dies
            [1.0, 0.0, -0.01],  # z below lower: dies
            [1.0, 0.0, 0.999],  # stays
            [7.0, 5.0, 9.0],  # already dead: untouched
        ]
    )
    alive = np.array([True] * 7 + [False])
    rw, alive_w, jumps = jax.jit(dom.wrap)(jnp.asarray(r), jnp.asarray(alive))
    rw, alive_w, jumps = np.asarray(rw), np.asarray(alive_w), np.asarray(jumps)
    assert jumps.dtype == np.int32
    np.testing.assert_array_equal(jumps[:, 0], [1, -2, 2, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(jumps[:, 1:], 0)
    np.testing.assert_allclose(rw[:4, 0], [0.5, 1.5, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(rw[:4, 1], [0.5, 0.5, 0.8, -0.7], atol=1e-12)
    np.testing.assert_array_equal(alive_w, [True, True, True, True, False, False, True, False])
    np.testing.assert_array_equal(rw[4:6], r[4:6])  # dead by cutoff: positions kept
    np.testing.assert_array_equal(rw[7], r[7])
    # unwrapping with the jumps gives back the input on the periodic axis
    np.testing.assert_allclose(rw[:7, 0] + jumps[:7, 0] * 2.0, r[:7, 0], atol=1e-12)
    # a wrapped value never lands on the upper face
    r_edge = np.array([[-1e-17, 0.0, 0.5], [2.0, 1.0, 0.5], [-2.0, 0.0, 0.5]])
    edge, _, j = (np.asarray(v) for v in dom.wrap(jnp.asarray(r_edge)))
    assert np.all((edge[:, 0] >= 0.0) & (edge[:, 0] < 2.0)) and np.all(edge[:, 1] < 1.0)
    np.testing.assert_array_equal(j[1:, 0], [1, -1])
    np.testing.assert_allclose(edge[:, 0] + 2.0 * j[:, 0], r_edge[:, 0], atol=1e-15)
    assert BOUNDARY_KINDS.index("cutoff") == 2 and Domain((0,), (1,), (1,)).boundary == (
        "symmetric",
    )


# ------------------------------------------------------------------------------------ 6. dtypes
@pytest.mark.parametrize("name", ["3d-symmetric|cutoff|periodic"])
def test_float32_and_float64_agree(name):
    lower, upper, boundary, _, _, _, _ = CONFIGS[name]
    dx = 0.125
    # lattice commensurate with the box, radius 2.5 dx: no distance within 0.05 dx of the radius
    upper = tuple(lo + dx * np.round((hi - lo) / dx) for lo, hi in zip(lower, upper))
    spec = NeighbourSpec(
        Domain(lower, upper, boundary), 2.5 * dx if len(lower) == 2 else 1.5 * dx, 0.3 * dx
    )
    r = lattice_positions(name, dx=dx, lower=lower, upper=upper)
    sets = {}
    for dtype in (jnp.float64, jnp.float32):  # float32 last: nl below is float32
        rr = jnp.asarray(r, dtype)
        nl = allocate(spec, rr)
        assert nl.ghost_sign.dtype == dtype and nl.reference.dtype == dtype
        r_ji, dist, _ = pair_geometry_jit(spec, nl, rr)
        assert r_ji.dtype == dtype and dist.dtype == dtype
        assert gather(nl, rr).dtype == dtype
        sets[dtype] = set(list_pairs(spec, nl, np.asarray(r, dtype)))
    expected = set(oracle_pairs(spec.domain, r, spec.radius))
    assert sets[jnp.float32] == sets[jnp.float64] == expected
    # a jitted rebuild in float32 (every particle moved by a skin)
    r32 = jnp.asarray(r + spec.skin, jnp.float32)
    nl_u = update_jit(spec, nl, r32)
    assert nl_u.reference.dtype == jnp.float32 and not bool(nl_u.did_overflow)
    np.testing.assert_array_equal(np.asarray(nl_u.reference), np.asarray(r32))
    expected_u = set(oracle_pairs(spec.domain, r + spec.skin, spec.radius))
    assert set(list_pairs(spec, nl_u, np.asarray(r32))) == expected_u


# ------------------------------------------------------------------------------------ 7. displacement
def test_displacement_minimum_image_on_periodic_axes_only():
    dom = Domain((0.0, 0.0, -1.0), (2.0, 1.0, 1.0), ("periodic", "symmetric", "cutoff"))
    ra = jnp.array([[1.9, 0.9, 0.9], [0.1, 0.1, -0.9]])
    rb = jnp.array([[0.1, 0.1, -0.9], [1.9, 0.9, 0.9]])
    dr = np.asarray(dom.displacement(ra, rb))
    np.testing.assert_allclose(dr, [[-0.2, 0.8, 1.8], [0.2, -0.8, -1.8]], atol=1e-12)
    # broadcasting (..., d) and a second periodic axis
    dom2 = Domain((0.0, 0.0), (1.0, 1.0), ("periodic", "periodic"))
    dr2 = np.asarray(dom2.displacement(jnp.array([[0.95, 0.5]]), jnp.array([0.05, 0.45])))
    np.testing.assert_allclose(dr2, [[-0.1, 0.05]], atol=1e-12)
    np.testing.assert_allclose(np.asarray(dom2.displacement(0.7, 0.1)), [-0.4, -0.4], atol=1e-12)


def test_pair_geometry_masked_slots_are_safe():
    spec = make_spec("2d-symmetric|cutoff")
    r = scene("2d-symmetric|cutoff")
    nl = allocate(spec, r)
    r_ji, dist, mask = (np.asarray(a) for a in pair_geometry_jit(spec, nl, jnp.asarray(r)))
    assert (~mask).any()
    np.testing.assert_array_equal(dist[~mask], 2 * spec.radius)
    assert np.all(np.isfinite(r_ji[~mask]))  # the filler's offset: finite, weighed by zero
    np.testing.assert_allclose(dist[mask], np.linalg.norm(r_ji[mask], axis=-1), rtol=1e-12)

    # the last particle sits exactly on the lower wall of (symmetric) axis 0: its own ghost is a
    # neighbour at distance 0; gradients of a pair sum stay finite
    on_wall = r.shape[0] - 1
    assert r[on_wall, 0] == spec.domain.lower[0] and spec.domain.boundary[0] == "symmetric"
    assert np.any(mask[on_wall] & (dist[on_wall] == 0.0))

    def energy(x):
        _, dd, m = pair_geometry(spec, nl, x)
        return jnp.sum(jnp.where(m & (dd < spec.radius), (spec.radius - dd) ** 2, 0.0))

    grad = np.asarray(jax.grad(energy)(jnp.asarray(r)))
    assert np.all(np.isfinite(grad)) and np.abs(grad).sum() > 0


# ---------------------------------------------------------------------------- large lattice
def test_forced_rebuild_on_100x100_periodic_lattice_finds_28_neighbours_each():
    """A jitted forced rebuild of a 10,000-particle periodic lattice (timed in benchmarks/)."""
    dx = 0.01
    spec = NeighbourSpec(
        Domain((0.0, 0.0), (1.0, 1.0), ("periodic", "periodic")), 3.1 * dx, 0.5 * dx
    )
    r = jnp.asarray(
        lattice_positions("2d-periodic|symmetric", dx=dx, lower=(0.0, 0.0), upper=(1.0, 1.0))
    )
    assert r.shape == (10000, 2)
    nl = allocate(spec, r)
    stale = dataclasses.replace(nl, reference=nl.reference + spec.skin)  # forces a rebuild
    out = jax.block_until_ready(jax.jit(update, static_argnums=0)(spec, stale, r))
    np.testing.assert_array_equal(np.asarray(out.reference), np.asarray(r))
    _, dist, mask = pair_geometry_jit(spec, out, r)
    per_row = np.sum(np.asarray(mask & (dist < spec.radius)), axis=1)
    # lattice points within 3.1 dx of the origin, excluding itself: 28
    assert np.all(per_row == 28) and not bool(out.did_overflow)


# ---------------------------------------------------------------------------- jax-md adaptor
def test_jaxmd_bounds_in_pyproject_match_the_adaptor():
    pyproject = pathlib.Path(__file__).parents[2] / "pyproject.toml"
    deps = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
    assert f"jax-md{_jaxmd.SUPPORTED}" in deps


def test_jaxmd_adaptor_rejects_an_incompatible_partition_module():
    with pytest.raises(ImportError, match=r"jax-md >=0\.2\.29,<0\.3.*_cell_dimensions"):
        _jaxmd._check(types.SimpleNamespace())

    @dataclasses.dataclass
    class OldCellList:  # jax-md <= 0.2.28: no particle_cell_id
        position_buffer: object
        id_buffer: object

    old = types.SimpleNamespace(
        **{name: getattr(_jaxmd._partition, name) for name in _jaxmd._HELPERS}
    )
    old.CellList = OldCellList
    with pytest.raises(ImportError, match="CellList.particle_cell_id"):
        _jaxmd._check(old)
    _jaxmd._check(_jaxmd._partition)  # the installed jax-md passes


@pytest.mark.parametrize("dim", [2, 3])
def test_cell_compaction_gives_jaxmds_own_lists_in_its_order(dim):
    """``_jaxmd.dense_neighbours`` with a cell list equals jax-md's ``neighbor_list`` exactly.

    The candidate compaction is the adaptor's own (cheaper than jax-md's prune); on clustered
    random points in a box periodic on axis 0 only, with a custom mask dropping every fifth
    column and every seventh row, the (M, K) indices are jax-md's, entry by entry, and so is
    the overflow flag when K is one short of the fullest row.
    """
    rng = np.random.default_rng(3)
    box = np.array([1.0, 0.8, 0.7][:dim])
    points = jnp.asarray(np.mod(rng.normal(0.5, 0.2, (600, dim)), 1.0) * box, jnp.float32)
    cutoff = 0.12
    m = points.shape[0]
    per = np.zeros(dim, bool)
    per[0] = True

    def displacement(ra, rb, **unused):
        dr = ra - rb
        return jnp.where(per, dr - box * jnp.round(dr / box), dr)

    parked = jnp.arange(m) % 5 == 0
    empty_rows = jnp.arange(m) % 7 == 0

    def mask(idx):
        bad = jnp.concatenate([parked, jnp.ones((1,), bool)])[idx] | empty_rows[:, None]
        return jnp.where(bad, idx.shape[0], idx).astype(jnp.int32)

    part = _jaxmd._partition
    fns = part.neighbor_list(
        displacement,
        np.asarray(box, np.float32),
        r_cutoff=cutoff,
        dr_threshold=0.0,
        mask_self=True,
        custom_mask_function=mask,
        format=part.NeighborListFormat.Dense,
    )
    ref = fns.allocate(points)
    assert ref.cell_list_capacity is not None  # the cell-list path
    for k in (ref.max_occupancy, int(np.max(np.sum(np.asarray(ref.idx) < m, axis=1))) - 1):
        assert 2 * k <= 3**dim * ref.cell_list_capacity  # the column search, not the scatter
        idx, overflow = jax.jit(
            lambda p, k=k: _jaxmd.dense_neighbours(
                p,
                displacement=displacement,
                box=box,
                cutoff=cutoff,
                capacity_multiplier=1.25,
                mask_function=mask,
                cell_capacity=ref.cell_list_capacity,
                max_occupancy=k,
            )
        )(points)
        template = dataclasses.replace(ref, idx=ref.idx[:, :k], max_occupancy=k)
        expected = fns.update(points, template)
        np.testing.assert_array_equal(np.asarray(idx), np.asarray(expected.idx))
        assert bool(overflow) == bool(expected.did_buffer_overflow)
    assert bool(overflow)  # the second K is one short


@pytest.mark.filterwarnings("ignore:scatter inputs have incompatible types")  # jax-md's prune
@pytest.mark.parametrize("dim", [2, 3])
def test_all_pairs_compaction_gives_jaxmds_own_lists_in_its_order(dim):
    """Without a cell list (a box under 3 cells a side) ``_jaxmd.dense_neighbours`` equals
    jax-md's all-pairs ``neighbor_list`` entry by entry, with a custom mask, and flags the
    overflow when K is one short of the fullest row; it raises no dtype warning of its own
    (jax-md's all-pairs prune scatters int64 into int32 under x64)."""
    rng = np.random.default_rng(5)
    box = np.array([1.0, 0.8, 0.7][:dim])
    points = jnp.asarray(rng.uniform(0, 1, (120, dim)) * box, jnp.float64)
    cutoff = 0.4  # under 3 cells a side: all pairs

    def displacement(ra, rb, **unused):
        dr = ra - rb
        return dr - box * jnp.round(dr / box)

    m = points.shape[0]
    parked = jnp.arange(m) % 5 == 0

    def mask(idx):
        bad = jnp.concatenate([parked, jnp.ones((1,), bool)])[idx]
        return jnp.where(bad, idx.shape[0], idx).astype(jnp.int32)

    part = _jaxmd._partition
    fns = part.neighbor_list(
        displacement,
        np.asarray(box, np.float32),
        r_cutoff=cutoff,
        dr_threshold=0.0,
        mask_self=True,
        custom_mask_function=mask,
        format=part.NeighborListFormat.Dense,
    )
    ref = fns.allocate(points)
    assert ref.cell_list_capacity is None  # the all-pairs path
    fullest = int(np.max(np.sum(np.asarray(ref.idx) < m, axis=1)))
    # 2-D keeps most candidates (the scatter compaction), 3-D under half (the column search)
    assert (2 * (fullest - 1) > m) == (dim == 2)
    for k, overflows in ((ref.max_occupancy, False), (fullest - 1, True)):
        with warnings.catch_warnings():
            warnings.simplefilter("error", FutureWarning)
            idx, overflow = jax.jit(
                lambda p, k=k: _jaxmd.dense_neighbours(
                    p,
                    displacement=displacement,
                    box=box,
                    cutoff=cutoff,
                    capacity_multiplier=1.25,
                    mask_function=mask,
                    cell_capacity=None,
                    max_occupancy=k,
                )
            )(points)
        assert bool(overflow) == overflows
        expected = np.asarray(ref.idx)[:, :k]
        np.testing.assert_array_equal(np.asarray(idx), np.where(expected < m, expected, m))


def _random_flags(width: int) -> np.ndarray:
    """(9, width) random bool rows of varied density; row 0 all False, row 1 all True."""
    rng = np.random.default_rng(width)
    flags = rng.random((9, width)) < rng.random((9, 1))
    flags[0] = False
    flags[1] = True
    return flags


@pytest.mark.parametrize("width", [1, 31, 32, 33, 64, 180, 250])
def test_running_count_is_cumsum(width):
    """The all-pairs compaction's packed-bit running count equals ``jnp.cumsum`` entry by
    entry, and its totals the row sums, for random flags of widths below, at and across the
    32-bit words (including an all-False and an all-True row)."""
    flags = _random_flags(width)
    rank, total = jax.jit(_jaxmd.running_count)(jnp.asarray(flags))
    np.testing.assert_array_equal(np.asarray(rank), np.cumsum(flags, axis=1))
    np.testing.assert_array_equal(np.asarray(total), flags.sum(axis=1))
    assert rank.dtype == jnp.int32 and total.dtype == jnp.int32


@pytest.mark.parametrize("width", [1, 31, 32, 33, 64, 180, 250, 512, 513, 1000])
def test_first_true_columns_are_numpys_nonzero(width):
    """The compaction's bit search gives each row's first ``k`` True columns in order (the
    column count where the row has fewer) and its count, as ``np.nonzero`` does, for random
    flags of widths below, at and across the 32-bit words (up to 16 words per row, counted
    directly, and beyond, bisected), ``k`` below and above the widths, an all-False and an
    all-True row."""
    flags = _random_flags(width)
    for k in (1, 5, 40, 300):
        columns, count = jax.jit(_jaxmd.first_true_columns, static_argnums=1)(jnp.asarray(flags), k)
        expected = np.full((9, k), width)
        for a, row in enumerate(flags):
            found = np.nonzero(row)[0][:k]
            expected[a, : found.size] = found
        np.testing.assert_array_equal(np.asarray(columns), expected)
        np.testing.assert_array_equal(np.asarray(count), flags.sum(axis=1))
        assert columns.dtype == jnp.int32 and count.dtype == jnp.int32


# ------------------------------------------------------------------------- update_for_moves
def test_update_for_moves_keeps_the_list_for_arrivals_and_departures_only():
    """Particles that come and go do not rebuild the list (newcomers get empty rows, the
    departed stay as columns); a move beyond skin/2 of a particle alive at both times does,
    and the rebuilt list is :func:`update`'s."""
    spec = NeighbourSpec(Domain((0.0, 0.0), (1.0, 1.0), ("periodic", "periodic")), 0.12, 0.03)
    r = lattice_positions("2d-periodic|symmetric", dx=0.05, lower=(0.0, 0.0), upper=(1.0, 1.0))
    alive = np.ones(r.shape[0], bool)
    alive[::7] = False
    nl = allocate(spec, r, jnp.asarray(alive))
    later = alive.copy()
    later[::7] = True  # newcomers
    later[3] = False  # departed
    fn = jax.jit(update_for_moves, static_argnums=0)
    kept = fn(spec, nl, jnp.asarray(r), jnp.asarray(later))
    np.testing.assert_array_equal(np.asarray(kept.idx), np.asarray(nl.idx))
    assert np.all(np.asarray(kept.idx)[::7] == nl.sentinel)  # no row for a newcomer
    assert np.any(np.asarray(kept.idx) == 3)  # the departed is still a column
    rebuilt = update_jit(spec, nl, jnp.asarray(r), jnp.asarray(later))
    assert not np.array_equal(np.asarray(rebuilt.idx), np.asarray(nl.idx))
    moved = np.array(r)
    moved[::7] = np.mod(moved[::7] + 0.2, 1.0)  # newcomers far from their slots' references:
    kept = fn(spec, nl, jnp.asarray(moved), jnp.asarray(later))  # still no rebuild
    np.testing.assert_array_equal(np.asarray(kept.idx), np.asarray(nl.idx))
    moved[1] += 0.02  # one old particle beyond skin/2 = 0.015: a full rebuild
    again = fn(spec, nl, jnp.asarray(moved), jnp.asarray(later))
    expected = update_jit(spec, nl, jnp.asarray(moved), jnp.asarray(later))
    np.testing.assert_array_equal(np.asarray(again.idx), np.asarray(expected.idx))
    assert_matches_oracle(spec, again, moved, later)


# ---------------------------------------------------------------------------- update_placed
update_placed_jit = jax.jit(update_placed, static_argnums=(0, 5))
rebuild_jit = jax.jit(rebuild, static_argnums=0)


def placement_scene(name, seed=1):
    """A list, then: everyone moved less than skin/2, some particles removed, some born in
    dead slots and some alive ones placed elsewhere (all the changed ones away from the
    symmetric walls). Returns ``(spec, nl, r_now, alive_now, placed, changed)``."""
    spec = make_spec(name)
    rng = np.random.default_rng(seed)
    r = scene(name)
    n, d = r.shape
    lower, upper = np.asarray(spec.domain.lower), np.asarray(spec.domain.upper)
    interior = np.ones(n, bool)  # farther than reach from every symmetric wall
    for a, kind in enumerate(spec.domain.boundary):
        if kind == "symmetric":
            interior &= (r[:, a] - lower[a] > spec.reach) & (upper[a] - r[:, a] > spec.reach)
    alive = np.ones(n, bool)
    dead = rng.choice(np.flatnonzero(interior), 12, replace=False)
    alive[dead] = False
    nl = allocate(spec, jnp.asarray(r), jnp.asarray(alive))
    step = rng.normal(size=r.shape)
    r_now = r + 0.2 * spec.skin * step / np.linalg.norm(step, axis=1, keepdims=True)
    r_now = np.array(spec.domain.wrap(jnp.asarray(r_now))[0])
    alive_now = alive.copy()
    others = np.setdiff1d(np.flatnonzero(interior), dead)
    gone, jumped = others[:5], others[5:11]
    born = dead[:8]
    alive_now[gone] = False
    alive_now[born] = True
    lo_in = np.where(
        [k == "symmetric" for k in spec.domain.boundary], lower + 1.5 * spec.reach, lower
    )
    hi_in = np.where(
        [k == "symmetric" for k in spec.domain.boundary], upper - 1.5 * spec.reach, upper
    )
    for i in np.concatenate([born, jumped]):
        r_now[i] = rng.uniform(lo_in, hi_in)
    placed = np.zeros(n, bool)
    placed[born] = placed[jumped] = True
    changed = (alive_now != alive) | (placed & alive_now)
    return spec, nl, r_now, alive_now, placed, changed


@pytest.mark.parametrize("name", ["2d-periodic|symmetric", "3d-symmetric|cutoff|periodic"])
def test_update_placed_patches_the_list_with_the_pairs_of_a_rebuild(name):
    """Born, removed and placed particles are re-inserted: the list holds exactly the pairs
    of a rebuild at the new references (the placed particles' positions now, everyone
    else's kept), matches the oracle for the positions now, and keeps the unchanged entries
    where they were (no rebuild happened: rows have holes, appended entries come last)."""
    spec, nl, r_now, alive_now, placed, changed = placement_scene(name)
    room = placement_room(nl.n_particles)
    assert changed.sum() <= room
    new = update_placed_jit(
        spec, nl, jnp.asarray(r_now), jnp.asarray(alive_now), jnp.asarray(placed), room
    )
    assert not bool(new.did_overflow)
    expected_ref = np.where(changed[:, None], r_now, np.asarray(nl.reference))
    np.testing.assert_array_equal(np.asarray(new.reference), expected_ref)
    np.testing.assert_array_equal(np.asarray(new.alive), alive_now)
    full = rebuild_jit(spec, nl, jnp.asarray(expected_ref), jnp.asarray(alive_now))
    np.testing.assert_array_equal(np.asarray(full.ghost_src), np.asarray(new.ghost_src))

    def pairs(lst):
        idx = np.asarray(lst.idx)
        rows, cols = np.nonzero(idx < lst.sentinel)
        return set(zip(rows.tolist(), idx[rows, cols].tolist()))

    assert pairs(new) == pairs(full)
    assert_matches_oracle(spec, new, r_now, alive_now)
    old, got = np.asarray(nl.idx), np.asarray(new.idx)
    same = ~changed
    keep = (old < nl.sentinel) & same[:, None]
    keep &= ~np.concatenate([changed, np.zeros(nl.ghost_capacity + 1, bool)])[
        np.minimum(old, nl.sentinel)
    ]
    np.testing.assert_array_equal(got[keep], old[keep])  # unchanged entries stay put
    holes = (got[:, :-1] == new.sentinel) & (got[:, 1:] < new.sentinel)
    assert holes.any()  # a removed neighbour leaves a hole: patched, not rebuilt


def test_update_placed_rebuilds_for_moves_walls_and_crowds():
    """It falls back to :func:`update`'s rebuild when an unchanged particle moved more than
    skin/2, when a changed particle is near a symmetric wall and when more than ``room``
    particles changed."""
    spec, nl, r_now, alive_now, placed, changed = placement_scene("2d-periodic|symmetric")
    room = placement_room(nl.n_particles)

    def check(r, alive, placed, room=room):
        got = update_placed_jit(
            spec, nl, jnp.asarray(r), jnp.asarray(alive), jnp.asarray(placed), room
        )
        want = update_jit(spec, nl, jnp.asarray(r), jnp.asarray(alive))
        np.testing.assert_array_equal(np.asarray(got.idx), np.asarray(want.idx))
        np.testing.assert_array_equal(np.asarray(got.reference), np.asarray(r))

    moved = r_now.copy()
    still = np.flatnonzero(~changed & alive_now)[0]
    moved[still, 0] += 0.8 * spec.skin  # beyond skin/2 (it had moved 0.2 skin before)
    moved = np.array(spec.domain.wrap(jnp.asarray(moved))[0])
    check(moved, alive_now, placed)
    at_wall = r_now.copy()
    i = np.flatnonzero(placed & alive_now)[0]
    at_wall[i, 1] = spec.domain.lower[1] + 0.5 * spec.radius  # the symmetric axis
    check(at_wall, alive_now, placed)
    check(r_now, alive_now, placed, room=int(changed.sum()) - 1)
