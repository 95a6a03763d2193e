"""Interaction laws beyond SPH (features §1.10): ``kuramoto``, ``nbody`` and ``spring`` so far.

``kuramoto(theta, radius, kernel)`` = sum_j sin(theta_j - theta_i) W(d_ij, radius) over the
neighbours with d_ij <= radius (the original's ``d < radius + 1e-6``; the kernel is
evaluated with the same enlarged radius so that neighbours exactly at the radius count, as
the dissertation's eq. 6.11 asks). Natural frequency, coupling strength and the Shepard
normalisation (eq. 6.6) are written in the scene, e.g. with ``sph_S(1, 1, 1, kernel,
radius + 1e-6)`` for sum_j W_ij (self included).

``nbody(m, G[, eps])`` = sum_{j != i} G m_i m_j (x_j - x_i) / (d_ij^2 + eps^2)^(3/2), the
gravitational force on i over all pairs (no cell list, no periodic images, as the
original's ``pmNbody_operator``; ``eps`` is an optional Plummer softening, 0 gives the
original's formula).

``spring(v)`` = the force of the bonds of ``particle_system.springs`` on each particle:
for a bond (i, j) with direction e = (x_j - x_i)/d, the first end feels
k (d - L0) e + c ((v_j - v_i) . e) e and the second end the opposite (``pmSpring.cpp``).
"""

from __future__ import annotations

import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.registry import FunctionSpec, Registry

from .pairs import finish, neighbour_sum, pair, scalar_operand, select_kernel, source
from .requirements import AllPairs, Bonds, Neighbours


def kuramoto(ctx, call, args):
    """sum_j sin(theta_j - theta_i) W(d_ij, radius) over neighbours with d_ij <= radius."""
    theta, radius, kern = args
    src = source(ctx)
    if theta.tshape != ():
        raise ArgumentProblem("kuramoto needs a scalar phase per particle", arg=0)
    if radius.tshape != ():
        raise ArgumentProblem("the radius must be a scalar", arg=1)
    kernel = select_kernel(src, kern, 2)
    terms = src.kernel_terms(kernel, radius, call.args[1], inclusive=True)
    # sin(t_j - t_i) = sin t_j cos t_i - cos t_j sin t_i: N sines and cosines instead of N*K
    t = jnp.asarray(ctx.per_particle_data(theta), ctx.dtype)
    ws = src.weighted_sum(terms, jnp.sin(t))
    wc = src.weighted_sum(terms, jnp.cos(t))
    return finish(ctx, jnp.cos(t) * ws - jnp.sin(t) * wc)


def nbody(ctx, call, args):
    """sum_{j != i} G m_i m_j r_ji / (d^2 + eps^2)^(3/2) over all pairs: ``(N, d)`` forces."""
    m, g = args[0], args[1]
    eps = args[2] if len(args) > 2 else None
    src = source(ctx, AllPairs)
    for k, (val, what) in enumerate(((g, "the constant G"), (eps, "the softening"))):
        if val is not None and (val.per_particle or val.tshape != ()):
            raise ArgumentProblem(f"{what} must be one scalar for all particles", arg=k + 1)
    mass = scalar_operand(ctx, src, m, call.args[0], "the mass")
    r_ji, dist, valid = src.geometry()
    d2 = jnp.where(valid, jnp.sum(r_ji * r_ji, axis=-1), 1.0)  # no sqrt: finite gradients
    if eps is not None:
        d2 = d2 + jnp.asarray(eps.data, ctx.dtype) ** 2
    inv = jnp.where(valid, d2 ** (-1.5), 0.0)
    g_ij = jnp.asarray(g.data, ctx.dtype) * mass.i * mass.j * inv  # (N, N)
    contribution = pair(g_ij, (src.dim,)) * r_ji
    return finish(ctx, neighbour_sum(valid, contribution))


def spring(ctx, call, args):
    """The bonded spring-damper force on every particle: ``(N, d)``."""
    (v,) = args
    src = source(ctx, Bonds)
    dim = src.dim
    if not v.per_particle or v.tshape not in ((dim,), ()) or (v.tshape == () and dim != 1):
        raise ArgumentProblem(
            f"spring needs the velocity field, a {dim}-vector per particle", arg=0
        )
    vel = jnp.asarray(ctx.per_particle_data(v), ctx.dtype).reshape(-1, dim)
    r_ji, dist, valid = src.geometry()
    e = r_ji / dist[:, None]
    v_i, v_j = src.ends(vel)
    rate = jnp.sum((v_j - v_i) * e, axis=-1)
    data = src.data
    magnitude = data["strength"] * (dist - data["initial_length"]) + data["damping"] * rate
    force = jnp.where(valid[:, None], magnitude[:, None] * e, 0.0)
    return finish(ctx, src.scatter(force))


def register(reg: Registry) -> None:
    """Add the interaction laws to ``reg``."""
    reg.register(
        FunctionSpec(
            "kuramoto",
            (3,),
            kuramoto,
            "spatially coupled Kuramoto sum_j sin(theta_j - theta_i) W(d_ij, radius), d_ij <= radius",
            "interaction",
            "kuramoto(theta, radius, kernel)",
            kind="special",
            static_args=(2,),
            requires=(Neighbours(radius_arg=1, kernel_arg=2, inclusive=True),),
        )
    )
    reg.register(
        FunctionSpec(
            "nbody",
            (2, 3),
            nbody,
            "gravitational force sum_{j!=i} G m_i m_j (x_j - x_i)/(d^2 + eps^2)^(3/2), all pairs",
            "interaction",
            "nbody(m, G[, eps])",
            kind="special",
            requires=(AllPairs(),),
        )
    )
    reg.register(
        FunctionSpec(
            "spring",
            (1,),
            spring,
            "bonded spring-damper force k (d - L0) e + c ((v_j - v_i).e) e of "
            "particle_system.springs",
            "interaction",
            "spring(v)",
            kind="special",
            requires=(Bonds(),),
        )
    )
