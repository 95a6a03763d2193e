"""What an operator needs from the engine beyond its arguments: requirement objects.

A :class:`~sfl.registry.FunctionSpec` lists them in ``requires``; the language carries them
without looking inside, and the engine's analysis pass (:mod:`nauticle_jax.analysis`)
reads them from every call in the scene to decide which pair providers to build and with
which radius. Argument positions are 0-based. An operator reaches the provider of its
requirement through :func:`operators.pairs.source` with the requirement's class:

* :class:`Neighbours`: cell-list neighbours within a radius (jax-md), mirrored across
  symmetric walls;
* :class:`AllPairs`: every pair of living particles (small N, long-range laws);
* :class:`Bonds`: the bonded pairs of ``particle_system.springs`` (a connectivity file);
* :class:`QueryPoints`: a point that is not a particle against every living particle
  (probes).

:class:`PairHistory` is not a provider of pairs: it tells the engine that a call of a
``Neighbours`` operator keeps values per neighbour pair from one step to the next (see
:func:`operators.pairs.recall`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Neighbours:
    """Pairs of particles closer than a radius (a cell-list neighbour list).

    ``radius_arg``: the argument holding the interaction radius (it bounds the cell size);
    ``kernel_arg``: the argument selecting the smoothing kernel, if any; ``inclusive``:
    neighbours at exactly the radius count (``d <= R``, the original's ``d < R + 1e-6``);
    ``radius_factor``: the pairs reach this multiple of the radius argument (2 for contact
    laws whose argument is a particle radius and whose reach is ``R_i + R_j``).
    """

    radius_arg: int
    kernel_arg: int | None = None
    inclusive: bool = False
    radius_factor: float = 1.0


@dataclass(frozen=True)
class AllPairs:
    """Every pair of living particles, ``(N, N)``: no radius, no cell list, no images."""


@dataclass(frozen=True)
class Bonds:
    """The bonded pairs of the scene's ``particle_system.springs`` section, ``(B,)`` pairs
    with their per-bond data (``initial_length``, ``strength``, ``damping``)."""


@dataclass(frozen=True)
class QueryPoints:
    """A query point (one value for the scene, not a particle) paired with every living
    particle: offsets ``x_j - q`` ``(N, d)`` with the minimum image on periodic axes."""


@dataclass(frozen=True)
class PairHistory:
    """The call keeps values per neighbour pair from step to step (per-pair memory).

    ``group``: calls of functions with the same group and the same arguments share one
    memory (``dem_l`` and ``dem_a``: the force and the torque of one contact law);
    ``channels``: ``(name, kind)`` per stored value, ``kind`` ``"vector"`` (a ``d``-vector per
    pair) or ``"scalar"``; ``min_args``: only calls with at least this many arguments keep a
    memory (an optional argument switches it on). The engine stores each memory as
    ``(N, K, *t)`` arrays with the partner each slot belongs to, carries it through the
    scan, and matches it to the pairs of the current neighbour list by partner identity;
    pairs that are new, or were not stored, read zero.
    """

    group: str
    channels: tuple[tuple[str, str], ...]
    min_args: int = 0


@dataclass(frozen=True)
class WritesArgument:
    """The call assigns a new value to the field named by its argument ``arg`` (a side
    effect: ``collision_handler`` shrinks the radii it is given). The engine carries that
    field through the run and applies the value right after the equation's own
    assignment (the operator hands it over through ``ctx.side_writes``)."""

    arg: int


PAIR_REQUIREMENTS = (Neighbours, AllPairs, Bonds, QueryPoints)
PairRequirement = Neighbours | AllPairs | Bonds | QueryPoints


def pair_requirements(spec) -> tuple[PairRequirement, ...]:
    """The pair requirements of a function spec (empty for purely local functions)."""
    return tuple(r for r in getattr(spec, "requires", ()) if isinstance(r, PAIR_REQUIREMENTS))


def pair_history(spec) -> PairHistory | None:
    """The :class:`PairHistory` requirement of a function spec, if it has one."""
    return next((r for r in getattr(spec, "requires", ()) if isinstance(r, PairHistory)), None)


def written_arguments(spec) -> tuple[int, ...]:
    """The argument positions whose fields a call of ``spec`` assigns (side effects)."""
    return tuple(r.arg for r in getattr(spec, "requires", ()) if isinstance(r, WritesArgument))
