"""SPH kernel functions: the 18 kernels of the original Nauticle, numbered and named as there.

A kernel is ``W(r, R)``: a radial weight of the distance ``r`` with *influence radius*
(support) ``R``. Both are lengths; ``W`` has units ``1/length**dim`` and integrates to 1
over its support. ``W`` and ``dW/dr`` are exactly 0 for ``r >= R`` (``r < R`` is inside).

Numbering: ``id = 3 * family_index + (dim - 1)``, families in this order:

====  =========  ==================  ===================================================
idx   family     names               W(q), scale length L, q = r / L
====  =========  ==================  ===================================================
0     tophat     Wp01110/20/30       1,                                L = R
1     linear     Wp11110/20/30       1 - q,                            L = R
2     quadratic  Wp22210/20/30       3/16 q^2 - 3/4 q + 3/4 (Johnson), L = h = R/2
3     cubic      Wp32210/20/30       M4 spline: 1 - 3/2 q^2 + 3/4 q^3 (q < 1),
                                     1/4 (2 - q)^3 (1 <= q < 2),       L = h = R/2
4     wendland   Wp52210/20/30       Wendland C2: (1 - q/2)^4 (2q + 1), L = h = R/2
5     gaussian   We21010/20/30       exp(-q^2),                        L = sigma = R/3
====  =========  ==================  ===================================================

Differences from the original C++ code, family by family:

* tophat, linear, quadratic, cubic, wendland: none. Same shape functions, same
  normalisation constants, same derivatives. (All kernels here are explicitly truncated
  at ``r >= R``; the original ``kernel_at`` had no support check and relied on the SPH
  operators only calling it for ``r < R``, where results are identical.)
* gaussian: deliberately changed. The original used sigma = R truncated at R (integral
  only ~0.63 in 3-D), a wrong 1-D normalisation (1/sqrt(2 pi sigma^2)) and a derivative
  missing a factor 2. Here sigma = R/3, the normalisation makes the *truncated* kernel
  integrate to exactly 1 in 1-D/2-D/3-D, and dW/dr is the exact derivative.

Values and derivatives are written analytically, broadcast elementwise over ``r`` and
``R`` of any shape, work under ``jit``/``vmap``/``grad`` (also w.r.t. ``R``), never divide
by ``r`` (finite at ``r = 0``) and keep the input dtype (float32 stays float32).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["Kernel", "KERNELS", "KERNEL_NAMES", "kernel_by_id", "kernel_by_name"]


class _Family(NamedTuple):
    """One kernel family: W(r, R) = norm[dim-1] / L**dim * shape(r / L), L = R / support."""

    name: str
    prefix: str  # first five characters of the original constant name
    support: float  # R / L: support radius in units of the scale length L
    norm: tuple[float, float, float]  # dimensionless normalisation for dim = 1, 2, 3
    shape: Callable  # f(q), q = r / L
    dshape: Callable  # df/dq


def _cubic(q):
    return jnp.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2.0 - q) ** 3)


def _dcubic(q):
    return jnp.where(q < 1.0, 0.75 * (3.0 * q**2 - 4.0 * q), -0.75 * (2.0 - q) ** 2)


# Gaussian, truncated at r = R = 3 sigma. The normalisation is chosen so the TRUNCATED
# kernel integrates to exactly 1 over r < R (the original's sigma = R kept only ~63 % of
# the mass in 3-D). With x = r / sigma running over [0, 3]:
#   1-D: int_{-R}^{R} exp(-r^2/s^2) dr           = sqrt(pi) s erf(3)
#   2-D: int 2 pi r exp(-r^2/s^2) dr             = pi s^2 (1 - exp(-9))
#   3-D: int 4 pi r^2 exp(-r^2/s^2) dr           = pi^1.5 s^3 (erf(3) - 6/sqrt(pi) exp(-9))
_ERF3, _EXP9 = math.erf(3.0), math.exp(-9.0)
_GAUSS_NORM = (
    1.0 / (math.sqrt(math.pi) * _ERF3),
    1.0 / (math.pi * (1.0 - _EXP9)),
    1.0 / (math.pi**1.5 * (_ERF3 - 6.0 / math.sqrt(math.pi) * _EXP9)),
)

_PI = math.pi
# The single kernel table, in id order (family index = position).
_FAMILIES: tuple[_Family, ...] = (
    _Family(
        "tophat",
        "Wp011",
        1.0,
        (1 / 2, 1 / _PI, 3 / (4 * _PI)),
        lambda q: jnp.ones_like(q),
        lambda q: jnp.zeros_like(q),
    ),
    _Family(
        "linear",
        "Wp111",
        1.0,
        (1.0, 3 / _PI, 3 / _PI),
        lambda q: 1.0 - q,
        lambda q: -jnp.ones_like(q),
    ),
    _Family(
        "quadratic",
        "Wp222",
        2.0,
        (1.0, 2 / _PI, 5 / (4 * _PI)),
        # 3/16 q^2 - 3/4 q + 3/4 == 3/16 (2 - q)^2, factored: no cancellation near q = 2.
        lambda q: 0.1875 * (2.0 - q) ** 2,
        lambda q: -0.375 * (2.0 - q),
    ),
    _Family("cubic", "Wp322", 2.0, (2 / 3, 10 / (7 * _PI), 1 / _PI), _cubic, _dcubic),
    _Family(
        "wendland",
        "Wp522",
        2.0,
        (3 / 4, 7 / (4 * _PI), 21 / (16 * _PI)),
        lambda q: (1.0 - 0.5 * q) ** 4 * (2.0 * q + 1.0),
        lambda q: -5.0 * q * (1.0 - 0.5 * q) ** 3,
    ),
    _Family(
        "gaussian",
        "We210",
        3.0,
        _GAUSS_NORM,
        lambda q: jnp.exp(-(q**2)),
        lambda q: -2.0 * q * jnp.exp(-(q**2)),
    ),
)
_FAMILY_BY_NAME = {f.name: f for f in _FAMILIES}


def _prepare(family: _Family, r, R):
    """Return (inside mask, safe q, scale length L) broadcast over r and R."""
    r, R = jnp.asarray(r), jnp.asarray(R)
    L = R / family.support
    inside = r < R
    # Safe operand: outside the support q is pinned to 0, so neither branch of the final
    # jnp.where can produce inf/NaN values or gradients (also for the cubic's outer piece).
    q = jnp.where(inside, r / L, 0.0)
    return inside, q, L


@dataclass(frozen=True)
class Kernel:
    """One SPH kernel W(r, R): radial weight of distance r with influence radius R.

    Attributes: ``name`` (original constant, e.g. ``"Wp52220"``), ``id`` (0..17, the
    original ``set_kernel_type`` index), ``family`` (``"tophat"``, ``"linear"``,
    ``"quadratic"``, ``"cubic"``, ``"wendland"`` or ``"gaussian"``) and ``dim`` (1, 2, 3).
    Hashable, so it can be a static argument of ``jax.jit``.
    """

    name: str
    id: int
    family: str
    dim: int

    def value(self, r, R):
        """W(r, R) in 1/length**dim; r, R lengths of any broadcastable shapes, 0 for r >= R."""
        fam = _FAMILY_BY_NAME[self.family]
        inside, q, L = _prepare(fam, r, R)
        w = fam.norm[self.dim - 1] * fam.shape(q) / L**self.dim
        return jnp.where(inside, w, 0.0)

    def derivative(self, r, R):
        """dW/dr(r, R) in 1/length**(dim+1), analytic; same shapes as ``value``, 0 for r >= R."""
        fam = _FAMILY_BY_NAME[self.family]
        inside, q, L = _prepare(fam, r, R)
        dw = fam.norm[self.dim - 1] * fam.dshape(q) / L ** (self.dim + 1)
        return jnp.where(inside, dw, 0.0)


KERNELS: tuple[Kernel, ...] = tuple(
    Kernel(name=f"{fam.prefix}{dim}0", id=3 * i + dim - 1, family=fam.name, dim=dim)
    for i, fam in enumerate(_FAMILIES)
    for dim in (1, 2, 3)
)
"""All 18 kernels, ordered by id."""

KERNEL_NAMES: dict[str, int] = {k.name: k.id for k in KERNELS}
"""Original constant name -> kernel id."""


def kernel_by_id(kernel_id: int) -> Kernel:
    """Kernel with the given id (0..17); raises ValueError otherwise."""
    try:
        idx = None if isinstance(kernel_id, bool) else operator.index(kernel_id)
    except TypeError:
        idx = None
    if idx is None or not 0 <= idx < len(KERNELS):
        raise ValueError(
            f"kernel id must be an integer in 0..{len(KERNELS) - 1}, got {kernel_id!r}"
        )
    return KERNELS[idx]


def kernel_by_name(name: str) -> Kernel:
    """Kernel with the given original name (e.g. ``"Wp32220"``); raises ValueError otherwise."""
    if name not in KERNEL_NAMES:
        raise ValueError(f"unknown kernel name {name!r}; valid names: {', '.join(KERNEL_NAMES)}")
    return KERNELS[KERNEL_NAMES[name]]
