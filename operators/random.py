"""Random numbers from an explicit PRNG key (features §1.6, made reproducible).

The original shares one unseeded static engine between threads; here every call site draws
from a key carried in the state (split once per step), so a run is reproducible from its
seed and independent of the number of threads. In a field equation each particle gets its
own draw; in a variable equation the call gives one value.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.evaluator import Val, describe_shape
from sfl.registry import FunctionSpec, Registry


def _draw(ctx, args, sample):
    a, b = args
    if a.tshape != b.tshape:
        raise ArgumentProblem(
            f"both arguments need the same shape, not {describe_shape(a.tshape)}"
            f" and {describe_shape(b.tshape)}"
        )
    per_particle = ctx.per_particle or a.per_particle or b.per_particle
    shape = ((ctx.n,) if per_particle else ()) + a.tshape
    x = sample(ctx.random_key(), shape, ctx.dtype)
    pa = ctx.per_particle_data(a) if per_particle else jnp.asarray(a.data, ctx.dtype)
    pb = ctx.per_particle_data(b) if per_particle else jnp.asarray(b.data, ctx.dtype)
    return pa, pb, x, per_particle


def uniform(ctx, call, args):
    """Uniform on [lo, hi) element-wise; 0 where lo >= hi (as the original)."""
    lo, hi, u, pp = _draw(ctx, args, lambda k, s, d: jax.random.uniform(k, s, d))
    return Val(jnp.where(lo < hi, lo + (hi - lo) * u, jnp.zeros_like(u)), pp)


def normal(ctx, call, args):
    """Normal with the given mean and standard deviation, element-wise."""
    mean, std, z, pp = _draw(ctx, args, lambda k, s, d: jax.random.normal(k, s, d))
    return Val(mean + std * z, pp)


def lognormal(ctx, call, args):
    """exp(N(m, s)): log-normal whose logarithm has mean m and deviation s (as std::lognormal)."""
    m, s, z, pp = _draw(ctx, args, lambda k, s_, d: jax.random.normal(k, s_, d))
    return Val(jnp.exp(m + s * z), pp)


def register(reg: Registry) -> None:
    """Add rand, urand, nrand and lnrand to ``reg``."""
    for name, fn, doc, sig in [
        ("rand", uniform, "uniform random number in [lo, hi) (0 if lo >= hi)", "rand(lo, hi)"),
        ("urand", uniform, "same as rand", "urand(lo, hi)"),
        ("nrand", normal, "normal random number", "nrand(mean, std)"),
        ("lnrand", lognormal, "log-normal random number exp(N(m, s))", "lnrand(m, s)"),
    ]:
        reg.register(FunctionSpec(name, (2,), fn, doc, "random", sig, kind="special", random=True))
