"""Every SFL function and operator against NumPy, in float64 and float32, on every shape.

The registry is the source of truth: each registered name must have a NumPy reference here
(``CASES``) or a dedicated test (``SPECIAL``), so adding a function without a test fails
``test_every_registered_name_is_tested``.

Tensor shapes follow the language: ``()`` scalar, ``(n,)`` column vector, ``(1, n)`` row
vector, ``(r, c)`` matrix, at most 3 x 3.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import numpy as np
import pytest

import operators
import sfl
from operators.requirements import pair_requirements

REG = operators.REGISTRY
ALL_SHAPES = [(), (2,), (3,), (1, 3), (2, 2), (3, 3), (2, 3)]  # scalar, vectors, row, matrices
SQUARE = [(), (2, 2), (3, 3)]
TOL = {np.float64: (1e-12, 1e-12), np.float32: (1e-5, 1e-5)}
DTYPES = [np.float64, np.float32]
DTYPE_IDS = ["f64", "f32"]
N_PARTICLES = 3


# --- helpers ---------------------------------------------------------------------------------


def as_matrix(x):
    x = np.asarray(x)
    return x.reshape(1, 1) if x.ndim == 0 else x.reshape(-1, 1) if x.ndim == 1 else x


def canonical(m):
    """(r, 1) -> (r,), (1, 1) -> (): the language's canonical tensor shapes."""
    m = np.asarray(m)
    r, c = m.shape
    if (r, c) == (1, 1):
        return m.reshape(())
    if c == 1:
        return m.reshape(r)
    return m


def rnd(rng, shape, lo=-2.0, hi=2.0):
    return np.asarray(rng.uniform(lo, hi, size=shape), dtype=np.float64)


def rnd_nz(rng, shape, lo=0.3, hi=2.0):
    """Random values with lo <= |x| <= hi and a random sign (away from zero)."""
    mag = rng.uniform(lo, hi, size=shape)
    return np.asarray(mag * rng.choice([-1.0, 1.0], size=shape), dtype=np.float64)


def pick(rng, shape, values):
    return np.asarray(rng.choice(values, size=shape), dtype=np.float64)


def well_conditioned(rng, shape):
    if shape == ():
        return rnd_nz(rng, (), 0.5, 2.0)
    n = shape[0]
    return rnd(rng, shape, -1.0, 1.0) + 2.5 * np.eye(n)


def random_orthogonal(rng, n):
    q, r = np.linalg.qr(rng.normal(size=(n, n)))
    return q * np.sign(np.diag(r))


def symmetric(rng, shape, positive=False):
    """A well-conditioned symmetric matrix for the eigen-functions.

    Eigenvalues 3.1, (-)1.7, 0.6 (+-10 %): |lambda| distinct, gaps >= 0.87, so float32
    eigenpairs are good to a few eps ||M|| / gap ~ 1e-6. Eigenvector column sums are kept
    >= 0.05 in magnitude, so that eigsys's sign convention (column sum >= 0) is not decided
    by round-off.
    """
    if shape == ():
        return rnd(rng, (), 0.5, 3.0) if positive else rnd_nz(rng, (), 0.5, 3.0)
    n = shape[0]
    base = np.array([3.1, 1.7, 0.6][:n]) if positive else np.array([3.1, -1.7, 0.6][:n])
    lam = base * rng.uniform(0.9, 1.1, size=n)
    q = random_orthogonal(rng, n)
    while np.abs(q.sum(axis=0)).min() < 0.05:
        q = random_orthogonal(rng, n)
    m = (q * lam) @ q.T
    return 0.5 * (m + m.T)


def sym_eig_sorted(m):
    """eigh, ordered by decreasing |eigenvalue|, columns signed so that their sum is >= 0."""
    lam, u = np.linalg.eigh(as_matrix(m))
    order = np.argsort(-np.abs(lam))
    lam, u = lam[order], u[:, order]
    u = u * np.where(u.sum(axis=0) < 0, -1.0, 1.0)
    return lam, u


def qr_positive(m):
    q, r = np.linalg.qr(as_matrix(m))
    d = np.where(np.diag(r) < 0, -1.0, 1.0)
    return q * d, d[:, None] * r


def run(text, dtype, **symbols):
    return np.asarray(sfl.evaluate(text, dtype=dtype, **symbols))


@dataclass
class Case:
    """``text`` evaluated with ``symbols`` must equal ``ref(**symbols)``.

    ``exact_dtype``: compute the reference in the evaluation dtype (for discontinuous
    functions such as floor); otherwise it is computed in float64 from the rounded inputs.
    ``static``: symbols that must stay global (known before the run) in the per-particle test.
    """

    text: str
    symbols: dict
    ref: Callable
    tol: float = 1.0
    exact_dtype: bool = False
    static: tuple = ()
    atol: dict = field(default_factory=dict)

    @property
    def id(self):
        shapes = ",".join("x".join(map(str, v.shape)) or "s" for v in self.symbols.values())
        return f"{self.text}[{shapes}]"


def reference(case, dtype, symbols=None):
    symbols = case.symbols if symbols is None else symbols
    cast = {k: np.asarray(v, dtype) for k, v in symbols.items()}
    if not case.exact_dtype:
        cast = {k: v.astype(np.float64) for k, v in cast.items()}
    return np.asarray(case.ref(**cast))


def assert_matches(out, ref, dtype, case):
    rtol, atol = TOL[dtype]
    rtol, atol = rtol * case.tol, case.atol.get(dtype, atol * case.tol)
    assert out.dtype == dtype, (case.text, out.dtype)
    assert out.shape == ref.shape, (case.text, out.shape, ref.shape)
    np.testing.assert_allclose(out, ref.astype(np.float64), rtol=rtol, atol=atol, err_msg=case.id)


# --- the reference table ------------------------------------------------------------------------

EPS = 1e-6  # the original adds this before floor and trunc

UNARY = {
    "sin": (np.sin, lambda r, s: rnd(r, s, -4, 4)),
    "cos": (np.cos, lambda r, s: rnd(r, s, -4, 4)),
    "tan": (np.tan, lambda r, s: rnd(r, s, -1.3, 1.3)),
    "cot": (lambda x: 1.0 / np.tan(x), lambda r, s: rnd_nz(r, s, 0.2, 1.4)),
    "asin": (np.arcsin, lambda r, s: rnd(r, s, -0.99, 0.99)),
    "acos": (np.arccos, lambda r, s: rnd(r, s, -0.99, 0.99)),
    "atan": (np.arctan, lambda r, s: rnd(r, s, -5, 5)),
    "acot": (lambda x: np.arctan(1.0 / x), lambda r, s: rnd_nz(r, s, 0.2, 5.0)),
    "sinh": (np.sinh, lambda r, s: rnd(r, s, -3, 3)),
    "cosh": (np.cosh, lambda r, s: rnd(r, s, -3, 3)),
    "tanh": (np.tanh, lambda r, s: rnd(r, s, -3, 3)),
    "coth": (lambda x: 1.0 / np.tanh(x), lambda r, s: rnd_nz(r, s, 0.2, 3.0)),
    "exp": (np.exp, lambda r, s: rnd(r, s, -5, 5)),
    "log": (np.log, lambda r, s: rnd(r, s, 0.01, 10)),
    "sqrt": (np.sqrt, lambda r, s: rnd(r, s, 0.0, 10)),
    "abs": (np.abs, lambda r, s: rnd(r, s, -3, 3)),
    "sgn": (np.sign, lambda r, s: pick(r, s, [-2.5, -1e-300, 0.0, 0.7, 3.0])),
    "floor": (lambda x: np.floor(x + EPS), lambda r, s: rnd(r, s, -5, 5)),
    "trunc": (lambda x: np.trunc(x + EPS), lambda r, s: rnd(r, s, -5, 5)),
}
EXACT_UNARY = {"sgn", "floor", "trunc", "abs"}


def unary_cases(name):
    fn, gen = UNARY[name]

    def make(rng):
        return [
            Case(f"{name}(x)", {"x": gen(rng, s)}, lambda x: fn(x), exact_dtype=name in EXACT_UNARY)
            for s in ALL_SHAPES
        ]

    return make


def mod_ref(a, b):
    return a - np.floor(a / b) * b


BINARY_SAME_SHAPE = {
    # name: (text, reference, generator of b, exact)
    "atan2": ("atan2(a, b)", np.arctan2, lambda r, s: rnd(r, s, -2, 2), False),
    "min": ("min(a, b)", np.minimum, lambda r, s: rnd(r, s, -2, 2), True),
    "max": ("max(a, b)", np.maximum, lambda r, s: rnd(r, s, -2, 2), True),
    "mod": ("mod(a, b)", mod_ref, lambda r, s: rnd_nz(r, s, 0.5, 3.0), True),
    "+": ("a + b", np.add, lambda r, s: rnd(r, s, -2, 2), False),
    "-": ("a - b", np.subtract, lambda r, s: rnd(r, s, -2, 2), False),
    ":": ("a : b", np.multiply, lambda r, s: rnd(r, s, -2, 2), False),
    "%": ("a % b", np.divide, lambda r, s: rnd_nz(r, s, 0.3, 2.0), False),
}


def binary_cases(name):
    text, fn, gen_b, exact = BINARY_SAME_SHAPE[name]

    def make(rng):
        out = []
        for s in ALL_SHAPES:
            a = rnd(rng, s, -5, 5) if name == "mod" else rnd(rng, s, -2, 2)
            out.append(
                Case(text, {"a": a, "b": gen_b(rng, s)}, lambda a, b: fn(a, b), exact_dtype=exact)
            )
        if name in ("min", "max"):  # ties
            out.append(
                Case(
                    text,
                    {"a": np.array([1.0, -2.0]), "b": np.array([1.0, 3.0])},
                    lambda a, b: fn(a, b),
                )
            )
        return out

    return make


def matmul_ref(a, b):
    if a.ndim == 0 or b.ndim == 0:
        return a * b
    return canonical(as_matrix(a) @ as_matrix(b))


def mul_cases(rng):
    out = []
    for s in ALL_SHAPES:
        out.append(Case("a * b", {"a": rnd(rng, ()), "b": rnd(rng, s)}, matmul_ref))
        out.append(Case("a * b", {"a": rnd(rng, s), "b": rnd(rng, ())}, matmul_ref))
    for sa in ALL_SHAPES[1:]:
        for sb in ALL_SHAPES[1:]:
            if as_matrix(np.zeros(sa)).shape[1] == as_matrix(np.zeros(sb)).shape[0]:
                out.append(Case("a * b", {"a": rnd(rng, sa), "b": rnd(rng, sb)}, matmul_ref))
    return out


def div_cases(rng):
    return [
        Case("a / b", {"a": rnd(rng, s), "b": rnd_nz(rng, ())}, lambda a, b: a / b)
        for s in ALL_SHAPES
    ]


def pow_cases(rng):
    out = [
        Case(
            "a ^ b",
            {"a": rnd(rng, (), 0.1, 3.0), "b": rnd(rng, (), -2.0, 2.0)},
            lambda a, b: np.power(a, b),
        )
        for _ in range(4)
    ]
    out.append(
        Case("a ^ b", {"a": np.array(-1.7), "b": np.array(3.0)}, lambda a, b: np.power(a, b))
    )
    out.append(
        Case("a ^ b", {"a": np.array(-1.7), "b": np.array(-2.0)}, lambda a, b: np.power(a, b))
    )
    out.append(Case("a ^ b", {"a": np.array(0.0), "b": np.array(0.0)}, lambda a, b: np.power(a, b)))
    for s in SQUARE[1:]:
        for k in range(5):
            out.append(
                Case(
                    "a ^ k",
                    {"a": rnd(rng, s, -1.0, 1.0), "k": np.array(float(k))},
                    lambda a, k: np.linalg.matrix_power(a, int(k)),
                    static=("k",),
                )
            )
    return out


def neg_cases(rng):
    return [Case("-a", {"a": rnd(rng, s)}, lambda a: -a) for s in ALL_SHAPES]


def magnitude_cases(rng):
    return [
        Case("magnitude(x)", {"x": rnd(rng, s)}, lambda x: np.linalg.norm(x.ravel()))
        for s in ALL_SHAPES
    ]


def elem_cases(rng):
    out = []
    for s in ALL_SHAPES:
        x = rnd(rng, s)
        cols = as_matrix(x).shape[1]
        for k in range(x.size):
            pairs = {(k // cols, k % cols), (0, k)}  # row-major flat index row*cols + col
            for row, col in sorted(pairs):
                out.append(
                    Case(
                        "elem(x, i, j)",
                        {"x": x, "i": np.array(float(row)), "j": np.array(float(col))},
                        lambda x, i, j, k=k: x.ravel()[k],
                        exact_dtype=True,
                    )
                )
    return out


def transpose_cases(rng):
    return [
        Case("transpose(x)", {"x": rnd(rng, s)}, lambda x: canonical(as_matrix(x).T))
        for s in ALL_SHAPES
    ]


def square_cases(text, ref, gen=rnd, tol=1.0):
    def make(rng):
        return [Case(text, {"m": gen(rng, s)}, ref, tol=tol) for s in SQUARE]

    return make


def det_ref(m):
    return np.asarray(np.linalg.det(as_matrix(m)))


def inv_ref(m):
    return canonical(np.linalg.inv(as_matrix(m)))


def identity_cases(rng):
    return [
        Case(
            "identity(n)",
            {"n": np.array(float(n))},
            lambda n: canonical(np.eye(int(n))),
            static=("n",),
        )
        for n in (1, 2, 3)
    ]


def cross_cases(rng):
    return [
        Case("cross(a, b)", {"a": rnd(rng, (3,)), "b": rnd(rng, (3,))}, lambda a, b: np.cross(a, b))
        for _ in range(3)
    ]


def de_q_ref(m):
    return canonical(qr_positive(m)[0])


def de_r_ref(m):
    return canonical(qr_positive(m)[1])


def eigsys_ref(m):
    return canonical(sym_eig_sorted(m)[1])


def eigval_ref(m):
    return canonical(np.diag(sym_eig_sorted(m)[0]))


def logm_ref(m):
    lam, u = np.linalg.eigh(as_matrix(m))
    return canonical((u * np.log(lam)) @ u.T)


def eig_cases(text, ref, positive=False):
    """The default tolerances (float32: rtol = atol = 1e-5): the inputs are conditioned so
    that the worst error over 20000 float32 draws is 3e-6 (eigval, 3 x 3)."""

    def make(rng):
        return [Case(text, {"m": symmetric(rng, s, positive)}, ref) for s in SQUARE]

    return make


def first(x):
    return np.asarray(x).ravel()[0]


COMPARE = {
    "lt": np.less,
    "gt": np.greater,
    "lte": np.less_equal,
    "gte": np.greater_equal,
    "eq": np.equal,
    "neq": np.not_equal,
}
LOGIC = {"and": np.logical_and, "or": np.logical_or, "xor": np.logical_xor}
MIXED_PAIRS = [((), ()), ((2,), ()), ((), (3,)), ((3, 3), (2,)), ((1, 2), (2, 2)), ((2, 3), (3, 2))]


def compare_cases(name):
    fn = COMPARE.get(name) or LOGIC[name]
    values = [-1.0, 0.0, 0.5, 1.0] if name in COMPARE else [0.0, 1.0, -2.5]
    logic = name in LOGIC

    def ref(a, b):
        x, y = first(a), first(b)
        return np.asarray(float(fn(x != 0, y != 0) if logic else fn(x, y)))

    def make(rng):
        return [
            Case(
                f"{name}(a, b)",
                {"a": pick(rng, sa, values), "b": pick(rng, sb, values)},
                ref,
                exact_dtype=True,
            )
            for sa, sb in MIXED_PAIRS
            for _ in range(3)
        ]

    return make


def not_cases(rng):
    return [
        Case(
            "not(a)",
            {"a": pick(rng, s, [0.0, 1.0, -2.5])},
            lambda a: np.asarray(float(first(a) == 0)),
            exact_dtype=True,
        )
        for s in ALL_SHAPES
        for _ in range(2)
    ]


def if_cases(rng):
    out = []
    for s in ALL_SHAPES:
        for sc in [(), (2,), (2, 2)]:
            out.append(
                Case(
                    "if(c, a, b)",
                    {"c": pick(rng, sc, [0.0, 1.0, -3.0]), "a": rnd(rng, s), "b": rnd(rng, s)},
                    lambda c, a, b: a if first(c) != 0 else b,
                    exact_dtype=True,
                )
            )
    return out


def limit_cases(rng):
    def ref(x, lo, hi):
        return np.asarray(np.clip(first(x), first(lo), first(hi)))

    out = []
    for s in ALL_SHAPES:
        for _ in range(2):
            lo = rnd(rng, (), -1.5, 0.0)
            out.append(
                Case(
                    "limit(x, lo, hi)",
                    {"x": rnd(rng, s), "lo": lo, "hi": lo + rnd(rng, (), 0.1, 2.0)},
                    ref,
                    exact_dtype=True,
                )
            )
    out.append(
        Case(
            "limit(x, lo, hi)",
            {"x": rnd(rng, (2,)), "lo": np.array([-0.5, 9.0]), "hi": np.array([0.5, -9.0])},
            ref,
            exact_dtype=True,
        )
    )
    return out


def euler_cases(name):
    def make(rng):
        return [
            Case(
                f"{name}(x, v, dt)",
                {"x": rnd(rng, s), "v": rnd(rng, s), "dt": rnd(rng, (), 1e-3, 0.1)},
                lambda x, v, dt: x + v * dt,
            )
            for s in ALL_SHAPES
        ]

    return make


def verlet_r_cases(rng):
    return [
        Case(
            "verlet_r(r, v, a, dt)",
            {"r": rnd(rng, s), "v": rnd(rng, s), "a": rnd(rng, s), "dt": rnd(rng, (), 1e-3, 0.1)},
            lambda r, v, a, dt: r + v * dt + 0.5 * a * dt * dt,
        )
        for s in ALL_SHAPES
    ]


CASES: dict[str, Callable] = {
    **{name: unary_cases(name) for name in UNARY},
    **{name: binary_cases(name) for name in BINARY_SAME_SHAPE},
    "*": mul_cases,
    "/": div_cases,
    "^": pow_cases,
    "neg": neg_cases,
    "magnitude": magnitude_cases,
    "elem": elem_cases,
    "transpose": transpose_cases,
    "trace": square_cases("trace(m)", lambda m: np.asarray(np.trace(as_matrix(m)))),
    "determinant": square_cases("determinant(m)", det_ref, well_conditioned, tol=10),
    "inverse": square_cases("inverse(m)", inv_ref, well_conditioned, tol=10),
    "identity": identity_cases,
    "cross": cross_cases,
    "deQ": square_cases("deQ(m)", de_q_ref, well_conditioned, tol=100),
    "deR": square_cases("deR(m)", de_r_ref, well_conditioned, tol=100),
    "eigsys": eig_cases("eigsys(m)", eigsys_ref),
    "eigval": eig_cases("eigval(m)", eigval_ref),
    "logm": eig_cases("logm(m)", logm_ref, positive=True),
    **{name: compare_cases(name) for name in list(COMPARE) + list(LOGIC)},
    "not": not_cases,
    "if": if_cases,
    "limit": limit_cases,
    "euler": euler_cases("euler"),
    "predictor": euler_cases("predictor"),
    "verlet_r": verlet_r_cases,
}

# names with their own tests below (randomness, reductions over particles, history)
SPECIAL = {
    "rand",
    "urand",
    "nrand",
    "lnrand",
    "fsum",
    "fmean",
    "fmin",
    "fmax",
    "corrector",
    "verlet_v",
}
# operators that sum over neighbours need a particle scene: tests/operators/test_sph_oracle.py
# and test_laws_oracle.py compare every one of them with a brute-force NumPy implementation
NEIGHBOUR_OPERATORS = {n for n, spec in REG.functions.items() if pair_requirements(spec)}
REGISTERED = sorted((set(REG.functions) | set(REG.operators)) - NEIGHBOUR_OPERATORS)


def test_every_registered_name_is_tested():
    tested = set(CASES) | SPECIAL
    registered = (set(REG.functions) | set(REG.operators)) - NEIGHBOUR_OPERATORS
    assert tested - registered == set(), "tests for names that are not registered"
    assert registered - tested == set(), "registered names without a NumPy test"
    assert not set(CASES) & SPECIAL


def _seed(name):
    return sum(map(ord, name)) * 7919


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("name", [n for n in REGISTERED if n not in SPECIAL])
def test_against_numpy(name, dtype):
    if name not in CASES:
        pytest.fail(f"no NumPy reference for the registered name {name!r}")
    cases = CASES[name](np.random.default_rng(_seed(name)))
    assert cases
    for case in cases:
        out = run(case.text, dtype, **case.symbols)
        assert_matches(out, reference(case, dtype), dtype, case)


@pytest.mark.parametrize("name", [n for n in REGISTERED if n not in SPECIAL])
def test_per_particle_matches_numpy(name):
    """The same cases with a value per particle (the vmapped, not-known-before-the-run path)."""
    if name not in CASES:
        pytest.fail(f"no NumPy reference for the registered name {name!r}")
    draws = [CASES[name](np.random.default_rng(_seed(name) + k)) for k in range(N_PARTICLES)]
    groups = list(zip(*draws))
    for group in groups[:: max(1, len(groups) // 2)][:2]:  # two shapes keep the run short
        case = group[0]
        per_draw = [dict(c.symbols, **{s: case.symbols[s] for s in case.static}) for c in group]
        statics = {s: case.symbols[s] for s in case.static}
        particles = {
            k: np.stack([d[k] for d in per_draw]) for k in case.symbols if k not in case.static
        }
        if not particles:
            continue
        out = np.asarray(sfl.evaluate(case.text, dtype=np.float64, particles=particles, **statics))
        ref = np.stack([reference(case, np.float64, d) for d in per_draw])
        assert_matches(out, ref, np.float64, case)


# --- properties of the decompositions ---------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("n", [2, 3])
def test_qr_properties(n, dtype):
    rng = np.random.default_rng(n)
    tol = 1e-12 if dtype == np.float64 else 1e-5
    for _ in range(5):
        m = rng.normal(size=(n, n))
        q = run("deQ(m)", dtype, m=m).astype(np.float64)
        r = run("deR(m)", dtype, m=m).astype(np.float64)
        np.testing.assert_allclose(q.T @ q, np.eye(n), atol=50 * tol)
        np.testing.assert_array_equal(np.tril(r, -1), 0.0)
        assert np.all(np.diag(r) >= 0)
        np.testing.assert_allclose(q @ r, m.astype(dtype), rtol=50 * tol, atol=50 * tol)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("n", [2, 3])
def test_eigen_properties(n, dtype):
    rng = np.random.default_rng(10 + n)
    tol = 1e-10 if dtype == np.float64 else 1e-5  # float32: worst seen 9e-7 (300 draws)
    for _ in range(4):
        m = symmetric(rng, (n, n))
        u = run("eigsys(m)", dtype, m=m).astype(np.float64)
        d = run("eigval(m)", dtype, m=m).astype(np.float64)
        lam = np.linalg.eigh(m)[0]
        lam = lam[np.argsort(-np.abs(lam))]
        np.testing.assert_allclose(u.T @ u, np.eye(n), atol=tol)
        np.testing.assert_allclose(np.diag(d), lam, rtol=tol, atol=tol)
        np.testing.assert_allclose(d - np.diag(np.diag(d)), 0.0, atol=tol * 10)
        np.testing.assert_allclose(m @ u, u * lam, atol=tol * 10)
        # each eigenvector equals NumPy's up to its sign
        ref_u = np.linalg.eigh(m)[1][:, np.argsort(-np.abs(np.linalg.eigh(m)[0]))]
        np.testing.assert_allclose(np.abs(np.sum(u * ref_u, axis=0)), 1.0, atol=tol)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("n", [2, 3])
def test_logm_inverts_expm(n, dtype):
    rng = np.random.default_rng(20 + n)
    tol = 1e-11 if dtype == np.float64 else 1e-5  # float32: worst seen 3e-6 (300 draws)
    for _ in range(4):
        m = symmetric(rng, (n, n), positive=True)
        log_m = run("logm(m)", dtype, m=m).astype(np.float64)
        np.testing.assert_allclose(log_m, log_m.T, atol=tol)
        lam, u = np.linalg.eigh(log_m)  # expm of a symmetric matrix through its eigensystem
        np.testing.assert_allclose((u * np.exp(lam)) @ u.T, m, rtol=tol, atol=tol)
        np.testing.assert_allclose(np.trace(log_m), np.log(np.linalg.det(m)), rtol=tol)


@pytest.mark.parametrize("name", ["eigsys", "eigval", "logm"])
@pytest.mark.parametrize("n", [2, 3])
def test_eigen_float32_tolerance_holds_over_many_draws(name, n):
    """The float32 tolerance of the eigen-functions (rtol = atol = 1e-5) on 2000 fresh draws,
    evaluated per particle in one call; the worst seen is ~0.1 of it."""
    rng = np.random.default_rng(1000 + 10 * n + len(name))
    ref = {"eigsys": eigsys_ref, "eigval": eigval_ref, "logm": logm_ref}[name]
    ms = np.stack([symmetric(rng, (n, n), positive=name == "logm") for _ in range(2000)])
    out = np.asarray(sfl.evaluate(f"{name}(m)", dtype=np.float32, particles={"m": ms}))
    assert out.dtype == np.float32 and out.shape == ms.shape
    want = np.stack([ref(m) for m in ms.astype(np.float32).astype(np.float64)])
    rtol, atol = TOL[np.float32]
    np.testing.assert_allclose(out.astype(np.float64), want, rtol=rtol, atol=atol)


def test_inverse_times_matrix_is_identity():
    rng = np.random.default_rng(5)
    for n in (2, 3):
        m = well_conditioned(rng, (n, n))
        out = run("inverse(m) * m", np.float64, m=m)
        np.testing.assert_allclose(out, np.eye(n), atol=1e-13)
        assert float(
            run("determinant(inverse(m)) * determinant(m)", np.float64, m=m)
        ) == pytest.approx(1.0, rel=1e-13)


def test_inverse_has_no_singularity_check():
    out = run("inverse(1;2|2;4)", np.float64)  # as the original: adjugate / 0
    assert not np.all(np.isfinite(out))


def test_elem_flat_index_rule():
    m = np.arange(6.0).reshape(2, 3)
    assert [
        float(run(f"elem(m, {i}, {j})", np.float64, m=m))
        for i, j in [(0, 0), (0, 2), (1, 0), (1, 2), (0, 4), (0, 5)]
    ] == [0.0, 2.0, 3.0, 5.0, 4.0, 5.0]
    v = np.array([7.0, 8.0, 9.0])
    assert float(run("elem(v, 2, 0)", np.float64, v=v)) == 9.0  # a column vector has 1 column
    assert float(run("elem(v, 0, 2)", np.float64, v=v)) == 9.0  # ... so (0, 2) is flat index 2
    assert float(run("elem(v, 1.9999, 0)", np.float64, v=v)) == 9.0  # indices are rounded


def test_matrix_power_zero_is_identity_and_scalar_pow_of_tensor_literal():
    m = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(run("m^0", np.float64, m=m), np.eye(2))
    np.testing.assert_array_equal(run("m^1", np.float64, m=m), m)
    np.testing.assert_allclose(run("(1;1|0;1)^3", np.float64), [[1.0, 3.0], [0.0, 1.0]])


def test_products_of_row_and_column_vectors():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])
    assert run("transpose(a) * b", np.float64, a=a, b=b).shape == ()
    assert float(run("transpose(a) * b", np.float64, a=a, b=b)) == 32.0
    np.testing.assert_array_equal(run("a * transpose(b)", np.float64, a=a, b=b), np.outer(a, b))


def test_floor_and_trunc_guard_against_round_off():
    assert float(run("floor(2.9999999)", np.float64)) == 3.0
    assert float(run("floor(2.99999)", np.float64)) == 2.0
    assert float(run("floor(-0.0000001)", np.float64)) == 0.0
    assert float(run("trunc(-2.5)", np.float64)) == -2.0
    assert float(run("trunc(-0.9999999)", np.float64)) == 0.0
    assert float(run("mod(-1, 3)", np.float64)) == 2.0  # floor-based, like Python's %
    assert float(run("mod(7, -3)", np.float64)) == -2.0


def test_comparisons_and_logic_use_first_elements_and_return_0_or_1():
    def ev(text, **kw):
        out = run(text, np.float64, **kw)
        assert out.shape == ()
        return float(out)

    assert [
        ev(t)
        for t in [
            "lt(1, 2)",
            "lt(2, 1)",
            "lt(1, 1)",
            "lte(1, 1)",
            "gt(3, 2)",
            "gte(2, 3)",
            "eq(2, 2)",
            "neq(2, 2)",
            "neq(1, 2)",
        ]
    ] == [1, 0, 0, 1, 1, 0, 1, 0, 1]
    v = np.array([1.0, 99.0])
    assert ev("eq(v, 1)", v=v) == 1.0
    assert ev("lt(v, (2;0|0;0))", v=v) == 1.0
    assert ev("gt(transpose(v), 50)", v=v) == 0.0
    assert [
        ev(t)
        for t in [
            "and(1, 0)",
            "and(-3, 0.5)",
            "or(0, 0)",
            "or(0, -1)",
            "xor(1, 1)",
            "xor(0, 2)",
            "not(0)",
            "not(-4)",
            "not(0|1)",
        ]
    ] == [0, 1, 0, 1, 0, 1, 1, 0, 1]
    assert ev("if(lt(a, b), a, b)", a=3.0, b=2.0) == 2.0
    np.testing.assert_array_equal(run("if(0|1, 1|2, 3|4)", np.float64), [3.0, 4.0])
    # both branches are evaluated, but only the chosen one is returned
    assert ev("if(1, 2, log(-1))") == 2.0


def test_magnitude_of_a_matrix_is_its_frobenius_norm():
    # a deliberate difference: the original returns 0 for a matrix
    m = np.array([[1.0, 2.0], [2.0, 4.0]])
    assert float(run("magnitude(m)", np.float64, m=m)) == pytest.approx(5.0, rel=1e-15)


def test_eigen_functions_of_scalars():
    assert float(run("eigsys(-2)", np.float64)) == 1.0
    assert float(run("eigval(-2)", np.float64)) == -2.0
    assert float(run("logm(2)", np.float64)) == pytest.approx(np.log(2.0), rel=1e-15)


def test_jitted_evaluation_matches_static_evaluation():
    """Values that are not known before the run (traced under jit) take the same rules."""
    rng = np.random.default_rng(3)
    m = well_conditioned(rng, (3, 3))
    v = rnd(rng, (3,))
    text = "inverse(m) * v + elem(m, i, j) * cross(v, m * v) - magnitude(v) * deQ(m) * v"
    static = run(text, np.float64, m=m, v=v, i=1.0, j=2.0)
    traced = jax.jit(lambda m, v, i, j: sfl.evaluate(text, m=m, v=v, i=i, j=j))(m, v, 1.0, 2.0)
    np.testing.assert_allclose(np.asarray(traced), static, rtol=1e-12)
    ref = (
        np.linalg.inv(m) @ v
        + m[1, 2] * np.cross(v, m @ v)
        - np.linalg.norm(v) * qr_positive(m)[0] @ v
    )
    np.testing.assert_allclose(static, ref, rtol=1e-11)


# --- integrators that read history ----------------------------------------------------------------


@pytest.mark.parametrize("text, arg", [("corrector(x, v, dt)", "x"), ("verlet_v(v, a, dt)", "a")])
def test_history_integrators_need_a_running_scene(text, arg):
    with pytest.raises(sfl.SFLArgumentError) as info:
        sfl.evaluate(text, x=1.0, v=2.0, a=3.0, dt=0.1)
    err = info.value
    assert "has no history here" in err.message and f"'{arg}'" in err.message
    assert text[err.start : err.end] == arg
    assert "^" in str(err)


def test_history_integrators_need_a_symbol_argument():
    with pytest.raises(sfl.SFLArgumentError, match="must be a field or variable name"):
        sfl.evaluate("corrector(x + 1, v, dt)", x=1.0, v=2.0, dt=0.1)
    with pytest.raises(sfl.SFLArgumentError, match="argument 2 of verlet_v"):
        sfl.evaluate("verlet_v(v, 2*a, dt)", a=1.0, v=2.0, dt=0.1)


# --- reductions over particles ----------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("shape", ALL_SHAPES, ids=lambda s: "x".join(map(str, s)) or "scalar")
def test_fsum_fmean(shape, dtype):
    rng = np.random.default_rng(len(shape) * 10 + sum(shape))
    x = rng.normal(size=(50,) + shape)
    xd = x.astype(dtype).astype(np.float64)
    rtol = TOL[dtype][0] * 10
    for text, ref in [
        ("fsum(x)", xd.sum(0)),
        ("fmean(x)", xd.mean(0)),
        ("fsum(2*x)", 2 * xd.sum(0)),
    ]:
        out = np.asarray(sfl.evaluate(text, dtype=dtype, particles={"x": x}))
        assert out.shape == shape and out.dtype == dtype
        np.testing.assert_allclose(out, ref, rtol=rtol, atol=rtol * np.abs(xd).sum(0).max())


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_fmin_fmax(dtype):
    s = np.random.default_rng(1).normal(size=40)
    sd = s.astype(dtype)
    for text, ref in [
        ("fmin(s)", sd.min()),
        ("fmax(s)", sd.max()),
        ("fmax(s) - fmin(s)", np.float64(sd.max()) - np.float64(sd.min())),
        ("fmax(-s)", -sd.min()),
        ("fmin(s*s)", (sd * sd).min()),
    ]:
        out = np.asarray(sfl.evaluate(text, dtype=dtype, particles={"s": s}))
        assert out.shape == () and out.dtype == dtype
        np.testing.assert_allclose(out, ref, rtol=TOL[dtype][0])


def test_reductions_are_global_values_inside_per_particle_expressions():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(30, 2))
    s = rng.normal(size=30)
    centred = np.asarray(sfl.evaluate("x - fmean(x)", particles={"x": x, "s": s}))
    assert centred.shape == (30, 2)
    np.testing.assert_allclose(centred, x - x.mean(0), rtol=1e-13, atol=1e-14)
    assert float(sfl.evaluate("fsum(1)", particles={"s": s})) == 30.0
    assert float(sfl.evaluate("fmean(c)", particles={"s": s}, c=4.0)) == 4.0
    np.testing.assert_allclose(
        np.asarray(sfl.evaluate("fsum(s*x)", particles={"x": x, "s": s})),
        (s[:, None] * x).sum(0),
        rtol=1e-13,
    )
    # the original shared one cached result between all reductions; here each has its own
    out = float(sfl.evaluate("fsum(s) + 10*fmax(s) + 100*fmin(s)", particles={"s": s}))
    assert out == pytest.approx(s.sum() + 10 * s.max() + 100 * s.min(), rel=1e-13)


# --- random numbers -------------------------------------------------------------------------------

N_RANDOM = 20000
PARTS = {"p": np.zeros(N_RANDOM)}


def draw(text, seed=0, dtype=None, particles=PARTS, **symbols):
    return np.asarray(
        sfl.evaluate(text, key=jax.random.key(seed), dtype=dtype, particles=particles, **symbols)
    )


def within(sample_stat, expected, sigma, k=6.0):
    assert abs(sample_stat - expected) < k * sigma, (sample_stat, expected, sigma)


@pytest.mark.parametrize("name", ["rand", "urand"])
def test_uniform(name):
    lo, hi = 2.0, 5.0
    u = draw(f"{name}({lo}, {hi})")
    assert u.shape == (N_RANDOM,) and u.dtype == np.float64
    assert u.min() >= lo and u.max() < hi
    sd = (hi - lo) / np.sqrt(12.0)
    within(u.mean(), 3.5, sd / np.sqrt(N_RANDOM))
    within(u.std(), sd, sd / np.sqrt(2 * N_RANDOM) * 2)
    counts = np.histogram(u, bins=10, range=(lo, hi))[0]
    within(counts.min(), N_RANDOM / 10, np.sqrt(N_RANDOM / 10))
    np.testing.assert_array_equal(u, draw(f"{name}({lo}, {hi})"))  # same key, same numbers
    assert not np.array_equal(u, draw(f"{name}({lo}, {hi})", seed=1))
    assert np.unique(u).size > N_RANDOM * 0.99  # a draw per particle


def test_rand_and_urand_are_the_same_function():
    np.testing.assert_array_equal(draw("rand(0, 1)", seed=4), draw("urand(0, 1)", seed=4))


def test_rand_with_lo_not_below_hi_is_zero():
    np.testing.assert_array_equal(draw("rand(3, 3)"), 0.0)
    np.testing.assert_array_equal(draw("rand(5, 2)"), 0.0)
    v = draw("rand(0|5|-1, 1|2|1)")
    assert v.shape == (N_RANDOM, 3)
    np.testing.assert_array_equal(v[:, 1], 0.0)
    assert v[:, 0].min() >= 0 and v[:, 0].max() < 1 and v[:, 2].min() >= -1
    within(v[:, 2].mean(), 0.0, 2 / np.sqrt(12 * N_RANDOM))


def test_normal():
    x = draw("nrand(1.5, 0.5)")
    assert x.shape == (N_RANDOM,)
    within(x.mean(), 1.5, 0.5 / np.sqrt(N_RANDOM))
    within(x.std(), 0.5, 0.5 / np.sqrt(2 * N_RANDOM))
    within(np.mean(np.abs(x - 1.5) < 0.5), 0.6827, np.sqrt(0.6827 * 0.3173 / N_RANDOM))
    np.testing.assert_array_equal(x, draw("nrand(1.5, 0.5)"))
    assert not np.array_equal(x, draw("nrand(1.5, 0.5)", seed=7))


def test_lognormal_is_exp_of_normal():
    y = draw("lnrand(0.3, 0.2)", seed=3)
    np.testing.assert_allclose(y, np.exp(draw("nrand(0.3, 0.2)", seed=3)), rtol=1e-15)
    assert y.min() > 0
    within(np.log(y).mean(), 0.3, 0.2 / np.sqrt(N_RANDOM))
    within(np.log(y).std(), 0.2, 0.2 / np.sqrt(2 * N_RANDOM))


def test_random_with_per_particle_and_vector_arguments():
    mu = np.linspace(-100.0, 100.0, N_RANDOM)
    x = draw("nrand(mu, 0.01)", particles={"mu": mu})
    assert np.max(np.abs(x - mu)) < 0.01 * 6
    v = draw("nrand(0|10, 1|2)")
    assert v.shape == (N_RANDOM, 2)
    within(v[:, 1].mean(), 10.0, 2 / np.sqrt(N_RANDOM))
    within(v[:, 1].std(), 2.0, 2 / np.sqrt(2 * N_RANDOM))
    within(np.corrcoef(v[:, 0], v[:, 1])[0, 1], 0.0, 1 / np.sqrt(N_RANDOM))


def test_each_random_call_site_draws_independently():
    d = draw("rand(0, 1) - rand(0, 1)")
    within(d.mean(), 0.0, np.sqrt(2 / 12 / N_RANDOM))
    within(d.var(), 2 / 12, 0.01)


def test_random_in_float32_and_without_particles():
    u = draw("rand(0, 1)", dtype=np.float32)
    assert u.dtype == np.float32 and u.min() >= 0 and u.max() < 1
    s = draw("nrand(0|0|0, 1|1|1)", particles=None)
    assert s.shape == (3,) and np.unique(s).size == 3
    assert draw("rand(0, 1)", particles=None).shape == ()


def test_random_needs_a_key():
    with pytest.raises(sfl.SFLArgumentError, match="PRNG key"):
        sfl.evaluate("nrand(0, 1)")


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_magnitude_is_differentiable_at_rest(dtype):
    """``magnitude`` has derivative 0 at 0 (not sqrt's 0/0 = NaN), so the tangent of bed
    friction ``magnitude(v)*v`` at v = 0 is 0, as its exact derivative; elsewhere the
    derivative is x/|x|."""
    from operators.tensor import magnitude

    zero = np.zeros(2, dtype)
    assert float(magnitude(zero)) == 0.0
    np.testing.assert_array_equal(np.asarray(jax.grad(magnitude)(zero)), zero)
    _, tangent = jax.jvp(lambda v: magnitude(v) * v, (zero,), (np.ones(2, dtype),))
    np.testing.assert_array_equal(np.asarray(tangent), zero)
    x = np.array([3.0, 4.0], dtype)
    assert float(magnitude(x)) == pytest.approx(5.0, rel=1e-7)
    np.testing.assert_allclose(np.asarray(jax.grad(magnitude)(x)), [0.6, 0.8], rtol=1e-6)
