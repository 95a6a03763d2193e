"""Probes: a field interpolated at a point that is not a particle (issue "free surfaces").

``probe(f, point, radius, kernel)`` is one value for the scene: the kernel interpolation of
the per-particle field ``f`` at ``point`` (a position), over the living particles closer
than ``radius``, with weights ``w_j = W(|x_j - point|, radius)``:

* moving least squares of first order: fit ``f ~ a + b . (x - point)`` minimising
  ``sum_j w_j (f_j - a - b . (x_j - point))^2`` and return ``a``. The fit reproduces linear
  fields exactly wherever the particles around the point are not all on a line (a plane in
  3-D), and it is the Shepard-normalised interpolation ``sum_j w_j f_j / sum_j w_j`` plus a
  first-order correction of its bias near boundaries and free surfaces;
* where the weighted moment matrix is singular (fewer than d + 1 particles, or all of them
  on a line) the Shepard value itself;
* NaN where no living particle is within the radius (a probe outside the fluid).

It reads the particles through the ``QueryPoints`` provider and may be used in equations,
conditions and ``output:`` series (a time series of a probe is an output whose data is a
``probe``; several points: ``probe(p, P1, R, W)|probe(p, P2, R, W)``).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.evaluator import Val
from sfl.registry import FunctionSpec, Registry

from .pairs import select_kernel, source
from .requirements import QueryPoints

SINGULAR = 1e-8  # smallest eigenvalue of the normalised moment matrix that counts as regular


def singular_below(dtype) -> float:
    """The regularity threshold in ``dtype``: ``SINGULAR`` in float64, scaled as sqrt(eps)
    (2.3e-4 in float32, where the moments' and eigvalsh's round-off, ~1e-7, would otherwise
    pass a singular matrix, e.g. of particles on a line, as regular)."""
    eps = float(jnp.finfo(dtype).eps)
    return SINGULAR * math.sqrt(eps / float(jnp.finfo(jnp.float64).eps))


def probe(ctx, call, args):
    """The value of field ``f`` at ``point`` (see module docstring): shape ``f``'s tensor."""
    f, point, radius, kern = args
    src = source(ctx, QueryPoints)
    dim, dtype = src.dim, ctx.dtype
    if not f.per_particle:
        raise ArgumentProblem("probe interpolates a field: one value per particle", arg=0)
    if point.per_particle or point.tshape not in ((dim,), () if dim == 1 else (dim,)):
        raise ArgumentProblem(
            f"the probe point must be one {dim}-D position for the whole scene", arg=1
        )
    if radius.per_particle or radius.tshape != ():
        raise ArgumentProblem("the probe radius must be one scalar for the scene", arg=2)
    if radius.static is not None and not float(radius.static.reshape(-1)[0]) > 0:
        raise ArgumentProblem(
            f"the probe radius must be positive, got {float(radius.static.reshape(-1)[0]):g}",
            arg=2,
        )
    kernel = select_kernel(src, kern, 3)
    q = jnp.asarray(point.data, dtype).reshape(dim)
    big_r = jnp.asarray(radius.data, dtype)
    dx, valid = src.offsets(q)  # (N, d)
    d2 = jnp.sum(dx * dx, axis=-1)
    inside = valid & (d2 < big_r * big_r)
    # sqrt only of positive numbers: a probe exactly at a particle keeps finite gradients
    dist = jnp.where(d2 > 0, jnp.sqrt(jnp.where(d2 > 0, d2, 1.0)), 0.0)
    w = jnp.where(inside, kernel.value(dist, big_r), 0.0)  # (N,)
    values = jnp.asarray(ctx.per_particle_data(f), dtype)
    # values outside the radius (or of dead slots) never enter: 0 * inf would be NaN
    flat = jnp.where(inside[:, None], values.reshape(values.shape[0], -1), 0.0)  # (N, T)
    total = jnp.sum(w)
    found = total > 0
    safe_total = jnp.where(found, total, 1.0)
    shepard = (w @ flat) / safe_total  # (T,)
    basis = jnp.concatenate([jnp.ones_like(dx[:, :1]), dx / big_r], axis=1)  # (N, d+1)
    moments = (basis * w[:, None]).T @ basis / safe_total  # (d+1, d+1), normalised
    rhs = (basis * w[:, None]).T @ flat / safe_total  # (d+1, T)
    regular = jnp.linalg.eigvalsh(moments)[0] > singular_below(dtype)
    eye = jnp.eye(dim + 1, dtype=dtype)
    fit = jnp.linalg.solve(jnp.where(regular, moments, eye), rhs)[0]
    out = jnp.where(regular, fit, shepard)
    out = jnp.where(found, out, jnp.nan)
    return Val(out.reshape(f.tshape), False)


def register(reg: Registry) -> None:
    """Add the probe functions to ``reg``."""
    reg.register(
        FunctionSpec(
            "probe",
            (4,),
            probe,
            "field f interpolated at a point (first-order moving least squares over the "
            "particles within radius; Shepard where that is singular; NaN with none)",
            "probe",
            "probe(f, point, radius, kernel)",
            kind="special",
            static_args=(3,),
            requires=(QueryPoints(),),
        )
    )
