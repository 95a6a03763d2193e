"""Tests for operators.kernels: normalisation, derivatives, support, dtypes, scaling, table."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from operators.kernels import KERNEL_NAMES, KERNELS, Kernel, kernel_by_id, kernel_by_name

FAMILIES = ("tophat", "linear", "quadratic", "cubic", "wendland", "gaussian")
# Piece boundaries in units of R (q = 1 for the cubic sits at r = R/2).
BREAKS = {"cubic": (0.5,)}

all_kernels = pytest.mark.parametrize("k", KERNELS, ids=[k.name for k in KERNELS])


def _gauss_legendre(f, a, b, panels=64, order=16):
    """Composite Gauss-Legendre quadrature of a vectorised f over [a, b]."""
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(a, b, panels + 1)
    lo, hi = edges[:-1, None], edges[1:, None]
    nodes = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
    weights = 0.5 * (hi - lo) * w
    return float(np.sum(weights * np.asarray(f(jnp.asarray(nodes)))))


def _interior_points(k, R, n=41):
    """Radii strictly inside the support, away from 0, R and the piece boundaries."""
    q = np.linspace(0.013, 0.987, n)
    for b in BREAKS.get(k.family, ()):
        q = q[np.abs(q - b) > 1e-3]
    return jnp.asarray(q * R)


# 1. Normalisation ----------------------------------------------------------------------


@all_kernels
@pytest.mark.parametrize("R", [0.37, 2.5])
def test_normalisation(k, R):
    measure = {1: lambda r: 2.0, 2: lambda r: 2 * np.pi * r, 3: lambda r: 4 * np.pi * r**2}[k.dim]
    # 1-D: integral over [-R, R] = 2 * integral over [0, R] (W is a function of |x|).
    cuts = [0.0, *(b * R for b in BREAKS.get(k.family, ())), R]
    total = sum(
        _gauss_legendre(lambda r: measure(r) * k.value(r, R), a, b)
        for a, b in zip(cuts[:-1], cuts[1:])
    )
    assert total == pytest.approx(1.0, abs=1e-8)


def test_gaussian_normalisation_closed_form():
    # The Gaussian truncated at R = 3 sigma: C * closed-form integral == 1.
    R = 1.7
    s = R / 3
    integrals = (
        math.sqrt(math.pi) * s * math.erf(3),
        math.pi * s**2 * (1 - math.exp(-9)),
        math.pi**1.5 * s**3 * (math.erf(3) - 6 / math.sqrt(math.pi) * math.exp(-9)),
    )
    for dim, integral in zip((1, 2, 3), integrals):
        C = float(kernel_by_name(f"We210{dim}0").value(0.0, R))
        assert C * integral == pytest.approx(1.0, rel=1e-14)
        w = float(kernel_by_name(f"We210{dim}0").value(0.4, R))
        assert w == pytest.approx(C * math.exp(-((0.4 / s) ** 2)), rel=1e-14)


# 2. Analytic derivative vs autodiff ----------------------------------------------------


@all_kernels
@pytest.mark.parametrize("R", [0.5, 3.0])
def test_derivative_matches_grad(k, R):
    r = _interior_points(k, R)
    auto = jax.vmap(jax.grad(k.value), in_axes=(0, None))(r, R)
    exact = k.derivative(r, R)
    scale = float(jnp.max(jnp.abs(k.value(r, R)))) / R
    np.testing.assert_allclose(exact, auto, rtol=1e-10, atol=1e-13 * scale)
    # All 18 kernels are monotone non-increasing in r.
    assert bool(jnp.all(exact <= 0.0))
    if k.family != "tophat":
        assert bool(jnp.all(exact < 0.0))


# 3. Support, r = 0, continuity ---------------------------------------------------------


@all_kernels
def test_zero_at_and_beyond_support(k):
    R = 1.3
    r = jnp.array([R, R * (1 + 1e-12), 1.5 * R, 2.0 * R, 3.0 * R, 10.0 * R])
    assert np.all(np.asarray(k.value(r, R)) == 0.0)
    assert np.all(np.asarray(k.derivative(r, R)) == 0.0)
    grads = jax.vmap(jax.grad(k.value), in_axes=(0, None))(r, R)
    assert np.all(np.asarray(grads) == 0.0)
    # Just inside the support the kernel is still there (strict r < R): even the smoothest,
    # Wendland's (1 - q/2)^4 ~ 1e-36 of its peak, is a positive float64.
    assert float(k.value(R * (1 - 1e-9), R)) > 0.0
    assert float(k.value(0.5 * R, R)) > 0.0


def closed_form(family, dim, r, R):
    """W(r, R) for r < R from the textbook formulas (table of operators/kernels.py)."""
    pi, h = math.pi, R / 2
    if family == "tophat":  # 1 / volume of the support
        return {1: 1 / (2 * R), 2: 1 / (pi * R**2), 3: 3 / (4 * pi * R**3)}[dim]
    if family == "linear":
        return {1: 1 / R, 2: 3 / (pi * R**2), 3: 3 / (pi * R**3)}[dim] * (1 - r / R)
    if family == "gaussian":  # truncated at 3 sigma, integral 1
        s = R / 3
        mass = {
            1: math.sqrt(pi) * s * math.erf(3),
            2: pi * s**2 * (1 - math.exp(-9)),
            3: pi**1.5 * s**3 * (math.erf(3) - 6 / math.sqrt(pi) * math.exp(-9)),
        }[dim]
        return math.exp(-((r / s) ** 2)) / mass
    q = r / h
    if family == "quadratic":  # Johnson et al., expanded form
        return {1: 1 / h, 2: 2 / (pi * h**2), 3: 5 / (4 * pi * h**3)}[dim] * (
            3 / 16 * q**2 - 3 / 4 * q + 3 / 4
        )
    if family == "cubic":  # M4 spline
        f = 1 - 1.5 * q**2 + 0.75 * q**3 if q < 1 else 0.25 * (2 - q) ** 3
        return {1: 2 / (3 * h), 2: 10 / (7 * pi * h**2), 3: 1 / (pi * h**3)}[dim] * f
    if family == "wendland":  # Wendland C2
        return {1: 3 / (4 * h), 2: 7 / (4 * pi * h**2), 3: 21 / (16 * pi * h**3)}[dim] * (
            (1 - q / 2) ** 4 * (2 * q + 1)
        )
    raise KeyError(family)


@all_kernels
@pytest.mark.parametrize("R", [0.37, 2.5])
def test_values_match_closed_form(k, R):
    # r / R on both pieces of the cubic and towards the support edge. rtol 1e-12: round-off
    # is ~1e-15 except for the expanded quadratic at r/R = 0.97, where terms of ~1.5 cancel
    # to ~7e-4 (a factor 2e3 over float64's 1.1e-16: ~2e-13)
    x = np.array([0.0, 0.1, 0.3, 0.45, 0.55, 0.7, 0.9, 0.97])
    got = np.asarray(k.value(jnp.asarray(x * R), R))
    want = np.array([closed_form(k.family, k.dim, xi * R, R) for xi in x])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


@all_kernels
def test_finite_at_origin(k):
    R = 0.8
    w0 = k.value(0.0, R)
    assert np.isfinite(float(w0)) and float(w0) > 0.0
    assert np.isfinite(float(k.derivative(0.0, R)))
    assert np.isfinite(float(jax.grad(k.value)(0.0, R)))
    assert np.isfinite(float(jax.grad(k.value, argnums=1)(0.0, R)))
    assert np.isfinite(float(jax.grad(lambda r: k.derivative(r, R))(0.0)))
    # Smooth kernels are flat at the origin.
    if k.family in ("cubic", "wendland", "gaussian", "tophat"):
        assert float(k.derivative(0.0, R)) == 0.0


@pytest.mark.parametrize("k", [k for k in KERNELS if k.family == "cubic"], ids=lambda k: k.name)
def test_cubic_continuity_at_join(k):
    R = 2.0  # h = 1, join at r = 1
    h = R / 2
    C = {1: 2 / 3, 2: 10 / (7 * math.pi), 3: 1 / math.pi}[k.dim] / h**k.dim
    eps = 1e-9
    lo, at, hi = (float(k.value(h * (1 + d), R)) for d in (-eps, 0.0, eps))
    assert at == pytest.approx(0.25 * C, rel=1e-14)
    assert lo == pytest.approx(at, rel=1e-8) and hi == pytest.approx(at, rel=1e-8)
    dlo, dhi = (float(k.derivative(h * (1 + d), R)) for d in (-eps, eps))
    assert dlo == pytest.approx(-0.75 * C / h, rel=1e-7)
    assert dhi == pytest.approx(dlo, rel=1e-7)


# 4. dtypes -----------------------------------------------------------------------------


@all_kernels
def test_float32_preserved_and_accurate(k):
    R64 = 1.7
    r64 = np.linspace(0.0, 1.2 * R64, 97)
    r32 = jnp.asarray(r64, dtype=jnp.float32)
    R32 = jnp.float32(R64)
    for fn in (k.value, k.derivative, jax.jit(k.value), jax.jit(k.derivative)):
        out32 = fn(r32, R32)
        assert out32.dtype == jnp.float32
        # A float32 array with a Python-float radius stays float32 as well.
        assert fn(r32, R64).dtype == jnp.float32
        out64 = fn(jnp.asarray(r32, dtype=jnp.float64), jnp.asarray(R32, dtype=jnp.float64))
        assert out64.dtype == jnp.float64
        scale = float(jnp.max(jnp.abs(out64)))
        np.testing.assert_allclose(out32, out64, rtol=1e-5, atol=1e-6 * scale)
    assert jax.grad(k.value)(jnp.float32(0.3), R32).dtype == jnp.float32
    assert jax.grad(k.value, argnums=1)(jnp.float32(0.3), R32).dtype == jnp.float32


@all_kernels
def test_broadcasting_and_vmap(k):
    r = jnp.linspace(0.0, 2.0, 5)[:, None]
    R = jnp.array([0.5, 1.0, 3.0])
    out = k.value(r, R)
    assert out.shape == (5, 3) and k.derivative(r, R).shape == (5, 3)
    np.testing.assert_allclose(out[:, 1], k.value(r[:, 0], 1.0), rtol=1e-15)
    vm = jax.vmap(k.value, in_axes=(0, None))(r[:, 0], 1.0)
    np.testing.assert_allclose(vm, out[:, 1], rtol=1e-15)


# 5. Scaling ----------------------------------------------------------------------------


@all_kernels
@pytest.mark.parametrize("R", [0.2, 1.0, 4.5])
def test_scaling_with_radius(k, R):
    x = jnp.linspace(0.0, 1.3, 53)  # r / R, including outside the support
    np.testing.assert_allclose(
        k.value(x * R, R), R ** (-k.dim) * k.value(x, 1.0), rtol=1e-13, atol=0
    )
    np.testing.assert_allclose(
        k.derivative(x * R, R), R ** (-k.dim - 1) * k.derivative(x, 1.0), rtol=1e-13, atol=0
    )


# 6. Id / name table --------------------------------------------------------------------

EXPECTED = [
    ("Wp01110", 0),
    ("Wp01120", 1),
    ("Wp01130", 2),
    ("Wp11110", 3),
    ("Wp11120", 4),
    ("Wp11130", 5),
    ("Wp22210", 6),
    ("Wp22220", 7),
    ("Wp22230", 8),
    ("Wp32210", 9),
    ("Wp32220", 10),
    ("Wp32230", 11),
    ("Wp52210", 12),
    ("Wp52220", 13),
    ("Wp52230", 14),
    ("We21010", 15),
    ("We21020", 16),
    ("We21030", 17),
]


def test_table_matches_reference():
    assert len(KERNELS) == 18
    assert [(k.name, k.id) for k in KERNELS] == EXPECTED
    assert KERNEL_NAMES == dict(EXPECTED)
    assert kernel_by_name("Wp52220").id == 13
    assert kernel_by_name("We21030").id == 17
    assert kernel_by_name("Wp22210") == Kernel("Wp22210", 6, "quadratic", 1)
    for k in KERNELS:
        assert k.id == 3 * FAMILIES.index(k.family) + k.dim - 1
        assert k.name[-2] == str(k.dim)
        assert kernel_by_id(k.id) is k and kernel_by_name(k.name) is k
    assert kernel_by_id(np.int64(9)).name == "Wp32210"
    hash(KERNELS[4])  # usable as a static jit argument


@pytest.mark.parametrize("bad", [-1, 18, 100, 1.0, "3", True, None])
def test_kernel_by_id_errors(bad):
    with pytest.raises(ValueError, match=r"0\.\.17"):
        kernel_by_id(bad)


@pytest.mark.parametrize("bad", ["Wp99999", "wp52220", "", "Wp5222"])
def test_kernel_by_name_errors(bad):
    with pytest.raises(ValueError, match="Wp52220") as info:
        kernel_by_name(bad)
    assert all(name in str(info.value) for name in KERNEL_NAMES)


# 7. Gradient w.r.t. the radius ---------------------------------------------------------


@all_kernels
def test_grad_wrt_radius(k):
    R = 1.1
    r = _interior_points(k, R, n=23)
    auto = jax.vmap(jax.grad(k.value, argnums=1), in_axes=(0, None))(r, R)
    eps = 1e-6 * R
    fd = (k.value(r, R + eps) - k.value(r, R - eps)) / (2 * eps)
    scale = float(jnp.max(jnp.abs(auto)))
    np.testing.assert_allclose(auto, fd, rtol=1e-6, atol=1e-8 * scale)
    # Scale invariance W = R^-d F(r/R) gives dW/dR = -(d W + r dW/dr) / R exactly.
    ident = -(k.dim * k.value(r, R) + r * k.derivative(r, R)) / R
    np.testing.assert_allclose(auto, ident, rtol=1e-10, atol=1e-13 * scale)
