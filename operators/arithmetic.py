"""Infix operators and element-wise maths.

Every implementation here works on one tensor per argument (shapes ``()``, ``(n,)``,
``(1, n)``, ``(r, c)``); the evaluator maps it over particles. Shape rules follow the original
tool (features §1.5): ``+ -`` need equal shapes, ``*`` is a matrix product (or a scaling when
one side is a scalar), ``/`` divides by a scalar only, ``^`` is ``pow`` for scalars and an
integer matrix power for square matrices, ``:`` and ``%`` are term-by-term.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sfl.errors import ArgumentProblem
from sfl.evaluator import as_matrix, describe_shape, from_matrix
from sfl.registry import FunctionSpec, Registry

EPS = 1e-6  # the original adds this before floor/trunc so that 2.9999999 floors to 3


def same_shape(what: str, a, b) -> None:
    """Raise an ArgumentProblem unless ``a`` and ``b`` have the same tensor shape."""
    if a.shape != b.shape:
        raise ArgumentProblem(
            f"cannot {what} {describe_shape(a.shape)} and "
            f"{describe_shape(b.shape)}: the shapes must match"
        )


def add(a, b):
    """a + b (equal shapes)."""
    same_shape("add", a, b)
    return a + b


def sub(a, b):
    """a - b (equal shapes)."""
    same_shape("subtract", a, b)
    return a - b


def mul(a, b):
    """Matrix product, or scaling when either side is a scalar."""
    if a.ndim == 0 or b.ndim == 0:
        return a * b
    ma, mb = as_matrix(a), as_matrix(b)
    if ma.shape[1] != mb.shape[0]:
        hint = (
            " (for a dot product of two vectors write transpose(a)*b)"
            if a.ndim == 1 and b.ndim == 1
            else " (use ':' for a term-by-term product)"
        )
        raise ArgumentProblem(
            f"cannot multiply {describe_shape(a.shape)} by "
            f"{describe_shape(b.shape)}: the inner dimensions differ{hint}"
        )
    return from_matrix(ma @ mb)


def div(a, b):
    """a / b where b is a scalar."""
    if b.ndim != 0:
        raise ArgumentProblem(
            f"can only divide by a scalar, not by {describe_shape(b.shape)}"
            " (use '%' for a term-by-term division)",
            arg=1,
        )
    return a / b


def power(a, b):
    """Scalar ``pow``, or an integer power (>= 0, known before the run) of a square matrix."""
    if b.ndim != 0:
        raise ArgumentProblem(
            f"the exponent must be a scalar, not {describe_shape(b.shape)}", arg=1
        )
    if a.ndim == 0:
        return jnp.power(a, b)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ArgumentProblem(
            f"'^' needs a scalar or a square matrix, not {describe_shape(a.shape)}"
            " (use ':' for term-by-term products)",
            arg=0,
        )
    try:
        k = float(b)
    except jax.errors.ConcretizationTypeError:
        raise ArgumentProblem(
            "a matrix power needs an exponent known before the run", arg=1
        ) from None
    if not math.isfinite(k) or k != int(k) or k < 0:
        raise ArgumentProblem(
            f"a matrix power needs a non-negative integer exponent, not {k:g} "
            "(use inverse() for negative powers)",
            arg=1,
        )
    out = jnp.eye(a.shape[0], dtype=a.dtype)
    base, k = a, int(k)
    while k:  # exponentiation by squaring: about log2(k) products
        if k & 1:
            out = out @ base
        base, k = base @ base, k >> 1
    return out


def hadamard(a, b):
    """Term-by-term product ``a : b`` (equal shapes)."""
    same_shape("take the term-by-term product of", a, b)
    return a * b


def hdiv(a, b):
    """Term-by-term division ``a % b`` (equal shapes)."""
    same_shape("divide term by term", a, b)
    return a / b


def neg(a):
    """-a."""
    return -a


def mul_host(a, b):
    """NumPy :func:`mul` for a scaling (a scalar side); ``None`` (left to XLA) for products of
    tensors, whose sums NumPy and XLA may round differently."""
    if a.ndim == 0 or b.ndim == 0:
        return mul(a, b)
    return None


def floor_eps_host(x):
    """NumPy :func:`floor_eps`."""
    return np.floor(x + EPS)


def trunc_eps_host(x):
    """NumPy :func:`trunc_eps`."""
    return np.trunc(x + EPS)


# NumPy twins of the IEEE-exact functions (same results bit for bit; the evaluator leaves
# subnormal numbers, which XLA flushes to zero, to XLA), for values known before the run: they
# are computed without compiling an XLA program (FunctionSpec.host). Not min, max and sgn:
# NumPy and XLA differ there on the sign of a zero; not mod, whose a/b may be subnormal when
# neither a, b nor the result is.
HOST_1: dict[str, Callable[..., Any]] = {
    "sqrt": np.sqrt,
    "abs": np.abs,
    "floor": floor_eps_host,
    "trunc": trunc_eps_host,
}
HOST_OPERATORS: dict[str, Callable[..., Any]] = {
    "+": add,
    "-": sub,
    "*": mul_host,
    "/": div,
    ":": hadamard,
    "%": hdiv,
}


def _same2(name, fn):
    def impl(a, b):
        same_shape(f"apply {name} to", a, b)
        return fn(a, b)

    impl.__doc__ = fn.__doc__
    return impl


def floor_eps(x):
    """floor(x + 1e-6), as the original (guards 2.9999999 -> 3)."""
    return jnp.floor(x + EPS)


def trunc_eps(x):
    """trunc(x + 1e-6), as the original."""
    return jnp.trunc(x + EPS)


def mod(a, b):
    """a - floor(a/b)*b element-wise (equal shapes)."""
    same_shape("apply mod to", a, b)
    return a - jnp.floor(a / b) * b


def limit(x, lo, hi):
    """The first element of x clamped to [first(lo), first(hi)], as a scalar."""
    return jnp.clip(x.reshape(-1)[0], lo.reshape(-1)[0], hi.reshape(-1)[0])


ELEMENTWISE_1: dict[str, tuple[Callable[..., Any], str]] = {
    "sin": (jnp.sin, "sine (radians)"),
    "cos": (jnp.cos, "cosine (radians)"),
    "tan": (jnp.tan, "tangent (radians)"),
    "cot": (lambda x: 1.0 / jnp.tan(x), "cotangent, 1/tan(x)"),
    "asin": (jnp.arcsin, "inverse sine"),
    "acos": (jnp.arccos, "inverse cosine"),
    "atan": (jnp.arctan, "inverse tangent"),
    "acot": (lambda x: jnp.arctan(1.0 / x), "inverse cotangent, atan(1/x)"),
    "sinh": (jnp.sinh, "hyperbolic sine"),
    "cosh": (jnp.cosh, "hyperbolic cosine"),
    "tanh": (jnp.tanh, "hyperbolic tangent"),
    "coth": (lambda x: 1.0 / jnp.tanh(x), "hyperbolic cotangent"),
    "exp": (jnp.exp, "exponential"),
    "log": (jnp.log, "natural logarithm"),
    "sqrt": (jnp.sqrt, "square root"),
    "abs": (jnp.abs, "absolute value"),
    "sgn": (jnp.sign, "sign: -1, 0 or 1"),
    "floor": (floor_eps, "floor(x + 1e-6) (the original's guard against round-off)"),
    "trunc": (trunc_eps, "trunc(x + 1e-6) (the original's guard against round-off)"),
}

ELEMENTWISE_2: dict[str, tuple[Callable[..., Any], str, str]] = {
    "atan2": (jnp.arctan2, "atan2(y, x), the angle of the point (x, y)", "atan2(y, x)"),
    "min": (jnp.minimum, "element-wise minimum (not a reduction: see fmin)", "min(a, b)"),
    "max": (jnp.maximum, "element-wise maximum (not a reduction: see fmax)", "max(a, b)"),
}


def register(reg: Registry) -> None:
    """Add the infix operators and element-wise maths to ``reg``."""
    ops = {
        "+": (add, "sum (equal shapes)"),
        "-": (sub, "difference (equal shapes)"),
        "*": (mul, "matrix product; scaling if one side is a scalar"),
        "/": (div, "division by a scalar"),
        "^": (power, "power: scalar pow, or integer power of a square matrix"),
        ":": (hadamard, "term-by-term product (equal shapes)"),
        "%": (hdiv, "term-by-term division (equal shapes)"),
    }
    for sym, (fn, doc) in ops.items():
        host = HOST_OPERATORS.get(sym)
        reg.register(FunctionSpec(sym, (2,), fn, doc, "operator", f"a {sym} b", host=host))
    reg.register(FunctionSpec("neg", (1,), neg, "negation", "operator", "-a", host=neg))
    for name, (fn, doc) in ELEMENTWISE_1.items():
        reg.register(
            FunctionSpec(
                name,
                (1,),
                fn,
                f"element-wise {doc}",
                "arithmetic",
                f"{name}(x)",
                host=HOST_1.get(name),
            )
        )
    for name, (fn, doc, sig) in ELEMENTWISE_2.items():
        reg.register(FunctionSpec(name, (2,), _same2(name, fn), doc, "arithmetic", sig))
    reg.register(
        FunctionSpec("mod", (2,), mod, "a - floor(a/b)*b element-wise", "arithmetic", "mod(a, b)")
    )
    reg.register(
        FunctionSpec(
            "limit",
            (3,),
            limit,
            "the first element of x clamped to [lo, hi], as a scalar",
            "arithmetic",
            "limit(x, lo, hi)",
        )
    )
