"""Lowering: a syntax tree becomes JAX computations, node by node, at trace time.

Nothing here runs per step in Python: :func:`evaluate` is called while JAX traces a step
function, so the Python-level dispatch happens once and the result is a pure JAX graph.

Values are :class:`Val`: an array plus a flag saying whether it has a leading particle axis.
Tensor shapes follow the original tool: ``()`` scalar, ``(n,)`` column vector, ``(1, n)`` row
vector, ``(r, c)`` matrix, at most 3 x 3. Values known before the run (literals, built-in
constants, constants that decide shapes) are kept as NumPy arrays, so functions that need a
concrete value (a kernel selector, ``identity(n)``) can read it while tracing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .ast import BinOp, Call, Expression, Name, Neg, Node, Number, Tensor
from .errors import (
    ArgumentProblem,
    SFLArgumentError,
    SFLError,
    SFLShapeError,
    UnknownFunctionError,
    UnknownSymbolError,
    did_you_mean,
)
from .registry import FunctionSpec, Registry

MAX_TENSOR = 3


@dataclass(frozen=True)
class Val:
    """An SFL value: ``data`` has shape ``(N,) + tshape`` if ``per_particle`` else ``tshape``.

    ``data`` is a NumPy array when the value is known before the run (see :attr:`static`).
    """

    data: Any
    per_particle: bool = False

    @property
    def tshape(self) -> tuple[int, ...]:
        """The tensor shape of one value (without the particle axis)."""
        shape = tuple(np.shape(self.data))
        return shape[1:] if self.per_particle else shape

    @property
    def static(self) -> np.ndarray | None:
        """The concrete value if known before the run, else None."""
        return self.data if isinstance(self.data, np.ndarray) else None


def canonical_shape(shape: Sequence[int]) -> tuple[int, ...]:
    """Collapse ``(n, 1)`` to a column vector ``(n,)`` and ``(1, 1)`` / ``(1,)`` to a scalar."""
    shape = tuple(int(s) for s in shape)
    if len(shape) == 2 and shape[1] == 1:
        shape = (shape[0],)
    if shape in ((1,), (1, 1)):
        shape = ()
    return shape


def describe_shape(tshape: Sequence[int]) -> str:
    """``"a scalar"``, ``"a 2-vector"``, ``"a 1x2 row vector"``, ``"a 2x2 matrix"``."""
    tshape = tuple(tshape)
    if tshape == ():
        return "a scalar"
    if len(tshape) == 1:
        return f"a {tshape[0]}-vector"
    if tshape[0] == 1:
        return f"a 1x{tshape[1]} row vector"
    return f"a {tshape[0]}x{tshape[1]} matrix"


def as_matrix(x):
    """View a tensor as 2-D (rows, cols): scalar -> (1,1), column vector (n,) -> (n,1)."""
    if x.ndim == 0:
        return x.reshape(1, 1)
    if x.ndim == 1:
        return x.reshape(x.shape[0], 1)
    return x


def from_matrix(x):
    """Inverse of :func:`as_matrix`: reshape a 2-D result to its canonical tensor shape."""
    return x.reshape(canonical_shape(x.shape))


class Context:
    """What evaluation needs from its surroundings. The engine subclasses it.

    ``n`` is the number of particle slots (None when there are no particles);
    ``per_particle`` is True while evaluating something that has a value per particle
    (a field equation, a field's initial value, a condition on particles).
    """

    def __init__(
        self,
        registry: Registry,
        dtype: Any = jnp.float32,
        n: int | None = None,
        per_particle: bool = False,
    ):
        self.registry = registry
        self.dtype = jnp.dtype(dtype)
        self.n = n
        self.per_particle = per_particle

    # --- symbols -------------------------------------------------------------------------
    def symbol(self, name: str, node: Name) -> Val:
        """The value of a symbol; subclasses look up fields, variables and constants first."""
        const = self.registry.constants.get(name)
        if const is not None:
            return Val(np.asarray(const.value, dtype=self.dtype))
        raise UnknownSymbolError(
            f"'{name}' is not defined{did_you_mean(name, self.known_names())}",
            start=node.span[0],
            end=node.span[1],
            hint=self.unknown_hint(name),
        )

    def known_names(self) -> set[str]:
        """Every symbol name that :meth:`symbol` resolves (for 'did you mean')."""
        return set(self.registry.constants)

    def unknown_hint(self, name: str) -> str | None:
        """Extra advice for an unknown symbol (subclasses say where to declare it)."""
        return None

    def previous(self, name: str, node: Name) -> Val:
        """The value of ``name`` before its most recent assignment (history level 1)."""
        raise SFLArgumentError(
            f"'{name}' has no history here: integrators that read the "
            "previous level (corrector, verlet_v) need a running scene",
            start=node.span[0],
            end=node.span[1],
        )

    def random_key(self) -> jax.Array:
        """A fresh PRNG key for one random call site."""
        raise SFLArgumentError("random numbers need a PRNG key; pass key=jax.random.key(seed)")

    def alive(self):
        """(N,) bool mask of live particle slots, or None when every slot is alive."""
        return None

    # --- helpers for implementations -----------------------------------------------------
    def per_particle_data(self, val: Val):
        """``val`` broadcast to ``(N,) + tshape``."""
        if val.per_particle:
            return val.data
        if self.n is None:
            raise ArgumentProblem("this needs particles, but there is no particle system")
        data = jnp.asarray(val.data, self.dtype)
        return jnp.broadcast_to(data, (self.n,) + tuple(data.shape))


def lift(fn: Callable, vals: Sequence[Val], host: Callable | None = None) -> Val:
    """Apply a single-particle tensor function to values, mapping over the particle axis.

    If every input is known before the run the result is too, computed eagerly: by ``host``
    (``fn``'s NumPy twin, see :class:`~sfl.registry.FunctionSpec`) where one is given, the
    inputs are single tensors of one floating dtype and it does not decline (return
    ``None``); otherwise by ``fn`` (one small XLA program per operation, shape and dtype).
    """
    per_particle = any(v.per_particle for v in vals)
    if host is not None and not per_particle and _host_ready(vals):
        out = _on_host(host, [v.data for v in vals])
        if out is not None:
            return Val(out)

    def call(*datas):
        if not per_particle:
            return fn(*datas)
        axes = tuple(0 if v.per_particle else None for v in vals)
        return jax.vmap(fn, in_axes=axes)(*datas)

    if all(v.static is not None for v in vals):
        with jax.ensure_compile_time_eval():
            out = call(*[jnp.asarray(v.data) for v in vals])
        return Val(np.asarray(out), per_particle)
    return Val(call(*[v.data for v in vals]), per_particle)


def _host_ready(vals: Sequence[Val]) -> bool:
    """Whether every value is a known NumPy array of one floating dtype (the host path)."""
    dtypes = {v.data.dtype for v in vals if isinstance(v.data, np.ndarray)}
    if len(dtypes) != 1 or any(v.static is None for v in vals):
        return False
    return bool(np.issubdtype(dtypes.pop(), np.floating))


def _subnormal(x: np.ndarray) -> bool:
    return bool(np.any((x != 0) & (np.abs(x) < np.finfo(x.dtype).tiny)))


def _on_host(host: Callable, datas: list[np.ndarray]) -> np.ndarray | None:
    """``host(*datas)`` as XLA would compute it, or None to leave it to XLA: XLA on the CPU
    flushes subnormal numbers to zero, NumPy does not, so a subnormal input or result goes
    to XLA; NumPy's floating-point warnings are silenced (XLA gives inf and nan silently)."""
    if any(_subnormal(d) for d in datas):
        return None
    with np.errstate(all="ignore"):
        out = host(*datas)
    if out is None:
        return None
    out = np.asarray(out)
    return None if _subnormal(out) else out


def _problem_to_error(problem: ArgumentProblem, call_span, arg_nodes) -> SFLError:
    span = call_span
    if problem.arg is not None and 0 <= problem.arg < len(arg_nodes):
        span = arg_nodes[problem.arg].span
    cls = SFLShapeError if problem.shape else SFLArgumentError
    return cls(problem.message, start=span[0], end=span[1])


def _evaluate_call(node: Call, ctx: Context) -> Val:
    registry = ctx.registry
    spec: FunctionSpec | None = registry.function(node.func)
    if spec is None:
        if node.func in registry.unsupported:
            raise UnknownFunctionError(
                f"'{node.func}' is not available in nauticle-jax",
                start=node.name_span[0],
                end=node.name_span[1],
                hint=registry.unsupported[node.func],
            )
        if node.func in registry.constants:
            raise SFLArgumentError(
                f"'{node.func}' is a built-in constant, not a function",
                start=node.name_span[0],
                end=node.name_span[1],
            )
        raise UnknownFunctionError(
            f"'{node.func}' is not an SFL function{did_you_mean(node.func, registry.functions)}",
            start=node.name_span[0],
            end=node.name_span[1],
            hint="'nauticle functions' lists every function with its arguments",
        )
    if len(node.args) not in spec.arity:
        raise SFLArgumentError(
            f"{spec.name} takes {spec.arity_text()} argument{'s' if spec.arity != (1,) else ''}"
            f" ({spec.signature}), got {len(node.args)}",
            start=node.span[0],
            end=node.span[1],
        )
    for i in spec.history_args:
        if not isinstance(node.args[i], Name):
            a = node.args[i]
            raise SFLArgumentError(
                f"argument {i + 1} of {spec.name} must be a field or variable name, because "
                f"{spec.name} reads its value before the last assignment",
                start=a.span[0],
                end=a.span[1],
            )
    args = [evaluate(a, ctx) for a in node.args]
    for i in spec.static_args:
        if i < len(args) and args[i].static is None:
            a = node.args[i]
            raise SFLArgumentError(
                f"argument {i + 1} of {spec.name} must be known before the run (it decides "
                "a kernel or a shape): use a literal, a built-in name or a constant",
                start=a.span[0],
                end=a.span[1],
            )
    try:
        if spec.kind == "elementwise":
            return lift(spec.impl, args, spec.host)
        return spec.impl(ctx, node, args)
    except ArgumentProblem as problem:
        raise _problem_to_error(problem, node.span, node.args) from None
    except SFLError as err:  # raised by the context (e.g. no PRNG key): point at the call
        if err.start is None:
            err.start, err.end = node.span
        raise


def _evaluate_operator(op: str, node: Node, operands: Sequence[Node], ctx: Context) -> Val:
    spec = ctx.registry.operators[op]
    args = [evaluate(a, ctx) for a in operands]
    try:
        return lift(spec.impl, args, spec.host)
    except ArgumentProblem as problem:
        span = getattr(node, "op_span", node.span)
        if problem.arg is not None:
            span = operands[problem.arg].span
        cls = SFLShapeError if problem.shape else SFLArgumentError
        raise cls(problem.message, start=span[0], end=span[1]) from None


def _evaluate_tensor(node: Tensor, ctx: Context) -> Val:
    rows = node.rows
    n_rows = len(rows)
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise SFLShapeError(
            "every row of a tensor literal needs the same number of ';'-separated columns",
            start=node.span[0],
            end=node.span[1],
        )
    n_cols = widths.pop()
    if n_rows > MAX_TENSOR or n_cols > MAX_TENSOR:
        raise SFLShapeError(
            f"tensors are at most {MAX_TENSOR}x{MAX_TENSOR}; this literal is {n_rows}x{n_cols}",
            start=node.span[0],
            end=node.span[1],
        )
    comps = [evaluate(c, ctx) for row in rows for c in row]
    nodes = [c for row in rows for c in row]
    for c, cn in zip(comps, nodes):
        if c.tshape != ():
            raise SFLShapeError(
                f"each component of a tensor literal with several components must be a scalar;"
                f" this one is {describe_shape(c.tshape)}",
                start=cn.span[0],
                end=cn.span[1],
            )
    shape = canonical_shape((n_rows, n_cols))

    def build(*xs):
        return jnp.stack([jnp.asarray(x) for x in xs]).reshape(shape)

    def build_host(*xs):
        return np.stack(xs).reshape(shape)

    return lift(build, comps, build_host)


def evaluate(node: Node, ctx: Context) -> Val:
    """Evaluate one syntax-tree node in ``ctx`` (at trace time) and return its value."""
    if isinstance(node, Number):
        return Val(np.asarray(node.value, dtype=ctx.dtype))
    if isinstance(node, Name):
        if ctx.registry.function(node.id) is not None and node.id not in ctx.known_names():
            raise SFLArgumentError(
                f"'{node.id}' is a function; call it as {node.id}(...)",
                start=node.span[0],
                end=node.span[1],
            )
        return ctx.symbol(node.id, node)
    if isinstance(node, Call):
        return _evaluate_call(node, ctx)
    if isinstance(node, BinOp):
        return _evaluate_operator(node.op, node, (node.left, node.right), ctx)
    if isinstance(node, Neg):
        return _evaluate_operator("neg", node, (node.operand,), ctx)
    if isinstance(node, Tensor):
        return _evaluate_tensor(node, ctx)
    raise TypeError(f"not an SFL node: {node!r}")


def evaluate_expression(expr: Expression, ctx: Context, where: str | None = None) -> Val:
    """Evaluate a parsed expression; errors get the source text and ``where`` attached."""
    try:
        return evaluate(expr.root, ctx)
    except SFLError as err:
        err.with_source(
            expr.text,
            err.start if err.start is not None else 0,
            err.end if err.end is not None else len(expr.text),
        )
        if where:
            err.located(where)
        raise
