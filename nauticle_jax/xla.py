"""Compiler options for the engine's jitted programs.

On the CPU, jaxlib 0.10's YNNPACK "library fusions" turn the engine's many small
reductions (a sum over 2 vector components, a sum over ~25 neighbours) into calls that are
about 3x slower than XLA's own loop fusions: the full Taylor-Green step ran at 1.16 us per
particle-step with them and 0.36 us without (benchmarks/tgv_throughput.py, float32,
L/dx = 100). :func:`jit` therefore compiles with those fusions switched off, where the
option exists; on other backends, or jaxlib versions without the option, it is plain
``jax.jit``.
"""

from __future__ import annotations

import functools

import jax

CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


@functools.cache
def compiler_options() -> dict | None:
    """The options this JAX accepts (probed once), or None."""
    if jax.default_backend() != "cpu":
        return None
    try:
        jax.jit(lambda x: x + 1, compiler_options=CPU_OPTIONS)(1.0)
    except Exception:  # an unknown option is a JaxRuntimeError at compile time
        return None
    return dict(CPU_OPTIONS)


def jit(fn, **kwargs):
    """``jax.jit`` with the engine's compiler options (see module docstring).

    Compiler options apply to top-level calls only: called from inside another trace (with
    traced arguments), the function is an ordinary nested ``jax.jit``.
    """
    fast = jax.jit(fn, compiler_options=compiler_options(), **kwargs)
    plain = jax.jit(fn, **kwargs)

    @functools.wraps(fn)
    def call(*args, **kw):
        leaves = jax.tree_util.tree_leaves((args, kw))
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return plain(*args, **kw)
        return fast(*args, **kw)

    call.lower = fast.lower
    return call
