"""Tensor functions on single tensors of at most 3 x 3 (features §1.6).

Closed forms are used for determinants and inverses (exact, cheap under vmap, no LAPACK
call per particle). The eigen-functions are defined for symmetric matrices (the original's
19 unshifted QR iterations approximate the same eigenvectors); see the README's list of
deliberate differences.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sfl.errors import ArgumentProblem
from sfl.evaluator import as_matrix, describe_shape, from_matrix
from sfl.registry import FunctionSpec, Registry


def _square(name: str, m, arg: int = 0):
    mm = as_matrix(m)
    if mm.shape[0] != mm.shape[1]:
        raise ArgumentProblem(
            f"{name} needs a square matrix, not {describe_shape(m.shape)}", arg=arg
        )
    return mm


def _concrete(x):
    try:
        return float(x)
    except (jax.errors.ConcretizationTypeError, TypeError):
        return None


def magnitude(x):
    """Euclidean norm of a vector, |x| of a scalar, Frobenius norm of a matrix.

    Its derivative at ``x = 0`` is 0 (a subgradient) instead of sqrt's 0/0, so that a
    gradient or a tangent through a state at rest stays finite: ``magnitude(v)*v`` (bed
    friction, drag) is differentiable at ``v = 0`` with derivative 0, as it should be.
    """
    s = jnp.sum(x * x)
    positive = s > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, s, 1.0)), 0.0)


def elem(t, row, col):
    """Element ``t[row*cols + col]`` of the row-major flattening (0-based), as a scalar."""
    cols = as_matrix(t).shape[1]
    r, c = jnp.round(row.reshape(-1)[0]), jnp.round(col.reshape(-1)[0])
    cr, cc = _concrete(r), _concrete(c)
    if cr is not None and cc is not None:
        if not (np.isfinite(cr) and np.isfinite(cc)):
            raise ArgumentProblem(f"elem index ({cr:g}, {cc:g}) is not a finite number")
        flat = int(cr) * cols + int(cc)
        if not 0 <= flat < t.size or cr < 0 or cc < 0:
            raise ArgumentProblem(
                f"elem index ({int(cr)}, {int(cc)}) is outside {describe_shape(t.shape)}"
            )
        return t.reshape(-1)[flat]
    flat = (r * cols + c).astype(jnp.int32)
    return t.reshape(-1)[jnp.clip(flat, 0, t.size - 1)]


def transpose(m):
    """Transpose; a column vector becomes a row vector and back."""
    return from_matrix(as_matrix(m).T)


def trace(m):
    """Sum of the diagonal of a square matrix (a scalar)."""
    return jnp.trace(_square("trace", m))


def _det(mm):
    n = mm.shape[0]
    if n == 1:
        return mm[0, 0]
    if n == 2:
        return mm[0, 0] * mm[1, 1] - mm[0, 1] * mm[1, 0]
    return (
        mm[0, 0] * (mm[1, 1] * mm[2, 2] - mm[1, 2] * mm[2, 1])
        - mm[0, 1] * (mm[1, 0] * mm[2, 2] - mm[1, 2] * mm[2, 0])
        + mm[0, 2] * (mm[1, 0] * mm[2, 1] - mm[1, 1] * mm[2, 0])
    )


def determinant(m):
    """Determinant of a square matrix (closed form)."""
    return _det(_square("determinant", m))


def _adjugate(mm):
    n = mm.shape[0]
    if n == 1:
        return jnp.ones_like(mm)
    if n == 2:
        return jnp.array([[mm[1, 1], -mm[0, 1]], [-mm[1, 0], mm[0, 0]]])
    cof = [[None] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(3):
            rows = [r for r in range(3) if r != i]
            cols = [c for c in range(3) if c != j]
            minor = (
                mm[rows[0], cols[0]] * mm[rows[1], cols[1]]
                - mm[rows[0], cols[1]] * mm[rows[1], cols[0]]
            )
            cof[i][j] = minor if (i + j) % 2 == 0 else -minor
    return jnp.array(cof).T


def inverse(m):
    """Inverse of a square matrix: adjugate / determinant (no singularity check, as the original)."""
    mm = _square("inverse", m)
    return from_matrix(_adjugate(mm) / _det(mm))


def identity(n):
    """The n x n identity matrix (n known before the run, 1 <= n <= 3)."""
    k = _concrete(n)
    if k is None or not 1 <= k <= 3 or k != int(k):  # range first: int() fails on inf/nan
        raise ArgumentProblem("identity(n) needs n = 1, 2 or 3, known before the run", arg=0)
    return from_matrix(jnp.eye(int(k), dtype=n.dtype))


def cross(a, b):
    """Cross product of two 3-vectors."""
    if a.shape != (3,) or b.shape != (3,):
        raise ArgumentProblem(
            f"cross needs two 3-vectors, not {describe_shape(a.shape)} and "
            f"{describe_shape(b.shape)}"
        )
    return jnp.cross(a, b)


def _gram_schmidt(mm):
    n = mm.shape[0]
    qs = []
    r = [[jnp.zeros((), mm.dtype)] * n for _ in range(n)]
    for k in range(n):
        v = mm[:, k]
        for j, q in enumerate(qs):
            r[j][k] = q @ mm[:, k]
            v = v - r[j][k] * q
        norm = jnp.sqrt(v @ v)
        r[k][k] = norm
        qs.append(v / norm)
    return jnp.stack(qs, axis=1), jnp.array(r)


def de_q(m):
    """Q of the Gram-Schmidt QR decomposition (R has a non-negative diagonal)."""
    return from_matrix(_gram_schmidt(_square("deQ", m))[0])


def de_r(m):
    """R of the Gram-Schmidt QR decomposition (upper triangular, non-negative diagonal)."""
    return from_matrix(_gram_schmidt(_square("deR", m))[1])


def _sym_eig(name, m):
    mm = _square(name, m)
    sym = 0.5 * (mm + mm.T)
    lam, u = jnp.linalg.eigh(sym)
    order = jnp.argsort(-jnp.abs(lam))
    lam, u = lam[order], u[:, order]
    sign = jnp.where(jnp.sum(u, axis=0) < 0, -1.0, 1.0).astype(u.dtype)
    return mm, lam, u * sign[None, :]


def eigsys(m):
    """Orthonormal eigenvectors (columns) of a symmetric matrix, by decreasing |eigenvalue|."""
    return from_matrix(_sym_eig("eigsys", m)[2])


def eigval(m):
    """U^T M U with U = eigsys(M): the (diagonal) eigenvalue matrix of a symmetric matrix."""
    mm, _, u = _sym_eig("eigval", m)
    return from_matrix(u.T @ mm @ u)


def logm(m):
    """Matrix logarithm of a symmetric positive-definite matrix (log of a scalar)."""
    if m.ndim == 0:
        return jnp.log(m)
    _, lam, u = _sym_eig("logm", m)
    return from_matrix((u * jnp.log(lam)[None, :]) @ u.T)


TABLE: list[tuple[str, int, Callable[..., Any], str, str, tuple[int, ...]]] = [
    (
        "magnitude",
        1,
        magnitude,
        "norm of a vector, |x| of a scalar, Frobenius norm of a matrix",
        "magnitude(v)",
        (),
    ),
    (
        "elem",
        3,
        elem,
        "element T[row*cols+col] of the row-major flattening (0-based)",
        "elem(T, row, col)",
        (),
    ),
    ("transpose", 1, transpose, "transpose (column <-> row vector)", "transpose(M)", ()),
    ("trace", 1, trace, "trace of a square matrix", "trace(M)", ()),
    ("determinant", 1, determinant, "determinant of a square matrix", "determinant(M)", ()),
    ("inverse", 1, inverse, "inverse of a square matrix (adjugate/determinant)", "inverse(M)", ()),
    (
        "identity",
        1,
        identity,
        "n x n identity matrix (n known before the run)",
        "identity(n)",
        (0,),
    ),
    ("cross", 2, cross, "cross product of two 3-vectors", "cross(a, b)", ()),
    ("deQ", 1, de_q, "Q of the Gram-Schmidt QR decomposition", "deQ(M)", ()),
    ("deR", 1, de_r, "R of the Gram-Schmidt QR decomposition", "deR(M)", ()),
    ("eigsys", 1, eigsys, "eigenvector matrix of a symmetric matrix", "eigsys(M)", ()),
    (
        "eigval",
        1,
        eigval,
        "diagonal eigenvalue matrix U^T M U of a symmetric matrix",
        "eigval(M)",
        (),
    ),
    ("logm", 1, logm, "matrix logarithm of a symmetric positive-definite matrix", "logm(M)", ()),
]


def register(reg: Registry) -> None:
    """Add the tensor functions to ``reg``."""
    for name, arity, fn, doc, sig, static in TABLE:
        reg.register(FunctionSpec(name, (arity,), fn, doc, "tensor", sig, static_args=static))
