"""The kuramoto operator against a brute-force NumPy implementation (operators/laws.py).

kuramoto(theta, R, kernel) = sum_j sin(theta_j - theta_i) W(d_ij, R') over d_ij < R',
R' = R + 1e-6 (the inclusive radius of the module docstring). Random phases on jittered
points (read with grid `file:`) and on lattices of spacing R or R/2, where neighbours (and,
at symmetric walls, mirror images) sit exactly at d = R and count only because the radius
is inclusive. The oracle loops over all pairs, with the minimum image on periodic axes and
every mirror image on symmetric ones; the engine uses its neighbour list. Agreement is to
round-off, float64: rtol 1e-12 and atol 1e-12 times max_i sum_j W_ij (the largest |value|
possible), ~10^4 unit round-offs for sums of at most ~40 terms and the engine's sin/cos
product expansion (observed: below 2e-16 of max_i sum_j W_ij).
"""

import numpy as np
import pytest

from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene
from operators import REGISTRY
from operators.kernels import kernel_by_name
from tests.oracle import mirror_images

INCLUSIVE = 1e-6  # neighbours count up to R + 1e-6, the kernel is evaluated there too
TOL = 1e-12


def jittered(n_side, rng):
    """An n_side x n_side grid in the unit square, each point moved by up to 0.3 spacings."""
    g = (np.arange(n_side) + 0.5) / n_side
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    return x + rng.uniform(-0.3, 0.3, x.shape) / n_side


def lattice(n_side, dim):
    """Cell-centred lattice of spacing 1/n_side in the unit box."""
    g = (np.arange(n_side) + 0.5) / n_side
    return np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim)


# name: (points, boundary, kernel, radius, cell size); every box is the unit box
LAYOUTS = {
    "periodic-2d-jittered": (lambda rng: jittered(12, rng), "periodic", "Wp11120", 0.23, 0.25),
    "cutoff-2d-jittered": (lambda rng: jittered(12, rng), "cutoff", "Wp52220", 0.2, 0.25),
    "symmetric-2d-jittered": (lambda rng: jittered(12, rng), "symmetric", "Wp32220", 0.24, 0.25),
    "cutoff-2d-lattice": (lambda rng: lattice(10, 2), "cutoff", "Wp01120", 0.1, 0.1),
    # spacing R/2: a wall particle's neighbour's mirror image is exactly R away from it
    "symmetric-2d-lattice": (lambda rng: lattice(20, 2), "symmetric", "Wp01120", 0.1, 0.1),
    "periodic-1d-lattice": (lambda rng: lattice(20, 1), "periodic", "Wp11110", 0.1, 0.1),
}


def images(x, theta, boundary):
    """Every particle and, on symmetric walls, its mirror images (x -> -x, x -> 2 - x)."""
    if boundary == "symmetric":
        pos, src = mirror_images(x)
        return pos, theta[src]
    return x, theta


def reference(x, theta, boundary, kernel, radius):
    """sum_j sin(theta_j - theta_i) W(d_ij, R') over d_ij < R' = radius + 1e-6, all pairs."""
    k = kernel_by_name(kernel)
    reach = radius + INCLUSIVE
    pos, phase = images(x, theta, boundary)
    out, weight = np.zeros(len(x)), np.zeros(len(x))
    for i in range(len(x)):
        r = pos - x[i]
        if boundary == "periodic":
            r -= np.round(r)
        d = np.linalg.norm(r, axis=1)
        near = d < reach
        w = np.asarray(k.value(d[near], reach))
        out[i] = np.sum(np.sin(phase[near] - theta[i]) * w)
        weight[i] = np.sum(w)
    return out, weight


def scene_for(folder, x, theta, boundary, kernel, radius, cell):
    """A scene with the points x and the phases theta in the unit box."""
    dim = x.shape[1]
    np.savetxt(folder / "points.txt", x)
    np.savetxt(folder / "theta.txt", theta[:, None])
    join = "|".join
    n_cells = round(1.0 / cell)
    text = f"""
simulation:
  case:
    workspace:
      particle_system:
        domain:
          cell_size: {join([str(cell)] * dim)}
          minimum: {join(["0"] * dim)}
          maximum: {join([str(n_cells)] * dim)}
          boundary: {join([boundary] * dim)}
        grid: {{file: points.txt}}
      fields:
        - theta: 0
          file: theta.txt
        - out: 0
    equations:
      - use: out = kuramoto(theta, {radius}, {kernel})
"""
    return Scene(case_from_text(text, file=folder / "scene.yaml"))


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_kuramoto_matches_brute_force(layout, tmp_path):
    points, boundary, kernel, radius, cell = LAYOUTS[layout]
    rng = np.random.default_rng(11)
    x = points(rng)
    theta = rng.uniform(0.0, 2 * np.pi, len(x))
    scene = scene_for(tmp_path, x, theta, boundary, kernel, radius, cell)
    got = np.asarray(scene.evaluate_global(f"kuramoto(theta, {radius}, {kernel})", scene.state))
    want, weight = reference(x, theta, boundary, kernel, radius)
    assert got.shape == want.shape
    assert np.max(np.abs(want)) > 0.1 * np.max(weight)  # random phases: far from a zero sum
    np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL * np.max(weight))


def test_every_interaction_law_has_an_oracle():
    # kuramoto: here; nbody: tests/physics/test_nbody.py; spring: tests/physics/test_springs.py;
    # md, md_energy: tests/physics/test_lennard_jones.py; dvm: tests/physics/test_dvm.py;
    # sfm: tests/physics/test_sfm.py; neighbors, occlusion: tests/operators/test_cones.py;
    # dem_l, dem_a, dem_energy: tests/physics/test_dem.py (with Mindlin's spring:
    # tests/physics/test_dem_mindlin.py); collision_handler: tests/operators/test_collision_handler.py
    laws = {n for n, s in REGISTRY.functions.items() if s.category == "interaction"}
    vortex_crowd_cones = {"dvm", "sfm", "neighbors", "occlusion"}
    dem = {"dem_l", "dem_a", "dem_energy", "collision_handler"}
    assert laws == {"kuramoto", "nbody", "spring", "md", "md_energy"} | vortex_crowd_cones | dem


def test_lattice_neighbours_at_the_radius_count():
    """The oracle's tophat weights count the lattice neighbours at exactly d = R."""
    reach = 0.1 + INCLUSIVE
    x = lattice(10, 2)  # spacing R: itself and 4 axis neighbours
    _, weight = reference(x, np.zeros(len(x)), "cutoff", "Wp01120", 0.1)
    counts = np.rint(weight * np.pi * reach**2).astype(int)
    inner = np.all((x > 0.1) & (x < 0.9), axis=1)
    assert np.all(counts[inner] == 5) and np.all(counts[~inner] < 5)
    x = lattice(20, 2)  # spacing R/2: 13, walls filled by mirror images
    _, weight = reference(x, np.zeros(len(x)), "symmetric", "Wp01120", 0.1)
    assert np.all(np.rint(weight * np.pi * reach**2) == 13)
