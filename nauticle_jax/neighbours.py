"""Fixed-capacity neighbour lists with periodic, mirror (symmetric) and open (cutoff) boundaries.

Built on jax-md's cell list, in jax-md's ``Dense`` neighbour format. The point set handed to
jax-md is the *extended set*: the ``N`` real particles followed by ``G`` ghost slots (mirror
images of real particles near symmetric walls), so that ghosts are found by the same cell list
as real particles.

Index space (used by :attr:`NeighbourList.idx` and :func:`extended_positions`)::

    0 .. N-1        real particles
    N .. N+G-1      ghost slots (slot g mirrors real particle ghost_src[g])
    N+G             sentinel = "no neighbour"

Life cycle: :func:`allocate` (host, not jittable) sizes the buffers from the data; :func:`update`
(jittable, works under ``lax.scan``) rebuilds the list only when some alive particle moved more
than ``skin/2`` since the last build or the alive mask changed, and sets the sticky
``did_overflow`` flag when the fixed capacities were too small. The host checks
``did_overflow`` once per frame and calls :func:`allocate` again with the current positions.
After population blocks (splitter, merger, sink, emitter) :func:`update_placed` patches the
list instead: the particles they placed, added or removed are taken out of every row and put
back where they are now, so that a step with a few splits or merges does not pay a rebuild.

Consumers (SPH operators) use :func:`pair_geometry` for ``r_ji = x_j - x_i``, distances and the
pair mask, and :func:`gather` for neighbour values with the mirror transforms applied.

Implementation notes:

* Ghost slots are assigned by a cumulative sum over per-particle "near wall" masks, one mask per
  mirror pattern (each non-empty choice of symmetric axes and, on each, the lower or upper wall;
  up to 26 patterns in 3-D). A particle is "near" a wall when closer than ``radius + skin``.
  Slots are ordered by pattern, then by particle index; unused slots have ``ghost_src = N+G``.
* Dead particles and unused ghost slots are kept out of jax-md's capacities: a
  ``custom_mask_function`` removes them from every candidate row and column (so they never count
  towards ``K``), ghost-slot rows are emptied too (only the first ``N`` rows are kept), and for
  the cell list they are parked at cell centres spread evenly over all cells (rank ``q`` among
  the parked points goes to cell ``q mod n_cells``), so they add at most
  ``ceil(n_parked / n_cells)`` to any cell's occupancy instead of piling into one cell.
* jax-md hashes ``floor(x / cell_size) mod cells_per_side``; positions are shifted so that the
  jax-md box starts at 0. On periodic axes the jax-md box is the domain length; on symmetric and
  cutoff axes it is the domain widened by ``radius + skin`` on both sides (the ghost band / a
  margin) and to at least 3.5 cells, so that a thin non-periodic axis does not disable the cell
  list. jax-md falls back to all-pairs candidates when a (periodic) axis is shorter than 3 cells.
* 1-D domains are padded to 2-D for jax-md (its cell list supports only 2-D and 3-D); the padded
  coordinate is 0 for every real particle and ghost.
* The candidate distance handed to jax-md is ``(radius + skin) * (1 + 1e-4)`` so that float32
  rounding in cell hashing can never lose a pair; the list may therefore hold a few candidates
  slightly beyond ``radius + skin`` (operators test ``dist < h_ij`` themselves).
* Every build (in :func:`allocate` too) is a full fixed-capacity build
  (:func:`nauticle_jax._jaxmd.dense_neighbours`): the skin test is ours because it must also
  rebuild the ghosts, and the mask closes over the current dead/unused masks, so nothing of
  jax-md is stored in :class:`NeighbourList` (static function fields would change the pytree
  structure under ``lax.scan``). All contact with jax-md (its cell grid and hash) is in
  :mod:`nauticle_jax._jaxmd`.
* Rows are computed for ghost slots too (jax-md works on the whole point set) but emptied by the
  mask, so they cost time, never columns.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from . import _jaxmd
from .domain import Domain

__all__ = [
    "NeighbourSpec",
    "NeighbourList",
    "allocate",
    "update",
    "update_for_moves",
    "update_placed",
    "placement_room",
    "extended_positions",
    "pair_geometry",
    "gather",
    "mirror_patterns",
]

_CELL_INFLATION = 1e-4  # relative enlargement of the jax-md candidate distance (see module doc)
_MIN_CELLS_NON_PERIODIC = 3.5  # non-periodic jax-md box sides are at least this many cells


@dataclass(frozen=True)
class NeighbourSpec:
    """Static neighbour-list configuration (hashable; a valid static ``jit`` argument).

    Attributes:
        domain: the :class:`~nauticle_jax.domain.Domain`.
        radius: largest interaction radius (length units); pairs with ``dist < radius`` matter.
        skin: extra candidate distance (length units, ``>= 0``). Candidates are kept up to
            ``radius + skin``; the list is rebuilt when an alive particle moved more than
            ``skin / 2`` since the last build. Ghosts exist for particles closer than
            ``radius + skin`` to a symmetric wall.
        capacity_multiplier: head-room factor (``>= 1``) applied to the measured need when
            :func:`allocate` sizes the neighbour columns ``K``, the cell-list capacity and the
            ghost slots ``G``.

    Periodic axes must be at least ``2 * (radius + skin)`` long (so that no pair is within range
    through two periodic images).
    """

    domain: Domain
    radius: float
    skin: float
    capacity_multiplier: float = 1.25

    def __post_init__(self):
        if not isinstance(self.domain, Domain):
            raise TypeError(f"domain must be a Domain; got {type(self.domain).__name__}")
        radius, skin, mult = float(self.radius), float(self.skin), float(self.capacity_multiplier)
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive finite number; got {self.radius!r}")
        if not (math.isfinite(skin) and skin >= 0):
            raise ValueError(f"skin must be a non-negative finite number; got {self.skin!r}")
        if not (math.isfinite(mult) and mult >= 1):
            raise ValueError(f"capacity_multiplier must be >= 1; got {self.capacity_multiplier!r}")
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "skin", skin)
        object.__setattr__(self, "capacity_multiplier", mult)
        reach = radius + skin
        for a, (kind, length) in enumerate(zip(self.domain.boundary, self.domain.length)):
            if kind == "periodic" and length < 2 * reach:
                raise ValueError(
                    f"periodic axis {a} has length {length}, shorter than 2*(radius+skin) = "
                    f"{2 * reach}; a pair could interact through two periodic images"
                )

    @property
    def reach(self) -> float:
        """Candidate distance ``radius + skin`` (length units); also the ghost band width."""
        return self.radius + self.skin


jax.tree_util.register_static(NeighbourSpec)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[
        "idx",
        "ghost_src",
        "ghost_sign",
        "ghost_offset",
        "reference",
        "alive",
        "ghost_count",
        "did_overflow",
    ],
    meta_fields=["cell_capacity"],
)
@dataclass(frozen=True)
class NeighbourList:
    """A fixed-capacity neighbour list (a JAX pytree).

    Attributes:
        idx: ``(N, K)`` int32 indices into the extended set (``0..N-1`` real particles,
            ``N..N+G-1`` ghost slots); the sentinel ``N+G`` means "no neighbour". After a
            build the valid entries of a row come first (jax-md's compaction); a list patched
            by :func:`update_placed` may have sentinel holes before valid entries. Rows of
            dead particles are all sentinel. Entries are the candidates within
            ``radius + skin`` of the reference positions.
        ghost_src: ``(G,)`` int32, the real particle mirrored by each ghost slot; unused slots
            hold the sentinel ``N+G``.
        ghost_sign: ``(G, d)`` ±1 per axis (positions' dtype): -1 on mirrored axes. Unused
            slots hold +1.
        ghost_offset: ``(G, d)`` (positions' dtype, length units): ghost position is
            ``ghost_sign * x[ghost_src] + ghost_offset``, i.e. ``2*lower`` or ``2*upper`` on
            mirrored axes and 0 elsewhere. Unused slots hold 0.
        reference: ``(N, d)`` positions at the last build (for the skin test); a particle
            re-inserted by :func:`update_placed` has its position then.
        alive: ``(N,)`` bool, the alive mask at the last build or patch.
        ghost_count: ``()`` int32, ghost slots needed at the last build (``> G`` means overflow).
        did_overflow: ``()`` bool, sticky: some build since :func:`allocate` needed more
            neighbour columns, cell-list room or ghost slots than allocated. The list is then
            incomplete; re-allocate and redo the frame.
        cell_capacity: static int, jax-md cell-list capacity, or ``None`` when jax-md uses
            all-pairs candidates (box shorter than 3 cells on some axis).
    """

    idx: jax.Array
    ghost_src: jax.Array
    ghost_sign: jax.Array
    ghost_offset: jax.Array
    reference: jax.Array
    alive: jax.Array
    ghost_count: jax.Array
    did_overflow: jax.Array
    cell_capacity: int | None = None

    @property
    def n_particles(self) -> int:
        """N, the number of real particle slots."""
        return self.idx.shape[0]

    @property
    def capacity(self) -> int:
        """K, the number of neighbour columns per particle."""
        return self.idx.shape[1]

    @property
    def ghost_capacity(self) -> int:
        """G, the number of ghost slots."""
        return self.ghost_src.shape[0]

    @property
    def sentinel(self) -> int:
        """The "no neighbour" index ``N + G``."""
        return self.idx.shape[0] + self.ghost_src.shape[0]


# ---------------------------------------------------------------------------------- static layout
def mirror_patterns(domain: Domain) -> tuple[tuple[int, ...], ...]:
    """All mirror patterns of a domain, in ghost-slot order.

    Returns:
        Tuple of per-axis codes (0 = not mirrored, -1 = mirrored about ``lower``, +1 = mirrored
        about ``upper``) for every non-empty choice of symmetric axes and walls: 2 per symmetric
        axis alone, plus the corner combinations (8 + 12 + 6 = 26 with three symmetric axes).
        Empty for a domain without symmetric axes.
    """
    choices = [(0, -1, 1) if kind == "symmetric" else (0,) for kind in domain.boundary]
    return tuple(c for c in itertools.product(*choices) if any(c))


class _Layout(NamedTuple):
    dim: int  # physical dimension d
    dim_int: int  # dimension of the point set handed to jax-md (>= 2)
    box: tuple[float, ...]  # jax-md box side lengths (dim_int)
    shift: tuple[float, ...]  # physical coordinate of the jax-md frame origin (d)
    periodic: tuple[bool, ...]  # per internal axis
    cells: tuple[int, ...]  # cells per side as jax-md computes them (dim_int)
    cutoff: float  # candidate distance handed to jax-md
    patterns: tuple[tuple[int, ...], ...]
    signs: np.ndarray  # (P+1, d) float: ±1 per pattern, last row = unused slot (+1)
    offsets: np.ndarray  # (P+1, d) float: 2*wall per pattern, last row = unused slot (0)
    use_cells: bool  # jax-md builds a cell list (every box side > 3 cells) or uses all pairs


@functools.cache
def _layout(spec: NeighbourSpec) -> _Layout:
    dom = spec.domain
    d = dom.dim
    cutoff = spec.reach * (1.0 + _CELL_INFLATION)
    box, shift, periodic = [], [], []
    for lo, length, kind in zip(dom.lower, dom.length, dom.boundary):
        if kind == "periodic":
            box.append(length)
            shift.append(lo)
            periodic.append(True)
        else:
            side = max(length + 2.0 * cutoff, _MIN_CELLS_NON_PERIODIC * cutoff)
            box.append(side)
            shift.append(lo - 0.5 * (side - length))
            periodic.append(False)
    if d == 1:  # jax-md's cell list is 2-D/3-D only: pad with a flat second axis
        box.append(_MIN_CELLS_NON_PERIODIC * cutoff)
        periodic.append(False)
    patterns = mirror_patterns(dom)
    signs = np.ones((len(patterns) + 1, d))
    offsets = np.zeros((len(patterns) + 1, d))
    for p, code in enumerate(patterns):
        for a, c in enumerate(code):
            if c:
                signs[p, a] = -1.0
                offsets[p, a] = 2.0 * (dom.lower[a] if c < 0 else dom.upper[a])
    return _Layout(
        dim=d,
        dim_int=len(box),
        box=tuple(box),
        shift=tuple(shift),
        periodic=tuple(periodic),
        cells=_jaxmd.cells_per_side(box, cutoff),
        cutoff=cutoff,
        patterns=patterns,
        signs=signs,
        offsets=offsets,
        use_cells=_jaxmd.uses_cell_list(box, cutoff),
    )


def _filler(spec: NeighbourSpec, dtype) -> jax.Array:
    """A finite position far outside the box (``upper + 2*(radius+skin)``) for unused rows."""
    return jnp.asarray([hi + 2.0 * spec.reach for hi in spec.domain.upper], dtype)


def _alive_mask(alive, n: int) -> jax.Array:
    if alive is None:
        return jnp.ones((n,), bool)
    alive = jnp.asarray(alive, bool)
    if alive.shape != (n,):
        raise ValueError(f"alive must have shape ({n},); got {alive.shape}")
    return alive


def _check_positions(spec: NeighbourSpec, r) -> jax.Array:
    r = jnp.asarray(r)
    if r.ndim != 2 or r.shape[1] != spec.domain.dim:
        raise ValueError(f"positions must have shape (N, {spec.domain.dim}); got {r.shape}")
    if not jnp.issubdtype(r.dtype, jnp.floating):
        raise TypeError(f"positions must be floating point; got {r.dtype}")
    return r


# ---------------------------------------------------------------------------------- ghosts
def _near_wall_masks(spec: NeighbourSpec, r, alive) -> jax.Array:
    """``(P, N)`` bool: particle needs a ghost for mirror pattern p (closer than reach to the
    pattern's wall on each of its mirrored axes)."""
    lay = _layout(spec)
    dom = spec.domain
    reach = jnp.asarray(spec.reach, r.dtype)
    near_lo = (r - jnp.asarray(dom.lower, r.dtype)) < reach  # (N, d)
    near_hi = (jnp.asarray(dom.upper, r.dtype) - r) < reach
    code = np.asarray(lay.patterns)[:, None, :]  # (P, 1, d)
    near = jnp.where(code < 0, near_lo[None], jnp.where(code > 0, near_hi[None], True))
    return jnp.all(near, axis=-1) & alive[None, :]


def _build_ghosts(spec: NeighbourSpec, r, alive, n_slots: int):
    """Assign ghost slots. Returns ``(ghost_src, ghost_sign, ghost_offset, count)``."""
    lay = _layout(spec)
    n, d = r.shape
    sentinel = n + n_slots
    if not lay.patterns:
        return (
            jnp.full((n_slots,), sentinel, jnp.int32),
            jnp.ones((n_slots, d), r.dtype),
            jnp.zeros((n_slots, d), r.dtype),
            jnp.zeros((), jnp.int32),
        )
    n_pat = len(lay.patterns)
    flat = _near_wall_masks(spec, r, alive).reshape(-1)  # (P*N,), pattern-major
    csum = jnp.cumsum(flat.astype(jnp.int32))
    count = csum[-1]
    slot = jnp.where(flat, csum - 1, n_slots)  # >= n_slots is dropped
    src = jnp.tile(jnp.arange(n, dtype=jnp.int32), n_pat)
    pat = jnp.repeat(jnp.arange(n_pat, dtype=jnp.int32), n)
    ghost_src = jnp.full((n_slots,), sentinel, jnp.int32).at[slot].set(src, mode="drop")
    ghost_pat = jnp.full((n_slots,), n_pat, jnp.int32).at[slot].set(pat, mode="drop")
    ghost_sign = jnp.asarray(lay.signs, r.dtype)[ghost_pat]
    ghost_offset = jnp.asarray(lay.offsets, r.dtype)[ghost_pat]
    return ghost_src, ghost_sign, ghost_offset, count


# ---------------------------------------------------------------------------------- jax-md glue
def _to_frame(lay: _Layout, x):
    """Physical positions ``(M, d)`` -> jax-md frame ``(M, dim_int)``: shifted so that the jax-md
    box starts at 0, padded to 2-D in 1-D, wrapped into the box on periodic axes."""
    m, d = x.shape
    x = x - jnp.asarray(lay.shift, x.dtype)
    if lay.dim_int > d:
        x = jnp.concatenate([x, jnp.zeros((m, lay.dim_int - d), x.dtype)], axis=1)
    per = np.asarray(lay.periodic)
    if per.any():
        box = jnp.asarray(lay.box, x.dtype)
        x = jnp.where(per, x - box * jnp.floor(x / box), x)
    return x


@functools.partial(jax.jit, static_argnums=0)
def _measure(spec: NeighbourSpec, r, alive):
    """Ghost count, dead count and the cell filling of alive real particles plus all ghosts.

    Parked points (dead particles, unused ghost slots) are left out of the filling: their
    distribution over cells follows from their number alone and is added on the host.
    """
    lay = _layout(spec)
    n, d = r.shape
    n_dead = jnp.sum(~alive, dtype=jnp.int32)
    if lay.patterns:
        masks = _near_wall_masks(spec, r, alive)  # (P, N)
        count = jnp.sum(masks, dtype=jnp.int32)
    else:
        masks = jnp.zeros((0, n), bool)
        count = jnp.zeros((), jnp.int32)
    if not lay.use_cells:
        return count, n_dead, jnp.zeros((1,), jnp.int32)
    n_pat = len(lay.patterns)
    sign = jnp.asarray(lay.signs[:n_pat], r.dtype)[:, None, :]
    offset = jnp.asarray(lay.offsets[:n_pat], r.dtype)[:, None, :]
    ghosts = (sign * r[None] + offset).reshape(-1, d)  # same arithmetic as _ghost_positions
    x = _to_frame(lay, jnp.concatenate([r, ghosts]))
    weight = jnp.concatenate([alive, masks.reshape(-1)]).astype(jnp.int32)
    cell = _jaxmd.cell_hash(x, lay.box, lay.cutoff)
    filling = jax.ops.segment_sum(weight, cell, int(np.prod(lay.cells)))
    return count, n_dead, filling


def _ghost_positions(spec: NeighbourSpec, r, ghost_src, ghost_sign, ghost_offset):
    n = r.shape[0]
    src = jnp.take(r, ghost_src, axis=0, mode="fill", fill_value=0)
    pos = ghost_sign * src + ghost_offset
    return jnp.where((ghost_src < n)[:, None], pos, _filler(spec, r.dtype))


def _jaxmd_points(spec: NeighbourSpec, r, alive, ghost_src, ghost_sign, ghost_offset):
    """Point set for jax-md in its frame, plus the parked/column mask and the emptied-row mask."""
    lay = _layout(spec)
    n, d = r.shape
    g = ghost_src.shape[0]
    r = lax.stop_gradient(r)
    ghosts = _ghost_positions(spec, r, ghost_src, ghost_sign, ghost_offset)
    x = _to_frame(lay, jnp.concatenate([r, ghosts]))
    box = jnp.asarray(lay.box, r.dtype)
    parked = jnp.concatenate([~alive, ghost_src >= n])  # never a neighbour
    # spread parked points over the cell centres (rank q -> flat cell q mod n_cells, the flat
    # index ordered as jax-md's hash: axis 0 fastest)
    rank = jnp.cumsum(parked.astype(jnp.int32)) - 1
    flat_cell = jnp.mod(jnp.maximum(rank, 0), int(np.prod(lay.cells)))
    parts = []
    for cells_a in lay.cells:
        parts.append(jnp.mod(flat_cell, cells_a))
        flat_cell = flat_cell // cells_a
    coords = jnp.stack(parts, axis=1).astype(r.dtype)
    park = (coords + 0.5) * (box / jnp.asarray(lay.cells, r.dtype))
    x = jnp.where(parked[:, None], park, x)
    empty_rows = jnp.concatenate([~alive, jnp.ones((g,), bool)])  # only real alive rows are kept
    return x, parked, empty_rows


def _frame_displacement(lay: _Layout):
    """Displacement in the jax-md frame: minimum image on periodic axes, plain elsewhere."""
    per = np.asarray(lay.periodic)
    box = np.asarray(lay.box)

    def displacement(ra, rb, **unused_kwargs):
        dr = ra - rb
        if not per.any():
            return dr
        length = jnp.asarray(box, dr.dtype)
        return jnp.where(per, dr - length * jnp.round(dr / length), dr)

    return displacement


def _mask_function(parked, empty_rows):
    """jax-md custom mask: drop parked columns and empty the rows of dead particles and ghosts."""

    def mask(idx):
        n_ext = idx.shape[0]
        bad_col = jnp.concatenate([parked, jnp.ones((1,), bool)])[idx]
        bad = bad_col | empty_rows[:, None]
        # int32 also where jax-md's all-pairs candidates are int64 (x64 mode)
        return jnp.where(bad, n_ext, idx).astype(jnp.int32)

    return mask


# ---------------------------------------------------------------------------------- public API
def allocate(spec: NeighbourSpec, r, alive=None) -> NeighbourList:
    """Build a neighbour list and size its buffers from the data (host side, not jittable).

    Args:
        spec: static configuration.
        r: ``(N, d)`` positions (length units), float32 or float64; should be inside the box
            (apply :meth:`Domain.wrap` first).
        alive: ``(N,)`` bool or ``None`` (all alive).

    Returns:
        A :class:`NeighbourList` whose buffers are ``capacity_multiplier`` times the measured
        need, rounded as jax-md rounds: ghost slots ``G = ceil(mult * ghosts)``, cell-list
        capacity ``int(mult * max cell occupancy)`` and columns ``K = int(mult * max row
        occupancy)`` (capped at the number of candidates). ``did_overflow`` is False.

    Two jitted passes (each compiled once per spec and shapes) measure the ghosts and the cell
    occupancy, then build the list (:func:`nauticle_jax._jaxmd.dense_neighbours`) at a column
    capacity that cannot overflow and measure the row occupancy; ``idx`` is then cut to ``K``
    columns (valid entries come first in a row). That temporary build holds
    ``N x 3^D x cell capacity`` indices (``D`` = 2 or 3).
    """
    r = lax.stop_gradient(_check_positions(spec, r))
    n = r.shape[0]
    alive = _alive_mask(alive, n)
    lay = _layout(spec)
    mult = spec.capacity_multiplier
    raw_count, n_dead, filling = (np.asarray(v) for v in _measure(spec, r, alive))
    count = int(raw_count)
    n_slots = int(math.ceil(count * mult))
    n_ext = n + n_slots
    if lay.use_cells:
        # parked points (dead + unused slots) go to flat cells 0, 1, 2, ... cyclically
        n_parked = int(n_dead) + n_slots - count
        filling = filling + n_parked // filling.size
        filling[: n_parked % filling.size] += 1
        cell_capacity = int(int(filling.max()) * mult)
    else:
        cell_capacity = None
    for _attempt in range(3):
        n_candidates = n_ext if cell_capacity is None else 3**lay.dim_int * cell_capacity
        k_max = max(0, min(n_candidates, n_ext - 1))
        full, occupancy = _build_full(spec, r, alive, n_slots, cell_capacity, k_max)
        if not bool(full.did_overflow):
            break
        if cell_capacity is None:  # all-pairs with K = N_ext - 1 cannot overflow
            raise RuntimeError("neighbour list overflowed while allocating; please report")
        # only a point exactly on a cell boundary, hashed differently by the two passes, can
        # get here: add room and build again
        cell_capacity += max(1, cell_capacity // 8)
    else:
        raise RuntimeError("neighbour list overflowed while allocating; please report")
    k = min(int(int(occupancy) * mult), k_max)
    return dataclasses.replace(full, idx=full.idx[:, :k])


def uses_cells(spec: NeighbourSpec) -> bool:
    """Whether the list is built on jax-md's cell list (else all-pairs candidates)."""
    return _layout(spec).use_cells


def empty_list(
    r, alive, capacity: int, ghost_capacity: int, cell_capacity, overflowed: bool = False
) -> NeighbourList:
    """A list of the given sizes that holds no neighbours (host side, built in NumPy: no
    XLA program): ``r`` ``(N, d)``, ``alive`` ``(N,)`` bool or None, ``capacity`` columns
    ``K``, ``ghost_capacity`` slots ``G``, the cell-list capacity (None for all-pairs
    candidates) and the ``did_overflow`` flag."""
    r = np.asarray(r)
    n, d = r.shape
    alive = np.ones((n,), bool) if alive is None else np.asarray(alive, bool)
    sentinel = n + ghost_capacity
    return NeighbourList(
        idx=jnp.asarray(np.full((n, capacity), sentinel, np.int32)),
        ghost_src=jnp.asarray(np.full((ghost_capacity,), sentinel, np.int32)),
        ghost_sign=jnp.asarray(np.ones((ghost_capacity, d), r.dtype)),
        ghost_offset=jnp.asarray(np.zeros((ghost_capacity, d), r.dtype)),
        reference=jnp.asarray(r),
        alive=jnp.asarray(alive),
        ghost_count=jnp.asarray(np.int32(0)),
        did_overflow=jnp.asarray(np.bool_(overflowed)),
        cell_capacity=cell_capacity,
    )


def _empty(r, alive, capacity: int, ghost_capacity: int, cell_capacity) -> NeighbourList:
    """A list of the given sizes holding no neighbours (to be filled by ``_rebuild``)."""
    n, d = r.shape
    sentinel = n + ghost_capacity
    return NeighbourList(
        idx=jnp.full((n, capacity), sentinel, jnp.int32),
        ghost_src=jnp.full((ghost_capacity,), sentinel, jnp.int32),
        ghost_sign=jnp.ones((ghost_capacity, d), r.dtype),
        ghost_offset=jnp.zeros((ghost_capacity, d), r.dtype),
        reference=r,
        alive=alive,
        ghost_count=jnp.zeros((), jnp.int32),
        did_overflow=jnp.zeros((), bool),
        cell_capacity=cell_capacity,
    )


@functools.partial(jax.jit, static_argnums=(0, 3, 4, 5))
def _build_full(spec: NeighbourSpec, r, alive, n_slots: int, cell_capacity, k_max: int):
    """Build at a column capacity that cannot overflow; return the list and the row occupancy."""
    nl = _rebuild(spec, _empty(r, alive, k_max, n_slots, cell_capacity), r, alive)
    occupancy = jnp.max(jnp.sum(nl.idx < nl.sentinel, axis=1), initial=0)
    return nl, occupancy


def _rebuild(spec: NeighbourSpec, nl: NeighbourList, r, alive) -> NeighbourList:
    """Rebuild ghosts and neighbours at fixed capacity (jittable).

    ``alive=None`` means every particle is alive (known when tracing): with no ghost slots
    either, nothing is parked and the candidates need no mask.
    """
    lay = _layout(spec)
    n, k = nl.idx.shape
    g = nl.ghost_src.shape[0]
    unmasked = alive is None and g == 0
    alive = _alive_mask(alive, n)
    ghost_src, ghost_sign, ghost_offset, count = _build_ghosts(spec, r, alive, g)
    points, parked, empty_rows = _jaxmd_points(spec, r, alive, ghost_src, ghost_sign, ghost_offset)
    # always a full rebuild: the skin test is ours (it must also rebuild the ghosts)
    idx, jaxmd_overflow = _jaxmd.dense_neighbours(
        points,
        displacement=_frame_displacement(lay),
        box=lay.box,
        cutoff=lay.cutoff,
        capacity_multiplier=spec.capacity_multiplier,
        mask_function=None if unmasked else _mask_function(parked, empty_rows),
        cell_capacity=nl.cell_capacity,
        max_occupancy=k,
    )
    overflow = nl.did_overflow | (count > g) | jaxmd_overflow
    return NeighbourList(
        idx=jnp.asarray(idx[:n], jnp.int32),
        ghost_src=ghost_src,
        ghost_sign=ghost_sign,
        ghost_offset=ghost_offset,
        reference=r,
        alive=alive,
        ghost_count=jnp.asarray(count, jnp.int32),
        did_overflow=overflow,
        cell_capacity=nl.cell_capacity,
    )


def update(spec: NeighbourSpec, nl: NeighbourList, r, alive=None) -> NeighbourList:
    """Refresh the list for new positions at fixed capacity (jittable, ``lax.scan``-safe).

    Rebuilds (neighbours and ghosts, inside ``lax.cond``) only when some alive particle moved
    more than ``skin/2`` from its reference position (minimum image on periodic axes, so a
    periodic wrap is not a move) or when the alive mask differs from the last build; otherwise
    returns ``nl`` unchanged. A rebuild that needs more columns, cell room or ghost slots than
    allocated sets the sticky ``did_overflow`` (no host sync here).

    Args:
        spec: the same static configuration as at allocation.
        nl: the current list.
        r: ``(N, d)`` positions (cast to the list's dtype); apply :meth:`Domain.wrap` first.
        alive: ``(N,)`` bool or ``None`` (all alive).

    Returns:
        The (possibly rebuilt) :class:`NeighbourList`, same shapes and static fields.
    """
    r = lax.stop_gradient(jnp.asarray(r, nl.reference.dtype))
    given = alive
    alive = _alive_mask(alive, nl.idx.shape[0])
    moved = _moved(spec, nl, r, alive)
    changed = jnp.any(alive != nl.alive)
    return lax.cond(moved | changed, lambda: _rebuild(spec, nl, r, given), lambda: nl)


def update_for_moves(spec: NeighbourSpec, nl: NeighbourList, r, alive=None) -> NeighbourList:
    """:func:`update` that ignores particles coming and going since the last build.

    Rebuilds (as :func:`update`) only when a particle alive both at the last build and now
    moved more than ``skin/2``. Otherwise the list is returned as it is: it then holds every
    pair of particles alive at both times within ``radius``, while the rows of particles
    born since are empty and particles dead since still appear as columns (mask them with
    the current alive mask). For a block that must not pay a rebuild for the particles the
    step's earlier blocks placed (the merger after a splitter).
    """
    r = lax.stop_gradient(jnp.asarray(r, nl.reference.dtype))
    given = alive
    alive = _alive_mask(alive, nl.idx.shape[0])
    moved = _moved(spec, nl, r, alive & nl.alive)
    return lax.cond(moved, lambda: _rebuild(spec, nl, r, given), lambda: nl)


def placement_room(n: int) -> int:
    """How many particles (of ``n`` slots) :func:`update_placed` re-inserts without a full
    rebuild: ``max(32, ceil(n / 32))``, at most ``n``. The re-insertion's candidate search
    costs about ``room / n`` of a rebuild's."""
    return min(n, max(32, -(-n // 32)))


def update_placed(
    spec: NeighbourSpec, nl: NeighbourList, r, alive, placed, room: int
) -> NeighbourList:
    """:func:`update` after blocks that placed particles: re-insert them instead of a rebuild.

    The *changed* particles are those born or removed since the last build and those alive
    whose position a block set (``placed``: a daughter, a merged particle). When no other
    particle moved more than ``skin/2``, at most ``room`` (static) particles changed and none
    of them is (or was at the build) within ``radius + skin`` of a symmetric wall, the list
    is patched: the changed particles are taken out of every row, the rows of those alive
    are found on the cell list (their reference is their position now, everyone else's is
    kept) and each is appended to the rows of its neighbours. The result holds the same
    pairs as a rebuild at the new references (:func:`rebuild` of its ``reference`` and
    ``alive``), in another order: rows may have holes (sentinel entries before valid ones),
    appended entries come last. Otherwise (or when a row would exceed the ``K`` columns,
    or on an all-pairs list) it is rebuilt as :func:`update` does.

    Args:
        spec, nl: as :func:`update`.
        r: ``(N, d)`` positions now.
        alive: ``(N,)`` bool (a scene whose particles come and go carries a mask).
        placed: ``(N,)`` bool, particles a block placed since the build (may include
            unchanged ones: they are re-inserted at no harm).
        room: static, at most this many changed particles are re-inserted
            (:func:`placement_room`).

    Returns:
        The (patched or rebuilt) :class:`NeighbourList`, same shapes and static fields.
    """
    r = lax.stop_gradient(jnp.asarray(r, nl.reference.dtype))
    n = nl.idx.shape[0]
    given = alive
    alive = _alive_mask(alive, n)
    placed = jnp.asarray(placed, bool)
    lay = _layout(spec)
    if not lay.use_cells or room <= 0:
        return update(spec, nl, r, given)
    changed = (alive != nl.alive) | (placed & alive)
    moved = _moved(spec, nl, r, alive & nl.alive & ~changed)
    n_changed = jnp.sum(changed, dtype=jnp.int32)
    full = moved | (n_changed > room)
    if lay.patterns:  # a changed particle with a mirror image: its ghosts would change
        near_now = jnp.any(_near_wall_masks(spec, r, changed & alive))
        near_then = jnp.any(_near_wall_masks(spec, nl.reference, changed & nl.alive))
        full = full | near_now | near_then

    def patched():
        return lax.cond(
            n_changed > 0,
            lambda: _reinsert(spec, nl, r, alive, changed, room),
            lambda: (nl, jnp.ones((), bool)),
        )

    # one rebuild in the program (each copy costs compile time)
    new, fits = lax.cond(full, lambda: (nl, jnp.zeros((), bool)), patched)
    return lax.cond(fits, lambda: new, lambda: _rebuild(spec, nl, r, given))


def _reinsert(spec: NeighbourSpec, nl: NeighbourList, r, alive, changed, room: int):
    """The patch of :func:`update_placed`: ``(list, fits)``, ``fits`` False when a row or the
    cell list had too little room (then the list must be rebuilt)."""
    lay = _layout(spec)
    n, k = nl.idx.shape
    g = nl.ghost_src.shape[0]
    sentinel = n + g
    reference = jnp.where(changed[:, None], r, nl.reference)
    sel = jnp.nonzero(changed, size=room, fill_value=n)[0].astype(jnp.int32)  # (room,)
    # take the changed particles out of every row
    gone = jnp.concatenate([changed, jnp.zeros((g + 1,), bool)])
    idx = jnp.where(gone[nl.idx], sentinel, nl.idx)
    # their new rows (the alive ones), on the new references and the kept ghosts
    points, parked, _ = _jaxmd_points(
        spec, reference, alive, nl.ghost_src, nl.ghost_sign, nl.ghost_offset
    )
    row_alive = jnp.take(alive, sel, mode="fill", fill_value=False)  # (room,)
    bad_col = jnp.concatenate([parked, jnp.ones((1,), bool)])

    def mask(cand):
        bad = bad_col[cand] | ~row_alive[:, None]
        return jnp.where(bad, sentinel, cand).astype(jnp.int32)

    rows, overflow = _jaxmd.dense_neighbours(
        points,
        displacement=_frame_displacement(lay),
        box=lay.box,
        cutoff=lay.cutoff,
        capacity_multiplier=spec.capacity_multiplier,
        mask_function=mask,
        cell_capacity=nl.cell_capacity,
        max_occupancy=k,
        rows=sel,
    )
    # append each to the rows of its unchanged real neighbours, one changed particle at a time
    # (a few dozen per step: cheaper than ranking room * K entries by row)
    column = jnp.arange(1, k + 1, dtype=jnp.int32)
    end = jnp.max(jnp.where(idx < sentinel, column, 0), axis=1, initial=0)  # (N,) first free column
    joins = (rows < n) & ~jnp.take(changed, rows, mode="fill", fill_value=True)

    def append(a, carry):
        idx, end, fits = carry
        js = jnp.where(joins[a], rows[a], n)  # n: dropped
        cols = jnp.take(end, js, mode="fill", fill_value=k)
        fits = fits & jnp.all((js >= n) | (cols < k))
        idx = idx.at[js, cols].set(sel[a], mode="drop")
        end = end.at[js].add(1, mode="drop")
        return idx, end, fits

    n_changed = jnp.sum(changed, dtype=jnp.int32)
    idx, _, fits = lax.fori_loop(0, n_changed, append, (idx, end, ~overflow))
    idx = idx.at[sel].set(rows, mode="drop")
    return (
        dataclasses.replace(nl, idx=idx, reference=reference, alive=alive),
        fits,
    )


def _moved(spec: NeighbourSpec, nl: NeighbourList, r, alive) -> jax.Array:
    """Whether a particle of ``alive`` moved more than ``skin/2`` since the list's build."""
    if r.shape != nl.reference.shape:
        raise ValueError(f"positions must have shape {nl.reference.shape}; got {r.shape}")
    dr = spec.domain.displacement(r, nl.reference)
    threshold = jnp.asarray((0.5 * spec.skin) ** 2, r.dtype)
    return jnp.any(alive & (jnp.sum(dr * dr, axis=1) > threshold))


def extended_positions(spec: NeighbourSpec, nl: NeighbourList, r) -> jax.Array:
    """Positions of the extended set for the current real positions.

    Args:
        spec: static configuration.
        nl: the neighbour list (its ghost slots).
        r: ``(N, d)`` current positions.

    Returns:
        ``(N + G + 1, d)`` in ``r``'s dtype: rows ``0..N-1`` are ``r``; row ``N+g`` is the mirror
        image ``ghost_sign[g] * r[ghost_src[g]] + ghost_offset[g]`` (``2*upper - x`` or
        ``2*lower - x`` on mirrored axes); unused ghost slots and the last (sentinel) row hold a
        finite filler far outside the box (``upper + 2*(radius+skin)``), never referenced by
        ``idx``. Differentiable in ``r``.
    """
    r = jnp.asarray(r)
    ghosts = _ghost_positions(spec, r, nl.ghost_src, nl.ghost_sign, nl.ghost_offset)
    return jnp.concatenate([r, ghosts, _filler(spec, r.dtype)[None, :]])


def pair_geometry(spec: NeighbourSpec, nl: NeighbourList, r, rows=None):
    """Pair vectors, distances and the candidate mask for every neighbour slot.

    Args:
        spec: static configuration.
        nl: the neighbour list.
        r: ``(N, d)`` current positions (length units).
        rows: optional ``(R,)`` int32 particle slots: the geometry of these rows only
            (``(R, K, ...)`` instead of ``(N, K, ...)``; an entry ``>= N`` is an empty row).

    Returns:
        ``(r_ji, dist, mask)``:

        * ``r_ji`` ``(N, K, d)``: ``x_j - x_i`` with the minimum image on periodic axes; for a
          ghost ``x_j`` is its true mirrored position.
        * ``dist`` ``(N, K)``: ``|r_ji|`` (safe: zero distance has a finite gradient of 0).
        * ``mask`` ``(N, K)`` bool: the slot holds a candidate (not the sentinel; dead particles
          at the last build never appear). No radius test: candidates reach ``radius + skin``,
          operators test ``dist < h_ij`` themselves.

        Masked-out slots hold ``dist = 2*radius``: nonzero and outside every interaction
        radius, so kernel expressions need no second ``where`` to keep gradients finite. Their
        ``r_ji`` is the (finite) offset of the filler point and means nothing: whatever uses
        it must weigh it by a term that is zero there (a kernel value masked by ``dist``).
        Not overwriting it saves memory traffic: XLA recomputes ``r_ji`` inside every fusion
        that uses it, and the overwrite made each of them read the (N, K) indices (with the
        unmasked SPH sums of operators/sph.py the validated Taylor-Green step takes 0.81x
        its time in float32 and 0.85x in float64, docs/benchmarks/compare_pair_sums.json).
        Differentiable in ``r``.
    """
    r = jnp.asarray(r)
    n = r.shape[0]
    x_ext = extended_positions(spec, nl, r)
    idx, origin = nl.idx, r
    if rows is not None:
        idx = jnp.take(idx, rows, axis=0, mode="fill", fill_value=nl.sentinel)
        origin = jnp.take(r, rows, axis=0, mode="fill", fill_value=0)
    r_ji = spec.domain.displacement(x_ext[idx], origin[:, None, :])
    mask = idx < n + nl.ghost_src.shape[0]
    d2 = jnp.sum(r_ji * r_ji, axis=-1)
    positive = d2 > 0
    dist = jnp.where(positive, jnp.sqrt(jnp.where(positive, d2, 1.0)), 0.0)
    dist = jnp.where(mask, dist, jnp.asarray(2.0 * spec.radius, r.dtype))
    return r_ji, dist, mask


def extended_values(nl: NeighbourList, values, parity: bool = False) -> jax.Array:
    """Values of the extended set: ``(N, *t) -> (N + G + 1, *t)``, mirrored for ghosts.

    Rows ``0..N-1`` are ``values``; ghost rows carry the mirror transforms described in
    :func:`gather`; the last (sentinel) row is zero.
    """
    values = jnp.asarray(values)
    n = nl.idx.shape[0]
    d = nl.ghost_sign.shape[1]
    if values.ndim == 0 or values.shape[0] != n:
        raise ValueError(f"values must have leading dimension N = {n}; got shape {values.shape}")
    tshape = values.shape[1:]
    sign = nl.ghost_sign.astype(values.dtype)  # (G, d)
    src = jnp.take(values, nl.ghost_src, axis=0, mode="fill", fill_value=0)  # (G, *tshape)
    if tshape == ():
        ghost = src
    elif tshape == (d,):
        ghost = src * sign
    elif tshape == (d, d):
        ghost = src * sign[:, :, None] * sign[:, None, :]
    else:
        raise ValueError(
            f"values must have shape (N,), (N, {d}) or (N, {d}, {d}); got {values.shape}"
        )
    if parity:
        par = jnp.prod(sign, axis=1)
        ghost = ghost * par.reshape((-1,) + (1,) * len(tshape))
    return jnp.concatenate([values, ghost, jnp.zeros((1,) + tshape, values.dtype)])


def gather(nl: NeighbourList, values, parity: bool = False) -> jax.Array:
    """Neighbour values with the mirror transforms of ghosts applied.

    Args:
        nl: the neighbour list.
        values: ``(N, *tshape)`` per-particle values with ``tshape`` ``()`` (scalar), ``(d,)``
            (vector) or ``(d, d)`` (matrix); numeric dtype (kept).
        parity: True for fields declared ``symmetric: false``: ghost values are additionally
            multiplied by ``prod(s) = (-1)^(number of mirrored axes)``.

    Returns:
        ``(N, K, *tshape)``: for a real neighbour ``j`` its value; for a ghost of ``j`` with
        per-axis signs ``s`` (-1 on mirrored axes): scalars unchanged, vectors ``s_a v_a``,
        matrices ``s_a s_b M_ab`` (times ``prod(s)`` when ``parity``); zeros at sentinel slots.
        Positions are *not* gathered this way: use :func:`pair_geometry` (``x_j = x_i + r_ji``).
    """
    return extended_values(nl, values, parity)[nl.idx]


def dense_weights(nl: NeighbourList, weights) -> jax.Array:
    """Per-pair weights ``(N, K)`` as a dense matrix ``(N, N + G + 1)`` over the extended set.

    ``dense_weights(nl, w) @ extended_values(nl, x)`` equals ``sum_k w[i, k] x[idx[i, k]]``;
    with many neighbours per particle a matrix product is much faster than the gather.
    """
    n, k = nl.idx.shape
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], (n, k))
    size = n + nl.ghost_src.shape[0] + 1
    return jnp.zeros((n, size), weights.dtype).at[rows, nl.idx].add(weights)


def rebuild(spec: NeighbourSpec, nl: NeighbourList, r, alive=None) -> NeighbourList:
    """Rebuild neighbours and ghosts now, at fixed capacity (jittable; no skin test).

    With the reference positions and alive mask of a list's last build (saved in a
    checkpoint) this gives that list again: a resumed run continues with exactly the list an
    uninterrupted run has (:func:`allocate_sized`).
    """
    r = lax.stop_gradient(jnp.asarray(r, nl.reference.dtype))
    if alive is not None:
        alive = _alive_mask(alive, r.shape[0])
    return _rebuild(spec, nl, r, alive)


def allocate_sized(
    spec: NeighbourSpec, r, alive, capacity: int, ghost_capacity: int, cell_capacity: int | None
) -> NeighbourList:
    """A list with the given buffer sizes (host side), e.g. to resume with a run's capacities.

    ``did_overflow`` is set if the sizes are too small for ``r``; then use :func:`allocate`.
    """
    r = lax.stop_gradient(_check_positions(spec, r))
    alive = _alive_mask(alive, r.shape[0])
    empty = _empty(r, alive, capacity, ghost_capacity, cell_capacity)
    return jax.jit(functools.partial(rebuild, spec))(empty, r, alive)
