"""Adaptive particle refinement: the pure math of merging particles (3 -> 2, and 2 -> 1).

Three pure, jittable functions, vectorised over many merges at once (no Python loop over
particles), in the input dtype (float32 stays float32):

* :func:`merge_triplets` replaces each triplet ``(0, 1, 2)`` by two equal particles ``a, b``
  and conserves mass, centre of mass, linear and angular momentum (the original Nauticle
  ``pmParticle_merger::update``; dissertation §3.2-3.4);
* :func:`merge_pairs` is the classic pairwise merge 2 -> 1 (Vacondio et al. 2013), kept for
  comparison: it conserves mass and linear momentum but loses the pair's angular momentum;
* :func:`resolve_triplets` picks, in parallel, triplets that share no particle.

Wiring into a scene (which particles want to merge, their two nearest partners, which fields
the new particles inherit: the original copies every other field from member 1, the first
partner) is left to the caller.

Triplet merge, step by step (``features §5.4``; masses ``m_k``, positions ``x_k``, velocities
``v_k`` and influence radii ``R_k``, ``k = 0, 1, 2``):

1. ``M = (m_0 + m_1 + m_2) / 2``, the mass of each new particle; ``x_p``, ``v_p`` the centre
   of mass (COM) position and velocity.
2. ``W_p = sum_k m_k W(|x_p - x_k|, R_k) / (2 M)``, the mass-weighted Gaussian kernel value
   at the COM, with the project's Gaussian (``We21020`` / ``We21030`` of
   :mod:`operators.kernels`: ``W(r, R) = C / s**dim * exp(-r**2 / s**2)`` for ``r < R``,
   ``s = R / 3``, ``C = 1 / (pi**(dim/2) (1 - tail))`` where ``tail`` is the normal
   distribution's mass beyond ``3 s``: ``exp(-9) = 1.2e-4`` in 2-D,
   ``1 - erf(3) + 6 / sqrt(pi) exp(-9) = 4.2e-4`` in 3-D). A member farther from the COM than
   its own radius adds 0 (the kernel is truncated; the original's was not).
3. The new radius ``R = 3 s`` solves the density match at the COM: the two new particles at
   ``x_p -/+ d n_ab`` give ``2 M W(d, R) = 2 M W_p``, i.e. ``C / s**dim exp(-d**2 / s**2) = W_p``.
   First guess ``s_M = (C / (e W_p))**(1/dim)``; half separation
   ``d = 0.9 mean_k |x_p - x_k|`` (unweighted mean); if ``d > s_M`` then ``d = s_M`` and
   ``s = s_M`` (``W(s_M, 3 s_M) = W_p`` exactly); otherwise iterate
   ``s <- (C exp(-d**2 / s**2) / W_p)**(1/dim)`` from ``s_M``, at most 100 times, until
   ``|s_new - s_old| < 1e-6 s_new``; ``ok = False`` if it never gets there.

   These are the original's formulas (dissertation eq. 3.8, 3.11-3.13) with its ``h`` (its
   Gaussian had ``sigma = R = h``) read as the project's ``s = R / 3``, and its ``pi**(-dim/2)``
   replaced by ``C`` (the truncated normalisation, larger by ``1 / (1 - tail)``). So for the
   same target ``W_p`` the new radius is ``R = 3 h_orig / (1 - tail)**(1/dim)`` on the capped
   branch, and nearly that on the iterated one (``W_p`` itself differs from the original's for
   the same input radii, since the members' kernels are the project's). ``d <= s < R``, so the
   new kernels' truncation never binds at the COM. The iteration map has slope
   ``2 d**2 / (dim s**2)`` at its fixed point. In 2-D ``s_M`` is the envelope of the Gaussians
   (the largest ``d`` for which a solution exists, dissertation eq. 3.8-3.9) and the slope
   ``d**2 / s**2`` is < 1 for ``d < s_M``: the iteration converges monotonically but ever more
   slowly as ``d -> s_M``, and for ``1 - d / s_M`` between about 1e-6 and 2e-3 it uses up its
   100 iterations (``ok = False``; the original skipped such a triplet). In 3-D the original's
   ``s_M`` (with ``e**-1``, not the envelope's ``e**-1.5``) is a conservative cap, kept: the
   slope is then below 2/3 and the iteration always converges.
4. ``e`` = unit vector along the longest edge (``x_0 - x_1``, ``x_0 - x_2`` or ``x_1 - x_2``).
5. New positions ``x_a = x_p - d n_ab`` and ``x_b = x_p + d n_ab``, velocities
   ``v_a = v_p - w`` and ``v_b = v_p + w`` with ``w = (G x n_ab) / (2 d M)``, where ``G`` is the
   triplet's angular momentum about its COM, ``sum_k m_k (x_p - x_k) x (v_p - v_k)``. In 2-D
   ``n_ab = e`` and this is the original's ``u_t t`` with ``u_t = G / (2 d M)`` and
   ``t = (-e_y, e_x)``. In 3-D ``n_ab = normalize(n x G)`` with the triangle normal
   ``n = (r_p1 - r_p0) x (r_p2 - r_p0)``, falling back to ``e`` when ``n x G`` vanishes (``G``
   along ``n``: planar motion; or a collinear triplet): the original's ``Ghat x s_hat`` times
   ``|G| / (2 d M)``. The pair's angular momentum about the COM is then
   ``n_ab x (G x n_ab) = G`` because ``n_ab`` is perpendicular to ``G``.

Differences from the original, each a defect fixed here:

* 3-D positions: the original placed the new pair along ``e`` but built the velocities from
  ``s_hat = normalize(n x G)``; the pair then carries ``e x (G x s_hat)``, which is ``G`` only
  if ``e = s_hat``, so 3-D merges lost (or invented) angular momentum of order ``|G|`` (on
  the test's random triplets the error is 1.5 ``|G|`` at the median). Here the pair lies along
  ``s_hat``, the direction the velocities were built for; that is the only direction choice in
  the triangle plane that can carry ``G`` (a pair has no angular momentum about its own
  axis). In the fallback the axis is ``e`` minus its (round-off) component along ``G``.
* Thresholds: the original's absolute ``|G| > 1e-16`` and ``|n x G| > 1e-6`` depend on the
  units (a small-unit scene would silently lose its angular momentum). Here ``w`` is written
  as ``G x n_ab / (2 d M)``, which needs no ``|G| > 0`` test (``G = 0`` gives ``w = 0``), and
  the fallback is taken when ``|n x G| <= sqrt(eps) |n| |G|`` (``eps`` of the dtype).
* Ties for the longest edge: the original's strict ``>`` chains chose ``x_1 - x_2`` whenever
  the two longest edges tied, even when it was the shortest edge (an isosceles triplet with
  its apex at member 0) or of length 0 (NaN). Here ties go to the first longest edge in the
  order 01, 02, 12.

Invalid merges (zero total mass, ``W_p = 0``, three coincident particles, non-convergence, or
any non-finite result) have ``ok = False`` and all their outputs set to 0. Every intermediate
is computed from guarded values, so neither NaN nor inf appears in the outputs or in the
gradients of the valid merges. The radius iteration is a fixed-length ``lax.fori_loop`` that
freezes converged entries (reverse-mode differentiable, unlike ``while_loop``; gradients
follow the unrolled iteration).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from operators.kernels import Kernel, kernel_by_name

__all__ = [
    "RADIUS_PER_SIGMA",
    "TripletMerge",
    "PairMerge",
    "TripletSelection",
    "merge_radius",
    "merge_triplets",
    "merge_pairs",
    "resolve_triplets",
]

RADIUS_PER_SIGMA = 3.0
"""Influence radius over the Gaussian scale length of the project's Gaussian (``R = 3 s``)."""

SEPARATION_FACTOR = 0.9  # eta of dissertation eq. 3.11
RTOL = 1e-6  # relative tolerance of the radius iteration (dissertation eq. 3.13)
MAX_ITERATIONS = 100


class TripletMerge(NamedTuple):
    """Result of :func:`merge_triplets` for ``T`` triplets in ``d`` dimensions.

    ``x``, ``v`` ``(T, 2, d)``: positions and velocities of the new particles a, b;
    ``m`` ``(T,)``: the mass of each; ``h`` ``(T,)``: their influence radius (length);
    ``ok`` ``(T,)`` bool: the merge is valid (where False every output is 0).
    """

    x: jax.Array
    v: jax.Array
    m: jax.Array
    h: jax.Array
    ok: jax.Array


class PairMerge(NamedTuple):
    """Result of :func:`merge_pairs`: ``x``, ``v`` ``(T, d)``, ``m``, ``h`` ``(T,)``, ``ok``
    ``(T,)`` bool (where False every output is 0)."""

    x: jax.Array
    v: jax.Array
    m: jax.Array
    h: jax.Array
    ok: jax.Array


class TripletSelection(NamedTuple):
    """Result of :func:`resolve_triplets`: ``accepted`` ``(K,)`` bool per candidate;
    ``complete`` () bool: no candidate is left with all three members free (the selection is
    maximal); ``rounds`` () int32: the parallel rounds used."""

    accepted: jax.Array
    complete: jax.Array
    rounds: jax.Array


def _gaussian(dim: int) -> Kernel:
    if dim not in (1, 2, 3):
        raise ValueError(f"positions must have 1, 2 or 3 components, got {dim}")
    return kernel_by_name(f"We210{dim}0")


def _peak(kernel: Kernel, dtype) -> jax.Array:
    """C_d = s**d W(0, 3 s): the kernel's value at r = 0 for s = 1 (dimensionless)."""
    return kernel.value(jnp.zeros((), dtype), jnp.asarray(RADIUS_PER_SIGMA, dtype))


def _root(value: jax.Array, dim: int) -> jax.Array:
    return {1: lambda a: a, 2: jnp.sqrt, 3: jnp.cbrt}[dim](value)


def _norm(a: jax.Array) -> jax.Array:
    """|a| over the last axis, 0 at a = 0 with a finite (zero) gradient there."""
    square = jnp.sum(a * a, axis=-1)
    positive = square > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, square, 1.0)), 0.0)


def _unit(a: jax.Array, length: jax.Array, fallback: jax.Array) -> jax.Array:
    """a / length over the last axis, ``fallback`` where length is 0 (NaN-free gradients)."""
    positive = (length > 0)[..., None]
    return jnp.where(positive, a / jnp.where(positive, length[..., None], 1.0), fallback)


def _cross(a: jax.Array, b: jax.Array) -> jax.Array:
    """Cross product over the last axis: a scalar (the z component) in 2-D, a vector in 3-D."""
    if a.shape[-1] == 2:
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return jnp.cross(a, b)


def _common_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    return dtype, tuple(jnp.asarray(a, dtype) for a in arrays)


def _centre_of_mass(x, v, m):
    """Total mass (T,), its validity (T,), COM position and velocity (T, d)."""
    total = jnp.sum(m, axis=-1)
    positive = total > 0
    weight = m / jnp.where(positive, total, 1.0)[..., None]
    return (
        total,
        positive,
        jnp.sum(weight[..., None] * x, axis=-2),
        jnp.sum(weight[..., None] * v, axis=-2),
    )


def _check_shapes(x, v, m, h, members: int) -> None:
    if x.ndim != 3 or x.shape[1] != members:
        raise ValueError(f"x must have shape (T, {members}, d), got {x.shape}")
    if v.shape != x.shape or m.shape != x.shape[:2] or h.shape != x.shape[:2]:
        raise ValueError(
            f"v must have the shape of x {x.shape} and m, h the shape {x.shape[:2]}; got "
            f"v {v.shape}, m {m.shape}, h {h.shape}"
        )


def merge_radius(
    separation: jax.Array,
    kernel_value: jax.Array,
    dim: int,
    *,
    rtol: float = RTOL,
    max_iterations: int = MAX_ITERATIONS,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Solve ``W(d, R) = W_p`` for the project's Gaussian, the original's way (step 3 above).

    ``separation`` (length) is the wanted half separation ``d`` and ``kernel_value``
    (1/length**dim) the target ``W_p > 0``, any (equal) shapes. Returns ``(d, R, converged)``:
    the half separation actually used (capped at ``s_M``), the influence radius ``R = 3 s``
    (length) and a bool, False where the iteration did not meet ``rtol`` within
    ``max_iterations``. ``dim`` is 1, 2 or 3; values keep the input dtype.
    """
    dtype, (separation, kernel_value) = _common_dtype(separation, kernel_value)
    peak = _peak(_gaussian(dim), dtype)
    sigma_first = _root(peak / (math.e * kernel_value), dim)
    capped = separation > sigma_first
    half = jnp.where(capped, sigma_first, separation)

    def step(_, carry):
        sigma, done = carry
        new = _root(peak * jnp.exp(-((half / sigma) ** 2)) / kernel_value, dim)
        met = jnp.abs(new - sigma) < rtol * new  # the original's |(h - h_prev) / h| < rtol
        return jnp.where(done, sigma, new), done | met

    sigma, converged = lax.fori_loop(0, max_iterations, step, (sigma_first, capped))
    return half, RADIUS_PER_SIGMA * sigma, converged


def merge_triplets(
    x: jax.Array,
    v: jax.Array,
    m: jax.Array,
    h: jax.Array,
    *,
    separation_factor: float = SEPARATION_FACTOR,
    rtol: float = RTOL,
    max_iterations: int = MAX_ITERATIONS,
) -> TripletMerge:
    """Merge ``T`` triplets into ``T`` pairs, conserving mass, COM, linear and angular momentum.

    ``x``, ``v`` ``(T, 3, d)`` positions and velocities, ``m`` ``(T, 3)`` masses, ``h``
    ``(T, 3)`` influence radii (lengths, the kernels' support ``R``); ``d`` is 2 or 3, read from
    ``x``. Returns a :class:`TripletMerge` (``x``, ``v`` ``(T, 2, d)``, ``m``, ``h``, ``ok``
    ``(T,)``), which unpacks as ``x_new, v_new, m_new, h_new, ok``. The steps and formulas are
    in the module docstring. ``separation_factor`` is the ``0.9``, ``rtol`` and
    ``max_iterations`` the radius iteration's ``1e-6`` and ``100`` (static Python numbers).
    """
    dtype, (x, v, m, h) = _common_dtype(x, v, m, h)
    _check_shapes(x, v, m, h, 3)
    dim = x.shape[-1]
    if dim not in (2, 3):
        raise ValueError(f"triplet merging needs 2-D or 3-D positions, got d = {dim}")
    kernel = _gaussian(dim)

    total, mass_ok, x_p, v_p = _centre_of_mass(x, v, m)
    mass = 0.5 * total
    r_pk = x_p[:, None, :] - x  # (T, 3, d), COM minus member, as in the original
    v_pk = v_p[:, None, :] - v
    distance = _norm(r_pk)  # (T, 3)
    weight = m / jnp.where(mass_ok, total, 1.0)[:, None]
    kernel_value = jnp.sum(weight * kernel.value(distance, h), axis=-1)
    separation = separation_factor * jnp.mean(distance, axis=-1)

    finite_inputs = jnp.all(jnp.isfinite(x_p), -1) & jnp.all(jnp.isfinite(v_p), -1)
    valid = mass_ok & finite_inputs & (kernel_value > 0) & (separation > 0)
    valid &= jnp.isfinite(kernel_value) & jnp.isfinite(separation)
    # Guarded stand-ins for invalid merges, so no inf/NaN is ever formed (nor its gradient).
    kernel_value = jnp.where(valid, kernel_value, 1.0)
    separation = jnp.where(valid, separation, 1.0)
    half, radius, converged = merge_radius(
        separation, kernel_value, dim, rtol=rtol, max_iterations=max_iterations
    )
    half = jnp.where(valid, half, 1.0)
    mass_safe = jnp.where(valid, mass, 1.0)

    # Longest edge; ties go to the first of 01, 02, 12.
    edges = jnp.stack([x[:, 0] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 2]], axis=1)
    edge_length = _norm(edges)
    longest = jnp.argmax(edge_length, axis=1)
    edge = jnp.take_along_axis(edges, longest[:, None, None], axis=1)[:, 0]
    first_axis = jnp.zeros((dim,), dtype).at[0].set(1.0)
    e = _unit(edge, _norm(edge), first_axis)

    spin_k = _cross(r_pk, v_pk)  # (T, 3) in 2-D, (T, 3, 3) in 3-D
    spin = jnp.sum((m if dim == 2 else m[..., None]) * spin_k, axis=1)  # G: (T,) or (T, 3)
    if dim == 2:
        axis = e
        tangent = jnp.stack([-e[:, 1], e[:, 0]], axis=-1)  # z x e
        kick = (spin / (2.0 * half * mass_safe))[:, None] * tangent
    else:
        spin_length = _norm(spin)
        spin_unit = _unit(spin, spin_length, jnp.zeros((3,), dtype))
        normal = jnp.cross(r_pk[:, 1] - r_pk[:, 0], r_pk[:, 2] - r_pk[:, 0])
        s = jnp.cross(normal, spin)
        eps = float(jnp.finfo(dtype).eps)
        use_s = _norm(s) > math.sqrt(eps) * _norm(normal) * spin_length
        candidate = jnp.where(use_s[:, None], s, e)

        def perpendicular(a):  # a minus its component along G (Gram-Schmidt)
            return a - jnp.sum(a * spin_unit, axis=-1, keepdims=True) * spin_unit

        candidate = perpendicular(candidate)
        axis = _unit(candidate, _norm(candidate), e)
        kick = jnp.cross(spin, axis) / (2.0 * half * mass_safe)[:, None]

    offset = half[:, None] * axis
    x_new = jnp.stack([x_p - offset, x_p + offset], axis=1)
    v_new = jnp.stack([v_p - kick, v_p + kick], axis=1)
    m_new = mass
    ok = valid & converged
    ok &= jnp.all(jnp.isfinite(x_new), axis=(1, 2)) & jnp.all(jnp.isfinite(v_new), axis=(1, 2))
    ok &= jnp.isfinite(radius) & (radius > 0)
    return TripletMerge(
        x=jnp.where(ok[:, None, None], x_new, 0.0),
        v=jnp.where(ok[:, None, None], v_new, 0.0),
        m=jnp.where(ok, m_new, 0.0),
        h=jnp.where(ok, radius, 0.0),
        ok=ok,
    )


def merge_pairs(x: jax.Array, v: jax.Array, m: jax.Array, h: jax.Array) -> PairMerge:
    """Merge ``T`` pairs into ``T`` particles: mass sum, COM position and velocity.

    ``x``, ``v`` ``(T, 2, d)``, ``m``, ``h`` ``(T, 2)`` (influence radii, lengths),
    ``d`` = 1, 2 or 3. The radius follows Vacondio et al. (2013), dissertation eq. 2.68: the
    new particle's own kernel value at its centre matches the pair's density there,
    ``m W(0, R) = sum_k m_k W(|x_p - x_k|, R_k)``, which for the project's Gaussian gives
    ``R = 3 (C_d / W_p)**(1/d)`` with ``W_p = sum_k m_k W_k / m``. Conserves mass and linear
    momentum, not angular momentum (the pair's spin about its COM is lost).
    """
    dtype, (x, v, m, h) = _common_dtype(x, v, m, h)
    _check_shapes(x, v, m, h, 2)
    dim = x.shape[-1]
    kernel = _gaussian(dim)
    total, mass_ok, x_p, v_p = _centre_of_mass(x, v, m)
    weight = m / jnp.where(mass_ok, total, 1.0)[:, None]
    distance = _norm(x_p[:, None, :] - x)
    kernel_value = jnp.sum(weight * kernel.value(distance, h), axis=-1)
    valid = mass_ok & (kernel_value > 0) & jnp.isfinite(kernel_value)
    valid &= jnp.all(jnp.isfinite(x_p), -1) & jnp.all(jnp.isfinite(v_p), -1)
    peak = _peak(kernel, dtype)
    radius = RADIUS_PER_SIGMA * _root(peak / jnp.where(valid, kernel_value, 1.0), dim)
    return PairMerge(
        x=jnp.where(valid[:, None], x_p, 0.0),
        v=jnp.where(valid[:, None], v_p, 0.0),
        m=jnp.where(valid, total, 0.0),
        h=jnp.where(valid, radius, 0.0),
        ok=valid,
    )


def resolve_triplets(
    first: jax.Array,
    second: jax.Array,
    third: jax.Array,
    wants: jax.Array,
    *,
    num_particles: int | None = None,
    priority: jax.Array | None = None,
    max_rounds: int | None = None,
) -> TripletSelection:
    """Accept candidate triplets so that no particle is in two accepted ones, in parallel.

    ``first``, ``second``, ``third`` ``(K,)`` int: the members of candidate triplet ``c``
    (usually ``first = arange(N)``, the particle that wants to merge, and its two chosen
    partners); ``-1`` (or any index outside ``[0, num_particles)``) for none. ``wants`` ``(K,)``
    bool. ``num_particles`` (static) defaults to ``K``. A candidate is *eligible* when it is
    wanted and has three distinct members in range; others are never accepted.

    Rounds of "accept every eligible candidate whose priority is the lowest among the
    candidates still open that touch each of its three members" (a scatter-min per round),
    then close every candidate that touches a member of an accepted one. Accepted triplets are
    disjoint (two of them sharing a particle would both be its minimum), and every round
    accepts at least the lowest open candidate, so after at most ``K`` rounds (the default
    ``max_rounds``; a ``lax.while_loop`` stops as soon as none is open) the selection is
    maximal: no eligible candidate is left with all three members free (``complete``).

    With the default priority (the candidate index) the result is exactly the original's
    serial pass in index order (accept a candidate if none of its members is used yet): a
    candidate is decided in the round after all lower-index candidates it conflicts with,
    the same way. The number of rounds is the length of the longest chain of such conflicts,
    small for scattered candidates but up to ~K/3 when candidates are ordered along a line of
    particles. A ``priority`` ``(K,)`` (lower wins; ties by index) gives the serial result in
    that order instead, e.g. a scrambled one for fewer rounds. A ``max_rounds`` cap bounds the
    cost; stopped early, the accepted set is a subset of the serial one (never a conflict),
    ``complete`` is False, and the candidates left open can merge on a later step.
    """
    members = jnp.stack([first, second, third], axis=-1).astype(jnp.int32)  # (K, 3)
    count = members.shape[0]
    num = count if num_particles is None else num_particles
    rounds_cap = count if max_rounds is None else max_rounds
    in_range = (members >= 0) & (members < num)
    distinct = (
        (members[:, 0] != members[:, 1])
        & (members[:, 0] != members[:, 2])
        & (members[:, 1] != members[:, 2])
    )
    eligible = jnp.asarray(wants, bool) & jnp.all(in_range, axis=1) & distinct
    slots = jnp.where(in_range, members, num)  # slot num collects what is out of range
    index = jnp.arange(count, dtype=jnp.int32)
    if priority is None:
        key = index
    else:
        order = jnp.argsort(jnp.asarray(priority), stable=True)
        key = jnp.zeros(count, jnp.int32).at[order].set(index)  # rank: distinct keys
    never = jnp.iinfo(jnp.int32).max

    def still_open(carry):
        _, _, open_, rounds = carry
        return jnp.any(open_) & (rounds < rounds_cap)

    def round_(carry):
        accepted, used, open_, rounds = carry
        open_key = jnp.broadcast_to(jnp.where(open_, key, never)[:, None], (count, 3))
        lowest = jnp.full(num + 1, never, jnp.int32).at[slots].min(open_key)
        won = open_ & jnp.all(lowest[slots] == key[:, None], axis=1)
        used = used.at[jnp.where(won[:, None], slots, num)].set(True)
        open_ = open_ & ~jnp.any(used[slots], axis=1)
        return accepted | won, used, open_, rounds + 1

    start = (
        jnp.zeros(count, bool),
        jnp.zeros(num + 1, bool),
        eligible,
        jnp.zeros((), jnp.int32),
    )
    accepted, _, open_, rounds = lax.while_loop(still_open, round_, start)
    return TripletSelection(accepted=accepted, complete=~jnp.any(open_), rounds=rounds)
