"""What an operator needs from the engine beyond its arguments: requirement objects.

A :class:`~sfl.registry.FunctionSpec` lists them in ``requires``; the language carries them
without looking inside, and the engine's analysis pass (:mod:`nauticle_jax.analysis`)
reads them from every call in the scene to decide which pair providers to build and with
which radius. Argument positions are 0-based.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Neighbours:
    """Pairs of particles closer than a radius (a cell-list neighbour list).

    ``radius_arg``: the argument holding the interaction radius (it bounds the cell size);
    ``kernel_arg``: the argument selecting the smoothing kernel, if any; ``inclusive``:
    neighbours at exactly the radius count (``d <= R``, the original's ``d < R + 1e-6``).
    """

    radius_arg: int
    kernel_arg: int | None = None
    inclusive: bool = False


def pair_requirements(spec) -> tuple[Neighbours, ...]:
    """The pair requirements of a function spec (empty for purely local functions)."""
    return tuple(r for r in getattr(spec, "requires", ()) if isinstance(r, Neighbours))
