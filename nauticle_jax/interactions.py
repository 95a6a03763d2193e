"""Neighbours inside a step: the engine side of :class:`operators.pairs.PairSource`.

:class:`Interactions` is static (built once per scene from the Plan): the neighbour spec
(domain, radius, skin) and the host-side allocation. :class:`PairContext` lives for one
traced step: it holds the neighbour list and positions, computes the pair geometry once,
kernel terms once per (kernel, radius), and refreshes them after ``r`` is assigned (the
list itself is rebuilt only when a particle moved more than ``skin/2``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import jax
import jax.numpy as jnp
import numpy as np

from operators.kernels import kernel_by_id
from operators.pairs import SELF_DISTANCE, KernelTerms, sum_neighbours
from sfl import Val
from sfl.ast import Node
from sfl.evaluator import evaluate_expression
from sfl.registry import Registry

from . import neighbours as nb
from . import pairmemory
from .analysis import names_in
from .errors import CapacityError, CaseError
from .hostcontext import HostContext
from .state import State

DEFAULT_SKIN_FRACTION = 0.1
# Weighted neighbour sums use a dense (N, N+G+1) matrix (a BLAS product) instead of a gather
# when it has at most DENSE_RATIO times as many entries as the (N, K) list and at most
# DENSE_ENTRIES entries: on this CPU the product was ~5x faster at N = 400, K = 70.
DENSE_RATIO = 16.0
DENSE_ENTRIES = 1 << 22
INCLUSIVE = 1e-6  # "inclusive" radii count neighbours up to R + 1e-6, as the original
GROWTH = 1.5  # buffers grow at least this much after an overflow
MIN_GROWN = 4  # ... from at least this many columns or ghost slots (a list sized for none)


def _as_2d(r, dim):
    return r[:, None] if dim == 1 else r


@dataclass
class PairContext:
    """Per-step neighbourhood (see module docstring); implements ``PairSource``."""

    owner: Interactions
    _nl: nb.NeighbourList | None  # None: from ``_source`` when first needed
    r: jax.Array  # (N, d)
    alive: jax.Array | None
    dim: int
    moved: bool = False
    placed: jax.Array | None = None  # (N,) bool: placed by population blocks since the list
    _geometry: tuple | None = None
    _kernels: dict = field(default_factory=dict)  # key -> (names it depends on, KernelTerms)
    _source: Callable[[], nb.NeighbourList] | None = None

    @property
    def nl(self) -> nb.NeighbourList:
        """The neighbour list (allocated by ``_source`` on first use where none was given)."""
        if self._nl is None:
            if self._source is None:
                raise RuntimeError("this pair context has no neighbour list")
            self._nl = self._source()
        return self._nl

    @nl.setter
    def nl(self, value: nb.NeighbourList) -> None:
        self._nl = value

    # --- PairSource --------------------------------------------------------------------------
    def positions(self) -> jax.Array:
        return self.r

    def _refresh_list(self) -> None:
        """Bring the list up to date after ``r`` was assigned (rebuilt only if needed; after
        population blocks their particles are re-inserted, :func:`~nauticle_jax.neighbours.
        update_placed`)."""
        if self.moved:
            spec, nl = self.owner.spec, self.nl
            if self.placed is not None and self.alive is not None:
                room = nb.placement_room(nl.n_particles)
                self.nl = nb.update_placed(spec, nl, self.r, self.alive, self.placed, room)
            else:
                self.nl = nb.update(spec, nl, self.r, self.alive)
            self.moved = False
            self.placed = None
            self._geometry = None

    def geometry(self):
        self._refresh_list()
        if self._geometry is None:
            r_ji, dist, mask = nb.pair_geometry(self.owner.spec, self.nl, self.r)
            valid = mask & (dist > SELF_DISTANCE)
            self._geometry = (r_ji, dist, valid)
        return self._geometry

    def gather(self, values, parity=False):
        self.geometry()
        return nb.gather(self.nl, values, parity)

    def real_neighbours(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The real (not mirrored) neighbours within the list's radius: slots ``(N, K)``
        int32 (-1 where none), distances ``(N, K)`` and the mask ``(N, K)``; for blocks that
        pair particles with particles (merging)."""
        _, dist, valid = self.geometry()
        idx = self.nl.idx
        real = valid & (idx < self.nl.n_particles) & (dist < self.owner.radius)
        return jnp.where(real, idx, -1), dist, real

    def list_before_arrivals(self) -> nb.NeighbourList:
        """The list as it was before the particles that came since its build
        (:func:`~nauticle_jax.neighbours.update_for_moves`: rebuilt only if particles moved):
        the pairs of particles alive at the build and now are all there; particles placed
        since (this step's daughters) have none and are no one's neighbour. Nothing is
        cached: the step's equations still get a list with every particle."""
        if self.moved:
            return nb.update_for_moves(self.owner.spec, self.nl, self.r, self.alive)
        return self.nl

    def rows_before_arrivals(self, nl: nb.NeighbourList, rows):
        """:meth:`real_neighbours` and ``r_ji`` of the particle slots ``rows`` ``(R,)`` int32
        (entries ``>= N``: empty rows) on ``nl`` (:meth:`list_before_arrivals`), with the
        particles removed since its build masked: ``(slots, dist, real, r_ji)``, ``(R, K)``
        (``r_ji`` ``(R, K, d)``)."""
        r_ji, dist, mask = nb.pair_geometry(self.owner.spec, nl, self.r, rows)
        n = nl.n_particles
        idx = jnp.take(nl.idx, rows, axis=0, mode="fill", fill_value=nl.sentinel)
        real = mask & (dist > SELF_DISTANCE) & (idx < n) & (dist < self.owner.radius)
        if self.alive is not None:  # particles removed since the build
            real = real & jnp.take(self.alive, idx, mode="fill", fill_value=False)
        return jnp.where(real, idx, -1), dist, real, r_ji

    def is_asymmetric(self, name: str) -> bool:
        return name in self.owner.asymmetric

    def kernel_terms(
        self, kernel, h: Val, radius_node: Node, inclusive: bool = False
    ) -> KernelTerms:
        # syntax trees compare by structure (not by source position): equal radius
        # expressions share one entry; the entry depends on the symbols inside the tree
        cache_key = (kernel.id, radius_node, h.per_particle, inclusive)
        hit = self._kernels.get(cache_key)
        if hit is not None:
            return hit[1]
        terms = self._kernel_terms(kernel, h, inclusive)
        self._kernels[cache_key] = (names_in(radius_node), terms)
        return terms

    def _kernel_terms(self, kernel, h: Val, inclusive: bool) -> KernelTerms:
        r_ji, dist, valid = self.geometry()
        dtype = dist.dtype
        extra = INCLUSIVE if inclusive else 0.0
        if h.per_particle:
            h_i = jnp.asarray(h.data, dtype) + extra
            h_ij = 0.5 * (h_i[:, None] + self.gather(h_i))
            w0 = kernel.value(jnp.zeros_like(h_i), h_i)
        else:
            h_ij = jnp.asarray(h.data, dtype) + extra
            w0 = kernel.value(jnp.zeros((), dtype), h_ij)
        inside = valid & (dist < h_ij)
        w = jnp.where(inside, kernel.value(dist, h_ij), 0.0)
        safe = jnp.where(inside, dist, 1.0)
        f = jnp.where(inside, kernel.derivative(dist, h_ij) / safe, 0.0)
        n, k = self.nl.idx.shape
        dense = None
        n_ext = self.nl.sentinel + 1
        if n_ext <= DENSE_RATIO * k and n * n_ext <= DENSE_ENTRIES:
            dense = nb.dense_weights(self.nl, w)
        return KernelTerms(h_ij=h_ij, inside=inside, W=w, F=f, W0=w0, dense=dense)

    def weighted_sum(self, terms: KernelTerms, values, parity: bool = False):
        """sum_j W_ij values_j: ``(N, *t) -> (N, *t)``."""
        if terms.dense is not None:
            ext = nb.extended_values(self.nl, values, parity)
            return jnp.tensordot(terms.dense, ext, axes=1)
        gathered = self.gather(values, parity)
        w = terms.W.reshape(terms.W.shape + (1,) * (gathered.ndim - 2))
        return sum_neighbours(w * gathered)

    def presets(self):
        """The cached geometry and kernel terms (to reuse in every step of a frame)."""
        return self._geometry, dict(self._kernels)

    def snapshot(self):
        """What this context caches, to restore after tracing a loop body (iterate blocks)."""
        return (
            self.nl,
            self.r,
            self.alive,
            self.moved,
            self.placed,
            self._geometry,
            dict(self._kernels),
        )

    def restore(self, snap) -> None:
        """Go back to a :meth:`snapshot` (values traced inside a loop body must not leak)."""
        self.nl, self.r, self.alive, self.moved, self.placed, self._geometry, kernels = snap
        self._kernels = dict(kernels)

    # --- engine hooks -------------------------------------------------------------------------
    def assigned(self, name: str, fields, alive, placing: bool = False) -> None:
        """An equation assigned ``name``: drop what depended on it. ``placing``: a population
        block set ``r`` and ``alive``; the particles whose position or life changed are
        re-inserted into the list instead of rebuilding it (:meth:`_refresh_list`)."""
        if name == "r":
            r = _as_2d(fields["r"], self.dim)
            if placing and alive is not None:
                now = jnp.any(r != self.r, axis=1)
                now = now | (alive != (True if self.alive is None else self.alive))
                self.placed = now if self.placed is None else self.placed | now
            self.r = r
            self.alive = alive
            self.moved = True
            self._geometry = None
            self._kernels.clear()
            return
        self._kernels = {k: v for k, v in self._kernels.items() if name not in v[0]}

    def final_list(self) -> nb.NeighbourList:
        """The neighbour list for the state after the step."""
        self._refresh_list()
        return self.nl


def interaction_radius(
    plan, constant_values: dict, registry: Registry, search_radius: float | None = None
) -> tuple[float, str]:
    """The largest radius argument of the scene's pair operators, and a note for ``plan``.

    Radii that use only constants are evaluated before the run; if any radius varies (a
    field or variable), neighbours are searched within the smallest cell size.
    ``search_radius`` (a merger's partner search, see :mod:`nauticle_jax.merger`) counts
    as one more radius, capped at the smallest cell size.
    """
    host = HostContext(registry, np.float64, constant_values, {}, "a radius")
    known = set(constant_values) | set(registry.constants)
    radii, unknown = [], []
    for need in plan.pair_needs:
        if not need.cell_list:
            continue  # all pairs, bonds and query points have no radius
        if need.radius_names <= known:
            val = evaluate_expression(
                need.radius_expression(), host, where=f"the radius of {need.function}"
            )
            # cast only for the checker: a non-static radius (None) fails in float() as before
            factor = getattr(need.requirement, "radius_factor", 1.0)
            radii.append(factor * float(np.max(cast(np.ndarray, val.static))))
        else:
            unknown.append(need.radius_text)
    cell = min(plan.cell_size)
    if search_radius is not None and not unknown:
        if search_radius >= cell:
            return cell, (
                f"merger search radius {search_radius:g} capped at the cell size {cell:g}"
            )
        if not radii or search_radius > max(radii):
            return search_radius, (
                f"merger search radius {search_radius:g} (cell size {cell:g}; it follows the "
                "merger's search_radius at every frame start)"
            )
    if unknown or not radii:
        return cell, (
            f"radius {', '.join(dict.fromkeys(unknown))} is not known before the run: "
            f"neighbours are searched within the cell size {cell:g}"
        )
    return max(radii), f"largest radius {max(radii):g} (cell size {cell:g})"


class Interactions:
    """Static neighbour configuration of a scene, and the hooks the Program calls.

    Built from the Plan alone (it holds no reference back to the Program): ``radius`` from
    :func:`interaction_radius`, ``skin`` from ``domain.skin`` (default a fraction of the
    radius), ``initial_positions`` ``(N, d)`` for the list of the initial state.
    """

    capacity_multiplier = 1.25  # head-room of freshly allocated buffers over the measured need

    def __init__(
        self,
        plan,
        radius: float,
        radius_note: str,
        skin: float | None,
        initial_positions: np.ndarray,
        dtype,
        initial_alive: np.ndarray | None = None,
    ):
        self.plan = plan
        if plan.domain is None:
            raise CaseError("neighbour operators need a particle_system with a domain")
        self.dim = plan.dim
        self.radius, self.radius_note = radius, radius_note
        cell = min(plan.cell_size)
        if self.radius > cell * (1 + 1e-9) + 1e-6:  # the original's inclusive d < R + 1e-6
            raise CaseError(
                f"the largest interaction radius {self.radius:g} exceeds the smallest cell size "
                f"{cell:g}: cell_size must be at least the largest radius an operator uses",
                hint="increase domain.cell_size (and minimum/maximum, which are in cell units)",
            )
        self.skin = DEFAULT_SKIN_FRACTION * self.radius if skin is None else skin
        try:
            self.spec = nb.NeighbourSpec(
                plan.domain, self.radius, self.skin, self.capacity_multiplier
            )
        except ValueError as err:
            raise CaseError(
                f"{err}", hint="enlarge the periodic domain or reduce the radius (or domain.skin)"
            ) from None
        self.asymmetric = {f.name for f in plan.fields if not f.symmetric}
        self._r0 = np.asarray(initial_positions, dtype=dtype).reshape(len(initial_positions), -1)
        self._alive0 = None if initial_alive is None else np.asarray(initial_alive, bool)
        self._initial: nb.NeighbourList | None = None

    @classmethod
    def for_scene(
        cls,
        plan,
        setup,
        registry: Registry,
        initial_values: dict,
        search_radius: float | None = None,
        start: tuple[np.ndarray, np.ndarray | None] | None = None,
    ) -> Interactions:
        """The neighbour configuration of a planned scene (its radius, skin and positions);
        ``search_radius``: a merger's partner search radius (default: its initial value);
        ``start``: slot positions and alive mask to build the first list for instead of the
        initial ones (a run that changes its search radius: the particles have merged)."""
        from .merger import initial_search_radius
        from .population import slot_layout

        if search_radius is None:
            search_radius = initial_search_radius(plan, setup.constant_values, registry)
        radius, note = interaction_radius(plan, setup.constant_values, registry, search_radius)
        r0, _, alive0 = slot_layout(plan, setup, initial_values)
        if start is not None:
            r0, alive0 = start
        return cls(plan, radius, note, setup.skin, r0, plan.dtype, alive0)

    # --- host side ------------------------------------------------------------------------------
    def attach(
        self, state: State, fields, sizes: tuple | None = None, saved: dict | None = None
    ) -> State:
        """Allocate a neighbour list for ``state`` (host side; sizes from the data or given).

        ``saved`` (:meth:`to_payload` of a checkpoint): the list is rebuilt at its reference
        positions, alive mask and sizes, with the saved columns (a list patched after
        population blocks holds the pairs of that rebuild in another order), i.e. the very
        list the checkpointed run had (steps rebuild it from there when particles have moved
        more than skin/2); a payload that does not fit this scene is ignored.
        """
        r = _as_2d(jnp.asarray(fields["r"]), self.dim)
        if saved is not None and np.shape(saved.get("reference", ())) == tuple(r.shape):
            k, g, cells = (int(x) for x in np.asarray(saved["sizes"]))
            nl = nb.allocate_sized(
                self.spec,
                jnp.asarray(saved["reference"], r.dtype),
                jnp.asarray(saved["alive"], bool),
                k,
                g,
                None if cells < 0 else cells,
            )
            if not bool(nl.did_overflow):
                if np.shape(saved.get("idx", ())) == tuple(nl.idx.shape):
                    nl = dataclasses.replace(nl, idx=jnp.asarray(saved["idx"], jnp.int32))
                return pairmemory.fit(state.replace(neighbours=nl))
        if sizes is not None:
            nl = nb.allocate_sized(self.spec, r, state.alive, *sizes)
            if not bool(nl.did_overflow):
                return pairmemory.fit(state.replace(neighbours=nl))
        elif self._is_initial(r, state.alive):  # the usual first state: allocated already
            return pairmemory.fit(state.replace(neighbours=self.initial_list()))
        return pairmemory.fit(state.replace(neighbours=nb.allocate(self.spec, r, state.alive)))

    def _is_initial(self, r, alive) -> bool:
        """Whether ``r`` and ``alive`` are the scene's initial positions and mask (host)."""
        same_r = r.shape == self._r0.shape and np.array_equal(np.asarray(r), self._r0)
        if alive is None or self._alive0 is None:
            return same_r and alive is None and self._alive0 is None
        return same_r and np.array_equal(np.asarray(alive), self._alive0)

    def reallocate(self, state: State, fields, reached: State | None = None) -> State:
        """A bigger list after an overflow, for redoing the frame from its start state.

        Every buffer grows to at least ``GROWTH`` times its old size (the need measured at
        the frame's start may be smaller than what the frame reached) and to the need
        measured on ``reached`` (the overflowed frame's end state, with the same slots),
        where its positions are finite: a frame whose neighbour count grows tenfold is then
        redone once instead of once per growth factor.
        """
        old_k, old_g, old_cell = self.sizes(state)
        r = _as_2d(jnp.asarray(fields["r"]), self.dim)
        measured = nb.allocate(self.spec, r, state.alive)
        # a list sized for no neighbours (a frame that starts with no living particle, or
        # none near a periodic wall) cannot grow by a factor: it starts from a few columns
        k = max(measured.capacity, math.ceil(max(old_k, MIN_GROWN) * GROWTH))
        g = max(measured.ghost_capacity, math.ceil(max(old_g, MIN_GROWN) * GROWTH))
        cell = measured.cell_capacity
        if cell is not None and old_cell is not None:
            cell = max(cell, math.ceil(old_cell * GROWTH))
        if reached is not None and "r" in reached.fields:
            r_end = _as_2d(jnp.asarray(reached.fields["r"]), self.dim)
            if r_end.shape == r.shape and bool(jnp.all(jnp.isfinite(r_end))):
                end = nb.allocate(self.spec, r_end, reached.alive)
                k, g = max(k, end.capacity), max(g, end.ghost_capacity)
                if cell is not None and end.cell_capacity is not None:
                    cell = max(cell, end.cell_capacity)
        n_ext = r.shape[0] + g
        k = min(k, n_ext - 1 if cell is None else min(n_ext - 1, 3 ** max(2, self.dim) * cell))
        if (k, g, cell) == (old_k, old_g, old_cell):
            raise CapacityError(
                f"the neighbour list cannot grow beyond {k} neighbours per particle; "
                "particles are clumping, which usually means the scene is unstable"
            )
        nl = nb.allocate_sized(self.spec, r, state.alive, k, g, cell)
        return pairmemory.fit(state.replace(neighbours=nl))  # per-pair memories follow K

    def to_payload(self, state: State) -> dict[str, np.ndarray]:
        """What a checkpoint keeps of the state's list (host arrays): the reference positions
        and alive mask of its last build, its columns and its sizes (K, G, cell capacity or
        -1)."""
        nl = state.neighbours
        k, g, cells = self.sizes(state)
        return {
            "reference": np.asarray(nl.reference),
            "idx": np.asarray(nl.idx),
            "alive": np.asarray(nl.alive),
            "sizes": np.asarray([k, g, -1 if cells is None else cells], np.int64),
        }

    def sizes(self, state: State) -> tuple[int, int, int | None]:
        """(K, G, cell capacity) of the state's list, for checkpoints."""
        nl = state.neighbours
        return nl.capacity, nl.ghost_capacity, nl.cell_capacity

    def overflowed(self, state: State):
        return state.neighbours.did_overflow

    def describe(self) -> list[str]:
        """Lines for ``nauticle plan``."""
        return [
            f"{self.radius_note}; skin {self.skin:g} (rebuilt when a particle moved more "
            f"than skin/2{'' if self.plan.r_assigned else '; r never moves: built once'})",
            "dense (N, K) neighbour indices from jax-md; capacity checked once per frame",
        ]

    def initial_list(self) -> nb.NeighbourList:
        """The list of the scene's initial positions (allocated once, on the host)."""
        if self._initial is None:
            with jax.ensure_compile_time_eval():
                alive = None if self._alive0 is None else jnp.asarray(self._alive0)
                self._initial = nb.allocate(self.spec, jnp.asarray(self._r0), alive)
        return self._initial

    def initial_context(self, r) -> PairContext:
        """A neighbourhood of the initial positions, for initial values that use neighbours
        (the list is allocated only if one of them does)."""
        alive = None if self._alive0 is None else jnp.asarray(self._alive0)
        return PairContext(
            self, None, _as_2d(r, self.dim), alive, self.dim, _source=self.initial_list
        )

    def placeholder_list(self) -> nb.NeighbourList:
        """A list of the initial slots with one empty column and no ghosts, flagged as
        overflowed: the shapes of a state for abstract checks and descriptions, without the
        host allocation (a run that got it by mistake would reallocate at once)."""
        cells = 1 if nb.uses_cells(self.spec) else None
        return nb.empty_list(self._r0, self._alive0, 1, 0, cells, overflowed=True)

    # --- traced hooks ---------------------------------------------------------------------------
    def begin(self, state: State, fields, presets=None) -> PairContext:
        """The neighbourhood of one step; ``presets`` (from :meth:`frame_presets`) seed it."""
        pc = PairContext(
            self, state.neighbours, _as_2d(fields["r"], self.dim), state.alive, self.dim
        )
        if presets is not None:
            pc._geometry, kernels = presets
            pc._kernels = dict(kernels)
        return pc

    def frame_presets(self, state: State, fields, evaluate, changing: set[str]):
        """Pair data that stays valid for a whole frame, computed once before its time loop.

        Only when the particles never move: the geometry, and the kernel terms of every
        pair call whose radius uses none of the names in ``changing`` (the symbols that
        change during a frame). ``evaluate(expr)`` evaluates an SFL expression in the
        frame's starting context.
        """
        if self.plan.r_assigned:
            return None
        pc = self.begin(state, fields)
        pc.geometry()
        for need in self.plan.pair_needs:
            if not need.cell_list or need.kernel is None or need.radius_names & changing:
                continue
            kernel_val = evaluate(need.kernel_expression())
            h_val = evaluate(need.radius_expression())
            if kernel_val.static is None or h_val.tshape != ():
                continue
            try:
                kernel = kernel_by_id(int(float(kernel_val.static.reshape(-1)[0])))
            except ValueError:
                continue  # the operator itself reports a bad kernel when it is traced
            pc.kernel_terms(kernel, h_val, need.radius, need.requirement.inclusive)
        return pc.presets()

    def after_assign(
        self, pc: PairContext, name: str, fields, alive, placing: bool = False
    ) -> PairContext:
        pc.assigned(name, fields, alive, placing)
        return pc

    def finish(self, pc: PairContext) -> nb.NeighbourList:
        return pc.final_list()
