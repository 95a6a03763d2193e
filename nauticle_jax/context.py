"""The evaluation context of a running scene: how SFL names resolve inside a traced step."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from operators.requirements import Neighbours
from sfl import Context, Val
from sfl.ast import Name
from sfl.errors import SFLArgumentError, UnknownSymbolError, did_you_mean
from sfl.registry import Registry

from .state import State


class SceneContext(Context):
    """Resolves fields, variables, constants and built-in symbols for one step.

    ``fields`` and ``variables`` are the current values (the step updates them after each
    equation, so later equations see earlier results); ``constants`` maps names to
    :class:`~sfl.Val` (NumPy for static constants, traced for parameters); ``builtins`` holds
    ``id``, ``gid``, ``numparticles``, ``write_case``, ... as ``Val``. ``interactions`` is the
    step's cell-list neighbourhood (None if the scene needs none); ``providers`` maps the
    other pair requirement classes (``AllPairs``, ``Bonds``, ``QueryPoints``) to their
    providers.
    :meth:`pair_source` gives an operator the pairs its requirement names.
    """

    def __init__(
        self,
        registry: Registry,
        dtype,
        n: int | None,
        *,
        fields: dict,
        variables: dict,
        history: dict,
        constants: dict[str, Val],
        builtins: dict[str, Val],
        key: jax.Array | None = None,
        alive: jax.Array | None = None,
        interactions: Any = None,
        symmetric: dict[str, bool] | None = None,
        per_particle: bool = False,
        providers: dict | None = None,
    ):
        super().__init__(registry, dtype, n=n, per_particle=per_particle)
        self.fields = fields
        self.variables = variables
        self.history = history
        self.constants = constants
        self.builtins = builtins
        self.key = key
        self._alive = alive
        self.interactions = interactions
        self.providers = providers or {}
        self.symmetric = symmetric or {}
        self._draws = 0
        # set by Program.equations for the step being traced (see nauticle_jax.program)
        self.state: State | None = None
        self.write_case: Any = None
        self.counters: dict[str, jax.Array] = {}
        self.pair_memory: Any = None  # a pairmemory.Book in a step with per-pair memories
        # fields an operator assigns as a side effect (requirements.WritesArgument), applied
        # by the Program after the equation's own assignment
        self.side_writes: dict[str, Any] = {}

    def symbol(self, name: str, node: Name) -> Val:
        if name in self.fields:
            return Val(self.fields[name], True)
        if name in self.variables:
            return Val(self.variables[name], False)
        if name in self.constants:
            return self.constants[name]
        if name in self.builtins:
            return self.builtins[name]
        if name in self.registry.constants:
            return super().symbol(name, node)
        raise UnknownSymbolError(
            f"'{name}' is not defined{did_you_mean(name, self.known_names())}",
            start=node.span[0],
            end=node.span[1],
            hint="declare it under constants, variables or fields in the workspace",
        )

    def known_names(self) -> set[str]:
        return (
            set(self.fields)
            | set(self.variables)
            | set(self.constants)
            | set(self.builtins)
            | set(self.registry.constants)
        )

    def previous(self, name: str, node: Name) -> Val:
        if name not in self.history:
            raise SFLArgumentError(
                f"'{name}' has no previous level: it is not a field or variable",
                start=node.span[0],
                end=node.span[1],
            )
        return Val(self.history[name], name in self.fields)

    def random_key(self) -> jax.Array:
        if self.key is None:  # the Plan gives a key to every scene that draws
            return super().random_key()
        self._draws += 1
        return jax.random.fold_in(self.key, self._draws)

    def alive(self):
        return self._alive

    def pair_source(self, requirement: type):
        """The pairs of one requirement class at the current positions (None if the scene
        has no provider for it): the step's cell-list neighbourhood for ``Neighbours``, a
        fresh source of the provider otherwise."""
        if requirement is Neighbours:
            return self.interactions
        provider = self.providers.get(requirement)
        return None if provider is None else provider.begin(self)


def builtin_symbols(
    n: int,
    dim: int | None,
    dtype,
    gid: np.ndarray | None,
    *,
    alive=None,
    write_case=None,
    substeps=None,
    all_steps=None,
) -> dict[str, Val]:
    """``id``, ``gid``, ``numparticles``, ``write_case``, ``substeps``, ``all_steps``, ``e_i``..."""
    from .hostcontext import unit_vectors

    out: dict[str, Val] = {}
    if n:
        out["id"] = Val(np.arange(n, dtype=dtype), True)
        out["gid"] = Val(np.asarray(gid, dtype=dtype), True)
    if alive is None:
        out["numparticles"] = Val(np.asarray(n, dtype=dtype))
    else:
        out["numparticles"] = Val(jnp.sum(alive).astype(dtype))
    for name, value in (
        ("write_case", write_case),
        ("substeps", substeps),
        ("all_steps", all_steps),
    ):
        if value is not None:
            out[name] = Val(jnp.asarray(value).astype(dtype))
    for name, vec in unit_vectors(dim, dtype).items():
        out[name] = Val(vec)
    return out
