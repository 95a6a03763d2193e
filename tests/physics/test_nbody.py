"""Gravity over all pairs: ``nbody(m, G[, eps])`` on orbits, against a NumPy oracle, with sinks,
gradients and errors.

* Kepler (cases/kepler_two_body.yaml, velocity Verlet): back at the start after the analytic
  period with an error ~dt^2; energy conserved to O(dt^2), angular momentum to round-off
  (Verlet conserves it exactly for central forces).
* Figure-eight (cases/figure_eight.yaml): back at the start after one period, the bodies
  cyclically exchanged after a third of it, and the centre of mass at the origin at every
  step.
* Oracle: a double loop in float64 over random 3-D particles with per-particle masses, with
  and without softening, in float64 and float32 (and a 1-D case by hand); a particle removed
  by a sink no longer attracts.
* d(final position)/d(G, m) through a rollout against a central difference, also through
  coincident softened bodies; misuse is reported as SFL errors.
"""

import jax
import numpy as np
import pytest

import nauticle_jax as nj
import sfl
from nauticle_jax.case import case_from_text
from nauticle_jax.rollout import Rollout
from nauticle_jax.scene import Scene
from sfl import SFLArgumentError, SFLShapeError

KEPLER = "cases/kepler_two_body.yaml"
EIGHT = "cases/figure_eight.yaml"
KEPLER_PERIOD = 2 * np.pi * (2 / 3) ** 1.5  # a = 2/3, G M = 1
EIGHT_PERIOD = 6.32591398


def history(path, n_steps, period, precision="double"):
    """Positions and velocities ``(n_steps + 1, N, d)`` at every step of one period."""
    scene = nj.load(path, precision=precision, overrides={"dt": period / n_steps})
    roll = Rollout(scene, steps=n_steps, observables={"r": "r", "v": "v"}, checkpoint=None)
    out = roll(scene.params)
    f = scene.fields(scene.state)
    r = np.concatenate([np.asarray(f["r"])[None], np.asarray(out["r"])])
    v = np.concatenate([np.asarray(f["v"])[None], np.asarray(out["v"])])
    assert roll.times[-1] == pytest.approx(period, rel=1e-14)
    return r, v


def nbody_oracle(x, m, G, eps=0.0):
    """sum_{j != i} G m_i m_j (x_j - x_i) / (d^2 + eps^2)^(3/2), a double loop in float64;
    also the sum of the magnitudes of the terms (the scale of the rounding errors)."""
    x, m = np.asarray(x, np.float64), np.asarray(m, np.float64)
    force, scale = np.zeros_like(x), np.zeros(len(x))
    for i in range(len(x)):
        for j in range(len(x)):
            if i == j:
                continue
            d = x[j] - x[i]
            term = G * m[i] * m[j] * d / (d @ d + eps**2) ** 1.5
            force[i] += term
            scale[i] += np.linalg.norm(term)
    return force, scale


# --- Kepler --------------------------------------------------------------------------------

KEPLER_STEPS = (1000, 2000, 4000)


@pytest.fixture(scope="module")
def kepler():
    return {n: history(KEPLER, n, KEPLER_PERIOD) for n in KEPLER_STEPS}


def test_kepler_orbit_closes_after_the_analytic_period_with_second_order_error(kepler):
    errors = [np.abs(kepler[n][0][-1] - kepler[n][0][0]).max() for n in KEPLER_STEPS]
    # measured 7.50e-5, 1.88e-5, 4.69e-6: ratios 3.99 and 4.01
    for coarse, fine in zip(errors, errors[1:]):
        assert 3.8 < coarse / fine < 4.2
    dts = KEPLER_PERIOD / np.array(KEPLER_STEPS)
    assert 1.95 < np.polyfit(np.log(dts), np.log(errors), 1)[0] < 2.05
    assert errors[0] < 1e-4  # 6.4 dt^2 at dt = T/1000: the orbit really closes


def kepler_invariants(r, v, G=1.0, m=0.5):
    """Total energy and angular momentum ``(steps,)`` of the two bodies."""
    kinetic = 0.5 * m * np.sum(v * v, axis=(1, 2))
    d = np.linalg.norm(r[:, 1] - r[:, 0], axis=-1)
    lz = m * np.sum(r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0], axis=1)
    return kinetic - G * m * m / d, lz


def test_kepler_energy_and_angular_momentum_are_conserved(kepler):
    e_exact = -3 / 16  # -G m m / (2 a) with m = 1/2, a = 2/3
    l_exact = 0.5 * np.sqrt(0.5) / 2  # 2 m (x v) at apoapsis: 2 * 1/2 * 1/2 * u
    energy_errors = []
    for n in KEPLER_STEPS:
        energy, lz = kepler_invariants(*kepler[n])
        assert energy[0] == pytest.approx(e_exact, rel=1e-15)
        assert lz[0] == pytest.approx(l_exact, rel=1e-15)
        rel = np.abs(energy / e_exact - 1)
        energy_errors.append(rel.max())
        # Verlet: the energy error is bounded and returns to ~0 after one period (no drift)
        assert rel[-1] < 1e-3 * rel.max()
        # angular momentum: to round-off, n steps of a few eps
        assert np.abs(lz / l_exact - 1).max() < n * np.finfo(np.float64).eps
    # the energy error is O(dt^2), largest at periapsis (t = T/2): measured 1.05e-4, 2.63e-5,
    # 6.58e-6 relative at dt = T/1000, T/2000, T/4000
    assert energy_errors[0] < 2e-4
    for coarse, fine in zip(energy_errors, energy_errors[1:]):
        assert 3.8 < coarse / fine < 4.2


# --- figure-eight --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def eight():
    return history(EIGHT, 2400, EIGHT_PERIOD)


def test_figure_eight_returns_after_one_period_and_exchanges_bodies_after_a_third(eight):
    r, v = eight
    start = r[0]
    np.testing.assert_allclose(start[0], [0.97000436, -0.24308753], rtol=0, atol=1e-15)
    # back at the start after one period: measured 1.1e-5 at dt = T/2400 (Verlet, ~dt^2)
    # plus the 8-digit initial values and period (~1e-8)
    assert np.abs(r[-1] - start).max() < 3e-5
    # a choreography: after k T/3 body i is where body i - k (mod 3) started (measured
    # 1.2e-5 and 4.3e-5: the phase error of Verlet, ~dt^2)
    for k in (1, 2):
        np.testing.assert_allclose(r[800 * k], np.roll(start, k, axis=0), rtol=0, atol=1e-4)
    # and it did go round: every body goes far from its start (measured 2.07, 2.07, 1.08)
    assert np.all(np.linalg.norm(r - start, axis=-1).max(axis=0) > 1)
    # the energy, -1.2871420 (Simo's value), is conserved to O(dt^2): measured 4.1e-6
    d = [np.linalg.norm(r[:, i] - r[:, j], axis=-1) for i, j in ((0, 1), (0, 2), (1, 2))]
    energy = 0.5 * np.sum(v * v, axis=(1, 2)) - sum(1 / dij for dij in d)
    assert energy[0] == pytest.approx(-1.2871420, abs=1e-7)
    assert np.abs(energy / energy[0] - 1).max() < 1e-5


def test_figure_eight_centre_of_mass_stays_at_the_origin(eight):
    r, v = eight
    assert np.abs(v[0].sum(axis=0)).max() == 0  # zero momentum to start with, exactly
    # equal masses: the centre of mass is the mean position, the momentum the velocity sum.
    # Round-off only: the pair forces are exactly opposite, their sums round differently,
    # a few eps a step over 2400 steps; measured 1.3e-14 (r) and 2.1e-15 (v)
    bound = len(r) * np.finfo(np.float64).eps
    assert np.abs(r.mean(axis=1)).max() < bound
    assert np.abs(v.sum(axis=1)).max() < bound


# --- against the oracle --------------------------------------------------------------------

ORACLE_SCENE = """
simulation:
  case:
    workspace:
      constants:
        - G: 1.7
        - eps: 0.3
      variables:
        - dt: 0.1
      particle_system:
        domain:
          cell_size: 1|1|1
          minimum: -4|-4|-4
          maximum: 4|4|4
          boundary: cutoff|cutoff|cutoff
        grid: {gid: 0, file: points.txt}
      fields:
        - mass: 0
          file: masses.txt
        - v: 0|0|0
        - f: 0|0|0
    equations:
      - force: f = FORCE
"""
SINK = """
  sink:
    condition: eq(id, 3)
"""


def oracle_scene(tmp_path, force="nbody(mass, G, eps)", sink=False, precision="double", seed=0):
    """The 7 random particles of ``seed`` (in [-1, 1]^3, masses in [0.5, 2]) in a scene whose
    one equation assigns ``force`` to ``f``."""
    rng = np.random.default_rng(seed)
    np.savetxt(tmp_path / "points.txt", rng.uniform(-1, 1, (7, 3)), fmt="%.17g")
    np.savetxt(tmp_path / "masses.txt", rng.uniform(0.5, 2, 7), fmt="%.17g")
    text = ORACLE_SCENE.replace("FORCE", force) + (SINK if sink else "")
    return Scene(case_from_text(text, file=tmp_path / "scene.yaml"), precision=precision)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("softening", [False, True])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_nbody_matches_a_brute_force_oracle(tmp_path, precision, softening, seed):
    """Tolerance per particle: 16 eps sum_j |term_ij| (a few roundings per term, six terms
    summed), in both precisions; measured below 1.4 eps over six seeds in each. In float64
    also 1e-12 relative to the largest force (measured 5.5e-16). The oracle takes the inputs
    the engine holds (rounded to float32 in single precision)."""
    force = "nbody(mass, G, eps)" if softening else "nbody(mass, G)"
    scene = oracle_scene(tmp_path, force, precision=precision, seed=seed)
    state = scene.step(scene.params, scene.state)
    f = scene.fields(state)
    got = np.asarray(f["f"])
    dtype = np.float64 if precision == "double" else np.float32
    assert got.shape == (7, 3) and got.dtype == dtype
    G, eps = (float(np.asarray(scene.params[k])) for k in ("G", "eps"))
    x, m = np.asarray(f["r"]), np.asarray(f["mass"])
    want, scale = nbody_oracle(x, m, G, eps if softening else 0.0)
    err = np.abs(got.astype(np.float64) - want).max(axis=1)
    assert np.all(err <= 16 * np.finfo(dtype).eps * scale)
    if precision == "double":
        assert err.max() <= 1e-12 * np.abs(want).max()
    # Newton's third law: the forces sum to zero (measured below 0.22 eps sum_i scale_i)
    total = np.abs(got.astype(np.float64).sum(axis=0)).max()
    assert total <= 4 * np.finfo(dtype).eps * scale.sum()
    # the softening matters: the two formulas differ far beyond the tolerance
    other, _ = nbody_oracle(x, m, G, 0.0 if softening else eps)
    assert np.abs(other - want).max() > 0.1 * np.abs(want).max()


def test_a_particle_removed_by_a_sink_no_longer_attracts(tmp_path):
    scene = oracle_scene(tmp_path, sink=True)
    state = jax.jit(scene.step)(scene.params, scene.state)
    alive = np.asarray(state.alive)
    ids = np.asarray(state.fields["id"]).astype(int)
    assert alive.sum() == 6 and 3 not in ids[alive]
    f = scene.fields(state)
    x, m, got = (np.asarray(f[k])[alive] for k in ("r", "mass", "f"))
    want, scale = nbody_oracle(x, m, 1.7, 0.3)
    err = np.abs(got - want).max(axis=1)
    assert np.all(err <= 16 * np.finfo(np.float64).eps * scale)
    # with particle 3 still there the forces would be different (the test can fail)
    everyone = oracle_scene(tmp_path)
    full = np.asarray(everyone.fields(everyone.step(everyone.params, everyone.state))["f"])
    assert np.abs(full[ids[alive]] - got).max() > 0.05 * np.abs(got).max()


ONE_D = """
simulation:
  case:
    workspace:
      constants:
        - G: 2
      particle_system:
        domain: {cell_size: 1, minimum: -4, maximum: 4, boundary: cutoff}
        grid: {gid: 0, gpos: 0, gsize: 3, gip_dist: 1}
      fields:
        - f: 0
    equations:
      - force: f = nbody(1 + id, G)
"""


def test_nbody_in_one_dimension_is_a_scalar_per_particle():
    # x = 0.5, 1.5, 2.5 and m = 1, 2, 3: f_0 = 2 (1*2/1 + 1*3/4) = 5.5, f_1 = 2 (-2 + 6) = 8,
    # f_2 = -(5.5 + 8)
    scene = Scene(case_from_text(ONE_D))
    f = np.asarray(scene.fields(scene.step(scene.params, scene.state))["f"])
    assert f.shape == (3,)
    np.testing.assert_allclose(f, [5.5, 8, -13.5], rtol=1e-15)


# --- gradient ------------------------------------------------------------------------------


def test_gradient_of_the_final_position_with_respect_to_G_and_m_matches_finite_differences():
    """A relative step of 1e-6 in a central difference: truncation ~1e-12, round-off ~1e-10."""
    scene = nj.load(KEPLER, overrides={"dt": 0.01})
    roll = Rollout(scene, steps=100, observables={"r": "r"}, every=100)

    def loss(params):
        r = roll(params)["r"][-1]
        return r[0, 0] + 0.5 * r[1, 1]

    loss = nj.jit(loss)
    grad = nj.jit(jax.grad(loss))(scene.params)
    for name in ("G", "m"):
        p, h = scene.params, 1e-6 * abs(float(scene.params[name]))
        fd = (float(loss({**p, name: p[name] + h})) - float(loss({**p, name: p[name] - h}))) / (
            2 * h
        )
        assert abs(fd) > 0.01, name  # the position depends on it
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


COINCIDENT = """
simulation:
  case:
    workspace:
      constants:
        - G: 1
        - eps: 0.3
      variables:
        - dt: 0.01
      particle_system:
        domain: {cell_size: 1|1, minimum: -4|-4, maximum: 4|4, boundary: cutoff|cutoff}
        grid: {gid: 0, file: points.txt}
      fields:
        - v: 0|0
        - a: nbody(1, G, eps)
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = nbody(1, G, eps)
      - kick: v = verlet_v(v, a, dt)
"""


def test_softened_gradients_stay_finite_when_two_bodies_coincide(tmp_path):
    """Softening makes coincident bodies legal (their pair force is 0); the gradient must not
    go through sqrt(d^2) at d = 0 (NaN before operators/laws.py squared r_ji directly)."""
    (tmp_path / "points.txt").write_text("0 0\n0 0\n1 0\n")
    scene = Scene(case_from_text(COINCIDENT, file=tmp_path / "scene.yaml"))
    roll = Rollout(scene, steps=5, observables={"r": "r"}, every=5)
    loss = nj.jit(lambda p: roll(p)["r"][-1][2, 0])
    grad = nj.jit(jax.grad(loss))(scene.params)
    for name in ("G", "eps"):
        p, h = scene.params, 1e-6 * abs(float(scene.params[name]))
        fd = (float(loss({**p, name: p[name] + h})) - float(loss({**p, name: p[name] - h}))) / (
            2 * h
        )
        assert np.isfinite(float(grad[name])), name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


# --- errors --------------------------------------------------------------------------------


def test_nbody_outside_a_particle_scene_is_a_clear_error():
    with pytest.raises(SFLArgumentError, match=r"needs a particle scene.*sfl\.evaluate"):
        sfl.evaluate("nbody(m, 1)", particles={"m": np.ones(3)})


@pytest.mark.parametrize(
    "force,error,message,caret",
    [
        ("nbody(mass, mass)", SFLShapeError, "the constant G must be one scalar", "mass"),
        ("nbody(mass, G|G)", SFLShapeError, "the constant G must be one scalar", "G|G"),
        ("nbody(mass, G, mass)", SFLShapeError, "the softening must be one scalar", "mass"),
        # the mass's caret is under the whole call (operators/pairs.py scalar_operand)
        ("nbody(v, G)", SFLShapeError, "the mass must be a scalar per particle", None),
        ("nbody(mass)", SFLArgumentError, "nbody takes 2 or 3 arguments", None),
        ("nbody(mass, G, eps, 1)", SFLArgumentError, "nbody takes 2 or 3 arguments", None),
    ],
)
def test_wrong_arguments_are_sfl_errors_naming_the_argument(tmp_path, force, error, message, caret):
    with pytest.raises(error, match=message) as info:
        oracle_scene(tmp_path, force).check()
    text = str(info.value)
    assert "equations[0] 'force'" in text
    if caret is not None:  # the caret is under the offending argument
        lines = text.splitlines()
        source = next(line for line in lines if "nbody(" in line)
        marks = lines[lines.index(source) + 1]
        start = source.rindex(caret)
        assert marks.strip() == "^" * len(caret)
        assert marks.index("^") == start


def test_kepler_scene_runs_to_its_end_through_the_public_api():
    scene = nj.load(KEPLER, overrides={"dt": KEPLER_PERIOD / 1000, "simulated_time": KEPLER_PERIOD})
    result = scene.run()
    assert float(result.state.time) == pytest.approx(KEPLER_PERIOD, rel=1e-14)
    r = np.asarray(scene.fields(result.state)["r"])
    np.testing.assert_allclose(r, [[-0.5, 0], [0.5, 0]], rtol=0, atol=1e-4)
