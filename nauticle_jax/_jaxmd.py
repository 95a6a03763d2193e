"""The engine's only contact with jax-md: a small private API over ``jax_md.partition``.

Everything :mod:`nauticle_jax.neighbours` needs from jax-md goes through the functions here,
so the rest of the engine depends neither on jax-md's private helpers nor on the field order
of its ``NeighborList``: only its cell list is used (binning, capacity, overflow), the
candidate search and compaction are ours. Supported: jax-md :data:`SUPPORTED` (verified
against 0.2.29, the first release whose cell hash wraps indices into the grid; the
structures are checked at import, see :func:`_check`).

``import jax_md`` imports every jax-md subsystem (rigid bodies, neural networks, energies),
which takes about 7 s on this machine; the engine needs only ``partition`` and ``space``
(about 1 s). If jax-md is not imported yet, its package is created without executing the
``__init__``, the two modules are imported, and the bare package is removed again, so a
later ``import jax_md`` by user code runs the real ``__init__`` and reuses these modules.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import importlib.util
import sys
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

SUPPORTED = ">=0.2.29,<0.3"
"""The jax-md versions this adaptor supports (keep in step with pyproject.toml)."""

_HELPERS = (
    "_cell_dimensions",
    "_compute_hash_constants",
    "_neighboring_cells_arr",
    "cell_list",
    "CellList",
)


def _installed_version() -> str:
    try:
        return importlib.metadata.version("jax-md")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _load():
    if "jax_md" in sys.modules:
        return importlib.import_module("jax_md.partition")
    spec = importlib.util.find_spec("jax_md")
    if spec is None:  # pragma: no cover - jax-md is a core dependency
        raise ImportError(f"jax-md is not installed (pip install 'jax-md{SUPPORTED}')")
    sys.modules["jax_md"] = importlib.util.module_from_spec(spec)
    try:
        return importlib.import_module("jax_md.partition")
    finally:
        del sys.modules["jax_md"]


def _field_names(cls) -> frozenset[str]:
    if not dataclasses.is_dataclass(cls):
        return frozenset()
    return frozenset(f.name for f in dataclasses.fields(cls))


def _check(partition) -> None:
    """Raise ImportError unless ``partition`` offers what this adaptor uses.

    Checks the private helpers exist and ``CellList`` has ``particle_cell_id`` (added in
    0.2.29 together with the wrapped cell hash this module relies on; older releases would
    silently give different lists).
    """
    missing = [f"partition.{name}" for name in _HELPERS if not hasattr(partition, name)]
    if not missing and "particle_cell_id" not in _field_names(partition.CellList):
        missing.append("CellList.particle_cell_id")
    if missing:
        raise ImportError(
            f"nauticle-jax supports jax-md {SUPPORTED}; the installed jax-md "
            f"{_installed_version()} lacks {', '.join(missing)} "
            f"(pip install 'jax-md{SUPPORTED}')"
        )


_partition = _load()
_check(_partition)


# ---------------------------------------------------------------------------------- cell grid
def cells_per_side(box, cell_size: float) -> tuple[int, ...]:
    """Cells per axis of jax-md's grid: ``floor(box / cell_size)`` (at least 1) in float32.

    Args:
        box: ``(D,)`` box side lengths (length units).
        cell_size: minimum cell size (jax-md's ``r_cutoff``).

    Returns:
        ``D`` ints, as jax-md's ``_cell_dimensions`` computes them.
    """
    box32 = np.asarray(box, np.float32)
    return tuple(int(max(1, c)) for c in np.floor(box32 / cell_size))


def uses_cell_list(box, cell_size: float) -> bool:
    """Whether jax-md builds a cell list (``cell_size < box / 3`` on every axis, in float32).

    Otherwise jax-md's neighbour list takes all pairs as candidates.
    """
    box32 = np.asarray(box, np.float32)
    return bool(np.all(np.float32(cell_size) < box32 / np.float32(3.0)))


def cell_hash(x, box, cell_size: float) -> jax.Array:
    """Flat cell index of each point, by the formula of jax-md's ``cell_list``.

    Args:
        x: ``(M, D)`` positions in jax-md's frame (``0 <= x < box``), ``D`` = 2 or 3.
        box: ``(D,)`` box side lengths; every side at least 3 cells (see :func:`uses_cell_list`).
        cell_size: minimum cell size.

    Returns:
        ``(M,)`` int32: ``floor(x / actual cell size)`` wrapped into the grid per axis, flattened
        with axis 0 fastest, in ``0 .. prod(cells_per_side) - 1``.
    """
    box = np.asarray(box, np.float32).reshape(1, -1)
    dim = box.shape[1]
    _, size, per_side, _ = _partition._cell_dimensions(dim, box, cell_size)
    mult = _partition._compute_hash_constants(dim, per_side)
    index = jnp.mod(jnp.array(x / size, dtype=jnp.int32), per_side)
    return jnp.sum(index * mult, axis=1)


# ---------------------------------------------------------------------------------- neighbours
def dense_neighbours(
    points,
    *,
    displacement: Callable,
    box,
    cutoff: float,
    capacity_multiplier: float,
    mask_function: Callable | None,
    cell_capacity: int | None,
    max_occupancy: int,
    rows=None,
) -> tuple[jax.Array, jax.Array]:
    """Build a ``Dense`` jax-md neighbour list at fixed capacity (jittable).

    With a cell list, jax-md's ``cell_list`` bins the points and :func:`_cell_neighbours`
    picks and compacts the candidates (the lists jax-md's ``neighbor_list`` gives, in a
    fraction of its time); without one every point is a candidate, compacted by the same
    :func:`_compact` (the lists of jax-md's all-pairs ``neighbor_list``, whose prune
    scatters int64 indices into an int32 list under x64: a FutureWarning that later JAX
    releases make an error). Nothing is sized from the data here.

    Args:
        points: ``(M, D)`` positions in jax-md's frame (``0 <= x < box`` on periodic axes),
            ``D`` = 2 or 3.
        displacement: jax-md displacement ``(ra (D,), rb (D,), **kwargs) -> (D,)``.
        box: ``(D,)`` box side lengths (length units).
        cutoff: candidate distance; also the minimum cell size.
        capacity_multiplier: jax-md's cell-list head-room factor (used only when it re-sizes).
        mask_function: jax-md custom mask ``(M, C) candidate indices -> (M, C) int32``; the
            sentinel "no neighbour" is ``M``. ``None``: every candidate within the cutoff.
        cell_capacity: cell-list capacity, or ``None`` for all-pairs candidates (only where
            :func:`uses_cell_list` is False).
        max_occupancy: ``K``, neighbour columns per point.
        rows: optional ``(R,)`` int32 (cell list only): every point is binned, but candidates
            and distances are taken for the points ``rows`` alone (an entry ``>= M`` is a
            padding row with the candidates of point ``M - 1``, to be emptied by
            ``mask_function``, which then receives the ``(R, C)`` candidates of these rows).

    Returns:
        ``(idx, overflow)``: ``idx`` ``(M, K)`` (or ``(R, K)``) indices into ``points``
        (sentinel ``M``, valid entries of a row first), ``overflow`` ``()`` bool, True when
        the neighbour columns or the cell list were too small.
    """
    if rows is not None and cell_capacity is None:
        raise ValueError("rows needs a cell list (cell_capacity)")
    if cell_capacity is not None:
        return _cell_neighbours(
            points,
            displacement=displacement,
            box=box,
            cutoff=cutoff,
            capacity_multiplier=capacity_multiplier,
            mask_function=mask_function,
            cell_capacity=cell_capacity,
            max_occupancy=max_occupancy,
            rows=None if rows is None else jnp.asarray(rows, jnp.int32),
        )
    m = points.shape[0]
    cand = jnp.broadcast_to(jnp.arange(m, dtype=jnp.int32)[None, :], (m, m))
    return _compact(points, cand, displacement, cutoff, mask_function, max_occupancy)


def _cell_neighbours(
    points,
    *,
    displacement: Callable,
    box,
    cutoff: float,
    capacity_multiplier: float,
    mask_function: Callable | None,
    cell_capacity: int,
    max_occupancy: int,
    rows=None,
) -> tuple[jax.Array, jax.Array]:
    """:func:`dense_neighbours` on jax-md's cell list, with a cheaper candidate compaction.

    The cell list (binning, capacity, overflow) is jax-md's ``cell_list``; the candidates are
    the members of the ``3^D`` cells around each point's cell, taken exactly as jax-md's
    ``cell_list_candidate_fn`` takes them, and kept when ``|displacement|^2 < cutoff^2``, the
    custom mask and the self mask allow. jax-md then compacts with a scatter over the whole
    ``(M, 3^D * cell capacity)`` candidate matrix (with every rejected entry written to one
    column, which serialises the scatter) and slices to ``K``; here each row's first ``K``
    accepted columns are found directly (:func:`first_true_columns`: packed bits and
    population counts, no ``cumsum`` over the candidates and no scatter; see
    :func:`_compact` for rows that keep most of their candidates), and the result is
    gathered from them. Same lists in the same order, in a fraction of jax-md's time on the
    CPU (docs/benchmarks/neighbour_rebuild.json). ``rows`` (see :func:`dense_neighbours`):
    only those rows.
    """
    m, dim = points.shape
    cl_fn = _partition.cell_list(np.asarray(box, np.float32), cutoff, capacity_multiplier)
    cl = cl_fn.update(points, cell_capacity)
    buf_shape = cl.id_buffer.shape[:dim]
    ids = cl.id_buffer.reshape(-1, cell_capacity)  # flat cell -> member indices (sentinel M)
    shifts = _partition._neighboring_cells_arr(dim)
    per_side = jnp.asarray(buf_shape[::-1], jnp.int32)
    own = cl.particle_cell_id if rows is None else cl.particle_cell_id[jnp.minimum(rows, m - 1)]
    cells = jnp.mod(own[:, None, :] + shifts[None], per_side)
    mult = np.cumprod((1,) + tuple(buf_shape[::-1][:-1])).astype(np.int32)
    flat = jnp.sum(cells * jnp.asarray(mult), axis=2)  # (rows, 3^D)
    cand = ids[flat].reshape(own.shape[0], -1)  # (rows, C)
    idx, overflow = _compact(
        points, cand, displacement, cutoff, mask_function, max_occupancy, rows=rows
    )
    return idx, overflow | cl.did_buffer_overflow


def _compact(points, cand, displacement, cutoff, mask_function, k, rows=None):
    """Keep the candidates ``cand`` ``(R, C)`` (indices into ``points``, sentinel ``M``) that
    are closer than ``cutoff``, not the point itself and allowed by ``mask_function``, and
    compact each row's kept entries, in candidate order, into ``(R, k)`` (sentinel ``M``);
    also whether some row kept more than ``k``. Row ``a`` is point ``a`` (``R = M``) or, with
    ``rows``, point ``rows[a]`` (padding rows ``>= M`` measure from point ``M - 1``).

    Where ``k`` is at most half the candidates (cell lists: 47 of 180 in the Taylor-Green
    scene) the kept columns are searched for (:func:`first_true_columns`, work per output
    entry); where most candidates are kept (all pairs) each kept one is scattered to its
    rank (:func:`running_count`, work per candidate), which is then cheaper: 40 against 89
    ms for 2,000 all-pairs points with 1,200 columns on the CPU (51 ms with ``jnp.cumsum``
    for the ranks)."""
    m = points.shape[0]
    extended = jnp.concatenate([points, points[:1]])  # the sentinel row is never kept
    if rows is None:
        origin, own = points, jnp.arange(m, dtype=jnp.int32)[:, None]
    else:
        origin, own = points[jnp.minimum(rows, m - 1)], rows[:, None]
    n_rows = cand.shape[0]
    dr = jax.vmap(jax.vmap(displacement, (None, 0)))(origin, extended[cand])
    d2 = jnp.sum(dr * dr, axis=-1)
    cand = jnp.where((d2 < cutoff * cutoff) & (cand != own), cand, m)
    if mask_function is not None:
        cand = mask_function(cand)  # sentinel M where rejected
    keep = cand < m
    if 2 * k <= cand.shape[1]:  # sparse rows (cell lists): find the kept columns
        columns, kept = first_true_columns(keep, k)  # (R, k), sentinel C
        padded = jnp.pad(cand, ((0, 0), (0, 1)), constant_values=m)
        idx = jnp.take_along_axis(padded, columns, axis=1)
    else:  # most candidates kept (all pairs): scatter each kept one to its rank
        rank, kept = running_count(keep)  # 1-based column of each kept entry
        local = jnp.arange(n_rows, dtype=jnp.int32)[:, None]
        target = jnp.where(keep & (rank <= k), local * k + rank - 1, n_rows * k)
        idx = jnp.full((n_rows * k,), m, jnp.int32)
        idx = idx.at[target.reshape(-1)].set(cand.reshape(-1), mode="drop").reshape(n_rows, k)
    return idx, jnp.max(kept, initial=0) > k


_WORD = 32  # flags per packed word (uint32)
_PLACE = np.arange(_WORD, dtype=np.uint32)  # each flag's bit in its word (a NumPy constant:
# jnp.arange here would be computed eagerly, one small XLA compilation per operation)


def _pack(flags) -> tuple[jax.Array, jax.Array]:
    """``(R, C)`` bool flags as ``(R, W, 32)`` bits (padded with False) and ``(R, W)`` uint32
    words, ``W = ceil(C / 32)``: bit ``b`` of word ``w`` is column ``32 w + b``."""
    n_rows, n_cols = flags.shape
    n_words = -(-n_cols // _WORD)
    padded = jnp.pad(flags, ((0, 0), (0, n_words * _WORD - n_cols)))
    bits = padded.reshape(n_rows, n_words, _WORD)
    return bits, jnp.sum(bits.astype(jnp.uint32) << _PLACE, axis=2, dtype=jnp.uint32)


def running_count(flags) -> tuple[jax.Array, jax.Array]:
    """Inclusive running count of ``flags`` along each row, and each row's total.

    ``rank[a, c]`` is the number of True entries in ``flags[a, :c + 1]`` (``jnp.cumsum``'s
    result), computed without a scan over the columns: the flags are packed 32 to a
    ``uint32`` word, and an entry's count is the population count of the bits below it in
    its word plus the counts of the words before it (a running sum over ``C / 32`` words).

    Args:
        flags: ``(R, C)`` bool.

    Returns:
        ``(rank, total)``: ``(R, C)`` and ``(R,)`` int32.
    """
    n_rows, n_cols = flags.shape
    bits, words = _pack(flags)
    per_word = lax.population_count(words).astype(jnp.int32)
    before = jnp.cumsum(per_word, axis=1, dtype=jnp.int32) - per_word
    below = (np.uint32(1) << _PLACE) - np.uint32(1)  # the bits below each place
    within = lax.population_count(words[:, :, None] & below).astype(jnp.int32)
    rank = before[:, :, None] + within + bits.astype(jnp.int32)
    total = jnp.sum(per_word, axis=1, dtype=jnp.int32)
    return rank.reshape(n_rows, -1)[:, :n_cols], total


_DIRECT_WORDS = 16  # up to this many words per row, count them directly; else bisect


def _words_through(through, entry):
    """For each ``entry`` ``(1, k)``, how many of a row's words have ``through <= entry``.

    ``through`` ``(R, W)`` is non-decreasing along each row. Up to :data:`_DIRECT_WORDS`
    words every word is compared (``W`` operations per entry, fused); beyond, a binary
    search (``log2 W`` gathers per entry), so that an all-pairs list of thousands of points
    does not cost ``k * W`` per row."""
    n_rows, n_words = through.shape
    if n_words <= _DIRECT_WORDS:
        return jnp.sum(through[:, None, :] <= entry[:, :, None], axis=2, dtype=jnp.int32)
    step = 1 << (n_words.bit_length() - 1)  # <= n_words: the first probe is in range
    found = jnp.where(through[:, step - 1 : step] <= entry, step, 0)  # words known <= entry
    step >>= 1
    while step:
        probe = found + step
        value = jnp.take_along_axis(through, jnp.minimum(probe, n_words) - 1, axis=1)
        found = jnp.where((probe <= n_words) & (value <= entry), probe, found)
        step >>= 1
    return found.astype(jnp.int32)


def first_true_columns(flags, k: int) -> tuple[jax.Array, jax.Array]:
    """The columns of each row's first ``k`` True entries, in order, and each row's count.

    ``columns[a, j]`` is the column of the ``j``-th True entry of row ``a`` (``C`` where the
    row has ``j`` or fewer), found without a scan or a scatter over the ``(R, C)`` flags:
    the flags are packed 32 to a ``uint32`` word, a running sum over each row's ``C / 32``
    word counts gives the word holding entry ``j`` (:func:`_words_through`), and a
    five-step binary search on population counts finds its bit. The work per output entry
    is a few integer operations, against a ``cumsum`` over all ``R * C`` flags (which XLA
    does not fuse with the distances that produce them) and a scatter of every flag, which
    is what the compaction cost before (docs/benchmarks/neighbour_rebuild.json).

    Args:
        flags: ``(R, C)`` bool.
        k: how many columns per row.

    Returns:
        ``(columns, count)``: ``(R, k)`` and ``(R,)`` int32.
    """
    n_rows, n_cols = flags.shape
    words = _pack(flags)[1]
    n_words = words.shape[1]
    per_word = lax.population_count(words).astype(jnp.int32)
    through = jnp.cumsum(per_word, axis=1, dtype=jnp.int32)  # True entries up to each word
    entry = np.arange(k, dtype=np.int32)[None, :]  # (1, k): 0-based rank among the True
    holder = jnp.minimum(_words_through(through, entry), n_words - 1)  # (R, k) its word
    rank = entry - jnp.take_along_axis(through - per_word, holder, axis=1)  # within its word
    word = jnp.take_along_axis(words, holder, axis=1)
    bit: Any = 0  # (R, k) after the first step
    for step in (16, 8, 4, 2, 1):  # the largest bit with at most `rank` True bits below it
        if isinstance(bit, int):  # the first step: a constant mask
            below = np.uint32((1 << (bit + step)) - 1)
        else:
            below = (jnp.uint32(1) << (bit + step).astype(jnp.uint32)) - jnp.uint32(1)
        bit = jnp.where(
            lax.population_count(word & below).astype(jnp.int32) <= rank, bit + step, bit
        )
    count = through[:, -1]
    return jnp.where(entry < count[:, None], holder * _WORD + bit, n_cols), count
