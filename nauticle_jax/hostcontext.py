"""Evaluation before the run: constants, the domain, grids and the parameter space on the host.

Everything evaluated here must be known before the run because it decides shapes, step
counts or kernels; it may refer only to constants (and to a fixed ``dt``). The values are
NumPy arrays, computed by the same SFL evaluator that traces the step.
"""

from __future__ import annotations

import numpy as np

from sfl import Context, Val
from sfl.ast import Name
from sfl.errors import SFLArgumentError, UnknownSymbolError, did_you_mean
from sfl.evaluator import evaluate_expression
from sfl.registry import Registry

from .case import Text


def unit_vectors(dim: int | None, dtype) -> dict[str, np.ndarray]:
    """``e_i``, ``e_j``, ``e_k``: the basis vectors of a ``dim``-D scene (as many as axes)."""
    if not dim:
        return {}
    eye = np.eye(dim, dtype=dtype)
    return {
        name: eye[i] if dim > 1 else eye[i, 0] for i, name in enumerate(("e_i", "e_j", "e_k")[:dim])
    }


class HostContext(Context):
    """Evaluates SFL on the host against known values; explains why others are unavailable."""

    def __init__(
        self,
        registry: Registry,
        dtype,
        values: dict[str, np.ndarray],
        unavailable: dict[str, str],
        purpose: str,
    ):
        super().__init__(registry, dtype)
        self.values = values
        self.unavailable = unavailable
        self.purpose = purpose

    def symbol(self, name: str, node: Name) -> Val:
        if name in self.values:
            return Val(np.asarray(self.values[name], dtype=self.dtype))
        if name in self.registry.constants:
            return super().symbol(name, node)
        if self.unavailable.get(name) == "a constant":
            raise UnknownSymbolError(
                f"'{name}' is a constant declared later in the list; constants are evaluated "
                "in list order, so each may use only the constants above it",
                start=node.span[0],
                end=node.span[1],
                hint=f"move '{name}' further up",
            )
        if name in self.unavailable:
            raise UnknownSymbolError(
                f"'{name}' is {self.unavailable[name]}, but {self.purpose} must be known before "
                "the run, so it may use only constants (declared earlier in the list)",
                start=node.span[0],
                end=node.span[1],
            )
        near = did_you_mean(name, self.known_names() | set(self.unavailable))
        raise UnknownSymbolError(
            f"'{name}' is not defined{near}",
            start=node.span[0],
            end=node.span[1],
            hint="declare it under constants (before its first use), variables or fields",
        )

    def random_key(self):
        raise SFLArgumentError(
            f"{self.purpose} must be known before the run, so it cannot use random numbers",
            hint="per-particle random values belong in a field, e.g. '- phi: rand(0, 1)'",
        )

    def known_names(self) -> set[str]:
        return set(self.values) | set(self.registry.constants)

    def evaluate(self, text: Text) -> np.ndarray:
        """Evaluate a piece of scene text to a NumPy value (errors carry its location)."""
        val = evaluate_expression(text.expr, self, where=text.at.describe())
        if val.per_particle or val.static is None:
            raise text.at.error(
                f"{self.purpose} must be known before the run, so it cannot use "
                "reductions, random numbers or particle fields"
            )
        return val.static
