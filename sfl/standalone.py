"""``sfl.evaluate``: SFL on plain scalars and arrays, without a scene."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .ast import Name
from .errors import UnknownSymbolError, did_you_mean
from .evaluator import Context, Val, evaluate_expression
from .parser import parse
from .registry import Registry, default_registry


class _PlainContext(Context):
    def __init__(self, registry, dtype, symbols, particles, key):
        n = None
        if particles:
            sizes = {np.shape(v)[0] for v in particles.values()}
            if len(sizes) != 1:
                raise ValueError(f"per-particle arrays disagree on the particle count: {sizes}")
            n = sizes.pop()
        super().__init__(registry, dtype, n=n, per_particle=bool(particles))
        self._values = {}
        for name, value in symbols.items():
            self._values[name] = Val(_as_array(value, self.dtype), False)
        for name, value in (particles or {}).items():
            self._values[name] = Val(jnp.asarray(value, self.dtype), True)
        self._key = key
        self._draws = 0

    def symbol(self, name: str, node: Name) -> Val:
        if name in self._values:
            return self._values[name]
        if name in self.registry.constants:
            return super().symbol(name, node)
        raise UnknownSymbolError(
            f"'{name}' is not defined{did_you_mean(name, self.known_names())}",
            start=node.span[0],
            end=node.span[1],
            hint=f"pass it as a keyword argument: sfl.evaluate(text, {name}=...)",
        )

    def known_names(self) -> set[str]:
        return set(self._values) | set(self.registry.constants)

    def random_key(self):
        if self._key is None:
            return super().random_key()
        self._draws += 1
        return jax.random.fold_in(self._key, self._draws)


def _as_array(value, dtype):
    if isinstance(value, (int, float, bool, np.number, np.ndarray, list, tuple)):
        return np.asarray(value, dtype=dtype)
    return jnp.asarray(value, dtype)


def evaluate(
    text: str,
    *,
    dtype: Any = None,
    key: jax.Array | None = None,
    particles: dict[str, Any] | None = None,
    registry: Registry | None = None,
    **symbols: Any,
):
    """Evaluate SFL ``text`` with the given symbols and return its value as an array.

    ``symbols`` are plain values: scalars, vectors ``(n,)``, row vectors ``(1, n)`` or
    matrices ``(r, c)``, up to 3 x 3. ``particles`` maps names to arrays with a leading
    particle axis ``(N, ...)``: the expression is then evaluated for every particle and
    reductions (``fsum``...) run over them. ``key`` (a ``jax.random`` key) enables the random
    functions. ``dtype`` defaults to JAX's default float (float64 when x64 is enabled).

    >>> float(evaluate("2*a^2 - 1", a=3.0))
    17.0
    """
    if dtype is None:
        dtype = jnp.result_type(float)
    ctx = _PlainContext(registry or default_registry(), dtype, symbols, particles, key)
    return evaluate_expression(parse(text), ctx).data
