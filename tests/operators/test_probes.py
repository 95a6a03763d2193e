"""probe(f, point, radius, kernel) against a NumPy oracle, and its properties (operators/probes.py).

The oracle is the formula of the module docstring written out independently: offsets
x_j - q (minimum image on periodic axes), weights w_j = W(|x_j - q|, R) over |x_j - q| < R
from the same kernel (``operators.kernels``), and the weighted least-squares fit
f ~ a + b . (x - q) solved by NumPy's SVD least squares on the sqrt(w)-scaled rows (not the
engine's normal equations); a is the probe. Where the normalised moment matrix
sum_j w_j B_j B_j^T / sum_j w_j, B_j = (1, (x_j - q)/R), has its smallest eigenvalue below
1e-8 the oracle gives the Shepard value sum_j w_j f_j / sum_j w_j; NaN with no particle
within R. (The engine's threshold is 1e-8 in float64 and scales as sqrt(eps), 2.3e-4, in
float32; the tests' float32 layouts are far from it on either side.)

Tolerances (measured values in each test's docstring): float64 1e-12 of max |f|; float32
1e-5 of max |f| (the oracle then takes the float32 inputs the engine holds, in float64).
Where the smallest eigenvalue lambda of the normalised moment matrix is below 1e-3 (a
corner with few particles) the float64 tolerance grows as 1e-3 / lambda: the round-off of
the engine's normal-equations solve grows as 1 / lambda.
"""

from pathlib import Path

import jax
import numpy as np
import pytest

import sfl
from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene
from operators.kernels import kernel_by_name
from sfl.errors import SFLError

SINGULAR = 1e-8
KERNEL = {1: "Wp52210", 2: "Wp52220", 3: "Wp52230"}  # Wendland C2, support = radius
TOL64 = 1e-12
TOL32 = 1e-5


# --------------------------------------------------------------------------- the oracle
def offsets(x, q, period=None):
    """x_j - q, ``(N, d)``; ``period`` ``(d,)``: box length on periodic axes, 0 elsewhere."""
    d = np.asarray(x, np.float64) - np.asarray(q, np.float64)
    if period is not None:
        period = np.asarray(period, np.float64)
        safe = np.where(period > 0, period, 1.0)
        d = np.where(period > 0, d - safe * np.round(d / safe), d)
    return d


def weights(x, q, radius, kernel, period=None):
    """(offsets, weights) of the particles; weight 0 outside the radius."""
    d = offsets(x, q, period)
    dist = np.linalg.norm(d, axis=1)
    w = np.asarray(kernel_by_name(kernel).value(dist, np.float64(radius)), np.float64)
    return d, np.where(dist < radius, w, 0.0)


def shepard(x, f, q, radius, kernel, period=None):
    """sum_j w_j f_j / sum_j w_j (NaN with no particle within the radius)."""
    _, w = weights(x, q, radius, kernel, period)
    f = np.asarray(f, np.float64).reshape(len(x), -1)
    if not np.any(w > 0):
        return np.full(f.shape[1], np.nan)
    return w @ f / np.sum(w)


def solve_tolerance(x, q, radius, kernel, base=TOL64, period=None):
    """The relative float64 tolerance at q: ``base``, times 1e-3 / lambda below 1e-3."""
    return base * max(1.0, 1e-3 / moment_eigenvalue(x, q, radius, kernel, period))


def moment_eigenvalue(x, q, radius, kernel, period=None):
    """Smallest eigenvalue of the normalised moment matrix."""
    d, w = weights(x, q, radius, kernel, period)
    basis = np.column_stack([np.ones(len(x)), d / radius])
    moments = (basis * w[:, None]).T @ basis / np.sum(w)
    return np.linalg.eigvalsh(moments)[0]


def oracle(x, f, q, radius, kernel, period=None):
    """First-order MLS value of f at q, ``(T,)``: Shepard where singular, NaN with none."""
    d, w = weights(x, q, radius, kernel, period)
    f = np.asarray(f, np.float64).reshape(len(x), -1)
    if not np.any(w > 0) or moment_eigenvalue(x, q, radius, kernel, period) < SINGULAR:
        return shepard(x, f, q, radius, kernel, period)
    near = w > 0
    basis = np.column_stack([np.ones(near.sum()), d[near] / radius])
    root = np.sqrt(w[near])[:, None]
    coef = np.linalg.lstsq(basis * root, f[near] * root, rcond=None)[0]
    return coef[0]


# --------------------------------------------------------------------------- scenes
def point_text(q):
    """An SFL literal of the point q (a scalar in 1-D)."""
    return "|".join(repr(float(c)) for c in np.atleast_1d(q))


def make_scene(
    folder: Path,
    x=None,
    f=None,
    *,
    dim=None,
    boundary="cutoff",
    cell=0.25,
    cells=4,
    grid=None,
    constants="",
    variables="",
    fields="",
    equations="",
    tail="",
    precision="double",
):
    """A scene in the box [0, cell*cells]^d: particles at the rows of ``x`` (or the lattice
    block ``grid``), the field ``f`` read from a file (or the ``fields`` lines). Probes need
    no equation of their own: ``scene.evaluate_global`` evaluates them in any particle scene.
    """
    dim = dim or np.asarray(x).shape[1]
    join = "|".join
    if x is not None:
        np.savetxt(folder / "points.txt", np.asarray(x).reshape(-1, dim), fmt="%.17g")
        grid = "{gid: 0, file: points.txt}"
    if f is not None:
        f = np.asarray(f, np.float64).reshape(len(x), -1)
        np.savetxt(folder / "f.txt", f, fmt="%.17g")
        fields = f"        - f: {join(['0'] * f.shape[1])}\n          file: f.txt\n" + fields
    text = f"""
simulation:
  case:
    workspace:
      constants:
        - R0: 1
{constants}
      variables:
        - dt: 0.1
        - T: 0
{variables}
      particle_system:
        domain:
          cell_size: {join([str(cell)] * dim)}
          minimum: {join(["0"] * dim)}
          maximum: {join([str(cells)] * dim)}
          boundary: {boundary if "|" in boundary else join([boundary] * dim)}
        grid: {grid}
      fields:
{fields}
    equations:
      - clock: T = T + dt
{equations}
{tail}
"""
    return Scene(case_from_text(text, file=folder / "scene.yaml"), precision=precision)


def probes(scene, qs, radius, kernel, field="f", state=None, params=None):
    """The engine's probes of ``field`` at each point of ``qs``, ``(P,)`` (three points an
    evaluation: SFL vectors have at most 3 components)."""
    calls = [f"probe({field}, {point_text(q)}, {float(radius)!r}, {kernel})" for q in qs]
    state = scene.state if state is None else state
    out = [
        np.atleast_1d(scene.evaluate_global("|".join(calls[k : k + 3]), state, params))
        for k in range(0, len(calls), 3)
    ]
    return np.concatenate(out).astype(np.float64)


def held(scene, state=None):
    """Positions and f as the scene holds them (float32 in single precision), as float64."""
    fields = scene.fields(scene.state if state is None else state)
    r = np.asarray(fields["r"], np.float64)
    return r.reshape(len(r), -1), np.asarray(fields["f"], np.float64)


def nonlinear(x, rng):
    """A random smooth nonlinear field of the positions x ``(N, d)``."""
    k = rng.uniform(2.0, 5.0, x.shape[1])
    phase = rng.uniform(0, 2 * np.pi, x.shape[1])
    return np.sin(x @ k + phase[0]) + np.exp(x[:, 0]) * np.cos(3 * x[:, -1] + phase[-1])


# name: number of random particles in the unit box, probe radius
RANDOM = {1: (40, 0.15), 2: (250, 0.2), 3: (600, 0.3)}


def random_case(dim, seed):
    rng = np.random.default_rng(seed)
    n, radius = RANDOM[dim]
    x = rng.uniform(0.0, 1.0, (n, dim))
    return rng, x, nonlinear(x, rng), radius


# --------------------------------------------------------------------------- oracle tests
@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_probe_matches_the_numpy_oracle(tmp_path, dim, precision):
    """Random particles, a random nonlinear field, 12 random points in the box (some within
    R of a wall, one-sided): |probe - oracle| below 1e-12 max|f| in float64 (measured at
    most 8.6e-16) and 1e-5 max|f| in float32 (measured at most 4.1e-7); the float32 oracle
    uses the float32-rounded positions, values, point and radius. The Shepard value differs
    from both by up to 0.13 (2-D, 3-D) and 0.25 (1-D)."""
    rng, x, f, radius = random_case(dim, seed=dim)
    scene = make_scene(tmp_path, x, f, cells=4, precision=precision)
    xs, fs = held(scene)
    qs = rng.uniform(0.0, 1.0, (12, dim))
    got = probes(scene, qs, radius, KERNEL[dim])
    if precision == "single":
        qs, radius_held = qs.astype(np.float32), np.float64(np.float32(radius))
        tol = TOL32
    else:
        radius_held, tol = radius, TOL64
    want = np.array([oracle(xs, fs, q, radius_held, KERNEL[dim])[0] for q in qs])
    assert np.all(np.isfinite(want))
    np.testing.assert_allclose(got, want, rtol=0, atol=tol * np.max(np.abs(fs)))
    # and not the Shepard value: the first-order correction matters for a nonlinear field
    shep = np.array([shepard(xs, fs, q, radius_held, KERNEL[dim])[0] for q in qs])
    assert np.max(np.abs(shep - want)) > 1e3 * tol


def test_probe_of_a_vector_field_is_the_oracle_per_component(tmp_path):
    """A 2-component field: the probe has its shape, each component the oracle's."""
    rng, x, f, radius = random_case(2, seed=7)
    f2 = np.column_stack([f, np.cos(4 * x[:, 0]) * x[:, 1]])
    scene = make_scene(tmp_path, x, f2)
    q = np.array([0.37, 0.81])
    got = np.asarray(scene.evaluate_global(f"probe(f, {point_text(q)}, 0.2, Wp52220)", scene.state))
    assert got.shape == (2,)
    np.testing.assert_allclose(got, oracle(x, f2, q, 0.2, "Wp52220"), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- linear fields
LINEAR = {1: [2.0, 3.0], 2: [2.0, 3.0, -1.0], 3: [2.0, 3.0, -1.0, 0.5]}


def edge_points(dim):
    """Points within 0.05 of a wall or a corner of the unit box (support R cut off)."""
    pts = [[0.02] + [0.5] * (dim - 1), [0.97] + [0.4] * (dim - 1), [0.03] * dim, [0.98] * dim]
    if dim > 1:
        pts.append([0.5] * (dim - 1) + [0.01])
    return np.array(pts)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_linear_field_is_reproduced_in_the_interior_and_at_walls(tmp_path, dim):
    """f = 2 + 3x (- y + z/2) on random particles: the probe is f(q) to round-off (1e-12 of
    max|f|, scaled by 1e-3 / lambda where lambda < 1e-3; measured at most 3.6e-16 in 1-D,
    3.3e-16 in 2-D, 1.8e-15 in 3-D, and 1.3e-12 at the 3-D corner (0.98, 0.98, 0.98), where
    lambda = 3.3e-5) at random interior points and at points within 0.05 of the walls and
    corners, where the kernel support is cut and the neighbourhood is one-sided.

    Shepard alone is not exact there: the weighted centroid of a one-sided neighbourhood is
    not q, so sum w f / sum w is off by grad f . (centroid - q): measured 0.070 to 0.098
    (1-D), 0.037 to 0.108 (2-D), 0.11 to 0.23 (3-D) at the edge points (asserted > 0.03 at
    each), against at most 1.3e-12 * max|f| for the probe. (In the interior of a random
    layout it is off too, 1e-3 to 0.14, from the layout's own lopsidedness.)"""
    rng, x, _, radius = random_case(dim, seed=10 + dim)
    c = np.array(LINEAR[dim])

    def linear(p):
        return c[0] + np.atleast_2d(p) @ c[1:]

    scene = make_scene(tmp_path, x, linear(x))
    interior = rng.uniform(radius, 1.0 - radius, (6, dim))
    edges = edge_points(dim)
    qs = np.concatenate([interior, edges])
    got = probes(scene, qs, radius, KERNEL[dim])
    tol = np.array([solve_tolerance(x, q, radius, KERNEL[dim]) for q in qs])
    np.testing.assert_array_less(np.abs(got - linear(qs)), tol * np.max(np.abs(linear(x))))
    shep = np.array([shepard(x, linear(x), q, radius, KERNEL[dim])[0] for q in edges])
    shepard_error = np.abs(shep - linear(edges))
    assert np.all(shepard_error > 0.03), shepard_error


def test_smoke_scene_edge_probe_is_exact_and_shepard_is_not(tmp_path):
    """The documented smoke case: f = 2 + 3x - y on the 10 x 10 lattice of spacing 0.1,
    probe at (0.02, 0.5), R = 0.3, on the left wall: 1.56 to round-off; the Shepard value
    of the same neighbourhood is 1.56 + 3 * (centroid_x - 0.02) = 1.7242 (0.1642 off: the
    weighted centroid of the columns x = 0.05, 0.15, 0.25 is at x = 0.0747)."""
    scene = make_scene(
        tmp_path,
        dim=2,
        cell=0.3,
        grid="{gid: 0, gpos: 0|0, gsize: 1|1, gip_dist: 0.1|0.1}",
        fields="        - f: 2 + 3*elem(r,0,0) - elem(r,1,0)",
    )
    xs, fs = held(scene)
    q = np.array([0.02, 0.5])
    assert probes(scene, [q], 0.3, "Wp52220")[0] == pytest.approx(1.56, abs=1e-13)
    shep = shepard(xs, fs, q, 0.3, "Wp52220")[0]
    assert shep - 1.56 == pytest.approx(0.1642, abs=1e-4)


# --------------------------------------------------------------------------- convergence
def test_smooth_field_converges_at_second_order(tmp_path):
    """f = sin(2 pi x) cos(2 pi y) on lattices of spacing 1/20, 1/40, 1/80 in the unit box,
    R = 3 dx, 16 fixed points in [0.15, 0.85]^2: the largest error over the points falls
    ~4x per halving (measured 5.62e-2, 1.43e-2, 3.60e-3: ratios 3.92, 3.98, least-squares
    order 1.98); asserted: the fitted order in [1.85, 2.15] and each ratio above 3.4."""
    qs = np.random.default_rng(3).uniform(0.15, 0.85, (16, 2))
    exact = np.sin(2 * np.pi * qs[:, 0]) * np.cos(2 * np.pi * qs[:, 1])
    spacings = np.array([1 / 20, 1 / 40, 1 / 80])
    errors = []
    for k, dx in enumerate(spacings):
        folder = tmp_path / str(k)
        folder.mkdir()
        scene = make_scene(
            folder,
            dim=2,
            cell=0.25,
            grid=f"{{gid: 0, gpos: 0|0, gsize: 1|1, gip_dist: {float(dx)!r}|{float(dx)!r}}}",
            fields="        - f: sin(2*pi*elem(r,0,0))*cos(2*pi*elem(r,1,0))",
        )
        got = probes(scene, qs, 3 * dx, "Wp52220")
        errors.append(np.max(np.abs(got - exact)))
    errors = np.array(errors)
    order = np.polyfit(np.log(spacings), np.log(errors), 1)[0]
    assert 1.85 <= order <= 2.15, (errors, order)
    assert np.all(errors[:-1] / errors[1:] > 3.4), errors


# --------------------------------------------------------------------------- fallbacks
@pytest.mark.parametrize("precision", ["double", "single"])
def test_collinear_particles_give_shepard_and_an_empty_probe_gives_nan(tmp_path, precision):
    """Particles on the line y = 0.5 in 2-D (moment matrix singular: smallest normalised
    eigenvalue ~1e-16 in exact arithmetic on the held inputs): probes off the line, up to
    0.95 R from it, and on it are sum w f / sum w (to 1e-12, float32 to 1e-5); a probe with
    only two particles within R (fewer than d + 1) too; NaN with none within R.

    In float32 this failed with the threshold 1e-8 of the first version: the float32 moments
    and eigvalsh leave an eigenvalue of ~1e-7 on a singular matrix, which passed as regular
    and gave NaN at 0.75 R and 1.92 instead of 1.03 at 0.9 R (now the threshold scales with
    sqrt(eps): 2.3e-4 in float32)."""
    rng = np.random.default_rng(5)
    x = np.column_stack([np.sort(rng.uniform(0.0, 1.0, 30)), np.full(30, 0.5)])
    f = np.sin(5 * x[:, 0]) + x[:, 0] ** 2
    scene = make_scene(tmp_path, x, f, precision=precision)
    xs, fs = held(scene)
    tol = TOL64 if precision == "double" else TOL32
    gap = xs[1:, 0] - xs[:-1, 0]
    two = np.argmin(np.abs(gap - np.median(gap)))  # two particles 0.03 apart, ~0.03 away
    radius2 = 0.6 * gap[two] + 0.5 * gap[two]
    mid = 0.5 * (xs[two, 0] + xs[two + 1, 0])
    cases = [((0.43, 0.5 + dy), 0.2) for dy in (0.02, 0.1, 0.15, 0.18, 0.19)]
    cases += [((0.61, 0.5), 0.15), ((mid, 0.5 + 0.5 * gap[two]), radius2)]
    for q, radius in cases:
        if precision == "single":
            q, radius = np.float32(q).astype(np.float64), float(np.float32(radius))
        assert moment_eigenvalue(xs, q, radius, "Wp52220") < SINGULAR
        got = probes(scene, [q], radius, "Wp52220")[0]
        assert got == pytest.approx(shepard(xs, fs, q, radius, "Wp52220")[0], abs=tol), q
    _, w = weights(xs, cases[-1][0], radius2, "Wp52220")
    assert np.count_nonzero(w) == 2
    far = probes(scene, [(0.5, 0.8), (0.4, 0.71)], 0.2, "Wp52220")
    assert np.all(np.isnan(far))


def test_non_finite_values_outside_the_radius_do_not_enter(tmp_path):
    """f = inf at one particle far from the probe and NaN at another: the probe is the
    oracle over the particles within R (before the fix, w_j f_j = 0 * inf made every probe
    of the scene NaN); a probe whose neighbourhood holds the inf is not finite."""
    rng, x, f, radius = random_case(2, seed=71)
    far = np.argsort(np.linalg.norm(x - 0.9, axis=1))[:2]
    f = f.copy()
    f[far] = [np.inf, np.nan]
    scene = make_scene(tmp_path, x, f)
    qs = np.array([[0.3, 0.3], [0.1, 0.6], [0.5, 0.5]])
    got = probes(scene, qs, radius, "Wp52220")
    keep = np.isfinite(f)
    for q in qs:
        assert np.linalg.norm(x[far] - q, axis=1).min() > radius
    want = np.array([oracle(x[keep], f[keep], q, radius, "Wp52220")[0] for q in qs])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL64 * np.max(np.abs(f[keep])))
    assert not np.isfinite(probes(scene, [x[far[0]] + 0.01], radius, "Wp52220")[0])


# --------------------------------------------------------------------------- periodic axis
def test_probe_near_a_periodic_boundary_uses_particles_across_it(tmp_path):
    """x periodic (length 1), y cutoff: probes within R of x = 0 or x = 1 match the oracle
    with the minimum image to 1e-12 and differ from a plain-offset oracle (the particles
    across the boundary count); a point given one period outside the box (x = 1.03) is the
    probe at x = 0.03."""
    rng, x, f, radius = random_case(2, seed=21)
    scene = make_scene(tmp_path, x, f, boundary="periodic|cutoff")
    period = np.array([1.0, 0.0])
    qs = np.array([[0.03, 0.5], [0.98, 0.3], [0.0, 0.62], [0.01, 0.99]])
    got = probes(scene, qs, radius, "Wp52220")
    want = np.array([oracle(x, f, q, radius, "Wp52220", period)[0] for q in qs])
    plain = np.array([oracle(x, f, q, radius, "Wp52220")[0] for q in qs])
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL64 * np.max(np.abs(f)))
    assert np.min(np.abs(plain - want)) > 1e-3
    shifted = probes(scene, [[1.03, 0.5]], radius, "Wp52220")[0]
    assert shifted == pytest.approx(got[0], abs=1e-12)


# --------------------------------------------------------------------------- dead particles
def test_dead_particles_are_ignored(tmp_path):
    """A sink removes the particles with x < 0.3 in the first step (their slots keep their
    positions, within R of the probes): probes near them match the oracle over the living
    particles only; probes whose whole neighbourhood died, at (0.08, 0.5) and the lower
    corner, are NaN; before the step all were finite."""
    rng, x, f, radius = random_case(2, seed=31)
    sink = "  sink:\n    condition: lt(elem(r,0,0), 0.3)"
    scene = make_scene(tmp_path, x, f, tail=sink)
    qs = np.array([[0.35, 0.5], [0.42, 0.1], [0.6, 0.6], [0.08, 0.5], [0.02, 0.02]])
    before = probes(scene, qs, radius, "Wp52220")
    assert np.all(np.isfinite(before))
    state = jax.jit(scene.step)(scene.params, scene.state)
    alive = np.asarray(state.alive)
    xs, fs = held(scene, state)
    assert alive.sum() == np.sum(x[:, 0] >= 0.3) and 0 < alive.sum() < len(alive)
    dead_near = np.linalg.norm(xs[~alive][:, None] - qs[None], axis=-1).min(axis=0)
    assert np.all(dead_near[[0, 1, 3, 4]] < radius)  # would count if they were not masked
    assert dead_near[2] > radius  # (0.6, 0.6): a control away from the dead
    got = probes(scene, qs, radius, "Wp52220", state=state)
    want = np.array([oracle(xs[alive], fs[alive], q, radius, "Wp52220")[0] for q in qs])
    np.testing.assert_allclose(got[:3], want[:3], rtol=0, atol=TOL64 * np.max(np.abs(f)))
    assert np.abs(got[0] - before[0]) > 1e-3  # the dead did count before
    assert np.all(np.isnan(got[3:])) and np.all(np.isnan(want[3:]))


# --------------------------------------------------------------------------- moving probe, output
MOVING = dict(
    constants="        - P1: 0.433|0.271",
    variables="        - X: 0.2\n        - g: 0",
    equations="      - move: X = X + 0.07\n      - probe: g = probe(f, X|0.5, 0.2, Wp52220)",
    tail="""  output:
    file: moving.txt
    time: T
    data: X|g|probe(f, X|0.5, 0.2, Wp52220)
  output:
    file: fixed.txt
    data: probe(f, P1, 0.2, Wp52220)|probe(f, 3|3, 0.2, Wp52220)
  parameter_space:
    simulated_time: 0.5
    print_interval: 0.1""",
)


def test_moving_probe_follows_its_variable_and_output_series_are_written(tmp_path):
    """g = probe(f, X|0.5, ...) with X = X + 0.07 each step (dt = 0.1): after n steps g is the
    oracle at X = 0.2 + 0.07 n; the output series file has a row per frame with t, X, g, the
    same probe; a second series file a fixed probe and a probe outside the particles (nan);
    all to 1e-12 of max|f|."""
    rng, x, f, radius = random_case(2, seed=41)
    scene = make_scene(tmp_path, x, f, **MOVING)
    result = scene.run(tmp_path / "out", vtk=False, hdf5=False)
    rows = np.loadtxt(tmp_path / "out" / "moving.txt")
    fixed_rows = np.loadtxt(tmp_path / "out" / "fixed.txt")
    assert rows.shape == (5, 4) and fixed_rows.shape == (5, 3)
    steps = np.arange(1, 6)
    np.testing.assert_allclose(rows[:, 0], 0.1 * steps, atol=1e-12)
    np.testing.assert_allclose(fixed_rows[:, 0], 0.1 * steps, atol=1e-12)
    np.testing.assert_allclose(rows[:, 1], 0.2 + 0.07 * steps, atol=1e-12)
    moving = np.array([oracle(x, f, (xq, 0.5), 0.2, "Wp52220")[0] for xq in rows[:, 1]])
    fixed = oracle(x, f, (0.433, 0.271), 0.2, "Wp52220")[0]
    atol = TOL64 * np.max(np.abs(f))
    np.testing.assert_allclose(rows[:, 2], moving, rtol=0, atol=atol)  # g, in the step
    np.testing.assert_allclose(rows[:, 3], moving, rtol=0, atol=atol)  # the output's own
    np.testing.assert_allclose(fixed_rows[:, 1], fixed, rtol=0, atol=atol)
    assert np.all(np.isnan(fixed_rows[:, 2]))
    assert np.ptp(moving) > 0.1  # the probe moved through a varying field
    assert float(result.state.variables["g"]) == pytest.approx(moving[-1], abs=atol)


# --------------------------------------------------------------------------- gradients
def central(loss, params, name, h=1e-6):
    plus = float(loss({**params, name: params[name] + h}))
    minus = float(loss({**params, name: params[name] - h}))
    return (plus - minus) / (2 * h)


def test_gradient_with_respect_to_a_field_constant_is_the_probe_of_its_derivative(tmp_path):
    """f = c (2 + 3x - y) on random particles: d probe / dc is 2 + 3 qx - qy (the probe is
    linear in c and exact for linear fields), to 1e-12, and matches central differences."""
    rng, x, _, radius = random_case(2, seed=51)
    scene = make_scene(
        tmp_path,
        x,
        constants="        - c: 1.5",
        fields="        - f: c*(2 + 3*elem(r,0,0) - elem(r,1,0))",
    )
    q = (0.04, 0.63)  # on a wall: one-sided

    def loss(p):
        expr = f"probe(f, {point_text(q)}, {radius!r}, Wp52220)"
        return scene.evaluate_global(expr, scene.init(p), p)

    grad = jax.grad(loss)(scene.params)["c"]
    assert float(grad) == pytest.approx(2 + 3 * q[0] - q[1], abs=1e-12)
    assert float(grad) == pytest.approx(central(loss, scene.params, "c"), rel=1e-8)


@pytest.mark.parametrize("where", ["between", "on a particle"])
def test_gradient_with_respect_to_the_point_matches_finite_differences(tmp_path, where):
    """d probe / d(px, py) of a nonlinear field on a jittered lattice, at a generic point
    and at a point exactly on a particle (distance 0: the sqrt guard), is finite and equals
    central differences (step 1e-6) to 1e-7 relative (measured at most 2.7e-10)."""
    rng = np.random.default_rng(61)
    g = (np.arange(10) + 0.5) / 10
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    x = x + rng.uniform(-0.03, 0.03, x.shape)
    f = nonlinear(x, rng)
    scene = make_scene(tmp_path, x, f, constants="        - px: 0.4\n        - py: 0.5")
    xs, _ = held(scene)
    params = dict(scene.params)
    if where == "on a particle":
        k = 44
        params["px"], params["py"] = xs[k, 0], xs[k, 1]
    else:
        params["px"], params["py"] = np.float64(0.437), np.float64(0.512)

    def loss(p):
        return scene.evaluate_global("probe(f, px|py, 0.25, Wp52220)", scene.state, p)

    grad = jax.grad(loss)(params)
    for name in ("px", "py"):
        assert np.isfinite(float(grad[name])), name
        fd = central(loss, params, name)
        assert abs(fd) > 1e-3
        assert float(grad[name]) == pytest.approx(fd, rel=1e-7), name


# --------------------------------------------------------------------------- errors
@pytest.fixture(scope="module")
def small_scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("errors")
    return make_scene(
        folder,
        dim=2,
        cell=0.3,
        constants="        - P1: 0.433|0.271",
        grid="{gid: 0, gpos: 0|0, gsize: 1|1, gip_dist: 0.1|0.1}",
        fields="        - f: 2 + 3*elem(r,0,0) - elem(r,1,0)",
    )


@pytest.mark.parametrize(
    "expr, fragment",
    [
        ("probe(f, r, 0.3, Wp52220)", "probe point must be one 2-D position for the whole scene"),
        ("probe(f, 0.3, 0.3, Wp52220)", "probe point must be one 2-D position"),
        ("probe(f, 0.1|0.2|0.3, 0.3, Wp52220)", "probe point must be one 2-D position"),
        ("probe(f, P1, 0.3|0.3, Wp52220)", "probe radius must be one scalar"),
        ("probe(f, P1, 0.3*elem(r,0,0), Wp52220)", "probe radius must be one scalar"),
        ("probe(f, P1, -0.3, Wp52220)", "probe radius must be positive, got -0.3"),
        ("probe(f, P1, 0, Wp52220)", "probe radius must be positive, got 0"),
        ("probe(1, P1, 0.3, Wp52220)", "probe interpolates a field: one value per particle"),
        ("probe(T, P1, 0.3, Wp52220)", "probe interpolates a field"),
        ("probe(f, P1, 0.3, Wp52230)", "kernel Wp52230 is 3-D but the scene is 2-D"),
        ("probe(f, P1, 0.3, Wp52210)", "kernel Wp52210 is 1-D but the scene is 2-D"),
    ],
)
def test_bad_probes_raise_sfl_errors_naming_the_problem(small_scene, expr, fragment):
    with pytest.raises(SFLError, match=fragment):
        small_scene.evaluate_global(expr, small_scene.state)


def test_bad_probe_in_an_equation_fails_the_scene_check(tmp_path):
    """A per-particle point in an equation: ``scene.check()`` (``nauticle check``) names the
    problem and the equation."""
    scene = make_scene(
        tmp_path,
        dim=2,
        cell=0.3,
        grid="{gid: 0, gpos: 0|0, gsize: 1|1, gip_dist: 0.1|0.1}",
        variables="        - g: 0",
        fields="        - f: elem(r,0,0)",
        equations="      - bad: g = probe(f, r, 0.3, Wp52220)",
    )
    with pytest.raises(SFLError, match="probe point must be one 2-D position") as info:
        scene.check()
    assert "equations" in str(info.value) and "'bad'" in str(info.value)


def test_probe_in_sfl_evaluate_needs_a_particle_scene():
    with pytest.raises(SFLError, match=r"needs a particle scene \(it cannot run in sfl.evaluate\)"):
        sfl.evaluate("probe(x, 0.1|0.2, 0.3, Wp52220)", x=np.ones(3))
