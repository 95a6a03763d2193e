"""Particles that come and go: fixed-capacity slots, and the sink and emitter blocks.

A scene with sinks or emitters (features §3.7) keeps its particles in ``C`` slots
(``particle_system.capacity``; by default the initial count plus room for four emissions of
every emitter). The state carries an ``alive`` mask and the fields ``id`` (a particle's
identity, -1 in free slots) and ``gid`` (its grid id); every operator, reduction and output
looks at living slots only.

* **Sink**: every step, the particles where its condition holds are removed (their slots
  become free).
* **Emitter**: every step where its condition holds, one particle appears at every node of
  its grids, in the free slots with the lowest indices (a cumulative sum over the free
  mask). The new particle starts as a copy of the first living particle (the original
  copies particle 0), with ``r`` at its node, a fresh ``id``, the grid's ``gid``, and every
  ``initializer`` field evaluated at the new particle (the original evaluates it at
  particle 0). If the free slots cannot take the whole emission, nothing is emitted and the
  counter ``capacity_needed`` says how many slots the step needed: a run redoes the frame
  with more room, a sweep or rollout raises.

Both blocks run at the start of a step, sinks before emitters, as in the original.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sfl import SFLShapeError
from sfl.evaluator import describe_shape, evaluate_expression

NEXT_ID = "next_id"
NEEDED = "capacity_needed"
IDENTITY_FIELDS = ("id", "gid")


def slot_layout(plan, setup, initial_values) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Positions ``(C, d)``, grid ids ``(C,)`` and the alive mask ``(C,)`` of the initial slots.

    Without sinks or emitters ``C`` is the particle count and the mask is None. Free slots
    are parked at the domain's lower corner (they are never anyone's neighbour).
    """
    r0 = np.asarray(initial_values.get("r", setup.positions), dtype=np.float64)
    n = plan.n
    r0 = r0.reshape(n, -1) if n else np.zeros((0, plan.dim or 1))
    gid = np.asarray(setup.gid if setup.gid is not None else np.zeros(n), dtype=np.float64)
    if not plan.population:
        return r0, gid, None
    slots = plan.capacity
    parked = np.broadcast_to(np.asarray(plan.domain.lower, np.float64), (slots - n, plan.dim))
    alive = np.arange(slots) < n
    return (np.concatenate([r0, parked]), np.concatenate([gid, np.zeros(slots - n)]), alive)


def initial_counters(plan) -> dict[str, jnp.ndarray]:
    """The population counters of the initial state (empty without sinks or emitters)."""
    if not plan.population:
        return {}
    return {NEXT_ID: jnp.asarray(plan.n, jnp.int32), NEEDED: jnp.asarray(plan.n, jnp.int32)}


def capacity_needed(state) -> int | None:
    """The most slots any step so far needed (host side), or None without population blocks."""
    value = state.counters.get(NEEDED)
    return None if value is None else int(value)


def slots_message(who: str, capacity: int, needed: int) -> str:
    """Why a sweep or a rollout stopped: it ran out of particle slots."""
    return (
        f"the particle slots ran out in {who}: a step needed {needed} slots but the scene "
        f"has {capacity}, and {who} cannot grow them (its shapes are fixed); set "
        f"particle_system.capacity: {needed} (or more) in the scene"
    )


def global_condition(ctx, expr, where: str):
    """A condition evaluated once, as one bool: a per-particle result is read at the first
    living particle (the original reads particle 0)."""
    ctx.per_particle = False
    val = evaluate_expression(expr, ctx, where=where)
    if val.tshape != ():
        raise SFLShapeError.covering(
            expr,
            f"a condition must be a scalar, but this gives {describe_shape(val.tshape)}",
            where,
        )
    data = jnp.asarray(val.data)
    if val.per_particle:
        alive = ctx.alive()
        data = data.reshape(data.shape[0])[0 if alive is None else jnp.argmax(alive)]
    return data.reshape(()) != 0


def when(program, ctx, active, apply) -> None:
    """Run a population update ``apply()`` only in steps where ``active`` (a traced bool) holds.

    ``apply`` changes ``ctx.fields``, ``ctx.history``, ``ctx.counters`` and the alive mask
    (through ``program.set_alive``); it runs inside ``lax.cond``, so a step without
    candidates skips its work. Values traced inside the branch do not leak: the pair cache is
    restored afterwards and the alive mask is set again outside. Evaluate anything that
    draws random numbers *before*, outside the branch, so that both branches agree on the
    draws.
    """
    pc = ctx.interactions
    snap = None if pc is None else pc.snapshot()

    def load(carry):
        fields, history, counters, alive = carry
        ctx.fields.clear()
        ctx.fields.update(fields)
        ctx.history.clear()
        ctx.history.update(history)
        ctx.counters.clear()
        ctx.counters.update(counters)
        ctx._alive = alive

    def save():
        return (dict(ctx.fields), dict(ctx.history), dict(ctx.counters), ctx.alive())

    def yes(carry):
        load(carry)
        apply()
        out = save()
        if pc is not None:
            pc.restore(snap)
            ctx.interactions = pc
        return out

    start = save()
    result = jax.lax.cond(active, yes, lambda carry: carry, start)
    load(result)
    program.set_alive(ctx, result[3])  # also recomputes the built-ins traced in the branch


def settle(program, ctx, alive) -> None:
    """After a block placed particles: keep ``r`` inside the domain (wrap, mirror, cut off),
    count the wraps, free the ids of dead slots, and set the new alive mask ``(C,)``."""
    fields = ctx.fields
    r, alive_after, jumps = program._restrict(fields["r"], alive)
    fields["r"] = r
    if "periodic_jump" in fields:
        fields["periodic_jump"] = fields["periodic_jump"] + jumps
    assert alive_after is not None  # a scene whose particles come and go carries a mask
    fields["id"] = jnp.where(alive_after, fields["id"], -1)
    program.set_alive(ctx, alive_after)  # also drops every cached pair term (r moved)


def per_particle_scalar(ctx, expr, where: str, what: str) -> jnp.ndarray:
    """A population block's per-particle value, ``(C,)`` in the scene's dtype; ``what``
    names it in the error when it is not a scalar per particle."""
    ctx.per_particle = True
    val = evaluate_expression(expr, ctx, where=where)
    if val.tshape != ():
        raise SFLShapeError.covering(
            expr,
            f"{what} must be a scalar per particle, but this gives {describe_shape(val.tshape)}",
            where,
        )
    return jnp.asarray(ctx.per_particle_data(val), ctx.dtype).reshape(ctx.n)


def sink(program, ctx, block) -> None:
    """Remove the particles where the sink's condition holds."""
    condition = per_particle_scalar(ctx, block.condition, block.where, "a sink condition")
    remove = (condition != 0) & ctx.alive()
    ctx.fields["id"] = jnp.where(remove, -1, ctx.fields["id"])
    program.set_alive(ctx, ctx.alive() & ~remove)


def emitter(program, ctx, block) -> None:
    """Add one particle at every node of the emitter's grids where its condition holds."""
    setup, dtype = program.setup, program.dtype
    nodes = jnp.asarray(setup.emitter_points[block.index], dtype)  # (M, d)
    node_gid = jnp.asarray(setup.emitter_gids[block.index], dtype)  # (M,)
    count = block.count
    alive = ctx.alive()
    on = global_condition(ctx, block.condition, block.where)
    free = ~alive
    i32 = jnp.int32
    rank = jnp.cumsum(free.astype(i32), dtype=i32) - 1  # rank of each free slot
    live = jnp.sum(alive.astype(i32), dtype=i32)
    fits = jnp.sum(free.astype(i32), dtype=i32) >= count
    new = free & (rank < count) & on & fits  # (C,) slots that receive a particle
    node = jnp.clip(rank, 0, count - 1)
    template = jnp.argmax(alive)  # first living slot (0 if none)
    fields = ctx.fields

    def masked(values, old):
        """``values`` in the new particles' slots, ``old`` elsewhere."""
        m = new.reshape(new.shape + (1,) * (old.ndim - 1))
        return jnp.where(m, jnp.asarray(values, old.dtype), old)

    def put(name, values):
        fields[name] = masked(values, fields[name])

    for name, value in list(fields.items()):
        if name not in ("r", "periodic_jump") + IDENTITY_FIELDS:
            put(name, jnp.broadcast_to(value[template], value.shape))
    put("r", nodes[node] if program.plan.dim > 1 else nodes[node, 0])
    if "periodic_jump" in fields:
        put("periodic_jump", jnp.zeros_like(fields["periodic_jump"]))
    next_id = ctx.counters[NEXT_ID]
    put("id", (next_id + rank).astype(dtype))
    put("gid", node_gid[node])
    emitted = (on & fits).astype(i32) * i32(count)
    ctx.counters[NEXT_ID] = (next_id + emitted).astype(i32)
    wanted = live + on.astype(i32) * i32(count)
    ctx.counters[NEEDED] = jnp.maximum(ctx.counters[NEEDED], wanted).astype(i32)
    program.set_alive(ctx, alive | new)
    for name, expr, where in block.initializer:  # at the new particles themselves
        put(name, program.value_of(ctx, name, "field", expr, where))
        if ctx.interactions is not None:  # cached pair terms of the old value
            ctx.interactions.assigned(name, fields, ctx.alive())
    for name in list(ctx.history):  # new particles start without a previous level
        if name in fields:
            ctx.history[name] = masked(fields[name], ctx.history[name])
