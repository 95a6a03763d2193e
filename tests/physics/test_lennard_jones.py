"""The Lennard-Jones law ``md(eps, sigma, rcut[, shift])`` and ``md_energy`` (operators/md.py).

* Oracle: a double loop in float64 over jittered particles with per-particle eps and sigma
  (Lorentz-Berthelot mixing) in periodic, cutoff and symmetric boxes, every shift, in
  float64 and float32; the sign of a single pair (repulsive at d = sigma, zero force and
  V = -eps at 2^(1/6) sigma, attractive beyond).
* Static triangular lattices at the pair minimum: zero force on interior particles (by
  symmetry; the second and third shells inside rcut act too), nonzero at the edge of a
  finite patch, the analytic energy per particle; and zero force everywhere on the
  periodic lattice of cases/lennard_jones.yaml.
* -grad fsum(md_energy) = md to 1e-8 (float64; jax.grad through the engine) for every shift;
  finite gradients where particles coincide and slots are empty.
* Dynamics (cases/lennard_jones.yaml, velocity Verlet): no energy drift and a fluctuation
  ~dt^2 in a crystal and in the fluid; total momentum conserved to round-off; float32 too.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nauticle_jax as nj
from nauticle_jax.case import case_from_text
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene
from sfl import SFLArgumentError, SFLShapeError
from tests.oracle import mirror_images

CASE = "cases/lennard_jones.yaml"
RMIN = 2 ** (1 / 6)  # the pair minimum, in units of sigma
RC = 2.5
CRYSTAL = {"rho": "2/(sqrt(3)*2^(1/3))", "T0": 0.1}  # case overrides: spacing 2^(1/6)


def lj_pair(d, eps, sig, rc, shift):
    """Radial force f = -dV/dd (positive: repulsive) and energy of one pair, float64."""

    def v(x):
        return 4 * eps * ((sig / x) ** 12 - (sig / x) ** 6)

    def f(x):
        return 24 * eps * (2 * (sig / x) ** 12 - (sig / x) ** 6) / x

    force, energy = f(d), v(d)
    if shift >= 1:
        energy = energy - v(rc)
    if shift == 2:
        force = force - f(rc)
        energy = energy + (d - rc) * f(rc)
    return force, energy


def lj_oracle(x, eps, sig, box, boundary, rc=RC, shift=1):
    """Forces ``(N, d)`` and energies ``1/2 sum_j V`` ``(N,)`` over every pair (and mirror
    image) with 1e-6 < d < rc, the minimum image on periodic boxes; also the sums over the
    pairs of the magnitudes of the repulsive and attractive parts of the force and of the
    energy per particle (the scales of round-off)."""
    pos, src = (x, np.arange(len(x)))
    if boundary == "symmetric":
        pos, src = mirror_images(x, 0.0, box)
    force, energy = np.zeros_like(x), np.zeros(len(x))
    scale, v_scale = np.zeros(len(x)), np.zeros(len(x))
    for i in range(len(x)):
        r = pos - x[i]
        if boundary == "periodic":
            r -= box * np.round(r / box)
        d = np.linalg.norm(r, axis=1)
        near = (d > 1e-6) & (d < rc)
        j = src[near]
        s_ij, e_ij = (sig[i] + sig[j]) / 2, np.sqrt(eps[i] * eps[j])
        f, v = lj_pair(d[near], e_ij, s_ij, rc, shift)
        force[i] = np.sum(-(f / d[near])[:, None] * r[near], axis=0)
        energy[i] = 0.5 * v.sum()
        # the repulsive and attractive parts apart: they cancel near the minimum
        x6 = (s_ij / d[near]) ** 6
        scale[i] = np.sum(24 * e_ij * (2 * x6**2 + x6) / d[near])
        v_scale[i] = 0.5 * np.sum(4 * e_ij * (x6**2 + x6))
    return force, energy, scale, v_scale


SCENE = """
simulation:
  case:
    workspace:
      constants:
        - rc: {rc}
      particle_system:
        domain:
          cell_size: {cell}|{cell}
          minimum: 0|0
          maximum: {cells}|{cells}
          boundary: {boundary}|{boundary}
        grid: {{gid: 0, file: points.txt}}
      fields:
        - eps: 1
          file: eps.txt
        - sig: 1
          file: sig.txt
        - f: 0|0
        - e: 0
    equations:
      - force: f = md(eps, sig, rc, 1)
      - energy: e = md_energy(eps, sig, rc, 1)
"""


def write_scene(folder, x, eps=None, sig=None, boundary="cutoff", cells=4, cell=RC, **kw):
    """A scene of the points ``x`` whose equations use md (the neighbour radius rc)."""
    eps = np.ones(len(x)) if eps is None else eps
    sig = np.ones(len(x)) if sig is None else sig
    np.savetxt(folder / "points.txt", x, fmt="%.17g")
    np.savetxt(folder / "eps.txt", eps[:, None], fmt="%.17g")
    np.savetxt(folder / "sig.txt", sig[:, None], fmt="%.17g")
    text = SCENE.format(rc=RC, cell=cell, cells=cells, boundary=boundary)
    return Scene(case_from_text(text, file=folder / "scene.yaml"), **kw)


def jittered(n_side, box, rng, jitter=0.1):
    """An n_side^2 cell-centred lattice in [0, box)^2, each point moved by up to ``jitter``
    spacings (no pair closer than 0.8 spacings: finite LJ forces)."""
    g = (np.arange(n_side) + 0.5) * box / n_side
    x = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    return x + rng.uniform(-jitter, jitter, x.shape) * box / n_side


def triangular(nx, ny, a, origin=(0.0, 0.0)):
    """nx by ny nodes of a triangular lattice of spacing ``a`` (rows shifted by a/2)."""
    return np.array(
        [
            (origin[0] + (i + 0.5 * (k % 2)) * a, origin[1] + k * a * np.sqrt(3) / 2)
            for k in range(ny)
            for i in range(nx)
        ]
    )


# --- against the oracle --------------------------------------------------------------------


@pytest.mark.parametrize("boundary", ["periodic", "cutoff", "symmetric"])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_md_and_md_energy_match_a_brute_force_oracle(tmp_path, boundary, precision):
    """10 x 10 jittered particles (spacing 1, sigma in [0.8, 1.0], eps in [0.5, 2]) in a
    10 x 10 box: every shift. Tolerance per particle 16 eps_machine times the sum over its
    pairs of the repulsive and attractive parts (they cancel near the minimum); measured
    below 4.2 (force) and 2.3 (energy) in float64 and 3.8 in float32, except periodic
    float32: 29 and 15, since the minimum image x_j - x_i - L rounds at eps L, ten times the
    pair distance (tolerance 64 there). The oracle takes the inputs the engine holds."""
    rng = np.random.default_rng(5)
    x = jittered(10, 10.0, rng)
    eps, sig = rng.uniform(0.5, 2.0, len(x)), rng.uniform(0.8, 1.0, len(x))
    scene = write_scene(tmp_path, x, eps, sig, boundary, precision=precision)
    state = scene.state
    f = scene.fields(state)
    dtype = np.float64 if precision == "double" else np.float32
    xs, es, ss = (np.asarray(f[k], np.float64) for k in ("r", "eps", "sig"))
    tol = (64 if (precision, boundary) == ("single", "periodic") else 16) * np.finfo(dtype).eps
    for shift in (0, 1, 2):
        got_f = np.asarray(scene.evaluate_global(f"md(eps, sig, rc, {shift})", state))
        got_e = np.asarray(scene.evaluate_global(f"md_energy(eps, sig, rc, {shift})", state))
        assert got_f.shape == (100, 2) and got_f.dtype == dtype
        assert got_e.shape == (100,) and got_e.dtype == dtype
        want_f, want_e, scale, v_scale = lj_oracle(xs, es, ss, 10.0, boundary, shift=shift)
        assert np.abs(want_f).max() > 1  # the jitter gives real forces (the test can fail)
        err = np.abs(got_f - want_f).max(axis=1)
        assert np.all(err <= tol * scale), (shift, (err / scale).max())
        err_e = np.abs(got_e - want_e)
        assert np.all(err_e <= tol * v_scale), (shift, (err_e / v_scale).max())
        if boundary == "periodic":  # Newton's third law: no net force
            assert np.abs(got_f.astype(np.float64).sum(axis=0)).max() <= tol * scale.sum()
    # the mixing matters: uniform eps = 1, sigma = 1 give other forces
    plain, _, _, _ = lj_oracle(xs, np.ones(100), np.ones(100), 10.0, boundary, shift=2)
    assert np.abs(plain - want_f).max() > 0.1 * np.abs(want_f).max()


def test_one_pair_is_repulsive_inside_the_minimum_and_attractive_beyond(tmp_path):
    """Three pairs far apart (cutoff box): d = sigma, 2^(1/6) sigma, 2 sigma along x.
    F on the left particle: -24 eps/sigma x^ (pushed away), 0, +f(2) x^ (pulled in);
    the pair energy at the minimum is -eps (validation.md §7)."""
    d = np.array([1.0, RMIN, 2.0])
    left = np.array([[1.0, 1.0], [1.0, 4.0], [1.0, 7.0]])
    x = np.concatenate([left, left + d[:, None] * [1.0, 0.0]])
    scene = write_scene(tmp_path, x)
    state = scene.state
    force = np.asarray(scene.evaluate_global("md(1, 1, rc)", state))
    energy = np.asarray(scene.evaluate_global("md_energy(1, 1, rc)", state))
    f_two = 24 * (2 / 2**12 - 1 / 2**6) / 2  # f(2) < 0: attractive
    want = np.array([[-24.0, 0.0], [0.0, 0.0], [-f_two, 0.0]])
    np.testing.assert_allclose(force[:3], want, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(force[3:], -want, rtol=1e-14, atol=1e-14)
    assert want[2, 0] > 0  # the left particle of the far pair moves right, towards j
    np.testing.assert_allclose(energy[1] + energy[4], -1.0, rtol=1e-15)
    np.testing.assert_allclose(energy[0] + energy[3], 0.0, atol=1e-15)  # V(sigma) = 0


# --- static lattices -------------------------------------------------------------------------


def lattice_energy(rc, shift):
    """Energy per particle of a perfect triangular lattice of spacing 2^(1/6): 6 neighbours
    at a, sqrt(3) a and 2 a inside rc = 2.5 (the next shell, sqrt(7) a = 2.97, is not)."""
    shells = RMIN * np.array([1.0, np.sqrt(3.0), 2.0])
    assert shells[-1] < rc < RMIN * np.sqrt(7.0)
    return 0.5 * 6 * sum(lj_pair(d, 1.0, 1.0, rc, shift)[1] for d in shells)


def test_a_static_triangular_patch_at_the_pair_minimum(tmp_path):
    """A 16 x 16 patch in a cutoff box: particles further than rc from the patch's edge see
    a perfect lattice, so their net force vanishes by symmetry (|F| below 1e-10 of the
    largest edge force; measured 2.7e-13 and, force-shifted, 3.9e-13: the rounding of
    x_j - x_i at |x| ~ 20, amplified ~13x by the d^-13 term) and their energy is the lattice
    energy (measured to 2.2e-16); the edge is pulled inwards by the missing shells."""
    x = triangular(16, 16, RMIN, origin=(3.0, 3.0))
    scene = write_scene(tmp_path, x, cells=10)
    state = scene.state
    lo, hi = x.min(axis=0), x.max(axis=0)
    interior = np.all((x > lo + RC + 0.01) & (x < hi - RC - 0.01), axis=1)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    edge = np.sum(np.abs(d - RMIN) < 1e-9, axis=1) < 6  # fewer than 6 nearest neighbours
    assert interior.sum() == 110 and edge.sum() == 60
    centre = 0.5 * (lo + hi)
    for shift in (0, 1, 2):
        force = np.asarray(scene.evaluate_global(f"md(1, 1, rc, {shift})", state))
        energy = np.asarray(scene.evaluate_global(f"md_energy(1, 1, rc, {shift})", state))
        edge_force = np.linalg.norm(force[edge], axis=1)
        assert edge_force.min() > 0.1, shift  # measured 0.51 (shift 0, 1) and 0.30 (shift 2)
        assert np.abs(force[interior]).max() < 1e-10 * edge_force.max(), shift
        inward = np.sum(force[edge] * (centre - x[edge]), axis=1)
        assert np.all(inward > 0), shift  # cohesion: the edge is pulled into the patch
        np.testing.assert_allclose(energy[interior], lattice_energy(RC, shift), rtol=1e-13)


def test_the_periodic_crystal_of_the_case_feels_no_force():
    """cases/lennard_jones.yaml at spacing 2^(1/6): every particle is interior."""
    scene = nj.load(CASE, overrides={**CRYSTAL, "T0": 0})
    f = scene.fields(scene.state)
    assert np.asarray(f["r"]).shape == (480, 2)
    assert np.abs(np.asarray(f["a"])).max() < 1e-12  # measured 3.0e-13, all terms ~0.2
    np.testing.assert_allclose(np.asarray(f["epot"]), lattice_energy(RC, 1), rtol=1e-13)
    assert np.abs(np.asarray(f["v"])).max() == 0


# --- gradients -------------------------------------------------------------------------------


def energy_and_force(scene, shift):
    """``x -> fsum(md_energy)`` on the scene's state, and the md force there."""
    state = scene.state
    r0 = jnp.asarray(scene.fields(state)["r"])

    def total(r):
        s = state.replace(fields={**state.fields, "r": r})
        return jnp.sum(scene.evaluate_global(f"md_energy(eps, sig, rc, {shift})", s))

    force = scene.evaluate_global(f"md(eps, sig, rc, {shift})", state)
    return jax.jit(jax.grad(total))(r0), np.asarray(force)


@pytest.mark.parametrize(
    "precision,boundary", [("double", "periodic"), ("single", "periodic"), ("double", "symmetric")]
)
def test_the_energy_gradient_is_minus_the_force(tmp_path, precision, boundary):
    """Per-particle eps and sigma, each shift: -d fsum(md_energy)/dx_i equals md_i, to 1e-8
    of the largest force in float64 (measured 2.2e-16) and 1e-5 in float32 (measured
    9.0e-8). At symmetric walls too: the mirror pairs' half energies differentiate to the
    mirror forces (the ghosts' positions are differentiable functions of r)."""
    rng = np.random.default_rng(7)
    x = jittered(10, 10.0, rng, jitter=0.15)
    eps, sig = rng.uniform(0.5, 2.0, len(x)), rng.uniform(0.8, 1.0, len(x))
    scene = write_scene(tmp_path, x, eps, sig, boundary, precision=precision)
    tol = 1e-8 if precision == "double" else 1e-5
    for shift in (0, 1, 2):
        grad, force = energy_and_force(scene, shift)
        grad = np.asarray(grad, np.float64)
        assert np.abs(force).max() > 1
        assert np.abs(-grad - force).max() < tol * np.abs(force).max(), shift


COINCIDENT = """
simulation:
  case:
    workspace:
      constants:
        - epsilon: 1
        - sigma: 1
      variables:
        - dt: 0.002
      particle_system:
        domain: {cell_size: 2.5|2.5, minimum: 0|0, maximum: 4|4, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: 0|0
        - a: md(epsilon, sigma, 2.5, 1)
        - e: md_energy(epsilon, sigma, 2.5, 1)
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = md(epsilon, sigma, 2.5, 1)
      - kick: v = verlet_v(v, a, dt)
      - energy: e = md_energy(epsilon, sigma, 2.5, 1)
"""


def test_coincident_particles_and_empty_slots_give_finite_gradients(tmp_path):
    """Two particles at the same point do not interact (d < 1e-6 is the particle itself);
    the others do. d(final x, final energy)/d(eps, sigma) through 10 steps is finite and
    matches a central difference (no NaN from the masked d = 0 pair or empty slots)."""
    (tmp_path / "points.txt").write_text("4 4\n4 4\n5.2 4\n4 5.1\n6 6.3\n")
    scene = Scene(case_from_text(COINCIDENT, file=tmp_path / "scene.yaml"))
    f = scene.fields(scene.state)
    assert np.all(np.isfinite(np.asarray(f["a"])))
    roll = Rollout(scene, steps=10, observables={"r": "r", "E": "fsum(e)"}, every=10)

    def loss(p):
        out = roll(p)
        return out["r"][-1][2, 0] + out["E"][-1]

    loss = nj.jit(loss)
    grad = nj.jit(jax.grad(loss))(scene.params)
    for name in ("epsilon", "sigma"):
        p, h = scene.params, 1e-6
        fd = (float(loss({**p, name: p[name] + h})) - float(loss({**p, name: p[name] - h}))) / (
            2 * h
        )
        assert np.isfinite(float(grad[name])), name
        assert abs(fd) > 1e-3, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


# --- dynamics --------------------------------------------------------------------------------


def energy_series(dt, t_end=10.0, precision="double", **overrides):
    """Total energy and momentum of cases/lennard_jones.yaml every 0.05 up to ``t_end``, and
    the energy's drift: the least-squares slope from t = 1 on (the lattice has melted or
    shared out its kinetic energy by then) times the duration."""
    scene = nj.load(CASE, precision=precision, overrides={"dt": dt, **overrides})
    every = round(0.05 / dt)
    roll = Rollout(
        scene,
        steps=round(t_end / dt),
        every=every,
        observables={"E": "E", "P": "P"},
        checkpoint=None,
    )
    out = roll(scene.params)
    e, p = np.asarray(out["E"], np.float64), np.asarray(out["P"], np.float64)
    assert np.all(np.isfinite(e))
    late = roll.times > 1.0 + 1e-9  # after the lattice has melted or equilibrated
    drift = np.polyfit(roll.times[late], e[late], 1)[0] * (t_end - 1.0)
    return e, p, drift


def test_crystal_energy_has_no_drift_and_fluctuates_as_dt_squared():
    """The case as a crystal at the pair minimum, T ~ 0.05 (no pair crosses the cutoff), to
    t = 5: std(E) measured 1.019e-2 at dt = 0.01 and 2.539e-3 at dt = 0.005 (ratio 0.249,
    Verlet's dt^2; E = -1469). The drift from t = 1 on, -7.5e-4 and -1.9e-4, is 0.074 of the
    fluctuation at both steps: it shrinks like dt^2 too, nothing accumulates."""
    (e1, p1, d1), (e2, p2, d2) = (energy_series(dt, t_end=5.0, **CRYSTAL) for dt in (0.01, 0.005))
    ratio = e2.std() / e1.std()
    assert 0.23 < ratio < 0.27, ratio
    for e, drift in ((e1, d1), (e2, d2)):
        assert abs(drift) < 0.2 * e.std()
        assert e.std() < 1e-5 * abs(e.mean())
    assert abs(d2) < 0.35 * abs(d1)
    assert np.abs(np.concatenate([p1, p2])).max() < 1e-12  # measured 1.4e-14


@pytest.fixture(scope="module")
def fluid():
    return {dt: energy_series(dt) for dt in (0.005, 0.0025)}


def test_fluid_energy_fluctuates_as_dt_squared_and_does_not_drift(fluid):
    """The case (rho = 0.7, T ~ 0.78, energy-shifted, E = -502): std(E) 3.02e-2 at dt = 0.005
    and 8.52e-3 at dt = 0.0025, ratio 0.282 (the trajectories differ: a statistical 1/4;
    seeds 2 and 3 gave 0.241 and 0.343 over the whole run). The force still jumps by
    f(rcut) = 0.039 at the cutoff, so every pair that crosses it adds a random O(dt) energy
    error: the drift from t = 1 on is 1.2e-2 and -8.9e-3 (0.40 and 1.04 of the fluctuation),
    2.4e-5 of the energy; force shifting removes it (next test but one)."""
    (e1, _, d1), (e2, _, d2) = fluid[0.005], fluid[0.0025]
    ratio = e2.std() / e1.std()
    assert 0.2 < ratio < 0.33, ratio
    for e, drift in ((e1, d1), (e2, d2)):
        assert e.std() < 1e-4 * abs(e.mean())
        assert abs(drift) < 1e-4 * abs(e.mean())


def test_fluid_momentum_is_conserved_to_round_off(fluid):
    """Zero to start with (the mean velocity is subtracted); every pair force is computed at
    both ends with opposite r_ji, so the sum only rounds: measured 6.8e-14 and 9.8e-14
    (480 particles, 2000 and 4000 steps)."""
    for _, p, _ in fluid.values():
        assert np.abs(p).max() < 1e-12


def test_force_shifting_removes_the_cutoff_noise_of_the_fluid(fluid):
    """shift = 2 (force and energy continuous at rcut) on the same fluid: std ratio 0.231
    (2.67e-2 and 6.18e-3; seed 3: 0.221), and the drift at dt = 0.0025 is 1.2e-3, 0.19 of
    the fluctuation and 0.13 of the energy-shifted drift."""
    (e1, _, d1), (e2, _, d2) = (energy_series(dt, shift=2) for dt in (0.005, 0.0025))
    ratio = e2.std() / e1.std()
    assert 0.18 < ratio < 0.3, ratio
    assert abs(d2) < 0.5 * e2.std()
    _, _, shifted = fluid[0.0025]
    assert abs(d2) < 0.25 * abs(shifted)


def test_the_fluid_runs_in_float32(fluid):
    """Single precision, dt = 0.005 to t = 10 (its random velocities are other draws): the
    fluctuation of float64 (std 2.50e-2 against 3.02e-2), a drift as small (4.3e-3, 8e-6 of
    the energy), and the momentum to float32 round-off (largest |P| 3.6e-5)."""
    e, p, drift = energy_series(0.005, precision="single")
    e64, _, _ = fluid[0.005]
    assert 0.5 < e.std() / e64.std() < 2
    assert abs(drift) < 1e-4 * abs(e.mean())
    assert np.abs(p).max() < 1e-4


# --- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "force,error,message",
    [
        ("md(eps, sig, sig, 1)", SFLShapeError, "cutoff radius must be one scalar"),
        ("md(eps, sig, rc|rc, 1)", SFLShapeError, "cutoff radius must be one scalar"),
        ("md(f, sig, rc)", SFLShapeError, "the depth eps must be a scalar"),
        ("md(eps, f, rc)", SFLShapeError, "the size sigma must be a scalar"),
        ("md(eps, sig, rc, 3)", SFLArgumentError, "the shift must be one of 0"),
        ("md(eps, sig, rc, 0.5)", SFLArgumentError, "the shift must be an integer"),
        ("md(eps, sig, rc, e)", SFLArgumentError, "argument 4 of md must be known before"),
        ("md_energy(eps, sig)", SFLArgumentError, "md_energy takes 3 or 4 arguments"),
    ],
)
def test_wrong_arguments_are_sfl_errors(tmp_path, force, error, message):
    write_scene(tmp_path, jittered(4, 10.0, np.random.default_rng(0)))  # the data files
    text = SCENE.format(rc=RC, cell=RC, cells=4, boundary="cutoff").replace(
        "e = md_energy(eps, sig, rc, 1)", f"e = {force}"
    )
    with pytest.raises(error, match=message):
        Scene(case_from_text(text, file=tmp_path / "scene.yaml")).check()
