"""Pair providers besides the cell list: all pairs, bonded pairs and query points.

An operator declares what pairs it needs with a requirement class of
:mod:`operators.requirements` and reaches them with :func:`operators.pairs.source`; the
engine builds one provider per requirement class the scene uses (:func:`providers_for`):

* ``Neighbours`` -> :class:`~nauticle_jax.interactions.Interactions` (cell list, jax-md;
  it has state in ``State.neighbours`` and can overflow);
* ``AllPairs`` -> :class:`AllPairsProvider`: every pair of living particles, ``(N, N)``;
* ``Bonds`` -> :class:`BondProvider`: the bonds of ``particle_system.springs``, ``(B,)``;
* ``QueryPoints`` -> :class:`QueryProvider`: a point against every living particle, ``(N,)``.

The last three are pure and have no state of their own: their data is fixed on the host when
the scene is built, and a source for the current positions is made whenever an operator
asks for one (:meth:`begin`), so positions assigned earlier in the step are seen. They never
overflow.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from operators.requirements import AllPairs, Bonds, QueryPoints

from .bonds import BondData, load_bonds
from .domain import Domain
from .errors import CaseError


def _positions(ctx, dim: int) -> jax.Array:
    r = jnp.asarray(ctx.fields["r"], ctx.dtype)
    return r[:, None] if dim == 1 else r


@dataclass(frozen=True)
class AllPairsSource:
    """Every pair (i, j), j != i, of living particles: dense ``(N, N)`` layouts.

    Periodic images are not used (as the original's ``nbody``): ``r_ji = x_j - x_i``.
    Implements the ``geometry``/``gather``/``positions`` part of ``PairSource``, so the
    operand helpers of :mod:`operators.pairs` work on it unchanged.
    """

    r: jax.Array  # (N, d)
    alive: jax.Array | None  # (N,) or None (all alive)
    dim: int

    def positions(self) -> jax.Array:
        return self.r

    def geometry(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``r_ji`` ``(N, N, d)``, ``dist`` ``(N, N)`` (1 where not valid, so that it can be
        divided by) and ``valid`` ``(N, N)`` (j != i, both alive, apart)."""
        n = self.r.shape[0]
        r_ji = self.r[None, :, :] - self.r[:, None, :]
        d2 = jnp.sum(r_ji * r_ji, axis=-1)
        # coincident particles are not a pair (their direction is undefined; sqrt'(0) = inf)
        valid = ~jnp.eye(n, dtype=bool) & (d2 > 0)
        if self.alive is not None:
            valid = valid & self.alive[:, None] & self.alive[None, :]
        dist = jnp.sqrt(jnp.where(valid, d2, 1.0))
        return r_ji, dist, valid

    def gather(self, values: jax.Array, parity: bool = False) -> jax.Array:
        """Values at every j, for every i: ``(N, *t) -> (N, N, *t)`` (a broadcast)."""
        values = jnp.asarray(values)
        return jnp.broadcast_to(values[None], (values.shape[0],) + values.shape)

    def is_asymmetric(self, name: str) -> bool:
        return False  # no mirror images here


class AllPairsProvider:
    """The ``AllPairs`` provider: O(N²) pairs of the current positions."""

    def __init__(self, plan):
        self.dim = plan.dim

    def begin(self, ctx) -> AllPairsSource:
        return AllPairsSource(_positions(ctx, self.dim), ctx.alive(), self.dim)

    def describe(self) -> list[str]:
        return ["all pairs: dense (N, N), no cell list and no periodic images (O(N^2) a step)"]


@dataclass(frozen=True)
class BondSource:
    """The bonded pairs of the scene at the current positions.

    ``first``/``second`` ``(B,)`` particle slots; ``data`` per-bond arrays ``(B,)``
    (``initial_length``, ``strength``, ``damping``); ``r`` ``(N, d)``; ``displacement`` the
    domain's minimum-image difference (bonds across a periodic boundary keep their length,
    what the original does with ``periodic_jump``).
    """

    first: jax.Array
    second: jax.Array
    data: dict
    r: jax.Array
    alive: jax.Array | None
    dim: int
    domain: Domain
    ids: jax.Array | None = None  # the carried id field when particles come and go

    def geometry(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``r_ji = x_j - x_i`` ``(B, d)`` (i first, j second), ``dist`` ``(B,)`` (1 where
        the bond is not valid) and ``valid`` ``(B,)`` (both ends alive, apart, and still the
        particles the bond was made for: a freed slot may hold a new particle)."""
        r_ji = self.domain.displacement(self.r[self.second], self.r[self.first])
        d2 = jnp.sum(r_ji * r_ji, axis=-1)
        valid = d2 > 0
        if self.alive is not None:
            valid = valid & self.alive[self.first] & self.alive[self.second]
        if self.ids is not None:  # initial particles have id == slot
            same = (self.ids[self.first] == self.first) & (self.ids[self.second] == self.second)
            valid = valid & same
        return r_ji, jnp.sqrt(jnp.where(valid, d2, 1.0)), valid

    def ends(self, values: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Per-particle values at the two ends of every bond: ``(N, *t) -> 2 x (B, *t)``."""
        values = jnp.asarray(values)
        return values[self.first], values[self.second]

    def scatter(self, on_first: jax.Array) -> jax.Array:
        """Per-particle sum of a per-bond quantity acting on the first end and its opposite
        on the second (Newton's third law): ``(B, *t) -> (N, *t)``."""
        out = jnp.zeros((self.r.shape[0],) + on_first.shape[1:], on_first.dtype)
        return out.at[self.first].add(on_first).at[self.second].add(-on_first)


class BondProvider:
    """The ``Bonds`` provider: the connectivity and per-bond data read on the host."""

    def __init__(self, plan, bonds: BondData):
        self.dim = plan.dim
        self.domain = plan.domain
        self.bonds = bonds

    def begin(self, ctx) -> BondSource:
        b = self.bonds
        dtype = ctx.dtype
        data = {
            "initial_length": jnp.asarray(b.initial_length, dtype),
            "strength": jnp.asarray(b.strength, dtype),
            "damping": jnp.asarray(b.damping, dtype),
        }
        return BondSource(
            jnp.asarray(b.first),
            jnp.asarray(b.second),
            data,
            _positions(ctx, self.dim),
            ctx.alive(),
            self.dim,
            self.domain,
            ctx.fields.get("id"),
        )

    def describe(self) -> list[str]:
        return [f"bonds: {len(self.bonds.first)} pairs from {self.bonds.source}"]


@dataclass(frozen=True)
class QuerySource:
    """Every living particle seen from query points that are not particles (probes)."""

    r: jax.Array  # (N, d)
    alive: jax.Array | None
    dim: int
    domain: Domain

    def offsets(self, point: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``x_j - q`` ``(N, d)`` for a point ``q`` ``(d,)`` (minimum image on periodic
        axes) and ``valid`` ``(N,)`` (the particle is alive)."""
        dx = self.domain.displacement(self.r, jnp.reshape(point, (1, self.dim)))
        valid = jnp.ones(self.r.shape[0], bool) if self.alive is None else self.alive
        return dx, valid


class QueryProvider:
    """The ``QueryPoints`` provider: O(N) per query point and call."""

    def __init__(self, plan):
        self.dim = plan.dim
        self.domain = plan.domain

    def begin(self, ctx) -> QuerySource:
        return QuerySource(_positions(ctx, self.dim), ctx.alive(), self.dim, self.domain)

    def describe(self) -> list[str]:
        return ["query points: each probe against every living particle (O(N) a call)"]


def providers_for(plan, setup, initial_positions: np.ndarray | None) -> dict[type, object]:
    """The providers of the scene's non-cell-list pair requirements, by requirement class.

    All pairs and query points need nothing from the host and are always provided (in a
    particle scene). Bonds are read here only when an operator uses them, as the original
    reads springs only when a ``spring()`` is present; ``initial_positions`` ``(N, d)`` give
    the default bond lengths.
    """
    kinds = plan.pair_kinds
    out: dict[type, object] = {}
    if plan.n and plan.domain is not None:
        # no host data and no state: always there (also for scene.evaluate_global)
        out[AllPairs] = AllPairsProvider(plan)
        out[QueryPoints] = QueryProvider(plan)
    if Bonds in kinds:
        users = sorted({p.function for p in plan.pair_needs if isinstance(p.requirement, Bonds)})
        if setup.springs is None:
            raise CaseError(
                f"{', '.join(users)} acts on bonded pairs, but the scene declares none",
                hint="add particle_system.springs: {connectivity: bonds.txt, strength: ..., "
                "damping: ...}",
            )
        out[Bonds] = BondProvider(plan, load_bonds(setup.springs, initial_positions, plan))
    return out
