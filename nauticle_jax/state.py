"""The evolving state of a scene: one pytree carried through ``lax.scan``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp


@dataclass(frozen=True)
class State:
    """Everything that changes during a run.

    ``fields``: name -> ``(N, *tshape)`` (``r`` among them when there are particles);
    ``variables``: name -> ``tshape``; ``history``: the value before the last assignment,
    only for the symbols that ``corrector``/``verlet_v`` read; ``time``: simulated time ();
    ``step``: steps taken since the start (``all_steps``); ``substeps``: steps since the last
    output; ``key``: PRNG key (only if the scene draws random numbers); ``alive``: ``(N,)``
    bool (only with cutoff boundaries); ``neighbours``: the neighbour list (only if an
    equation needs one); ``counters``: int32 diagnostics counted since the start of the run,
    e.g. ``unconverged:NAME``, the steps in which iterate block NAME reached its
    ``max_iterations`` without meeting its condition; ``pairs``: the per-pair memories of
    contact laws with a history, name -> :class:`~nauticle_jax.pairmemory.PairMemory` (only
    if an equation keeps one; see :mod:`nauticle_jax.pairmemory`).
    """

    fields: dict[str, jax.Array]
    variables: dict[str, jax.Array]
    history: dict[str, jax.Array]
    time: jax.Array
    step: jax.Array
    substeps: jax.Array
    key: jax.Array | None = None
    alive: jax.Array | None = None
    neighbours: Any = None
    counters: dict[str, jax.Array] = field(default_factory=dict)
    pairs: dict[str, Any] = field(default_factory=dict)

    def replace(self, **changes) -> State:
        """A copy with some entries changed."""
        return replace(self, **changes)

    def float_leaves(self) -> dict[str, jax.Array]:
        """The floating-point arrays that must stay finite, by readable name."""
        out = {}
        for name, v in self.fields.items():
            out[name] = v
        for name, v in self.variables.items():
            out[name] = v
        for name, v in self.history.items():
            out[f"{name} (previous level)"] = v
        out["time"] = self.time
        return {k: v for k, v in out.items() if jnp.issubdtype(v.dtype, jnp.floating)}


jax.tree_util.register_dataclass(
    State,
    data_fields=[
        "fields",
        "variables",
        "history",
        "time",
        "step",
        "substeps",
        "key",
        "alive",
        "neighbours",
        "counters",
        "pairs",
    ],
    meta_fields=[],
)
