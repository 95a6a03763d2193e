"""Global reductions over particles: fmin, fmax, fsum, fmean (features §1.8).

Each call site computes its own result (the original shares one static result between all
reductions, which is wrong with two in one equation). Dead particle slots are ignored.
"""

from __future__ import annotations

import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.evaluator import Val, describe_shape
from sfl.registry import FunctionSpec, Registry


def _per_particle(ctx, val: Val):
    if ctx.n is None and not val.per_particle:
        raise ArgumentProblem("a reduction over particles needs particles")
    return ctx.per_particle_data(val)


def _mask(ctx, data):
    alive = ctx.alive()
    if alive is None:
        return None
    return alive.reshape((alive.shape[0],) + (1,) * (data.ndim - 1))


def _scalar_only(name, val):
    if val.tshape != ():
        raise ArgumentProblem(
            f"{name} needs a scalar per particle, not "
            f"{describe_shape(val.tshape)} (apply magnitude() or elem() first)"
        )


def fmin(ctx, call, args):
    """Minimum over live particles of a scalar per-particle expression."""
    _scalar_only("fmin", args[0])
    data = _per_particle(ctx, args[0])
    mask = _mask(ctx, data)
    if mask is not None:
        data = jnp.where(mask, data, jnp.inf)
    return Val(jnp.min(data, axis=0))


def fmax(ctx, call, args):
    """Maximum over live particles of a scalar per-particle expression."""
    _scalar_only("fmax", args[0])
    data = _per_particle(ctx, args[0])
    mask = _mask(ctx, data)
    if mask is not None:
        data = jnp.where(mask, data, -jnp.inf)
    return Val(jnp.max(data, axis=0))


def fsum(ctx, call, args):
    """Sum over live particles (any tensor shape)."""
    data = _per_particle(ctx, args[0])
    mask = _mask(ctx, data)
    if mask is not None:
        data = jnp.where(mask, data, jnp.zeros_like(data))
    return Val(jnp.sum(data, axis=0))


def fmean(ctx, call, args):
    """Arithmetic mean over live particles (any tensor shape)."""
    data = _per_particle(ctx, args[0])
    mask = _mask(ctx, data)
    if mask is None:
        return Val(jnp.mean(data, axis=0))
    total = jnp.sum(jnp.where(mask, data, jnp.zeros_like(data)), axis=0)
    return Val(total / jnp.maximum(jnp.sum(mask), 1).astype(data.dtype))


def register(reg: Registry) -> None:
    """Add fmin, fmax, fsum and fmean to ``reg``."""
    for name, fn, doc in [
        ("fmin", fmin, "minimum over particles (scalar field)"),
        ("fmax", fmax, "maximum over particles (scalar field)"),
        ("fsum", fsum, "sum over particles"),
        ("fmean", fmean, "mean over particles"),
    ]:
        reg.register(
            FunctionSpec(name, (1,), fn, doc, "reduction", f"{name}(expr)", kind="special")
        )
