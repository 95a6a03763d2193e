"""SPH operators on lattices: consistency, analytic fields, convergence, conservation.

The uncorrected SPH sums reproduce a linear field up to the *lattice moment* of the kernel,
c = -sum_j V r_jx^2 W'(r_j)/r_j, which tends to 1 as h/dx grows (it is a quadrature of the
continuum identity -int x^2 W'/r dV = 1). The tests compute c independently with NumPy from
the kernel formula and check the operators against c * (analytic value) to round-off, and
|c - 1| against the kernel's quadrature accuracy.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene
from operators.kernels import kernel_by_name


def lattice_scene(
    n,
    boundary="cutoff|cutoff",
    ratio=3.1,
    fields=(),
    kernel="Wp52220",
    precision="double",
    extra_constants=(),
):
    """A 2-D n x n lattice on the unit square with radius ratio*dx; fields as (name, expr)."""
    fields = "\n".join(f"        - {name}: {expr}" for name, expr in fields)
    consts = "\n".join(f"        - {name}: {expr}" for name, expr in extra_constants)
    text = f"""
simulation:
  case:
    workspace:
      constants:
        - dx: 1/{n}
        - R: {ratio}*dx
        - m0: dx^2
{consts}
      particle_system:
        domain:
          cell_size: 1/floor(1/R)|1/floor(1/R)
          minimum: 0|0
          maximum: floor(1/R)|floor(1/R)
          boundary: {boundary}
        grid: {{gpos: 0|0, gsize: 1|1, gip_dist: dx|dx}}
      fields:
        - x: elem(r,0,0)
        - y: elem(r,1,0)
        - m: m0
        - rho: 1
        - out: 0
{fields}
    equations:
      - use: out = sph_S(1, m, rho, {kernel}, R)
"""
    return Scene(case_from_text(text), precision)


def evaluate(scene, expr):
    return np.asarray(scene.evaluate_global(expr, scene.state))


def interior(scene, margin):
    r = np.asarray(scene.fields(scene.state)["r"])
    return np.all((r > margin) & (r < 1 - margin), axis=1)


def lattice_moment(kernel, ratio):
    """c = -sum V x^2 W'/r over a unit lattice with radius ratio (NumPy, independent code)."""
    k = kernel_by_name(kernel)
    n = int(np.ceil(ratio)) + 1
    g = np.arange(-n, n + 1, dtype=float)
    X, Y = np.meshgrid(g, g)
    r = np.hypot(X, Y)
    inside = (r > 1e-9) & (r < ratio)
    dw = np.asarray(k.derivative(jnp.asarray(r), ratio))
    F = np.where(inside, dw / np.where(inside, r, 1.0), 0.0)
    W = np.where(r < ratio, np.asarray(k.value(jnp.asarray(r), ratio)), 0.0)
    return -np.sum(X**2 * F), np.sum(W)


@pytest.mark.parametrize("kernel", ["Wp52220", "Wp32220"])
def test_difference_forms_vanish_on_constants_and_plain_forms_do_not(kernel):
    s = lattice_scene(24, kernel=kernel, fields=[("c", "3"), ("u", "2|-1")])
    inner = interior(s, 0.2)
    for expr in (
        f"sph_G00(c, m, rho, {kernel}, R)",
        f"sph_G01(c, m, rho, {kernel}, R)",
        f"sph_D00(u, m, rho, {kernel}, R)",
        f"sph_L0(c, m, rho, {kernel}, R)",
        f"sph_L0(u, m, rho, {kernel}, R)",
        f"sph_X(u, m, rho, {kernel}, R)",
    ):
        assert np.max(np.abs(evaluate(s, expr))) < 1e-12, expr
    # the plain form sees the cut-off free surface at the edges
    edge = evaluate(s, f"sph_G(c, m, rho, {kernel}, R)")
    assert np.max(np.abs(edge[~inner])) > 1.0
    assert np.max(np.abs(edge[inner])) < 1e-10  # symmetric lattice: odd sums cancel


@pytest.mark.parametrize(
    "kernel,ratio", [("Wp52220", 3.1), ("Wp52220", 2.17), ("Wp32220", 3.1), ("Wp22220", 4.0)]
)
def test_linear_fields_are_reproduced_up_to_the_lattice_moment(kernel, ratio):
    s = lattice_scene(
        32, kernel=kernel, ratio=ratio, fields=[("f", "2*x - 3*y + 1"), ("u", "x + 2*y|3*x - y")]
    )
    inner = interior(s, ratio / 32 + 1e-9)
    c, partition = lattice_moment(kernel, ratio)
    g = evaluate(s, f"sph_G00(f, m, rho, {kernel}, R)")[inner]
    np.testing.assert_allclose(g, np.broadcast_to(c * np.array([2.0, -3.0]), g.shape), atol=1e-11)
    grad_u = evaluate(s, f"sph_G00(u, m, rho, {kernel}, R)")[inner]  # G[a][b] = du_a/dx_b
    np.testing.assert_allclose(
        grad_u, np.broadcast_to(c * np.array([[1.0, 2.0], [3.0, -1.0]]), grad_u.shape), atol=1e-11
    )
    div_u = evaluate(s, f"sph_D00(u, m, rho, {kernel}, R)")[inner]
    np.testing.assert_allclose(div_u, c * 0.0, atol=1e-11)  # div = 1 - 1 = 0
    g01 = evaluate(s, f"sph_G01(f, m, rho, {kernel}, R)")[inner]
    np.testing.assert_allclose(g01, g, atol=1e-11)  # rho = 1: same form
    shepard = evaluate(s, f"sph_S(1, m, rho, {kernel}, R)")[inner]
    np.testing.assert_allclose(shepard, partition, rtol=1e-12)
    # the quadrature accuracy of the moment itself (3.1 dx: a few 1e-3; 2.17 dx: 2.3 %)
    assert (
        abs(c - 1)
        < {
            ("Wp52220", 3.1): 3e-3,
            ("Wp52220", 2.17): 2.5e-2,
            ("Wp32220", 3.1): 1e-3,
            ("Wp22220", 4.0): 2e-2,
        }[(kernel, ratio)]
    )


def test_laplacian_of_a_quadratic():
    s = lattice_scene(32, fields=[("q", "x^2 + y^2"), ("w", "x^2|x*y")])
    inner = interior(s, 3.1 / 32 + 1e-9)
    c, _ = lattice_moment("Wp52220", 3.1)
    lap = evaluate(s, "sph_L0(q, m, rho, Wp52220, R)")[inner]
    # L0(|x|^2) = -2 sum V |r|^2 W'/r = 4 c exactly on the lattice (the x^2 and y^2 moments)
    np.testing.assert_allclose(lap, 4 * c, rtol=1e-11)
    lapw = evaluate(s, "sph_L0(w, m, rho, Wp52220, R)")[inner]
    np.testing.assert_allclose(lapw, np.broadcast_to([2 * c, 0.0], lapw.shape), atol=1e-10)
    coef = evaluate(s, "sph_L1(3, q, m, rho, Wp52220, R)")[inner]  # div(3 grad q) = 12
    np.testing.assert_allclose(coef, 12 * c, rtol=1e-11)


def fitted_order(hs, errs):
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def test_operators_converge_with_resolution_on_a_periodic_field():
    errors = {"grad": [], "div": [], "lap": []}
    ns = [16, 32, 64]
    k = 2 * np.pi
    for n in ns:
        s = lattice_scene(
            n,
            boundary="periodic|periodic",
            kernel="Wp32220",
            fields=[
                ("f", "sin(2*pi*x)*sin(2*pi*y)"),
                ("u", "sin(2*pi*x)*cos(2*pi*y)|-cos(2*pi*x)*sin(2*pi*y)"),
            ],
        )
        f = s.fields(s.state)
        x, y = np.asarray(f["x"]), np.asarray(f["y"])
        grad = evaluate(s, "sph_G00(f, m, rho, Wp32220, R)")
        exact = np.stack([k * np.cos(k * x) * np.sin(k * y), k * np.sin(k * x) * np.cos(k * y)], 1)
        errors["grad"].append(np.max(np.abs(grad - exact)) / k)
        div = evaluate(s, "sph_D00(u, m, rho, Wp32220, R)")  # divergence-free
        errors["div"].append(np.max(np.abs(div)) / k + 1e-300)
        lap = evaluate(s, "sph_L0(f, m, rho, Wp32220, R)")
        errors["lap"].append(
            np.max(np.abs(lap + 2 * k**2 * np.sin(k * x) * np.sin(k * y))) / (2 * k**2)
        )
    hs = [1 / n for n in ns]
    assert 1.8 < fitted_order(hs, errors["grad"]) < 2.2
    assert 1.8 < fitted_order(hs, errors["lap"]) < 2.2
    assert max(errors["div"]) < 1e-12  # the Taylor-Green field's divergence cancels


def test_pressure_forces_conserve_momentum_to_round_off():
    s = lattice_scene(
        20,
        boundary="periodic|periodic",
        fields=[
            ("p", "1000 + 50*rand(-1, 1)"),
            ("rho2", "1000 + 10*rand(-1,1)"),
            ("h", "R*(1 + 0.1*rand(-1, 1))"),
            ("mass", "m0*rho2"),
        ],
    )
    # a random pressure, density and smoothing length break every lattice symmetry; the
    # force on i is -m_i/rho_i grad p_i with the symmetric gradient, antisymmetric in (i, j)
    forces = evaluate(s, "-mass/rho2*sph_G11(p, mass, rho2, Wp52220, h)")
    total = np.sum(forces, axis=0)
    scale = np.sum(np.abs(forces), axis=0)
    assert np.all(np.abs(total) < 1e-13 * scale)
    assert np.all(scale > 0)
