"""Per-pair memory: values that an operator keeps per neighbour pair from step to step.

A contact law with a history (the Mindlin tangential spring of ``dem_l``/``dem_a``: the
tangential displacement accumulated since the contact began) needs, for every pair, what it
stored at the end of the last step. Its function spec declares a
:class:`~operators.requirements.PairHistory`; the analysis pass gives each such call a memory
name (:func:`operators.pairs.memory_key`), and the Plan's ``pair_needs`` carry it.

Layout: one :class:`PairMemory` per name in ``State.pairs``, in the neighbour list's dense
layout: ``data`` ``{channel: (N, K, *t)}``, ``partner`` ``(N, K)`` int32 the identity of the
pair's other particle that each slot was stored for (-1: nothing stored) and ``owner``
``(N,)`` int32 the identity of each row's particle. Identities are the carried ``id`` field
where particles come and go (slots are reused) and the slot index otherwise; a mirror image
across symmetric walls is ``27 id + p`` with ``p`` in 1..26 its mirror pattern (which
walls), a real particle ``27 id``. On a periodic axis a partner is the particle itself
(the pair geometry takes the minimum image), so a contact across the boundary keeps its
memory.

Reading (:meth:`Book.recall`) matches the current list's partners against the stored ones,
``new[:, :, None] == old[:, None, :]`` per row, so it does not matter whether the list was
rebuilt (columns move), re-allocated with another width, or particles were wrapped; pairs
without a match, and rows whose particle changed (a freed slot reused), read zero. Writing
(:meth:`Book.remember`) stores the values where the operator says the pair persists (a
contact: ``d < R_i + R_j``) and forgets the rest, so a contact that opens starts from zero
when it closes again. The memory of a step is what the last call of the step stored; calls
that share a memory (``dem_l`` and ``dem_a`` with the same arguments) store the same values.

Cost: the match is ``O(N K^2)`` per recall (a masked product, differentiable in the
stored values). Width: the memory's ``K`` follows the list's (:func:`fit`, called where the
list is allocated), so the scan carries one shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .errors import CaseError
from .state import State

PATTERNS = 27  # identities per particle: itself and up to 26 mirror images (3-D corners)


@dataclass(frozen=True)
class PairMemory:
    """One memory: ``owner`` ``(N,)``, ``partner`` ``(N, K)`` (int32, -1: none) and
    ``data`` ``{channel: (N, K, *t)}`` (see the module docstring)."""

    owner: jax.Array
    partner: jax.Array
    data: dict[str, jax.Array] = field(default_factory=dict)


jax.tree_util.register_dataclass(
    PairMemory, data_fields=["owner", "partner", "data"], meta_fields=[]
)


def declared(plan) -> dict[str, tuple[tuple[str, tuple[int, ...]], ...]]:
    """The memories of a plan's pair calls: ``{name: ((channel, tshape), ...)}``."""
    out: dict[str, tuple[tuple[str, tuple[int, ...]], ...]] = {}
    for need in plan.pair_needs:
        memory = getattr(need, "memory", None)
        if memory is None:
            continue
        name, keeps = memory
        dim = plan.dim or 1
        out[name] = tuple((c, (dim,) if kind == "vector" else ()) for c, kind in keeps.channels)
    return out


def empty(spec, n: int, k: int, dtype) -> PairMemory:
    """A memory with nothing stored for ``n`` rows of ``k`` slots."""
    return PairMemory(
        jnp.full((n,), -1, jnp.int32),
        jnp.full((n, k), -1, jnp.int32),
        {c: jnp.zeros((n, k) + t, dtype) for c, t in spec},
    )


def initial(plan, state: State, dtype) -> dict[str, PairMemory]:
    """Empty memories for ``state`` (its neighbour list gives the width)."""
    memories = declared(plan)
    if not memories or state.neighbours is None:
        return {}
    n, k = state.neighbours.idx.shape
    return {name: empty(spec, n, k, dtype) for name, spec in memories.items()}


def fit(state: State) -> State:
    """``state`` with every memory resized to its neighbour list (host side: after a list
    was allocated or re-allocated, so that the scan carries one shape). New rows and slots
    hold nothing; the stored pairs of a row move to its first slots (their order does not
    matter: they are matched by partner), and only stored pairs beyond the new width would
    be dropped (a list is never narrower than the contacts it finds)."""
    if not state.pairs or state.neighbours is None:
        return state
    n, k = state.neighbours.idx.shape
    out = {}
    for name, mem in state.pairs.items():
        n0, k0 = mem.partner.shape
        if (n0, k0) == (n, k):
            out[name] = mem
            continue
        partner = np.asarray(mem.partner)
        order = np.argsort(partner < 0, axis=1, kind="stable")[:, :k]  # stored pairs first
        rows = min(n0, n)
        new_partner = np.full((n, k), -1, np.int32)
        new_owner = np.full((n,), -1, np.int32)
        new_owner[:rows] = np.asarray(mem.owner)[:rows]
        width = min(k0, k)
        new_partner[:rows, :width] = np.take_along_axis(partner, order, 1)[:rows, :width]
        data = {}
        for c, arr in mem.data.items():
            a = np.asarray(arr)
            new = np.zeros((n, k) + a.shape[2:], a.dtype)
            idx = order.reshape(order.shape + (1,) * (a.ndim - 2))
            new[:rows, :width] = np.take_along_axis(a, idx, 1)[:rows, :width]
            data[c] = jnp.asarray(new)
        out[name] = PairMemory(jnp.asarray(new_owner), jnp.asarray(new_partner), data)
    return state.replace(pairs=out)


def to_payload(pairs: dict[str, PairMemory]) -> dict:
    """The memories as a checkpoint tree of host arrays (names kept as attributes: a
    memory's name is SFL text, which may hold '/')."""
    return {
        f"memory{i}": {
            "name": name,
            "owner": np.asarray(mem.owner),
            "partner": np.asarray(mem.partner),
            "data": {c: np.asarray(v) for c, v in mem.data.items()},
        }
        for i, (name, mem) in enumerate(sorted(pairs.items()))
    }


def from_payload(payload, template: dict[str, PairMemory]) -> dict[str, PairMemory]:
    """The memories of a checkpoint tree (:func:`to_payload`) for a scene whose memories are
    ``template``; a memory the checkpoint lacks (a run written before memories were saved)
    starts empty. Widths may differ from the current list's: :func:`fit` them."""
    stored = {m["name"]: m for m in (payload or {}).values() if isinstance(m, dict)}
    out = {}
    for name, empty_mem in template.items():
        m = stored.get(name)
        if m is None or set(m.get("data", {})) != set(empty_mem.data):
            out[name] = empty_mem
            continue
        out[name] = PairMemory(
            jnp.asarray(m["owner"], jnp.int32),
            jnp.asarray(m["partner"], jnp.int32),
            {c: jnp.asarray(m["data"][c], empty_mem.data[c].dtype) for c in empty_mem.data},
        )
    return out


def identities(src, ids) -> tuple[jax.Array, jax.Array]:
    """The owner ``(N,)`` and partner ``(N, K)`` identities of the current pairs of the
    pair context ``src`` (see the module docstring); ``ids`` the carried ``id`` field or
    None (the slot index is the identity). Dead rows and empty slots are -1."""
    src.geometry()  # brings the list up to date
    nl = src.nl
    n = nl.idx.shape[0]
    if ids is None:
        own = jnp.arange(n, dtype=jnp.int32)
        if src.alive is not None:
            own = jnp.where(src.alive, own, -1)
    else:
        own = jnp.round(jnp.asarray(ids)).astype(jnp.int32)
    real = jnp.where(own >= 0, own * PATTERNS, -1)
    domain = src.owner.spec.domain
    lower = jnp.asarray(domain.lower, nl.ghost_offset.dtype)
    upper = jnp.asarray(domain.upper, nl.ghost_offset.dtype)
    mirrored = nl.ghost_sign < 0  # (G, d)
    at_upper = nl.ghost_offset > lower + upper  # offset 2*upper rather than 2*lower
    code = jnp.where(mirrored, jnp.where(at_upper, 2, 1), 0).astype(jnp.int32)
    weights = 3 ** jnp.arange(code.shape[1], dtype=jnp.int32)
    pattern = jnp.sum(code * weights, axis=1).astype(jnp.int32)  # sum promotes under x64
    src_id = jnp.take(own, nl.ghost_src, mode="fill", fill_value=-1)
    ghost = jnp.where(src_id >= 0, src_id * PATTERNS + pattern, -1)
    extended = jnp.concatenate([real, ghost, jnp.full((1,), -1, jnp.int32)])
    return own.astype(jnp.int32), extended[nl.idx].astype(jnp.int32)


class Book:
    """The memories of one traced step: the stored ones of the state (:meth:`recall`) and
    what the step's calls store (:meth:`remember`; :meth:`result` for the next state)."""

    def __init__(self, old: dict[str, PairMemory]):
        self.old = dict(old)
        self.new: dict[str, PairMemory] = {}
        self.locked: str | None = None  # set while a loop body is traced (iterate blocks)

    def has(self, key: str) -> bool:
        return key in self.old

    def recall(self, ctx, src, key: str) -> dict[str, jax.Array]:
        old = self.old[key]
        own, partner = identities(src, ctx.fields.get("id"))
        same = (own >= 0) & (old.owner == own)
        match = (
            (partner[:, :, None] == old.partner[:, None, :])
            & (partner >= 0)[:, :, None]
            & same[:, None, None]
        )
        out = {}
        for c, arr in old.data.items():
            weights = match.astype(arr.dtype)
            out[c] = jnp.einsum("nkm,nm...->nk...", weights, arr)
        return out

    def remember(self, ctx, src, key: str, values: dict[str, jax.Array], keep) -> None:
        if self.locked is not None:
            raise CaseError(
                f"a contact law that keeps a per-pair history ({key}) cannot be evaluated "
                f"inside the iterate block '{self.locked}'"
            )
        old = self.old[key]
        own, partner = identities(src, ctx.fields.get("id"))
        keep = jnp.asarray(keep) & (partner >= 0)
        data = {}
        for c, ref in old.data.items():
            v = jnp.asarray(values[c], ref.dtype)
            if v.shape[2:] != ref.shape[2:] or v.shape[:2] != partner.shape:
                raise ValueError(
                    f"per-pair memory {key}: channel {c} has shape {v.shape}, expected "
                    f"{partner.shape + ref.shape[2:]}"
                )
            m = keep.reshape(keep.shape + (1,) * (v.ndim - 2))
            data[c] = jnp.where(m, v, jnp.zeros((), v.dtype))
        self.new[key] = PairMemory(own, jnp.where(keep, partner, -1).astype(jnp.int32), data)

    def result(self) -> dict[str, PairMemory]:
        """The memories after the step: what was stored, the old ones elsewhere."""
        return {k: self.new.get(k, v) for k, v in self.old.items()}


def contact_lines(memories: dict[str, PairMemory], prefix: str, ids=None):
    """The stored pairs of the memories whose name starts with ``prefix`` as VTK lines
    (host side): ``(L, 2)`` slots ``i < j`` of real particles (mirror images are left out)
    and the stored channels per line (``on`` left out); None if there are none.
    ``ids``: the carried ``id`` field (identities are slots without it)."""
    rows: list[np.ndarray] = []
    data: dict[str, list[np.ndarray]] = {}
    for name, mem in memories.items():
        if not name.startswith(prefix):
            continue
        partner = np.asarray(mem.partner)
        real = (partner >= 0) & (partner % PATTERNS == 0)
        ident = partner // PATTERNS
        if ids is None:
            slot = np.where(real, ident, -1)
        else:  # the slot that holds each identity now
            have = np.round(np.asarray(ids)).astype(np.int64)
            order = np.argsort(have)
            at = np.clip(np.searchsorted(have[order], ident), 0, len(have) - 1)
            found = real & (have[order][at] == ident)
            slot = np.where(found, order[at], -1)
        i = np.broadcast_to(np.arange(partner.shape[0])[:, None], partner.shape)
        keep = real & (slot > i)
        rows.append(np.stack([i[keep], slot[keep]], axis=1))
        for c, arr in mem.data.items():
            if c != "on":
                data.setdefault(c, []).append(np.asarray(arr)[keep])
    if not rows or not sum(len(r) for r in rows):
        return None
    return np.concatenate(rows), {c: np.concatenate(v) for c, v in data.items()}
