"""Particle merging (nauticle_jax/merging.py): conservation, the radius solve, and selection.

Random triplets (200 per case, float64, seeded): members scattered around centres spread over
a box of side 10 (so the angular momentum about the origin has a large orbital part), masses
in [0.5, 2], radii in [1.5, 3] times a scale that puts some merges on the capped branch of the
radius solve and some on the iterated one (both are asserted to occur).

Tolerances, each stated where it is used:

* conservation by :func:`merge_triplets`: mass, COM, linear and angular momentum (about the
  origin, sum m x cross v) per triplet within 1e-12 of the natural scale
  (sum_k m_k |x_k| |v_k| for the angular momentum; observed ~1e-16, i.e. round-off);
* the pairwise merge: mass and momentum to 1e-12, but angular momentum lost by the triplet's
  spin about its COM (median relative loss > 1e-2, i.e. 1e10 times round-off);
* the radius: ``W(d, R_new) = W_p`` to ``dim * rtol`` relative (observed 2e-6 at most): the
  iteration stops when a step changes ``s`` by less than ``rtol``, and the next step would
  change ``W`` by ``dim`` times that at most (slope < 1);
* float32 against float64: 1e-4 relative per triplet (observed ~1e-6; both are within
  ``rtol`` of the root, not of each other).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from nauticle_jax import merging
from nauticle_jax.merging import merge_pairs, merge_radius, merge_triplets, resolve_triplets
from operators.kernels import kernel_by_name

T = 200
ROUND_OFF = 1e-12

merge_triplets_jit = jax.jit(merge_triplets)
merge_pairs_jit = jax.jit(merge_pairs)
resolve_jit = jax.jit(resolve_triplets, static_argnames=("num_particles", "max_rounds"))


def random_group(seed, dim, members=3, radius_scale=1.0, count=T):
    """x, v (count, members, dim), m, h (count, members), float64."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-5.0, 5.0, size=(count, 1, dim))
    x = centre + rng.normal(size=(count, members, dim))
    v = rng.normal(size=(count, members, dim)) + rng.normal(size=(count, 1, dim))
    m = rng.uniform(0.5, 2.0, size=(count, members))
    h = radius_scale * rng.uniform(1.5, 3.0, size=(count, members))
    return x, v, m, h


def spin(x, v):
    """x cross v over the last axis: (..., 1) in 2-D (the z component), (..., 3) in 3-D."""
    if x.shape[-1] == 2:
        return (x[..., 0] * v[..., 1] - x[..., 1] * v[..., 0])[..., None]
    return np.cross(x, v)


def invariants(x, v, m):
    """Per group: total mass, mass moment sum m x, momentum sum m v, sum m x cross v."""
    return {
        "mass": m.sum(1)[:, None],
        "centre": np.einsum("tk,tkd->td", m, x),
        "momentum": np.einsum("tk,tkd->td", m, v),
        "angular": np.einsum("tk,tkd->td", m, spin(x, v)),
    }


def scales(x, v, m):
    """The natural size of each invariant, per group, for relative errors."""
    speed, reach = np.linalg.norm(v, axis=-1), np.linalg.norm(x, axis=-1)
    return {
        "mass": m.sum(1),
        "centre": (m * reach).sum(1),
        "momentum": (m * speed).sum(1),
        "angular": (m * reach * speed).sum(1),
    }


def relative_errors(before, after, scale):
    return {k: np.max(np.abs(after[k] - before[k]), axis=1) / scale[k] for k in before}


def as_numpy(result):
    return type(result)(*(np.asarray(a) for a in result))


def com(x, m):
    return np.einsum("tk,tkd->td", m, x) / m.sum(1)[:, None]


def longest_edge(x):
    """Unit vector along the longest edge, edges 01, 02, 12 as x_0 - x_1, x_0 - x_2, x_1 - x_2."""
    edges = np.stack([x[:, 0] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 2]], axis=1)
    length = np.linalg.norm(edges, axis=-1)
    pick = np.argmax(length, axis=1)
    edge = edges[np.arange(len(x)), pick]
    return edge / np.linalg.norm(edge, axis=-1, keepdims=True)


def kernel_at_com(x, m, h):
    """W_p and the half separation 0.9 mean |x_p - x_k| before capping, with NumPy."""
    dim = x.shape[-1]
    distance = np.linalg.norm(com(x, m)[:, None] - x, axis=-1)
    w = np.asarray(kernel_by_name(f"We210{dim}0").value(distance, h))
    return (m * w).sum(1) / m.sum(1), 0.9 * distance.mean(1)


def peak(dim):
    """C_d = s**d W(0, 3 s) of the project's Gaussian."""
    return float(kernel_by_name(f"We210{dim}0").value(0.0, 3.0))


# ---------------------------------------------------------------------------- triplets


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("radius_scale", [0.7, 2.0])
def test_triplet_merge_conserves_mass_centre_and_momenta(dim, radius_scale):
    x, v, m, h = random_group(dim, dim, radius_scale=radius_scale)
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    ok = out.ok
    assert ok.mean() > 0.9  # a vacuous pass is a fail
    m_new = np.stack([out.m, out.m], axis=1)
    errors = relative_errors(invariants(x, v, m), invariants(out.x, out.v, m_new), scales(x, v, m))
    for name, err in errors.items():
        assert err[ok].max() < ROUND_OFF, (name, err[ok].max())
    # The angular momentum about the COM is carried, not just the orbital part: it is large.
    internal = invariants(x - com(x, m)[:, None], v, m)["angular"]
    assert np.median(np.linalg.norm(internal, axis=1) / scales(x, v, m)["angular"]) > 1e-2


def test_both_branches_of_the_radius_solve_are_exercised():
    for dim in (2, 3):
        x, v, m, h = random_group(dim, dim, radius_scale=0.7)
        out = as_numpy(merge_triplets_jit(x, v, m, h))
        half = np.linalg.norm(out.x[:, 1] - com(x, m), axis=-1)
        _, wanted = kernel_at_com(x, m, h)
        capped = ~np.isclose(half, wanted, rtol=1e-12)
        assert 0.1 < capped[out.ok].mean() < 0.9


@pytest.mark.parametrize("dim", [2, 3])
def test_new_radius_reproduces_the_kernel_value_at_the_com(dim):
    x, v, m, h = random_group(10 + dim, dim, radius_scale=0.7)
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    kernel = kernel_by_name(f"We210{dim}0")
    w_p, wanted = kernel_at_com(x, m, h)
    assert np.all((w_p > 0) == out.ok)  # W_p = 0 (all beyond their support) is the only failure
    w_p, x_p = np.where(out.ok, w_p, 1.0), com(x, m)
    # The two new particles' density at the COM equals the triplet's: 2 M W(d, R) = 2 M W_p.
    new_density = sum(
        out.m * np.asarray(kernel.value(np.linalg.norm(out.x[:, j] - x_p, axis=-1), out.h))
        for j in (0, 1)
    )
    residual = np.abs(new_density / (m.sum(1) * w_p) - 1)[out.ok]
    assert residual.max() <= dim * merging.RTOL
    # Half separation: 0.9 mean distance, capped at s_M = (C_d / (e W_p))**(1/d).
    sigma_first = (peak(dim) / (np.e * w_p)) ** (1 / dim)
    half = np.linalg.norm(out.x[:, 1] - x_p, axis=-1)
    np.testing.assert_allclose(half[out.ok], np.minimum(wanted, sigma_first)[out.ok], rtol=1e-12)
    # d <= s = R / 3 < R: the new kernels are never truncated at the COM.
    assert np.all(half[out.ok] <= out.h[out.ok] / 3 * (1 + 1e-12))


def test_merge_radius_solves_the_gaussian_equation_and_uses_the_kernel_scale():
    # The kernel is C_d / s**d exp(-r**2 / s**2) with s = R / 3 (what the solve assumes).
    for dim in (2, 3):
        kernel = kernel_by_name(f"We210{dim}0")
        r, R = np.linspace(0.0, 2.9, 30), 3.0 * np.linspace(0.5, 1.5, 30)
        s = R / merging.RADIUS_PER_SIGMA
        expected = peak(dim) / s**dim * np.exp(-((r / s) ** 2))
        np.testing.assert_allclose(np.asarray(kernel.value(r, R)), expected, rtol=1e-13)
        target = np.geomspace(1e-3, 1e2, 50)
        for fraction in (0.2, 0.6, 0.99, 1.5):
            sigma_first = (peak(dim) / (np.e * target)) ** (1 / dim)
            half, radius, converged = merge_radius(fraction * sigma_first, target, dim)
            assert np.all(np.asarray(converged))
            got = np.asarray(kernel.value(half, radius))
            assert np.max(np.abs(got / target - 1)) <= dim * merging.RTOL


def test_new_particles_lie_on_the_longest_edge_in_2d():
    x, v, m, h = random_group(20, 2)
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    ok, x_p = out.ok, com(x, m)
    half = np.linalg.norm(out.x[:, 1] - x_p, axis=-1)
    e = longest_edge(x)
    np.testing.assert_allclose(out.x[ok, 0], (x_p - half[:, None] * e)[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.x[ok, 1], (x_p + half[:, None] * e)[ok], rtol=0, atol=1e-12)
    # The velocity kick is along z x e (the original's t = (e_y, -e_x) of x_a - x_p).
    kick = out.v[:, 1] - out.v[:, 0]
    assert np.abs(np.einsum("td,td->t", kick, e))[ok].max() < 1e-12 * np.abs(kick).max()


def test_3d_pair_axis_is_perpendicular_to_spin_and_normal():
    x, v, m, h = random_group(21, 3)
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    ok, x_p = out.ok, com(x, m)
    offset = out.x[:, 1] - x_p
    half = np.linalg.norm(offset, axis=-1)
    axis = offset / half[:, None]
    np.testing.assert_allclose(out.x[:, 0][ok], (x_p - offset)[ok], atol=1e-12)
    r_pk = x_p[:, None] - x
    normal = np.cross(r_pk[:, 1] - r_pk[:, 0], r_pk[:, 2] - r_pk[:, 0])
    G = invariants(x - x_p[:, None], v - (out.v.sum(1) / 2)[:, None], m)["angular"]
    s = np.cross(normal, G)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    # Along +-normalize(n x G), the direction the original built its velocities for.
    np.testing.assert_allclose(np.abs(np.einsum("td,td->t", axis, s))[ok], 1.0, atol=1e-12)


def test_3d_planar_motion_falls_back_to_the_longest_edge():
    x, v, m, h = random_group(22, 3)
    x[..., 2] = 0.5  # the triangles lie in z = 0.5 and move in that plane: G along n
    v[..., 2] = 0.0
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    ok, x_p = out.ok, com(x, m)
    assert ok.mean() > 0.9
    half = np.linalg.norm(out.x[:, 1] - x_p, axis=-1)
    expected = x_p + half[:, None] * longest_edge(x)
    np.testing.assert_allclose(out.x[ok, 1], expected[ok], rtol=0, atol=1e-12)
    assert np.abs(out.v[..., 2]).max() < 1e-12  # the kick stays in the plane


def test_original_3d_placement_along_the_longest_edge_loses_angular_momentum():
    """The defect fixed in 3-D: the original put the pair along e, not along n x G."""
    x, v, m, h = random_group(23, 3)
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    ok, x_p = out.ok, com(x, m)
    half = np.linalg.norm(out.x[:, 1] - x_p, axis=-1)
    e = longest_edge(x)
    x_original = np.stack([x_p - half[:, None] * e, x_p + half[:, None] * e], axis=1)
    m_new = np.stack([out.m, out.m], axis=1)
    before, scale = invariants(x, v, m), scales(x, v, m)
    lost = relative_errors(before, invariants(x_original, out.v, m_new), scale)["angular"]
    kept = relative_errors(before, invariants(out.x, out.v, m_new), scale)["angular"]
    assert np.median(lost[ok]) > 1e-3
    assert kept[ok].max() < ROUND_OFF


def coincident_triplet(dim):
    return np.zeros((3, dim)), np.ones((3, dim)), np.ones(3), np.full(3, 1.0)


def stalling_triplet():
    """A 2-D triplet whose half separation is 0.9999 s_M, where the iteration is too slow.

    Members at -a, 0, +a on the x axis with unit masses and radius R: mean distance 2/3, so
    d = 0.6; R is found by bisection so that d / s_M = 0.9999 (the iteration map's slope at
    the root is then ~0.99, so 100 steps do not reach rtol 1e-6).
    """
    x = np.array([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    v = np.array([[0.0, 1.0], [0.3, -0.2], [0.0, -1.0]])
    m = np.ones(3)

    def ratio(radius):
        w_p, half = kernel_at_com(x[None], m[None], np.full((1, 3), radius))
        return half[0] / np.sqrt(peak(2) / (np.e * w_p[0]))

    low, high = 1.2, 3.0  # ratio(low) > 0.9999 > ratio(high)
    for _ in range(200):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ratio(mid) > 0.9999 else (low, mid)
    return x, v, m, np.full(3, high)


def test_degenerate_triplets_are_flagged_without_nan_leaking():
    x, v, m, h = random_group(30, 2, count=8)
    cx, cv, cm, ch = coincident_triplet(2)
    sx, sv, sm, sh = stalling_triplet()
    x[1], v[1], m[1], h[1] = cx, cv, cm, ch  # three coincident particles
    x[3], v[3], m[3], h[3] = sx, sv, sm, sh  # the iteration stalls
    x[5], m[5] = (
        x[5] + np.array([[0.0], [100.0], [300.0]]),
        1.0,
    )  # W_p = 0: all beyond their support
    m[6] = 0.0  # no mass
    x[7, 0, 0] = np.nan
    out = as_numpy(merge_triplets_jit(x, v, m, h))
    assert out.ok.tolist() == [True, False, True, False, True, False, False, False]
    for field in out[:4]:
        assert np.all(np.isfinite(field))
        assert np.all(field[~out.ok] == 0)
    # The stalled one is a slow iteration, not an infeasible one: more iterations solve it.
    assert bool(merge_triplets(sx[None], sv[None], sm[None], sh[None], max_iterations=5000).ok[0])

    # Gradients of the valid merges are finite, also with the invalid ones in the batch.
    def loss(x, v):
        r = merge_triplets(x, v, m, h)
        return jnp.sum(r.x**2) + jnp.sum(r.v**2) + jnp.sum(r.h)

    gx, gv = jax.jit(jax.grad(loss, argnums=(0, 1)))(jnp.asarray(x), jnp.asarray(v))
    good = [0, 1, 2, 3, 4, 5, 6]  # all but the NaN input
    assert np.all(np.isfinite(np.asarray(gx)[good])) and np.all(np.isfinite(np.asarray(gv)[good]))
    assert np.abs(np.asarray(gx)[out.ok]).max() > 0


def test_coincident_triplet_in_3d_is_flagged():
    x, v, m, h = coincident_triplet(3)
    out = merge_triplets(x[None], v[None], m[None], h[None])
    assert not bool(out.ok[0]) and np.all(np.asarray(out.x) == 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_float32_agrees_with_float64(dim):
    x, v, m, h = random_group(40 + dim, dim)
    wide = as_numpy(merge_triplets_jit(x, v, m, h))
    narrow = merge_triplets_jit(*(np.asarray(a, np.float32) for a in (x, v, m, h)))
    assert all(a.dtype == jnp.float32 for a in narrow[:4])
    narrow = as_numpy(narrow)
    both = wide.ok & narrow.ok
    assert both.sum() >= 0.95 * wide.ok.sum()
    for a, b in zip(wide[:4], narrow[:4]):
        a, b = a[both].reshape(both.sum(), -1), b[both].astype(np.float64).reshape(both.sum(), -1)
        err = np.abs(a - b).max(1) / np.abs(a).max(1)
        assert err.max() < 1e-4, err.max()


def test_jit_traces_once_for_repeated_shapes():
    traces = []

    def counted(x, v, m, h):
        traces.append(1)
        return merge_triplets(x, v, m, h)

    jitted = jax.jit(counted)
    for seed in range(3):
        jax.block_until_ready(jitted(*random_group(50 + seed, 2, count=16)))
    assert len(traces) == 1


# ---------------------------------------------------------------------------- pairs


@pytest.mark.parametrize("dim", [2, 3])
def test_pair_merge_conserves_momentum_but_not_angular_momentum(dim):
    x, v, m, h = random_group(60 + dim, dim, members=2, radius_scale=2.0)
    out = as_numpy(merge_pairs_jit(x, v, m, h))
    assert out.ok.all()  # radii large enough that W_p > 0 for every pair
    errors = relative_errors(
        invariants(x, v, m),
        invariants(out.x[:, None], out.v[:, None], out.m[:, None]),
        scales(x, v, m),
    )
    for name in ("mass", "centre", "momentum"):
        assert errors[name].max() < ROUND_OFF, name
    assert np.median(errors["angular"]) > 1e-2  # 1e10 times round-off
    # What is lost is exactly the pair's spin about its COM.
    x_p = com(x, m)
    v_p = np.einsum("tk,tkd->td", m, v) / m.sum(1)[:, None]
    internal = invariants(x - x_p[:, None], v - v_p[:, None], m)["angular"]
    lost = invariants(x, v, m)["angular"] - out.m[:, None] * spin(out.x, out.v)
    np.testing.assert_allclose(lost, internal, atol=1e-12 * np.abs(internal).max())
    # Radius: the new particle's own density at its centre equals the pair's there.
    kernel = kernel_by_name(f"We210{dim}0")
    w_p, _ = kernel_at_com(x, m, h)
    np.testing.assert_allclose(
        out.m * np.asarray(kernel.value(0.0, out.h)), m.sum(1) * w_p, rtol=1e-12
    )


# ---------------------------------------------------------------------------- selection


def serial_selection(first, second, third, wants, num, order=None):
    """The original's make_tuples: in order, accept if no member is used yet."""
    members = np.stack([first, second, third], axis=1)
    accepted = np.zeros(len(first), bool)
    used = np.zeros(num, bool)
    for c in range(len(first)) if order is None else order:
        tri = members[c]
        if not wants[c] or np.any(tri < 0) or np.any(tri >= num) or len(set(tri)) < 3:
            continue
        if not used[tri].any():
            accepted[c] = True
            used[tri] = True
    return accepted


def random_requests(seed, num=300, window=6):
    """Each particle wants to merge with probability 0.6, with two partners nearby in index
    (so the conflict graph has long chains); some partners are -1 or repeated."""
    rng = np.random.default_rng(seed)
    first = np.arange(num)
    offsets = rng.integers(-window, window + 1, size=(num, 2))
    second, third = (np.clip(first + offsets[:, j], -1, num) for j in (0, 1))
    second[second == num], third[rng.random(num) < 0.05] = -1, -1
    wants = rng.random(num) < 0.6
    return [a.astype(np.int32) for a in (first, second, third)] + [wants]


def check_selection(accepted, first, second, third, wants, num):
    members = np.stack([first, second, third], axis=1)[accepted]
    assert np.all(wants[accepted])
    assert np.all((members >= 0) & (members < num))
    counts = np.bincount(members.ravel(), minlength=num)
    assert counts.max() <= 1  # no particle in two accepted triplets
    used = counts > 0
    tri = np.stack([first, second, third], 1)
    eligible = (
        wants
        & np.all((tri >= 0) & (tri < num), 1)
        & (first != second)
        & (first != third)
        & (second != third)
    )
    free = ~used[np.clip(tri, 0, num - 1)].any(1)
    assert not np.any(eligible & ~accepted & free)  # maximal


def test_resolve_matches_the_serial_original_on_random_graphs():
    for seed in range(20):
        first, second, third, wants = random_requests(seed)
        result = resolve_jit(first, second, third, wants)
        accepted = np.asarray(result.accepted)
        check_selection(accepted, first, second, third, wants, len(first))
        assert bool(result.complete)
        np.testing.assert_array_equal(
            accepted, serial_selection(first, second, third, wants, len(first))
        )
        again = resolve_jit(first, second, third, wants)
        np.testing.assert_array_equal(np.asarray(again.accepted), accepted)  # deterministic


def test_resolve_with_a_priority_matches_the_serial_pass_in_that_order():
    first, second, third, wants = random_requests(99)
    priority = np.random.default_rng(5).permutation(len(first)).astype(np.int32)
    result = resolve_triplets(first, second, third, wants, priority=priority)
    expected = serial_selection(
        first, second, third, wants, len(first), order=np.argsort(priority, kind="stable")
    )
    np.testing.assert_array_equal(np.asarray(result.accepted), expected)


def test_resolve_on_a_line_chain_and_with_a_round_cap():
    """Candidates i = 0..98 on a line each want (i, i-1, i+1): the serial pass takes
    1, 4, 7, ..., one more per round in parallel; a cap stops early without conflicts."""
    num = 99
    first = np.arange(num, dtype=np.int32)
    second, third = first - 1, np.where(first + 1 < num, first + 1, -1).astype(np.int32)
    wants = np.ones(num, bool)
    full = resolve_jit(first, second, third, wants)
    expected = serial_selection(first, second, third, wants, num)
    np.testing.assert_array_equal(np.asarray(full.accepted), expected)
    assert bool(full.complete) and int(full.rounds) == expected.sum()
    capped = resolve_jit(first, second, third, wants, max_rounds=5)
    accepted = np.asarray(capped.accepted)
    assert not bool(capped.complete) and accepted.sum() == 5
    assert np.all(expected[accepted])  # a subset of the serial selection
    # A scrambled priority needs far fewer rounds and is still a valid maximal selection.
    scrambled = resolve_jit(first, second, third, wants, priority=(first * 37) % num)
    check_selection(np.asarray(scrambled.accepted), first, second, third, wants, num)
    assert bool(scrambled.complete) and int(scrambled.rounds) < 10


def test_resolve_traces_once_and_composes_with_grad():
    traces = []
    x, v, m, h = random_group(70, 2, count=300)
    _, second, third, wants = random_requests(3)

    def loss(x):
        traces.append(1)
        choice = resolve_triplets(jnp.arange(300), second, third, wants)
        merged = merge_triplets(x, v, m, h)
        return jnp.sum(jnp.where(choice.accepted & merged.ok, merged.h, 0.0))

    grad = jax.jit(jax.grad(loss))
    for _ in range(2):
        g = np.asarray(grad(jnp.asarray(x)))
    assert len(traces) == 1 and np.all(np.isfinite(g)) and np.abs(g).max() > 0


def test_tied_longest_edges_pick_the_first_not_the_shortest():
    # |x_0 - x_1| = |x_0 - x_2| = sqrt(10) > |x_1 - x_2| = 2: the original's strict '>' chain
    # chose the shortest edge 12 here; the pair must lie along the edge 01.
    x = np.array([[[0.0, 0.0], [3.0, 1.0], [3.0, -1.0]]])
    v, m, h = np.zeros_like(x), np.ones((1, 3)), np.full((1, 3), 9.0)
    out = as_numpy(merge_triplets(x, v, m, h))
    axis = (out.x[0, 1] - out.x[0, 0]) / np.linalg.norm(out.x[0, 1] - out.x[0, 0])
    np.testing.assert_allclose(axis, np.array([-3.0, -1.0]) / np.sqrt(10.0), atol=1e-12)
