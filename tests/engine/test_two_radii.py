"""A scene with two interaction radii matches brute force.

One neighbour list serves every pair operator of a scene: it is built for the largest radius
(``Interactions.radius``) and each operator masks the pairs by its own radius
(``PairContext.kernel_terms``, cached per kernel, radius expression and inclusiveness). Here
five equations of one step use two radii R1 = 1.4 dx < R2 = 2.5 dx and two kernels:

* ``s1``, ``s2``: Shepard sums ``sph_S(1, m, rho, Wp52220, R)`` with R1 and with R2 (same
  kernel, so only the radius tells their cache entries apart);
* ``L``: ``sph_L0(s1, m, rho, Wp32220, R2)``, the Laplacian of the ``s1`` just assigned in the
  same step, with the large radius;
* ``g``: ``sph_G00(theta, m, rho, Wp32220, R1)``, a vector, with the small radius;
* ``k``: ``kuramoto(theta, R1, Wp52220)``: the kernel and radius of ``s1`` but inclusive
  (counted, and the kernel evaluated, at R1 + 1e-6).

Particles: a seeded, jittered 12 x 12 grid in the unit box (read with grid ``file:``), random
masses, densities and phases (field ``file:``), boundaries periodic, symmetric (mirror walls)
and cutoff on both axes. After one jitted ``scene.step`` every field is compared with a NumPy
oracle over all pairs (minimum image on periodic axes, every mirror image on symmetric ones)
with the kernels written out again from their formulas (operators/kernels.py docstring).
Float64, rtol 1e-12 and atol 1e-12 times max |value| of the field (observed: below 1e-15
of it). The same oracle with the radii swapped differs by O(1) (and kuramoto with a
non-inclusive radius by ~1e-5), so an operator given the wrong radius or the wrong cache
entry fails. The symmetric scene is run a second time with the dense (N, N+G+1) weighted sums
switched off, so both layouts of ``weighted_sum`` (matrix product and gather) are checked
(a spy on ``dense_weights`` confirms which one each run traced).
"""

import jax
import numpy as np
import pytest

from nauticle_jax import interactions
from nauticle_jax.case import case_from_text
from nauticle_jax.scene import Scene
from tests.oracle import mirror_images

N_SIDE = 12
DX = 1 / 12
R1, R2 = 1.4 * DX, 2.5 * DX  # the SFL constants below compute these same floats
INCLUSIVE = 1e-6  # kuramoto counts neighbours up to R + 1e-6
SELF = 1e-6  # pairs closer than this are the particle itself
TOL = 1e-12

SCENE = """
simulation:
  case:
    workspace:
      constants:
        - dx: 1/12
        - R1: 1.4*dx
        - R2: 2.5*dx
      variables:
        - dt: 0.1
      particle_system:
        domain: {{cell_size: 0.25|0.25, minimum: 0|0, maximum: 4|4, boundary: {b}|{b}}}
        grid: {{file: points.txt}}
      fields:
        - m: 0
          file: m.txt
        - rho: 0
          file: rho.txt
        - theta: 0
          file: theta.txt
        - s1: 0
        - s2: 0
        - L: 0
        - g: 0|0
        - k: 0
    equations:
      - shepard1: s1 = sph_S(1, m, rho, Wp52220, R1)
      - shepard2: s2 = sph_S(1, m, rho, Wp52220, R2)
      - laplace: L = sph_L0(s1, m, rho, Wp32220, R2)
      - gradient: g = sph_G00(theta, m, rho, Wp32220, R1)
      - sync: k = kuramoto(theta, R1, Wp52220)
"""


# --- the kernels, from their formulas (2-D; h = R/2, q = r/h, zero for r >= R) ---------------
def wendland(r, R, derivative=False):
    h = R / 2
    q = np.where(r < R, r / h, 0.0)
    c = 7 / (4 * np.pi * h**2)
    val = c / h * (-5 * q * (1 - q / 2) ** 3) if derivative else c * (1 - q / 2) ** 4 * (2 * q + 1)
    return np.where(r < R, val, 0.0)


def cubic(r, R, derivative=False):
    h = R / 2
    q = np.where(r < R, r / h, 0.0)
    c = 10 / (7 * np.pi * h**2)
    if derivative:
        val = c / h * np.where(q < 1, 0.75 * (3 * q**2 - 4 * q), -0.75 * (2 - q) ** 2)
    else:
        val = c * np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2 - q) ** 3)
    return np.where(r < R, val, 0.0)


# --- the oracle ----------------------------------------------------------------------------
def images(x, boundary):
    """All particles and, on symmetric walls, their mirror images (x -> -x, x -> 2 - x);
    returns the positions and, for each, the index of the particle it copies."""
    if boundary == "symmetric":
        return mirror_images(x)
    return x, np.arange(len(x))


def brute_force(x, f, boundary, r_small, r_large):
    """Every field of the scene, from all (i, j) pairs; the radii are arguments so that the
    same oracle with them swapped shows what a wrong radius would give."""
    pos, src = images(x, boundary)
    r_ji = pos[None, :, :] - x[:, None, :]  # (N, M, 2)
    if boundary == "periodic":
        r_ji -= np.round(r_ji)  # unit box: minimum image
    d = np.linalg.norm(r_ji, axis=-1)
    safe = np.where(d > SELF, d, 1.0)
    m, rho, theta = f["m"], f["rho"], f["theta"]
    V_j = (m / rho)[src][None, :]  # m_j / rho_j per pair

    def near(R):
        return (d > SELF) & (d < R)

    def shepard(R):
        w = np.where(near(R), wendland(d, R), 0.0)
        return np.sum(V_j * w, axis=1) + m / rho * wendland(np.zeros(()), R)

    s1, s2 = shepard(r_small), shepard(r_large)
    F_large = np.where(near(r_large), cubic(d, r_large, True) / safe, 0.0)
    L = np.sum(2 * (s1[:, None] - s1[src][None, :]) * V_j * F_large, axis=1)
    F_small = np.where(near(r_small), cubic(d, r_small, True) / safe, 0.0)
    dtheta = theta[src][None, :] - theta[:, None]
    g = np.sum(-(dtheta * V_j * F_small)[..., None] * r_ji, axis=1)
    reach = r_small + INCLUSIVE
    w = np.where(near(reach), wendland(d, reach), 0.0)
    k = np.sum(np.sin(dtheta) * w, axis=1)
    return {"s1": s1, "s2": s2, "L": L, "g": g, "k": k}


def jittered(rng):
    """The N_SIDE x N_SIDE cell-centred grid of the unit box, each point moved by up to 0.3
    spacings per axis (never on a wall, never two points within 0.4 spacings)."""
    g = (np.arange(N_SIDE) + 0.5) * DX
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    return x + rng.uniform(-0.3, 0.3, x.shape) * DX


@pytest.fixture(scope="module")
def particles():
    rng = np.random.default_rng(2024)
    x = jittered(rng)
    n = len(x)
    fields = {
        "m": rng.uniform(0.5, 1.5, n) * DX**2,
        "rho": rng.uniform(0.8, 1.2, n),
        "theta": rng.uniform(0.0, 2 * np.pi, n),
    }
    return x, fields


def stepped(folder, x, fields, boundary):
    """The scene for ``boundary`` and its fields after one jitted step."""
    np.savetxt(folder / "points.txt", x)
    for name, values in fields.items():
        np.savetxt(folder / f"{name}.txt", values[:, None])
    scene = Scene(case_from_text(SCENE.format(b=boundary), file=folder / "scene.yaml"))
    state = jax.jit(scene.step)(scene.params, scene.state)
    assert not bool(state.neighbours.did_overflow)
    got = {name: np.asarray(v) for name, v in scene.fields(state).items()}
    return scene, state, got


CASES = {
    "periodic": ("periodic", True),
    "symmetric": ("symmetric", True),
    "cutoff": ("cutoff", True),
    "symmetric-gather": ("symmetric", False),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_two_radii_match_brute_force(case, particles, tmp_path, monkeypatch):
    boundary, dense = CASES[case]
    if not dense:  # no (N, N+G+1) matrix: weighted sums gather over the (N, K) list
        monkeypatch.setattr(interactions, "DENSE_RATIO", 0.0)
    built = []  # the dense matrices traced (one per kernel entry of a weighted sum)
    dense_weights = interactions.nb.dense_weights
    monkeypatch.setattr(
        interactions.nb, "dense_weights", lambda *a: built.append(1) or dense_weights(*a)
    )
    x, fields = particles
    scene, state, got = stepped(tmp_path, x, fields, boundary)

    # one list, for the larger radius; the smaller one only masks
    inter = scene.program.interactions
    assert inter.radius == pytest.approx(R2, rel=1e-15)
    radii = {need.radius_text for need in scene.plan.pair_needs}
    assert radii == {"R1", "R2"}
    nl = state.neighbours
    assert (nl.sentinel + 1 <= interactions.DENSE_RATIO * nl.capacity) == dense
    assert bool(built) == dense
    if boundary == "symmetric":
        assert nl.ghost_capacity > 0

    # the inputs the engine read are the oracle's
    np.testing.assert_allclose(got["r"], x, rtol=0, atol=1e-15)
    for name in fields:
        np.testing.assert_allclose(got[name], fields[name], rtol=1e-15)

    want = brute_force(x, fields, boundary, R1, R2)
    swapped = brute_force(x, fields, boundary, R2, R1)
    sharp = brute_force(x, fields, boundary, R1 - INCLUSIVE, R2)  # kuramoto not inclusive
    for name, ref in want.items():
        scale = np.max(np.abs(ref))
        assert got[name].shape == ref.shape, name
        assert scale > 0 and np.all(np.isfinite(got[name])), name
        np.testing.assert_allclose(got[name], ref, rtol=TOL, atol=TOL * scale, err_msg=name)
        # the other radius gives something else by far more than the tolerance
        assert np.max(np.abs(swapped[name] - ref)) > 0.05 * scale, name
    # inclusive radius: kuramoto's entry is not s1's even though both read (Wp52220, R1)
    assert np.max(np.abs(sharp["k"] - want["k"])) > 1e3 * TOL * np.max(np.abs(want["k"]))
