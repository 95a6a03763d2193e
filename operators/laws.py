"""Interaction laws beyond SPH (features §1.10). Only ``kuramoto`` is provided so far.

``kuramoto(theta, radius, kernel)`` = sum_j sin(theta_j - theta_i) W(d_ij, radius) over the
neighbours with d_ij <= radius (the original's ``d < radius + 1e-6``; the kernel is
evaluated with the same enlarged radius so that neighbours exactly at the radius count, as
the dissertation's eq. 6.11 asks). Natural frequency, coupling strength and the Shepard
normalisation (eq. 6.6) are written in the scene, e.g. with ``sph_S(1, 1, 1, kernel,
radius + 1e-6)`` for sum_j W_ij (self included).
"""

from __future__ import annotations

import jax.numpy as jnp

from sfl.errors import ArgumentProblem
from sfl.registry import FunctionSpec, Registry

from .pairs import finish, select_kernel, source
from .requirements import Neighbours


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
