"""The merger block (features §5.3-5.4): particles coalesce, 3 -> 2 (or 2 -> 1 for comparison).

Inside the jitted step, vectorised over all candidates:

1. ``condition`` selects the living candidates; partners must satisfy
   ``neighbor_condition`` and be closer than their ``max_neighbor_distance``. Each candidate
   takes its two nearest such neighbours from the neighbour list (within its radius, the
   original's cell stencil; mirrored ghosts are not partners), as the list was before the
   particles the step's earlier blocks placed (a splitter's daughters, an emitter's
   particles; :meth:`~nauticle_jax.interactions.PairContext.list_before_arrivals`):
   they are neither partners nor candidates with partners until the next step, and the list
   is not rebuilt for them (it is rebuilt if particles moved). The original's merger also
   searches the cell lists of the step's start, which do not hold the daughters. Only the
   candidates' rows are searched, :func:`~nauticle_jax.neighbours.placement_room` rows at
   a time (on the refined Taylor-Green scene the search on every row was most of the cost
   of a step with merges).
2. Triplets that share no particle are chosen in parallel
   (:func:`~nauticle_jax.merging.resolve_triplets`, the same selection as the original's
   serial pass in index order).
3. Each triplet becomes two particles (:func:`~nauticle_jax.merging.merge_triplets`: mass,
   centre of mass, linear and angular momentum conserved). Both are copies of the first
   partner (every other field, its history included, as the original), with the new mass,
   radius, position, velocity and fresh ids; they take the slots of the candidate and of its
   first partner, and the second partner's slot is freed. A triplet whose radius solve does
   not converge is skipped and counted (``counters["merge_skipped"]``); merges are counted
   in ``counters["merged"]``.
4. ``pairwise: true``: each candidate merges with its nearest partner into one particle
   (:func:`~nauticle_jax.merging.merge_pairs`, which loses the pair's angular momentum),
   placed in the candidate's slot as a copy of the candidate; the partner's slot is freed.

Steps without a candidate skip the block's work (a ``lax.cond``). Merging never needs free
slots. Partner positions are taken as ``x_i + r_ji`` (periodic
images included), and the new particles are wrapped, mirrored or cut off like any moved
particle. Their ``periodic_jump`` is therefore the candidate's (plus the wraps of the new
positions), not the first partner's, so their unwrapped positions lie next to the candidate's.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import merging
from .errors import CaseError
from .neighbours import placement_room
from .population import NEXT_ID, per_particle_scalar, settle, when

MERGED = "merged"
SKIPPED = "merge_skipped"


RADIUS_LADDER = 2.0  # search radii are rounded up to a power of this (length units)


def _search_texts(plan) -> list:
    """The ``search_radius`` texts of the scene's merger blocks."""
    from .plan import MergerPlan

    return [b.search_radius for b in plan.schedule if isinstance(b, MergerPlan) and b.search_radius]


def rounded_radius(value: float) -> float:
    """``value`` rounded up to the next power of :data:`RADIUS_LADDER` (so that a radius
    that changes a little every frame rebuilds the neighbour list only now and then)."""
    if not (np.isfinite(value) and value > 0):
        raise CaseError(f"the merger's search_radius must be positive and finite, got {value}")
    k = np.ceil(np.log(value) / np.log(RADIUS_LADDER) - 1e-9)
    return float(RADIUS_LADDER**k)


def initial_search_radius(plan, constant_values: dict, registry) -> float | None:
    """The partner search radius for the initial particles (host; None without one):
    the largest merger ``search_radius`` with ``numparticles`` the initial count, rounded."""
    from .hostcontext import HostContext

    texts = _search_texts(plan)
    if not texts:
        return None
    host = HostContext(
        registry,
        np.float64,
        {**constant_values, "numparticles": np.asarray(float(plan.n))},
        {},
        "a merger's search_radius",
    )
    return max(rounded_radius(float(np.max(host.evaluate(t)))) for t in texts)


def frame_search_radius(scene, state) -> float | None:
    """The partner search radius for ``state`` (host, at a frame start; None without one)."""
    texts = _search_texts(scene.plan)
    if not texts:
        return None
    values = [
        float(np.max(np.asarray(scene.evaluate_global(t.expr, state, where=t.at.describe()))))
        for t in texts
    ]
    return max(rounded_radius(v) for v in values)


def initial_counters(plan) -> dict[str, jax.Array]:
    """The merge counters of the initial state (empty without merger blocks)."""
    from .plan import MergerPlan

    if not any(isinstance(b, MergerPlan) for b in plan.schedule):
        return {}
    return {MERGED: jnp.zeros((), jnp.int32), SKIPPED: jnp.zeros((), jnp.int32)}


def _nearest(score: jax.Array, count: int) -> tuple[jax.Array, jax.Array]:
    """Columns of the ``count`` smallest scores per row, ``(N, count)``, and whether each
    is finite (a partner was found).

    The same columns as ``lax.top_k(-score, count)`` (ties to the lower column, also among
    the infinite scores), found as ``count`` masked ``argmin`` passes: XLA's CPU top-k is a
    sort, which made it most of the cost of a step with an active merger (``count`` is 1 or
    2 here).
    """
    n, k = score.shape
    if k < count:  # fewer list columns than partners wanted
        score = jnp.concatenate([score, jnp.full((n, count - k), jnp.inf, score.dtype)], axis=1)
    column = jnp.arange(score.shape[1])[None, :]
    best = jnp.argmin(score, axis=1)  # argmin's first minimum: top_k's tie rule
    cols, taken = [best], column == best[:, None]
    for _ in range(count - 1):
        best = jnp.argmin(jnp.where(taken, jnp.inf, score), axis=1)
        # a row whose free scores are all infinite takes its first free column (argmin
        # would give column 0 again when it is taken)
        first_free = jnp.argmin(taken, axis=1)
        best = jnp.where(jnp.take_along_axis(taken, best[:, None], axis=1)[:, 0], first_free, best)
        cols.append(best)
        taken = taken | (column == best[:, None])
    found = [jnp.isfinite(jnp.take_along_axis(score, c[:, None], axis=1)[:, 0]) for c in cols]
    col = jnp.stack(cols, axis=1).astype(jnp.int32)
    return jnp.minimum(col, k - 1), jnp.stack(found, axis=1)


def merge(program, ctx, block) -> None:
    """Apply one merger block to the step's context (see the module docstring).

    The per-particle values are evaluated every step; the search and the merges run only
    in steps with a candidate (``population.when``).
    """
    values = {
        key: per_particle_scalar(ctx, e, f"{block.where}.{key}", f"the merger value {key}")
        for key, e in block.expressions()
    }
    wants = (values["condition"] != 0) & ctx.alive()
    when(program, ctx, jnp.any(wants), lambda: _merge(program, ctx, block, values, wants))


def _search(pc, values, wants, count: int):
    """Each candidate's ``count`` nearest eligible partners: ``(partners, found, offsets)``,
    ``(N, count)`` slots (-1: none), bool and ``(N, count, d)`` partner offsets ``r_ji``.

    Searched on the list as it was before this step's newcomers (no rebuild for them), on
    the candidates' rows alone, :func:`~nauticle_jax.neighbours.placement_room` rows at a
    time in slot order (a few chunks outside a refined region: the search on all ``N x K``
    entries was most of the cost of a step with merges there); the rows of non-candidates
    find nothing. Row by row the same arithmetic as a search on every row.
    """
    nl = pc.list_before_arrivals()
    n = nl.n_particles
    room = placement_room(n)
    chunks = -(-n // room)
    order = jnp.nonzero(wants, size=chunks * room, fill_value=n)[0].astype(jnp.int32)
    d = pc.r.shape[1]
    start = (
        jnp.full((n, count), -1, jnp.int32),
        jnp.zeros((n, count), bool),
        jnp.zeros((n, count, d), pc.r.dtype),
    )

    def chunk(c, carry):
        partners, found, offsets = carry
        rows = jax.lax.dynamic_slice(order, (c * room,), (room,))
        slots, dist, real, r_ji = pc.rows_before_arrivals(nl, rows)  # (room, K)
        safe = jnp.where(real, slots, 0)
        partner_ok = (
            real
            & (values["neighbor_condition"][safe] != 0)
            & (dist < values["max_neighbor_distance"][safe])
        )
        col, hit = _nearest(jnp.where(partner_ok, dist, jnp.inf), count)
        mine = jnp.where(hit, jnp.take_along_axis(slots, col, axis=1), -1)
        offset = jnp.take_along_axis(r_ji, col[:, :, None], axis=1)
        return (
            partners.at[rows].set(mine, mode="drop"),
            found.at[rows].set(hit, mode="drop"),
            offsets.at[rows].set(offset, mode="drop"),
        )

    used = (jnp.sum(wants, dtype=jnp.int32) + room - 1) // room
    return jax.lax.fori_loop(0, used, chunk, start)


def _merge(program, ctx, block, values, wants) -> None:
    pc = ctx.interactions
    assert pc is not None, "a scene with a merger builds a neighbour list (plan.py)"
    n, dtype = ctx.n, ctx.dtype
    i32 = jnp.int32
    alive = ctx.alive()
    fields = ctx.fields
    for key in ("radius_field", "mass_field"):
        if fields[getattr(block, key)].ndim != 1:
            raise CaseError(
                f"the merger's {key} '{getattr(block, key)}' must be a scalar field",
                hint=f"at {block.where}",
            )
    velocity = fields[block.velocity_field]
    if velocity.shape != fields["r"].shape:
        raise CaseError(
            f"the merger's velocity_field '{block.velocity_field}' must be a vector field like r",
            hint=f"at {block.where}",
        )
    count = 1 if block.pairwise else 2
    partners, found, offsets = _search(pc, values, wants, count)
    wants = wants & jnp.all(found, axis=1)
    me = jnp.arange(n, dtype=i32)
    if block.pairwise:  # a private third member per candidate: pairs conflict only by pairs
        chosen = merging.resolve_triplets(me, partners[:, 0], me + n, wants, num_particles=2 * n)
    else:
        chosen = merging.resolve_triplets(
            me, partners[:, 0], partners[:, 1], wants, num_particles=n
        )
    r = fields["r"]  # (N, d): merging scenes are 2-D or 3-D (plan.py)
    x = jnp.concatenate([r[:, None, :], r[:, None, :] + offsets], axis=1)
    members = jnp.concatenate([me[:, None], jnp.maximum(partners, 0)], axis=1)
    v = velocity[members]
    m = fields[block.mass_field][members]
    h = fields[block.radius_field][members]
    out: merging.PairMerge | merging.TripletMerge
    if block.pairwise:
        out = merging.merge_pairs(x, v, m, h)
        new_x, new_v = out.x[:, None, :], out.v[:, None, :]
    else:
        out = merging.merge_triplets(x, v, m, h)
        new_x, new_v = out.x, out.v
    done = chosen.accepted & out.ok
    skipped = chosen.accepted & ~out.ok
    # destinations: the candidate's slot, then (triplets) its first partner's
    template = me if block.pairwise else members[:, 1]
    dest = [jnp.where(done, me, n)] + ([] if block.pairwise else [jnp.where(done, template, n)])
    freed = jnp.where(done, members[:, -1], n)

    def write(old, values_per_new):
        """Scatter one value per new particle (k-th destination) into ``old``."""
        for k, d in enumerate(dest):
            old = old.at[d].set(values_per_new[k].astype(old.dtype), mode="drop")
        return old

    for name, value in list(fields.items()):
        if name == "periodic_jump":  # the new positions are unwrapped about the candidate
            fields[name] = write(value, [value[me]] * len(dest))
        elif name != "id":
            fields[name] = write(value, [value[template]] * len(dest))
    for name in list(ctx.history):
        if ctx.history[name].shape[:1] == (n,):
            ctx.history[name] = write(ctx.history[name], [ctx.history[name][template]] * len(dest))
    fields["r"] = write(fields["r"], [new_x[:, k] for k in range(len(dest))])
    fields[block.velocity_field] = write(
        fields[block.velocity_field], [new_v[:, k] for k in range(len(dest))]
    )
    fields[block.mass_field] = write(fields[block.mass_field], [out.m] * len(dest))
    fields[block.radius_field] = write(fields[block.radius_field], [out.h] * len(dest))
    rank = jnp.cumsum(done.astype(i32), dtype=i32) - 1
    start = ctx.counters[NEXT_ID] + len(dest) * rank
    fields["id"] = write(fields["id"], [(start + k).astype(dtype) for k in range(len(dest))])
    merges = jnp.sum(done.astype(i32), dtype=i32)
    ctx.counters[NEXT_ID] = (ctx.counters[NEXT_ID] + len(dest) * merges).astype(i32)
    ctx.counters[MERGED] = (ctx.counters[MERGED] + merges).astype(i32)
    ctx.counters[SKIPPED] = (ctx.counters[SKIPPED] + jnp.sum(skipped.astype(i32))).astype(i32)
    settle(program, ctx, alive.at[freed].set(False, mode="drop"))
