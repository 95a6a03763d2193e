"""Comparisons, logic and ``if`` (features §1.6).

As in the original, comparisons and logical functions look at the *first element* of each
argument and return a scalar 0 or 1; ``if(c, a, b)`` evaluates both branches and selects
element-wise on the first element of ``c``.
"""

from __future__ import annotations

import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.evaluator import describe_shape
from sfl.registry import FunctionSpec, Registry


def first(x):
    """The first element of a tensor (row-major), as a scalar."""
    return x.reshape(-1)[0]


def _as_number(flag, like):
    return flag.astype(like.dtype)


def _compare(op):
    def impl(a, b):
        return _as_number(op(first(a), first(b)), a)

    return impl


def _logic(op):
    def impl(a, b):
        return _as_number(op(first(a) != 0, first(b) != 0), a)

    return impl


def logical_not(a):
    """1 if the first element of a is zero, else 0."""
    return _as_number(first(a) == 0, a)


def select(cond, a, b):
    """a where first(cond) is non-zero, else b (both evaluated; equal shapes)."""
    if a.shape != b.shape:
        raise ArgumentProblem(
            f"if(c, a, b) needs a and b of the same shape, not "
            f"{describe_shape(a.shape)} and {describe_shape(b.shape)}"
        )
    return jnp.where(first(cond) != 0, a, b)


COMPARISONS = {
    "lt": (jnp.less, "1 if first(a) < first(b) else 0"),
    "gt": (jnp.greater, "1 if first(a) > first(b) else 0"),
    "lte": (jnp.less_equal, "1 if first(a) <= first(b) else 0"),
    "gte": (jnp.greater_equal, "1 if first(a) >= first(b) else 0"),
    "eq": (jnp.equal, "1 if first(a) == first(b) else 0"),
    "neq": (jnp.not_equal, "1 if first(a) != first(b) else 0"),
}
LOGIC = {
    "and": (jnp.logical_and, "logical and of the first elements (non-zero is true)"),
    "or": (jnp.logical_or, "logical or of the first elements"),
    "xor": (jnp.logical_xor, "logical exclusive or of the first elements"),
}


def register(reg: Registry) -> None:
    """Add comparisons, logic and ``if`` to ``reg``."""
    for name, (op, doc) in COMPARISONS.items():
        reg.register(FunctionSpec(name, (2,), _compare(op), doc, "comparison", f"{name}(a, b)"))
    for name, (op, doc) in LOGIC.items():
        reg.register(FunctionSpec(name, (2,), _logic(op), doc, "logic", f"{name}(a, b)"))
    reg.register(
        FunctionSpec(
            "not", (1,), logical_not, "logical not of the first element", "logic", "not(a)"
        )
    )
    reg.register(
        FunctionSpec(
            "if",
            (3,),
            select,
            "a if first(cond) is non-zero else b (both are evaluated)",
            "logic",
            "if(cond, a, b)",
        )
    )
